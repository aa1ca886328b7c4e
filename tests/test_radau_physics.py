"""Physics of collocation's ``scheme = "radau"`` (d = 3) against independent truths (issue 31, point 5):

* a held contact: a body standing on its foot (tests/data/radau_stance.toml: heel and toe on the
  floor) held at rest gives the normal forces of the closed-form statics (sum = m g, the toe's share
  from the centre of mass's position between heel and toe), without ringing; the same body moving
  (the trunk leaning forward) gives the forces of the Newton-Euler balance about the heel, from the
  momentum of the velocity interpolant, without ringing. Hermite-Simpson is run on the same problems
  and its ringing recorded (it does not ring on these);
* ``rest = "both"`` with Radau: the held points are held at the element ends only, the interior Radau
  points are free, so with Radau it holds as "start" does (the foot stays on the floor);
* flight: the same body thrown in the air keeps its angular momentum about its centre of mass and its
  centre of mass on the parabola, the drift falling with N at Radau IIA's rates;
* cutting a problem into two phases with a continuous transition keeps its optimum with Radau (the
  pendulum swing-up of tests/test_phases.py; the moving stance, its contact held across the cut);
* two hold = "ground" points on one rigid link: the second is held in its normal direction only, the
  split of their horizontal forces being statically indeterminate (it ran away before).
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from ocframe import load_model, load_problem, solve

DATA = Path(__file__).resolve().parent / "data"
STANCE = DATA / "radau_stance.toml"
UP = math.pi / 2

HOLDS = {  # heel and toe on the floor; "normal": the toe's force normal only (a determinate system)
    "toe-normal": '{ heel = "ground", toe = "normal" }',
    "toe-ground": '{ heel = "ground", toe = "ground" }',
}

STANCE_PROBLEM = """
model = "{model}"
duration = {T}
[parameterization]
plugin = "collocation"
N = {N}
mode = "knots"
scheme = "{scheme}"
[cost]
plugin = "sthenic"
weights = 1.0
[[constraints]]
plugin = "contact"
points = {hold}
unilateral = true
{rest}
[[constraints]]
plugin = "initial-state"
joints = ["root_x", "ankle", "hip"]
q = [0.0, {ankle0}, {hip0}]
[[constraints]]
plugin = "initial-state"
joints = ["ankle", "hip"]
qd = 0.0
{final}
[guess]
initial = [0.0, 0.0, 0.0, {ankle0}, {hip0}]
final = [0.0, 0.0, 0.0, {ankle1}, {hip1}]
"""

LEAN = 0.3  # rad: the moving stance's trunk leans forward by this much, from and to rest


def _final(lean):
    return (f'[[constraints]]\nplugin = "final-state"\njoints = ["ankle", "hip"]\nq = [{UP}, {-lean}]\n'
            'qd = 0.0\n')


def _stance(tmp_path, scheme, hold="toe-normal", *, T=1.0, N=10, lean=None, guess_lean=0.4, rest="start",
            name="stance"):
    """Solve the stance: at rest upright (lean None: nothing at the end, the optimum stands still; the
    guess leans the trunk by guess_lean), or leaning the trunk forward by ``lean`` from and to rest."""
    end = guess_lean if lean is None else lean
    path = tmp_path / f"{name}.toml"
    path.write_text(STANCE_PROBLEM.format(
        model=STANCE, T=T, N=N, scheme=scheme, hold=HOLDS[hold], rest=f'rest = "{rest}"',
        ankle0=UP, hip0=0.0, ankle1=UP, hip1=-end, final="" if lean is None else _final(lean)))
    sol = solve(path)
    assert sol.success, sol.status_msg
    return sol


@pytest.fixture(scope="module")
def stance_model():
    return load_model(STANCE)


def _at_points(sol, model):
    """The normal forces at the parameterization's points and the kinematics there."""
    pf = sol.extra["point_forces"]
    t = np.asarray(pf["t"])
    tr = sol.trajectory(t)
    heel, toe = (np.asarray(model.point(p, tr["q"])) for p in ("heel", "toe"))
    com = np.asarray(model.point("com", tr["q"]))
    return t, np.asarray(pf["F_y_heel"]), np.asarray(pf["F_y_toe"]), heel, toe, com


