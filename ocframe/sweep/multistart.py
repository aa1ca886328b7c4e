"""Parallel starts of one solve: ``ocframe solve --starts K``, or ``[starts] count = K`` in the file.

Start 0 is the problem file's own guess, start k >= 1 the same guess with its initial posture
perturbed per joint by N(0, sd_deg^2) degrees, numpy seed k (:func:`ocframe.sweep.starts.perturbed_guess`,
the cold starts of a sweep point). The K starts are tasks for the sweeps' executors
(:mod:`ocframe.sweep.executors`): a process pool of one process per core (at most K), or a Dask
cluster with ``scheduler``. The best start is kept (success first, then the lowest J; J equal to
1e-9 relative is a tie, won by the lower start: the sweeps' rule), and its Solution comes back
with ``extra["starts"]``: the starts' count, the best start, the distinct local optima they reached
(:func:`ocframe.analysis.optima.group`, each with its J and the starts that reached it, best
first) and one summary per start. :func:`summary_line` says it in one line.

K = 1 is not this module's: ``ocframe solve`` then solves in its own process, as it always did.
"""
from __future__ import annotations

import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

from ocframe.analysis.optima import Tolerances, group
from ocframe.core.errors import OcframeError
from ocframe.problem.files import load_problem
from ocframe.results.solution import Solution
from ocframe.sweep.executors import dask_executor, failed_summary, problem_bundle, process_pool, write_start
from ocframe.sweep.starts import best_start
from ocframe.sweep.tables import IPOPT_STATUS, fmt

#: Defaults of [starts] sd_deg, as for a sweep file's [starts].
SD_DEG = 10.0

#: What a start's summary keeps in solution.json (the files are on disk, not in the record).
_RUN_KEYS = ("start", "kind", "guess", "success", "status", "status_msg", "J", "iterations", "wall_time_s",
             "error")


def starts_options(problem, count=None, sd_deg=None, time_limit=None) -> tuple[int, float, float | None]:
    """(count, sd_deg, time_limit): the command line's, else the problem file's [starts], else 1,
    SD_DEG and no limit. A multi-phase problem's [starts] is its first phase's (they share it)."""
    spec = getattr(problem, "starts", None)
    if spec is None and getattr(problem, "phases", None):
        spec = problem.phases[0].problem.starts
    spec = spec or {}
    count = spec.get("count", 1) if count is None else count
    if not isinstance(count, int) or isinstance(count, bool) or count < 1:
        raise OcframeError(f"--starts {count!r}: expected an integer >= 1 (1: one solve, as without --starts)")
    sd = float(spec.get("sd_deg", SD_DEG) if sd_deg is None else sd_deg)
    limit = spec.get("time_limit") if time_limit is None else time_limit
    return count, sd, limit


def _j(v) -> str:
    return f"{v:.6g}"  # as optima.describe: distinct optima may agree to 4 digits


def summary_line(record: dict) -> str:
    """One line on what the starts of ``extra["starts"]`` reached, e.g. '3 starts reached 2 distinct
    optima: J = 0.176312 (2 starts), 0.228013 (1); kept the best (start 0)'."""
    n, optima = record["count"], record.get("optima") or []
    ok = sum(g["count"] for g in optima)
    failed = n - ok
    tail = f"; {failed} did not converge" if failed else ""
    kept = f"start {record['best_start']}" if record.get("best_start") is not None else "none"
    if not optima:
        return f"{n} starts: none converged{'' if record.get('best_start') is None else '; kept the lowest J'} ({kept})"
    reached = f"{n} starts" if not failed else f"{ok} of {n} starts"
    if len(optima) == 1:
        return f"{reached} reached one optimum, J = {_j(optima[0]['J'])}{tail}; kept {kept}"
    parts = [f"J = {_j(optima[0]['J'])} ({optima[0]['count']} start{'s' if optima[0]['count'] > 1 else ''})"]
    parts += [f"{_j(g['J'])} ({g['count']})" for g in optima[1:]]
    return f"{reached} reached {len(optima)} distinct optima: {', '.join(parts)}{tail}; kept the best ({kept})"


def start_line(s: dict) -> str:
    """One start as it finishes: 'start 1 (perturbed): Optimal, J = 0.1763, 164 it, 12.3 s'."""
    return (f"  start {s['start']} ({s['kind']}): "
            + (f"error {s['error']}" if s["error"] else
               f"{IPOPT_STATUS.get(s['status'], s['status'])}, J = {fmt(s['J'])}, "
               f"{s['iterations']} it, {fmt(s['wall_time_s'], 3)} s"))


