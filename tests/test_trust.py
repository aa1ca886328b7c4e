"""Bad input and failure, as a new user meets them: one clear error before Ipopt starts, never a
traceback or a lost result, and a failed solve said to be no optimum."""
from pathlib import Path

import pytest
from conftest import hermite_simpson

from ocframe import OcframeError, solve
from ocframe.cli import main

DATA = Path(__file__).resolve().parent / "data"


def _problem(tmp_path, extra="", replace=()):
    text = (DATA / "double_integrator.toml").read_text().replace('model = "rotor.toml"',
                                                                 f'model = "{DATA / "rotor.toml"}"')
    for a, b in replace:
        text = text.replace(a, b)
    path = tmp_path / "di.toml"
    path.write_text(text + extra)
    return path


def test_nan_in_the_guess_is_one_error_before_ipopt(tmp_path, capsys):
    path = _problem(tmp_path, "[guess]\ninitial = [nan]\n")
    with pytest.raises(OcframeError, match=r"^di\.toml: \[guess\] initial: expected finite numbers, given \[nan\]; "
                                           r"replace nan/inf$"):
        solve(path)
    assert main(["solve", str(path), "--out", str(tmp_path / "out"), "--no-plots"]) == 2
    err = capsys.readouterr().err
    assert "ocframe: error: di.toml: [guess] initial: expected finite numbers" in err
    assert "Traceback" not in err and "iter" not in err


def test_nan_in_an_option_names_the_option(tmp_path):
    path = _problem(tmp_path, replace=[("q = 1.0", "q = nan")])
    with pytest.raises(OcframeError, match=r"di\.toml: \[\[constraints\]\] #2 \(final-state\): plugin 'final-state', "
                                           r"option 'q': expected a number or a list of numbers, not nan"):
        solve(path)


def test_out_under_a_file_fails_before_the_solve(tmp_path, capsys):
    blocker = tmp_path / "a-file"
    blocker.write_text("not a directory")
    path = _problem(tmp_path)
    assert main(["solve", str(path), "--out", str(blocker / "x"), "--no-plots"]) == 2
    err = capsys.readouterr().err
    assert f"ocframe: error: --out {blocker / 'x'}: cannot create the output directory" in err
    assert "solving" not in err  # refused before anything was solved


def test_failed_solve_prints_the_last_iterate_not_zero(tmp_path, capsys):
    text = (DATA / "pendulum_swingup.toml").read_text().replace('model = "pendulum.toml"',
                                                                f'model = "{DATA / "pendulum.toml"}"')
    path = tmp_path / "swing.toml"
    path.write_text(text + "\n[solver.ipopt]\nmax_iter = 2\n")
    out = tmp_path / "failed"
    assert main(["solve", str(path), "--out", str(out), "--no-plots"]) == 1
    text = capsys.readouterr().out
    assert "success: False" in text and "NOT AN OPTIMUM" in text
    J = float(next(line.split()[1] for line in text.splitlines() if line.strip().startswith("J ")))
    assert J != 0.0
    assert (out / "solution.json").exists() and (out / "trajectory.csv").exists()  # the result is kept


def test_solve_with_figures_leaves_no_figure_pool_running(tmp_path, capsys):
    """`ocframe solve` draws its figures in a process pool; it must have joined the pool's manager
    thread before it returns, or the interpreter's exit hook can write to the pipe that thread is
    closing and the command ends in an OSError traceback (Python 3.11)."""
    from concurrent.futures import process

    out = tmp_path / "out"
    assert main(["solve", str(_problem(tmp_path)), "--out", str(out)]) == 0
    assert (out / "torques.png").exists()
    assert [t for t in list(process._threads_wakeups) if t.is_alive()] == []
    assert "Traceback" not in capsys.readouterr().err


FREE = Path(__file__).resolve().parents[1] / "examples" / "handstand" / "free.toml"


def _gap(sol):
    return abs(sol.costs["J_e"] - sol.costs["J_e_quadrature"]) / sol.costs["J_e"]


@pytest.mark.parametrize("alpha", [0.0, 0.01])
def test_collocation_work_as_optimized_is_its_dense_grid_value(alpha):
    """Honest collocation: the energetic criterion the optimizer sees (composite Gauss points along
    the elements' interpolants) agrees with |q' tau| integrated on the 50-point grid within 2 %
    (measured 0.3 %); with Simpson's rule on the collocation points it was 20 J against 71 J.
    Measured on Hermite-Simpson without mesh rounds (conftest.hermite_simpson): on the defaults
    the rounds made this test take minutes."""
    sol = solve(hermite_simpson(FREE, {"scheme": "collocation", "N": 20, "alpha": alpha, "mode": "knots"}))
    assert sol.success
    assert _gap(sol) < 0.02
    assert not sol.extra.get("warnings")


@pytest.mark.parametrize("alpha", [0.0, 0.01])
def test_collocation_work_on_the_rotor(alpha):
    sol = solve(DATA / "bang_rotor.toml", overrides={"alpha": alpha})
    assert sol.success
    assert _gap(sol) < 0.02
    assert sol.costs["J_e"] == pytest.approx((8.0 * (1 - (1 - 0.5) ** 0.5) / 2) ** 2, rel=0.02) if alpha == 0 else True


