"""Refinement after a solve: dense mode's rounds (the grid times where a path constraint is
violated become constraint points, and the problem is solved again) and collocation's mesh rounds
(the elements where the equations of motion are violated between the collocation points are split).
Each round builds the problem anew and solves it from the previous round's optimum."""
from __future__ import annotations

import math

import numpy as np

import ocframe.core.registry as _registry
from ocframe.core.errors import OcframeError
from ocframe.model.physics import residual, ringing
from ocframe.problem.modes import refines
from ocframe.transcription.spline import interval_of

#: Dense-mode refinement rounds when [solver] refine is not given.
DEFAULT_REFINE = 5


#: Dense-mode refinement holds a path constraint between the knots only on the subintervals where
#: it runs within this fraction of its own excursion of a bound (or beyond): ``[solver] hold_margin``.
DEFAULT_HOLD_MARGIN = 0.05


#: A refinement round starts warm from the previous one when it adds at most this fraction of its points.
WARM_FRACTION = 0.2


#: Ipopt's options for a mesh round, a cold start from the previous mesh's optimum: a small,
#: monotone barrier, because the adaptive one starts far from that optimum and can leave it for
#: another (docs/benchmarks.md).
MESH_ROUND_IPOPT = {"mu_strategy": "monotone", "mu_init": 1e-4}


class Stage:
    """What the refinement loops need of a problem, one phase or several (ocframe.solver.driver
    and ocframe.solver.phases provide one each), so that one loop refines both.

    ``problems``: the single-phase problems whose points and meshes a round lays out (one per
    phase); ``parts(sol)``: their Solutions in ``sol`` (the same order); ``n_points``: the points of
    the last build; ``solver``: the [solver] table Ipopt reads (a mesh round changes it);
    ``solve(guess, warm)``: build anew and solve from ``guess``, warm from its primal-dual point when
    ``warm``; ``continued(new, earlier)``: ``new`` reporting the iterations and times of both."""

    name: str  # the problem file's name, for errors
    problems: list
    solver: dict
    n_points: int
    warm_rounds: bool

    def parts(self, sol):  # pragma: no cover - the protocol
        raise NotImplementedError

    def solve(self, guess, warm):  # pragma: no cover
        raise NotImplementedError

    def continued(self, new, earlier):  # pragma: no cover
        raise NotImplementedError


def refine_dense(stage, sol, progress, base_iterations=0):
    """Dense-mode refinement: while some path constraint is violated on the 50-per-subinterval grid
    by more than ``refine_tol`` (relative), add the violating grid times as constraint points and
    solve again from the previous solution (at most ``refine`` rounds, 5 unless ``[solver] refine``
    says otherwise: dense mode means what it says). Only the problems (phases) with the "refine"
    capability in dense mode take points. With a free duration the points are kept as fractions
    of it, and each round starts from the last optimal duration."""
    rounds = int(stage.solver.get("refine", DEFAULT_REFINE))
    tol = float(stage.solver.get("refine_tol", 1e-6))
    dense = [refines(problem) for problem in stage.problems]
    if rounds <= 0 or not any(dense):
        sol.__dict__.pop("ipopt_point", None)
        return sol
    # fractions of each problem's duration
    added = [[t / problem.duration for t in problem.parameterization.options.get("extra_times", [])]
             for problem in stage.problems]
    margins = [hold_margin(problem) for problem in stage.problems]
    history = []
    for k in range(rounds):
        parts = stage.parts(sol)
        times = [violated_fractions(part, a, tol) if d else [] for part, a, d in zip(parts, added, dense)]
        history.append(refinement_round(k, sol, sum(map(len, times)), history, base_iterations))
        holds = [problem.hold for problem in stage.problems]
        if any(h is not None for h in holds):
            history[-1]["held_pieces"] = {f: sum(map(len, v)) for h in holds if h is not None for f, v in h.items()}
        # From a dense start at the guess every row is held at first; from the first optimum on,
        # near its bound only, as from a knots-mode start (rows far from their bounds have zero
        # multipliers: dropping them leaves the optimum one).
        new_holds = [h if h is None and not math.isfinite(margin) else held_pieces(part, h, margin, tol)
                     for h, part, margin in zip(holds, parts, margins)]
        # Held on the whole grid, the optimum stays one when more rows come within the margin of
        # their bounds: rows it satisfies, with zero multipliers, leave it a KKT point.
        # Ipopt's Solved_To_Acceptable_Level (status 1) is converged too: refine on from it.
        settled = all(not t and (new == h or not part.violating_times(tol))
                      for t, new, h, part in zip(times, new_holds, holds, parts))
        if settled or sol.status not in (0, 1):
            break
        for problem, part, a, extra, hold in zip(stage.problems, parts, added, times, new_holds):
            problem.hold = hold
            a[:] = sorted(a + extra)
            lay_out_round(problem, part, a)
        # Warm only after a few added points: once a round adds many, the new rows are violated
        # at the warm start while Ipopt's barrier is near zero (docs/benchmarks.md).
        few = sum(map(len, times)) <= WARM_FRACTION * stage.n_points
        sol = stage.continued(stage.solve(sol, warm=few and stage.warm_rounds), sol)
    sol.extra["refinement"] = history
    sol.__dict__.pop("ipopt_point", None)  # the last round's primal-dual point: no further round reads it
    return sol


