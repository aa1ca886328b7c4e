"""``solve(problem) -> Solution``: build the Pyomo model, hand it to Ipopt, keep everything.

A failed or interrupted solve is data, not an exception: it returns a Solution with
``success = False`` and Ipopt's own status, which ``save`` writes like any other. Bad input raises
:class:`ocframe.OcframeError` before Ipopt starts.
"""
from __future__ import annotations

import contextlib
import copy
import gc
import json
import math
import signal
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pyomo.environ as pyo

from . import _registry
from ._errors import OcframeError
from ._guess import guess_trajectory
from ._model import load_model
from ._nlp import OcframeNLP
from ._problem import Problem, load_problem
from .spline import interval_of
from .transcription import (Transcription, add_contribution, add_dynamics, applied_forces, drop_repeated_rows,
                            drop_unread_torques,
                            drop_unused_jerk, restore_unread_torques, rows_as_variable_bounds, set_objective,
                            set_scaling)
from .protocols import Contribution, Context, check_options

#: Ipopt options ocframe sets unless the problem's [solver.ipopt] says otherwise.
#: MUMPS ordering AMF: what MUMPS picks itself on knots-mode problems; on dense-mode ones it would
#: pick QAMD, measured 190 against 125 ms per iteration (free handstand, N = 20, dense).
DEFAULT_IPOPT = {"tol": 1e-8, "max_iter": 3000, "print_level": 0, "sb": "yes", "mu_strategy": "adaptive",
                 "mumps_pivot_order": 2}
#: ... and with ``hessian = "limited-memory"``. Three L-BFGS pairs instead of Ipopt's 6: every
#: iteration's low-rank KKT solve gets cheaper (measured on the free handstand, N = 20: 44 ms
#: against 54 ms per iteration, 104 ms with 20 pairs) and the iteration counts stayed comparable.
DEFAULT_LIMITED_MEMORY = {"hessian_approximation": "limited-memory", "limited_memory_max_history": 3}

SAMPLES_PER_INTERVAL = 50
#: Dense-mode refinement rounds when [solver] refine is not given.
DEFAULT_REFINE = 5


@dataclass
class Built:
    problem: Problem
    ctx: Context
    transcription: Transcription
    contributions: dict  # block name -> (PluginSpec, Contribution, families)
    build_time: float


def _call(fn, ctx, options, where):
    """A plugin's build, its errors prefixed with the problem file and table that named it."""
    try:
        return fn(ctx, options)
    except OcframeError as exc:
        raise OcframeError(f"{where}: {exc}") from None


_MODELS: dict = {}  # (path, text) -> Model: its SymPy derivations, made once per process


def _model(path):
    """The model of a file, shared by every build of this process while the file reads the same:
    a dense solve builds four times, and each fresh Model derived its SymPy equations again."""
    path = Path(path)
    try:
        key = (str(path.resolve()), path.read_bytes())
    except OSError:
        return load_model(path)  # its own clear error
    if key not in _MODELS:
        _MODELS[key] = load_model(path)
    return _MODELS[key]


@contextlib.contextmanager
def _collector_paused():
    """Python's cyclic garbage collector off for the duration (restored as it was). A Pyomo model
    is hundreds of thousands of tracked objects built in one go, and each full collection the
    growing heap triggers walks all of them: measured on the README's main problem (2-core AMD
    EPYC), three dense builds took 3.9 s with the collector on and 0.9 s with it off, and solve()
    outside Ipopt 4.0-4.2 s against 5.3-6.2 s, the same 376 iterations and optimum. Nothing is lost: the garbage
    (earlier rounds' models, whose Pyomo components refer to each other) is collected when the
    collector runs again; the process peaks about 100 MB higher meanwhile."""
    was = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if was:
            gc.enable()


@_collector_paused()
def build(problem: Problem, guess=None) -> Built:
    """The Pyomo model of a problem (see ocframe.transcription for its layout)."""
    t0 = time.perf_counter()
    model = _model(problem.model_path)
    ctx = Context(model, problem.duration, parameters=problem.parameters,
                  duration_bounds=problem.duration_bounds)
    ctx.guess = guess if guess is not None else problem.guess
    ctx.problem_dir = problem.path.parent
    _call(lambda c, _: guess_trajectory(c), ctx, None, problem.path.name)  # bad [guess]: before anything
    spec = problem.parameterization
    plugin = _registry.load("parameterizations", spec.plugin)
    caps = getattr(plugin, "capabilities", frozenset())
    _check_capabilities(problem, model, caps)
    ctx.plugin = spec.plugin
    tr = _call(plugin.build, ctx, check_options(plugin, spec.options, spec.where), spec.where)
    contributions, forces, force_symbols = {}, [], []
    for k, cspec in enumerate(problem.constraints, start=1):
        cplug = _registry.load("constraints", cspec.plugin)
        ctx.plugin = cspec.plugin
        contrib = _call(cplug.build, ctx, check_options(cplug, cspec.options, cspec.where), cspec.where)
        if contrib.generalized_force is not None:
            if "underactuated" not in caps:
                raise OcframeError(
                    f"{cspec.where}: [parameterization] {spec.plugin} cannot hold contact forces (it computes "
                    f"every torque by inverse dynamics); use plugin = \"collocation\" in [parameterization]")
            forces.append(contrib.generalized_force)
            force_symbols += [s for aux in contrib.auxiliaries for s in aux.symbols]
        name = f"c{k}_{cspec.plugin.replace('-', '_')}"
        fams, _ = add_contribution(ctx, tr, name, contrib, cspec.where, hold=problem.hold)
        contributions[name] = (cspec, contrib, fams)
    placed = [(c, fd) for _, contrib, fams in contributions.values() for c, fd in zip(contrib.constraints, fams)]
    drop_repeated_rows(tr, placed)
    rows_as_variable_bounds(tr, placed)
    if forces:
        add_dynamics(ctx, tr, forces, force_symbols)
        _start_forces(ctx, tr, contributions)
    cost_plugin = _registry.load("costs", problem.cost.plugin)
    ctx.plugin = problem.cost.plugin
    contrib = _call(cost_plugin.build, ctx, check_options(cost_plugin, problem.cost.options, problem.cost.where),
                    problem.cost.where)
    fams, terms = add_contribution(ctx, tr, "cost", contrib, problem.cost.where)
    contributions["cost"] = (problem.cost, contrib, fams)
    set_objective(tr, terms)
    drop_unused_jerk(tr)
    if not forces:  # after every reader of the torques is in place
        add_dynamics(ctx, tr, points=drop_unread_torques(ctx, tr))
    set_scaling(tr, ctx)
    return Built(problem, ctx, tr, contributions, time.perf_counter() - t0)


