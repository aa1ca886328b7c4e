"""``ocframe sweep SWEEP.toml --out DIR``: solve a grid of parameter values, in parallel, resumable.

A sweep file (see docs/sweeps.md)::

    problem = "free.toml"            # relative to the sweep file
    name = "table2"                  # default output directory: results/<name>
    [grid]                           # [parameters] of the problem, each with its list of values
    N = [5, 10, 20]
    alpha = [1.0, 0.05, 0.01, 0.0]
    [continuation]                   # optional
    parameter = "alpha"              # along it, in the listed order, each point also starts from
                                     # the previous point's best solution
    [starts]
    count = 2                        # cold starts per point: 0 = the problem's guess, k >= 1 = its
    sd_deg = 10.0                    # initial posture perturbed by N(0, sd_deg^2), seed k
    time_limit = 600                 # optional: seconds per start, then it is stopped (failed)
    [optima]                         # optional: when two starts reached the same local optimum
    J_rtol = 1e-4                    # (ocframe.analysis.optima)
    q_tol_deg = 1.0
    [set]                            # fixed overrides for every point
    mode = "dense"

Layout of DIR: one directory per point, ``N=20_alpha=0.01/``, holding ``start-<k>/`` per start
(solution.json + trajectory.csv, ``extra["guess"]`` says which guess) and a copy of the best start
(success first, then the lowest J) as its own solution.json + trajectory.csv, so
``Solution.load(DIR/point)`` works; ``table.md`` and ``table.csv`` summarize every point, with
the number of distinct local optima the starts reached.

Scheduling: every start is a task (ocframe.sweep.executors) for a pool of local processes (``spawn``;
one per core by default) or a Dask cluster; the task carries its problem files and returns the
solution's, and only this process writes DIR. Cold starts are independent; a continuation start waits for the previous point of its
chain (same values of the other parameters) to finish all its starts. A point or a start whose
solution.json exists is not solved again, so an interrupted sweep resumes where it stopped.
"""
from __future__ import annotations

import csv
import heapq
import itertools
import json
import math
import os
import shutil
import sys
from dataclasses import dataclass, field
from pathlib import Path

from ocframe.analysis.optima import Tolerances
from ocframe.core.errors import OcframeError
from ocframe.problem.files import load_problem
from ocframe.problem.problem import read_toml
from ocframe.results.solution import Solution
from ocframe.sweep.executors import (
    SOLUTION_FILES,
    dask_executor,
    failed_summary,
    problem_bundle,
    process_pool,
    write_start,
)
from ocframe.sweep.progress import Counts, Display

_KEYS = {"problem", "name", "description", "grid", "continuation", "starts", "set", "optima"}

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


# ---------------------------------------------------------------------------------- the sweep file
@dataclass
class Sweep:
    path: Path
    problem: Path
    name: str
    grid: dict                       # parameter -> list of values, in file order
    continuation: str | None = None
    starts: int = 1
    sd_deg: float = 10.0
    fixed: dict = field(default_factory=dict)
    time_limit: float | None = None  # seconds per start; None: no limit
    optima: Tolerances = field(default_factory=Tolerances)


