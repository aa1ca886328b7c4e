"""Multi-phase problems: one movement as a sequence of phases, each with its own contacts.

A problem file that lists ``[[phases]]`` poses them in order; every top-level table is the default
of every phase, which may override it::

    model = "gymnast.toml"            # shared (a phase may name its own, with the same coordinates)
    duration = { guess = 1.2, lower = 0.9, upper = 1.6 }   # optional: the total of the phases
    [parameterization]                # defaults; a phase's own table is merged over it
    plugin = "collocation"
    N = 10
    [cost]                            # shared unless a phase gives its own
    plugin = "sthenic"
    [[constraints]]                   # held in every phase, before the phase's own
    plugin = "torque-bounds"

    [[phases]]
    name = "stance"
    duration = { guess = 0.3, lower = 0.15, upper = 0.6 }   # fixed (a number) or free
    parameterization = { N = 8 }
    guess = { initial = [...], final = [...] }              # in the phase's own time
    [[phases.constraints]]
    plugin = "contact"
    points = { toe = "ground", heel = "ground" }

    [[phases]]
    name = "landing"
    transition = "impact"             # how it starts: "continuous" (default) or "impact"

Time inside a phase starts at 0: constraints ``at = "initial"``/``"final"`` hold at the phase's
start and end (a release, a take-off). Transitions:

* ``"continuous"``: q, q' and the torques equal on both sides (what a contact that ends, a
  take-off or a release, leaves continuous; the contact forces and q'' may jump);
* ``"impact"``: q continuous; q' jumps by the impulse Lambda of the contacts that start with the
  phase, M(q) (q'+ - q'-) = J_c(q)^T Lambda, plastic: the phase's contact plugin holds the contact
  points at rest from its first point on, so they are at rest just after. Lambda has the components
  the contact holds (both for ``fixed``/``ground``, the normal for ``normal``); its normal component
  is >= 0 when the contact is ``unilateral`` and within the friction cone when it has ``friction``.
  The torques may jump with the impact.

The phases are solved together, as one NLP (one Ipopt run): each phase is built as a single-phase
problem would be (its own Pyomo block ``phase_<k>``), then the transitions and the objective, the
sum of every phase's cost terms, are added around them.
"""
from __future__ import annotations

import copy
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pyomo.environ as pyo
import sympy as sp

from ._build import build, refines
from ._errors import OcframeError
from ._ipopt import run_ipopt
from ._pointwise import add_constraint_family
from ._problem import Problem, _duration, _resolve, problem_from
from ._refine import (DEFAULT_REFINE, count_earlier, element_residuals, lay_out_mesh_round, lay_out_round,
                      mesh_round_solver, refinement_round, residual_tol, violated_fractions)
from ._solution import Solution, read_solution

TRANSITIONS = ("continuous", "impact")
_PHASE_KEYS = {"name", "duration", "transition", "model", "parameterization", "cost", "constraints", "guess"}


@dataclass
class Phase:
    name: str
    problem: Problem  # the phase as a single-phase problem (its time starts at 0)
    transition: str  # how it starts: "continuous" or "impact" ("start" for the first phase)


@dataclass
class PhasedProblem:
    path: Path
    name: str
    parameters: dict
    phases: list
    solver: dict = field(default_factory=dict)
    # The total duration: None (free, the sum of the phases), or (guess, bounds) as for a duration.
    total: tuple | None = None

    @property
    def duration(self):
        return sum(ph.problem.duration for ph in self.phases)

    @property
    def model_path(self):  # the shared model (a phase may name its own with the same coordinates)
        return self.phases[0].problem.model_path

    @property
    def guess(self):  # each phase has its own [guess]; a sweep's perturbed starts ask the whole
        return {}

    @property
    def report(self):  # [report] entries are single-phase; a sweep asks every problem for them
        return {}


