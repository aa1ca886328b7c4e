"""The tables of a sweep directory: table.md and table.csv, one row per point, and the one-line
texts of a point and a status the progress output shares with them."""
from __future__ import annotations

import csv
import math
import os
from pathlib import Path

from ocframe.sweep.spec import Sweep

#: Ipopt's ApplicationReturnStatus codes, for the table.
IPOPT_STATUS = {
    0: "Solve_Succeeded", 1: "Solved_To_Acceptable_Level", 2: "Infeasible_Problem_Detected",
    3: "Search_Direction_Becomes_Too_Small", 4: "Diverging_Iterates", 5: "User_Requested_Stop",
    6: "Feasible_Point_Found", -1: "Maximum_Iterations_Exceeded", -2: "Restoration_Failed",
    -3: "Error_In_Step_Computation", -4: "Maximum_CpuTime_Exceeded", -5: "Maximum_WallTime_Exceeded",
    -10: "Not_Enough_Degrees_Of_Freedom", -11: "Invalid_Problem_Definition", -12: "Invalid_Option",
    -13: "Invalid_Number_Detected", -100: "Unrecoverable_Exception", -101: "NonIpopt_Exception_Thrown",
    -102: "Insufficient_Memory", -199: "Internal_Error",
}


def num(v, default=math.nan):
    return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else default



class _Violation(dict):
    """A family's largest violation: the relative figure in table.csv, the value in its unit and
    where in table.md ("-215 N @ 0.32 s"; "held" when within 1e-6 relative)."""

    def csv(self):
        return fmt(self.get("relative"), 8)

    def md(self):
        rel = self.get("relative")
        if rel is None:
            return ""
        if rel <= 1e-6 or "value" not in self:
            return "held" if rel <= 1e-6 else fmt(rel)
        unit = f" {self['unit']}" if self.get("unit") else ""
        return f"{self['value']:.3g}{unit} @ {self['t']:.3g} s"


def fmt(v, digits=4) -> str:
    if isinstance(v, _Violation):
        return v.md()
    if v is None or isinstance(v, str):
        return "" if v is None else v
    if isinstance(v, bool):
        return str(v).lower()
    if isinstance(v, int):
        return str(v)
    v = float(v)
    if not math.isfinite(v):
        return str(v)
    return f"{v:.{digits}g}"


def status_text(rec) -> str:
    if rec is None:
        return "not solved"
    if "error" in rec and "status_code" not in rec:
        return f"error: {rec['error']}"
    code = rec.get("status_code")
    return IPOPT_STATUS.get(code, f"{code} {rec.get('status', '')}")


def point_line(st) -> str:
    """One line of a finished point (``st``: its state in the run, with ``point`` and ``record``)."""
    rec = st.record or {}
    info = rec.get("sweep", {})
    starts = info.get("starts", [])
    total = sum(num(s.get("wall_time_s"), 0.0) for s in starts)
    best = info.get("best_start")
    opt = info.get("optima")
    return (f"{st.point.name}: {status_text(rec)}, J = {fmt(rec.get('J'))}, "
            f"best start {best} of {len(starts)}, {fmt(total, 3)} s"
            + (f", {len(opt)} distinct optim{'a' if len(opt) > 1 else 'um'} (the best reached by "
               f"{opt[0]['count']} of {len(starts)})" if opt and len(starts) > 1 else ""))


def _row(st, sweep: Sweep, cost_keys, report_keys, families) -> dict:
    rec = st.record or {}
    row = {k: v for k, v in st.point.values.items()}
    for k in cost_keys:
        row[k] = rec.get(k)
    for k in report_keys:
        row[k] = rec.get(k) if isinstance(rec.get(k), (int, float)) else None
    row["KE0"] = rec.get("initial_kinetic_energy")
    row["status"] = status_text(st.record)
    row["iter"] = rec.get("iterations")
    row["wall_s"] = rec.get("wall_time_s")
    info = rec.get("sweep", {})
    starts = info.get("starts", [])
    row["total_s"] = sum(num(s.get("wall_time_s"), 0.0) for s in starts) if starts else None
    viol = rec.get("violations", {}) or {}
    for fam in families:
        row[f"viol:{fam}"] = _Violation(viol.get(fam) or {})
    row["starts"] = len(starts) if starts else None
    best = info.get("best_start")
    if best is not None:
        kind = next((s.get("kind") for s in starts if s.get("start") == best), "")
        row["best"] = f"{best} ({kind})" if kind else str(best)
    else:
        row["best"] = None
    opt = info.get("optima")
    row["optima"] = len(opt) if opt is not None else None
    row["at_best"] = f"{opt[0]['count']}/{len(starts)}" if opt else None
    return row


def _optima_section(states, sweep: Sweep) -> list[str]:
    from ocframe.analysis.optima import describe

    items = []
    for st in states:
        info = (st.record or {}).get("sweep", {})
        if info.get("optima") is not None and len(info.get("starts", [])) > 1:
            items.append(f"- `{st.point.name}`: {describe(info['optima'], len(info['starts']))}")
    if not items:
        return []
    tol = sweep.optima
    return ["", "## Local optima", "",
            f"Starts reached the same optimum when their J agree to {tol.J_rtol:g} relative and their motions "
            f"to {tol.q_tol_deg:g} deg (the largest per-joint RMS difference over t/T; see ocframe.analysis.optima), "
            "best first:", ""] + items


def write_table(out: Path, sweep: Sweep, states, report_keys=()):
    """DIR/table.md and DIR/table.csv: one row per point, in grid order."""
    recs = [st.record or {} for st in states]
    cost_keys = ["J"]
    for r in recs:
        cost_keys += [k for k in r if k.startswith("J_") and k not in cost_keys]
    families = []
    for r in recs:
        families += [f for f in (r.get("violations") or {}) if f not in families]
    rows = [_row(st, sweep, cost_keys, list(report_keys), families) for st in states]
    header = list(rows[0]) if rows else []
    with open(out / "table.csv.tmp", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(header)
        for r in rows:
            w.writerow([r[h].csv() if isinstance(r[h], _Violation) else
                        fmt(r[h], 8) if not isinstance(r[h], str) else r[h] for h in header])
    os.replace(out / "table.csv.tmp", out / "table.csv")
    short = [h.replace("viol:", "viol ") for h in header]
    lines = [f"# {sweep.name}", "",
             f"Problem `{sweep.problem.name}`"
             + (f", continuation along `{sweep.continuation}`" if sweep.continuation else "")
             + f", {sweep.starts} cold start(s) per point"
             + (f", fixed {', '.join(f'{k} = {v!r}' for k, v in sweep.fixed.items())}" if sweep.fixed else "")
             + ". `optima`: the distinct local optima the converged starts reached, `at_best`: the starts "
               "that reached the best one (see Local optima below). `viol` columns: the largest violation of each path-constraint family on 50 "
               "points per subinterval, the constraint's value in its unit and when (\"held\": within "
               "1e-6 relative; table.csv gives the relative figures); `wall_s`: the best start's Ipopt "
               "time, `total_s`: all starts.",
             "",
             "| " + " | ".join(short) + " |",
             "|" + "|".join("---" for h in header) + "|"]
    for r in rows:
        lines.append("| " + " | ".join(fmt(r[h]) for h in header) + " |")
    lines += _optima_section(states, sweep)
    (out / "table.md.tmp").write_text("\n".join(lines) + "\n")
    os.replace(out / "table.md.tmp", out / "table.md")
