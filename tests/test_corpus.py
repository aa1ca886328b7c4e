"""The fixes the regression corpus (corpus/) found, each on its own: equal torque bounds make the joint passive (and the summary says so), fixed phases that add up to the total duration, a guess from a solution of another model of the same body."""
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


# ---- a guess from another model of the same body ---------------------------------------------------------
def test_guess_across_fixed_and_floating_roots(tmp_path):
    fixed = solve(corpus.CORPUS / "handstand-collocation.toml")
    floating = solve(corpus.CORPUS / "handstand-floating.toml")
    fixed.save(tmp_path / "fixed")
    floating.save(tmp_path / "floating")
    one = solve(corpus.CORPUS / "handstand-floating-from-fixed.toml", overrides={"start": str(tmp_path / "fixed")})
    other = solve(corpus.CORPUS / "handstand-fixed-from-floating.toml", overrides={"start": str(tmp_path / "floating")})
    # The fixed-root optimum is a point of the floating problem (its root held where the fixed one is)...
    assert one.success and one.objective == pytest.approx(fixed.objective, rel=1e-6)
    assert one.iterations < 30
    # ...and the floating one's joints a start of the fixed problem that reaches it.
    assert other.success and other.objective == pytest.approx(floating.objective, rel=1e-6)


def test_guess_from_other_model_lacking_coordinates(tmp_path):
    """A coordinate the solution lacks and cannot be placed by kinematics needs the file's postures."""
    sol = solve(ROOT / "tests" / "data" / "double_integrator.toml")
    sol.save(tmp_path / "rotor")
    p = tmp_path / "p.toml"
    p.write_text(f'extends = "{corpus.CORPUS / "swing-up-equal-range.toml"}"\n[guess]\nfrom = "rotor"\n')
    with pytest.raises(Exception, match=r"\[guess\] from rotor: .* shoulder, elbow are not in it.*give \[guess\] initial"):
        solve(p)