def _time_scale(built):
    """T / T_guess: a free duration's optimum rescales the times of the transcription, which is laid
    out at the guessed duration (1 when the duration is fixed)."""
    tr = built.transcription
    return float(pyo.value(tr.duration_var)) / built.ctx.duration if tr.duration_var is not None else 1.0


def _check_capabilities(problem, model, caps):
    """What a model or problem needs of its parameterization, refused with the fix before building."""
    name = problem.parameterization.plugin
    where = f"{problem.path.name}: [parameterization] plugin = {name!r}"
    if model.underactuated and "underactuated" not in caps:
        raise OcframeError(
            f"{where}: the model {Path(problem.model_path).name} has unactuated coordinates "
            f"({', '.join(model.passive_names)}) whose equations of motion {name} cannot hold between its "
            f"points (it computes every torque by inverse dynamics); use plugin = \"collocation\"")
    if problem.duration_bounds is not None and "free-duration" not in caps:
        raise OcframeError(f"{where}: cannot make the duration free; use plugin = \"collocation\", or give "
                           "duration as a number of seconds")


def _start_forces(ctx, tr, contributions):
    """Start values of the torques and contact forces: at each point, the least-squares solution
    of S^T tau + sum J^T F = M q'' + C + G at the guessed motion (what the guess asks of the
    actuators and the environment together), instead of forces at zero."""
    import sympy as sp

    model, m = ctx.model, tr.model
    unknowns, var_of, forces = list(ctx.tau), {}, []
    for name, (spec, contrib, fams) in contributions.items():
        if contrib.generalized_force is None:
            continue
        forces.append(contrib.generalized_force)
        block = m.component(name)
        for aux in contrib.auxiliaries:
            unknowns += list(aux.symbols)
            var_of.update({s: (block.component(f"aux_{aux.name}"), k) for k, s in enumerate(aux.symbols)})
    A = sp.Matrix(applied_forces(ctx, forces)).jacobian(sp.Matrix(unknowns))  # linear in the unknowns
    fA = sp.lambdify(ctx.q, A, "numpy")
    pts = np.asarray(tr.sets["dynamics"], int)
    q, qd, qdd = (np.array([[pyo.value(v[p, j]) for j in range(len(ctx.q))] for p in pts])
                  for v in (m.q, m.qd, m.qdd))
    b = model.inverse_dynamics(q, qd, qdd)
    tau = m.component("tau")
    for i, p in enumerate(pts):
        x = np.linalg.lstsq(np.asarray(fA(*q[i]), float), b[i], rcond=None)[0]
        for a in range(len(ctx.tau)):
            if tau[p, a].value is not None:  # a start: it may lie beyond a bound (Ipopt pushes it in)
                tau[p, a].set_value(float(x[a]), skip_validation=True)
        for k, s in enumerate(unknowns[len(ctx.tau):]):
            var, c = var_of[s]
            var[i, c].set_value(float(x[len(ctx.tau) + k]), skip_validation=True)


class _Interrupt:
    """Ctrl-C stops Ipopt at the end of its iteration (status User_Requested_Stop), so the iterate
    reached so far is returned and saved instead of lost."""

    def __init__(self):
        self.hit = False

    def __enter__(self):
        try:
            self._old = signal.signal(signal.SIGINT, self._handler)
        except ValueError:  # not the main thread
            self._old = None
        return self

    def _handler(self, *_):
        self.hit = True

    def __exit__(self, *exc):
        if self._old is not None:
            signal.signal(signal.SIGINT, self._old)


@_collector_paused()
def solve(problem, *, guess=None, progress=None, overrides=None) -> "Solution":
    """Solve a problem (a Problem or the path of a problem file). ``progress(it, obj, inf_pr,
    inf_du)`` is called at each Ipopt iteration; ``guess`` may be a Solution to start from.
    In dense mode the same problem is solved first in knots mode and the dense solve starts from
    that optimum (see _knots_start), then refines (_refine); iterations and wall time add up.
    A multi-phase problem (ocframe.phases) is solved as one NLP over all its phases."""
    from .phases import PhasedProblem, solve_phases

    if not isinstance(problem, (Problem, PhasedProblem)):
        problem = load_problem(problem, overrides)
    if isinstance(problem, PhasedProblem):
        return solve_phases(problem, guess=guess, progress=progress)
    guess, start = _knots_start(problem, guess, progress)
    if start is not None and start.message == "interrupted by the user":
        return start
    # Held near their bounds from the knots-mode start on; from a given start, everywhere at first.
    problem.hold = None
    margin = hold_margin(problem) if start is not None and start.status in (0, 1) else math.inf
    if math.isfinite(margin):
        problem.hold = held_pieces(start, None, margin, float(problem.solver.get("refine_tol", 1e-6)))
    built = build(problem, guess)
    sol = solve_built(built, progress=progress)
    if start is None:
        return _refine_mesh(problem, _refine(problem, built, sol, progress), progress)
    _count_earlier(sol, start)
    sol = _refine(problem, built, sol, progress, base_iterations=start.iterations)
    sol.extra["dense_start"] = {"mode": "knots", "status": start.status_msg, "J": start.costs.get("J"),
                                "iterations": start.iterations, "wall_time_s": start.wall_time_s,
                                "cpu_time_s": start.cpu_time_s,
                                "used": start.status in (0, 1)}
    return _refine_mesh(problem, sol, progress)


def _element_residuals(sol):
    """Largest |equations-of-motion residual| (N m or N) on the saved grid within each element."""
    from .physics import residual

    traj = sol.trajectory()
    res, _ = residual(sol._built.ctx.model, traj, list(sol.actuated_names), sol.extra.get("contact_forces", []))
    worst = np.abs(res).max(axis=1)
    t, k = np.asarray(traj["t"]), np.asarray(sol.knots)
    elem = interval_of(k, t)
    out = np.zeros(len(k) - 1)
    np.maximum.at(out, elem, worst)
    return out


def _refine_mesh(problem, sol, progress):
    """Mesh refinement on the equations of motion (``[solver] residual_tol``, N m): while the
    residual between collocation points exceeds the tolerance in some elements, halve those
    elements and solve again from the previous solution (at most ``mesh_rounds``, default 4).
    Needs a parameterization with a ``mesh`` option (collocation)."""
    tol = residual_tol(problem.solver, problem.path.name, [problem])
    if tol is None:
        return sol
    rounds = int(problem.solver.get("mesh_rounds", 4))
    history = []
    for k in range(rounds + 1):
        worst = _element_residuals(sol)
        bad = np.nonzero(worst > tol)[0]
        history.append({"round": k, "elements": len(worst), "max_residual": float(worst.max()),
                        "split": len(bad), "status": sol.status_msg})
        if not len(bad) or sol.status not in (0, 1) or k == rounds:
            break
        lay_out_mesh_round(problem, sol, bad)
        problem.solver = mesh_round_solver(problem.solver)
        built = build(problem, guess=sol)
        new = _refine(problem, built, solve_built(built, progress=progress), progress)
        _count_earlier(new, sol)
        sol = new
    sol.extra["mesh_refinement"] = history
    return sol


