"""The installed distribution: one top-level import name, immune to a researcher's own folders.

A wheel is built from this checkout and installed, not editable, into a fresh
virtual environment.  Its dependencies come from the test environment through
a ``.pth`` line (installing them again would only test the package index).
"""

from __future__ import annotations

import os
import subprocess
import sys
import sysconfig
import tomllib
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
FOLDERS = ("app", "controllers", "models", "trials")


def test_every_package_folder_is_listed_in_pyproject():
    listed = set(tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"])
    found = {"assistlab." + ".".join(p.parent.relative_to(ROOT).parts)
             for folder in FOLDERS for p in (ROOT / folder).rglob("__init__.py")}
    assert found == listed, f"missing from pyproject: {sorted(found - listed)}; listed but absent: {sorted(listed - found)}"


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    """(python, assistlab script) of a fresh venv holding the built wheel alone."""
    tmp = tmp_path_factory.mktemp("wheel")
    subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "-w", str(tmp / "dist"), str(ROOT)],
                   check=True, capture_output=True, timeout=600)
    wheel = next((tmp / "dist").glob("assistlab-*.whl"))
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(tmp / "venv")], check=True, timeout=120)
    venv_python = tmp / "venv" / "bin" / "python"
    purelib = subprocess.run([str(venv_python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                             check=True, capture_output=True, text=True).stdout.strip()
    with zipfile.ZipFile(wheel) as zf:       # a wheel is a zip: installing it is unpacking it into purelib
        zf.extractall(purelib)
    # the dependencies of the test environment, as a plain path (no .pth of it is processed)
    Path(purelib, "deps.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    script = tmp / "venv" / "bin" / "assistlab"
    script.write_text(f"#!{venv_python}\nimport sys\nfrom assistlab.trials.cli.main import main\nsys.exit(main())\n")
    script.chmod(0o755)
    return wheel, venv_python, script


@pytest.fixture
def shadowing_folder(tmp_path):
    """A researcher's analysis folder with packages named like ours, each of which fails on import."""
    for name in FOLDERS:
        (tmp_path / name).mkdir()
        (tmp_path / name / "__init__.py").write_text(f"raise ImportError('the {name} of the current folder')\n")
        (tmp_path / name / "errors.py").write_text("")
    return tmp_path


@pytest.mark.slow
def test_the_wheel_installs_one_top_level_name(installed):
    wheel, _, _ = installed
    with zipfile.ZipFile(wheel) as zf:
        names = zf.namelist()
        top = next(n for n in names if n.endswith(".dist-info/top_level.txt"))
        assert zf.read(top).decode().split() == ["assistlab"]
    assert {n.split("/")[0] for n in names} == {"assistlab", wheel.name.split("-")[0] + "-" + wheel.name.split("-")[1]
                                                + ".dist-info"}


@pytest.mark.slow
def test_imports_from_a_folder_with_its_own_models_app_trials_controllers(installed, shadowing_folder):
    _, python, _ = installed
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    code = ("import assistlab.controllers, assistlab.models, assistlab.app.world, assistlab.trials; "
            "from assistlab.trials import run_trial; import sys; "
            "print(assistlab.controllers.__file__); print('models' in sys.modules)")
    out = subprocess.run([str(python), "-c", code], cwd=shadowing_folder, env=env, capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    path, shadow_loaded = out.stdout.split()
    assert "site-packages" in path and str(ROOT) not in path
    assert shadow_loaded == "False"


@pytest.mark.slow
def test_the_installed_demo_runs_from_such_a_folder(installed, shadowing_folder):
    _, _, script = installed
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    env.update(SDL_VIDEODRIVER="dummy", SDL_AUDIODRIVER="dummy", MPLBACKEND="Agg")
    out = subprocess.run([str(script), "demo", "--out", "demo-out"], cwd=shadowing_folder, env=env,
                         capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-2000:]
    assert (shadowing_folder / "demo-out" / "trials.csv").stat().st_size > 0

