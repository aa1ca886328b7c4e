"""Shipped skills on their files' defaults, judged as a biomechanist would publish them: the
equations of motion met on the saved grid (50 points per element, between the collocation points)
to 1 % of the body weight, every held force ringing by at most 2 % of it, and a ballistic phase's
angular momentum about the centre of mass constant to 1e-6 relative. The judge is ocframe's
physics report, recomputed here from the saved trajectory by the model's own inverse dynamics
(an independent route: no transcription code), with q'' also taken as the slope of the saved q',
so that the residual is that of the motion ocframe returns, not of an acceleration of its own."""
from pathlib import Path

import numpy as np
import pytest

from ocframe import load_model, solve
from ocframe.model.physics import physics_report, residual

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"


def _judge(sol, model, drift=1e-6):
    weight = model.total_mass * model.gravity
    traj = sol.trajectory()
    forces = sol.extra.get("contact_forces", [])
    again = physics_report(model, traj, list(model.actuated_names), forces, sol.extra.get("point_forces"))
    assert again["eom_residual"]["max"] <= 0.01 * weight, again["eom_residual"]
    assert again["eom_residual"]["max"] == pytest.approx(sol.extra["physics"]["eom_residual"]["max"], rel=1e-9)
    # q'' = d(q')/dt by central differences inside each element (50 points each; the element ends,
    # where q'' may jump, and their neighbours left out)
    t, knots = np.asarray(traj["t"]), np.asarray(sol.knots)
    slope = dict(traj, qdd=np.gradient(np.asarray(traj["qd"]), t, axis=0))
    inner = np.min(np.abs(t[:, None] - knots[None, :]), axis=1) > 1.5 * np.diff(t).max()
    res, _ = residual(model, slope, list(model.actuated_names), forces)
    assert np.abs(res[inner]).max() <= 0.01 * weight, np.abs(res[inner]).max()
    for r in again["ringing"]:
        assert r["body_weights"] <= 0.02, r
    for f in again["flight"]:
        assert f["angular_momentum"]["relative_drift"] <= drift, f
    return again


@pytest.mark.slow
def test_the_giant_circle_on_its_defaults():
    """Radau d = 3 from 40 elements, the mesh rounds on the residual and the bar force's ringing
    (measured: 40 -> 69 elements, residual 5.57 N, ringing 6.4 N of 663 N; J = 3.13509)."""
    sol = solve(EXAMPLES / "giant-circle" / "giant.toml")
    assert sol.success
    rep = _judge(sol, load_model(EXAMPLES / "giant-circle" / "gymnast3.toml"))
    assert sol.extra["mesh_target"]["reached"]
    assert rep["ringing"]  # the bar force is judged: it is held at the points
    assert sol.objective == pytest.approx(3.13509, rel=1e-3)


@pytest.mark.slow
def test_the_somersault_on_its_defaults():
    """Radau d = 5, 40 elements, from the optimum's movement: the flight's angular momentum drifts
    by 3.3e-7 on the saved grid (Hermite-Simpson's N = 40 left 9.0e-4), J = 0.356477 under
    OpenBLAS's Haswell and Sandybridge kernels alike (from the hand-written postures: 0.600448 and
    0.356477)."""
    sol = solve(EXAMPLES / "somersault" / "somersault.toml")
    assert sol.success
    rep = _judge(sol, load_model(EXAMPLES / "somersault" / "gymnast-flight.toml"))
    assert sol.extra["mesh_target"]["reached"]
    assert len(rep["flight"]) == 1 and rep["flight"][0]["points"] > 1000
    assert sol.objective == pytest.approx(0.356477, rel=1e-3)


@pytest.mark.slow
def test_the_flyaway_on_its_defaults():
    """Radau d = 3 (d = 6 in the flight) in knots mode with the mesh rounds: the toe force just
    after the landing impact, which oscillated over the first elements (27 % of the body weight on
    12 of them), is resolved by the rounds' smaller elements there (measured: 2.0 %); the flight's
    angular momentum drifts by 4.4e-7 (1.9e-6 at degree 5); J = 0.228635 (measured: 66 -> 84
    elements, residual 5.15 N, ringing 12.1 N, the landing's elements graded)."""
    sol = solve(EXAMPLES / "flyaway" / "flyaway.toml")
    assert sol.success
    model = load_model(EXAMPLES / "flyaway" / "gymnast-flyaway.toml")
    judged = [_judge(part, model) for part in sol.phases]
    assert [len(r["flight"]) for r in judged] == [0, 1, 0]
    assert sol.extra["mesh_target"]["reached"]
    assert sol.objective == pytest.approx(0.228635, rel=1e-3)