def residual_tol(solver, name, problems):
    """``[solver] residual_tol`` (N m) checked, or None; every problem's parameterization must have a
    mesh to refine."""
    tol = solver.get("residual_tol")
    if tol is None:
        return None
    where = f"{name}: [solver] residual_tol"
    if not isinstance(tol, (int, float)) or isinstance(tol, bool) or not tol > 0:
        raise OcframeError(f"{where}: expected a positive residual in N m, given {tol!r}")
    for problem in problems:
        plugin = _registry.load("parameterizations", problem.parameterization.plugin)
        if "mesh" not in getattr(plugin, "options", {}):
            raise OcframeError(f"{where}: {problem.parameterization.plugin} has no mesh to refine; "
                               "use plugin = \"collocation\" or remove residual_tol")
    return float(tol)


def lay_out_mesh_round(problem, sol, bad):
    """The next mesh round's problem: laid out as a refinement round's (lay_out_round: a free
    duration at the optimum found, refinement's points kept as fractions of it), and the elements
    ``bad`` of ``sol`` halved (the mesh as fractions of T; none, the mesh stays)."""
    added = [t / problem.duration for t in problem.parameterization.options.get("extra_times", [])]
    lay_out_round(problem, sol, added)
    if not len(bad):
        return
    frac = np.asarray(sol.knots, float) / sol.duration
    frac = np.sort(np.concatenate([frac, (frac[bad] + frac[bad + 1]) / 2]))
    frac[0], frac[-1] = 0.0, 1.0
    problem.parameterization.options["mesh"] = frac.tolist()
    problem.parameterization.options["N"] = len(frac) - 1


def _count_earlier(sol, earlier):
    """A solve continued from ``earlier`` reports the iterations and times of both."""
    sol.iterations += earlier.iterations
    sol.wall_time_s += earlier.wall_time_s
    sol.cpu_time_s += earlier.cpu_time_s
    sol.eval_time_s += earlier.eval_time_s


def _knots_start(problem, guess, progress):
    """Dense mode starts from the knots-mode optimum of the same problem (``[solver] dense_start =
    "knots"``, the default; ``"guess"`` starts from the problem's guess). Measured on the free
    handstand, N = 20: from the knots optimum the dense solve reaches J = 1.857 (alpha = 1) and
    0.187 (alpha = 0.01), from the file's guess 2.783 and 0.267 -- worse local minima. A Solution
    passed as ``guess`` (continuation) is used as it is: a neighbouring dense optimum is the
    better start. Returns the guess to use and the knots-mode Solution (None when not used); a
    failed knots solve leaves the guess as it was."""
    choice = problem.solver.get("dense_start", "knots")
    if choice not in ("knots", "guess"):
        raise OcframeError(f"{problem.path.name}: [solver] dense_start: expected \"knots\" or \"guess\", "
                           f"given {choice!r}")
    plugin = _registry.load("parameterizations", problem.parameterization.plugin)
    mode = plugin.options.get("mode")
    if (choice == "guess" or isinstance(guess, Solution) or problem.parameterization.options.get("mode") != "dense"
            or mode is None or "knots" not in (mode.choices or ())):
        return guess, None
    knots = copy.deepcopy(problem)
    knots.parameterization.options["mode"] = "knots"
    knots.parameterization.options.pop("extra_times", None)
    start = solve_built(build(knots, guess), progress=progress)
    return (start if start.status in (0, 1) else guess), start


#: Dense-mode refinement holds a path constraint between the knots only on the subintervals where
#: it runs within this fraction of its own excursion of a bound (or beyond): ``[solver] hold_margin``.
DEFAULT_HOLD_MARGIN = 0.05


def hold_margin(problem):
    """[solver] hold_margin; by default DEFAULT_HOLD_MARGIN for a parameterization with the "hold"
    capability (spline-c3), else inf (every constraint everywhere). Collocation does not declare it:
    measured on the somersault flight (N = 20, alpha = 1), held near its bounds only it ended in a
    worse local optimum (J = 0.6005 against 0.3565 held everywhere)."""
    plugin = _registry.load("parameterizations", problem.parameterization.plugin)
    default = DEFAULT_HOLD_MARGIN if "hold" in getattr(plugin, "capabilities", ()) else math.inf
    margin = problem.solver.get("hold_margin", default)
    if isinstance(margin, bool) or not isinstance(margin, (int, float)) or margin < 0:
        raise OcframeError(f"{problem.path.name}: [solver] hold_margin: expected a fraction >= 0 (inf: every "
                           f"constraint on every subinterval), given {margin!r}")
    return float(margin)


def held_pieces(sol, hold, margin, tol):
    """Where each row of each path constraint is held between the knots next: ``hold`` (family ->
    one list of subintervals per row) and every subinterval where ``sol`` violates the row by more
    than ``tol`` or runs within ``margin`` of its bound on the 50-per-subinterval grid. Rows far
    from their bounds do not shape the optimum but cost the KKT factorization as much as active
    ones: measured on the constrained handstand (N = 20, alpha = 0.01), 652 of the 720 (row,
    subinterval) pairs run farther than 2 % of their excursion from their bounds at the dense
    optimum; held row by row rather than family by family, 88 (row, subinterval) pairs against
    306 run within 5 % of their bounds at the knots-mode optimum."""
    t, per_family = sol._violation_rows[0], sol._family_rows
    knots = np.asarray(sol.knots, float)
    piece = interval_of(knots, t)
    out = {}
    for key, (viol, slack) in per_family.items():
        before = (hold or {}).get(key) or [()] * viol.shape[1]
        out[key] = [sorted(set(map(int, was)) | set(map(int, np.unique(piece[(viol[:, r] > tol) | (slack[:, r] < margin)]))))
                    for r, was in enumerate(before)]
    return out


#: A refinement round starts warm from the previous one when it adds at most this fraction of its points.
WARM_FRACTION = 0.2


