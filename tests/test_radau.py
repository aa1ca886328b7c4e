"""Orthogonal collocation on Legendre-Gauss-Radau points (collocation's ``scheme = "radau"``):

* the numerics: the differentiation matrix differentiates every polynomial of degree <= d exactly,
  the element's rule on its points integrates degree <= 2d - 2 (d >= 2) exactly, and the cost
  quadrature of a built transcription integrates the square of the element's torque polynomial
  exactly (hypothesis);
* the order of accuracy, measured: the free swing of a pendulum (the optimum of a minimum-effort
  problem with only its start given is tau = 0, so the solve integrates the pendulum) against
  scipy's solve_ivp; the state error at t = T falls like h^(2d - 1), Radau IIA's order at the
  element ends;
* a body in flight (the somersault's gymnast, floating root, no contact, joints coasting) keeps its
  angular momentum about the centre of mass on the saved grid;
* the pendulum swing-up: Hermite-Simpson and Radau reach Pontryagin's optimum; the minimum-time
  double integrator with a free duration; the mesh, dense and knots modes, the jerk.
"""
import math
from pathlib import Path

import numpy as np
import pyomo.environ as pyo
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from ocframe_std import radau
from scipy.integrate import solve_ivp

from ocframe import OcframeError, build, load_model, solve
from ocframe.problem.files import load_problem

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "tests" / "data"
SOMERSAULT = ROOT / "examples" / "somersault"


def _radau(problem, degree=3, **options):
    problem.parameterization.options.update(scheme="radau", degree=degree, **options)
    return problem


# ---- the numerics --------------------------------------------------------------------------------

def test_nodes_are_radau_iia():
    np.testing.assert_allclose(radau.nodes(1), [0.0, 1.0])
    np.testing.assert_allclose(radau.nodes(2), [0.0, 1 / 3, 1.0], rtol=1e-14)
    r6 = math.sqrt(6.0)
    np.testing.assert_allclose(radau.nodes(3), [0.0, (4 - r6) / 10, (4 + r6) / 10, 1.0], rtol=1e-14)
    np.testing.assert_allclose(radau.weights(3), [0.0, (16 - r6) / 36, (16 + r6) / 36, 1 / 9], atol=1e-15)
    for d in range(1, 9):
        s = radau.nodes(d)
        assert len(s) == d + 1 and s[0] == 0.0 and s[-1] == 1.0 and np.all(np.diff(s) > 0)


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 8), st.lists(st.floats(-10, 10), min_size=9, max_size=9))
def test_differentiation_matrix_is_exact_to_degree_d(d, coef):
    c = np.asarray(coef[:d + 1])
    s = radau.nodes(d)
    p = np.polynomial.Polynomial(c)
    D = radau.differentiation_matrix(d)
    scale = max(1.0, np.abs(c).sum())
    np.testing.assert_allclose(D @ p(s), p.deriv()(s), rtol=0, atol=1e-11 * d**2 * scale)
    # and the basis reproduces the polynomial between the nodes
    x = np.linspace(0.0, 1.0, 17)
    np.testing.assert_allclose(radau.basis(s, x) @ p(s), p(x), rtol=0, atol=1e-11 * scale)


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 8), st.lists(st.floats(-10, 10), min_size=15, max_size=15))
def test_radau_rule_is_exact_to_degree_2d_minus_2(d, coef):
    degree = max(2 * d - 2, d)  # d = 1: the trapezoidal rule, exact for degree 1
    p = np.polynomial.Polynomial(np.asarray(coef[:degree + 1]))
    exact = p.integ()(1.0) - p.integ()(0.0)
    w = radau.weights(d)
    scale = max(1.0, np.abs(coef[:degree + 1]).sum())
    assert abs(w @ p(radau.nodes(d)) - exact) < 1e-12 * scale
    if d >= 2:
        assert abs(w[0]) < 1e-14  # the Radau weights: s = 0 carries none


