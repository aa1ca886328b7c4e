"""The Solution: what a solve returns and saves. ``read_solution`` reads it off a solved model --
costs, multipliers, every path constraint's largest violation on the 50-per-subinterval grid, the
physics report -- and ``Solution`` holds it, samples it on any grid and writes and reads its files.
A failed or interrupted solve is a Solution too (``success = False``, Ipopt's own status)."""
from __future__ import annotations

import numpy as np
import pyomo.environ as pyo

from ocframe.codegen.family import compile_family
from ocframe.core.errors import OcframeError
from ocframe.model.physics import physics_report
from ocframe.results.solution import Solution
from ocframe.transcription.assembly import restore_extrapolated, restore_unread_torques
from ocframe.transcription.build import time_scale


def _status_msg(info):
    msg = info.get("status_msg", b"")
    return msg.decode() if isinstance(msg, bytes) else str(msg)


#: A held force that rings by more than this fraction of the body weight is warned of.
RINGING_WARNING = 0.02


def read_solution(built, nlp, info, wall, history, hessian, interrupted, families=None):
    """The Solution of one built problem after Ipopt; ``families``: ids of the FamilyData that
    belong to it when the NLP holds more (the other phases of a multi-phase problem)."""
    tr, ctx, model = built.transcription, built.ctx, built.ctx.model
    restore_unread_torques(ctx, tr)
    restore_extrapolated(tr)
    status = int(info["status"])
    scale = time_scale(built)
    sol = Solution(
        problem=built.problem.name,
        # Ipopt's own codes: 0 Solve_Succeeded, 1 Solved_To_Acceptable_Level; everything else failed.
        success=status == 0,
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
        parameterization={k: v for k, v in tr.info.items() if k != "warnings"},  # those go to the warnings
        hessian=hessian,
        joint_names=list(model.joint_names),
        actuated_names=list(model.actuated_names),
        duration=ctx.duration * scale,
        knots=(np.asarray(tr.knots) * scale).tolist(),
        multipliers=_multipliers(built, nlp, info, families),
        history=history,
    )
    sol.sampler = lambda t: _sample(built, t)
    sol.built = built
    sol.costs = _costs(built, sol, nlp)
    traj = sol.trajectory(sol.grid())
    sol.initial_kinetic_energy = float(model.energy(traj["q"][0], traj["qd"][0])[0])
    _check(built, sol, traj)
    return sol


def _multipliers(built, nlp, info, families):
    """Every constraint family's multipliers at its points (0 where a row is absent)."""
    tr, scale = built.transcription, time_scale(built)
    mult = np.asarray(info["mult_g"], float)
    out = {}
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
        out[fd.qualified_name or fd.name] = {"t": (tr.times[fd.points] * scale).tolist(),
                                             "labels": list(fd.labels),
                                             "values": values.reshape(P, m).tolist()}
    return out


def _costs(built, sol, nlp):
    """The cost terms as optimized (term_values: each term's value by its compiled family, as the
    NLP evaluated J; Pyomo's value of its Expression for a term it does not hold) and J."""
    terms = built.transcription.model.objective._ocframe_terms
    costs = {"J": sol.objective}
    for comp, value in term_values(nlp, terms):
        costs[comp.local_name] = value
    if not sol.success:  # Ipopt may stop before evaluating (e.g. too few degrees of freedom): J of the point
        costs["J"] = sol.objective = float(sum(float(c) * costs[comp.local_name] for c, comp in terms))
    return costs


def term_values(nlp, terms):
    """(component, value) of each cost term in ``terms`` ((coefficient, Expression) pairs) at the
    model's values: by the NLP's compiled families where it holds the term, else by Pyomo."""
    values = nlp.term_values()
    out = []
    for _, comp in terms:
        key = id(getattr(comp, "_ocframe_family", None))
        out.append((comp, values[key] if key in values else float(pyo.value(comp))))
    return out


def _check(built, sol, traj):
    """What the Solution says of itself on its grid: the plugins' reports, every path constraint's
    violation, the physics report, the [report] entries."""
    ctx, model = built.ctx, built.ctx.model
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
    for w in built.transcription.info.get("warnings", []):
        sol.extra.setdefault("warnings", []).append(w)
    found, per_family = path_violations(built, traj)
    worst = (np.max([rel.max(axis=1) for rel, _ in per_family.values()], axis=0) if per_family
             else np.zeros(len(traj["t"])))
    sol.violation_rows = (np.asarray(traj["t"]), worst)
    sol.family_rows = per_family
    sol.violations.update(found)
    sol.extra["torque_limits"] = {j: list(v) for j, v in ctx.torque_limits.items()}
    sol.extra["cost"] = {"plugin": built.problem.cost.plugin, "options": dict(built.problem.cost.options)}
    sol.extra["model_path"] = str(model.path)
    if built.problem.duration_bounds is not None:
        sol.extra["duration_bounds"] = list(built.problem.duration_bounds)
    forces = [f for _, contrib, _ in built.contributions.values() for f in contrib.forces]
    if forces:
        sol.extra["contact_forces"] = forces
    points = _point_forces(built, forces)
    if points:
        sol.extra["point_forces"] = points
    sol.extra["physics"] = physics_report(model, traj, list(model.actuated_names), forces, points)
    ringing = [r for r in sol.extra["physics"].get("ringing", []) if r["body_weights"] > RINGING_WARNING]
    if ringing:
        worst = max(ringing, key=lambda r: r["body_weights"])
        scheme = built.transcription.info.get("scheme")
        sol.extra.setdefault("warnings", []).append(
            f"the held force {worst['force']} rings by {worst['body_weights']:.0%} of the body weight between "
            f"neighbouring points (t = {worst['t']:.4g} s): not a force to publish"
            + ("; Hermite-Simpson leaves the contact forces a mode that alternates from point to point, "
               "scheme = \"radau\" has none (docs/collocation.md)" if scheme == "hermite-simpson" else ""))
    for key, spec in built.problem.report.items():
        sol.extra[key] = _reported(built, traj, key, spec)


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
    scale_t = time_scale(built)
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


def _point_forces(built, forces):
    """The contact forces at the parameterization's own points, where they are variables:
    {"t": [...], column: [...]} (sorted by time), or {} where there are none."""
    tr = built.transcription
    columns = {c for f in forces for c in f["columns"] if c is not None}
    if not columns or tr.interpolate is None:
        return {}
    pts = np.asarray(tr.sets["dynamics"])
    t = tr.times[pts] * time_scale(built)
    order = np.argsort(t, kind="stable")
    out = {"t": t[order].tolist()}
    for name, (spec, contrib, fams) in built.contributions.items():
        for aux in contrib.auxiliaries:
            if aux.at != "dynamics" or not aux.labels:
                continue
            var = tr.model.component(name).component(f"aux_{aux.name}")
            for k, label in enumerate(aux.labels):
                if label in columns:
                    vals = np.array([pyo.value(var[i, k]) for i in range(len(pts))], float)
                    out[label] = vals[order].tolist()
    return out if len(out) > 1 else {}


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
