"""The built-in study risk-sensitivity: shipped, listed, parsed like any study, and run reduced."""

import tomllib

import pytest

from assistlab.models.basics.errors import InputError
from assistlab.trials.cli.main import main
from assistlab.trials.study import library
from assistlab.trials.study.report import report
from assistlab.trials.study.runner import run_study
from assistlab.trials.study.spec import load_study, parse_study


def test_listed_and_parsed_by_the_study_parser(capsys):
    assert "risk-sensitivity" in library.names()
    assert main(["study", "--list"]) == 0
    assert capsys.readouterr().out.startswith("risk-sensitivity: ")
    study = load_study(library.path("risk-sensitivity"))
    assert len(study.participants) == 32
    families = {"impedance": "typical", "physiological": "physiological", "adaptive": "adaptive", "optimal": "optimal"}
    assert {(p.group, p.human) for p in study.participants} == set(families.items())
    assert all(sum(p.group == g for p in study.participants) == 8 for g in families)
    assert all(p.seed is not None and p.drawn for p in study.participants)
    # every person its own intent: an own path and pace (its member seed), events per trial
    assert len({p.params["person_seed"] for p in study.participants}) == 32
    assert all(p.params["path_sd"] > 0 and p.params["hesitation"] > 0 for p in study.participants)
    assert [c.name for c in study.conditions] == ["none", "amplify", "amplify+ff", "a", "b", "c", "d", "a+ff", "b+ff",
                                                  "c+ff", "d+ff", "b+ff-hmm", "c+ff-hmm"]
    assert {c.intent for c in study.conditions} == {"as-demonstrated"}
    assert (study.repetitions, study.order) == (1, "latin-square")
    # plausible people (docs/explanation/humans.md: 100-600 N/m, 5-40 Ns/m, 100-200 ms; the arm's 100-300 N/m)
    typical = [p.params for p in study.participants if p.human == "typical"]
    assert all(80 < p["stiffness"] < 900 and 3 < p["damping"] < 60 and 0.1 <= p["delay"] <= 0.2 for p in typical)
    arms = [p.params for p in study.participants if p.human in ("physiological", "adaptive")]
    assert all(100 <= p["intrinsic_stiffness"] <= 300 and 0.15 <= p["delay"] <= 0.25 for p in arms)


def test_unknown_names_are_one_line_errors(capsys):
    assert main(["study", "risk-sensitivty", "--out", "x"]) == 2
    assert "did you mean 'risk-sensitivity'?" in capsys.readouterr().err
    assert main(["study", "risk-sensitivity"]) == 2
    assert "--out DIR is required" in capsys.readouterr().err
    with pytest.raises(InputError, match="built-in: risk-sensitivity"):
        library.path("nope")


@pytest.mark.slow
def test_reduced_run_answers_the_hypotheses_per_family(tmp_path):
    """One participant of each family, 2-s trials, 8-state models: every cell runs, and report.md tests
    H1-H6 as the study file declares them, pooled and per family (the robustness table), saying that
    four people cannot reach p < 0.05."""
    doc = tomllib.loads(library.path("risk-sensitivity").read_text())
    for entry in doc["participants"]:
        entry["n"] = 1
    doc["evaluation"]["time_limit"] = 2.0
    doc["acquisition"]["states"] = 8
    study = parse_study(doc, "risk-sensitivity (reduced)")
    out = tmp_path / "out"
    summary = run_study(study, out, record=False, progress=False)
    assert summary["ran"] == 4 * (2 + 13)
    result = report(out, figures=False, echo=lambda *a: None)
    md = (out / "report.md").read_text()
    tested = result["hypotheses"]
    pooled = tested.of("")
    assert [c.hypothesis.name for c in pooled] == ["H1", "H2a", "H2b", "H3a", "H3b", "H4", "H5", "H6"]
    assert all(c.n == 4 and c.verdict == "inconclusive" for c in pooled)
    assert sorted(tested.groups) == ["adaptive", "impedance", "optimal", "physiological"]
    assert "cannot reach p < 0.05 with 4 participants: the exact test needs 7 (Holm over 2)" in md
    assert "## Robustness across groups" in md and "interactive force 0.2 N (declared in the study file" in md


def test_risk_set_online_is_the_same_population_with_adaptive_risk_calibrated_and_not():
    """The second built-in study: risk-sensitivity's 32 participants drawn alike (same seed, same groups), nine plans
    with feed-forward as demonstrated and departing (b, c and d at three risks, adaptive-risk calibrated and not) on
    its Pareto front, the calibrated one calibrating, and its hypotheses parsed."""
    study = load_study(library.path("risk-set-online"))
    base = load_study(library.path("risk-sensitivity"))
    assert [(p.id, p.params) for p in study.participants] == [(p.id, p.params) for p in base.participants]
    names = [c.name for c in study.conditions]
    plans = ["b+ff", "c25+ff", "c50+ff", "c75+ff", "d25+ff", "d50+ff", "d75+ff", "ar+ff", "arcal+ff"]
    assert names == [n for p in plans for n in (p, p.replace("+ff", "+ff-away"))]
    assert [label for label, _, _ in study.plan.pareto.plans] == plans
    assert all(c.params == {"feedforward": True} for c in study.conditions)
    assert [c.name for c in study.conditions if c.calibrate] == ["arcal+ff", "arcal+ff-away"]
    assert {c.intent for c in study.conditions if c.name.endswith("-away")} == {"alternative"}
    assert [h.name for h in study.plan.hypotheses] == ["H1a", "H1b", "H2a", "H2b"]