def load_phases(path: Path, data: dict, params: dict) -> PhasedProblem:
    """The [[phases]] of a problem file (read by ocframe._problem.load_problem)."""
    name = path.name
    tables = data["phases"]
    if not isinstance(tables, list) or not tables:
        raise OcframeError(f"{name}: phases: expected a list of [[phases]] tables, each with a name and a duration")
    if data.get("report"):
        raise OcframeError(f"{name}: [report]: not available for a multi-phase problem; solution.json has each "
                           "phase's states at its start and end in trajectory.csv (the phase column)")
    if "dense_start" in data.get("solver", {}):
        raise OcframeError(f"{name}: [solver] dense_start: not available for a multi-phase problem (its phases "
                           "are solved together from their guesses); remove it")
    shared = {k: v for k, v in data.items() if k not in ("phases", "duration", "name", "description", "report")}
    phases, seen = [], set()
    for k, table in enumerate(tables, start=1):
        if not isinstance(table, dict):
            raise OcframeError(f"{name}: [[phases]] #{k}: expected a table with name, duration, constraints")
        pname = table.get("name", f"phase{k}")
        where = f"{name}: phase {pname!r}"
        if not isinstance(pname, str) or not pname.isidentifier():
            raise OcframeError(f"{name}: [[phases]] #{k}: name: expected a word (letters, digits, _), given {pname!r}")
        if pname in seen:
            raise OcframeError(f"{where}: two phases have this name; give each phase its own name")
        seen.add(pname)
        unknown = sorted(set(table) - _PHASE_KEYS)
        if unknown:
            raise OcframeError(f"{where}: unknown key {unknown[0]!r}; a phase's keys are {', '.join(sorted(_PHASE_KEYS))}")
        if "duration" not in table:
            raise OcframeError(f"{where}: missing duration (seconds, or {{ guess, lower, upper }} for a free one)")
        transition = table.get("transition", "continuous" if k > 1 else "start")
        if k == 1 and "transition" in table:
            raise OcframeError(f"{where}: transition: the first phase has none (it starts the movement); "
                               "remove it, or give it to the phase that follows")
        if k > 1 and transition not in TRANSITIONS:
            raise OcframeError(f"{where}: transition: expected one of {', '.join(TRANSITIONS)}, given {transition!r}")
        merged = dict(shared)
        merged["duration"] = table["duration"]
        for key in ("model", "cost", "guess"):
            if key in table:
                merged[key] = table[key]
        if "parameterization" in table:
            if not isinstance(table["parameterization"], dict):
                raise OcframeError(f"{where}: parameterization: expected a table, e.g. {{ N = 10 }}")
            merged["parameterization"] = {**shared.get("parameterization", {}), **table["parameterization"]}
        merged["constraints"] = list(shared.get("constraints", [])) + list(table.get("constraints", []))
        problem = problem_from(path, merged, params, where, problem_name=pname)
        phases.append(Phase(pname, problem, transition))
    total = None
    if "duration" in data:
        total = _duration(_resolve(data["duration"], params, f"{name}: duration"), name)
        _check_total(name, phases, total)
    return PhasedProblem(path=path, name=data.get("name", path.stem), parameters=params, phases=phases,
                         solver=_resolve(data.get("solver", {}), params, f"{name}: [solver]"), total=total)


def _check_total(name, phases, total):
    """Durations that cannot add up to the total are refused before anything is built."""
    lo = sum((ph.problem.duration_bounds or (ph.problem.duration,) * 2)[0] for ph in phases)
    hi = sum((ph.problem.duration_bounds or (ph.problem.duration,) * 2)[1] for ph in phases)
    guess, bounds = total
    tlo, thi = bounds or (guess, guess)
    if lo > thi * (1 + 1e-12) or hi < tlo * (1 - 1e-12):
        raise OcframeError(
            f"{name}: duration: the phases' durations add up to between {lo:g} and {hi:g} s, which cannot "
            f"make the total {'of ' + format(guess, 'g') if bounds is None else f'in [{tlo:g}, {thi:g}]'} s; "
            "widen a phase's duration bounds or the total")