def solve_starts(problem_path, overrides=None, count=None, sd_deg=None, *, time_limit=None, scheduler=None,
                 workers=None, tries=3, connect_timeout=10.0, tolerances=None, starts_dir=None,
                 stream=None) -> Solution:
    """Solve the problem file ``problem_path`` (with ``overrides``, as --set) from ``count`` starts
    side by side and return the best start's Solution, with ``extra["starts"]`` (see the module).

    ``count``, ``sd_deg``, ``time_limit`` (s per start): None takes the file's [starts]. ``scheduler``:
    None for a local process pool of ``workers`` (default one per core, at most ``count``), "local" for
    a Dask LocalCluster, or the address of a Dask scheduler. ``starts_dir``: where every start's
    solution is kept (``start-<k>/``), default a temporary directory removed on return. A line per
    start goes to ``stream`` (default stderr). Raises OcframeError when no start gave a solution."""
    stream = stream or sys.stderr
    problem_path = Path(problem_path)
    overrides = dict(overrides or {})
    problem = load_problem(problem_path, overrides)
    count, sd, limit = starts_options(problem, count, sd_deg, time_limit)
    tol = tolerances or Tolerances()
    model_path = ([str(ph.problem.model_path) for ph in problem.phases] if getattr(problem, "phases", None)
                  else str(problem.model_path))
    bundle = problem_bundle(problem_path, overrides)
    tasks = [{"bundle": bundle, "overrides": overrides, "start": k, "kind": "own" if k == 0 else "perturbed",
              "sd_deg": sd, "from": None, "from_files": None, "point": 0, "time_limit": limit}
             for k in range(count)]
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="ocframe-starts-") as tmp:
        root = Path(starts_dir) if starts_dir is not None else Path(tmp)
        for old in root.glob("start-*") if starts_dir is not None else ():
            shutil.rmtree(old, ignore_errors=True)  # an earlier solve's, with more starts perhaps
        executor = (process_pool(max(1, min(workers or os.cpu_count() or 1, count))) if scheduler is None
                    else dask_executor(scheduler, workers, tries, connect_timeout))
        print(f"{count} starts (the file's guess, {count - 1} perturbed by sd {sd:g} deg) on a {executor.kind}"
              + (f", time limit {limit:g} s per start" if limit is not None else ""), file=stream, flush=True)
        for note in executor.notes:
            print(f"  {note}", file=stream, flush=True)
        starts = _run(executor, tasks, root, model_path, stream)
        wall = time.perf_counter() - t0
        best = best_start(starts)
        if best is None:
            errors = "; ".join(sorted({s["error"] or "?" for s in starts}))
            raise OcframeError(f"{problem_path.name}: none of the {count} starts gave a solution ({errors})")
        record = {"count": count, "sd_deg": sd, "best_start": best["start"], "wall_time_s": wall,
                  "optima": group(starts, Solution.load, tol),
                  "tolerances": {"J_rtol": tol.J_rtol, "q_tol_deg": tol.q_tol_deg},
                  "runs": [{**{k: s.get(k) for k in _RUN_KEYS},
                            **({"dir": Path(s["dir"]).name} if starts_dir is not None and s.get("dir") else {})}
                           for s in starts]}
        sol = Solution.load(Path(best["dir"]))
        if starts_dir is None:
            sol.directory = None  # the temporary copy is gone
    sol.extra.pop("sweep_start_kind", None)
    sol.extra["starts"] = record
    return sol


def _run(executor, tasks, root: Path, model_path, stream) -> list[dict]:
    """Every task on the executor, as capacity allows; each finished start written to root/start-<k>.
    Ctrl-C stops the running solves (KeyboardInterrupt goes on)."""
    queue, running, starts = list(tasks), {}, {}
    try:
        while queue or running:
            while queue and len(running) < executor.capacity():
                task = queue.pop(0)
                running[executor.submit(task, f"solve-start-{task['start']}")] = task
            for fut in executor.wait(running, 1.0):
                task = running.pop(fut)
                try:
                    s = executor.result(fut)
                except OcframeError:
                    raise
                except Exception as exc:  # noqa: BLE001 -- e.g. its worker died
                    s = failed_summary(task, exc)
                if s.get("interrupted"):
                    raise KeyboardInterrupt
                files = s.pop("files", None)
                if files:
                    d = root / f"start-{task['start']}"
                    write_start(d, files, model_path)
                    s["dir"] = str(d)
                starts[task["start"]] = s
                print(start_line(s), file=stream, flush=True)
    except BaseException:
        executor.close(True)
        raise
    executor.close(False)
    return [starts[k] for k in sorted(starts)]
