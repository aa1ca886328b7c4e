"""The standing back somersault as four phases (examples/back-tuck/, docs/back-tuck.md): push
(heel and toe on the floor), toes (the toe alone), flight, landing after an impact. Solved small
(fewer elements per phase than the file's, except in flight) and checked, independently of
ocframe's own reports, against

* the durations' bounds and one backward turn between take-off and the stop;
* the physics of each phase: in flight the angular momentum about the centre of mass is
  constant; in the stances the contact forces push (normal forces >= 0) and stay within the
  friction cone of the foot, on the saved grid;
* the impact: the jump of q' satisfies the impulse-momentum balance M (q'+ - q'-) = J_c^T Lambda
  with the reported impulse, and the held points (toe, heel) are at rest just after;
* the take-off and the stop: the feet leave the floor at rest, their forces zero, and are at
  rest at the stop.
"""
import math
from pathlib import Path

import numpy as np
import pytest
from conftest import phase

from ocframe import load_model, load_problem, solve

HERE = Path(__file__).resolve().parent.parent / "examples" / "back-tuck"
OVER = {"N_push": 6, "N_toes": 3, "N_flight": 30, "N_landing": 5}
STANCES = {"push": ("toe", "heel"), "toes": ("toe",), "landing": ("toe", "heel")}  # the points each holds


@pytest.fixture(scope="module")
def tuck():
    sol = solve(HERE / "back-tuck.toml", overrides=OVER)
    return sol, load_model(HERE / "gymnast-tuck.toml"), load_problem(HERE / "back-tuck.toml", OVER)


def test_solves_with_every_duration_free_within_its_bounds(tuck):
    sol, _, pp = tuck
    assert sol.success and sol.status == 0, sol.status_msg
    assert [p.extra["phase"]["name"] for p in sol.phases] == ["push", "toes", "flight", "landing"]
    assert [p.extra["phase"]["transition"] for p in sol.phases] == ["start", "continuous", "continuous", "impact"]
    for p, ph in zip(sol.phases, pp.phases):
        lo, hi = ph.problem.duration_bounds
        # within Ipopt's bound relaxation (1e-8 max(1, |bound|): the toes phase ends on its 0.04 s)
        assert lo - 1e-7 * max(1.0, lo) <= p.duration <= hi + 1e-7 * max(1.0, hi), (ph.name, p.duration, lo, hi)
    assert math.isclose(sol.duration, sum(p.duration for p in sol.phases), rel_tol=1e-12)


def _ends(p):
    tr = p.trajectory(np.array([0.0, p.duration]))
    return tr["q"], tr["qd"]


def test_one_backward_turn_from_standing_to_a_stop(tuck):
    sol, model, _ = tuck
    ia = model.joint_names.index("root_angle")
    (q0, qd0), (q1, qd1) = _ends(sol.phases[0]), _ends(sol.phases[-1])
    turn = math.degrees(q1[1, ia] - q0[0, ia])
    assert 330.0 < turn < 390.0, turn  # one counter-clockwise (backward) turn, upright at both ends
    assert np.abs(qd0[0]).max() < 1e-6  # at rest at the start
    joints = [model.joint_names.index(j) for j in ("shoulder", "hip", "knee", "ankle")]
    assert np.abs(qd1[1, joints]).max() < 1e-6  # the joints at rest at the stop
    # balanced at the stop: the centre of mass over the foot, between heel and toe
    c = model.point("com", q1[1:])[0]
    heel, toe = model.point("heel", q1[1:])[0], model.point("toe", q1[1:])[0]
    assert heel[0] - 1e-6 <= c[0] <= toe[0] + 1e-6
    assert abs(heel[1]) < 1e-6 and abs(toe[1]) < 1e-6
    # it flies: the feet leave the floor
    fl = phase(sol, "flight").trajectory()
    assert model.point("toe", fl["q"])[:, 1].max() > 0.3


def test_angular_momentum_is_constant_in_flight(tuck):
    """H about the centre of mass at the flight's element ends. Measured at the test's N (30 in
    flight, the file's): 5.7e-3 of H = 67.8 kg m^2/s over the 0.51 s flight (6.7e-3 at the file's
    N, 1.1e-2 there on the saved grid). At N_flight = 24 it was 1.5e-2, too close to the bound;
    in the file's first, flat-footed version, N_flight = 12 let the optimizer exploit the
    collocation error (drift 0.64). The bound 2e-2 is 3.5 times the measured drift; a torque of
    2 N m on the whole body over the flight would change H by 1.5 %."""
    sol, model, _ = tuck
    fl = phase(sol, "flight")
    tr = fl.trajectory(np.asarray(fl.knots, float))
    H = model.momentum(tr["q"], tr["qd"])[:, 2]
    assert H.min() > 0  # counter-clockwise: backward, facing +x
    drift = (H.max() - H.min()) / np.abs(H).max()
    assert drift < 2e-2, drift
    # no contact force in flight; ocframe's report finds the whole phase a flight stretch
    assert not fl.extra.get("contact_forces")
    phys = fl.extra["physics"]["flight"]
    assert len(phys) == 1 and math.isclose(phys[0]["angular_momentum"]["mean"], H.mean(), rel_tol=2e-2)


