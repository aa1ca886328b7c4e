"""Problem files that extend another (ocframe/problem/files.py): a path the base file gives -- its
model, its [guess] from, a plugin option ``file`` (tracking's record), a phase's model -- is read
relative to the base file, wherever the extending file lies; the extending file's own paths
relative to itself."""
from __future__ import annotations

import math
import shutil
from pathlib import Path

import numpy as np
import pytest

from ocframe import load_problem, solve
from ocframe.problem.files import read_merged

DATA = Path(__file__).resolve().parent / "data"


def _record(path):
    """A pendulum's swing as a CSV record (t, q_swing in rad)."""
    t = np.linspace(0.0, 1.5, 151)
    q = -math.pi / 2 + 1.2 * np.sin(math.pi * t / 1.5) ** 2
    path.write_text("t,q_swing\n" + "\n".join(f"{a:.9f},{b:.9f}" for a, b in zip(t, q)) + "\n")


def _base(tmp_path, guess=""):
    """base/track.toml: the pendulum (base/models/) tracking base/rec.csv, with ``guess`` as [guess]."""
    base = tmp_path / "base"
    (base / "models").mkdir(parents=True)
    shutil.copy(DATA / "pendulum.toml", base / "models" / "pendulum.toml")
    _record(base / "rec.csv")
    (base / "track.toml").write_text(f"""
model = "models/pendulum.toml"
duration = 1.5
[parameters]
N = 8
[parameterization]
plugin = "spline-c3"
N = "$N"
[cost]
plugin = "tracking"
file = "rec.csv"
[guess]
{guess}
""")
    return base


def _extending(tmp_path, base, text=""):
    """elsewhere/deeper/ext.toml, extending base/track.toml from another folder."""
    where = tmp_path / "elsewhere" / "deeper"
    where.mkdir(parents=True)
    ext = where / "ext.toml"
    ext.write_text(f'extends = "../../{base.name}/track.toml"\n{text}')
    return ext


def test_base_paths_are_relative_to_the_base_file(tmp_path):
    """Model, the tracking record and [guess] from, all given by the base file, are found beside it
    (were: the record and the saved solution looked for beside the extending file)."""
    base = _base(tmp_path, 'initial = [-1.5]\nfinal = [-1.5]')
    first = solve(base / "track.toml")
    assert first.success
    first.save(base / "prev")
    (base / "track.toml").write_text((base / "track.toml").read_text().replace(
        'initial = [-1.5]\nfinal = [-1.5]', 'from = "prev"'))
    ext = _extending(tmp_path, base, "[parameters]\nN = 8\n")

    problem = load_problem(ext)
    assert problem.model_path == (base / "models" / "pendulum.toml").resolve()
    assert Path(problem.guess["from"]) == (base / "prev").resolve()
    assert Path(problem.cost.options["file"]) == (base / "rec.csv").resolve()

    sol = solve(ext)  # the base's own problem from its own optimum
    assert sol.success and sol.objective == pytest.approx(first.objective, rel=1e-6, abs=1e-10)
    assert sol.iterations <= 5


def test_extending_file_paths_stay_its_own(tmp_path):
    """A table the extending file gives is read relative to the extending file; a path given as a
    parameter is left to the parameter's value."""
    base = _base(tmp_path, 'initial = [-1.5]\nfinal = [-1.5]')
    ext = _extending(tmp_path, base, '[cost]\nplugin = "tracking"\nfile = "mine.csv"\n')
    _record(ext.parent / "mine.csv")
    merged = read_merged(ext.resolve(), (ext.resolve(),))
    assert merged["cost"]["file"] == "mine.csv"  # the extending file's: resolved later from its folder
    assert merged["model"] == str((base / "models" / "pendulum.toml").resolve())
    assert solve(ext).success

    (base / "track.toml").write_text((base / "track.toml").read_text().replace(
        'file = "rec.csv"', 'file = "$record"').replace("N = 8\n[param", "N = 8\nrecord = \"x.csv\"\n[param"))
    merged = read_merged(ext.resolve(), (ext.resolve(),))
    assert merged["parameters"]["record"] == "x.csv"


def test_nested_and_phase_paths(tmp_path):
    """A ``file`` in a table nested in a plugin's (``with = { plugin, file }``), each of the base's
    [[constraints]], and a phase's model and [guess] from are rebased too; a multi-phase base extended
    from another folder solves."""
    base = tmp_path / "base"
    (base / "models").mkdir(parents=True)
    shutil.copy(DATA / "rotor.toml", base / "models" / "rotor.toml")
    text = (DATA / "double_integrator_phases.toml").read_text().replace('model = "rotor.toml"',
                                                                        'model = "models/rotor.toml"')
    text = text.replace('name = "second"\n', 'name = "second"\nmodel = "models/rotor.toml"\n')
    (base / "track.toml").write_text(text)
    ext = _extending(tmp_path, base, "[parameters]\nt1 = 0.5\n")
    merged = read_merged(ext.resolve(), (ext.resolve(),))
    assert merged["model"] == merged["phases"][1]["model"] == str((base / "models" / "rotor.toml").resolve())
    sol = solve(ext)
    assert sol.success and sol.objective == pytest.approx(6.0, rel=1e-8)

    from ocframe.problem.files import rebased

    data = {"cost": {"plugin": "marker-tracking", "file": "t.c3d", "with": {"plugin": "tracking", "file": "r.csv"}},
            "constraints": [{"plugin": "x", "file": "c.csv"}],
            "phases": [{"name": "a", "guess": {"from": "sol", "initial": [0.0]}, "cost": {"file": "$f"}}]}
    out = rebased(data, tmp_path)
    assert out["cost"]["file"] == str(tmp_path / "t.c3d") and out["cost"]["with"]["file"] == str(tmp_path / "r.csv")
    assert out["constraints"][0]["file"] == str(tmp_path / "c.csv")
    assert out["phases"][0]["guess"] == {"from": str(tmp_path / "sol"), "initial": [0.0]}
    assert out["phases"][0]["cost"]["file"] == "$f"
    assert rebased(out, tmp_path / "other") == out  # absolute paths stay
    assert data["cost"]["file"] == "t.c3d"  # the input is not changed
