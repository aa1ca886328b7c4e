"""ocframe sweep on Dask: a LocalCluster of 2 worker processes gives the process pool's tables and
optima, a killed worker loses no start, a start that keeps killing workers is recorded as failed,
a killed client resumes; the problem travels as text; the map of local optima; progress output."""
from __future__ import annotations

import csv
import json
import math
import os
import re
import signal
import subprocess
import sys
import threading
import time
import tomllib
from pathlib import Path

import numpy as np
import pytest
from conftest import ROOT

from ocframe.cli import main
from ocframe.sweep.runner import run_sweep

DATA = Path(__file__).resolve().parent / "data"
FREE = ROOT / "examples" / "handstand" / "free.toml"
TIMING = {"wall_s", "total_s"}  # table columns that are measured times, not results
TIMING_KEYS = {"wall_time_s", "cpu_time_s", "eval_time_s", "build_time_s"}


def _write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


def _di_sweep(tmp_path):
    """The double integrator (J = 6) on a 2 x 2 grid, continued along N, 2 starts per point."""
    return _write(tmp_path / "di.toml", f'problem = "{DATA / "double_integrator.toml"}"\nname = "di"\n'
                  '[grid]\nN = [2, 4]\nscheme = ["spline-c3", "collocation"]\n'
                  '[continuation]\nparameter = "N"\n[starts]\ncount = 2\n')


def _handstand_sweep(tmp_path, count=3, extra=""):
    """The free handstand, N = 3, alpha = 0.01: its starts reach distinct local optima."""
    return _write(tmp_path / "hs.toml", f'problem = "{FREE}"\nname = "hs"\n[grid]\nalpha = [0.01]\n'
                  f'[set]\nN = 3\nmode = "knots"\n[starts]\ncount = {count}\n' + extra)


def _table(out):
    with open(out / "table.csv") as f:
        return [{k: v for k, v in r.items() if k not in TIMING} for r in csv.DictReader(f)]


def _timeless(obj):
    """solution.json's dict without its times, at any depth (a dense solve's knots-mode start
    reports its own)."""
    if isinstance(obj, dict):
        return {k: _timeless(v) for k, v in obj.items() if k not in TIMING_KEYS}
    if isinstance(obj, list):
        return [_timeless(v) for v in obj]
    return obj


def _starts(out):
    """{point/start-k: (solution.json without times, trajectory.csv bytes)} of every saved start."""
    got = {}
    for d in sorted(out.glob("*/start-*")):
        if (d / "solution.json").exists():
            sol = json.loads((d / "solution.json").read_text())
            got[f"{d.parent.name}/{d.name}"] = (_timeless(sol), (d / "trajectory.csv").read_bytes())
    return got


def _optima(out, point="alpha=0.01"):
    info = json.loads((out / point / "solution.json").read_text())["sweep"]
    return [(round(g["J"], 9), g["starts"]) for g in info["optima"]]


@pytest.fixture(scope="module")
def cluster():
    """A LocalCluster of 2 single-threaded worker processes, built as `--scheduler local` builds
    it, where a start may lose 2 workers before it is recorded as failed."""
    from ocframe.sweep.executors import local_cluster

    c = local_cluster(2, tries=2)
    yield c
    c.close()


@pytest.fixture(scope="module")
def handstand_pool(tmp_path_factory):
    """The handstand sweep on the process pool: the reference of the Dask runs."""
    tmp = tmp_path_factory.mktemp("hs-pool")
    out = tmp / "out"
    assert run_sweep(_handstand_sweep(tmp), out, workers=2) == 0
    return out


