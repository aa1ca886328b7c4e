"""Shipped skills on their files' defaults, judged as a biomechanist would publish them: the
equations of motion met on the saved grid (50 points per element, between the collocation points)
to 1 % of the body weight, every held force ringing by at most 2 % of it, and a ballistic phase's
angular momentum about the centre of mass constant to 1e-6 relative. The judge is ocframe's
physics report, recomputed here from the saved trajectory by the model's own inverse dynamics
(an independent route: no transcription code)."""
from pathlib import Path

import pytest

from ocframe import load_model, solve
from ocframe.model.physics import physics_report

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"


def _judge(sol, model, drift=1e-6):
    weight = model.total_mass * model.gravity
    traj = sol.trajectory()
    forces = sol.extra.get("contact_forces", [])
    again = physics_report(model, traj, list(model.actuated_names), forces, sol.extra.get("point_forces"))
    assert again["eom_residual"]["max"] <= 0.01 * weight, again["eom_residual"]
    assert again["eom_residual"]["max"] == pytest.approx(sol.extra["physics"]["eom_residual"]["max"], rel=1e-9)
    for r in again["ringing"]:
        assert r["body_weights"] <= 0.02, r
    for f in again["flight"]:
        assert f["angular_momentum"]["relative_drift"] <= drift, f
    return again


@pytest.mark.slow
def test_the_giant_circle_on_its_defaults():
    """Radau d = 3 from 40 elements, the mesh rounds on the residual and the bar force's ringing
    (measured: 40 -> 58 elements, residual 2.83 N, ringing 9.9 N of 663 N; J = 3.13486)."""
    sol = solve(EXAMPLES / "giant-circle" / "giant.toml")
    assert sol.success
    rep = _judge(sol, load_model(EXAMPLES / "giant-circle" / "gymnast3.toml"))
    assert sol.extra["mesh_target"]["reached"]
    assert rep["ringing"]  # the bar force is judged: it is held at the points
    assert sol.objective == pytest.approx(3.13486, rel=1e-3)


@pytest.mark.slow
def test_the_somersault_on_its_defaults():
    """Radau d = 5, 40 elements: the flight's angular momentum drifts by 3.3e-7 on the saved grid
    (Hermite-Simpson's N = 40 left 9.0e-4), J = 0.383286 under OpenBLAS's Haswell and Sandybridge
    kernels alike (at N = 36 the two reached 0.356477 and 0.383286)."""
    sol = solve(EXAMPLES / "somersault" / "somersault.toml")
    assert sol.success
    rep = _judge(sol, load_model(EXAMPLES / "somersault" / "gymnast-flight.toml"))
    assert sol.extra["mesh_target"]["reached"]
    assert len(rep["flight"]) == 1 and rep["flight"][0]["points"] > 1000
    assert sol.objective == pytest.approx(0.383286, rel=1e-3)


@pytest.mark.slow
def test_the_flyaway_on_its_defaults():
    """Radau d = 3 (d = 6 in the flight) in knots mode with the mesh rounds: the toe force just
    after the landing impact, which oscillated over the first elements (27 % of the body weight on
    12 of them), is resolved by the rounds' smaller elements there (measured: 2.0 %); the flight's
    angular momentum drifts by 2.7e-7 (1.9e-6 at degree 5); J = 0.228662."""
    sol = solve(EXAMPLES / "flyaway" / "flyaway.toml")
    assert sol.success
    model = load_model(EXAMPLES / "flyaway" / "gymnast-flyaway.toml")
    judged = [_judge(part, model) for part in sol.phases]
    assert [len(r["flight"]) for r in judged] == [0, 1, 0]
    assert sol.extra["mesh_target"]["reached"]
    assert sol.objective == pytest.approx(0.228662, rel=1e-3)