@settings(max_examples=10, deadline=None)
@given(st.integers(1, 5), st.integers(0, 2**31 - 1))
def test_cost_quadrature_integrates_the_torque_polynomial_squared(d, seed):
    """sum_p w_p tau(t_p)^2 over the "quadrature" points (quadrature = "gauss") equals int tau^2 dt
    of the element polynomials of degree d, on an uneven mesh."""
    p = _radau(load_problem(DATA / "passive_swing.toml", {"N": 3}), d, mesh=[0.0, 0.2, 0.7, 1.0])
    built = build(p)
    tr, ctx = built.transcription, built.ctx
    rng = np.random.default_rng(seed)
    for idx in tr.model.tau:
        tr.model.tau[idx].set_value(float(rng.normal()))
    pts = np.asarray(tr.sets["quadrature"], int)
    vals = np.array([pyo.value(tr.point_vars(ctx, int(q))[ctx.tau[0]]) for q in pts])
    x, w = np.polynomial.legendre.leggauss(2 * d + 2)
    exact = 0.0
    for a, b in zip(tr.knots[:-1], tr.knots[1:]):
        exact += (b - a) / 2 * w @ tr.sample(a + (x + 1) / 2 * (b - a))["tau"][:, 0] ** 2
    assert float(tr.weights[pts] @ vals**2) == pytest.approx(exact, rel=1e-12)


def test_interpolants_pass_through_the_points_and_are_degree_d():
    """q, q' of degree d through every point of an element; q'', tau of degree d - 1 through its
    collocation points alone (radau.algebraic_basis), each point's value its own element's."""
    p = _radau(load_problem(DATA / "passive_swing.toml", {"N": 4}), 3)
    tr = build(p).transcription
    m = tr.model
    rng = np.random.default_rng(1)
    for var in (m.q, m.qd, m.qdd, m.tau):
        for idx in var:
            var[idx].set_value(float(rng.normal()))
    P = len(tr.sets["dynamics"])
    t = tr.times[:P]
    s = tr.sample(t)
    np.testing.assert_allclose(s["q"], [[pyo.value(m.q[i, j]) for j in range(2)] for i in range(P)], atol=1e-12)
    # t = 0 is no collocation point: its torque is the first element's polynomial there (tied)
    np.testing.assert_allclose(s["tau"][1:, 0], [pyo.value(m.tau[i, 0]) for i in range(1, P)], atol=1e-12)
    start = radau.algebraic_basis(radau.nodes(3), [0.0])[0]
    assert s["tau"][0, 0] == pytest.approx(sum(start[i] * pyo.value(m.tau[i, 0]) for i in range(4)), abs=1e-12)
    # a quadratic on the collocation points of element 1 (points 4, 5, 6): the torque and a
    # force (interpolate) follow it through the whole element, whatever the value at its start
    # (point 3, element 0's), and qddd is the slope of the q'' values
    k0, k1 = tr.knots[1], tr.knots[2]
    quad = np.polynomial.Polynomial([0.3, -1.0, 2.0])
    for var in (m.tau, m.qdd):
        for i in range(1, 4):
            var[3 + i, 0].set_value(float(quad(tr.times[3 + i])))
        var[3, 0].set_value(50.0)
    x = np.linspace(k0, k1, 9)[1:]
    np.testing.assert_allclose(tr.sample(x)["tau"][:, 0], quad(x), atol=1e-12)
    np.testing.assert_allclose(tr.sample(x[:-1])["qddd"][:, 0], quad.deriv()(x[:-1]), atol=1e-10)
    np.testing.assert_allclose(tr.interpolate(np.array([[pyo.value(m.qdd[i, 0])] for i in range(P)]), x)[:, 0],
                               quad(x), atol=1e-12)
    assert tr.sample([k0])["tau"][0, 0] == pytest.approx(50.0)  # the element end: element 0's value