def _normal_ringing(sol):
    """The largest ringing of the normal forces, in body weights (ocframe's physics report)."""
    return max(r["body_weights"] for r in sol.extra["physics"]["ringing"] if r["force"].startswith("F_y_"))


def _statics(model, heel, toe, com):
    """Closed-form statics of a body on two floor points: the toe carries W (x_com - x_heel) / (x_toe -
    x_heel) (moments about the heel), the heel the rest (forces: the sum is W)."""
    W = model.total_mass * model.gravity
    toe_share = W * (com[:, 0] - heel[:, 0]) / (toe[:, 0] - heel[:, 0])
    return W - toe_share, toe_share


# ---- 1. a held contact with a closed-form force --------------------------------------------------

@pytest.mark.parametrize("hold", list(HOLDS))
@pytest.mark.parametrize("scheme", ["radau", "hermite-simpson"])
def test_standing_at_rest_gives_the_statics_without_ringing(tmp_path, stance_model, scheme, hold):
    """The body upright (leg and trunk vertical above the ankle, 0.07 m in front of the heel on a 0.25 m
    foot) is an equilibrium with zero torques, so J = 0 holds it at rest from a guess that leans the
    trunk. Its centre of mass is at x = (1 x 0.12 + 60 x 0.07) / 61 = 0.07082 m: the toe carries
    0.2833 W = 169.52 N and the heel 428.89 N (W = 598.41 N). Measured (N = 10, 31 points radau, 21 HS):
    the normal forces within 1e-9 W of these for both schemes and both holds; their ringing 3e-11 W
    (radau) and 1e-8 W (HS), that is, neither rings. With toe = "ground" the split of the horizontal
    force between heel and toe is statically indeterminate (nothing in the problem decides it); only
    its sum (zero) is asserted."""
    model = stance_model
    W = model.total_mass * model.gravity
    sol = _stance(tmp_path, scheme, hold)
    assert sol.objective < 1e-8
    _, Fh, Ft, heel, toe, com = _at_points(sol, model)
    assert np.abs(toe[:, 1]).max() < 1e-9 and np.abs(heel[:, 1]).max() < 1e-9  # both on the floor
    com_x = (1.0 * 0.12 + 60.0 * 0.07) / 61.0
    assert com[:, 0] == pytest.approx(com_x, abs=1e-7)  # the posture held
    heel_static, toe_static = _statics(model, heel, toe, com)
    assert toe_static == pytest.approx(W * com_x / 0.25, rel=1e-6)
    assert Ft == pytest.approx(toe_static, abs=1e-6 * W)
    assert Fh == pytest.approx(heel_static, abs=1e-6 * W)
    assert Fh + Ft == pytest.approx(np.full_like(Fh, W), abs=1e-6 * W)
    if hold == "toe-ground":
        pf = sol.extra["point_forces"]
        assert np.abs(np.asarray(pf["F_x_heel"]) + np.asarray(pf.get("F_x_toe", 0.0))).max() < 1e-6 * W
    assert _normal_ringing(sol) <= 0.02


