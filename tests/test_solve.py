"""End-to-end solves against optimal controls known independently of ocframe.

* the double integrator (tests/data/double_integrator.toml): u = 6 - 12 t, J = 6, exactly
  representable by both parameterizations, so every N must hit it to solver tolerance;
* the pendulum swing-up (tests/data/pendulum_swingup.toml): the optimum is computed here from
  Pontryagin's conditions with scipy's solve_bvp, and both parameterizations must converge to it;
* a failed solve is data (success = False, Ipopt's status, saved and loaded back);
* bad input raises OcframeError naming the culprit.
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_bvp

from ocframe import OcframeError, Solution, build, load_problem, solve

DATA = Path(__file__).resolve().parent / "data"
DOUBLE_INTEGRATOR = DATA / "double_integrator.toml"
SWINGUP = DATA / "pendulum_swingup.toml"
SCHEMES = ["spline-c3", "collocation"]


# ---- double integrator ----------------------------------------------------------------------------
@pytest.mark.parametrize("N", [2, 4, 8])
@pytest.mark.parametrize("scheme", SCHEMES)
def test_double_integrator(scheme, N):
    sol = solve(DOUBLE_INTEGRATOR, overrides={"N": N, "scheme": scheme})
    assert sol.success, sol
    assert sol.status == 0
    assert sol.objective == pytest.approx(6.0, rel=1e-8)
    assert sol.costs["J"] == pytest.approx(6.0, rel=1e-8)
    assert sol.costs["J_s"] == pytest.approx(6.0, rel=1e-8)
    t = np.linspace(0.0, 1.0, 101)
    tr = sol.trajectory(t)
    for key in ("q", "qd", "qdd", "tau"):
        assert tr[key].shape == (len(t), 1)
    np.testing.assert_allclose(tr["tau"][:, 0], 6 - 12 * t, rtol=0, atol=1e-6)
    np.testing.assert_allclose(tr["qdd"][:, 0], 6 - 12 * t, rtol=0, atol=1e-6)
    np.testing.assert_allclose(tr["qd"][:, 0], 6 * t - 6 * t**2, rtol=0, atol=1e-6)
    np.testing.assert_allclose(tr["q"][:, 0], 3 * t**2 - 2 * t**3, rtol=0, atol=1e-6)


# ---- pendulum swing-up ----------------------------------------------------------------------------
# pendulum.toml: rod of mass m = 1, length 1, centre of mass at c = 0.5, inertia 1/12 about it; the
# pivot link is the fixed root, so q is the rod's absolute angle (0 along +x, y_G = c sin q) and
#   I_p q'' + m g c cos q = tau,   I_p = 1/12 + m c^2 = 1/3,   m g c = 4.905.
I_P = 1.0 / 12.0 + 0.25
MGC = 9.81 * 0.5


def pontryagin_swingup(T):
    """The optimum of min 1/2 int tau^2 from (q, q') = (-pi/2, 0) to (pi/2, 0) in time T.

    States (q, w), costates (p1, p2), H = tau^2/2 + p1 w + p2 (tau - MGC cos q) / I_P:
    dH/dtau = 0 gives tau = -p2 / I_P; p1' = -dH/dq = -p2 MGC sin q / I_P; p2' = -dH/dw = -p1.
    A fifth state accumulates the cost. Returns (J*, sol(t) -> (q, w, p1, p2, J), tau(t))."""

    def rhs(t, y):
        q, w, p1, p2, _ = y
        tau = -p2 / I_P
        return np.vstack([w, (tau - MGC * np.cos(q)) / I_P, -p2 * MGC * np.sin(q) / I_P, -p1,
                          0.5 * tau**2])

    def bc(a, b):
        return np.array([a[0] + math.pi / 2, a[1], b[0] - math.pi / 2, b[1], a[4]])

    t = np.linspace(0.0, T, 101)
    q = -math.pi / 2 + math.pi * t / T  # the same straight swing the problem file guesses
    y0 = np.vstack([q, np.full_like(t, math.pi / T), np.zeros_like(t), -I_P * MGC * np.cos(q),
                    np.zeros_like(t)])
    res = solve_bvp(rhs, bc, t, y0, tol=1e-10, max_nodes=200000)
    assert res.success, res.message
    return float(res.sol(T)[4]), res.sol, (lambda s: -res.sol(s)[3] / I_P)


@pytest.fixture(scope="module")
def swingup_optimum():
    T = load_problem(SWINGUP).duration
    J, sol, tau = pontryagin_swingup(T)
    # Pontryagin's answer is a genuine trajectory of the pendulum: integrating the dynamics forward
    # under its tau from rest at -pi/2 lands upright at rest.
    from scipy.integrate import solve_ivp

    fwd = solve_ivp(lambda t, y: [y[1], (tau(t) - MGC * np.cos(y[0])) / I_P, 0.5 * tau(t) ** 2],
                    (0.0, T), [-math.pi / 2, 0.0, 0.0], rtol=1e-11, atol=1e-11)
    assert fwd.y[0, -1] == pytest.approx(math.pi / 2, abs=1e-6)
    assert fwd.y[1, -1] == pytest.approx(0.0, abs=1e-6)
    assert fwd.y[2, -1] == pytest.approx(J, rel=1e-7)
    return T, J, sol, tau


@pytest.mark.parametrize("scheme", SCHEMES)
def test_pendulum_swingup_converges_to_pontryagin(scheme, swingup_optimum):
    T, J_star, bvp, tau_star = swingup_optimum
    errors, finest = [], None
    for N in (4, 8, 16):
        sol = solve(SWINGUP, overrides={"N": N, "scheme": scheme})
        assert sol.success, (N, sol)
        assert sol.costs["J_s"] == pytest.approx(sol.objective, rel=1e-10)
        errors.append(abs(sol.objective - J_star) / J_star)
        finest = sol
    assert errors[0] > errors[1] > errors[2], f"{scheme}: relative cost errors {errors} do not decrease"
    assert errors[2] < 1e-3, f"{scheme}: N = 16 is {errors[2]:.2e} from J* = {J_star:.8g}"
    # ...and the trajectory is Pontryagin's.
    t = np.linspace(0.0, T, 61)
    tr = finest.trajectory(t)
    np.testing.assert_allclose(tr["q"][:, 0], bvp(t)[0], rtol=0, atol=2e-3)
    np.testing.assert_allclose(tr["qd"][:, 0], bvp(t)[1], rtol=0, atol=1e-2)
    scale = np.max(np.abs(tau_star(t)))
    np.testing.assert_allclose(tr["tau"][:, 0], tau_star(t), rtol=0, atol=2.5e-2 * scale)
    assert tr["q"][0, 0] == pytest.approx(-math.pi / 2, abs=1e-8)
    assert tr["q"][-1, 0] == pytest.approx(math.pi / 2, abs=1e-8)


# ---- a failed solve is data ------------------------------------------------------------------------
def test_failed_solve_is_data(tmp_path):
    problem = load_problem(SWINGUP)
    problem.solver = {"ipopt": {"max_iter": 2}}
    sol = solve(problem)
    assert sol.success is False
    assert sol.status == -1  # Ipopt's Maximum_Iterations_Exceeded
    assert sol.status_msg == "Maximum number of iterations exceeded (can be specified by an option)."
    assert sol.iterations == 2
    assert math.isfinite(sol.objective)
    out = sol.save(tmp_path / "failed")
    d = json.loads((out / "solution.json").read_text())
    assert d["success"] is False
    assert d["status_code"] == -1
    assert d["status"] == sol.status_msg
    back = Solution.load(out)
    assert back.success is False
    assert back.status == -1
    assert back.status_msg == sol.status_msg
    assert back.objective == pytest.approx(sol.objective, rel=1e-12)
    assert back.costs["J_s"] == pytest.approx(sol.costs["J_s"], rel=1e-12)
    t = sol.grid()[::13]  # a loaded solution interpolates its saved grid: compare on that grid
    np.testing.assert_allclose(back.trajectory(t)["q"], sol.trajectory(t)["q"], rtol=0, atol=1e-8)


# ---- bad input -------------------------------------------------------------------------------------
def _problem_file(tmp_path, text, name="bad.toml"):
    """A problem file in tmp_path on the rotor model."""
    path = tmp_path / name
    path.write_text(f'model = "{DATA / "rotor.toml"}"\nduration = 1.0\n' + text)
    return path


def test_solve_and_build_leave_the_garbage_collector_as_they_found_it():
    """solve() and build() pause Python's cyclic collector while they run (a Pyomo model is too
    many objects for it to walk again and again); they must hand it back in every case: after an
    optimum, after bad input, and left off when the caller had it off."""
    import gc

    seen = []
    assert gc.isenabled()
    sol = solve(DOUBLE_INTEGRATOR, overrides={"N": 2}, progress=lambda *_: seen.append(gc.isenabled()))
    assert sol.success and seen and not any(seen)  # off during Ipopt's iterations
    assert gc.isenabled()
    with pytest.raises(OcframeError, match="spline-c4"):
        build(load_problem(DOUBLE_INTEGRATOR, {"scheme": "spline-c4"}))
    assert gc.isenabled()
    with pytest.raises(OcframeError, match="spline-c4"):
        solve(DOUBLE_INTEGRATOR, overrides={"scheme": "spline-c4"})
    assert gc.isenabled()
    gc.disable()
    try:
        solve(DOUBLE_INTEGRATOR, overrides={"N": 2})
        assert not gc.isenabled()
    finally:
        gc.enable()


def test_unknown_parameter_override():
    with pytest.raises(OcframeError, match=r"--set Nx: no such parameter; \[parameters\] defines N, scheme"):
        load_problem(DOUBLE_INTEGRATOR, {"Nx": 3})


def test_ill_typed_parameter_override():
    with pytest.raises(OcframeError, match=r"--set N='four': expected an integer like the default 4"):
        load_problem(DOUBLE_INTEGRATOR, {"N": "four"})


def test_unknown_parameterization_plugin_lists_available():
    problem = load_problem(DOUBLE_INTEGRATOR, {"scheme": "spline-c4"})
    with pytest.raises(OcframeError, match=r"no ocframe\.parameterizations plugin named 'spline-c4'; "
                                           r"available: .*collocation.*spline-c3"):
        build(problem)
    with pytest.raises(OcframeError, match="spline-c4"):
        solve(DOUBLE_INTEGRATOR, overrides={"scheme": "spline-c4"})


def test_unknown_cost_and_constraint_plugins_list_available(tmp_path):
    path = _problem_file(tmp_path, '[parameterization]\nplugin = "collocation"\n'
                                   '[cost]\nplugin = "sthenik"\n')
    with pytest.raises(OcframeError, match=r"no ocframe\.costs plugin named 'sthenik'; available: .*sthenic"):
        solve(path)
    path = _problem_file(tmp_path, '[parameterization]\nplugin = "collocation"\n'
                                   '[cost]\nplugin = "sthenic"\nweights = 1.0\n'
                                   '[[constraints]]\nplugin = "initial_state"\nq = 0.0\n')
    with pytest.raises(OcframeError, match=r"no ocframe\.constraints plugin named 'initial_state'; "
                                           r"available: .*initial-state"):
        solve(path)


@pytest.mark.parametrize("table, plugin, option", [
    ('[parameterization]\nplugin = "spline-c3"\nNN = 4\n[cost]\nplugin = "sthenic"\nweights = 1.0\n',
     "spline-c3", "NN"),
    ('[parameterization]\nplugin = "collocation"\n[cost]\nplugin = "sthenic"\nweight = 1.0\n',
     "sthenic", "weight"),
    ('[parameterization]\nplugin = "collocation"\n[cost]\nplugin = "sthenic"\nweights = 1.0\n'
     '[[constraints]]\nplugin = "final-state"\nq = 1.0\nqdot = 0.0\n', "final-state", "qdot"),
])
def test_misnamed_option_names_plugin_and_option(tmp_path, table, plugin, option):
    path = _problem_file(tmp_path, table)
    with pytest.raises(OcframeError, match=rf"bad\.toml: .*plugin '{plugin}' has no option '{option}'; "
                                           r"its options are "):
        solve(path)


def test_bad_state_value_names_its_unit(tmp_path):
    """The unit of initial-state's values is the one its option ``unit`` names."""
    path = _problem_file(tmp_path, '[parameterization]\nplugin = "collocation"\n[cost]\nplugin = "sthenic"\n'
                                   '[[constraints]]\nplugin = "initial-state"\nunit = "deg"\nqd = "fast"\n')
    with pytest.raises(OcframeError, match=r"option 'qd': expected .* in rad/s \(deg/s with unit = \"deg\"\), "
                                           r"given 'fast'"):
        solve(path)