@settings(max_examples=10, deadline=None)
@given(st.integers(1, 5), st.integers(0, 2**31 - 1))
def test_acceleration_on_the_grid_is_the_slope_of_the_velocity(d, seed):
    """Wherever the collocation equations hold, q'' on the saved grid is the time derivative of q'
    on it, between the points too (a jump of q'' at an element end rang through the next element
    when q'' was interpolated through the previous element's last point)."""
    p = _radau(load_problem(DATA / "passive_swing.toml", {"N": 3}), d, mesh=[0.0, 0.2, 0.7, 1.0])
    tr = build(p).transcription
    m = tr.model
    rng = np.random.default_rng(seed)
    D = radau.differentiation_matrix(d)
    h = np.diff(tr.knots)
    P = len(tr.sets["dynamics"])
    qd = rng.normal(size=P)
    qdd = rng.normal(size=P)  # point 0: no collocation equation reads it
    for k in range(len(h)):
        for i in range(1, d + 1):
            qdd[k * d + i] = D[i] @ qd[k * d:k * d + d + 1] / h[k]
    for i in range(P):
        m.qd[i, 0].set_value(float(qd[i]))
        m.qdd[i, 0].set_value(float(qdd[i]))
    for a, b in zip(tr.knots[:-1], tr.knots[1:]):
        x = np.linspace(a, b, 23)[1:-1]
        e = 1e-6 * (b - a)
        slope = (tr.sample(x + e)["qd"][:, 0] - tr.sample(x - e)["qd"][:, 0]) / (2 * e)
        np.testing.assert_allclose(tr.sample(x)["qdd"][:, 0], slope, rtol=1e-6, atol=1e-6 * np.abs(qdd).max())


def test_bad_degree_is_an_error():
    p = _radau(load_problem(DATA / "passive_swing.toml", {"N": 4}), 0)
    with pytest.raises(OcframeError, match=r"option 'degree': expected a polynomial degree >= 1, given 0"):
        build(p)


# ---- order of accuracy ---------------------------------------------------------------------------

PENDULUM_SWING = """
model = "{model}"
duration = 1.5
[parameterization]
plugin = "collocation"
N = 4
mode = "knots"
[cost]
plugin = "sthenic"
weights = 1.0
[[constraints]]
plugin = "initial-state"
q = 0.0
qd = 0.0
[guess]
initial = [0.0]
final = [-1.5707963267948966]
[solver]
residual_tol = "off"  # the errors are measured per fixed mesh N: no mesh rounds
"""


def _pendulum_reference(model, T):
    def rhs(_, y):
        q, qd = np.array([[y[0]]]), np.array([[y[1]]])
        bias = model.inverse_dynamics(q, qd, np.zeros((1, 1)))[0, 0]
        mass = model.inverse_dynamics(q, qd, np.ones((1, 1)))[0, 0] - bias
        return [y[1], -bias / mass]

    ref = solve_ivp(rhs, (0.0, T), [0.0, 0.0], method="DOP853", rtol=1e-13, atol=1e-13)
    return ref.y[:, -1]


@pytest.fixture(scope="module")
def pendulum_swing(tmp_path_factory):
    path = tmp_path_factory.mktemp("radau") / "swing.toml"
    path.write_text(PENDULUM_SWING.format(model=DATA / "pendulum.toml"))
    model = load_model(DATA / "pendulum.toml")
    return path, _pendulum_reference(model, 1.5)


def _end_errors(path, ref, scheme, degree, Ns):
    errors = []
    for N in Ns:
        p = load_problem(path)
        p.parameterization.options.update(scheme=scheme, degree=degree, N=N)
        sol = solve(p)
        assert sol.success, sol.status_msg
        assert np.abs(sol.trajectory()["tau"]).max() < 1e-8  # nothing to drive: the free swing
        end = sol.trajectory(np.array([sol.duration]))
        errors.append(abs(end["q"][0, 0] - ref[0]) + abs(end["qd"][0, 0] - ref[1]))
    return np.array(errors)


@pytest.mark.parametrize("degree, Ns, order", [(1, (64, 128, 256), 0.9), (2, (8, 16, 32), 2.8),
                                                (3, (4, 8, 16), 4.4), (4, (4, 8), 6.5)])
def test_radau_reaches_order_2d_minus_1_at_the_end(pendulum_swing, degree, Ns, order):
    """Observed orders, log2 of successive error ratios (measured): d = 1 (implicit Euler, which
    damps this swing heavily: 0.34 rad + rad/s off at N = 256) 0.92, 0.97; d = 2: 2.88, 2.96;
    d = 3: 4.52, 4.94; d = 4: 7.5 (2d - 1 = 1, 3, 5, 7). Hermite-Simpson: 4.67, 4.17 from N = 4."""
    path, ref = pendulum_swing
    err = _end_errors(path, ref, "radau", degree, Ns)
    observed = np.log2(err[:-1] / err[1:])
    assert np.all(observed >= order), (err, observed)


