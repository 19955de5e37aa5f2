"""[pareto] in the study file: plans (conditions that differ only in intent) on two costs, their front and dominations."""

import copy
import shutil

import numpy as np
import pytest
from scipy import stats
from small_study import STUDY, rows, write

from assistlab.models.basics.errors import InputError
from assistlab.trials.analysis import pareto
from assistlab.trials.analysis.hypotheses import AnalysisPlan
from assistlab.trials.cli.main import main
from assistlab.trials.study.spec import parse_study

DOC = {
    "study": {"name": "p", "seed": 1},
    "participants": [{"id": "P1", "human": "leader"}],
    "conditions": [{"name": "b", "controller": "b"}, {"name": "b-away", "controller": "b", "intent": "alternative"},
                   {"name": "c", "controller": "c", "risk": 0.5},
                   {"name": "c-away", "controller": "c", "risk": 0.5, "intent": "alternative"},
                   {"name": "c25", "controller": "c", "risk": 0.25},      # no condition of the other intent
                   {"name": "d-away", "controller": "d", "intent": "alternative"}],
    "pareto": {"x": {"metric": "interactive_force", "intent": "alternative"},
               "y": {"metric": "human_effort_mean", "intent": "as-demonstrated"}},
}


def test_plans_are_the_conditions_that_differ_only_in_intent_and_travel_with_the_manifest():
    plan = parse_study(DOC, "s.toml").plan
    assert plan.pareto.plans == (("b", "b-away", "b"), ("c", "c-away", "c"))
    assert AnalysisPlan.from_json(plan.to_json()) == plan


@pytest.mark.parametrize("change, message", [
    ({"z": 1}, "s.toml: pareto.z: unknown key"),
    ({"x": "interactive_force"}, "s.toml: pareto.x: must be { metric = ..., intent = ... }"),
    ({"x": {"metric": "force", "intent": "alternative"}}, "s.toml: pareto.x.metric: unknown metric 'force'"),
    ({"y": {"metric": "human_effort_mean", "intent": "novel"}},
     "s.toml: pareto.y.intent: no condition has intent 'novel' (they have: as-demonstrated, alternative)"),
])
def test_a_malformed_pareto_is_one_line_naming_the_key(change, message):
    doc = copy.deepcopy(DOC)
    doc["pareto"].update(change)
    with pytest.raises(InputError) as info:
        parse_study(doc, "s.toml")
    assert str(info.value).startswith(message) and "\n" not in str(info.value)


def test_a_front_needs_two_plans():
    doc = copy.deepcopy(DOC)
    doc["conditions"] = [c for c in doc["conditions"] if not c["name"].startswith("c")]
    with pytest.raises(InputError, match=r"s.toml: pareto: 1 plan\(s\) have a condition of intent 'alternative' "
                                         r"and one of 'as-demonstrated'"):
        parse_study(doc, "s.toml")


def _rows(table):
    """Evaluation rows from {(participant, condition): [(interactive_force, human_effort_mean), ...]}."""
    return [{"stage": "evaluation", "participant": p, "condition": c, "interactive_force": f, "human_effort_mean": e}
            for (p, c), reps in table.items() for f, e in reps]


def test_points_fronts_and_dominations_against_a_recomputation():
    spec = parse_study(DOC, "s.toml").plan.pareto
    rng = np.random.default_rng(3)
    table = {}
    for p in ("P1", "P2", "P3", "P4"):
        for cond, (f, e) in {"b-away": (1.0, 0.0), "b": (0.0, 3.0), "c-away": (0.7, 0.0), "c": (0.0, 2.6)}.items():
            table[(p, cond)] = [(f + rng.normal(0, 0.05), e + rng.normal(0, 0.05)) for _ in range(2)]
    table[("P4", "c")].append((np.nan, np.nan))          # a NaN repetition is left out
    rows_ = _rows(table)
    pts = pareto.points(rows_, spec)

    def per(cond, i):
        return np.array([np.nanmean([r[i] for r in table[(p, cond)]]) for p in ("P1", "P2", "P3", "P4")])

    t = stats.t.ppf(0.975, 3)
    for label, cx, cy in spec.plans:
        x, y = per(cx, 0), per(cy, 1)
        assert pts[label].x == pytest.approx(x.mean()) and pts[label].y == pytest.approx(y.mean())
        assert pts[label].x_half == pytest.approx(t * x.std(ddof=1) / 2) and pts[label].n == 4
    (d,) = pareto.dominations(rows_, spec, pts)          # c is lower on both: it dominates b, nothing else
    assert (d.label, d.by, d.n) == ("b", "c", 4)
    diff = per("b-away", 0) - per("c-away", 0)
    assert d.dx == pytest.approx(diff.mean()) and d.dx_half == pytest.approx(t * diff.std(ddof=1) / 2)
    md = pareto.markdown(spec, pts, [d], {}, {"interactive_force": "N", "human_effort_mean": "N"})
    assert "| b | 4 |" in md and "| no | c (x " in md and "| c | 4 |" in md and "| yes |  |" in md