# ---- building ---------------------------------------------------------------------------------

@dataclass
class BuiltPhases:
    problem: PhasedProblem
    phases: list  # one ocframe._build.Built per phase
    model: pyo.ConcreteModel  # holds the phases' models as blocks phase_<k>
    impulses: dict  # phase index -> (labels, the impulse Var)
    build_time: float


def _phase_guess(guess, k):
    """Phase k's guess from a multi-phase Solution (continuation); None: the phase's own [guess]."""
    if guess is None:
        return None
    phases = getattr(guess, "phases", None)
    if not phases:
        raise OcframeError("a multi-phase problem starts from its phases' own [guess] tables or from a "
                           "multi-phase Solution (continuation); perturbed starts of one [guess] are not "
                           "available for it")
    return phases[min(k, len(phases) - 1)]


def build_phases(pp: PhasedProblem, guess=None) -> BuiltPhases:
    t0 = time.perf_counter()
    root = pyo.ConcreteModel()
    builts, terms = [], []
    for k, ph in enumerate(pp.phases):
        b = build(ph.problem, _phase_guess(guess, k))
        if k and b.ctx.model.joint_names != builts[-1].ctx.model.joint_names:
            raise OcframeError(
                f"{pp.path.name}: phase {ph.name!r}: its model {Path(ph.problem.model_path).name} has the "
                f"coordinates ({', '.join(b.ctx.model.joint_names)}), phase {pp.phases[k - 1].name!r} has "
                f"({', '.join(builts[-1].ctx.model.joint_names)}): a transition joins the same coordinates; "
                "give both phases one model")
        m = b.transcription.model
        m.objective.deactivate()
        terms += list(m.objective._ocframe_terms)
        root.add_component(f"phase_{k}", m)
        builts.append(b)
    impulses = {}
    for k in range(1, len(builts)):
        impulses.update(_link(pp, root, builts[k - 1], builts[k], k))
    _total_duration(pp, root, builts)
    root.objective = pyo.Objective(expr=sum(float(c) * comp for c, comp in terms) if terms else 0.0)
    root.objective._ocframe_terms = terms
    root.objective._ocframe_expr = root.objective.expr
    return BuiltPhases(pp, builts, root, impulses, time.perf_counter() - t0)


def _ends(b):
    tr = b.transcription
    return int(tr.sets["initial"][0]), int(tr.sets["final"][0])


