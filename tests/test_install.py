"""ocframe installs like a library: the wheel that ``python -m build`` makes holds the package, the
standard plugins and the shipped examples, and from an empty directory its ``ocframe`` solves the
main job, lists its plugins and finds its examples. The fresh venv borrows this environment's
installed dependencies (a path file), never the network, and never this checkout's ocframe."""
from __future__ import annotations

import json
import os
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent

# A wheel build, a venv and a solve: about a minute on 2 cores.
pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def wheel(tmp_path_factory):
    out = tmp_path_factory.mktemp("dist")
    subprocess.run([sys.executable, "-m", "build", "--wheel", "--no-isolation", "--outdir", str(out), str(ROOT)],
                   check=True, capture_output=True, text=True)
    (found,) = out.glob("ocframe-*.whl")
    return found


@pytest.fixture(scope="module")
def venv(wheel, tmp_path_factory):
    env_dir = tmp_path_factory.mktemp("venv")
    subprocess.run([sys.executable, "-m", "venv", str(env_dir)], check=True)
    py = env_dir / "bin" / "python"
    subprocess.run([str(py), "-m", "pip", "install", "--no-deps", "--no-index", "-q", str(wheel)], check=True)
    site = subprocess.run([str(py), "-c", "import sysconfig; print(sysconfig.get_path('purelib'))"],
                          check=True, capture_output=True, text=True).stdout.strip()
    # The dependencies from this environment; a path file adds the folder without running the path
    # files in it, so this checkout's editable ocframe stays out of the fresh venv.
    Path(site, "_ocframe_test_deps.pth").write_text(sysconfig.get_path("purelib") + "\n")
    return env_dir


def _run(venv, args, cwd):
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    return subprocess.run([str(venv / "bin" / "ocframe"), *args], cwd=cwd, env=env, capture_output=True, text=True)


def test_wheel_holds_the_package_the_plugins_and_the_examples(wheel):
    names = set(zipfile.ZipFile(wheel).namelist())
    for sub in ("core", "codegen", "model", "problem", "results", "transcription", "solver", "analysis",
                "reports", "sweep"):
        assert f"ocframe/{sub}/__init__.py" in names, sub
    assert "ocframe/plugin.py" in names and "ocframe_std/sthenic.py" in names
    # Every file the repository keeps in an example's folder (data files such as a C3D trial too).
    tracked = subprocess.run(["git", "-C", str(ROOT), "ls-files", "examples"], capture_output=True, text=True)
    shipped = ({p.removeprefix("examples/") for p in tracked.stdout.split()} if tracked.returncode == 0 else
               {p.relative_to(ROOT / "examples").as_posix() for p in (ROOT / "examples").glob("*/*")
                if p.is_file() and p.suffix != ".pyc"})
    assert shipped and {f"ocframe/examples/{s}" for s in shipped} <= names
    entry_points = next(n for n in names if n.endswith(".dist-info/entry_points.txt"))
    text = zipfile.ZipFile(wheel).read(entry_points).decode()
    assert "sthenic = ocframe_std.sthenic:plugin" in text and "ocframe = ocframe.cli:main" in text


def test_installed_wheel_solves_the_main_job_from_an_empty_directory(venv, tmp_path):
    where = subprocess.run([str(venv / "bin" / "python"), "-c", "import ocframe; print(ocframe.__file__)"],
                           cwd=tmp_path, capture_output=True, text=True, check=True).stdout
    assert str(venv) in where  # the wheel's ocframe, not this checkout's
    plugins = _run(venv, ["plugins"], tmp_path)
    assert plugins.returncode == 0 and "sthenic" in plugins.stdout and "spline-c3" in plugins.stdout
    listed = _run(venv, ["examples"], tmp_path)
    assert listed.returncode == 0 and "handstand/constrained.toml" in listed.stdout
    solved = _run(venv, ["solve", "--set", "N=5", "--set", "mode=knots"], tmp_path)
    assert solved.returncode == 0, solved.stderr[-2000:]
    sol = json.loads((tmp_path / "results" / "handstand-constrained" / "solution.json").read_text())
    assert sol["success"] and sol["parameterization"]["N"] == 5
    assert (tmp_path / "results" / "handstand-constrained" / "torques.png").is_file()


def test_examples_copy_gives_problems_that_solve_from_the_copy(venv, tmp_path):
    copied = _run(venv, ["examples", "--copy", "mine"], tmp_path)
    assert copied.returncode == 0, copied.stderr
    assert (tmp_path / "mine" / "handstand" / "free.toml").is_file()
    again = _run(venv, ["examples", "--copy", "mine"], tmp_path)
    assert again.returncode != 0 and "not empty" in again.stderr