def load_sweep(path) -> Sweep:
    path = Path(path)
    where = path.name
    data = read_toml(path, "sweep")
    unknown = sorted(set(data) - _KEYS)
    if unknown:
        raise OcframeError(f"{where}: unknown key {unknown[0]!r}; the keys are {', '.join(sorted(_KEYS))}")
    if not isinstance(data.get("problem"), str):
        raise OcframeError(f"{where}: missing 'problem' (the problem file, relative to the sweep file)")
    problem = (path.parent / data["problem"]).resolve()
    if not problem.exists():
        raise OcframeError(f"{where}: problem: file {problem} does not exist")
    grid = data.get("grid")
    if not isinstance(grid, dict) or not grid:
        raise OcframeError(f"{where}: [grid]: expected at least one parameter with a list of values, "
                           "e.g. alpha = [1.0, 0.01]")
    for k, v in grid.items():
        if not isinstance(v, list) or not v:
            raise OcframeError(f"{where}: [grid] {k}: expected a non-empty list of values, given {v!r}")
        if len(set(map(repr, v))) != len(v):
            raise OcframeError(f"{where}: [grid] {k}: a value is listed twice")
    cont = data.get("continuation", {})
    unknown = sorted(set(cont) - {"parameter"}) if isinstance(cont, dict) else ["(not a table)"]
    if unknown:
        raise OcframeError(f"{where}: [continuation]: unknown key {unknown[0]!r}; the key is parameter")
    cparam = cont.get("parameter")
    if cparam is not None and cparam not in grid:
        raise OcframeError(f"{where}: [continuation] parameter = {cparam!r}: not a [grid] parameter "
                           f"({', '.join(grid)})")
    st = data.get("starts", {})
    unknown = sorted(set(st) - {"count", "sd_deg", "time_limit"}) if isinstance(st, dict) else ["(not a table)"]
    if unknown:
        raise OcframeError(f"{where}: [starts]: unknown key {unknown[0]!r}; the keys are count, sd_deg, time_limit")
    count = st.get("count", 1)
    if not isinstance(count, int) or isinstance(count, bool) or count < 1:
        raise OcframeError(f"{where}: [starts] count: expected an integer >= 1, given {count!r}")
    sd = st.get("sd_deg", 10.0)
    if not isinstance(sd, (int, float)) or isinstance(sd, bool) or sd < 0:
        raise OcframeError(f"{where}: [starts] sd_deg: expected a number >= 0, given {sd!r}")
    limit = st.get("time_limit")
    if limit is not None and not _positive(limit):
        raise OcframeError(f"{where}: [starts] time_limit: expected seconds > 0 per start, given {limit!r}")
    opt = data.get("optima", {})
    unknown = sorted(set(opt) - {"J_rtol", "q_tol_deg"}) if isinstance(opt, dict) else ["(not a table)"]
    if unknown:
        raise OcframeError(f"{where}: [optima]: unknown key {unknown[0]!r}; the keys are J_rtol, q_tol_deg")
    for key in ("J_rtol", "q_tol_deg"):
        if key in opt and not _positive(opt[key]):
            raise OcframeError(f"{where}: [optima] {key}: expected a number > 0, given {opt[key]!r}")
    tol = Tolerances(**{k: float(v) for k, v in opt.items()})
    fixed = data.get("set", {})
    if not isinstance(fixed, dict):
        raise OcframeError(f"{where}: [set]: expected a table of parameter values")
    both = sorted(set(fixed) & set(grid))
    if both:
        raise OcframeError(f"{where}: {both[0]!r} is in both [grid] and [set]; keep one")
    name = data.get("name", path.stem)
    return Sweep(path, problem, str(name), dict(grid), cparam, count, float(sd), dict(fixed),
                 float(limit) if limit is not None else None, tol)


