"""Where the starts of a sweep run: a local process pool or a Dask cluster, through one interface.

No shared file system is assumed: a task carries its problem as text (the problem file with its
``extends`` merged, the model file, and the solution directories it starts from, as bytes), the
worker writes them into a temporary directory, solves there, and hands back the saved solution's
files as bytes. Only the client writes the sweep's directory, so the process pool and a cluster
of machines produce the same files from the same tasks.
"""
from __future__ import annotations

import json
import logging
import math
import os
import queue
import shutil
import signal
import tempfile
import threading
import time
import uuid
from concurrent import futures as cf
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from ocframe.core.errors import OcframeError

#: The files of a saved solution (Solution.save), the unit a task ships and returns.
SOLUTION_FILES = ("solution.json", "trajectory.csv")


# ---------------------------------------------------------------------------------- problem as text
def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        # JSON's escapes are TOML's, except that TOML also forbids a raw DEL
        return json.dumps(v, ensure_ascii=False).replace("\x7f", "\\u007f")
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{json.dumps(str(k))} = {_toml_value(x)}" for k, x in v.items()) + "}"
    raise OcframeError(f"cannot send the value {v!r} ({type(v).__name__}) of a problem file to a worker")


def to_toml(data: dict) -> str:
    """A problem file's data as TOML text that tomllib reads back equal (one inline value per key:
    a problem file holds only TOML's own types, so no general writer is needed)."""
    return "".join(f"{json.dumps(str(k))} = {_toml_value(v)}\n" for k, v in data.items())


def _solution_files(directory: Path) -> dict:
    return {f: (directory / f).read_bytes() for f in SOLUTION_FILES}


def problem_bundle(problem_path: Path, overrides: dict) -> dict:
    """What a worker needs to load ``problem_path`` with ``overrides``: the problem as one file
    (extends merged, the model and a [guess] ``from`` pointing into the bundle) and those files."""
    from ocframe.problem.files import load_problem, read_merged

    problem_path = Path(problem_path).resolve()
    problem = load_problem(problem_path, overrides)
    data = read_merged(problem_path, (problem_path,))
    data["name"] = problem.name  # the name the client would see (the file's stem by default)
    data["model"] = f"model/{problem.model_path.name}"
    bundle = {"file": problem_path.name, "model": (problem.model_path.name, problem.model_path.read_bytes()),
              "from": None, "model_path": str(problem.model_path)}
    guess = problem.guess or {}
    carried = ("cost", "constraints", "parameterization", "phases")
    src = Path(guess["from"]) if isinstance(guess, dict) and "from" in guess else None
    src = src if src is None or src.is_absolute() else problem_path.parent / src
    if src is not None and src.is_file():  # a CSV of a movement: it travels as a file would
        carried += ("guess",)
    elif src is not None:
        try:
            bundle["from"] = _solution_files(src)
        except FileNotFoundError:
            raise OcframeError(f"{problem_path.name}: [guess] from = {guess['from']!r}: {src} is not a saved "
                               "solution (solution.json and trajectory.csv); fix the path") from None
        data["guess"] = {**guess, "from": "guess-from"}
    bundle["files"] = {}
    for key in carried:
        if key in data:
            data[key] = _carry(data[key], problem_path.parent, bundle["files"])
    bundle["toml"] = to_toml(data)
    return bundle


def _carry(obj, base: Path, files: dict):
    """A plugin option naming a file next to the problem (the tracking criterion's record) travels
    with the task: its bytes go into ``files`` and the option names the bundle's copy."""
    if isinstance(obj, dict):
        return {k: _carry(v, base, files) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_carry(v, base, files) for v in obj]
    if isinstance(obj, str) and not obj.startswith("$") and obj.strip() and (base / obj).is_file():
        name = f"files/{len(files)}-{Path(obj).name}"
        files[name] = (base / obj).read_bytes()
        return name
    return obj