def _kill_worker_under(address, wanted, times, killed, stop, delay=0.5, alone=False):
    """Kill (SIGKILL) the worker process that runs a task whose key contains ``wanted``, once it
    has run ``delay`` s, up to ``times`` times; the address of each killed worker goes to ``killed``.
    ``alone``: only while that task is the worker's only one (no other start loses a try)."""
    from distributed import Client

    with Client(address, set_as_default=False, timeout="20s") as client:
        seen = {}
        while len(killed) < times and not stop.is_set():
            for addr, keys in client.processing().items():
                if any(wanted in str(k) for k in keys) and (not alone or len(keys) == 1):
                    first = seen.setdefault(addr, time.monotonic())
                    if time.monotonic() - first >= delay and addr not in killed:
                        # the worker answers on its event loop while its task thread solves
                        pid = client.run(os.getpid, workers=[addr])[addr]
                        os.kill(pid, signal.SIGKILL)
                        killed.append(addr)
            time.sleep(0.05)


def _sweep_in_thread(*args, **kwargs):
    result = {}

    def run():
        try:
            result["rc"] = run_sweep(*args, **kwargs)
        except BaseException as exc:  # noqa: BLE001 -- handed to the test
            result["exc"] = exc

    t = threading.Thread(target=run)
    t.start()
    return t, result


# ------------------------------------------------------------------------------------ same results
def test_dask_gives_the_process_pool_table(tmp_path, capsys):
    """--scheduler local (a LocalCluster of 2 worker processes) against the process pool."""
    sweep = _di_sweep(tmp_path)
    assert run_sweep(sweep, tmp_path / "pool", workers=2) == 0
    assert run_sweep(sweep, tmp_path / "dask", scheduler="local", workers=2, tries=2) == 0
    out = capsys.readouterr().out
    assert "running on a Dask LocalCluster\n  Dask LocalCluster: 2 worker process(es), scheduler tcp://127.0.0.1:" in out
    assert "Dask dashboard: http://127.0.0.1:" in out
    assert "a start is tried at most 2 times on workers that die under it" in out
    pool, dask = _table(tmp_path / "pool"), _table(tmp_path / "dask")
    assert len(pool) == 4 and all(float(r["J"]) == pytest.approx(6.0, abs=1e-6) for r in pool)
    assert dask == pool
    assert {r["N"]: r["starts"] for r in dask} == {"2": "2", "4": "3"}  # continuation starts ran
    # every start bit for bit; the continuation start names the client's directory, not a worker's
    assert _starts(tmp_path / "dask") == {k: (
        {**sol, "guess": sol["guess"].replace(str(tmp_path / "pool"), str(tmp_path / "dask"))}, traj)
        for k, (sol, traj) in _starts(tmp_path / "pool").items()}
    cont = json.loads((tmp_path / "dask" / "N=4_scheme=collocation" / "start-2" / "solution.json").read_text())
    assert cont["guess"] == f"continuation from {tmp_path / 'dask' / 'N=2_scheme=collocation'}"


def test_dask_gives_the_process_pool_optima(tmp_path, cluster, handstand_pool):
    out = tmp_path / "dask"
    assert run_sweep(_handstand_sweep(tmp_path), out, scheduler=cluster.scheduler_address) == 0
    assert _table(out) == _table(handstand_pool)
    assert _optima(out) == _optima(handstand_pool)
    assert _starts(out) == _starts(handstand_pool)
    sol = json.loads((out / "alpha=0.01" / "solution.json").read_text())
    assert sol["model_path"] == str(ROOT / "examples" / "handstand" / "gymnast.toml")  # the client's


# ------------------------------------------------------------------------------------ faults
def test_killed_worker_loses_no_start(tmp_path, cluster, handstand_pool):
    killed, stop = [], threading.Event()
    t, result = _sweep_in_thread(_handstand_sweep(tmp_path), tmp_path / "out", scheduler=cluster.scheduler_address,
                                 stream=open(os.devnull, "w"))
    killer = threading.Thread(target=_kill_worker_under,
                              args=(cluster.scheduler_address, "start-1-", 1, killed, stop))
    killer.start()
    t.join(300)
    stop.set()
    killer.join(30)
    assert not t.is_alive() and "exc" not in result, result
    assert len(killed) == 1, "no worker was killed during a solve"
    assert result["rc"] == 0
    assert _table(tmp_path / "out") == _table(handstand_pool)
    assert _optima(tmp_path / "out") == _optima(handstand_pool)
    assert _starts(tmp_path / "out") == _starts(handstand_pool)


