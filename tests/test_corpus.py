"""The fixes the regression corpus (corpus/) found, each on its own: equal torque bounds make the joint passive (and the summary says so), fixed phases that add up to the total duration."""
from __future__ import annotations

import types
from pathlib import Path

import pytest

from ocframe import load_problem, solve
from ocframe.cli import main

ROOT = Path(__file__).resolve().parents[1]
corpus = types.SimpleNamespace(CORPUS=ROOT / "corpus")


def _solve_cli(path, out, capsys, *extra):
    rc = main(["solve", str(path), "--no-plots", "--out", str(out), *extra])
    return rc, capsys.readouterr()


# ---- equal torque bounds: a passive joint ---------------------------------------------------------------
def test_equal_torque_bounds_make_the_joint_passive():
    """Dense mode holds the torque rows between the knots as well, where the torque is an
    interpolant: held as rows tau = 0 they outnumbered its variables ("too few degrees of
    freedom"). Fixed, the problem is the passive-grip giant circle's, to the iteration."""
    sol = solve(corpus.CORPUS / "giant-grip-bounds.toml", overrides={"mode": "dense", "N": 12})
    ref = solve(ROOT / "examples" / "giant-circle" / "giant.toml", overrides={"mode": "dense", "N": 12})
    assert sol.success and ref.success
    assert sol.objective == pytest.approx(ref.objective, rel=1e-6)
    assert any("grip" in w and "passive" in w for w in sol.extra["warnings"])
    tau = sol.trajectory(sol.grid())["tau"][:, 0]
    assert abs(tau).max() < 1e-9


def test_equal_torque_bounds_say_so_in_the_summary(tmp_path, capsys):
    rc, out = _solve_cli(corpus.CORPUS / "swing-equal-torque-bounds.toml", tmp_path, capsys)
    assert rc == 0
    assert "WARNING: torque bounds lower = upper on shoulder (torque 0 N m)" in out.out


# ---- fixed phases and a total duration ------------------------------------------------------------------
def test_total_duration_equal_to_fixed_phases():
    sol = solve(corpus.CORPUS / "total-duration-sum.toml")
    assert sol.success and sol.objective == pytest.approx(6.0, rel=1e-8)


def test_total_duration_not_the_fixed_phases_sum(tmp_path):
    bad = tmp_path / "p.toml"
    bad.write_text(f'extends = "{corpus.CORPUS / "total-duration-sum.toml"}"\nduration = 1.0001\n')
    with pytest.raises(Exception, match=r"p.toml: duration: the phases' fixed durations add up to 1 s"):
        load_problem(bad)