def _refine(problem, built, sol, progress, base_iterations=0):
    """Dense-mode refinement: while some path constraint is violated on the 50-per-subinterval grid
    by more than ``refine_tol`` (relative), add the violating grid times as constraint points and
    solve again from the previous solution (at most ``refine`` rounds, 5 unless ``[solver] refine``
    says otherwise: dense mode means what it says). Needs a parameterization with the "refine"
    capability (an ``extra_times`` option) in a mode where path points are dense. With a free
    duration the points are kept as fractions of it, and each round starts from the last optimal
    duration."""
    rounds = int(problem.solver.get("refine", DEFAULT_REFINE))
    tol = float(problem.solver.get("refine_tol", 1e-6))
    if rounds <= 0 or not refines(problem):
        sol.__dict__.pop("_point", None)
        return sol
    T0 = problem.duration
    added = [t / T0 for t in problem.parameterization.options.get("extra_times", [])]  # fractions of T
    history = []
    margin = hold_margin(problem)
    for k in range(rounds):
        times = violated_fractions(sol, added, tol)
        history.append(refinement_round(k, sol, len(times), history, base_iterations))
        if problem.hold is not None:
            history[-1]["held_pieces"] = {f: sum(map(len, v)) for f, v in problem.hold.items()}
        hold = problem.hold if problem.hold is None else held_pieces(sol, problem.hold, margin, tol)
        # Held on the whole grid, the optimum stays one when more rows come within the margin of
        # their bounds: rows it satisfies, with zero multipliers, leave it a KKT point. Measured
        # (mumps_pivtol = 1e-4 on the constrained handstand): such a round took 21 iterations for nothing.
        # Ipopt's Solved_To_Acceptable_Level (status 1) is converged too: refine on from it.
        if (not times and (hold == problem.hold or not sol._violating_times(tol))) or sol.status not in (0, 1):
            break
        problem.hold = hold
        added = sorted(added + times)
        lay_out_round(problem, sol, added)
        # Warm only after a few added points: measured on the four N = 20 handstands, after adding
        # 1-49 points to 200-380 a warm round took 9-29 iterations against 18-47 cold, after adding
        # 50-177 it took 45-94 against 19-66 (Ipopt's barrier is near zero, the new rows violated).
        few = len(times) <= WARM_FRACTION * len(built.transcription.times)
        built = build(problem, guess=sol)
        new = solve_built(built, progress=progress, warm=sol if few else None)
        _count_earlier(new, sol)
        sol = new
    sol.extra["refinement"] = history
    sol.__dict__.pop("_point", None)  # the last round's primal-dual point: no further round reads it
    return sol


def refines(problem):
    """Whether the problem's parameterization takes refinement's points: it has the "refine"
    capability and is in dense mode (the file's ``mode``, else the plugin's own default)."""
    plugin = _registry.load("parameterizations", problem.parameterization.plugin)
    mode = plugin.options.get("mode")
    return ("refine" in getattr(plugin, "capabilities", ())
            and problem.parameterization.options.get("mode", mode.default if mode else "knots") == "dense")


def violated_fractions(sol, added, tol):
    """The grid times where ``sol`` violates a path constraint by more than ``tol`` (relative), as
    fractions of its duration, less those already ``added``: the next refinement round's points."""
    return sorted({round(t / sol.duration, 12) for t in sol._violating_times(tol)} - {round(s, 12) for s in added})


def refinement_round(k, sol, added_points, history, base_iterations=0):
    """The record of refinement round k: its largest violation, the points it adds, its own iterations."""
    return {"round": k, "max_relative_violation": max((v["relative"] for v in sol.violations.values()), default=0.0),
            "added_points": added_points,
            "iterations": sol.iterations - base_iterations - sum(h["iterations"] for h in history),
            "status": sol.status_msg}


def lay_out_round(problem, sol, added):
    """The next round's problem: a free duration laid out at the optimum found (within its bounds:
    Ipopt may end a hair outside), the constraint points ``added`` (fractions) at that duration;
    none added, the points stay as they were (a phase that needs none)."""
    if problem.duration_bounds is not None:
        problem.duration = float(np.clip(sol.duration, *problem.duration_bounds))
    if added:
        problem.parameterization.options["extra_times"] = [s * problem.duration for s in added]


def solve_built(built: Built, progress=None, warm=None) -> "Solution":
    """Ipopt on a built problem; ``warm``: an earlier Solution of the same problem (a refinement
    round's predecessor) whose primal-dual point starts this one where the two NLPs share
    variables and rows."""
    start = None if warm is None or getattr(warm, "_point", None) is None else (
        lambda nlp: _warm_point(built, nlp, warm._point))
    nlp, info, wall, history, hessian, interrupted = run_ipopt(built.transcription.model, built.problem, progress,
                                                               start=start)
    sol = _solution(built, nlp, info, wall, history, hessian, interrupted=interrupted)
    if "x" in info and refines(built.problem):  # what a refinement round may start from
        xk, gk = _nlp_keys(built, nlp)
        sol._point = (dict(zip(xk, info["x"])), dict(zip(xk, info["mult_x_L"])), dict(zip(xk, info["mult_x_U"])),
                      dict(zip(gk, info["mult_g"])))
    return sol


def _nlp_keys(built, nlp):
    """A key per primal and per row that names the same quantity in the NLP of the next
    refinement round, whose added points shift every point index: pointwise variables and family
    rows by (component, time as a fraction of the duration, index), the rest by their names."""
    tr = built.transcription
    frac = np.round(np.asarray(tr.times, float) / tr.knots[-1], 9)
    at = {}
    for p, d in tr.aux.items():
        for v in d.values():
            if getattr(v, "is_variable_type", lambda: False)():
                at[id(v)] = (v.parent_component().name, frac[p], v.index()[-1])
    pointwise = {"q", "qd", "qdd", "tau", "qddd"}
    xk = []
    for v in nlp.variables:
        c = v.parent_component()
        if id(v) in at:
            xk.append(at[id(v)])
        elif c.name in pointwise and c.parent_block() is tr.model:
            xk.append((c.name, frac[v.index()[0]], v.index()[1]))
        else:
            xk.append(v.name)
    gk = [None] * len(nlp.constraint_datas)
    for fd, _, row0 in nlp.families:
        P, r = fd.lower.shape
        keys = [(fd.qualified_name, frac[p], k) for p in fd.points for k in range(r)]
        held = fd.held()
        if held is not None:
            keys = [keys[i] for i in held]
        gk[row0:row0 + len(keys)] = keys
    # Pyomo's names only for the other rows: generating them is slow, and most rows are families'.
    return xk, [k if k is not None else cd.name for k, cd in zip(gk, nlp.constraint_datas)]


#: Ipopt's warm start from the previous round's optimum: its primal-dual point, each variable,
#: slack and multiplier pushed 1e-4 inside its bounds. The rows a round adds are violated there,
#: and with everything left at its bound (pushes of 1e-9) Ipopt's barrier started at 1e-11 and a
#: round that added 24 points spent 35 of its 95 iterations in the restoration phase. Measured on
#: the README's main problem under five OpenBLAS kernel sets (benchmarks/rounding.py: the same
#: optima as with 1e-9, J 0.5590-0.5765): 366-493 iterations, median 449, against 409-519, median
#: 483; on the free handstand at alpha = 0.01 548-601, median 567, against 533-722, median 574.
#: Warming every round from 1e-4 (the first dense round and those that add many points too) took
#: fewer still, but ended in worse optima: J = 0.2289 on the free handstand, 0.6104 on the main
#: problem, under two to four of the five kernel sets.
WARM_IPOPT = {"warm_start_init_point": "yes", "warm_start_bound_push": 1e-4, "warm_start_bound_frac": 1e-4,
              "warm_start_slack_bound_push": 1e-4, "warm_start_slack_bound_frac": 1e-4,
              "warm_start_mult_bound_push": 1e-4, "mu_init": 1e-3}