def test_start_that_keeps_killing_workers_is_failed(tmp_path, cluster, handstand_pool):
    """Two starts: start-1's worker is killed, then the worker it moved to, each time while start-1
    is its only task (Dask counts a try for every task a dying worker held)."""
    killed, stop = [], threading.Event()
    t, result = _sweep_in_thread(_handstand_sweep(tmp_path, count=2), tmp_path / "out",
                                 scheduler=cluster.scheduler_address, stream=open(os.devnull, "w"))
    killer = threading.Thread(target=_kill_worker_under,
                              args=(cluster.scheduler_address, "start-1-", 2, killed, stop, 0.3, True))
    killer.start()
    t.join(300)
    stop.set()
    killer.join(30)
    assert not t.is_alive() and "exc" not in result, result
    assert len(killed) == 2
    info = json.loads((tmp_path / "out" / "alpha=0.01" / "solution.json").read_text())["sweep"]
    by_start = {s["start"]: s for s in info["starts"]}
    assert sorted(by_start) == [0, 1]
    assert by_start[1]["error"] == "its worker died 2 times while solving it (Dask KilledWorker); the start is not retried"
    assert not by_start[1]["success"] and not (tmp_path / "out" / "alpha=0.01" / "start-1").exists()
    ref = {s["start"]: s for s in json.loads((handstand_pool / "alpha=0.01" / "solution.json").read_text())
           ["sweep"]["starts"]}
    assert by_start[0]["success"] and by_start[0]["J"] == ref[0]["J"]  # the other finished, the same
    # the resumed sweep does not solve the point again: it is finished, its failed start recorded
    assert run_sweep(_handstand_sweep(tmp_path, count=2), tmp_path / "out", workers=1,
                     stream=open(os.devnull, "w")) == 0


@pytest.mark.slow  # two LocalClusters started from scratch in subprocesses: ~40 s on 2 shared cores
def test_killed_client_resumes_without_solving_again(tmp_path):
    """`ocframe sweep --scheduler local` killed (SIGKILL) after its first starts; the same command
    again solves only the starts that had not come back."""
    sweep = _handstand_sweep(tmp_path, count=4)
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "ocframe.cli", "sweep", str(sweep), "--out", str(out), "--scheduler", "local",
           "--workers", "2"]
    first = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)

    def saved():  # the starts saved whole: a kill during a save leaves start-<k>.tmp, which never counts
        return {d.parent.name: d.stat().st_mtime_ns for d in out.glob("*/start-*/solution.json")
                if re.fullmatch(r"start-\d+", d.parent.name)}

    deadline = time.monotonic() + 240
    while not saved() and time.monotonic() < deadline:
        time.sleep(0.1)
    first.kill()
    first.communicate(timeout=60)
    done = saved()
    assert 1 <= len(done) < 4, done
    assert not (out / "alpha=0.01" / "solution.json").exists()
    again = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert again.returncode == 0, again.stdout + again.stderr
    solved = [k for k in range(4) if f"start-{k} (" in again.stdout]
    assert sorted(solved + [int(n.split("-")[1]) for n in done]) == [0, 1, 2, 3], again.stdout
    assert {k: v for k, v in saved().items() if k in done} == done  # not written again
    assert _table(out)[0]["starts"] == "4" and _table(out)[0]["status"] == "Solve_Succeeded"


def test_unreachable_scheduler_is_one_clear_line(tmp_path, capsys):
    t0 = time.monotonic()
    rc = main(["sweep", str(_di_sweep(tmp_path)), "--out", str(tmp_path / "out"),
               "--scheduler", "tcp://127.0.0.1:9", "--connect-timeout", "1"])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and time.monotonic() - t0 < 30
    assert len(err.splitlines()) == 1, err
    assert err.startswith("ocframe: error: --scheduler tcp://127.0.0.1:9: cannot reach the Dask scheduler "
                          "within 1 s (")
    assert "`dask scheduler`" in err and "--scheduler local" in err and "--connect-timeout" in err


