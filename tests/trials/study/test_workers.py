"""Parallel studies: spawned workers give the results of one process; their options are checked.

A Dask cluster's results: tests/trials/study/test_builtin_study_runs.py (the built-in study, reduced, with an
adaptive participant whose trials run in order).
"""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from small_study import STUDY, rows, same_results, write

from assistlab.trials.cli.main import main


@pytest.mark.slow
def test_workers_give_identical_results(finished, tmp_path):
    """Recorded, in two spawned workers (after the parent recorded the acquisition)."""
    from assistlab.trials.recording.reader import read_recording

    study = Path(finished).parent / "study.toml"
    out = tmp_path / "out"
    assert main(["study", str(study), "--out", str(out), "--workers", "2"]) == 0
    same_results(finished, out)
    recordings = sorted(out.rglob("*.rrd"))
    assert len(recordings) == len(rows(out))
    assert all(read_recording(path).complete for path in recordings)
    # spawned, not forked (assistlab.trials.study.workers.WorkerPool: each worker starts clean, with its own recorder process)
    from assistlab.trials.study.workers import WorkerPool

    pool = WorkerPool(2, None)
    try:
        assert pool.executor._mp_context.get_start_method() == "spawn"
    finally:
        pool.close()


@pytest.mark.slow
def test_bad_scheduler_writes_nothing(tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["study", str(write(tmp_path, STUDY)), "--out", str(out), "--scheduler", "tcp://127.0.0.1:1"]) == 2
    assert "cannot connect" in capsys.readouterr().err
    assert not out.exists()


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


@pytest.mark.slow
def test_workers_limit_follows_the_cpus_the_process_may_use(tmp_path):
    # a process pinned to one CPU (as under taskset or a batch scheduler) may start 4 workers
    code = ("import os, sys; os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]}); "
            "from assistlab.trials.cli.main import main; sys.exit(main(sys.argv[1:]))")
    study = write(tmp_path, STUDY)
    proc = subprocess.run([sys.executable, "-c", code, "study", str(study), "--out", str(tmp_path / "out"),
                           "--workers", "5"], capture_output=True, text=True, timeout=120)
    assert (proc.returncode, proc.stderr) == \
        (2, "assistlab study: error: argument --workers: at most 4 (4 per CPU, 1 CPU here), got '5'\n")


@pytest.mark.slow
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


def test_workers_with_a_scheduler_exit_2(tmp_path, capsys):
    """--workers would be ignored on a Dask cluster: refused before anything is written."""
    study = write(tmp_path, STUDY)
    out = tmp_path / "out"
    for n in ("2", "1"):   # an explicit 1 too: it would be ignored all the same
        assert main(["study", str(study), "--out", str(out), "--workers", n, "--scheduler", "tcp://127.0.0.1:1"]) == 2
        assert "--workers and --scheduler: give one" in capsys.readouterr().err
        assert not out.exists()