@pytest.mark.parametrize("name", list(STANCES))
def test_stance_forces_push_and_stay_in_the_friction_cone(tuck, name):
    """On the saved grid (50 points per element), not only at the constraint points; the normal
    forces of the points the stance holds (the toes phase holds the toe only)."""
    sol, _, pp = tuck
    p = phase(sol, name)
    tr = p.trajectory()
    f = pp.parameters["friction"]
    weight = 67.588 * 9.81
    ny = sum(tr[f"F_y_{pt}"] for pt in STANCES[name])
    tol = 1e-3 * weight
    assert all(tr[f"F_y_{pt}"].min() >= -tol for pt in STANCES[name])
    assert np.all(np.abs(tr["F_x_toe"]) <= f * ny + tol)
    assert ny.max() > weight  # the floor carries the body (and more: the push and the stop)
    # ocframe's own physics report agrees (its smallest normal force is this grid's)
    (c,) = p.extra["physics"]["contacts"]
    assert c["ok"] and c["friction"] == f
    assert c["min_normal"]["value"] == pytest.approx(min(tr[f"F_y_{pt}"].min() for pt in STANCES[name]), abs=1e-6)


def test_impact_is_plastic_and_balances_momentum(tuck):
    sol, model, _ = tuck
    fl, land = phase(sol, "flight"), phase(sol, "landing")
    qm, qdm = (a[1] for a in _ends(fl))
    qp, qdp = (a[0] for a in _ends(land))
    np.testing.assert_allclose(qp, qm, atol=1e-8)  # q continuous
    imp = land.extra["phase"]["impulse"]
    assert set(imp) == {"x_toe", "y_toe", "y_heel"}
    assert imp["y_toe"] >= -1e-8 and imp["y_heel"] >= -1e-8  # the floor only pushes
    f = sol.parameters["friction"]
    assert abs(imp["x_toe"]) <= f * (imp["y_toe"] + imp["y_heel"]) + 1e-6
    # M (q'+ - q'-) = J_toe^T (Lx, Ly) + J_heel^T (0, Ly_heel)
    M = model.mass_matrix(qp)
    rhs = (model.point_jacobian("toe", qp).T @ np.array([imp["x_toe"], imp["y_toe"]])
           + model.point_jacobian("heel", qp).T @ np.array([0.0, imp["y_heel"]]))
    lhs = M @ (qdp - qdm)
    np.testing.assert_allclose(lhs, rhs, atol=1e-6 * max(1.0, np.abs(rhs).max()))
    assert np.abs(qdp - qdm).max() > 0.1  # a real jump: the feet arrive moving
    # plastic: toe and heel at rest just after (the heel's x follows from the rigid, flat foot)
    _, v_toe = model.point("toe", qp, qdp)
    _, v_heel = model.point("heel", qp, qdp)
    assert np.abs(v_toe).max() < 1e-6 and np.abs(v_heel).max() < 1e-6
    _, v_before = model.point("toe", qm, qdm)
    assert v_before[1] < -0.1  # ... and were falling just before


def test_feet_at_rest_when_they_leave_and_at_the_stop(tuck):
    """Every point a stance holds is on the floor and at rest at the stance's last point: the heel
    when it leaves the floor (the push's end), the toe at take-off (the toes phase's end), toe and
    heel at the stop. (In the file's first, flat-footed version the held feet left the floor at
    4.03 m/s.) The forces of the points that leave are zero there."""
    sol, model, _ = tuck
    for name, points in STANCES.items():
        p = phase(sol, name)
        q, qd = (a[1] for a in _ends(p))
        for pt in points:
            pos, vel = model.point(pt, q[None], qd[None])
            assert abs(pos[0, 1]) < 1e-6 and np.abs(vel).max() < 1e-3, (name, pt, vel)
    weight = 67.588 * 9.81
    for name, cols in (("push", ("F_y_heel",)), ("toes", ("F_x_toe", "F_y_toe"))):
        p = phase(sol, name)
        end = p.trajectory(np.array([p.duration]))
        for col in cols:
            assert abs(end[col][0]) < 1e-6 * weight, (name, col, end[col][0])