def unpack_bundle(bundle: dict, into: Path) -> Path:
    (into / "model").mkdir(parents=True)
    name, text = bundle["model"]
    (into / "model" / name).write_bytes(text)
    if bundle["from"]:
        _write_files(into / "guess-from", bundle["from"])
    for name, data in (bundle.get("files") or {}).items():
        (into / name).parent.mkdir(parents=True, exist_ok=True)
        (into / name).write_bytes(data)
    path = into / bundle["file"]
    path.write_text(bundle["toml"])
    return path


def _write_files(directory: Path, files: dict):
    directory.mkdir(parents=True, exist_ok=True)
    for name, data in files.items():
        (directory / name).write_bytes(data)


def write_start(directory: Path, files: dict, model_path):
    """The client's copy of a start's solution: written next to DIR/.../start-k and renamed, so a
    half-written start never counts; solution.json names the model as the client sees it
    (``model_path``: a path, or one per phase of a multi-phase problem, whose phases may each name
    their own model)."""
    d = json.loads(files["solution.json"])
    parts = [d] + list(d.get("phases") or [])
    paths = [model_path] * len(parts) if isinstance(model_path, str) else [model_path[0]] + list(model_path)
    for part, path in zip(parts, paths):
        if "model_path" in part:
            part["model_path"] = path
    tmp = directory.with_name(directory.name + ".tmp")
    shutil.rmtree(tmp, ignore_errors=True)
    _write_files(tmp, {**files, "solution.json": json.dumps(d, indent=1).encode()})
    shutil.rmtree(directory, ignore_errors=True)
    os.replace(tmp, directory)


# ---------------------------------------------------------------------------------- the task
class _TimeLimit(Exception):
    pass


def _main_thread() -> bool:
    return threading.current_thread() is threading.main_thread()


def run_start(task: dict) -> dict:
    """Solve one start (on a worker). Never raises: a failure is a summary with 'error'. The
    saved solution comes back as bytes in 'files'."""
    in_main = _main_thread()  # a Dask worker runs tasks in threads, where signals cannot be set
    old = signal.signal(signal.SIGINT, signal.default_int_handler) if in_main else None
    k, kind = task["start"], task["kind"]
    base = {"start": k, "kind": kind, "guess": "", "success": False, "status": None, "status_msg": "",
            "J": None, "iterations": None, "wall_time_s": None, "dir": None, "error": None, "files": None}
    t0 = time.perf_counter()
    limit = task.get("time_limit")

    def deadline(*_):
        # checked at every Ipopt iteration of every solve of the start (knots start, refinements)
        if limit is not None and time.perf_counter() - t0 > limit:
            raise _TimeLimit

    try:
        from ocframe.problem.files import load_problem
        from ocframe.results.solution import Solution
        from ocframe.solver.driver import solve
        from ocframe.sweep.starts import perturbed_guess

        with tempfile.TemporaryDirectory(prefix="ocframe-start-") as tmp:
            tmp = Path(tmp)
            problem = load_problem(unpack_bundle(task["bundle"], tmp / "problem"), task["overrides"])
            if kind == "continuation":
                _write_files(tmp / "continuation", task["from_files"])
                guess, text = Solution.load(tmp / "continuation"), f"continuation from {task['from']}"
            elif kind == "perturbed":
                guess = perturbed_guess(problem, k, task["sd_deg"])
                text = f"perturbed initial posture (seed {k}, sd {task['sd_deg']:g} deg)"
            else:
                guess, text = None, "problem guess"
            base["guess"] = text
            sol = solve(problem, guess=guess, progress=deadline if limit is not None else None)
            if sol.status == 5 or sol.message == "interrupted by the user":
                return {**base, "error": "interrupted", "interrupted": True}
            sol.extra["guess"] = text
            sol.extra["sweep_start_kind"] = kind
            sol.save(tmp / "out")
            files = _solution_files(tmp / "out")
        return {**base, "success": bool(sol.success), "status": sol.status, "status_msg": sol.status_msg,
                "J": sol.costs.get("J", sol.objective), "iterations": sol.iterations,
                "wall_time_s": sol.wall_time_s, "files": files}
    except _TimeLimit:
        return {**base, "status_msg": "Time_Limit_Exceeded", "timed_out": True,
                "wall_time_s": time.perf_counter() - t0,
                "error": f"time limit: stopped after {time.perf_counter() - t0:.1f} s (limit {limit:g} s)"}
    except KeyboardInterrupt:
        return {**base, "error": "interrupted", "interrupted": True}
    except Exception as exc:  # noqa: BLE001 -- a failed start is data
        return {**base, "error": f"{type(exc).__name__}: {exc}"}
    finally:
        if in_main:
            signal.signal(signal.SIGINT, old)