def test_unknown_top_level_key(tmp_path):
    path = _problem_file(tmp_path, '[parameterisation]\nplugin = "collocation"\n')
    with pytest.raises(OcframeError, match=r"bad\.toml: unknown key 'parameterisation'"):
        load_problem(path)


FREE = Path(__file__).resolve().parents[1] / "examples" / "handstand" / "free.toml"


def test_dense_mode_starts_from_the_knots_optimum():
    """Dense mode first solves the same problem in knots mode; the dense solve starts from it, and
    the iterations of the knots solve and of every refinement round add up to the total."""
    problem = load_problem(FREE, {"alpha": 1.0, "N": 3, "mode": "dense"})
    knots = solve(load_problem(FREE, {"alpha": 1.0, "N": 3, "mode": "knots"}))
    sol = solve(problem)
    start = sol.extra["dense_start"]
    assert start["used"] and start["mode"] == "knots"
    assert start["J"] == pytest.approx(knots.costs["J"], rel=1e-9)
    assert start["iterations"] == knots.iterations
    assert sol.iterations == start["iterations"] + sum(r["iterations"] for r in sol.extra["refinement"])
    assert sol.costs["J"] >= knots.costs["J"] * (1 - 1e-6)  # more constraints, never a lower optimum
    assert max(v["relative"] for v in sol.violations.values()) <= 1e-6