def _newton_euler(model, sol, t, eps=1e-7):
    """The forces from the balance of the whole body, from the rate of change of its momentum along the
    velocity interpolant (backward differences: at an element end, the derivative from its own
    element): sum F_x = dp_x/dt, sum F_y = W + dp_y/dt, and about the heel (at rest on the floor, so that the
    horizontal forces have no moment) F_y,toe (x_toe - x_heel) = W (x_com - x_heel) + dL_heel/dt,
    L_heel = H_com + (r_com - r_heel) x p."""
    W = model.total_mass * model.gravity

    def state(tt):
        tr = sol.trajectory(tt)
        H = model.momentum(tr["q"], tr["qd"])
        c, v = (np.asarray(a) for a in model.point("com", tr["q"], tr["qd"]))
        heel, toe = (np.asarray(model.point(p, tr["q"])) for p in ("heel", "toe"))
        r = c - heel
        L = H[:, 2] + model.total_mass * (r[:, 0] * v[:, 1] - r[:, 1] * v[:, 0])
        return model.total_mass * v[:, 1], L, r[:, 0], toe[:, 0] - heel[:, 0], model.total_mass * v[:, 0]

    before, now = state(t - eps), state(t)
    dp, dL, dpx = (now[0] - before[0]) / eps, (now[1] - before[1]) / eps, (now[4] - before[4]) / eps
    return W + dp, (W * now[2] + dL) / now[3], dpx


@pytest.mark.parametrize("scheme", ["radau", "hermite-simpson"])
def test_a_moving_stance_gives_the_newton_euler_forces_without_ringing(tmp_path, stance_model, scheme):
    """The trunk leans forward by 0.3 rad in 1 s, from rest to rest, the foot on the floor (heel
    "ground", toe "normal"), N = 10. The forces at the points (but t = 0) against the balance of the
    whole body computed from the velocity interpolant: measured largest gap 9.4e-8 W (radau; its
    collocation equations make q'' the slope of the q' polynomial at its points) and 1.8e-3 W (HS).
    The motion is not quasi-static (the toe's force goes 48 -> 512 N, 34 % of W off the statics at
    t = 0, where the lean starts with a jerk of the trunk), so the statics are not the truth here. Ringing of the normal forces: radau 2.9e-3 W, HS 4.9e-3 W (the quadratic's own
    error on a smooth force at this spacing): neither rings. J = 855.327 (radau), 855.400 (HS)."""
    model = stance_model
    W = model.total_mass * model.gravity
    sol = _stance(tmp_path, scheme, lean=LEAN)
    t, Fh, Ft, heel, toe, _ = _at_points(sol, model)
    assert np.abs(toe[:, 1]).max() < 1e-9 and np.abs(heel[:, 1]).max() < 1e-9
    total, toe_ne, _ = _newton_euler(model, sol, t[1:])
    gap = 1e-6 if scheme == "radau" else 5e-3
    assert Fh[1:] + Ft[1:] == pytest.approx(total, abs=gap * W)
    assert Ft[1:] == pytest.approx(toe_ne, abs=gap * W)
    assert Ft.min() > 0.05 * W and Fh.min() > 0.05 * W  # both push: the unilateral bounds are idle
    assert _normal_ringing(sol) <= 0.02
    assert sol.objective == pytest.approx({"radau": 855.327, "hermite-simpson": 855.400}[scheme], rel=1e-4)


def test_rest_both_keeps_the_foot_on_the_floor_with_radau(tmp_path, stance_model):
    """rest = "both" holds the knots' positions and velocities, which fix a Radau element's interior
    points no more than its ends do: with Radau it holds as "start" does (the position at every
    point). Measured before that, N = 10: the heel 1.09 cm and the toe 2.04 cm above the floor
    between the knots, J 774.24 against 855.33, the normal forces ringing by 1.12 body weights."""
    model = stance_model
    sol = _stance(tmp_path, "radau", lean=LEAN, rest="both")
    _, _, _, heel, toe, _ = _at_points(sol, model)
    assert np.abs(heel[:, 1]).max() < 1e-6 and np.abs(toe[:, 1]).max() < 1e-6
    assert _normal_ringing(sol) <= 0.02
    assert sol.objective == pytest.approx(855.327, rel=1e-4)


