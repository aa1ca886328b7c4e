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

The file is read by :mod:`ocframe.sweep.spec`, the tables written by :mod:`ocframe.sweep.tables`.

Scheduling: every start is a task (ocframe.sweep.executors) for a pool of local processes (``spawn``;
one per core by default) or a Dask cluster; the task carries its problem files and returns the
solution's, and only this process writes DIR. Cold starts are independent; a continuation start waits for the previous point of its
chain (same values of the other parameters) to finish all its starts. A point or a start whose
solution.json exists is not solved again, so an interrupted sweep resumes where it stopped.
"""
from __future__ import annotations

import heapq
import itertools
import json
import os
import shutil
import sys
from pathlib import Path

from ocframe.analysis.optima import Tolerances, group
from ocframe.core.errors import OcframeError
from ocframe.problem.files import load_problem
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
from ocframe.sweep.spec import Point, Sweep, load_sweep, positive, sweep_points
from ocframe.sweep.starts import best_start
from ocframe.sweep.tables import IPOPT_STATUS, fmt, point_line, status_text, write_table

__all__ = ["load_sweep", "run_sweep", "sweep_points"]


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
    best = best_start(starts)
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
    _check_options(tries, time_limit, connect_timeout, workers)
    limit = time_limit if time_limit is not None else sweep.time_limit
    out = Path(out_dir) if out_dir is not None else Path("results") / sweep.name
    out.mkdir(parents=True, exist_ok=True)
    points, chains = sweep_points(sweep, out)
    report_keys, model_paths = _load_problems(sweep, points)
    run = _Run(sweep, out, points, chains, limit, report_keys, model_paths)
    run.resume()
    run.queue_starts()
    run.show(stream, live)
    executor = run.open_executor(scheduler, workers, tries, connect_timeout)
    run.solve(executor, stream)
    run.write_tables()
    ok = sum(1 for st in run.states if st.record and st.record.get("status_code") == 0)
    print(f"sweep {sweep.name}: {ok}/{len(run.states)} points optimal, {run.counts.elapsed():.1f} s; "
          f"{out / 'table.md'}", file=stream, flush=True)
    return 0 if ok == len(run.states) else 1


def _check_options(tries, time_limit, connect_timeout, workers) -> None:
    for name, value, ok in (("--tries", tries, isinstance(tries, int) and tries >= 1),
                            ("--time-limit", time_limit, time_limit is None or positive(time_limit)),
                            ("--connect-timeout", connect_timeout, positive(connect_timeout)),
                            ("--workers", workers, workers is None or (isinstance(workers, int) and workers >= 1))):
        if not ok:
            raise OcframeError(f"{name} {value!r}: expected a number > 0" + (" (an integer)" if name in
                               ("--tries", "--workers") else ""))


def _load_problems(sweep: Sweep, points: list[Point]) -> tuple[list, dict]:
    """Every point's problem loaded once, so that bad parameter names and values fail here, before
    any process starts: (the report keys of all points, each point's model path or paths)."""
    report_keys, model_paths = [], {}
    for p in points:
        prob = load_problem(sweep.problem, p.overrides)
        report_keys += [k for k in prob.report if k not in report_keys]
        model_paths[p.index] = ([str(ph.problem.model_path) for ph in prob.phases] if hasattr(prob, "phases")
                                else str(prob.model_path))
    return report_keys, model_paths


class _Run:
    """One run of a sweep in this process: the points' states, the queue of starts, the progress
    counts and display. Only this process writes DIR."""

    def __init__(self, sweep: Sweep, out: Path, points, chains, limit, report_keys, model_paths):
        self.sweep, self.out, self.points, self.chains, self.limit = sweep, out, points, chains, limit
        self.report_keys, self.model_paths = report_keys, model_paths
        self.bundles: dict = {}
        self.count = count = sweep.starts
        self.states = [_State(p, count) for p in points]
        self.counts = Counts(len(points), count * len(points) + sum(p.pred is not None for p in points))
        self.display = None
        self.lines: list[str] = []  # before the display exists
        self.queue: list = []
        self.seq = itertools.count()

    def say(self, text):
        (self.display.say if self.display is not None else self.lines.append)(text)

    @staticmethod
    def start_dir(p, k):
        return p.dir / f"start-{k}"

    def add_start(self, st, k, kind, guess_from=None):
        """Queue start k of a point, or take its summary from disk when it is already solved."""
        sweep, counts = self.sweep, self.counts
        p = st.point
        d = self.start_dir(p, k)
        if (d / "solution.json").exists():
            st.summaries[k] = _summary_from_json(json.loads((d / "solution.json").read_text()), k, d)
            st.pending.discard(k)
            counts.starts_done += 1
            counts.resumed += 1
            counts.failed += not st.summaries[k]["success"]
            return
        if p.index not in self.bundles:  # the problem travels with the task: no shared file system
            self.bundles[p.index] = problem_bundle(sweep.problem, p.overrides)
        task = {"bundle": self.bundles[p.index], "overrides": p.overrides, "start": k, "kind": kind,
                "sd_deg": sweep.sd_deg, "from": str(guess_from) if guess_from else None,
                "from_files": {f: (Path(guess_from) / f).read_bytes() for f in SOLUTION_FILES} if guess_from else None,
                "point": p.index, "time_limit": self.limit}
        # continuation starts first (the chain is the critical path), then along the chains
        prio = (0 if kind == "continuation" else 1, p.pos, p.chain, k)
        heapq.heappush(self.queue, (prio, next(self.seq), task))

    def resolve_successor(self, st):
        """Once a point is done, the next point of its chain gets its continuation start (or none)."""
        if st.point.succ is None:
            return
        nxt = self.states[st.point.succ]
        if nxt.done:
            return
        nxt.cont_resolved = True
        if st.point.dir.joinpath("solution.json").exists():
            nxt.pending.add(self.count)
            self.add_start(nxt, self.count, "continuation", st.point.dir)
        else:
            self.counts.starts -= 1  # no previous solution: no continuation start
        self.maybe_finish(nxt)

    def maybe_finish(self, st):
        if st.done or st.pending or not st.cont_resolved:
            return
        counts, display = self.counts, self.display
        st.record = _finish_point(st, self.sweep.optima)
        st.done = True
        counts.points_done += 1
        self.say(f"[{counts.points_done}/{len(self.states)}] {point_line(st)}"
                 + ("" if display is not None and display.live else f" | {counts.text()}"))
        self.write_tables()
        self.resolve_successor(st)

    def write_tables(self):
        write_table(self.out, self.sweep, self.states, self.report_keys)

    def resume(self):
        """Finished points are skipped (their solution still seeds the continuation); the run is
        announced."""
        sweep, counts, count, states = self.sweep, self.counts, self.count, self.states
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
        limit = self.limit
        self.say(f"sweep {sweep.name}: {len(self.points)} points in {len(self.chains)} chain(s), {count} start(s) "
                 "per point"
                 + (f", continuation along {sweep.continuation}" if sweep.continuation else "")
                 + (f", time limit {limit:g} s per start" if limit is not None else "")
                 + f" -> {self.out}/" + (f"; {n_skipped} already solved (skipped)" if n_skipped else ""))
        for st in states:
            if st.skipped:
                self.say(f"  {st.point.name}: skipped (already solved: {status_text(st.record)}, "
                         f"J = {fmt(st.record.get('J'))})")

    def queue_starts(self):
        """The cold starts of every unfinished point (those already on disk are kept)."""
        for st in self.states:
            if not st.done:
                for k in range(self.count):
                    self.add_start(st, k, "own" if k == 0 else "perturbed")
        found = sum(len(st.summaries) for st in self.states if not st.done)
        if found:
            self.say(f"  {found} start(s) of unfinished points already solved (kept, not solved again)")

    def show(self, stream, live):
        """The progress display, then every point that can finish already does (along the chains)."""
        self.display = Display(stream, self.counts, live)
        for line in self.lines:
            self.display.say(line)
        for chain in self.chains:
            for i in chain:
                st = self.states[i]
                if st.done:
                    self.resolve_successor(st)
                else:
                    self.maybe_finish(st)

    def open_executor(self, scheduler, workers, tries, connect_timeout):
        """The process pool or Dask cluster, when there is anything to solve (else None)."""
        if not self.queue:
            return None
        try:
            executor = (process_pool(max(1, min(workers or os.cpu_count() or 1, len(self.queue))))
                        if scheduler is None else dask_executor(scheduler, workers, tries, connect_timeout))
        except BaseException:
            self.display.close()
            raise
        self.say(f"running on a {executor.kind}")
        for note in executor.notes:
            self.say(f"  {note}")
        return executor

    def solve(self, executor, stream):
        """Submit the queued starts as capacity allows and take their results until none is left.
        Ctrl-C or a lost cluster stops the running solves; what is finished stays, resumable."""
        queue, counts, display = self.queue, self.counts, self.display
        running = {}
        try:
            while queue or running:
                while queue and len(running) < executor.capacity():
                    _, _, task = heapq.heappop(queue)
                    label = f"{self.points[task['point']].name}-start-{task['start']}"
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
                    self.record_start(task, s, running)
                    display.update()
        except KeyboardInterrupt:
            display.close()
            print("interrupted: stopping the running solves; finished starts are kept and the same command "
                  "resumes from them", file=stream, flush=True)
            if executor is not None:
                executor.close(True)
            self.write_tables()
            raise
        except OcframeError:
            display.close()
            executor.close(True)
            self.write_tables()
            raise
        finally:
            display.close()
        if executor is not None:
            executor.close(False)

    def record_start(self, task, s, running):
        """A start's summary ``s`` from a worker: its files written, its point finished if it was the last."""
        counts = self.counts
        st = self.states[task["point"]]
        files = s.pop("files", None)
        if files:  # only the client writes DIR
            d = self.start_dir(st.point, task["start"])
            write_start(d, files, self.model_paths[st.point.index])
            s["dir"] = str(d)
        st.summaries[task["start"]] = s
        st.pending.discard(task["start"])
        counts.starts_done += 1
        counts.failed += not s["success"]
        counts.running = len(running)
        self.say(f"    {st.point.name} start-{s['start']} ({s['kind']}): "
                 + (f"error {s['error']}" if s["error"] else
                    f"{IPOPT_STATUS.get(s['status'], s['status'])}, J = {fmt(s['J'])}, "
                    f"{s['iterations']} it, {fmt(s['wall_time_s'], 3)} s"))
        self.maybe_finish(st)