def failed_summary(task: dict, exc: BaseException) -> dict:
    """The summary of a start whose task itself failed (its worker died, too often for Dask)."""
    name = type(exc).__name__
    if name == "KilledWorker":
        tries = getattr(exc, "allowed_failures", None)
        text = ("its worker died " + (f"{tries + 1} times" if tries is not None else "repeatedly")
                + " while solving it (Dask KilledWorker); the start is not retried")
    else:
        text = f"{name}: {exc}"
        if "No module named 'ocframe" in str(exc):
            text += " (install ocframe on every worker)"
    return {"start": task["start"], "kind": task["kind"], "guess": "", "success": False, "status": None,
            "status_msg": "", "J": None, "iterations": None, "wall_time_s": None, "dir": None,
            "error": text, "files": None}


# ---------------------------------------------------------------------------------- executors
@dataclass
class Executor:
    """Plain functions over the backend: submit(task, label) -> future; wait(futures, timeout) ->
    the finished ones; result(future) raises what the task raised; capacity() = starts that can
    run at once now; close(cancel)."""
    kind: str
    submit: Callable
    wait: Callable
    result: Callable
    capacity: Callable
    close: Callable
    notes: list = field(default_factory=list)  # what to tell the user (dashboard, tries)


def _worker_init():
    # Idle workers ignore Ctrl-C (the parent handles it); a running task re-enables it (run_start).
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(var, "1")


def process_pool(workers: int) -> Executor:
    import multiprocessing

    pool = cf.ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn"),
                                  initializer=_worker_init)

    def wait(fs, timeout):
        return cf.wait(list(fs), timeout=timeout, return_when=cf.FIRST_COMPLETED)[0]

    return Executor(f"process pool of {workers}", lambda task, label: pool.submit(run_start, task), wait,
                    lambda f: f.result(), lambda: workers,
                    lambda cancel: pool.shutdown(wait=True, cancel_futures=cancel))


def local_cluster(workers: int, tries: int):
    """A distributed.LocalCluster of single-threaded worker processes (a solve holds the GIL in its
    Python callbacks, so threads would not run solves side by side). ``tries``: how many workers
    may die under one start before it is recorded as failed (Dask's allowed-failures + 1)."""
    import dask
    from distributed import LocalCluster

    with dask.config.set({"distributed.scheduler.allowed-failures": tries - 1,
                          # one start per single-thread worker: ours is the queue, in our order
                          "distributed.scheduler.worker-saturation": 1.0,
                          # the workers' own log (unresponsive loops on a busy machine, tasks cancelled
                          # by Ctrl-C) would interleave with the sweep's lines; errors still show
                          "distributed.nanny.pre-spawn-environ.DASK_LOGGING__DISTRIBUTED": "error"}):
        return LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                            dashboard_address="localhost:8787", host="127.0.0.1")


def _ignore_ctrl_c(client):
    """A LocalCluster's workers share the terminal's process group: Ctrl-C would reach them and
    each would die in a traceback. They ignore it (the client stops them); a worker the nanny
    restarts gets the plugin again from the scheduler."""
    from distributed.diagnostics.plugin import WorkerPlugin

    class IgnoreCtrlC(WorkerPlugin):
        name = "ocframe-ignore-ctrl-c"

        def setup(self, worker):
            if _main_thread():
                signal.signal(signal.SIGINT, signal.SIG_IGN)

    client.register_plugin(IgnoreCtrlC())