def test_rest_both_keeps_the_foot_on_the_floor_with_hermite_simpson(tmp_path, stance_model):
    """The control of the xfail above: Hermite-Simpson's midpoint is pinned by its Hermite relations once
    the ends are held, so rest = "both" holds the foot at every point and gives the rest = "start"
    optimum (measured J = 855.3997 both)."""
    sol = _stance(tmp_path, "hermite-simpson", lean=LEAN, rest="both")
    _, _, _, heel, toe, _ = _at_points(sol, stance_model)
    assert np.abs(heel[:, 1]).max() < 1e-9 and np.abs(toe[:, 1]).max() < 1e-9
    assert _normal_ringing(sol) <= 0.02
    assert sol.objective == pytest.approx(855.400, rel=1e-4)


def test_two_ground_points_on_one_link_keep_their_horizontal_forces(tmp_path, stance_model):
    """Two hold = "ground" points on one rigid link (heel and toe): the split of the tangential force
    between them is statically indeterminate, so the contact holds the second in its normal direction
    only and the first takes all of it. Measured before, radau N = 8: 426 iterations, F_x_heel and
    F_x_toe ringing by 5.3e5 body weights (opposite, their sum right); N = 10 no convergence in 3000."""
    model = stance_model
    W = model.total_mass * model.gravity
    sol = _stance(tmp_path, "radau", "toe-ground", N=8, lean=LEAN)
    t, *_ = _at_points(sol, model)
    pf = sol.extra["point_forces"]
    _, _, dpx = _newton_euler(model, sol, t[1:])
    Fx = np.asarray(pf["F_x_heel"]) + np.asarray(pf.get("F_x_toe", 0.0))
    assert Fx[1:] == pytest.approx(dpx, abs=1e-4 * W)  # the sum is the balance's
    assert _normal_ringing(sol) <= 0.02
    assert sol.iterations < 100
    assert max(r["body_weights"] for r in sol.extra["physics"]["ringing"]) <= 0.02  # F_x_heel, F_x_toe


# ---- 2. flight -----------------------------------------------------------------------------------

FLIGHT = """
model = "{model}"
duration = 0.5
[parameterization]
plugin = "collocation"
N = 8
mode = "knots"
scheme = "radau"
degree = 3
[cost]
plugin = "sthenic"
weights = 1.0
[[constraints]]
plugin = "initial-state"
q = [0.0, 1.0, 0.3, 1.2, -0.4]
qd = [1.0, 3.0, 6.0, -4.0, 5.0]
[guess]
initial = [0.0, 1.0, 0.3, 1.2, -0.4]
[solver]
residual_tol = "off"  # the rates are measured per fixed mesh N: no mesh rounds
"""


FLIGHT_START = (np.array([0.0, 1.0, 0.3, 1.2, -0.4]), np.array([1.0, 3.0, 6.0, -4.0, 5.0]))


def _coast(model, T=0.5, steps=1000):
    """The free flight from FLIGHT_START by classical Runge-Kutta on q'' = -M(q)^-1 (C + G) (C + G:
    the inverse dynamics at q'' = 0), independent of any transcription: (times, q)."""
    def f(q, v):
        bias = model.inverse_dynamics(q[None], v[None], np.zeros((1, len(q))))[0]
        return v, np.linalg.solve(model.mass_matrix(q[None])[0], -bias)

    h = T / steps
    q, v = (x.copy() for x in FLIGHT_START)
    out = [q.copy()]
    for _ in range(steps):
        k1 = f(q, v)
        k2 = f(q + h / 2 * k1[0], v + h / 2 * k1[1])
        k3 = f(q + h / 2 * k2[0], v + h / 2 * k2[1])
        k4 = f(q + h * k3[0], v + h * k3[1])
        q = q + h / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
        v = v + h / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
        out.append(q.copy())
    return np.linspace(0.0, T, steps + 1), np.array(out)


@pytest.fixture(scope="module")
def coasting(stance_model):
    return _coast(stance_model)