def test_time_limit_stops_and_records_the_start(tmp_path, capsys):
    sweep = _handstand_sweep(tmp_path, count=1, extra="time_limit = 0.2\n")
    assert run_sweep(sweep, tmp_path / "out", workers=1) == 1
    assert "time limit 0.2 s per start" in capsys.readouterr().out
    rec = json.loads((tmp_path / "out" / "alpha=0.01" / "errors.json").read_text())
    (s,) = rec["sweep"]["starts"]
    assert s["timed_out"] and s["status_msg"] == "Time_Limit_Exceeded"
    assert s["error"].startswith("time limit: stopped after ") and s["error"].endswith("(limit 0.2 s)")
    assert 0.2 < s["wall_time_s"] < 60
    assert _table(tmp_path / "out")[0]["status"].startswith("error: time limit: stopped after")
    with pytest.raises(Exception, match="time_limit: expected seconds > 0"):
        (tmp_path / "bad").mkdir()
        run_sweep(_handstand_sweep(tmp_path / "bad", extra="time_limit = 0\n"), tmp_path / "x")
    assert main(["sweep", str(sweep), "--time-limit", "-1"]) == 2
    assert "--time-limit -1.0: expected a number > 0" in capsys.readouterr().err


def test_time_limit_on_a_worker(tmp_path, cluster):
    """The limit is kept in the task, so it holds in a Dask worker's thread as in a pool process."""
    sweep = _handstand_sweep(tmp_path, count=1)
    assert run_sweep(sweep, tmp_path / "out", scheduler=cluster.scheduler_address, time_limit=0.2,
                     stream=open(os.devnull, "w")) == 1
    (s,) = json.loads((tmp_path / "out" / "alpha=0.01" / "errors.json").read_text())["sweep"]["starts"]
    assert s["timed_out"] and s["error"].endswith("(limit 0.2 s)")


# ------------------------------------------------------------------------------------ the task
PROBLEMS = [p for p in sorted((ROOT / "examples").glob("*/*.toml"))
            if {"model", "extends"} & set(tomllib.loads(p.read_text()))]


@pytest.mark.parametrize("problem", PROBLEMS, ids=lambda p: f"{p.parent.name}/{p.name}")
def test_problem_travels_as_text(problem, tmp_path):
    """Every example problem file, merged with what it extends, comes back from the bundle's text
    as the same problem, loaded from a directory that holds nothing else."""
    from ocframe.problem.files import load_problem, read_merged
    from ocframe.sweep.executors import problem_bundle, unpack_bundle

    bundle = problem_bundle(problem, {})
    path = unpack_bundle(bundle, tmp_path / "w")
    merged = read_merged(problem.resolve(), (problem.resolve(),))
    text = bundle["toml"]
    for name, data in bundle["files"].items():  # a file a plugin option names travels as bytes
        # beside the file or in a folder of its own (the flyaway's guess/*.csv), as the file names it
        original = next(f for f in problem.parent.rglob(name.split("-", 1)[1]) if f.is_file())
        assert data == original.read_bytes()
        text = text.replace(json.dumps(name), json.dumps(original.relative_to(problem.parent).as_posix()))
    assert tomllib.loads(text) == {**merged, "name": load_problem(problem).name,
                                   "model": f"model/{Path(load_problem(problem).model_path).name}"}
    here, there = load_problem(problem), load_problem(path)
    if hasattr(here, "phases"):  # a multi-phase problem: each phase travels as a problem of its own
        assert [(ph.name, ph.transition) for ph in here.phases] == [(ph.name, ph.transition) for ph in there.phases]
        pairs = [(a.problem, b.problem) for a, b in zip(here.phases, there.phases)]
    else:
        pairs = [(here, there)]
    for here, there in pairs:
        _same_problem(here, there)
    assert there.model_path.read_bytes() == here.model_path.read_bytes()