def _connect(scheduler, workers, tries, connect_timeout):
    """(client, the LocalCluster or None, the scheduler's address)."""
    from distributed import Client

    cluster = None
    if scheduler == "local":
        # the scheduler's log line on a port clash and the like is not the user's business
        logging.getLogger("distributed").setLevel(logging.ERROR)
        cluster = local_cluster(workers or os.cpu_count() or 1, tries)
        address = cluster.scheduler_address
    else:
        address = scheduler
    try:
        client = Client(address, timeout=f"{connect_timeout}s", set_as_default=False)
    except Exception as exc:  # noqa: BLE001 -- any failure to connect is the same advice
        if cluster is not None:
            cluster.close()
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise OcframeError(
            f"--scheduler {scheduler}: cannot reach the Dask scheduler within {connect_timeout:g} s ({reason}); "
            "start one with `dask scheduler` and `dask worker ADDRESS` on each machine, check the address "
            "(tcp://HOST:8786) and the firewall, raise --connect-timeout, or use --scheduler local") from None
    return client, cluster, address


def _dask_notes(client, cluster, address, workers):
    """What the sweep prints of the cluster: its workers, the dashboard, the retries."""
    notes = []
    if cluster is not None:
        notes.append(f"Dask LocalCluster: {len(cluster.workers)} worker process(es), scheduler {address}")
    else:
        n = sum(client.nthreads().values())
        notes.append(f"Dask scheduler {address}: {len(client.nthreads())} worker(s), {n} thread(s)"
                     + ("; --workers does not apply (the cluster's workers solve)" if workers else ""))
    try:
        # without bokeh the scheduler still answers at the address, with a page asking for bokeh
        served = ("dashboard" in client.scheduler_info().get("services", {}) and client.run_on_scheduler(
            lambda: __import__("importlib.util").util.find_spec("bokeh") is not None))
    except Exception:  # noqa: BLE001 -- a scheduler that refuses run_on_scheduler still runs tasks
        served = None
    notes.append(f"Dask dashboard: {client.dashboard_link}" if served or served is None else
                 "Dask dashboard: not served (pip install bokeh where the scheduler runs)")
    try:
        allowed = client.run_on_scheduler(lambda dask_scheduler: dask_scheduler.allowed_failures)
        notes.append(f"a start is tried at most {allowed + 1} times on workers that die under it")
    except Exception:  # noqa: BLE001
        pass
    return notes


def dask_executor(scheduler: str, workers: int | None, tries: int, connect_timeout: float) -> Executor:
    """An executor on the Dask scheduler at ``scheduler`` ("local": a LocalCluster of ``workers``)."""
    client, cluster, address = _connect(scheduler, workers, tries, connect_timeout)
    if cluster is not None:
        _ignore_ctrl_c(client)
    notes = _dask_notes(client, cluster, address, workers)

    finished: queue.Queue = queue.Queue()

    def submit(task, label):
        # pure=False: a start solved again (resume, retry) is a new task, never a cached result
        fut = client.submit(run_start, task, key=f"ocframe-start-{label}-{uuid.uuid4().hex[:8]}", pure=False)
        fut.add_done_callback(finished.put)  # from the client's thread; wait() reads it in ours
        return fut

    def wait(fs, timeout):
        done = set()
        try:
            done.add(finished.get(timeout=timeout))
            while True:
                done.add(finished.get_nowait())
        except queue.Empty:
            pass
        return {f for f in done if f in fs}

    def capacity():
        try:
            return max(1, sum(client.nthreads().values()))
        except Exception:  # noqa: BLE001 -- the scheduler is gone: the futures will say so
            return 1

    def close(cancel):
        try:
            client.close()
        finally:
            if cluster is not None:
                cluster.close()

    def result(fut):
        try:
            return fut.result()
        except cf.CancelledError:
            # the scheduler went away: every later start would fail the same way, so stop (resumable)
            if client.status != "running":
                raise OcframeError(f"--scheduler {scheduler}: lost the Dask scheduler at {address}; the starts "
                                   "that came back are kept, run the same command again to resume") from None
            raise RuntimeError("the task was cancelled on the cluster") from None

    return Executor("Dask " + ("LocalCluster" if cluster is not None else address), submit, wait,
                    result, capacity, close, notes)
