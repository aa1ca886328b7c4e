"""The back-somersault flight example (examples/somersault/, docs/somersault.md), solved small
(N = 20 elements, alpha = 1, with mesh refinement holding the equations-of-motion residual between
the collocation points to 20 N m: about 12 s here) and checked against its boundary conditions
and, independently of ocframe's physics report, against ballistic flight: the whole-body centre
of mass on the parabola of its take-off position and velocity, the angular momentum about it
constant. Without the mesh refinement the checks depend on the local optimum's use of the
collocation error: one optimum (J = 0.5933, 157 N m residual) left the centre of mass 2.5 cm off
its parabola at the collocation points."""
import math
from pathlib import Path

import numpy as np
import pytest
from conftest import collocation_times

from ocframe import load_model, load_problem, solve

HERE = Path(__file__).resolve().parent.parent / "examples" / "somersault"
N = 20
RESIDUAL_TOL = 20.0  # N m


@pytest.fixture(scope="module")
def flight():
    problem = load_problem(HERE / "somersault.toml", {"alpha": 1.0, "N": N})
    problem.solver["residual_tol"] = RESIDUAL_TOL
    sol = solve(problem)
    return sol, load_model(HERE / "gymnast-flight.toml")


def test_solves_with_a_free_flight_time(flight):
    sol, _ = flight
    assert sol.success and sol.status == 0, sol.status_msg
    lo, hi = load_problem(HERE / "somersault.toml").duration_bounds
    assert lo <= sol.duration <= hi
    rounds = sol.extra["mesh_refinement"]
    assert rounds[0]["elements"] == N and rounds[-1]["max_residual"] <= RESIDUAL_TOL
    assert len(sol.knots) == rounds[-1]["elements"] + 1
    assert sol.knots[0] == 0.0 and math.isclose(sol.knots[-1], sol.duration, rel_tol=1e-12)


def test_one_full_backward_turn_and_landing(flight):
    sol, model = flight
    tr = sol.trajectory(np.array([0.0, sol.duration]))
    q, qd = tr["q"], tr["qd"]
    ia = model.joint_names.index("root_angle")
    assert abs(q[0, ia] - math.radians(-90.0)) < 1e-6  # upright at take-off
    assert abs(q[1, ia] - q[0, ia] - 2 * math.pi) < 1e-6  # one full turn, counter-clockwise
    toe = model.point("toe", q)
    assert np.all(np.abs(toe[0]) < 1e-6)  # take-off from the toes at (0, 0)
    assert abs(toe[1, 1]) < 1e-6  # landing: the toes at floor height
    # Take-off within its bounds: CoM upward at most 4.5 m/s, trunk spin at most 4 rad/s.
    _, v = model.point("com", q, qd)
    assert -1e-6 <= v[0, 1] <= 4.5 + 1e-6 and abs(v[0, 0]) <= 1.5 + 1e-6
    assert -1e-6 <= qd[0, ia] <= 4.0 + 1e-6
    # A tuck emerges: the hips flex well beyond the take-off and landing ranges (<= 45 deg).
    hip = np.degrees(sol.trajectory(collocation_times(sol))["q"][:, model.joint_names.index("hip")])
    assert hip.max() > 90.0


def test_centre_of_mass_flies_the_parabola(flight):
    """c(t) = c(0) + c'(0) t - g t^2 / 2 e_y at every collocation point. Collocation holds the
    root's equations (m c'' = -m g e_y) there exactly, but c(q) is nonlinear in q: the integration
    error of Hermite-Simpson remains. Measured from N = 20 with the residual held to 20 N m (29
    elements, J = 0.5994): 2.7e-3 m (worst over the 59 points) and 5.1e-3 m/s, against a rise of
    the centre of mass of about 1 m and a take-off speed of 4.5 m/s; the bounds are about 4x and
    6x those (earlier, J = 0.3565 at N = 20 with a 26 N m residual: 2.6e-3 m, 9.4e-3 m/s)."""
    sol, model = flight
    t = collocation_times(sol)
    tr = sol.trajectory(t)
    c, v = model.point("com", tr["q"], tr["qd"])
    ballistic = c[0] + v[0] * t[:, None] + 0.5 * np.array([0.0, -model.gravity]) * t[:, None] ** 2
    assert np.abs(c - ballistic).max() < 1e-2
    # the velocity too: c'(t) = c'(0) - g t e_y
    vb = v[0] + np.array([0.0, -model.gravity]) * t[:, None]
    assert np.abs(v - vb).max() < 3e-2


def test_angular_momentum_is_constant_at_the_element_ends(flight):
    """H = model.momentum(q, q')[:, 2] about the centre of mass at the element ends. Its drift
    falls about like h^4 there (relative 2.1e-5 and 1.4e-6 at N = 40 and 80 in one optimum of the
    resolution study, docs/somersault.md); measured here (the fixture's 29 elements, H = 63.35
    kg m^2/s): 6.7e-4. The bound 3e-3 is about 4.5x that, far below what a wrong momentum would
    give (a torque of 1 N m acting on the whole body for the 0.92 s flight changes H by
    0.9 kg m^2/s, 1.4e-2 of H = 63.35 kg m^2/s)."""
    sol, model = flight
    tr = sol.trajectory(np.asarray(sol.knots, float))
    H = model.momentum(tr["q"], tr["qd"])[:, 2]
    assert H.min() > 0  # counter-clockwise: a backward somersault facing +x
    drift = (H.max() - H.min()) / np.abs(H).max()
    assert drift < 3e-3, drift
    # ocframe's physics report says the same on the saved grid (a coarser measure: qd between
    # the collocation points is the quadratic interpolant).
    phys = sol.extra["physics"]["flight"]
    assert len(phys) == 1 and math.isclose(phys[0]["angular_momentum"]["mean"], H.mean(), rel_tol=1e-2)