def _same_problem(here, there):
    for field in ("name", "duration", "parameters", "parameterization", "cost", "constraints", "guess",
                  "solver", "report", "duration_bounds"):
        a, b = getattr(here, field), getattr(there, field)
        if field == "constraints":
            a, b = [(c.plugin, c.options) for c in a], [(c.plugin, c.options) for c in b]
        elif field in ("parameterization", "cost"):
            a, b = (a.plugin, a.options), (b.plugin, _names_of_copies(b.options))
        elif field == "guess" and isinstance((a or {}).get("from"), str):  # a file, copied by its name
            a, b = {**a, "from": Path(a["from"]).name}, _names_of_copies(b)
        assert _nan_eq(a, b), field


def _names_of_copies(options):
    """The options with the bundle's copies of files ("files/0-record.csv") named as the originals."""
    return json.loads(re.sub(r'"files/\d+-([^"]+)"', r'"\1"', json.dumps(options, default=str)))


def _nan_eq(a, b):
    return json.dumps(a, sort_keys=True, default=str) == json.dumps(b, sort_keys=True, default=str)


def test_guess_from_travels_with_the_task(tmp_path, handstand_pool):
    """A problem whose [guess] starts from a saved solution: the worker gets its files, not its path."""
    from ocframe.sweep.executors import problem_bundle, run_start

    prob = _write(tmp_path / "from.toml", f'extends = "{FREE}"\n[guess]\nfrom = "{handstand_pool / "alpha=0.01"}"\n')
    bundle = problem_bundle(prob, {"N": 3, "alpha": 0.01, "mode": "knots"})
    assert bundle["from"]["trajectory.csv"] == (handstand_pool / "alpha=0.01" / "trajectory.csv").read_bytes()
    assert tomllib.loads(bundle["toml"])["guess"] == {"from": "guess-from"}
    res = run_start({"bundle": bundle, "overrides": {"N": 3, "alpha": 0.01, "mode": "knots"}, "start": 0, "kind": "own",
                     "sd_deg": 10.0, "from": None, "from_files": None, "point": 0, "time_limit": None})
    assert res["error"] is None and res["success"]
    best = json.loads((handstand_pool / "alpha=0.01" / "solution.json").read_text())
    assert res["J"] == pytest.approx(best["J"], rel=1e-6)  # started at that optimum, stays there
    assert res["iterations"] < best["iterations"]
    bad = _write(tmp_path / "bad.toml", f'extends = "{FREE}"\n[guess]\nfrom = "{tmp_path / "nowhere"}"\n')
    with pytest.raises(Exception, match="is not a saved solution"):
        problem_bundle(bad, {})


# ------------------------------------------------------------------------------------ optima
def test_distance_and_grouping():
    from ocframe.analysis.optima import Tolerances, distance, group, same_J

    a = np.zeros((101, 3))
    b = a.copy()
    b[:, 1] = 2.0  # one joint 2 degrees off all along
    c = a.copy()
    c[50:, 2] = 4.0  # another off by 4 degrees over half the motion: RMS 4 / sqrt(2) (51 of 101 points)
    assert distance(a, a) == 0 and distance(a, b) == pytest.approx(2.0)
    assert distance(a, c) == pytest.approx(4 * math.sqrt(51 / 101))
    assert distance(a, np.zeros((101, 2))) == math.inf
    assert same_J(1.0, 1.00005, 1e-4) and not same_J(1.0, 1.0002, 1e-4)

    motions = {"0": a, "1": b, "2": a + 0.1, "3": c, "4": a, "5": a}
    starts = [{"start": 0, "success": True, "J": 1.0, "dir": "0"},
              {"start": 1, "success": True, "J": 1.0, "dir": "1"},        # same J, other motion
              {"start": 2, "success": True, "J": 1.00001, "dir": "2"},    # the same optimum as 0
              {"start": 3, "success": True, "J": 0.9, "dir": "3"},        # the best
              {"start": 4, "success": False, "J": 0.5, "dir": "4"},       # not converged: left out
              {"start": 5, "success": True, "J": 1.5, "dir": None}]       # not saved: left out

    class Fake:
        def __init__(self, m):
            self.m = m

    import ocframe.analysis.optima as optima

    real = optima.motion
    optima.motion = lambda sol: sol.m
    try:
        groups = group(starts, lambda d: Fake(motions[str(d)]), Tolerances(1e-4, 1.0))
    finally:
        optima.motion = real
    assert [(g["J"], g["starts"], g["best_start"]) for g in groups] == [(0.9, [3], 3), (1.0, [0, 2], 0),
                                                                         (1.0, [1], 1)]
    assert groups[1]["max_distance_deg"] == pytest.approx(0.1)
    assert groups[0]["distance_to_best_deg"] == 0 and groups[2]["distance_to_best_deg"] == pytest.approx(
        distance(c, b))


