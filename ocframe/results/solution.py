"""The Solution: what a solve returns and saves, as plain data. It samples itself on any grid
(exactly, from the parameterization, while the solve that made it is in memory; a loaded one
interpolates its saved grid) and writes and reads solution.json and trajectory.csv. A failed or
interrupted solve is a Solution too (``success = False``, Ipopt's own status)."""
from __future__ import annotations

import html
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ocframe.core.errors import OcframeError
from ocframe.model.physics import summary_lines

#: Samples per subinterval of a Solution's grid: where violations are checked and what is saved.
SAMPLES_PER_INTERVAL = 50


@dataclass
class Solution:
    """The result of a solve. Leads with success, status (Ipopt's code) and status_msg (Ipopt's
    message, verbatim). ``trajectory(t)`` gives q, qd, qdd, tau, the root wrench and every column a
    plugin adds, on any time grid (exact from the parameterization while the solve is in memory; a
    loaded solution interpolates its saved grid).

    A Solution fresh from a solve also carries, as plain attributes that are never saved: ``built``
    (the built problem it was read from), ``sampler`` (t -> the exact trajectory), ``violation_rows``
    and ``family_rows`` (each path constraint's violation and slack on the grid, what refinement
    reads) and, in dense mode, ``ipopt_point`` (Ipopt's primal-dual point, a warm start)."""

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
    actuated_names: list = None  # the columns of tau (all of q if not given; [] when none is actuated)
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

    def _repr_html_(self):
        """The summary as a table, for a notebook: status, costs, duration, the largest violation of
        every path constraint on the grid, the physics report, each phase, the warnings; under it
        the interactive report (:func:`_report_document`: the view ``import ocframe`` registers,
        which imports ocframe.reports.html on its first call; without a view, the report.html
        saved next to a loaded solution)."""
        rows = [("problem", self.problem),
                ("status", f"{'optimal' if self.success else 'FAILED'}: {self.status_msg}"),
                ("iterations", f"{self.iterations} ({self.wall_time_s:.2f} s in Ipopt)"),
                ("duration", f"{self.duration:.4g} s")]
        rows += [(k, f"{v:.6g}") for k, v in self.costs.items() if isinstance(v, (int, float))]
        rows += [(f"violation {k}", f"{v.get('relative', 0.0):.2e} relative") for k, v in self.violations.items()]
        for part in self.phases or [self]:
            pre = f"phase {part.extra['phase']['name']}: " if part is not self else ""
            if pre:
                rows.append((pre.rstrip(": "), f"{part.duration:.4g} s, J {part.costs.get('J', math.nan):.6g}"))
            physics = part.extra.get("physics")
            rows += [(f"{pre}physics", line) for line in (summary_lines(physics) if physics else [])]
        rows += [("WARNING", w) for w in self.extra.get("warnings", []) or []]
        body = "".join(f"<tr><th style='text-align:left'>{html.escape(str(k))}</th>"
                       f"<td style='text-align:left'>{html.escape(str(v))}</td></tr>" for k, v in rows)
        report = _report_document(self)
        # The report is a whole page (its own plotly.js, script and styles): in an iframe it runs
        # apart from the notebook's page, whose styles and scripts it would otherwise meet.
        frame = ("" if report is None else
                 f"<iframe srcdoc=\"{html.escape(report, quote=True)}\" sandbox=\"allow-scripts\" "
                 "style='width:100%;height:900px;border:1px solid #ddd' title='ocframe report'></iframe>")
        return f"<table>{body}</table>{frame}"

    def __post_init__(self):
        if self.actuated_names is None:
            self.actuated_names = list(self.joint_names)

    def violating_times(self, tol):
        t, rel = self.violation_rows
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
        sample = getattr(self, "sampler", None)
        if sample is not None:
            out = sample(t)
            built = self.built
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
                out[key] = (np.stack([np.interp(t, saved["t"], arr[:, j]) for j in range(arr.shape[1])], -1)
                            if arr.shape[1] else np.zeros((len(t), 0)))  # tau with nothing actuated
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
        """solution.json + trajectory.csv (columns t, q_*, qd_*, qdd_*, tau_*, then plugin columns),
        and trajectory.sto: the coordinates as an OpenSim motion (:func:`write_sto`)."""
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
        write_sto(directory / "trajectory.sto", traj["t"], dict(zip(self.joint_names, np.asarray(traj["q"]).T)),
                  name=Path(str(self.problem)).stem or "ocframe")
        (directory / "solution.json").write_text(json.dumps(jsonable(self.to_dict()), indent=1))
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
                  joint_names=d["joint_names"], actuated_names=d.get("actuated_names"),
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


#: The function that draws a Solution's report (Solution -> one HTML document) for ``_repr_html_``.
#: The report lives in ocframe.reports, a layer above this one that this module must not import;
#: ocframe.reports.html registers it here when it is imported.
_REPORT_VIEW = []


def register_report_view(render) -> None:
    """Have a notebook show ``render(solution)`` (an HTML document) under every Solution's summary."""
    _REPORT_VIEW[:] = [render]


def _report_document(sol):
    """The report a notebook shows under the summary: the registered view's, else the report.html
    saved next to a loaded solution (``ocframe report``), else none."""
    if _REPORT_VIEW:
        try:
            return _REPORT_VIEW[0](sol)
        except Exception as exc:  # a report that cannot be drawn must not cost the summary
            return f"<p>No report: {html.escape(type(exc).__name__)}: {html.escape(str(exc))}</p>"
    directory = getattr(sol, "directory", None)
    if directory is not None and (Path(directory) / "report.html").is_file():
        return (Path(directory) / "report.html").read_text(encoding="utf-8")
    return None


def write_sto(path, times, columns: dict, name: str = "ocframe") -> Path:
    """Write an OpenSim motion in the Storage format (.sto): the header (``name``, ``version=1``,
    ``nRows=``, ``nColumns=`` counting the time column, ``inDegrees=no``, ``endheader``), a line of
    labels ``time`` then one per column, and one tab-separated row per sample. ``columns`` are
    {coordinate name: values}, angles in radians and translations in metres as ocframe has them.
    A time repeated (the boundary of two phases, sampled in each) is written once, its later row,
    so the times increase as OpenSim expects."""
    t = np.asarray(times, float)
    keep = np.append(np.diff(t) > 0, True)
    table = np.column_stack([t] + [np.asarray(v, float) for v in columns.values()])[keep]
    head = [name, "version=1", f"nRows={len(table)}", f"nColumns={table.shape[1]}", "inDegrees=no", "endheader",
            "\t".join(["time", *columns])]
    path = Path(path)
    np.savetxt(path, table, delimiter="\t", header="\n".join(head), comments="", fmt="%.12g")
    return path


def jsonable(obj):
    if isinstance(obj, dict):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v) for v in obj]
    if isinstance(obj, (np.floating, float)):
        f = float(obj)
        return f if math.isfinite(f) else None
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, np.ndarray):
        return jsonable(obj.tolist())
    if isinstance(obj, Path):
        return str(obj)
    return obj