@pytest.mark.slow
def test_the_report_draws_the_front_of_a_finished_study(finished, tmp_path):
    """The small study's two plans (b and c, as demonstrated on both axes) through assistlab report --study."""
    out = tmp_path / "out"
    shutil.copytree(finished, out)
    study = write(tmp_path, STUDY + '\n[pareto]\nx = { metric = "interactive_force", intent = "as-demonstrated" }\n'
                  'y = { metric = "human_effort_mean", intent = "as-demonstrated" }\n')
    assert main(["report", str(out), "--study", str(study)]) == 0
    md = (out / "report.md").read_text()
    assert "## Pareto front" in md
    ev = [r for r in rows(out) if r["stage"] == "evaluation"]
    means = {c: np.mean([np.mean([float(r["human_effort_mean"]) for r in ev if r["condition"] == c
                                  and r["participant"] == p]) for p in ("S01", "S02")]) for c in ("b", "c")}
    for c, m in means.items():
        line = next(s for s in md.splitlines() if s.startswith(f"| {c} | 2 |"))
        assert f"{m:.4g} ±" in line.split("|")[4]
    assert (out / "pareto.png").stat().st_size > 10_000


def test_two_conditions_of_one_plan_with_one_intent_are_refused_not_dropped():
    doc = copy.deepcopy(DOC)
    doc["conditions"].append({"name": "b2", "controller": "b"})
    with pytest.raises(InputError, match=r"s.toml: pareto: conditions 'b' and 'b2' are one plan with the same "
                                         r"intent 'as-demonstrated'"):
        parse_study(doc, "s.toml")


def test_domination_is_decided_on_the_participants_both_plans_have():
    """Plan b met by P1 only, where it is worse than c; over P1-P3 c's mean is higher: b does not dominate c."""
    spec = parse_study(DOC, "s.toml").plan.pareto
    table = {("P1", "b-away"): [(0.6, 0.0)], ("P1", "b"): [(0.0, 2.6)]}
    for p, (f, e) in {"P1": (0.5, 2.5), "P2": (0.9, 3.1), "P3": (1.0, 3.2)}.items():
        table[(p, "c-away")], table[(p, "c")] = [(f, 0.0)], [(0.0, e)]
    rows_ = _rows(table)
    pts = pareto.points(rows_, spec)
    assert pts["b"].x < pts["c"].x and pts["b"].y < pts["c"].y        # by their own means b looks better
    (d,) = pareto.dominations(rows_, spec, pts)                         # paired on P1: c is lower on both
    assert (d.label, d.by, d.n) == ("b", "c", 1)
    assert d.dx == pytest.approx(0.1) and d.dy == pytest.approx(0.1)
    assert pareto.front(pts, [d]) == ["c"]
    md = pareto.markdown(spec, {"c": pts["c"]}, [], {}, {})
    assert "Not on the front: b (no participant met both of the plan's conditions)." in md


def test_each_population_group_has_its_own_front():
    """Group g1 has c lower on both costs, group g2 b lower on effort and c on force: fronts c, and b and c."""
    spec = parse_study(DOC, "s.toml").plan.pareto
    table = {}
    costs = {"g1": {"b": (1.0, 3.0), "c": (0.5, 2.5)}, "g2": {"b": (1.0, 2.0), "c": (0.5, 2.5)}}
    for g, plans in costs.items():
        for p in (f"{g}-1", f"{g}-2"):
            for plan, (f, e) in plans.items():
                table[(p, f"{plan}-away")], table[(p, plan)] = [(f, 0.0)], [(0.0, e)]
    rows_ = [dict(r, group=r["participant"].split("-")[0]) for r in _rows(table)]
    fronts = pareto.group_fronts(rows_, spec)
    assert fronts == {"g1": (2, ["c"]), "g2": (2, ["b", "c"])}
    pts = pareto.points(rows_, spec)
    md = pareto.markdown(spec, pts, pareto.dominations(rows_, spec, pts), {}, {}, fronts)
    assert "| g1 | 2 | c | yes |" in md and "| g2 | 2 | b, c | no |" in md     # over all four: c dominates b
    assert pareto.group_fronts([dict(r, group="") for r in rows_], spec) == {}