def hold_margin(problem):
    """[solver] hold_margin; by default DEFAULT_HOLD_MARGIN for a parameterization with the "hold"
    capability (spline-c3), else inf (every constraint everywhere). Collocation does not declare it:
    held near its bounds only, the somersault flight ended in a worse local optimum
    (docs/benchmarks.md)."""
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
    ones, and most rows run far from them (docs/benchmarks.md); so each row is held on its own."""
    t, per_family = sol.violation_rows[0], sol.family_rows
    knots = np.asarray(sol.knots, float)
    piece = interval_of(knots, t)
    out = {}
    for key, (viol, slack) in per_family.items():
        before = (hold or {}).get(key) or [()] * viol.shape[1]
        out[key] = [sorted(set(map(int, was)) | set(map(int, np.unique(piece[(viol[:, r] > tol) | (slack[:, r] < margin)]))))
                    for r, was in enumerate(before)]
    return out


def violated_fractions(sol, added, tol):
    """The grid times where ``sol`` violates a path constraint by more than ``tol`` (relative), as
    fractions of its duration, less those already ``added``: the next refinement round's points."""
    return sorted({round(t / sol.duration, 12) for t in sol.violating_times(tol)} - {round(s, 12) for s in added})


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


def count_earlier(sol, earlier):
    """A solve continued from ``earlier`` reports the iterations and times of both."""
    sol.iterations += earlier.iterations
    sol.wall_time_s += earlier.wall_time_s
    sol.cpu_time_s += earlier.cpu_time_s
    sol.eval_time_s += earlier.eval_time_s


def refine_mesh(stage, sol, progress):
    """Mesh refinement on the equations of motion (``[solver] residual_tol``, N m; "auto" by default
    on collocation, off where the model has no weight, mesh_target saying why): while the
    residual between collocation points exceeds the tolerance in some elements (of any phase),
    halve those elements and solve again from the previous solution, with its dense-mode rounds
    (at most ``mesh_rounds``, default 4). Needs a parameterization with a ``mesh`` option
    (collocation)."""
    tol = residual_tol(stage.solver, stage.name, stage.problems)
    if tol is None:
        return sol
    model = stage.parts(sol)[0].built.ctx.model
    weight = model.total_mass * model.gravity
    if tol == "auto":
        if not weight > 0:  # no scale to refine to: off, and solution.json says why
            sol.extra["mesh_target"] = {"residual_tol": "off", "reason": NO_WEIGHT}
            return sol
        tol = AUTO_RESIDUAL * weight
    ring_tol = ringing_tol(stage.solver, stage.name, weight)
    rounds = int(stage.solver.get("mesh_rounds", 4))
    history, earlier = [], None
    for k in range(rounds + 1):
        parts = stage.parts(sol)
        worst = [element_residuals(part) for part in parts]
        rings = [element_ringing(part) for part in parts]
        fracs = [fractions(part.knots) for part in parts]
        strikes = [ringing_strikes(f, r, e) for f, r, e in zip(fracs, rings, earlier or [None] * len(parts))]
        stalled = [(r > ring_tol) & (n >= STALL_STRIKES) for r, n in zip(rings, strikes)]
        bad = [np.nonzero((w > tol) | (r > ring_tol) & ~s)[0] for w, r, s in zip(worst, rings, stalled)]
        history.append({"round": k, "elements": sum(map(len, worst)), "max_residual": max(float(w.max()) for w in worst),
                        "max_ringing": max(float(r.max()) for r in rings),
                        "split": sum(map(len, bad)), "ringing_stalled": int(sum(s.sum() for s in stalled)),
                        "status": sol.status_msg})
        if len(parts) > 1 or sol.phases:
            history[-1]["per_phase"] = {part.extra["phase"]["name"]: {
                "elements": len(w), "max_residual": float(w.max()), "max_ringing": float(r.max()), "split": len(b),
                "ringing_stalled": int(s.sum())}
                for part, w, r, b, s in zip(parts, worst, rings, bad, stalled)}
        earlier = [(f, r, np.isin(np.arange(len(r)), b), n) for f, r, b, n in zip(fracs, rings, bad, strikes)]
        if not any(map(len, bad)) or sol.status not in (0, 1) or k == rounds:
            break
        for problem, part, b in zip(stage.problems, parts, bad):
            lay_out_mesh_round(problem, part, b)
        stage.solver = mesh_round_solver(stage.solver)
        new = refine_dense(stage, stage.solve(sol, warm=False), progress)
        sol = stage.continued(new, sol)
    sol.extra["mesh_refinement"] = history
    last = history[-1]
    sol.extra["mesh_target"] = {"residual_tol": tol, "ringing_tol": ring_tol if math.isfinite(ring_tol) else None,
                                "reached": last["max_residual"] <= tol and last["max_ringing"] <= ring_tol,
                                "max_residual": last["max_residual"], "max_ringing": last["max_ringing"],
                                "ringing_stalled": last["ringing_stalled"], "rounds": len(history) - 1}
    return sol