def _flight(tmp_path, stance_model, N, coasting):
    """The stance body thrown: 0.5 s of flight, spinning at 6 rad/s, the joints swinging at 4-5 rad/s,
    coasting (tau = 0 is the optimum). The drift of H about the centre of mass and the largest distance
    of the centre of mass from the parabola of its initial position and velocity, on the saved grid
    (the physics report) and at the element ends (computed here from the model), and the largest
    distance of q at the element ends from the Runge-Kutta flight. The guess is that flight, every
    5 ms: from the file's still posture the path depends on the last bits (79-396 iterations before
    Radau's torques became the polynomials of their collocation points, and after it a restoration
    failure at N = 8), which is not what this test measures."""
    t, q = coasting
    rows = ["t," + ",".join(f"q_{j}" for j in stance_model.joint_names)]
    rows += [f"{t[i]:.6f}," + ",".join(f"{x:.12g}" for x in q[i]) for i in range(0, len(t), 10)]
    (tmp_path / "coast.csv").write_text("\n".join(rows) + "\n")
    path = tmp_path / "flight.toml"
    path.write_text(FLIGHT.format(model=STANCE).replace("initial = [0.0, 1.0, 0.3, 1.2, -0.4]",
                                                        'from = "coast.csv"'))
    p = load_problem(path)
    p.parameterization.options["N"] = N
    sol = solve(p)
    assert sol.success, sol.status_msg
    assert np.abs(sol.trajectory()["tau"]).max() < 1e-3  # nothing to drive: the free flight (Ipopt stops within 1e-3 N m of tau = 0)
    fl = sol.extra["physics"]["flight"]
    assert len(fl) == 1 and fl[0]["t0"] == 0.0 and fl[0]["t1"] == pytest.approx(0.5)
    model = stance_model
    k = np.asarray(sol.knots, float)
    tr = sol.trajectory(k)
    H = model.momentum(tr["q"], tr["qd"])[:, 2]
    c, v = (np.asarray(a) for a in model.point("com", tr["q"], tr["qd"]))
    parabola = c[0] + v[0] * k[:, None] + 0.5 * np.array([0.0, -model.gravity]) * k[:, None] ** 2
    exact = np.array([np.interp(k, coasting[0], coasting[1][:, j]) for j in range(len(FLIGHT_START[0]))]).T
    return {"grid": fl[0]["angular_momentum"]["relative_drift"], "ends": float(np.ptp(H) / np.abs(H).max()),
            "H": float(H[0]), "com_grid": fl[0]["com"]["max_deviation"],
            "com_ends": float(np.linalg.norm(c - parabola, axis=1).max()),
            "q_ends": float(np.abs(np.asarray(tr["q"]) - exact).max()), "iterations": sol.iterations}


def test_flight_keeps_momentum_and_parabola_at_radau_rates(tmp_path, stance_model, coasting):
    """H = 54.132 kg m^2/s (the initial state's). Measured (radau d = 3), N = 8 / 16 / 32: relative
    drift of H on the saved grid 6.4e-5 / 8.2e-6 / 6.1e-7 (log2 rates 2.96, 3.75), at the element
    ends 2.4e-6 / 9.7e-8 / 2.8e-9 (4.63, 5.09); the centre of mass off the parabola on the grid
    1.3e-4 / 8.5e-6 / 5.7e-7 m, at the ends 2.2e-5 / 5.0e-7 / 1.5e-8 m (5.43, 5.04). Expected rates:
    2d - 1 = 5 at the element ends (Radau IIA), d + 1 = 4 between them (the interpolants; reached
    from below). N = 4 does not converge (too coarse for these rates). Hermite-Simpson for
    comparison, N = 8 / 16: grid 4.5e-4 / 6.6e-5, ends 5.1e-5 / 2.5e-6."""
    model = stance_model
    x0 = np.array([0.0, 1.0, 0.3, 1.2, -0.4]), np.array([1.0, 3.0, 6.0, -4.0, 5.0])
    H0 = float(model.momentum(x0[0][None], x0[1][None])[0, 2])
    runs = [_flight(tmp_path, model, N, coasting) for N in (8, 16, 32)]
    # the Runge-Kutta flight, to what Ipopt leaves of tau = 0 (measured: 8.4e-5, 4.6e-4, 1.2e-5 rad
    # for tau up to 1.7e-4 N m at N = 16): an independent integration of the same equations
    assert max(r["q_ends"] for r in runs) < 1e-3, [r["q_ends"] for r in runs]
    for r in runs:
        assert r["H"] == pytest.approx(H0, rel=1e-9)  # the start is the given state
    ends = np.array([r["ends"] for r in runs])
    grid = np.array([r["grid"] for r in runs])
    com_ends = np.array([r["com_ends"] for r in runs])
    rate_ends = np.log2(ends[:-1] / ends[1:])
    rate_grid = np.log2(grid[:-1] / grid[1:])
    rate_com = np.log2(com_ends[:-1] / com_ends[1:])
    assert np.all(rate_ends >= 4.3), (ends, rate_ends)
    assert np.all(rate_grid >= 2.7), (grid, rate_grid)
    assert np.all(rate_com >= 4.3), (com_ends, rate_com)
    assert ends[-1] < 1e-8 and grid[-1] < 2e-6 and runs[-1]["com_grid"] < 2e-6, runs[-1]


