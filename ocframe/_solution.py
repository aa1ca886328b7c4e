"""The Solution: what a solve returns and saves. ``read_solution`` reads it off a solved model --
costs, multipliers, every path constraint's largest violation on the 50-per-subinterval grid, the
physics report -- and ``Solution`` holds it, samples it on any grid and writes and reads its files.
A failed or interrupted solve is a Solution too (``success = False``, Ipopt's own status)."""
from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pyomo.environ as pyo

from ._build import _time_scale
from ._errors import OcframeError
from .transcription import restore_unread_torques

#: Samples per subinterval of a Solution's grid: where violations are checked and what is saved.
SAMPLES_PER_INTERVAL = 50


def _status_msg(info):
    msg = info.get("status_msg", b"")
    return msg.decode() if isinstance(msg, bytes) else str(msg)


def read_solution(built, nlp, info, wall, history, hessian, interrupted, families=None):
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
