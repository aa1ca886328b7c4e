"""The flyaway dismount (examples/flyaway/, docs/flyaway.md), a three-phase problem solved small
(fewer elements, path constraints at the element ends: a few tens of seconds here) and checked
against what each phase and transition must be, independently of ocframe's own reports: the hands
pinned on the bar in the swing, ballistic flight with a constant angular momentum and one backward
salto, a plastic impact of the toes (the jump of q' equal to the impulse's, the toes at rest just
after) and a stance that ends at rest, its contact force within its cone."""
import math
from pathlib import Path

import numpy as np
import pytest
from conftest import collocation_times, phase

from ocframe import load_model, load_problem, solve

HERE = Path(__file__).resolve().parent.parent / "examples" / "flyaway"
# Hermite-Simpson on fixed meshes: small and quick; the file's defaults (Radau with mesh rounds)
# are judged in test_shipped_physics.py.
SMALL = {"N_swing": 16, "N_flight": 12, "N_landing": 6, "mode": "knots", "scheme": "hermite-simpson",
         "residual_tol": "off"}


@pytest.fixture(scope="module")
def run():
    sol = solve(HERE / "flyaway.toml", overrides=SMALL)
    return sol, load_model(HERE / "gymnast-flyaway.toml"), load_problem(HERE / "flyaway.toml", SMALL)


def test_solves_with_durations_within_bounds(run):
    sol, _, pp = run
    assert sol.success and sol.status == 0, sol.status_msg
    assert [p.extra["phase"]["name"] for p in sol.phases] == ["swing", "flight", "landing"]
    assert [p.extra["phase"]["transition"] for p in sol.phases] == ["start", "continuous", "impact"]
    for p, spec in zip(sol.phases, pp.phases):
        if spec.problem.duration_bounds is None:  # the stance's duration is fixed
            assert p.duration == pytest.approx(spec.problem.duration, rel=1e-12)
            continue
        lo, hi = spec.problem.duration_bounds
        assert lo - 1e-9 <= p.duration <= hi + 1e-9, (spec.name, p.duration, lo, hi)
    assert [p.duration_bounds is None for p in (s.problem for s in pp.phases)] == [False, False, True]
    assert sol.duration == pytest.approx(sum(p.duration for p in sol.phases), rel=1e-12)


def test_hands_held_on_the_bar_in_the_swing(run):
    sol, model, _ = run
    sw = phase(sol, "swing")
    tr = sw.trajectory(np.asarray(sw.grid(), float))
    assert np.abs(model.point("hands", tr["q"])).max() < 1e-7  # the pin, on the whole saved grid
    assert sw.actuated_names == ["shoulder", "hip", "knee"]  # the grip (root_angle) has no torque
    # Newton's law at the collocation points: the bar force is m (a_CoM + g), and it loads the bar
    t = collocation_times(sw)
    tr = sw.trajectory(t)
    _, _, a = model.point("com", tr["q"], tr["qd"], tr["qdd"])
    newton = model.total_mass * (a + np.array([0.0, model.gravity]))
    F = np.stack([tr["F_x_hands"], tr["F_y_hands"]], -1)
    weight = model.total_mass * model.gravity
    assert np.abs(F - newton).max() < 1e-5 * weight
    assert np.linalg.norm(F, axis=1).max() > 2 * weight
    # the release: the hands at rest on the bar, on the upswing behind it (arms at -240 to -120 deg)
    end = sw.trajectory(np.array([sw.duration]))
    _, vh = model.point("hands", end["q"], end["qd"])
    assert np.abs(vh).max() < 1e-6
    assert -240.0 - 1e-6 <= math.degrees(end["q"][0, 2]) <= -120.0 + 1e-6