# ---- 3. one phase or two -------------------------------------------------------------------------

PENDULUM_PHASES = """
model = "{model}"
[parameterization]
plugin = "collocation"
N = 4
scheme = "radau"
degree = 3
[cost]
plugin = "sthenic"
weights = 1.0
[[phases]]
name = "down"
duration = {t1}
guess = {{ initial = [-1.5707963267948966], final = [{mid}] }}
[[phases.constraints]]
plugin = "initial-state"
q = -1.5707963267948966
qd = 0.0
[[phases]]
name = "up"
duration = {rest}
transition = "continuous"
guess = {{ initial = [{mid}], final = [1.5707963267948966] }}
[[phases.constraints]]
plugin = "final-state"
q = 1.5707963267948966
qd = 0.0
"""


@pytest.mark.parametrize("t1", [0.35, 0.9])
def test_cutting_the_pendulum_swing_up_keeps_its_optimum_with_radau(tmp_path, t1):
    """tests/test_phases.py's cut of the pendulum swing-up (T = 1.5 s), with Radau d = 3: the two
    phases of 4 elements each against one phase on the same 8 elements (the cut one of its element
    ends). Measured: J = 7.102075 / 7.101318 (t1 = 0.35 / 0.9), equal to 1e-14 / 2e-16 relative; q on
    the way within 3e-14 / 7e-16, tau away from the cut within 1.3e-13 / 4e-15."""
    T = 1.5
    mid = -np.pi / 2 + np.pi * t1 / T
    phased = tmp_path / "phased.toml"
    phased.write_text(PENDULUM_PHASES.format(model=DATA / "pendulum.toml", mid=mid, t1=t1, rest=T - t1))
    one = tmp_path / "one.toml"
    mesh = np.concatenate([np.linspace(0, t1, 5), np.linspace(t1, T, 5)[1:]]) / T
    one.write_text(f'extends = "{DATA / "pendulum_swingup.toml"}"\nmodel = "{DATA / "pendulum.toml"}"\n'
                   f'[parameterization]\nplugin = "collocation"\nN = 8\nscheme = "radau"\ndegree = 3\n'
                   f'mesh = {mesh.tolist()}\n')
    a, b = solve(phased), solve(one)
    assert a.success and b.success
    assert b.parameterization["scheme"] == "radau"
    assert all(p.parameterization["scheme"] == "radau" for p in a.phases)
    assert a.objective == pytest.approx(b.objective, rel=1e-6)
    t = np.linspace(0, T, 31)
    ta, tb = a.trajectory(t), b.trajectory(t)
    assert np.asarray(ta["q"]) == pytest.approx(np.asarray(tb["q"]), abs=1e-5)
    # tau may jump at an element end, and the cut is one: there the phases give the later phase's
    # value, one phase the earlier element's
    away = np.abs(t - t1) > 1e-9
    assert np.asarray(ta["tau"])[away] == pytest.approx(np.asarray(tb["tau"])[away], abs=1e-4)
    end_a, end_b = a.phases[-1].trajectory(np.array([T - t1])), b.trajectory(np.array([T]))
    assert np.asarray(end_a["q"]) == pytest.approx(np.asarray(end_b["q"]), abs=1e-9)
    assert np.asarray(end_a["qd"]) == pytest.approx(np.asarray(end_b["qd"]), abs=1e-9)