def test_a_gamed_quadrature_is_said(tmp_path):
    """Simpson's rule on the collocation points lets the optimizer zero q' tau there and work in
    between: the solution says so (Hermite-Simpson's Simpson rule, as measured)."""
    path = tmp_path / "free.toml"
    path.write_text(FREE.read_text().replace('mode = "$mode"', 'mode = "$mode"\nquadrature = "simpson"')
                    .replace('model = "gymnast.toml"', f'model = "{FREE.parent / "gymnast.toml"}"'))
    sol = solve(hermite_simpson(path, {"scheme": "collocation", "N": 10, "alpha": 0.0, "mode": "knots"}))
    assert _gap(sol) > 0.02
    assert any("J_e as optimized" in w for w in sol.extra["warnings"])


@pytest.mark.parametrize("scheme", ["spline-c3", "collocation"])
def test_dense_mode_holds_between_points_with_no_other_setting(scheme):
    """mode = "dense" with no [solver] refine: refinement runs by default, and the state bound
    holds on the 50-point grid (before: 7.3e-6 relative left with the spline, 1.0e-4 with
    collocation, which held nothing between its points)."""
    sol = solve(DATA / "state_constrained.toml", overrides={"scheme": scheme})
    assert sol.success
    v = sol.violations["c3_joint_range.q"]
    assert v["relative"] <= 1e-6
    assert sol.extra["refinement"] and sol.extra["refinement"][0]["added_points"] > 0
    assert sol.objective == pytest.approx(4.0, rel=2e-2)  # Bryson-Denham, J = 4


def test_collocation_without_a_mode_is_dense_and_refined():
    """A collocation file that does not say mode is in the plugin's default mode, dense, and so is
    refined like one that says it (before, refinement read a missing mode as knots: the state bound
    was left 1.0e-4 relative above between the points)."""
    from ocframe import load_problem

    p = load_problem(DATA / "state_constrained.toml", {"scheme": "collocation"})
    del p.parameterization.options["mode"]
    sol = solve(p)
    assert sol.success and sol.parameterization["mode"] == "dense"
    assert sol.extra["refinement"][0]["added_points"] > 0
    assert sol.violations["c3_joint_range.q"]["relative"] <= 1e-6


def test_mesh_refinement_drives_the_dynamics_residual_below_its_tolerance():
    """The passive double pendulum on 4 elements leaves 1.9e-2 N m between its collocation points;
    residual_tol = 1e-3 halves the elements where it is larger until it is not (measured: 4 -> 8 ->
    13 elements, 1.9e-2 -> 2.5e-3 -> 8.1e-4 N m); the free swing stays the optimum."""
    from ocframe import load_problem

    p = load_problem(DATA / "passive_swing.toml", {"N": 4})
    p.solver["residual_tol"] = 1e-3
    sol = solve(p)
    assert sol.success
    rounds = sol.extra["mesh_refinement"]
    assert rounds[0]["max_residual"] > 1e-3 and rounds[0]["elements"] == 4
    assert rounds[-1]["max_residual"] <= 1e-3 and rounds[-1]["elements"] > 4
    assert sol.extra["physics"]["eom_residual"]["max"] <= 1e-3  # the report of the final solution
    assert len(sol.knots) == rounds[-1]["elements"] + 1
    assert sol.objective < 1e-12


def test_mesh_refinement_needs_a_mesh(tmp_path):
    from ocframe import load_problem

    p = load_problem(DATA / "double_integrator.toml")
    p.solver["residual_tol"] = 1e-3
    with pytest.raises(OcframeError, match=r"double_integrator\.toml: \[solver\] residual_tol: spline-c3 has no "
                                           r"mesh to refine; use plugin = \"collocation\""):
        solve(p)


def test_mesh_refinement_to_one_percent_of_the_body_weight_says_what_it_reached():
    """residual_tol = "auto": the tolerance is 1 % of the body weight (m g, in N or N m), and
    solution.json says whether the last round reached it, with no round allowed as with the
    default four, which reach it here."""
    from ocframe import load_model, load_problem

    p = load_problem(DATA / "passive_swing.toml", {"N": 2})
    model = load_model(p.model_path)
    target = 0.01 * model.total_mass * model.gravity
    p.solver.update(residual_tol="auto", mesh_rounds=0)
    short = solve(p)
    last = short.extra["mesh_refinement"][-1]
    assert short.extra["mesh_target"] == {"residual_tol": pytest.approx(target), "rounds": 0,
                                          "ringing_tol": pytest.approx(2 * target),  # no force held: 0 N
                                          "max_residual": last["max_residual"], "max_ringing": 0.0,
                                          "ringing_stalled": 0,
                                          "reached": last["max_residual"] <= target}
    p.solver.update(mesh_rounds=4)
    sol = solve(p)
    assert sol.extra["mesh_target"]["reached"] and sol.extra["physics"]["eom_residual"]["max"] <= target
    p.solver["residual_tol"] = "sometimes"
    with pytest.raises(OcframeError, match=r"residual_tol: expected a positive residual in N m, \"auto\""):
        solve(p)