#: Ipopt's options for a mesh round, a cold start from the previous mesh's optimum: a small,
#: monotone barrier. With the adaptive one, a round on the impact rod of tests/test_phases.py
#: (12 -> 14 elements) started at mu = 1, its oracle raised mu to 300 on the second iteration and
#: the solve left J = 0.007 for another optimum, J = 3.76, 30 N m off the equations of motion
#: between the collocation points; with these the same rounds end at J = 0.0074, 0.017 N m.
MESH_ROUND_IPOPT = {"mu_strategy": "monotone", "mu_init": 1e-4}


def mesh_round_solver(solver):
    """``[solver]`` for a mesh round: MESH_ROUND_IPOPT under the problem's own Ipopt options."""
    return {**solver, "ipopt": {**MESH_ROUND_IPOPT, **solver.get("ipopt", {})}}


def _warm_point(built, nlp, point):
    """(x0, multipliers of the rows, of the lower and upper bounds) for ``nlp`` from an earlier
    round's optimum: shared quantities keep their values, new ones their start (multipliers 0)."""
    xs, zl, zu, lam = point
    xk, gk = _nlp_keys(built, nlp)
    x0 = nlp.init_primals()
    for i, k in enumerate(xk):
        x0[i] = xs.get(k, x0[i])
    return (x0, np.array([lam.get(k, 0.0) for k in gk]), np.array([zl.get(k, 0.0) for k in xk]),
            np.array([zu.get(k, 0.0) for k in xk]))


def run_ipopt(model, problem, progress=None, start=None):
    """Ipopt on a Pyomo model with ocframe's options and the problem's [solver]; the solution is
    loaded into the model. ``start(nlp) -> (x0, lam, zl, zu)``: a warm start (WARM_IPOPT).
    Returns (nlp, info, wall time, history, hessian, interrupted)."""
    from pyomo.contrib.pynumero.interfaces.cyipopt_interface import CyIpoptNLP

    solver = dict(problem.solver)
    hessian = solver.pop("hessian", "exact")
    for key in ("refine", "refine_tol", "dense_start", "residual_tol", "mesh_rounds", "hold_margin"):
        solver.pop(key, None)
    if hessian not in ("exact", "limited-memory"):
        raise OcframeError(f"{problem.path.name}: [solver] hessian: expected \"exact\" or "
                           f"\"limited-memory\", given {hessian!r}")
    ipopt_opts = dict(DEFAULT_IPOPT)
    if hessian == "limited-memory":
        ipopt_opts.update(DEFAULT_LIMITED_MEMORY)
    user_opts = solver.pop("ipopt", {})
    ipopt_opts.update(user_opts)
    if solver:
        raise OcframeError(f"{problem.path.name}: [solver]: unknown key {next(iter(solver))!r}; "
                           "the keys are hessian, ipopt, refine, refine_tol, dense_start, residual_tol, "
                           "mesh_rounds and hold_margin")
    nlp = OcframeNLP(model, hessian=(hessian == "exact"))
    stop = _Interrupt()
    history = []

    def callback(_nlp, alg_mod, it, obj, inf_pr, inf_du, *rest):
        history.append((it, obj, inf_pr, inf_du))
        if progress is not None:
            progress(it, obj, inf_pr, inf_du)
        return not stop.hit

    point = None if start is None else start(nlp)
    if point is not None:
        ipopt_opts = {**ipopt_opts, **{k: v for k, v in WARM_IPOPT.items() if k not in user_opts}}
    cy = CyIpoptNLP(nlp, intermediate_callback=callback)
    if nlp.has_scaling() and "nlp_scaling_method" not in ipopt_opts:
        cy.set_problem_scaling(nlp.get_obj_scaling(), nlp.get_primals_scaling(), nlp.get_constraints_scaling())
        ipopt_opts["nlp_scaling_method"] = "user-scaling"
    for key, value in ipopt_opts.items():
        try:
            cy.add_option(key, value)
        except (TypeError, ValueError) as exc:
            raise OcframeError(f"{problem.path.name}: [solver.ipopt] {key} = {value!r}: "
                               f"Ipopt rejects it ({exc})") from None
    t0, c0 = time.perf_counter(), time.process_time()
    nlp.eval_time = 0.0
    with stop:
        if point is None:
            x, info = cy.solve(nlp.init_primals())
        else:
            x, info = cy.solve(point[0], lagrange=point[1], zl=point[2], zu=point[3])
    wall = time.perf_counter() - t0
    # CPU time beside the wall time: the wall time also counts the time other processes on the
    # machine (a test run, a second solve) take from this one. Neither removes a slower CPU: on a
    # virtual machine the same 441 iterations took 32 to 44 s of CPU within minutes.
    nlp.cpu_time = time.process_time() - c0
    nlp.load_into_model(x)
    return nlp, info, wall, history, hessian, stop.hit


def _status_msg(info):
    msg = info.get("status_msg", b"")
    return msg.decode() if isinstance(msg, bytes) else str(msg)