CUT_STANCE = """
model = "{model}"
[parameterization]
plugin = "collocation"
mode = "knots"
scheme = "radau"
[cost]
plugin = "sthenic"
weights = 1.0
[[constraints]]
plugin = "contact"
points = {hold}
unilateral = true
[[phases]]
name = "early"
duration = {t1}
parameterization = {{ N = 4 }}
guess = {{ initial = [0.0, 0.0, 0.0, {up}, 0.0], final = [0.0, 0.0, 0.0, {up}, -0.12] }}
[[phases.constraints]]
plugin = "initial-state"
joints = ["root_x", "ankle", "hip"]
q = [0.0, {up}, 0.0]
[[phases.constraints]]
plugin = "initial-state"
joints = ["ankle", "hip"]
qd = 0.0
[[phases]]
name = "late"
duration = {rest}
transition = "continuous"
parameterization = {{ N = 6 }}
guess = {{ initial = [0.0, 0.0, 0.0, {up}, -0.12], final = [0.0, 0.0, 0.0, {up}, -{lean}] }}
[[phases.constraints]]
plugin = "final-state"
joints = ["ankle", "hip"]
q = [{up}, -{lean}]
qd = 0.0
"""


def test_cutting_the_moving_stance_keeps_its_optimum_with_radau(tmp_path, stance_model):
    """The moving stance (trunk leaning 0.3 rad in 1 s on the held foot) cut at t = 0.4 s into 4 + 6
    elements, the contact held in both phases across the continuous transition, against one phase on
    the same 10 elements. Measured: J = 855.32669314936 both (5e-15 relative), q on the way and q, q'
    at the end equal to 1e-14; the normal forces ring by 2.0e-3 and 2.9e-3 W in the two phases."""
    t1 = 0.4
    cut = tmp_path / "cut.toml"
    cut.write_text(CUT_STANCE.format(model=STANCE, hold=HOLDS["toe-normal"], t1=t1, rest=1.0 - t1, up=UP, lean=LEAN))
    mesh = np.r_[np.linspace(0, t1, 5), np.linspace(t1, 1.0, 7)[1:]].tolist()
    one = tmp_path / "one.toml"
    one.write_text(STANCE_PROBLEM.format(
        model=STANCE, T=1.0, N=10, scheme="radau", hold=HOLDS["toe-normal"], rest="", ankle0=UP, hip0=0.0,
        ankle1=UP, hip1=-LEAN, final=_final(LEAN)).replace('mode = "knots"', f'mode = "knots"\nmesh = {mesh}'))
    a, b = solve(cut), solve(one)
    assert a.success and b.success
    assert a.objective == pytest.approx(b.objective, rel=1e-8)
    assert b.objective == pytest.approx(855.327, rel=1e-4)
    t = np.linspace(0.0, 1.0, 41)
    assert np.asarray(a.trajectory(t)["q"]) == pytest.approx(np.asarray(b.trajectory(t)["q"]), abs=1e-8)
    end_a, end_b = a.phases[-1].trajectory(np.array([1.0 - t1])), b.trajectory(np.array([1.0]))
    assert np.asarray(end_a["q"]) == pytest.approx(np.asarray(end_b["q"]), abs=1e-9)
    assert np.asarray(end_a["qd"]) == pytest.approx(np.asarray(end_b["qd"]), abs=1e-9)
    for ph in a.phases:
        assert _normal_ringing(ph) <= 0.02