def test_dense_start_guess_and_bad_value():
    problem = load_problem(FREE, {"alpha": 1.0, "N": 3, "mode": "dense"})
    problem.solver["dense_start"] = "guess"
    sol = solve(problem)
    assert "dense_start" not in sol.extra
    assert sol.iterations == sum(r["iterations"] for r in sol.extra["refinement"])
    problem.solver["dense_start"] = "knot"
    with pytest.raises(OcframeError, match=r"\[solver\] dense_start: expected \"knots\" or \"guess\""):
        solve(problem)


def test_dense_mode_continues_from_a_given_solution():
    """A Solution passed as guess (continuation) is used as it is, without the knots start."""
    first = solve(load_problem(FREE, {"alpha": 1.0, "N": 3, "mode": "dense"}))
    sol = solve(load_problem(FREE, {"alpha": 0.5, "N": 3, "mode": "dense"}), guess=first)
    assert sol.success and "dense_start" not in sol.extra


def test_solve_leaves_the_problem_it_is_given_as_it_was():
    """Dense-mode refinement lays its rounds out (constraint points, held pieces, durations) on a
    copy: the caller's Problem can be solved again, or compared, as it was written."""
    import copy

    from ocframe import load_problem

    problem = load_problem(DATA / "state_constrained.toml", {"scheme": "spline-c3"})
    problem.parameterization.options["mode"] = "dense"
    before = copy.deepcopy(problem)
    sol = solve(problem)
    assert sol.success and sol.extra.get("refinement")
    assert problem == before


def test_a_solution_shows_itself_in_a_notebook(tmp_path):
    """Solution._repr_html_ (what Jupyter displays): one table with the status, the costs, the
    violations and the physics report, the same in memory and loaded from its files; under it,
    since import ocframe registers the report view, the interactive report in an iframe."""
    from ocframe import load_problem

    sol = solve(load_problem(DATA / "state_constrained.toml", {"scheme": "spline-c3"}))
    page = sol._repr_html_()
    assert page.startswith("<table>") and page.count("</table>") == 1
    assert page.endswith("</iframe>") and "title='ocframe report'" in page
    for text in ("optimal", "J_s", "equations of motion", "violation"):
        assert text in page
    sol.save(tmp_path)
    loaded = Solution.load(tmp_path)._repr_html_()
    assert "equations of motion" in loaded and f"{sol.costs['J']:.6g}" in loaded