def _solution(built, nlp, info, wall, history, hessian, interrupted, families=None):
    """The Solution of one built problem after Ipopt; ``families``: ids of the FamilyData that
    belong to it when the NLP holds more (the other phases of a multi-phase problem)."""
    tr, ctx, model = built.transcription, built.ctx, built.ctx.model
    restore_unread_torques(ctx, tr)
    status = int(info["status"])
    # Ipopt's own codes: 0 Solve_Succeeded, 1 Solved_To_Acceptable_Level; everything else failed.
    success = status == 0
    mult = np.asarray(info["mult_g"], float)
    scale = _time_scale(built)
    duration = ctx.duration * scale
    multipliers = {}
    for fd, idx, row0 in nlp._families:
        if families is not None and id(fd) not in families:
            continue
        P, m = len(fd.inputs), fd.family.n_out
        values = fd.spread(mult, row0)  # absent rows: 0
        for i, r, v in getattr(fd, "as_bounds", ()):  # a row held as its variable's bounds: z_U - z_L
            j = nlp._col.get(id(v))
            if j is not None:  # of the sides it bounds (another row may bound the other, tighter)
                values[i * m + r] = (float(info["mult_x_U"][j]) * (fd.upper[i, r] == v.ub)
                                     - float(info["mult_x_L"][j]) * (fd.lower[i, r] == v.lb))
        multipliers[fd.qualified_name or fd.name] = {"t": (tr.times[fd.points] * scale).tolist(),
                                                     "labels": list(fd.labels),
                                                     "values": values.reshape(P, m).tolist()}
    sol = Solution(
        problem=built.problem.name,
        success=success,
        status=status,
        status_msg=_status_msg(info),
        message="interrupted by the user" if interrupted else _status_msg(info),
        iterations=len(history) - 1 if history else 0,
        wall_time_s=wall,
        cpu_time_s=nlp.cpu_time,
        eval_time_s=nlp.eval_time,
        build_time_s=built.build_time,
        objective=float(info["obj_val"]),
        parameters=dict(built.problem.parameters),
        parameterization=dict(tr.info),
        hessian=hessian,
        joint_names=list(model.joint_names),
        actuated_names=list(model.actuated_names),
        duration=duration,
        knots=(np.asarray(tr.knots) * scale).tolist(),
        multipliers=multipliers,
        history=history,
    )
    sol._sample = lambda t: _sample(built, t)
    sol._built = built
    # Cost terms as optimized (Pyomo's own value of each term's Expression).
    costs = {"J": sol.objective}
    for coef, comp in built.transcription.model.objective._ocframe_terms:
        costs[comp.local_name] = float(pyo.value(comp))
    if not success:  # Ipopt may stop before evaluating (e.g. too few degrees of freedom): J of the point
        costs["J"] = sol.objective = float(sum(float(c) * costs[comp.local_name]
                                               for c, comp in built.transcription.model.objective._ocframe_terms))
    sol.costs = costs
    grid = sol.grid()
    traj = sol.trajectory(grid)
    sol.initial_kinetic_energy = float(model.energy(traj["q"][0], traj["qd"][0])[0])
    violations = {}
    for name, (spec, contrib, fams) in built.contributions.items():
        if contrib.report is not None:
            extra = contrib.report(sol, traj)
            for k, v in (extra or {}).items():
                if k.startswith("violation:"):
                    violations[k.split(":", 1)[1]] = v
                elif k.startswith("warning:"):
                    sol.extra.setdefault("warnings", []).append(v)
                else:
                    sol.costs[k] = v
    sol.violations = violations
    found, per_family = path_violations(built, traj)
    worst = (np.max([rel.max(axis=1) for rel, _ in per_family.values()], axis=0) if per_family
             else np.zeros(len(traj["t"])))
    sol._violation_rows = (np.asarray(traj["t"]), worst)
    sol._family_rows = per_family
    sol.violations.update(found)
    sol.extra["torque_limits"] = {j: list(v) for j, v in ctx.torque_limits.items()}
    sol.extra["cost"] = {"plugin": built.problem.cost.plugin, "options": dict(built.problem.cost.options)}
    sol.extra["model_path"] = str(model.path)
    if built.problem.duration_bounds is not None:
        sol.extra["duration_bounds"] = list(built.problem.duration_bounds)
    forces = [f for _, contrib, _ in built.contributions.values() for f in contrib.forces]
    if forces:
        sol.extra["contact_forces"] = forces
    from .physics import physics_report

    sol.extra["physics"] = physics_report(model, traj, list(model.actuated_names), forces)
    for key, spec in built.problem.report.items():
        sol.extra[key] = _reported(built, traj, key, spec)
    return sol


def _reported(built, traj, key, spec):
    """A [report] entry: a coordinate of a point's position or velocity at t = 0 or t = T."""
    where = f"{built.problem.path.name}: [report] {key}"
    if not isinstance(spec, dict) or "point" not in spec:
        raise OcframeError(f"{where}: expected {{ point = ..., coordinate = 'x'|'y', at = 'initial'|'final' }}")
    k = {"initial": 0, "final": -1}.get(spec.get("at", "initial"))
    axis = {"x": 0, "y": 1}.get(spec.get("coordinate", "x"))
    if k is None or axis is None:
        raise OcframeError(f"{where}: at must be 'initial' or 'final', coordinate 'x' or 'y'")
    model = built.ctx.model
    pos, vel = model.point(spec["point"], traj["q"][k], traj["qd"][k])
    value = float((vel if spec.get("quantity") == "velocity" else pos)[axis])
    return abs(value) if spec.get("absolute") else value


def path_violations(built, traj):
    """Largest violation of every path-constraint family on the trajectory's grid (50 points per
    subinterval), absolute and relative to max(1, |bound|), and per family its largest relative
    violation and smallest relative slack (to the row's excursion on the grid) at each grid time,
    what refinement reads: ``({family: {...}}, {family: (rel (len(t), rows), slack (len(t), rows))})``."""
    import sympy as sp

    from ._codegen import compile_family

    ctx = built.ctx
    cols = [traj["q"], traj["qd"], traj["qdd"], np.asarray(traj["tau"]).reshape(len(traj["t"]), -1),
            traj.get("qddd", np.full_like(traj["q"], np.nan))]
    syms = ctx.q + ctx.qd + ctx.qdd + ctx.tau + ctx.qddd
    for _, contrib, _ in built.contributions.values():  # labelled auxiliaries: trajectory columns
        for aux in contrib.auxiliaries:
            if aux.labels and all(label in traj for label in aux.labels):
                syms = syms + tuple(aux.symbols)
                cols.append(np.column_stack([traj[label] for label in aux.labels]))
    z = np.concatenate(cols, axis=1)
    known = set(syms) | {ctx.t}
    tr = built.transcription
    scale_t = _time_scale(built)
    out, per_family = {}, {}
    for name, (spec, contrib, fams) in built.contributions.items():
        for c, fd in zip(contrib.constraints, fams):
            if c.at != "path":
                continue
            rows = list(c.exprs)
            if not set().union(*(sp.sympify(r).free_symbols for r in rows)) <= known:
                continue  # uses variables that exist only at the points
            fam = compile_family(f"check_{name}_{c.name}", rows, syms, (ctx.t,), hessian=False)
            vals = fam.value(z, np.asarray(traj["t"])[:, None])
            lo = np.broadcast_to(np.asarray(-np.inf if c.lower is None else c.lower, float), (len(rows),))
            hi = np.broadcast_to(np.asarray(np.inf if c.upper is None else c.upper, float), (len(rows),))
            viol = np.maximum(np.maximum(lo - vals, vals - hi), 0.0)
            scale = np.maximum(1.0, np.where(viol == np.maximum(lo - vals, 0), np.abs(np.nan_to_num(lo, posinf=0, neginf=0)),
                                             np.abs(np.nan_to_num(hi, posinf=0, neginf=0))))
            rel = viol / scale
            # Slack relative to each row's own excursion on the grid: how near its bound it runs.
            slack = np.nan_to_num(np.minimum(vals - lo, hi - vals), nan=-np.inf, posinf=np.inf)
            span = np.maximum(np.ptp(np.nan_to_num(vals), axis=0), 1e-12)
            per_family[f"{name}.{c.name}"] = (rel, slack / span)
            i = np.unravel_index(np.argmax(rel), rel.shape)
            label = c.labels[i[1]] if c.labels else str(i[1])
            units = [c.unit] * len(rows) if isinstance(c.unit, str) else list(c.unit)
            t_worst = float(traj["t"][i[0]])
            below = lo[i[1]] - vals[i] > 0
            out[f"{name}.{c.name}"] = {
                "absolute": float(viol.max()), "relative": float(rel.max()), "worst": label, "t": t_worst,
                "value": float(vals[i]), "bound": float(lo[i[1]] if below else hi[i[1]]),
                "unit": units[i[1]] if units else "",
                "between_points": bool(np.min(np.abs(tr.times[fd.points] * scale_t - t_worst), initial=np.inf)
                                       > 1e-9 * max(1.0, t_worst))}
    return out, per_family