@settings(max_examples=8, deadline=None)
@given(degree=st.integers(2, 4), N=st.integers(3, 8))
def test_the_error_falls_at_the_scheme_s_rate_whatever_the_mesh(pendulum_swing, degree, N):
    """Any degree d and mesh N (hypothesis): halving the elements divides the end error of the free
    swing by at least 2^(2d - 2) for d = 2, 3 and 2^4 for d = 4 (order 2d - 1 = 3, 5, 7, less the
    coarse meshes' pre-asymptotic scatter). Measured log2 ratios, N = 3 ... 8: d = 2: 2.58-2.88;
    d = 3: 4.40-5.53; d = 4: 4.26-7.98 (4.26 at N = 5, the only one below 6.2)."""
    path, ref = pendulum_swing
    coarse, fine = _end_errors(path, ref, "radau", degree, (N, 2 * N))
    assert fine > 1e-9  # above what Ipopt's tolerance leaves: the ratio measures the scheme
    assert math.log2(coarse / fine) >= min(2 * degree - 2, 4), (coarse, fine)


def test_hermite_simpson_reaches_order_4_and_radau_beats_it(pendulum_swing):
    """At equal N Radau d = 3 is closer (measured 9.9e-4 against HS's 1.66e-3 at N = 8); at equal
    numbers of points (2N + 1 against dN + 1) d = 3 is not yet (HS N = 12: 2.9e-4, Radau N = 8:
    9.9e-4, both 25 points), d = 4 is by far (N = 8: 6.3e-6 against HS N = 16: 9.3e-5, 33 points)."""
    path, ref = pendulum_swing
    hs = _end_errors(path, ref, "hermite-simpson", 3, (4, 8, 16))
    assert np.all(np.log2(hs[:-1] / hs[1:]) >= 3.9), hs
    r3 = _end_errors(path, ref, "radau", 3, (8,))
    assert r3[0] < hs[1], (r3, hs)
    r4 = _end_errors(path, ref, "radau", 4, (8,))
    assert r4[0] < hs[2] / 5, (r4, hs)


# ---- flight: the angular momentum about the centre of mass ---------------------------------------

FLIGHT = """
model = "{model}"
duration = 0.6
[parameterization]
plugin = "collocation"
N = 6
mode = "knots"
[cost]
plugin = "sthenic"
weights = 1.0
[[constraints]]
plugin = "initial-state"
q = [0.0, 1.5, -1.5707963267948966, 2.0, 0.5, -0.5]
qd = [0.5, 4.0, 3.0, -4.0, 3.0, -5.0]
[guess]
initial = [0.0, 1.5, -1.5707963267948966, 2.0, 0.5, -0.5]
[solver]
residual_tol = "off"  # the drift is measured per fixed mesh N: no mesh rounds
"""


@pytest.fixture(scope="module")
def flight(tmp_path_factory):
    path = tmp_path_factory.mktemp("radau") / "flight.toml"
    path.write_text(FLIGHT.format(model=SOMERSAULT / "gymnast-flight.toml"))
    return path


def _drift(path, scheme, degree, N):
    """The relative drift of H about the centre of mass on the saved grid (ocframe's physics
    report) and at the element ends."""
    p = load_problem(path)
    p.parameterization.options.update(scheme=scheme, degree=degree, N=N)
    sol = solve(p)
    assert sol.success, sol.status_msg
    fl = sol.extra["physics"]["flight"]
    assert len(fl) == 1  # one stretch: the whole motion
    model = load_model(SOMERSAULT / "gymnast-flight.toml")
    tr = sol.trajectory(np.asarray(sol.knots, float))
    H = model.momentum(tr["q"], tr["qd"])[:, 2]
    return fl[0]["angular_momentum"]["relative_drift"], float(np.ptp(H) / np.abs(H).max())