def test_optima_in_report_table_and_plot(handstand_pool):
    from PIL import Image

    from ocframe import Solution
    from ocframe.analysis.optima import Tolerances, distance, motion, same_J
    from ocframe.reports.plots import plot_solution

    info = json.loads((handstand_pool / "alpha=0.01" / "solution.json").read_text())["sweep"]
    groups, starts = info["optima"], info["starts"]
    assert sorted(k for g in groups for k in g["starts"]) == [s["start"] for s in starts if s["success"]]
    assert [g["J"] for g in groups] == sorted(g["J"] for g in groups)
    tol = Tolerances()
    load = {s["start"]: motion(Solution.load(s["dir"])) for s in starts if s["success"]}
    J = {s["start"]: s["J"] for s in starts}
    for g in groups:  # members agree with their leader, leaders disagree with each other
        for k in g["starts"]:
            assert same_J(J[k], g["J"], tol.J_rtol) and distance(load[k], load[g["best_start"]]) <= tol.q_tol_deg
    for i, g in enumerate(groups):
        for h in groups[i + 1:]:
            assert (not same_J(g["J"], h["J"], tol.J_rtol)
                    or distance(load[g["best_start"]], load[h["best_start"]]) > tol.q_tol_deg)
    row = _table(handstand_pool)[0]
    assert row["optima"] == str(len(groups)) and row["at_best"] == f"{groups[0]['count']}/{len(starts)}"
    md = (handstand_pool / "table.md").read_text()
    assert "## Local optima" in md and f"- `alpha=0.01`: J = {groups[0]['J']:.6g} ({groups[0]['count']} start" in md
    (png,) = plot_solution(handstand_pool)  # a sweep directory: the optima of each point
    assert png == handstand_pool / "alpha=0.01" / "optima.png" and png.stat().st_size > 20_000
    with Image.open(png) as im:
        assert im.size[0] > 700


# ------------------------------------------------------------------------------------ progress
class _Tty:
    def __init__(self):
        self.parts = []

    def write(self, s):
        self.parts.append(s)
        return len(s)

    def flush(self):
        pass

    def isatty(self):
        return True

    def text(self):
        return "".join(self.parts)


def test_progress_bar_on_a_terminal_plain_lines_elsewhere(tmp_path):
    import io

    sweep = _write(tmp_path / "one.toml", f'problem = "{DATA / "double_integrator.toml"}"\n[grid]\nN = [2, 4]\n'
                   '[starts]\ncount = 2\n')
    tty = _Tty()
    assert run_sweep(sweep, tmp_path / "a", workers=1, stream=tty) == 0
    shown = tty.text()
    assert "\x1b[" in shown  # drawn and redrawn in place
    assert "starts" in shown and "4/4" in shown and "points 2/2 · 0 running · 0 failed" in shown
    assert "elapsed" in shown and "N=4 start-1 (perturbed): Solve_Succeeded" in shown
    plain = io.StringIO()
    assert run_sweep(sweep, tmp_path / "b", workers=1, stream=plain) == 0
    text = plain.getvalue()
    assert "\x1b[" not in text and "\r" not in text
    assert "| points 2/2, starts 4/4 (0 running, 0 failed)" in text and " elapsed" in text
    assert any(line.startswith("[1/2] ") and "| points 1/2, starts 2/4" in line and "left" in line
               for line in text.splitlines())