def _link(pp, root, before, after, k):
    """Rows of the transition into phase k: q continuous; q' continuous or jumping by an impulse."""
    ph = pp.phases[k]
    n = len(before.ctx.q)
    mb, ma = before.transcription.model, after.transcription.model
    last, first = _ends(before)[1], _ends(after)[0]
    block = pyo.Block()
    root.add_component(f"transition_{k}", block)
    block.q = pyo.Constraint(range(n), rule=lambda _, j: ma.q[first, j] - mb.q[last, j] == 0)
    if ph.transition == "continuous":
        _relax_repeated_holds(before, after)
        block.qd = pyo.Constraint(range(n), rule=lambda _, j: ma.qd[first, j] - mb.qd[last, j] == 0)
        # The torques too: an actuator does not jump because a contact ends or starts, and so a
        # problem cut into phases at any time is the same problem (tests/test_phases.py).
        block.tau = pyo.Constraint(range(len(before.ctx.tau)), rule=lambda _, a: ma.tau[first, a] - mb.tau[last, a] == 0)
        return {}
    ctx = after.ctx
    points = [f for _, contrib, _ in after.contributions.values() for f in contrib.forces]
    if not points:
        raise OcframeError(
            f"{pp.path.name}: phase {ph.name!r}: transition = \"impact\" needs a contact that starts with "
            "this phase (a contact plugin in its [[phases.constraints]]); add one, or use transition = \"continuous\"")
    labels, force_rows, unilateral, lam = [], [sp.S.Zero] * n, [], []
    for f in points:
        axes = [a for a, col in enumerate(f["columns"]) if col is not None]
        syms = [sp.Symbol(f"impulse_{k}_{len(lam) + i}") for i in range(len(axes))]
        F = [0, 0]
        for a, s in zip(axes, syms):
            F[a] = s
            labels.append(f"{'xy'[a]}_{f['point']}")
        lam += syms
        force_rows = [r + g for r, g in zip(force_rows, ctx.generalized_force(f["point"], F))]
        if f.get("cone", {}).get("unilateral"):  # the contact's own declaration, as its forces'
            unilateral.append(len(lam) - 1)  # the normal (y) component is each point's last
    qd_after = tuple(sp.Symbol(f"qd_after_{j}") for j in range(n))
    M = ctx.model.sym_mass_matrix()
    rows = list(M * (sp.Matrix(qd_after) - sp.Matrix(ctx.qd)) - sp.Matrix(force_rows))
    block.impulse = pyo.Var(range(len(lam)), initialize=0.0,
                            bounds=lambda _, i: (0.0, None) if i in unilateral else (None, None))

    def point_vars(_):
        out = {ctx.q[j]: mb.q[last, j] for j in range(n)}
        out.update({ctx.qd[j]: mb.qd[last, j] for j in range(n)})
        out.update({qd_after[j]: ma.qd[first, j] for j in range(n)})
        out.update({s: block.impulse[i] for i, s in enumerate(lam)})
        return out

    # Start value: the impulse that best explains the start values' jump of q' (zero would leave
    # the momentum rows far from held and send Ipopt away from a good guess).
    q0 = np.array([pyo.value(mb.q[last, j]) for j in range(n)])
    jump = np.array([pyo.value(ma.qd[first, j]) - pyo.value(mb.qd[last, j]) for j in range(n)])
    A = np.asarray(sp.lambdify(ctx.q, sp.Matrix(force_rows).jacobian(sp.Matrix(lam)), "numpy")(*q0), float)
    start = np.linalg.lstsq(A, ctx.model.mass_matrix(q0) @ jump, rcond=None)[0]
    for i, v in enumerate(start):
        block.impulse[i].set_value(max(float(v), 0.0) if i in unilateral else float(v))
    add_constraint_family(block, "momentum", rows, tuple(ctx.q) + tuple(ctx.qd) + qd_after + tuple(lam),
                          point_vars, (ctx.t,), [[0.0]], 0.0, 0.0, [0], labels=ctx.joint_names)
    cone = []  # |sum Lambda_x| <= f sum Lambda_y over each contact's points, like its forces
    for _, contrib, _ in after.contributions.values():
        fr = contrib.forces[0].get("cone", {}).get("friction") if contrib.forces else None
        if fr is None:
            continue
        idx = [i for i, lab in enumerate(labels) if lab.split("_", 1)[1] in {f["point"] for f in contrib.forces}]
        nx = sum(block.impulse[i] for i in idx if labels[i].startswith("x_"))
        ny = sum(block.impulse[i] for i in idx if labels[i].startswith("y_"))
        cone += [fr * ny - nx >= 0, fr * ny + nx >= 0]
    if cone:
        block.cone = pyo.ConstraintList()
        for c in cone:
            block.cone.add(c)
    return {k: (labels, block.impulse)}


def _relax_repeated_holds(before, after):
    """A point held on both sides of a continuous transition: the later phase's position and
    velocity rows at its first point (position, rest, velocity, and its start condition velocity0)
    repeat the earlier phase's at its last, or what one phase leaves free at an interior point (the
    same q and q'), and holding them twice breaks Ipopt's constraint qualification: they are left
    unbounded. Its acceleration0 (the held point not accelerating) stays: q'' may jump at the
    transition, so the later phase's first q'' is a variable of its own, and without that row its
    held component would be free to ring node to midpoint through the whole phase (+a, -a/2, +a,
    ..., a mode the Hermite-Simpson equations do not see), with the contact force ringing with it."""
    held = {f["point"] for _, contrib, _ in before.contributions.values() for f in contrib.forces}
    for _, contrib, fams in after.contributions.values():
        shared = held & {f["point"] for f in contrib.forces}
        for fd in fams if shared else ():
            if fd.name not in ("position", "rest", "velocity", "velocity0"):
                continue
            for r, label in enumerate(fd.labels):
                if label.rsplit(".", 1)[0] in shared:
                    fd.lower[0, r], fd.upper[0, r] = -np.inf, np.inf