def fractions(knots):
    """Element ends as fractions of the element span, which a mesh round keeps (a free duration
    moves them in time)."""
    k = np.asarray(knots, float)
    return (k - k[0]) / (k[-1] - k[0])


#: A split that left more than this fraction of its element's ringing did not quiet it; an element
#: whose lineage had STALL_STRIKES such splits in a row is split no more for ringing. Measured:
#: the flyaway's landing rang 177 -> 198 -> 110 -> 42 -> 13 N over the rounds (an impact's boundary
#: layer, resolved once the elements near it are small enough: one strike, then none); the giant
#: circle's chattering torques at alpha = 0.01 left 0.9-2.7 times the ringing after a split.
STALL_FRACTION = 0.9
STALL_STRIKES = 2


def ringing_strikes(frac, ring, earlier):
    """Per element, how many splits in a row of its lineage left more than STALL_FRACTION of the
    ringing (``earlier``: the round before's element ends as fractions of the span, ringing, split
    mask and strikes; None in the first round). An unsplit element keeps its count. A force that
    jumps, or torques that chatter, do not ring less in smaller elements, and splitting there again
    only adds elements and iterations (docs/problems.md)."""
    if earlier is None:
        return np.zeros(len(ring), int)
    efrac, ering, esplit, estrikes = earlier
    parent = np.clip(np.searchsorted(efrac, (frac[:-1] + frac[1:]) / 2) - 1, 0, len(ering) - 1)
    again = ring > STALL_FRACTION * ering[parent]
    return np.where(esplit[parent], np.where(again, estrikes[parent] + 1, 0), estrikes[parent])


def element_ringing(sol):
    """Largest ringing (N, model.physics.ringing) of a held force at the points of each element:
    an element end counts for both elements it ends, so that the split brackets the point. Zero
    for every element where no force is held at the parameterization's points."""
    k = np.asarray(sol.knots, float)
    out = np.zeros(len(k) - 1)
    points = sol.extra.get("point_forces") or {}
    t = np.asarray(points.get("t", []), float)
    if len(t) < 5:
        return out
    dev = np.max([ringing(t, np.asarray(v, float))[:, 0] for key, v in points.items() if key != "t"], axis=0)
    # left and right element of each point (the same inside an element)
    right = np.clip(np.searchsorted(k, t, side="right") - 1, 0, len(out) - 1)
    left = np.clip(np.searchsorted(k, t, side="left") - 1, 0, len(out) - 1)
    np.maximum.at(out, right, dev)
    np.maximum.at(out, left, dev)
    return out


#: ``[solver] ringing_tol = "auto"`` (the default where mesh refinement runs): the ringing of a held
#: force a mesh is refined to, as a fraction of the body weight.
AUTO_RINGING = 0.02


def ringing_tol(solver, name, weight):
    """``[solver] ringing_tol`` checked: the ringing (N) above which mesh refinement splits an element
    ("auto", the default: AUTO_RINGING of the body weight ``weight``; "off": never, inf)."""
    tol = solver.get("ringing_tol", "auto")
    if tol == "auto":  # a weightless model gives it no scale: off, rather than 0 N
        return AUTO_RINGING * weight if weight > 0 else math.inf
    if tol == "off":
        return math.inf
    if not isinstance(tol, (int, float)) or isinstance(tol, bool) or not tol > 0:
        raise OcframeError(f"{name}: [solver] ringing_tol: expected a positive force in N, \"auto\" (2 % of the "
                           f"body weight) or \"off\", given {tol!r}")
    return float(tol)


