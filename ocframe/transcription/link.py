"""The multi-phase link: each phase built as a single-phase problem would be (its own Pyomo block
``phase_<k>``), then the transitions between them (q continuous; q' continuous or jumping by the
impulse of the contacts that start) and the objective, the sum of every phase's cost terms."""
from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyomo.environ as pyo
import sympy as sp

from ocframe.core.errors import OcframeError
from ocframe.problem.phases import PhasedProblem
from ocframe.transcription.build import build
from ocframe.transcription.pointwise import add_constraint_family


@dataclass
class BuiltPhases:
    problem: PhasedProblem
    phases: list  # one ocframe.transcription.build.Built per phase
    model: pyo.ConcreteModel  # holds the phases' models as blocks phase_<k>
    impulses: dict  # phase index -> (labels, the impulse Var)
    build_time: float


def phase_guess(guess, k):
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
        b = build(ph.problem, phase_guess(guess, k))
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
        _continuous(block, before, after, last, first)
        return {}
    return _impact(pp, block, before, after, k)


def _continuous(block, before, after, last, first):
    """q' and tau continuous across the transition."""
    n = len(before.ctx.q)
    mb, ma = before.transcription.model, after.transcription.model
    _relax_repeated_holds(before, after)
    block.qd = pyo.Constraint(range(n), rule=lambda _, j: ma.qd[first, j] - mb.qd[last, j] == 0)
    # The torques too: an actuator does not jump because a contact ends or starts, and so a
    # problem cut into phases at any time is the same problem (tests/test_phases.py); unless the
    # phase's scheme lets them jump at every element end (Transcription.torque_jumps), where the
    # cut is one more. Both sides fixed (a joint made passive by equal torque bounds,
    # hold_equal_torques): a row without a variable, which Ipopt would see as a zero row of its
    # Jacobian.
    if after.transcription.torque_jumps:
        return
    block.tau = pyo.Constraint(range(len(before.ctx.tau)), rule=lambda _, a: (
        pyo.Constraint.Skip if getattr(ma.tau[first, a], "fixed", False) and getattr(mb.tau[last, a], "fixed", False)
        else ma.tau[first, a] - mb.tau[last, a] == 0))


def _impact(pp, block, before, after, k):
    """q' jumping by the impulse of the contacts that start with phase k: M (q'+ - q'-) = J^T Lambda,
    the impulse a variable (its normal components >= 0, in each contact's friction cone)."""
    ph = pp.phases[k]
    ctx = after.ctx
    n = len(before.ctx.q)
    mb, ma = before.transcription.model, after.transcription.model
    last, first = _ends(before)[1], _ends(after)[0]
    points = [f for _, contrib, _ in after.contributions.values() for f in contrib.forces]
    if not points:
        raise OcframeError(
            f"{pp.path.name}: phase {ph.name!r}: transition = \"impact\" needs a contact that starts with "
            "this phase (a contact plugin in its [[phases.constraints]]); add one, or use transition = \"continuous\"")
    labels, unilateral, lam, qd_after, rows, impulse_map = _impact_rows(ctx, points, k, n)
    block.impulse = pyo.Var(range(len(lam)), initialize=0.0,
                            bounds=lambda _, i: (0.0, None) if i in unilateral else (None, None))

    def point_vars(_):
        out = {ctx.q[j]: mb.q[last, j] for j in range(n)}
        out.update({ctx.qd[j]: mb.qd[last, j] for j in range(n)})
        out.update({qd_after[j]: ma.qd[first, j] for j in range(n)})
        out.update({s: block.impulse[i] for i, s in enumerate(lam)})
        return out

    _impulse_start(block, before, after, impulse_map, unilateral)
    add_constraint_family(block, "momentum", rows, tuple(ctx.q) + tuple(ctx.qd) + qd_after + tuple(lam),
                          point_vars, (ctx.t,), [[0.0]], 0.0, 0.0, [0], labels=ctx.joint_names)
    _impulse_cone(block, after, labels)
    return {k: (labels, block.impulse)}


_IMPACTS: dict = {}  # the key of an impact's contacts -> _impact_rows' answer, with its Model


def _impact_rows(ctx, points, k, n):
    """The SymPy of the impact into phase k, once per process for its model and contacts (every
    refinement round builds the transition again; deriving M (q'+ - q'-) - J^T Lambda and its
    impulse map took a second of each flyaway build): _impulse_symbols' labels, unilateral
    components and symbols, the symbols of q'+, the momentum rows and q -> the Jacobian of J^T
    Lambda in Lambda (a NumPy function)."""
    key = (id(ctx.model), k, n, tuple((f["point"], tuple(c is not None for c in f["columns"]),
                                       bool(f.get("cone", {}).get("unilateral"))) for f in points))
    hit = _IMPACTS.get(key)
    if hit is None or hit[0] is not ctx.model:  # a Model of another file that got the same id
        labels, force_rows, unilateral, lam = _impulse_symbols(ctx, points, k, n)
        qd_after = tuple(sp.Symbol(f"qd_after_{j}") for j in range(n))
        M = ctx.model.sym_mass_matrix()
        rows = list(M * (sp.Matrix(qd_after) - sp.Matrix(ctx.qd)) - sp.Matrix(force_rows))
        impulse_map = sp.lambdify(ctx.q, sp.Matrix(force_rows).jacobian(sp.Matrix(lam)), "numpy")
        hit = _IMPACTS[key] = (ctx.model, labels, unilateral, lam, qd_after, rows, impulse_map)
    return hit[1:]


def _impulse_symbols(ctx, points, k, n):
    """The impulse's components, one symbol per force column of each contact point: their labels,
    the generalized impulse J^T Lambda (n rows), the indices of the normal components of
    unilateral contacts, and the symbols."""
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
    return labels, force_rows, unilateral, lam


def _impulse_start(block, before, after, impulse_map, unilateral):
    """Start value: the impulse that best explains the start values' jump of q' (zero would leave
    the momentum rows far from held and send Ipopt away from a good guess); ``impulse_map(q)``:
    the Jacobian of J^T Lambda in Lambda."""
    ctx = after.ctx
    n = len(before.ctx.q)
    mb, ma = before.transcription.model, after.transcription.model
    last, first = _ends(before)[1], _ends(after)[0]
    q0 = np.array([pyo.value(mb.q[last, j]) for j in range(n)])
    jump = np.array([pyo.value(ma.qd[first, j]) - pyo.value(mb.qd[last, j]) for j in range(n)])
    A = np.asarray(impulse_map(*q0), float)
    start = np.linalg.lstsq(A, ctx.model.mass_matrix(q0) @ jump, rcond=None)[0]
    for i, v in enumerate(start):
        block.impulse[i].set_value(max(float(v), 0.0) if i in unilateral else float(v))


def _impulse_cone(block, after, labels):
    """|sum Lambda_x| <= f sum Lambda_y over each contact's points, like its forces."""
    cone = []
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
    if all(b.transcription.duration_var is None for b in builts):
        # Fixed phases: their sum is a number, checked against the total when the file was read
        # (ocframe.problem.phases), and Pyomo refuses a constraint without a variable.
        return
    if bounds is None:
        root.total_duration = pyo.Constraint(expr=sum(parts) == guess)
    else:
        root.total_duration = pyo.Constraint(expr=pyo.inequality(bounds[0], sum(parts), bounds[1]))