def _total_duration(pp, root, builts):
    if pp.total is None:
        return
    guess, bounds = pp.total
    parts = [b.transcription.duration_var if b.transcription.duration_var is not None else b.ctx.duration
             for b in builts]
    if bounds is None:
        root.total_duration = pyo.Constraint(expr=sum(parts) == guess)
    else:
        root.total_duration = pyo.Constraint(expr=pyo.inequality(bounds[0], sum(parts), bounds[1]))


# ---- solving ----------------------------------------------------------------------------------

def solve_phases(pp: PhasedProblem, guess=None, progress=None):
    """One Ipopt run over all phases; the Solution holds one Solution per phase (``phases``). In
    dense mode, refinement as for one phase (ocframe._refine.refine_dense): the grid times where a
    phase's path constraints are violated become constraint points of that phase, and all phases
    are solved again from the previous solution. With ``[solver] residual_tol`` (N m), mesh
    refinement as for one phase (ocframe._refine.refine_mesh): the elements of any phase whose
    equations-of-motion residual on the grid exceeds it are halved, and all phases are solved
    again (at most ``mesh_rounds``, default 4)."""
    pp = copy.deepcopy(pp)  # refinement writes the phases' extra_times, meshes and durations
    for k, ph in enumerate(pp.phases):  # a free duration starts where the guess has it
        part = _phase_guess(guess, k) if guess is not None and not isinstance(guess, dict) else None
        if part is not None and ph.problem.duration_bounds is not None:
            lo, hi = ph.problem.duration_bounds
            ph.problem.duration = float(np.clip(part.duration, lo, hi))
    tol = residual_tol(pp.solver, pp.path.name, [ph.problem for ph in pp.phases])
    sol = _solve_refined(pp, guess, progress)
    if tol is None:
        return sol
    history, rounds = [], int(pp.solver.get("mesh_rounds", 4))
    for k in range(rounds + 1):
        worst = [element_residuals(p) for p in sol.phases]
        bad = [np.nonzero(w > tol)[0] for w in worst]
        history.append({"round": k, "elements": sum(map(len, worst)), "max_residual": max(float(w.max()) for w in worst),
                        "split": sum(map(len, bad)), "per_phase": {p.extra["phase"]["name"]: {
                            "elements": len(w), "max_residual": float(w.max()), "split": len(b)}
                            for p, w, b in zip(sol.phases, worst, bad)}, "status": sol.status_msg})
        if not any(map(len, bad)) or sol.status not in (0, 1) or k == rounds:
            break
        for ph, p, b in zip(pp.phases, sol.phases, bad):
            lay_out_mesh_round(ph.problem, p, b)
        pp.solver = mesh_round_solver(pp.solver)
        sol = _continued(_solve_refined(pp, sol, progress), sol)
    sol.extra["mesh_refinement"] = history
    return sol


def _continued(new, earlier):
    """A solve continued from ``earlier`` reports the iterations and times of both, the whole and
    each phase alike (one Ipopt run per round for all phases: the same totals)."""
    count_earlier(new, earlier)
    for part in new.phases:
        part.iterations, part.wall_time_s, part.cpu_time_s, part.eval_time_s = (
            new.iterations, new.wall_time_s, new.cpu_time_s, new.eval_time_s)
    return new