def test_flight_keeps_its_angular_momentum(flight):
    """The gymnast coasting (tau = 0 is the optimum) through 0.6 s of flight, the joints swinging
    from rates of 3-5 rad/s. Measured drift on the saved grid (50 samples per element, along the
    interpolants) / at the element ends:
    radau d = 3, N = 6, 12, 24: 6.4e-4 / 2.0e-5, 5.4e-5 / 5.9e-7, 3.5e-6 / 1.9e-8;
    radau d = 4, N = 6, 12: 8.0e-5 / 1.2e-7, 3.2e-6 / 3.7e-9;
    Hermite-Simpson N = 6, 12, 24: 2.1e-3 / 1.1e-4, 2.4e-4 / 4.5e-6, 3.2e-5 / 2.9e-7.
    Between the points the error is the interpolants' (order d + 1, the stage order plus one),
    at the ends Radau's 2d - 1."""
    grid12, ends12 = _drift(flight, "radau", 3, 12)
    grid24, ends24 = _drift(flight, "radau", 3, 24)
    assert grid24 <= 1e-5 and ends24 <= 1e-7, (grid24, ends24)
    assert grid12 / grid24 >= 2**3.5 and ends12 / ends24 >= 2**4.5, (grid12, grid24, ends12, ends24)
    hs_grid, hs_ends = _drift(flight, "hermite-simpson", 3, 24)
    assert grid24 < hs_grid / 4 and ends24 < hs_ends / 4, (hs_grid, hs_ends)


# ---- the same optima -----------------------------------------------------------------------------

def test_swingup_both_schemes_reach_pontryagins_optimum():
    from test_solve import pontryagin_swingup

    path = DATA / "pendulum_swingup.toml"
    T = load_problem(path).duration
    J_star, _, _ = pontryagin_swingup(T)
    out = {}
    for scheme, degree in (("hermite-simpson", 3), ("radau", 3)):
        p = load_problem(path, {"scheme": "collocation", "N": 12})
        p.parameterization.options.update(scheme=scheme, degree=degree)
        sol = solve(p)
        assert sol.success, sol.status_msg
        out[scheme] = sol.objective
    assert out["hermite-simpson"] == pytest.approx(J_star, rel=1e-3)
    assert out["radau"] == pytest.approx(J_star, rel=1e-4)
    assert out["radau"] == pytest.approx(out["hermite-simpson"], rel=1e-3)


def test_minimum_time_with_a_free_duration():
    """T* = 2 sqrt(D) with |u| <= 1 at the collocation points (no refinement), as Hermite-Simpson."""
    p = _radau(load_problem(DATA / "mintime.toml", {"D": 1.0, "N": 10}), 3)
    p.solver["refine"] = 0
    sol = solve(p)
    assert sol.success, sol.status_msg
    assert sol.parameterization["scheme"] == "radau" and sol.parameterization["degree"] == 3
    assert abs(sol.duration - 2.0) < 1e-6
    tr = sol.trajectory(np.array([sol.duration]))
    assert tr["q"][0, 0] == pytest.approx(1.0, abs=1e-8) and abs(tr["qd"][0, 0]) < 1e-8


def test_mesh_dense_points_and_extra_times():
    p = _radau(load_problem(DATA / "passive_swing.toml", {"N": 4}), 3, mesh=[0.0, 0.1, 0.5, 0.7, 1.0],
               dense_points=2, extra_times=[0.33, 0.5, 0.95])
    tr = build(p).transcription
    np.testing.assert_allclose(tr.knots, [0.0, 0.1, 0.5, 0.7, 1.0])
    P = 4 * 3 + 1
    path_t = tr.times[tr.sets["path"]]
    assert np.all(np.diff(path_t) > 0)
    # the points, 2 dense points per element, 0.33 and 0.95 (0.5 is an element end already)
    assert len(path_t) == P + 8 + 2
    assert np.any(np.isclose(path_t, 0.33)) and np.any(np.isclose(path_t, 0.95))
    sol = solve(p)
    assert sol.success and np.abs(sol.trajectory()["tau"]).max() < 1e-6


def test_jerk_is_the_slope_of_qdd(tmp_path):
    path = tmp_path / "di.toml"
    path.write_text((DATA / "double_integrator.toml").read_text().replace(
        'model = "rotor.toml"', f'model = "{DATA / "rotor.toml"}"'))
    sol = solve(_radau(load_problem(path, {"scheme": "collocation", "N": 4}), 3))
    # min 1/2 int u^2: u = 6 - 12 t, J = 6, which the degree-3 polynomials hold exactly
    assert sol.success and sol.objective == pytest.approx(6.0, rel=1e-9)
    tr = sol.trajectory(np.linspace(0.05, 0.95, 7))
    np.testing.assert_allclose(tr["qddd"][:, 0], -12.0, atol=1e-6)
