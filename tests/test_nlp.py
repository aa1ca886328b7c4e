"""OcframeNLP against the Pyomo model it evaluates and against finite differences.

Cases: the pendulum swing-up and the handstand (free.toml, N = 2, alpha = 0.5 so both the sthenic
term and the energetic split -- slacks, split equalities -- are present), under both
parameterizations, the handstand once with mode = "dense" and once in dense mode with its path rows
held row by row on some subintervals only (families with rows left out at some points). Each is checked at a random primal
point near the initial guess: values against ``pyo.value`` of every active constraint body and of the
objective, the Jacobian and the objective gradient against central differences of the values, the
Hessian of the Lagrangian against central differences of sigma grad f + J^T y; then the same with a
constraint and an objective term added by hand (the generic path).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pyomo.environ as pyo
import pytest

from ocframe import build, load_problem, solve
from ocframe.problem.problem import PluginSpec
from ocframe.solver.nlp import OcframeNLP

DATA = Path(__file__).resolve().parent / "data"
ROOT = Path(__file__).resolve().parents[1]
HANDSTAND = ROOT / "examples" / "handstand" / "free.toml"
DOUBLE_INTEGRATOR = DATA / "double_integrator.toml"

CASES = [
    ("pendulum", "spline-c3", "knots"),
    ("pendulum", "collocation", "knots"),
    ("handstand", "spline-c3", "knots"),
    ("handstand", "collocation", "knots"),
    ("handstand", "spline-c3", "dense"),
    ("handstand", "spline-c3", "held"),
]
IDS = [f"{p}-{s}-{m}" for p, s, m in CASES]

FD_STEP = 1e-6  # central differences of the values (Jacobian, gradient)
FD_STEP_H = 1e-5  # central differences of the Lagrangian gradient (Hessian)
MAX_COLS = 160  # columns checked by finite differences (a random subset when there are more)


def _problem(name, scheme, mode):
    if name == "pendulum":
        return load_problem(DATA / "pendulum_swingup.toml", {"N": 3, "scheme": scheme})
    problem = load_problem(HANDSTAND, {"N": 2, "alpha": 0.5, "mode": "dense" if mode == "held" else mode})
    if mode == "held":  # what dense-mode refinement holds: per row, the subintervals of N = 2
        problem.hold = {"c1_torque_bounds.tau": [[0], [], [1], [0, 1], [], [], [1], [], [0]],
                        "c2_unilateral_contact.contact": [[0], [1], [], [0, 1]]}
    if scheme != "spline-c3":
        problem.parameterization = PluginSpec(scheme, {"N": 2, "mode": mode},
                                              f"test: [parameterization] ({scheme})")
    return problem


def _model(case):
    return build(_problem(*case)).transcription.model


def _random_point(nlp, seed):
    """The initial primals with relative noise of 5 % (plus 0.05 absolute), kept within bounds."""
    rng = np.random.default_rng(seed)
    x0 = nlp.init_primals()
    x = x0 + 0.05 * (1.0 + np.abs(x0)) * rng.standard_normal(len(x0))
    return np.clip(x, nlp.primals_lb(), nlp.primals_ub())


def _columns(n, seed):
    if n <= MAX_COLS:
        return np.arange(n)
    return np.sort(np.random.default_rng(seed).choice(n, MAX_COLS, replace=False))


def _values(nlp, x):
    nlp.set_primals(x)
    return nlp.evaluate_constraints().copy()


def _objective(nlp, x):
    nlp.set_primals(x)
    return nlp.evaluate_objective()


def _lagrangian_gradient(nlp, x, y, sigma):
    nlp.set_primals(x)
    nlp.set_duals(y)
    nlp.set_obj_factor(sigma)
    return sigma * nlp.evaluate_grad_objective() + nlp.evaluate_jacobian().T @ y


def _close(actual, expected, rtol, what):
    """Entrywise |a - e| <= rtol * max(1, |e|, scale), scale = largest |e| in the same column."""
    actual, expected = np.atleast_2d(actual), np.atleast_2d(expected)
    scale = np.maximum(1.0, np.max(np.abs(expected), axis=0, keepdims=True))
    err = np.abs(actual - expected) / np.maximum(scale, np.abs(expected))
    if err.size and err.max() > rtol:
        i, j = np.unravel_index(np.argmax(err), err.shape)
        raise AssertionError(f"{what}: entry ({i}, {j}) is {actual[i, j]!r}, expected {expected[i, j]!r} "
                             f"(relative error {err[i, j]:.3g} > {rtol:g})")


# ---- the checks, shared by the plain and the hand-extended models ----------------------------------
def check_values(m, nlp, x):
    c = _values(nlp, x)
    nlp.load_into_model(x)
    assert [v.value for v in nlp.variables] == pytest.approx(list(x), rel=0, abs=0)
    active = {cd.name: cd for cd in m.component_data_objects(pyo.Constraint, active=True)}
    names = nlp.constraint_names()
    assert len(names) == len(set(names)) == len(active) == nlp.n_constraints() == len(c)
    assert set(names) == set(active)
    ref = np.array([pyo.value(active[n].body) for n in names])
    bad = np.abs(c - ref) > 1e-8 * np.maximum(1.0, np.abs(ref))
    assert not bad.any(), (f"{bad.sum()} constraint values differ from Pyomo's, e.g. "
                           f"{names[np.argmax(bad)]}: {c[np.argmax(bad)]!r} vs {ref[np.argmax(bad)]!r}")
    lb = np.array([-np.inf if active[n].lb is None else active[n].lb for n in names])
    ub = np.array([np.inf if active[n].ub is None else active[n].ub for n in names])
    np.testing.assert_array_equal(nlp.constraints_lb(), lb)
    np.testing.assert_array_equal(nlp.constraints_ub(), ub)
    obj = _objective(nlp, x)
    nlp.load_into_model(x)
    assert obj == pytest.approx(pyo.value(m.objective), rel=1e-10, abs=1e-12)


def check_jacobian(nlp, x, seed):
    nlp.set_primals(x)
    J = nlp.evaluate_jacobian()
    assert J.shape == (nlp.n_constraints(), nlp.n_primals())
    assert J.nnz == nlp.nnz_jacobian()
    J = J.toarray()
    g = nlp.evaluate_grad_objective().copy()
    cols = _columns(nlp.n_primals(), seed)
    fd_J = np.empty((nlp.n_constraints(), len(cols)))
    fd_g = np.empty(len(cols))
    for k, j in enumerate(cols):
        e = np.zeros_like(x)
        e[j] = FD_STEP
        fd_J[:, k] = (_values(nlp, x + e) - _values(nlp, x - e)) / (2 * FD_STEP)
        fd_g[k] = (_objective(nlp, x + e) - _objective(nlp, x - e)) / (2 * FD_STEP)
    _close(J[:, cols], fd_J, 1e-6, "Jacobian vs central differences")
    _close(g[cols][None, :], fd_g[None, :], 1e-6, "objective gradient vs central differences")


def check_hessian(nlp, x, seed):
    rng = np.random.default_rng(seed + 1)
    y = rng.standard_normal(nlp.n_constraints())
    sigma = 0.7
    nlp.set_primals(x)
    nlp.set_duals(y)
    nlp.set_obj_factor(sigma)
    H = nlp.evaluate_hessian_lag()
    n = nlp.n_primals()
    assert H.shape == (n, n)
    assert H.nnz == nlp.nnz_hessian_lag()
    assert np.all(H.row >= H.col), "evaluate_hessian_lag must return the lower triangle"
    L = H.toarray()
    H = L + L.T - np.diag(np.diag(L))
    cols = _columns(n, seed + 2)
    fd = np.empty((n, len(cols)))
    for k, j in enumerate(cols):
        e = np.zeros_like(x)
        e[j] = FD_STEP_H
        fd[:, k] = (_lagrangian_gradient(nlp, x + e, y, sigma)
                    - _lagrangian_gradient(nlp, x - e, y, sigma)) / (2 * FD_STEP_H)
    _close(H[:, cols], fd, 1e-5, "Hessian of the Lagrangian vs central differences")


# ---- fixtures -------------------------------------------------------------------------------------
@pytest.fixture(scope="module", params=CASES, ids=IDS)
def plain(request):
    m = _model(request.param)
    nlp = OcframeNLP(m, hessian=True)
    seed = CASES.index(request.param)
    return m, nlp, _random_point(nlp, seed), seed


@pytest.fixture(scope="module", params=CASES, ids=IDS)
def extended(request):
    """The model with a hand-written nonlinear constraint and a nonlinear objective term added."""
    m = _model(request.param)
    last = max(j for _, j in m.q.keys())
    m.extra = pyo.Constraint(expr=pyo.sin(m.q[0, 0]) * m.qd[1, 0] + m.q[2, 0] ** 2 <= 5)
    m.extra_range = pyo.Constraint(expr=pyo.inequality(-10.0, pyo.exp(0.1 * m.q[1, last]) * m.tau[2, 0], 10.0))
    m.objective.set_value(m.objective.expr + pyo.exp(0.1 * m.q[1, 0]) * m.tau[0, last] ** 2
                          + pyo.cos(m.qd[2, last]) * m.q[1, 0])
    nlp = OcframeNLP(m, hessian=True)
    seed = 100 + CASES.index(request.param)
    return m, nlp, _random_point(nlp, seed), seed


# ---- 1-3: the fast path ---------------------------------------------------------------------------
def test_values_match_pyomo(plain):
    m, nlp, x, _ = plain
    check_values(m, nlp, x)


def test_held_case_leaves_rows_out_at_some_points():
    """The "held" case does exercise families with rows missing at some of their points (the
    contact's; the torque rows, tau at a point between constant bounds, are variable bounds)."""
    m = _model(("handstand", "spline-c3", "held"))
    fd = m.c2_unilateral_contact.contact._ocframe_family
    assert fd.mask is not None and not fd.mask.all() and fd.mask.any(axis=1).all()
    assert len(m.c2_unilateral_contact.contact) == fd.mask.sum() < fd.mask.size
    tau = m.c1_torque_bounds.tau._ocframe_family
    assert len(m.c1_torque_bounds.tau) == 0 and 0 < len(tau.as_bounds) < tau.lower.size  # the held ones
    assert all(v.ub == tau.upper[i, r] and v.lb == tau.lower[i, r] for i, r, v in tau.as_bounds)


def test_energetic_split_present_in_handstand():
    """The handstand cases do exercise both cost terms and the split equalities (alpha = 0.5)."""
    m = _model(("handstand", "spline-c3", "knots"))
    assert {"J_s", "J_e"} <= {c.local_name for c in m.cost.component_objects(pyo.Expression)}
    assert hasattr(m.cost, "split") and hasattr(m.cost, "aux_p_plus")


def test_jacobian_and_gradient_match_finite_differences(plain):
    _, nlp, x, seed = plain
    check_jacobian(nlp, x, seed)


def test_hessian_matches_finite_differences(plain):
    _, nlp, x, seed = plain
    check_hessian(nlp, x, seed)


# ---- 4: the generic path --------------------------------------------------------------------------
def test_generic_values_match_pyomo(extended):
    m, nlp, x, _ = extended
    assert {"extra", "extra_range"} <= set(nlp.constraint_names())
    check_values(m, nlp, x)


def test_generic_jacobian_matches_finite_differences(extended):
    _, nlp, x, seed = extended
    check_jacobian(nlp, x, seed)


def test_generic_hessian_matches_finite_differences(extended):
    _, nlp, x, seed = extended
    check_hessian(nlp, x, seed)


# ---- 5: limited memory ----------------------------------------------------------------------------
def test_no_hessian_raises():
    m = _model(("pendulum", "spline-c3", "knots"))
    nlp = OcframeNLP(m, hessian=False)
    nlp.evaluate_constraints()
    nlp.evaluate_jacobian()
    with pytest.raises(NotImplementedError):
        nlp.evaluate_hessian_lag()
    with pytest.raises(NotImplementedError):
        nlp.nnz_hessian_lag()


@pytest.mark.parametrize("scheme", ["spline-c3", "collocation"])
def test_limited_memory_solve_of_double_integrator(scheme):
    problem = load_problem(DOUBLE_INTEGRATOR, {"N": 4, "scheme": scheme})
    problem.solver = {"hessian": "limited-memory"}
    sol = solve(problem)
    assert sol.success, sol
    assert sol.status == 0
    assert sol.hessian == "limited-memory"
    assert sol.objective == pytest.approx(6.0, rel=1e-6)
    assert sol.costs["J_s"] == pytest.approx(6.0, rel=1e-6)


def test_limited_memory_from_a_problem_file(tmp_path):
    text = DOUBLE_INTEGRATOR.read_text().replace('model = "rotor.toml"', f'model = "{DATA / "rotor.toml"}"')
    path = tmp_path / "di_lbfgs.toml"
    path.write_text(text + '\n[solver]\nhessian = "limited-memory"\n')
    sol = solve(path)
    assert sol.success and sol.hessian == "limited-memory"
    assert sol.objective == pytest.approx(6.0, rel=1e-6)


def test_fixed_variables_enter_as_constants():
    """Variables the user fixes by hand leave the primals and enter every path as constants."""
    m = _model(("pendulum", "collocation", "knots"))
    n_free = OcframeNLP(m).n_primals()
    m.tau[1, 0].fix(0.3)
    m.q[2, 0].fix(-1.2)
    m.extra = pyo.Constraint(expr=pyo.sin(m.q[0, 0]) * m.qd[1, 0] + m.q[2, 0] ** 2 + m.tau[1, 0] ** 3 <= 5)
    m.lin = pyo.Constraint(expr=m.q[2, 0] + 2 * m.qd[0, 0] - m.tau[1, 0] <= 3)  # linear, with fixed vars
    m.objective.set_value(m.objective.expr + pyo.exp(0.1 * m.q[1, 0]) * m.tau[1, 0] ** 2 * m.q[2, 0])
    nlp = OcframeNLP(m)
    assert nlp.n_primals() == n_free - 2
    assert "tau[1,0]" not in nlp.primals_names() and "q[2,0]" not in nlp.primals_names()
    x = _random_point(nlp, 7)
    check_values(m, nlp, x)
    check_jacobian(nlp, x, 7)
    check_hessian(nlp, x, 7)


# ---- the Pyomo model as the single source of truth: edits after build ------------------------------
def test_deactivated_family_component_is_dropped():
    m = _model(("pendulum", "collocation", "knots"))
    m.dynamics.deactivate()
    m.c1_initial_state.deactivate()  # a whole plugin block
    nlp = OcframeNLP(m)
    assert not any(n.startswith(("dynamics[", "c1_initial_state.")) for n in nlp.constraint_names())
    x = _random_point(nlp, 11)
    check_values(m, nlp, x)


def test_deactivated_family_row_is_dropped():
    m = _model(("pendulum", "collocation", "knots"))
    m.dynamics[1, 0].deactivate()
    nlp = OcframeNLP(m)
    assert "dynamics[1,0]" not in nlp.constraint_names()
    check_values(m, nlp, _random_point(nlp, 12))


def test_edited_family_row_is_evaluated_as_written():
    m = _model(("pendulum", "collocation", "knots"))
    m.dynamics[1, 0].set_value(m.dynamics[1, 0].body + m.q[1, 0] ** 3 == 0)
    nlp = OcframeNLP(m)
    check_values(m, nlp, _random_point(nlp, 13))


def test_edited_cost_expression_is_evaluated_as_written():
    m = _model(("pendulum", "collocation", "knots"))
    m.cost.J_s.set_value(m.cost.J_s.expr + m.q[1, 0] ** 4)
    nlp = OcframeNLP(m)
    check_values(m, nlp, _random_point(nlp, 14))


def test_scaling_torques_from_limits_and_gradient_rule_for_rows():
    """Torques scaled by 1 / the largest torque limit (110 N m on the handstand), the slacks by
    their largest start value; each row's largest scaled gradient entry at most 100 at the start
    (Ipopt's own gradient-based rule); a value the user puts in the suffix wins."""
    m = _model(("handstand", "spline-c3", "knots"))
    v = m.tau[0, 3]
    m.scaling_factor[v] = 0.5
    nlp = OcframeNLP(m)
    names = nlp.primals_names()
    sx = nlp.get_primals_scaling()
    tau = np.array([sx[i] for i, n in enumerate(names) if n.startswith("tau[") and n != "tau[0,3]"])
    assert np.allclose(tau, 1 / 110)
    assert sx[names.index("tau[0,3]")] == 0.5
    slack = [i for i, n in enumerate(names) if "aux_p_plus" in n]
    x0 = nlp.init_primals()
    assert np.allclose(sx[slack], 1 / max(1.0, np.abs(x0[slack]).max()))
    assert np.all(sx[[i for i, n in enumerate(names) if n.startswith("coef[")]] == 1.0)
    sg = nlp.get_constraints_scaling()
    J = abs(nlp.evaluate_jacobian().tocsr()).multiply(1 / sx[None, :]).tocsr()
    scaled = np.asarray(J.max(axis=1).todense()).ravel() * sg
    assert np.all(sg <= 1.0) and np.all(scaled <= 100.0 * (1 + 1e-12))
    assert np.any(sg < 1.0)  # the handstand's dynamics rows have large gradients
