"""Studies: validation, acquisition, resume, parallel runs, report."""

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from assistlab.trials.cli.main import main
from assistlab.trials.study.results import COLUMNS
from assistlab.trials.study.runner import run_study
from assistlab.trials.study.spec import load_study

STUDY = """
[study]
name = "t"
seed = 3

[[participants]]
id = "S01"
human = "leader"

[[participants]]
id = "S02"
human = "delayed"
params = { stiffness = 450.0 }

[acquisition]
states = 8

[[conditions]]
name = "b"
controller = "risk-neutral"

[[conditions]]
name = "c"
controller = "c"
theta = -0.001

[evaluation]
repetitions = 2
order = "latin-square"
practice = 1
"""


def write(tmp_path, text, name="study.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def rows(out):
    with open(out / "trials.csv", newline="") as fh:
        return list(csv.DictReader(fh))


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    """One uninterrupted run of STUDY, the ground truth for resume and workers."""
    tmp = tmp_path_factory.mktemp("study")
    out = tmp / "out"
    assert main(["study", str(write(tmp, STUDY)), "--out", str(out), "--no-record"]) == 0
    return out


@pytest.mark.parametrize("edit, message", [
    (('controller = "c"', 'controller = "risk-avers"'),
     "study.toml: conditions[1].controller: unknown controller 'risk-avers' (did you mean 'risk-averse'?)"),
    (('order = "latin-square"', 'order = "latin"'), "study.toml: evaluation.order: must be one of"),
    (('repetitions = 2', 'repetitions = 0'), "study.toml: evaluation.repetitions: must be an integer >= 1"),
    (('human = "delayed"', 'human = "delay"'), "study.toml: participants[1].human: unknown profile 'delay'"),
    (('seed = 3', 'seed = "x"'), "study.toml: study.seed: must be an integer >= 0"),
    (('states = 8', 'stats = 8'), "study.toml: acquisition.stats: unknown key (did you mean 'states'?)"),
    (('stiffness = 450.0', 'stifness = 450.0'), "study.toml: participants[1]: human 'delayed': unknown parameter"),
    (('[evaluation]', '[evaluation'), "study.toml: not valid TOML"),
    (('params = { stiffness = 450.0 }', 'params = { stiffness = 450.0 }\ndisagreement = "x"'),
     "study.toml: participants[1].disagreement: must be a list of segment tables"),
    (('params = { stiffness = 450.0 }', 'params = { stiffness = "x" }'),
     "study.toml: participants[1]: human 'delayed': stiffness must be a finite number"),
    (('states = 8', 'states = 8\nseed = 4'), "study.toml: acquisition.seed: unknown key"),
    (('states = 8', 'states = 100000'), "study.toml: acquisition.states: must be at most 200"),
])
def test_bad_study_file_exits_2_before_anything_runs(tmp_path, capsys, edit, message):
    path = write(tmp_path, STUDY.replace(*edit))
    out = tmp_path / "out"
    assert main(["study", str(path), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0], err
    assert not out.exists()


@pytest.mark.parametrize("text, message", [
    # top-level keys must come before the first [table] header in TOML
    ('participants = [1, 2]\n[study]\nname = "t"\nseed = 1\n[[conditions]]\nname = "b"\ncontroller = "b"\n',
     "study.toml: participants[0]: must be a table, got int 1"),
    ('conditions = [1]\n[study]\nname = "t"\nseed = 1\n[[participants]]\nid = "S"\nhuman = "leader"\n',
     "study.toml: conditions[0]: must be a table, got int 1"),
    ('acquisition = 5\n' + STUDY.replace("[acquisition]\nstates = 8\n", ""),
     "study.toml: acquisition: must be a table, got int 5"),
    ('evaluation = 3\n' + STUDY.split("[evaluation]")[0], "study.toml: evaluation: must be a table"),
    ('[study]\nname = "t"\nseed = 1\n[[participants]]\nid = "S"\nhuman = "operator"\nparams = { stiffness = 1.0 }\n'
     '[[conditions]]\nname = "b"\ncontroller = "b"\n',
     "study.toml: participants[0]: an operator participant takes no params"),
])
def test_sections_of_the_wrong_type_exit_2(tmp_path, capsys, text, message):
    out = tmp_path / "out"
    assert main(["study", str(write(tmp_path, text)), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0], err
    assert not out.exists()


def test_missing_study_file(tmp_path, capsys):
    assert main(["study", str(tmp_path / "nope.toml"), "--out", str(tmp_path / "o")]) == 2
    assert "no such file" in capsys.readouterr().err


def test_output_layout_and_rows(finished):
    r = rows(finished)
    assert list(r[0].keys()) == list(COLUMNS)
    phases = [x["phase"] for x in r]
    assert phases.count("acquisition") == 4 and phases.count("practice") == 2 and phases.count("evaluation") == 8
    manifest = json.loads((finished / "manifest.json").read_text())
    assert manifest["seed"] == 3 and len(manifest["study_sha256"]) == 64 and manifest["versions"]["numpy"]
    for x in r:
        folder = finished / x["path"]
        assert (folder / "trial.npz").is_file() and (folder / "metrics.json").is_file()
    for pid in ("S01", "S02"):
        assert (finished / "participants" / pid / "model.npz").is_file()
        assert (finished / "participants" / pid / "reference.npz").is_file()
    # run 2 is assisted by the risk-neutral controller on model_1, with disagreement
    run2 = [x for x in r if x["condition"] == "run2"]
    assert {x["controller"] for x in run2} == {"risk-neutral"}
    with np.load(finished / run2[0]["path"] / "trial.npz") as f:
        assert "gains" in f.files
        info = json.loads(str(f["info"]))
    assert info["human_params"]["segments"], "run 2 must carry disagreement segments"
    # conditions are counterbalanced: the two participants start with different conditions
    firsts = [next(x["condition"] for x in r if x["participant"] == p and x["phase"] == "evaluation")
              for p in ("S01", "S02")]
    assert firsts[0] != firsts[1]


def test_rerun_skips_everything(finished, capsys):
    before = (finished / "trials.csv").read_bytes()
    study = load_study(Path(finished).parent / "study.toml")
    summary = run_study(study, finished, record=False, progress=False)
    assert summary["ran"] == 0 and summary["skipped"] == summary["total"] == 14
    assert (finished / "trials.csv").read_bytes() == before


def test_changed_study_is_refused_without_restart(finished, tmp_path, capsys):
    changed = write(tmp_path, STUDY.replace("repetitions = 2", "repetitions = 3"))
    assert main(["study", str(changed), "--out", str(finished), "--no-record"]) == 2
    assert "different study file" in capsys.readouterr().err


def _same_results(a, b):
    ra = sorted(rows(a), key=lambda x: x["path"])
    rb = sorted(rows(b), key=lambda x: x["path"])
    assert ra == rb
    for x in ra:
        with np.load(a / x["path"] / "trial.npz") as fa, np.load(b / x["path"] / "trial.npz") as fb:
            for key in fa.files:
                np.testing.assert_array_equal(fa[key], fb[key])


def test_resume_after_a_crash_equals_uninterrupted(finished, tmp_path):
    """Kill a study with SIGINT part-way, then resume it: the results equal an uninterrupted run."""
    study = Path(finished).parent / "study.toml"
    out = tmp_path / "out"
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    proc = subprocess.Popen([sys.executable, "-m", "assistlab.trials.cli.main", "study", str(study), "--out", str(out),
                             "--no-record"], env=env, stderr=subprocess.PIPE, stdout=subprocess.PIPE)
    deadline = time.time() + 60
    while time.time() < deadline:
        if (out / "trials.csv").exists() and len(rows(out)) >= 6:
            break
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    done = len(rows(out))
    assert proc.returncode == 130 and "interrupted" in err.decode(), err.decode()
    assert 6 <= done < 14
    assert main(["study", str(study), "--out", str(out), "--no-record"]) == 0
    _same_results(finished, out)


def test_workers_give_identical_results(finished, tmp_path):
    """Recorded, in two spawned workers (after the parent recorded the acquisition)."""
    from assistlab.trials.recording.reader import read_recording

    study = Path(finished).parent / "study.toml"
    out = tmp_path / "out"
    assert main(["study", str(study), "--out", str(out), "--workers", "2"]) == 0
    _same_results(finished, out)
    recordings = sorted(out.rglob("*.rrd"))
    assert len(recordings) == len(rows(out))
    assert all(read_recording(path).complete for path in recordings)
    # spawned, not forked (assistlab.trials.study.runner._Pool: each worker starts clean, with its own recorder process)
    from assistlab.trials.study.runner import _Pool

    pool = _Pool(2, None)
    try:
        assert pool.executor._mp_context.get_start_method() == "spawn"
    finally:
        pool.close()


@pytest.mark.slow
def test_dask_local_cluster_gives_identical_results(finished, tmp_path):
    distributed = pytest.importorskip("distributed")
    study = load_study(Path(finished).parent / "study.toml")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        run_study(study, tmp_path / "out", scheduler=cluster.scheduler_address, record=False, progress=False)
    _same_results(finished, tmp_path / "out")


def test_report_tables_and_figures(finished, capsys):
    assert main(["report", str(finished)]) == 0
    text = capsys.readouterr().out
    assert "risk-neutral" in text and "risk-averse" in text
    md = (finished / "report.md").read_text()
    assert md.startswith("| condition | controller | human |")
    with open(finished / "report.csv", newline="") as fh:
        table = list(csv.DictReader(fh))
    # independent recomputation of one cell: mean human effort of risk-neutral for the leader
    r = [float(x["human_effort_mean"]) for x in rows(finished)
         if x["phase"] == "evaluation" and x["controller"] == "risk-neutral" and x["human"] == "leader"]
    cell = next(t for t in table if t["controller"] == "risk-neutral" and t["human"] == "leader")
    assert float(cell["human_effort_mean"]) == pytest.approx(np.mean(r))
    from scipy import stats
    half = stats.t.ppf(0.975, len(r) - 1) * np.std(r, ddof=1) / np.sqrt(len(r))
    assert float(cell["human_effort_mean_ci95"]) == pytest.approx(half)
    assert (finished / "boxplots.png").stat().st_size > 10_000


def test_theta_past_breakdown_is_named_and_fixing_it_keeps_the_acquisition(tmp_path, capsys):
    bad = write(tmp_path, STUDY.replace("theta = -0.001", "theta = -1e9"))
    out = tmp_path / "out"
    assert main(["study", str(bad), "--out", str(out), "--no-record"]) == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert "study.toml: conditions[1] (c) on participant S01's model: theta=-1e+09 breaks down" in err
    acquired = rows(out)
    assert {r["phase"] for r in acquired} == {"acquisition"} and len(acquired) == 4
    run1 = (out / acquired[0]["path"] / "trial.npz").read_bytes()
    # the fixed file is accepted without --restart: only a condition changed, no evaluation ran yet
    assert main(["study", str(write(tmp_path, STUDY)), "--out", str(out), "--no-record"]) == 0
    assert "keeping the acquisition" in capsys.readouterr().err
    after = rows(out)
    assert after[:4] == acquired and len(after) == 14
    assert (out / acquired[0]["path"] / "trial.npz").read_bytes() == run1


def test_bad_scheduler_writes_nothing(tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["study", str(write(tmp_path, STUDY)), "--out", str(out), "--scheduler", "tcp://127.0.0.1:1"]) == 2
    assert "cannot connect" in capsys.readouterr().err
    assert not out.exists()


def test_resume_after_sigkill_equals_uninterrupted(finished, tmp_path):
    """SIGKILL loses at most the trial in flight; resuming gives the uninterrupted results."""
    study = Path(finished).parent / "study.toml"
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "assistlab.trials.cli.main", "study", str(study), "--out", str(out),
                             "--no-record"], stderr=subprocess.DEVNULL, stdout=subprocess.DEVNULL)
    deadline = time.time() + 60
    while time.time() < deadline and not ((out / "trials.csv").exists() and len(rows(out)) >= 5):
        time.sleep(0.02)
    proc.kill()
    proc.wait(timeout=30)
    assert 5 <= len(rows(out)) < 14
    assert main(["study", str(study), "--out", str(out), "--no-record"]) == 0
    _same_results(finished, out)


def test_workers_above_4_per_cpu_exit_2_before_anything_is_written(tmp_path, capsys):
    from assistlab.trials.cli.main import build_parser
    cpus = len(os.sched_getaffinity(0))
    study, out = write(tmp_path, STUDY), tmp_path / "out"
    assert build_parser().parse_args(["study", str(study), "--out", str(out), "--workers", str(4 * cpus)]).workers \
        == 4 * cpus
    assert main(["study", str(study), "--out", str(out), "--workers", str(4 * cpus + 1)]) == 2
    assert capsys.readouterr().err == (f"assistlab study: error: argument --workers: at most {4 * cpus} "
                                       f"(4 per CPU, {cpus} CPU{'' if cpus == 1 else 's'} here), "
                                       f"got '{4 * cpus + 1}'\n")
    assert not out.exists()


def test_workers_limit_follows_the_cpus_the_process_may_use(tmp_path):
    # a process pinned to one CPU (as under taskset or a batch scheduler) may start 4 workers
    code = ("import os, sys; os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]}); "
            "from assistlab.trials.cli.main import main; sys.exit(main(sys.argv[1:]))")
    study = write(tmp_path, STUDY)
    proc = subprocess.run([sys.executable, "-c", code, "study", str(study), "--out", str(tmp_path / "out"),
                           "--workers", "5"], capture_output=True, text=True, timeout=120)
    assert (proc.returncode, proc.stderr) == \
        (2, "assistlab study: error: argument --workers: at most 4 (4 per CPU, 1 CPU here), got '5'\n")


@pytest.mark.skipif(not Path("/proc/self/task").is_dir(), reason="finds the workers through /proc")
def test_ctrl_c_while_spawned_workers_start_stops_cleanly(finished, tmp_path):
    """Ctrl-C to the whole process group (as a terminal sends it) just after the workers were
    spawned, while they still import: the study stops as interrupted, no worker traceback."""
    study = Path(finished).parent / "study.toml"
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "assistlab.trials.cli.main", "study", str(study), "--out", str(out),
                             "--no-record", "--workers", "2"], stderr=subprocess.PIPE, stdout=subprocess.PIPE,
                            start_new_session=True)
    children = Path(f"/proc/{proc.pid}/task/{proc.pid}/children")
    deadline = time.time() + 60
    while time.time() < deadline and proc.poll() is None:
        if len(children.read_text().split()) >= 2:   # the resource tracker and a worker at least
            break
        time.sleep(0.01)
    os.killpg(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    err = err.decode()
    assert proc.returncode == 130 and "interrupted" in err, err
    assert "Traceback" not in err and "internal error" not in err, err


def test_workers_with_a_scheduler_exit_2(finished, tmp_path, capsys):
    """--workers would be ignored on a Dask cluster: refused before anything is written."""
    study = Path(finished).parent / "study.toml"
    out = tmp_path / "out"
    for n in ("2", "1"):   # an explicit 1 too: it would be ignored all the same
        assert main(["study", str(study), "--out", str(out), "--workers", n, "--scheduler", "tcp://127.0.0.1:1"]) == 2
        assert "--workers and --scheduler: give one" in capsys.readouterr().err
        assert not out.exists()