def describe_violation(name, v) -> str:
    """One family's largest violation in its own units and where, e.g. "N_O1 = -215 N (bound 0)
    at t = 0.32 s, between constraint points"."""
    if not v.get("absolute"):
        return f"{name}: held on the grid"
    unit = f" {v['unit']}" if v.get("unit") else ""
    where = "between constraint points" if v.get("between_points") else "at a constraint point"
    return (f"{name}: {v['worst']} = {v['value']:.4g}{unit} (bound {v['bound']:.4g}{unit}) at t = {v['t']:.4g} s, "
            f"{where}; {v['relative']:.2e} relative")


def _sample(built, t):
    t = np.asarray(t, float)
    tr = built.transcription
    out = tr.sample(t)
    model = built.ctx.model
    out["t"] = t
    if tr.interpolate is None:
        out["wrench"] = model.root_wrench(out["q"], out["qd"], out["qdd"])
    else:
        # Known at the points, like the torques: interpolated as the torques are, so that a
        # fixed root's wrench and a floating root's contact forces read the same between points.
        m = tr.model
        z = [np.array([[pyo.value(v[p, j]) for j in range(len(built.ctx.q))] for p in tr.sets["dynamics"]])
             for v in (m.q, m.qd, m.qdd)]
        out["wrench"] = tr.interpolate(model.root_wrench(*z), t)
    # Auxiliaries a plugin labels (contact forces) through the parameterization's interpolant.
    for name, (spec, contrib, fams) in built.contributions.items():
        for aux in contrib.auxiliaries:
            if not aux.labels or tr.interpolate is None or aux.at != "dynamics":
                continue
            var = tr.model.component(name).component(f"aux_{aux.name}")
            vals = np.array([[pyo.value(var[i, k]) for k in range(len(aux.symbols))]
                             for i in range(len(tr.sets[aux.at]))])
            cols = tr.interpolate(vals, t)
            out.update({label: cols[:, k] for k, label in enumerate(aux.labels)})
    return out