def element_residuals(sol):
    """Largest |equations-of-motion residual| (N m or N) on the saved grid within each element."""
    traj = sol.trajectory()
    res, _ = residual(sol.built.ctx.model, traj, list(sol.actuated_names), sol.extra.get("contact_forces", []))
    worst = np.abs(res).max(axis=1)
    t, k = np.asarray(traj["t"]), np.asarray(sol.knots)
    elem = interval_of(k, t)
    out = np.zeros(len(k) - 1)
    np.maximum.at(out, elem, worst)
    return out


#: ``[solver] residual_tol = "auto"``: the equations-of-motion residual a mesh is refined to, as a
#: fraction of the body weight (rows in N; rows in N m: of the body weight times 1 m).
AUTO_RESIDUAL = 0.01


#: mesh_target's reason when "auto" has no scale.
NO_WEIGHT = "residual_tol \"auto\" is 1 % of the body weight, and this model has none: gravity 0 or no mass"


def residual_tol(solver, name, problems):
    """``[solver] residual_tol`` checked: None (no mesh refinement), a residual in N (N m for the
    rotational rows), or "auto" (AUTO_RESIDUAL of the body weight, resolved by refine_mesh); every
    problem's parameterization must have a mesh to refine. Not given: "auto" where every problem's
    parameterization has a mesh (collocation), "off" otherwise (docs/collocation.md)."""
    meshed = ["mesh" in getattr(_registry.load("parameterizations", problem.parameterization.plugin), "options", {})
              for problem in problems]
    tol = solver.get("residual_tol", "auto" if all(meshed) else "off")
    if tol == "off":
        return None
    where = f"{name}: [solver] residual_tol"
    if tol != "auto" and (not isinstance(tol, (int, float)) or isinstance(tol, bool) or not tol > 0):
        raise OcframeError(f"{where}: expected a positive residual in N m, \"auto\" (1 % of the body weight) "
                           f"or \"off\", given {tol!r}")
    for problem, mesh in zip(problems, meshed):
        if not mesh:
            raise OcframeError(f"{where}: {problem.parameterization.plugin} has no mesh to refine; "
                               "use plugin = \"collocation\" or remove residual_tol")
    return tol if tol == "auto" else float(tol)


def lay_out_mesh_round(problem, sol, bad):
    """The next mesh round's problem: laid out as a refinement round's (lay_out_round: a free
    duration at the optimum found, refinement's points kept as fractions of it), and the elements
    ``bad`` of ``sol`` halved (the mesh as fractions of T; none, the mesh stays)."""
    added = [t / problem.duration for t in problem.parameterization.options.get("extra_times", [])]
    lay_out_round(problem, sol, added)
    if not len(bad):
        return
    frac = np.asarray(sol.knots, float) / sol.duration
    bad = graded(frac, bad)
    frac = np.sort(np.concatenate([frac, (frac[bad] + frac[bad + 1]) / 2]))
    frac[0], frac[-1] = 0.0, 1.0
    problem.parameterization.options["mesh"] = frac.tolist()
    problem.parameterization.options["N"] = len(frac) - 1


#: A mesh round splits, besides the elements it must, every element that would be more than this
#: many times as long as a neighbour after the split. Without it the flyaway's landing force
#: rang by 10 % of the body weight in an element of 5 ms beside one of 21 ms however often the
#: small one was split: the state the long element hands over is the less consistent with the held
#: contact, and the small one corrects it within its own length.
GRADING = 2.0


def graded(frac, bad):
    """``bad`` (the elements to halve, of the mesh ``frac``) with the elements that grading adds."""
    h = np.diff(frac)
    split = np.zeros(len(h), bool)
    split[np.asarray(bad, int)] = True
    while True:
        after = np.where(split, h / 2, h)
        longer = np.zeros(len(h), bool)
        longer[:-1] |= after[:-1] > GRADING * after[1:] * (1 + 1e-9)
        longer[1:] |= after[1:] > GRADING * after[:-1] * (1 + 1e-9)
        more = longer & ~split
        if not more.any():
            return np.nonzero(split)[0]
        split |= more


def mesh_round_solver(solver):
    """``[solver]`` for a mesh round: MESH_ROUND_IPOPT under the problem's own Ipopt options."""
    return {**solver, "ipopt": {**MESH_ROUND_IPOPT, **solver.get("ipopt", {})}}