def _positive(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and v > 0


def _value_text(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v)
    return str(v).replace("/", "-").replace(os.sep, "-")


@dataclass
class Point:
    index: int
    name: str
    values: dict          # grid values
    overrides: dict       # grid values + [set]
    chain: int
    pos: int              # position along the continuation parameter (0 without continuation)
    dir: Path
    pred: int | None = None  # the previous point of the chain (its best solution = continuation guess)
    succ: int | None = None


def sweep_points(sweep: Sweep, out: Path) -> tuple[list[Point], list[list[int]]]:
    """Every grid point (product in file order), and the chains along the continuation parameter."""
    keys = list(sweep.grid)
    points = []
    for combo in itertools.product(*(sweep.grid[k] for k in keys)):
        values = dict(zip(keys, combo))
        name = "_".join(f"{k}={_value_text(v)}" for k, v in values.items())
        points.append(Point(len(points), name, values, {**sweep.fixed, **values}, 0, 0, out / name))
    chains: dict = {}
    others = [k for k in keys if k != sweep.continuation]
    for p in points:
        key = tuple(repr(p.values[k]) for k in others) if sweep.continuation else (p.index,)
        chains.setdefault(key, []).append(p.index)
    chain_list = []
    for c, members in enumerate(chains.values()):
        if sweep.continuation:
            order = [repr(v) for v in sweep.grid[sweep.continuation]]
            members.sort(key=lambda i: order.index(repr(points[i].values[sweep.continuation])))
        for pos, i in enumerate(members):
            points[i].chain, points[i].pos = c, pos
            if pos:
                points[i].pred = members[pos - 1]
                points[members[pos - 1]].succ = i
        chain_list.append(members)
    return points, chain_list


def _summary_from_json(d: dict, k: int, directory) -> dict:
    return {"start": k, "kind": d.get("sweep_start_kind", _kind_from_guess(d.get("guess", ""))),
            "guess": d.get("guess", ""), "success": bool(d.get("success")),
            "status": d.get("status_code"), "status_msg": d.get("status", ""),
            "J": d.get("J", d.get("objective")), "iterations": d.get("iterations"),
            "wall_time_s": d.get("wall_time_s"), "dir": str(directory), "error": None}


def _kind_from_guess(text: str) -> str:
    return ("continuation" if text.startswith("continuation") else
            "perturbed" if text.startswith("perturbed") else "own")


# ---------------------------------------------------------------------------------- the parent
class _State:
    def __init__(self, point: Point, count: int):
        self.point = point
        self.summaries: dict[int, dict] = {}
        self.pending = set(range(count))   # starts without a summary yet
        self.cont_resolved = point.pred is None
        self.done = False
        self.skipped = False
        self.record: dict | None = None    # the point's solution.json (or an error record)


def _finish_point(st: _State, tol: Tolerances):
    """Pick the best start, copy it as the point's own solution, return the point record; the
    record's sweep.optima groups the starts into distinct local optima (ocframe.analysis.optima)."""
    from ocframe.analysis.optima import group

    p = st.point
    starts = [st.summaries[k] for k in sorted(st.summaries)]
    saved = [s for s in starts if s["dir"]]
    info = {"point": p.name, "grid": p.values, "starts": starts}
    if saved:
        info["optima"] = group(starts, Solution.load, tol)
    if not saved:
        errors = "; ".join(sorted({s["error"] or "?" for s in starts}))
        p.dir.mkdir(parents=True, exist_ok=True)
        rec = {"error": errors, "sweep": info, "success": False}
        (p.dir / "errors.json").write_text(json.dumps(rec, indent=1))
        return rec
    # success first, then the lowest J; J equal to 1e-9 (relative) is a tie, won by the lower start
    pool = [s for s in saved if s["success"]] or saved
    j_min = min(_num(s["J"], math.inf) for s in pool)
    tol = 1e-9 * max(1.0, abs(j_min)) if math.isfinite(j_min) else 0.0
    best = min((s for s in pool if _num(s["J"], math.inf) <= j_min + tol or not math.isfinite(j_min)),
               key=lambda s: s["start"])
    info["best_start"] = best["start"]
    src = Path(best["dir"])
    d = json.loads((src / "solution.json").read_text())
    d["sweep"] = info
    shutil.copyfile(src / "trajectory.csv", p.dir / "trajectory.csv")
    tmp = p.dir / "solution.json.tmp"
    tmp.write_text(json.dumps(d, indent=1))
    os.replace(tmp, p.dir / "solution.json")  # last: its existence marks the point as solved
    (p.dir / "errors.json").unlink(missing_ok=True)
    return d


def _num(v, default=math.nan):
    return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else default


def run_sweep(sweep_path, out_dir=None, workers=None, stream=None, *, scheduler=None, tries=3,
              time_limit=None, connect_timeout=10.0, live=None) -> int:
    """Run a sweep file; 0 when every point is Ipopt-optimal (status 0), else 1.

    ``scheduler``: None for a local process pool of ``workers``, "local" for a Dask LocalCluster
    of ``workers`` processes, or the address of a running Dask scheduler. ``tries`` bounds the
    workers that may die under one start (LocalCluster; a running scheduler has its own setting).
    ``time_limit`` (s per start) overrides the sweep file's. ``live``: draw the progress bar
    (default: when ``stream`` is a terminal)."""
    stream = stream or sys.stdout
    sweep = load_sweep(sweep_path)
    for name, value, ok in (("--tries", tries, isinstance(tries, int) and tries >= 1),
                            ("--time-limit", time_limit, time_limit is None or _positive(time_limit)),
                            ("--connect-timeout", connect_timeout, _positive(connect_timeout)),
                            ("--workers", workers, workers is None or (isinstance(workers, int) and workers >= 1))):
        if not ok:
            raise OcframeError(f"{name} {value!r}: expected a number > 0" + (" (an integer)" if name in
                               ("--tries", "--workers") else ""))
    limit = time_limit if time_limit is not None else sweep.time_limit
    out = Path(out_dir) if out_dir is not None else Path("results") / sweep.name
    out.mkdir(parents=True, exist_ok=True)
    points, chains = sweep_points(sweep, out)
    report_keys, bundles, model_paths = [], {}, {}
    for p in points:  # bad parameter names and values fail here, before any process starts
        prob = load_problem(sweep.problem, p.overrides)
        report_keys += [k for k in prob.report if k not in report_keys]
        model_paths[p.index] = ([str(ph.problem.model_path) for ph in prob.phases] if hasattr(prob, "phases")
                                else str(prob.model_path))
    count = sweep.starts

    states = [_State(p, count) for p in points]
    counts = Counts(len(points), count * len(points) + sum(p.pred is not None for p in points))
    display = None
    lines: list[str] = []  # before the display exists

    def say(text):
        (display.say if display is not None else lines.append)(text)

    queue: list = []
    seq = itertools.count()

    def start_dir(p, k):
        return p.dir / f"start-{k}"

    def add_start(st, k, kind, guess_from=None):
        p = st.point
        d = start_dir(p, k)
        if (d / "solution.json").exists():
            st.summaries[k] = _summary_from_json(json.loads((d / "solution.json").read_text()), k, d)
            st.pending.discard(k)
            counts.starts_done += 1
            counts.resumed += 1
            counts.failed += not st.summaries[k]["success"]
            return
        if p.index not in bundles:  # the problem travels with the task: no shared file system
            bundles[p.index] = problem_bundle(sweep.problem, p.overrides)
        task = {"bundle": bundles[p.index], "overrides": p.overrides, "start": k, "kind": kind,
                "sd_deg": sweep.sd_deg, "from": str(guess_from) if guess_from else None,
                "from_files": {f: (Path(guess_from) / f).read_bytes() for f in SOLUTION_FILES} if guess_from else None,
                "point": p.index, "time_limit": limit}
        # continuation starts first (the chain is the critical path), then along the chains
        prio = (0 if kind == "continuation" else 1, p.pos, p.chain, k)
        heapq.heappush(queue, (prio, next(seq), task))

    def resolve_successor(st):
        if st.point.succ is None:
            return
        nxt = states[st.point.succ]
        if nxt.done:
            return
        nxt.cont_resolved = True
        if st.point.dir.joinpath("solution.json").exists():
            nxt.pending.add(count)
            add_start(nxt, count, "continuation", st.point.dir)
        else:
            counts.starts -= 1  # no previous solution: no continuation start
        maybe_finish(nxt)

    def maybe_finish(st):
        if st.done or st.pending or not st.cont_resolved:
            return
        st.record = _finish_point(st, sweep.optima)
        st.done = True
        counts.points_done += 1
        say(f"[{counts.points_done}/{len(states)}] {_point_line(st)}"
            + ("" if display is not None and display.live else f" | {counts.text()}"))
        write_tables()
        resolve_successor(st)

    def write_tables():
        write_table(out, sweep, states, report_keys)

    # resume: finished points are skipped (their solution still seeds the continuation)
    for st in states:
        sol = st.point.dir / "solution.json"
        if sol.exists():
            st.record = json.loads(sol.read_text())
            st.done = st.skipped = True
            st.pending.clear()
            n = count + (st.point.pred is not None)
            counts.points_done += 1
            counts.starts_done += n
            counts.resumed += n
    n_skipped = sum(st.skipped for st in states)
    say(f"sweep {sweep.name}: {len(points)} points in {len(chains)} chain(s), {count} start(s) per point"
        + (f", continuation along {sweep.continuation}" if sweep.continuation else "")
        + (f", time limit {limit:g} s per start" if limit is not None else "")
        + f" -> {out}/" + (f"; {n_skipped} already solved (skipped)" if n_skipped else ""))
    for st in states:
        if st.skipped:
            say(f"  {st.point.name}: skipped (already solved: {_status_text(st.record)}, "
                f"J = {_fmt(st.record.get('J'))})")
    for st in states:
        if not st.done:
            for k in range(count):
                add_start(st, k, "own" if k == 0 else "perturbed")
    found = sum(len(st.summaries) for st in states if not st.done)
    if found:
        say(f"  {found} start(s) of unfinished points already solved (kept, not solved again)")

    display = Display(stream, counts, live)
    for line in lines:
        display.say(line)
    for chain in chains:
        for i in chain:
            st = states[i]
            if st.done:
                resolve_successor(st)
            else:
                maybe_finish(st)
    executor = None
    if queue:
        try:
            executor = (process_pool(max(1, min(workers or os.cpu_count() or 1, len(queue))))
                        if scheduler is None else dask_executor(scheduler, workers, tries, connect_timeout))
        except BaseException:
            display.close()
            raise
        say(f"running on a {executor.kind}")
        for note in executor.notes:
            say(f"  {note}")

    running = {}
    try:
        while queue or running:
            while queue and len(running) < executor.capacity():
                _, _, task = heapq.heappop(queue)
                label = f"{points[task['point']].name}-start-{task['start']}"
                running[executor.submit(task, label)] = task
            counts.running = len(running)
            display.update()
            for fut in executor.wait(running, 1.0):
                task = running.pop(fut)
                try:
                    s = executor.result(fut)
                except OcframeError:  # the cluster itself is gone: stop, resumable
                    raise
                except Exception as exc:  # noqa: BLE001 -- e.g. its workers died too often
                    s = failed_summary(task, exc)
                if s.get("interrupted"):
                    raise KeyboardInterrupt
                st = states[task["point"]]
                files = s.pop("files", None)
                if files:  # only the client writes DIR
                    d = start_dir(st.point, task["start"])
                    write_start(d, files, model_paths[st.point.index])
                    s["dir"] = str(d)
                st.summaries[task["start"]] = s
                st.pending.discard(task["start"])
                counts.starts_done += 1
                counts.failed += not s["success"]
                counts.running = len(running)
                say(f"    {st.point.name} start-{s['start']} ({s['kind']}): "
                    + (f"error {s['error']}" if s["error"] else
                       f"{IPOPT_STATUS.get(s['status'], s['status'])}, J = {_fmt(s['J'])}, "
                       f"{s['iterations']} it, {_fmt(s['wall_time_s'], 3)} s"))
                maybe_finish(st)
                display.update()
    except KeyboardInterrupt:
        display.close()
        print("interrupted: stopping the running solves; finished starts are kept and the same command "
              "resumes from them", file=stream, flush=True)
        if executor is not None:
            executor.close(True)
        write_tables()
        raise
    except OcframeError:
        display.close()
        executor.close(True)
        write_tables()
        raise
    finally:
        display.close()
    if executor is not None:
        executor.close(False)
    write_tables()
    ok = sum(1 for st in states if st.record and st.record.get("status_code") == 0)
    print(f"sweep {sweep.name}: {ok}/{len(states)} points optimal, {counts.elapsed():.1f} s; "
          f"{out / 'table.md'}", file=stream, flush=True)
    return 0 if ok == len(states) else 1


# ---------------------------------------------------------------------------------- tables
class _Violation(dict):
    """A family's largest violation: the relative figure in table.csv, the value in its unit and
    where in table.md ("-215 N @ 0.32 s"; "held" when within 1e-6 relative)."""

    def csv(self):
        return _fmt(self.get("relative"), 8)

    def md(self):
        rel = self.get("relative")
        if rel is None:
            return ""
        if rel <= 1e-6 or "value" not in self:
            return "held" if rel <= 1e-6 else _fmt(rel)
        unit = f" {self['unit']}" if self.get("unit") else ""
        return f"{self['value']:.3g}{unit} @ {self['t']:.3g} s"


def _fmt(v, digits=4) -> str:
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


def _status_text(rec) -> str:
    if rec is None:
        return "not solved"
    if "error" in rec and "status_code" not in rec:
        return f"error: {rec['error']}"
    code = rec.get("status_code")
    return IPOPT_STATUS.get(code, f"{code} {rec.get('status', '')}")


def _point_line(st: _State) -> str:
    rec = st.record or {}
    info = rec.get("sweep", {})
    starts = info.get("starts", [])
    total = sum(_num(s.get("wall_time_s"), 0.0) for s in starts)
    best = info.get("best_start")
    opt = info.get("optima")
    return (f"{st.point.name}: {_status_text(rec)}, J = {_fmt(rec.get('J'))}, "
            f"best start {best} of {len(starts)}, {_fmt(total, 3)} s"
            + (f", {len(opt)} distinct optim{'a' if len(opt) > 1 else 'um'} (the best reached by "
               f"{opt[0]['count']} of {len(starts)})" if opt and len(starts) > 1 else ""))


def _row(st: _State, sweep: Sweep, cost_keys, report_keys, families) -> dict:
    rec = st.record or {}
    row = {k: v for k, v in st.point.values.items()}
    for k in cost_keys:
        row[k] = rec.get(k)
    for k in report_keys:
        row[k] = rec.get(k) if isinstance(rec.get(k), (int, float)) else None
    row["KE0"] = rec.get("initial_kinetic_energy")
    row["status"] = _status_text(st.record)
    row["iter"] = rec.get("iterations")
    row["wall_s"] = rec.get("wall_time_s")
    info = rec.get("sweep", {})
    starts = info.get("starts", [])
    row["total_s"] = sum(_num(s.get("wall_time_s"), 0.0) for s in starts) if starts else None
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
                        _fmt(r[h], 8) if not isinstance(r[h], str) else r[h] for h in header])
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
        lines.append("| " + " | ".join(_fmt(r[h]) for h in header) + " |")
    lines += _optima_section(states, sweep)
    (out / "table.md.tmp").write_text("\n".join(lines) + "\n")
    os.replace(out / "table.md.tmp", out / "table.md")