@dataclass
class Solution:
    """The result of a solve. Leads with success, status (Ipopt's code) and status_msg (Ipopt's
    message, verbatim). ``trajectory(t)`` gives q, qd, qdd, tau, the root wrench and every column a
    plugin adds, on any time grid (exact from the parameterization while the solve is in memory; a
    loaded solution interpolates its saved grid)."""

    problem: str
    success: bool
    status: int
    status_msg: str
    message: str
    iterations: int
    wall_time_s: float
    eval_time_s: float
    build_time_s: float
    objective: float
    parameters: dict
    parameterization: dict
    hessian: str
    joint_names: list
    duration: float
    knots: list
    multipliers: dict = field(default_factory=dict)
    actuated_names: list = field(default_factory=list)  # the columns of tau (all of q if empty)
    history: list = field(default_factory=list)
    cpu_time_s: float = 0.0  # the process's CPU time in Ipopt (wall_time_s also counts other processes')
    costs: dict = field(default_factory=dict)
    violations: dict = field(default_factory=dict)
    initial_kinetic_energy: float = math.nan
    extra: dict = field(default_factory=dict)
    # A multi-phase problem's solution holds one Solution per phase (each in its own time, from 0;
    # ``extra["phase"]`` says its name, start and transition); this one is the whole movement.
    phases: list = field(default_factory=list)

    def __repr__(self):
        return (f"Solution(success={self.success}, status={self.status} {self.status_msg!r}, "
                f"J={self.objective:.6g}, iterations={self.iterations}, wall_time={self.wall_time_s:.2f}s)")

    def __post_init__(self):
        if not self.actuated_names:
            self.actuated_names = list(self.joint_names)

    def _violating_times(self, tol):
        t, rel = self._violation_rows
        return t[rel > tol].tolist()

    def grid(self, per_interval=SAMPLES_PER_INTERVAL):
        """Time grid with ``per_interval`` samples per subinterval between knots (knots included);
        over several phases, each phase's grid in turn (a phase boundary appears twice, once per phase)."""
        if self.phases:
            return np.concatenate([p.grid(per_interval) + p.extra["phase"]["start"] for p in self.phases])
        k = np.asarray(self.knots, float)
        pieces = [np.linspace(a, b, per_interval, endpoint=False) for a, b in zip(k[:-1], k[1:])]
        return np.concatenate(pieces + [k[-1:]])

    def trajectory(self, t=None) -> dict:
        if self.phases:
            return self._phase_trajectory(t)
        if t is None:
            t = self.grid()
        sample = getattr(self, "_sample", None)
        if sample is not None:
            out = sample(t)
            built = self._built
            for name, (spec, contrib, fams) in built.contributions.items():
                cols = getattr(contrib, "columns", None)
                if cols is not None:
                    out.update(cols(out))
            return out
        return self._interpolate(np.asarray(t, float))

    def _phase_trajectory(self, t):
        """The phases' trajectories end to end, with a ``phase`` column (the phase's index); a column
        that some phase lacks (a contact force where the contact is not held) is zero there. At a
        time given on a boundary the later phase is used."""
        starts = np.asarray([p.extra["phase"]["start"] for p in self.phases])
        if t is None:
            pieces = [(k, p.grid()) for k, p in enumerate(self.phases)]
        else:
            t = np.asarray(t, float)
            which = np.clip(np.searchsorted(starts, t, side="right") - 1, 0, len(starts) - 1)
            order = np.argsort(which, kind="stable")
            if np.any(np.diff(t[order]) < 0):
                raise ValueError("Solution.trajectory: the times of a multi-phase solution must be increasing")
            pieces = [(k, t[which == k] - starts[k]) for k in range(len(self.phases))]
        parts = [(k, self.phases[k].trajectory(local)) for k, local in pieces if len(local)]
        keys = list(dict.fromkeys(key for _, tr in parts for key in tr))
        out = {}
        for key in keys:
            shape = next(np.shape(tr[key])[1:] for _, tr in parts if key in tr)
            out[key] = np.concatenate([np.asarray(tr[key], float) if key in tr else np.zeros((len(tr["t"]),) + shape)
                                       for _, tr in parts])
        out["t"] = np.concatenate([np.asarray(tr["t"], float) + starts[k] for k, tr in parts])
        out["phase"] = np.concatenate([np.full(len(tr["t"]), float(k)) for k, tr in parts])
        return out

    def _interpolate(self, t):
        saved = self._saved
        out = {"t": t}
        for key, arr in saved.items():
            if key == "t":
                continue
            arr = np.asarray(arr)
            if arr.ndim == 1:
                out[key] = np.interp(t, saved["t"], arr)
            else:
                out[key] = np.stack([np.interp(t, saved["t"], arr[:, j]) for j in range(arr.shape[1])], -1)
        return out

    # ---- files --------------------------------------------------------------------------------
    def to_dict(self) -> dict:
        d = {
            "status": self.status_msg,
            "status_code": self.status,
            "success": self.success,
            "message": self.message,
            "iterations": self.iterations,
            "wall_time_s": self.wall_time_s,
            "cpu_time_s": self.cpu_time_s,
            "eval_time_s": self.eval_time_s,
            "build_time_s": self.build_time_s,
            "problem": self.problem,
            "parameters": self.parameters,
            "parameterization": self.parameterization,
            "hessian": self.hessian,
            "objective": self.objective,
            **{k: v for k, v in self.costs.items()},
            "initial_kinetic_energy": self.initial_kinetic_energy,
            "violations": self.violations,
            "joint_names": self.joint_names,
            "actuated_names": self.actuated_names,
            "duration": self.duration,
            "knots": self.knots,
            "multipliers": self.multipliers,
            "history": self.history,
            **self.extra,
        }
        if self.phases:
            d["phases"] = [{k: v for k, v in p.to_dict().items() if k != "history"} for p in self.phases]
        return d

    def save(self, directory) -> Path:
        """solution.json + trajectory.csv (columns t, q_*, qd_*, qdd_*, tau_*, then plugin columns)."""
        directory = Path(directory)
        directory.mkdir(parents=True, exist_ok=True)
        traj = self.trajectory()
        header, cols = ["t"], [np.asarray(traj["t"])]
        for key in ("q", "qd", "qdd", "tau"):
            for j, name in enumerate(self.actuated_names if key == "tau" else self.joint_names):
                header.append(f"{key}_{name}")
                cols.append(np.asarray(traj[key])[:, j])
        for key, arr in traj.items():
            if key in ("t", "q", "qd", "qdd", "tau", "wrench"):
                continue
            if np.ndim(arr) == 1:
                header.append(key)
                cols.append(np.asarray(arr))
        for k, label in enumerate(("F_x", "F_y", "M_z")):
            header.append(f"root_{label}")
            cols.append(np.asarray(traj["wrench"])[:, k])
        table = np.column_stack(cols)
        np.savetxt(directory / "trajectory.csv", table, delimiter=",", header=",".join(header),
                   comments="", fmt="%.12g")
        (directory / "solution.json").write_text(json.dumps(_jsonable(self.to_dict()), indent=1))
        return directory

    @classmethod
    def load(cls, directory) -> "Solution":
        directory = Path(directory)
        try:
            d = json.loads((directory / "solution.json").read_text())
            raw = np.genfromtxt(directory / "trajectory.csv", delimiter=",", names=True)
        except FileNotFoundError as exc:
            raise OcframeError(f"{directory}: not a saved solution ({exc.filename} missing)") from None
        rows = {n: np.atleast_1d(raw[n]) for n in raw.dtype.names}
        sol = cls._from_saved(d, rows)
        if d.get("phases"):
            which = np.rint(rows["phase"]).astype(int)
            sol.phases = []
            for k, pd in enumerate(d["phases"]):
                start = pd["phase"]["start"]
                own = {n: v[which == k] for n, v in rows.items()}
                own["t"] = own["t"] - start
                own["t"][np.abs(own["t"]) < 1e-9 * max(1.0, start)] = 0.0  # the phase's start, not 1e-12 s
                sol.phases.append(cls._from_saved({**pd, "history": []}, own))
        sol.directory = directory
        return sol

    @classmethod
    def _from_saved(cls, d, rows) -> "Solution":
        """A Solution from solution.json's dict and trajectory.csv's columns (name -> array)."""
        known = {"status", "status_code", "success", "message", "iterations", "wall_time_s", "cpu_time_s",
                 "eval_time_s", "build_time_s", "problem", "parameters", "parameterization", "hessian", "objective",
                 "initial_kinetic_energy", "violations", "joint_names", "actuated_names", "duration", "knots",
                 "multipliers", "history", "phases"}
        sol = cls(problem=d["problem"], success=d["success"], status=d["status_code"],
                  status_msg=d["status"], message=d["message"], iterations=d["iterations"],
                  wall_time_s=d["wall_time_s"], cpu_time_s=d.get("cpu_time_s", 0.0), eval_time_s=d["eval_time_s"],
                  build_time_s=d["build_time_s"], objective=d["objective"], parameters=d["parameters"],
                  parameterization=d["parameterization"], hessian=d["hessian"],
                  joint_names=d["joint_names"], actuated_names=d.get("actuated_names", []),
                  duration=d["duration"], knots=d["knots"],
                  multipliers=d["multipliers"], history=d["history"],
                  violations=d.get("violations", {}),
                  initial_kinetic_energy=d["initial_kinetic_energy"])
        cost_keys = [k for k in d if k not in known and (k == "J" or k.startswith("J_"))]
        sol.costs = {k: d[k] for k in cost_keys}
        sol.extra = {k: d[k] for k in d if k not in known and k not in cost_keys}
        saved = {"t": rows["t"]}
        for key in ("q", "qd", "qdd", "tau"):
            names_of = sol.actuated_names if key == "tau" else sol.joint_names
            saved[key] = (np.column_stack([rows[f"{key}_{j}"] for j in names_of]) if names_of
                          else np.zeros((len(rows["t"]), 0)))
        saved["wrench"] = np.column_stack([rows[f"root_{k}"] for k in ("F_x", "F_y", "M_z")])
        for n in rows:
            if n == "t" or n.split("_", 1)[0] in ("q", "qd", "qdd", "tau", "root"):
                continue
            saved[n] = rows[n]
        sol._saved = saved
        return sol


def _jsonable(obj):
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, (np.floating, float)):
        f = float(obj)
        return f if math.isfinite(f) else None
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, np.ndarray):
        return _jsonable(obj.tolist())
    if isinstance(obj, Path):
        return str(obj)
    return obj