def _solve_refined(pp, guess, progress):
    """One solve of all phases and its dense-mode refinement rounds."""
    rounds = int(pp.solver.get("refine", DEFAULT_REFINE))
    tol = float(pp.solver.get("refine_tol", 1e-6))
    added = [[t / ph.problem.duration for t in ph.problem.parameterization.options.get("extra_times", [])]
             for ph in pp.phases]
    history, sol = [], None
    for k in range(rounds + 1):
        built = build_phases(pp, guess if sol is None else sol)
        new = combine(built, *run_ipopt(built.model, pp, progress))
        sol = new if sol is None else _continued(new, sol)
        times = [violated_fractions(p, a, tol) if refines(ph.problem) else []
                 for ph, p, a in zip(pp.phases, sol.phases, added)]
        history.append(refinement_round(k, sol, sum(map(len, times)), history))
        if not any(times) or sol.status not in (0, 1) or k == rounds:
            break
        for ph, p, a, extra in zip(pp.phases, sol.phases, added, times):
            a[:] = sorted(a + extra)
            lay_out_round(ph.problem, p, a)
    if len(history) > 1 or history[0]["added_points"]:
        sol.extra["refinement"] = history
    return sol


def combine(built: BuiltPhases, nlp, info, wall, history, hessian, interrupted):
    pp = built.problem
    parts, start = [], 0.0
    for k, (ph, b) in enumerate(zip(pp.phases, built.phases)):
        m = b.transcription.model
        fams = {id(c._ocframe_family) for c in m.component_objects(pyo.Constraint, descend_into=True)
                if getattr(c, "_ocframe_family", None) is not None}
        own = dict(info)
        own["obj_val"] = float(sum(float(c) * pyo.value(comp) for c, comp in m.objective._ocframe_terms))
        sol = read_solution(b, nlp, own, wall, history, hessian, interrupted, families=fams)
        sol.extra["phase"] = {"name": ph.name, "index": k, "start": start, "transition": ph.transition}
        if k in built.impulses:
            labels, var = built.impulses[k]
            sol.extra["phase"]["impulse"] = {lab: float(pyo.value(var[i])) for i, lab in enumerate(labels)}
        start += sol.duration
        parts.append(sol)
    first = parts[0]
    costs = {"J": float(info["obj_val"])}
    for sol in parts:
        for key, v in sol.costs.items():
            if key != "J" and isinstance(v, (int, float)):
                costs[key] = costs.get(key, 0.0) + float(v)
    if not first.success:
        costs["J"] = float(sum(sol.costs["J"] for sol in parts))
    total = Solution(
        problem=pp.name, success=first.success, status=first.status, status_msg=first.status_msg,
        message=first.message, iterations=first.iterations, wall_time_s=wall, cpu_time_s=nlp.cpu_time,
        eval_time_s=nlp.eval_time,
        build_time_s=built.build_time, objective=costs["J"], parameters=dict(pp.parameters),
        parameterization={"phases": [sol.parameterization for sol in parts]}, hessian=hessian,
        joint_names=list(first.joint_names), actuated_names=list(first.actuated_names), duration=start,
        knots=_knots(parts), history=history, costs=costs,
        violations={f"{sol.extra['phase']['name']}.{key}": v for sol in parts for key, v in sol.violations.items()},
        initial_kinetic_energy=first.initial_kinetic_energy)
    total.phases = parts
    total.extra["model_path"] = first.extra.get("model_path")
    total.extra["torque_limits"] = first.extra.get("torque_limits", {})
    forces = {f["point"]: f for sol in parts for f in sol.extra.get("contact_forces", [])}
    if forces:
        total.extra["contact_forces"] = list(forces.values())
    warnings = [f"phase {sol.extra['phase']['name']}: {w}" for sol in parts for w in sol.extra.get("warnings", [])]
    if warnings:
        total.extra["warnings"] = warnings
    total._built = built
    return total


def _knots(parts):
    out = []
    for sol in parts:
        k = np.asarray(sol.knots, float) + sol.extra["phase"]["start"]
        out += k[1:].tolist() if out else k.tolist()
    return out