def test_flight_is_ballistic_with_one_backward_salto(run):
    sol, model, _ = run
    fl = phase(sol, "flight")
    t = collocation_times(fl)
    tr = fl.trajectory(t)
    assert "F_x_hands" not in tr or np.abs(tr["F_x_hands"]).max() == 0.0
    H = model.momentum(tr["q"], tr["qd"])[:, 2]
    assert H.mean() < -10.0  # clockwise: the back leads, a backward salto
    # Constant to Hermite-Simpson's integration error: measured 3.5e-3 relative over the element
    # ends and midpoints at this N (12 flight elements; 2.8e-3 over the element ends alone), 1.3e-3
    # on the saved grid of the full problem (24 elements, docs/flyaway.md).
    assert (H.max() - H.min()) / abs(H).max() < 1e-2
    c, v = model.point("com", tr["q"], tr["qd"])
    ballistic = c[0] + v[0] * t[:, None] + 0.5 * np.array([0.0, -model.gravity]) * t[:, None] ** 2
    # the centre of mass on its parabola to Hermite-Simpson's error: measured 1.31 cm at the
    # collocation points (a 1.2 s flight in 12 elements, from the file's guess, the full problem's
    # movement); 0.92 cm in the shorter flight that the former hand-written guess led to
    assert np.abs(c - ballistic).max() < 2e-2
    # One salto: the trunk, down in the hang under the bar (-90 deg), down again one turn later
    ia, js = model.joint_names.index("root_angle"), model.joint_names.index("shoulder")
    trunk = np.degrees(tr["q"][:, ia] + tr["q"][:, js])
    assert abs(trunk[-1] - (-450.0)) < 15.0
    assert np.all(np.diff(trunk) < 0)  # turning backward all the way
    # clear of the bar: every joint and tip on its far side
    for name in ("hands", "shoulder", "hip", "knee", "toe"):
        assert model.point(name, tr["q"])[:, 0].max() < 1e-6


def test_impact_is_plastic_and_balances_momentum(run):
    sol, model, pp = run
    fl, ld = phase(sol, "flight"), phase(sol, "landing")
    before = fl.trajectory(np.array([fl.duration]))
    after = ld.trajectory(np.array([0.0]))
    assert np.abs(after["q"] - before["q"]).max() < 1e-8  # q continuous
    floor = pp.parameters["floor"]
    assert model.point("toe", before["q"])[0, 1] == pytest.approx(floor, abs=1e-8)
    _, vt_before = model.point("toe", before["q"], before["qd"])
    _, vt_after = model.point("toe", after["q"], after["qd"])
    assert vt_before[0, 1] < -3.0  # the toes come down fast...
    assert np.abs(vt_after).max() < 1e-6  # ...and are at rest just after: plastic
    lam = ld.extra["phase"]["impulse"]
    L = np.array([lam["x_toe"], lam["y_toe"]])
    M = model.mass_matrix(before["q"])[0]
    J = model.point_jacobian("toe", before["q"])[0]
    jump = M @ (after["qd"][0] - before["qd"][0])
    assert np.abs(jump - J.T @ L).max() < 1e-6 * np.abs(jump).max()  # M (q'+ - q'-) = J^T Lambda
    assert L[1] > 0 and abs(L[0]) <= pp.parameters["friction"] * L[1] + 1e-9  # unilateral, in the cone
    # the impulse takes the centre of mass's vertical velocity: Lambda_y is about m |v_y|
    _, vc = model.point("com", before["q"], before["qd"])
    assert L[1] > 0.5 * model.total_mass * abs(vc[0, 1])


def test_stance_force_in_its_cone_and_ends_at_rest(run):
    sol, model, pp = run
    ld = phase(sol, "landing")
    tr = ld.trajectory(collocation_times(ld))
    Fx, Fy = np.asarray(tr["F_x_toe"]), np.asarray(tr["F_y_toe"])
    mu = pp.parameters["friction"]
    weight = model.total_mass * model.gravity
    assert Fy.min() >= -1e-6 * weight
    assert (mu * Fy - np.abs(Fx)).min() >= -1e-6 * weight
    # The toes stick: their height is held at every collocation point, their horizontal velocity
    # (not their x) at zero, so x drifts by the integration error: measured 8.5e-5 m at this N
    # (1.4e-4 m in the full problem).
    toe = model.point("toe", tr["q"])
    assert np.abs(toe[:, 1] - pp.parameters["floor"]).max() < 1e-8
    assert np.abs(toe[:, 0] - toe[0, 0]).max() < 1e-3
    end = ld.trajectory(np.array([ld.duration]))
    assert np.abs(end["qd"]).max() < 1e-6  # at rest
    c = model.point("com", end["q"])[0]
    toe = model.point("toe", end["q"])[0]
    assert abs(c[0] - toe[0]) < 1e-6 and c[1] - floor_of(pp) > 0.8  # balanced, standing over the toes


def floor_of(pp):
    return pp.parameters["floor"]
