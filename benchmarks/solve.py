"""Solve-time benchmark: the free and the constrained handstand, N = 20, spline-c3, knots mode.

For alpha = 1 and alpha = 0.01, with the exact Hessian and with limited-memory (L-BFGS), prints
Ipopt's status, iterations, wall time and the time spent in function evaluations. Each solve runs in
a fresh subprocess after one warm-up solve has filled the code cache, so the figures are solver
time, not SymPy derivation time; "total s" is the whole ``solve()`` call (model builds included).
``--mode dense`` times the dense-mode solves instead (exact Hessian; knots-mode start and
refinement rounds included, the rounds listed) beside their knots-mode start, which is the same
problem's knots-mode solve: "x knots" is the dense solve's wall time over that one's ("rounds x
knots" the same for the dense solve's rounds alone, x knots - 1), "x cpu" the
same ratio of CPU times (which other processes on the machine do not inflate; a virtual machine's
slower moments they do: compare runs made back to back). ``--skills`` times
the other skills on their files' defaults instead: the giant circle (alpha = 1 and 0.01), the
somersault flight (alpha = 1 and 0.01) and the floating-base handstand (alpha = 1 and 0.01).
``--phases`` times the multi-phase skills on their files' defaults: the back tuck and the flyaway
(each phase's duration, the flight's angular-momentum drift and the largest residual per phase).
``--timing`` (with ``--mode dense``) adds Ipopt's own timing statistics for the knots-mode start
and for the dense rounds together: wall seconds in Ipopt, in its KKT (primal-dual system) solves and
in the NLP evaluations, each also per iteration -- whether the rounds' cost is the linear algebra of
their larger KKT systems or ocframe's evaluations. ``--oracle`` (with ``--mode dense``) adds, per
problem, one dense solve that knows in advance where the rounds end: cold from the same knots-mode
start, with the last round's constraint points and held subintervals, no refinement -- the best any
choice of points could do with one solve ("x knots" for that solve after its start). ``--main`` times the README's main command end to end, ``ocframe solve`` as a user runs it (import,
builds, Ipopt, figures), alternately with and without ``--no-plots``, ``--repeat`` times each: the
end-to-end wall time beside Ipopt's (read back from solution.json); compare runs made back to
back, a virtual machine's speed moves. ``--examples`` times every shipped example end to end as a
user runs it (``ocframe solve FILE --no-plots``; the main problem is the README's ``ocframe solve``),
``--repeat`` times each, with ``--baseline TREE`` alternately against the code of another checkout
(``git worktree add /tmp/base c974614``) on the same files (``--problems DIR``: a copy of the
examples, so that edits to them do not move the comparison): end-to-end seconds of both, their ratio
(median of the pairs), the same for the processes' CPU seconds (which the other processes of a shared
machine do not inflate), Ipopt's seconds and iterations (read back from solution.json), the share of
the time outside Ipopt's iterations (imports, builds, NLP set-ups, reading, saving; no figures), of
the wall time and of the CPU time, and the optima.

    python benchmarks/solve.py [--N 20] [--mode dense [--timing] [--oracle]] [--skills] [--phases] [--main [--repeat 2]]
    python benchmarks/solve.py --examples [--baseline /tmp/base] [--problems DIR] [--repeat 2] [--only NAME ...]
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PROBLEM = ROOT / "examples" / "handstand" / "free.toml"
HANDSTANDS = [PROBLEM, ROOT / "examples" / "handstand" / "constrained.toml"]

SKILLS = [(ROOT / "examples" / "giant-circle" / "giant.toml", 1.0),
          (ROOT / "examples" / "giant-circle" / "giant.toml", 0.01),
          (ROOT / "examples" / "somersault" / "somersault.toml", 1.0),
          (ROOT / "examples" / "somersault" / "somersault.toml", 0.01),
          (ROOT / "examples" / "handstand" / "floating.toml", 1.0),
          (ROOT / "examples" / "handstand" / "floating.toml", 0.01)]

CHILD = """
import json, os, sys, tempfile, time
import ocframe.solver.ipopt as I
import ocframe.solver.driver as S
from ocframe import build, solve
from ocframe.solver.ipopt import solve_built
over = json.loads(sys.argv[2])
logs = []
if os.environ.get("OCFRAME_BENCH_TIMING"):  # Ipopt's own timing statistics, one log file per solve
    run_ipopt = I.run_ipopt
    def timed_run(*a, **k):
        logs.append(tempfile.mkstemp(suffix=".ipopt.log")[1])
        I.DEFAULT_IPOPT.update(output_file=logs[-1], file_print_level=5, print_timing_statistics="yes")
        return run_ipopt(*a, **k)
    I.run_ipopt = timed_run
oracle = {}
if os.environ.get("OCFRAME_BENCH_ORACLE"):  # keep the knots-mode start and the last round's points
    import copy
    knots_start, refine = S.knots_start, S.refine_dense
    def kept_start(problem, guess, progress):
        oracle["problem"] = copy.deepcopy(problem)
        oracle["guess"], oracle["start"] = out = knots_start(problem, guess, progress)
        return out
    def kept_refine(problem, *a, **k):
        out = refine(problem, *a, **k)
        oracle["hold"], oracle["times"] = copy.deepcopy(problem.hold), list(problem.parameterization.options.get("extra_times", []))
        return out
    S.knots_start, S.refine_dense = kept_start, kept_refine
t0 = time.perf_counter()
sol = solve(sys.argv[1], overrides=over)
total = time.perf_counter() - t0
if oracle.get("start") is not None:  # one dense solve, cold from the same start, with the last round's points
    S.knots_start, S.refine_dense = knots_start, refine
    problem = oracle["problem"]
    problem.hold = oracle["hold"]
    problem.parameterization.options["extra_times"] = oracle["times"]
    problem.solver = {**problem.solver, "refine": 0}
    kept = len(logs)
    one = solve_built(build(problem, oracle["guess"]))
    for log in logs[kept:]:  # --timing reports the dense solve's own logs, not this one's
        os.remove(log)
    del logs[kept:]
    oracle = {"iterations": one.iterations, "wall": one.wall_time_s, "J": one.costs.get("J"), "success": one.success,
              "points": len(oracle["times"]),
              "violation": max((v["relative"] for v in one.violations.values()), default=0.0)}
print(json.dumps({"total": total, "status": sol.status_msg, "success": sol.success, "iterations": sol.iterations,
                  "wall": sol.wall_time_s, "cpu": sol.cpu_time_s, "eval": sol.eval_time_s, "build": sol.build_time_s,
                  "J": sol.costs.get("J"), "J_s": sol.costs.get("J_s"), "J_e": sol.costs.get("J_e"),
                  "rounds": sol.extra.get("refinement", []), "start": sol.extra.get("dense_start"),
                  "violation": max((v["relative"] for v in sol.violations.values()), default=0.0),
                  "duration": sol.duration, "physics": sol.extra.get("physics"),
                  "phases": [{"name": p.extra["phase"]["name"], "duration": p.duration, "J": p.costs.get("J"),
                              "physics": p.extra.get("physics")} for p in sol.phases],
                  "ipopt_logs": logs, "oracle": oracle or None}))
"""

PHASED = [ROOT / "examples" / "back-tuck" / "back-tuck.toml", ROOT / "examples" / "flyaway" / "flyaway.toml"]


def outside(r):
    """The share of solve()'s time spent outside Ipopt's iterations (builds, NLP set-ups, reading
    the solutions): solve()'s wall time less Ipopt's, over solve()'s."""
    return f"{(r['total'] - r['wall']) / r['total']:.0%}" if r.get("total") else "-"


def rounds_ratio(r, start):
    """The dense solve's own rounds (its wall time less its knots-mode start's) over that start:
    x knots is 1 + this, so x knots <= 2 needs the rounds to cost at most one knots-mode solve."""
    if not start.get("wall_time_s"):
        return "-"
    return f"{(r['wall'] - start['wall_time_s']) / start['wall_time_s']:.2f}"


def run(alpha, N, hessian, mode="knots", problem=PROBLEM, overrides=None, timing=False, oracle=False):
    over = overrides if overrides is not None else {"alpha": alpha, "N": N, "hessian": hessian, "mode": mode}
    env = {**os.environ, **({"OCFRAME_BENCH_TIMING": "1"} if timing else {}),
           **({"OCFRAME_BENCH_ORACLE": "1"} if oracle else {})}
    out = subprocess.run([sys.executable, "-c", CHILD, str(problem), json.dumps(over)],
                         capture_output=True, text=True, check=True, env=env)
    r = json.loads(out.stdout.strip().splitlines()[-1])
    r["ipopt_timing"] = [ipopt_timing(Path(f)) for f in r.pop("ipopt_logs", [])]
    return r


#: Ipopt's timing-statistics lines read by ipopt_timing (wall seconds): all of its own algorithm,
#: the primal-dual (KKT) system solves within it, and the NLP evaluations ocframe answers.
TIMING_LINES = {"algorithm": "OverallAlgorithm", "kkt": "PDSystemSolverTotal", "evaluations": "Function Evaluations"}


def ipopt_timing(log):
    """{"iterations", "algorithm", "kkt", "evaluations"} from one Ipopt log written with
    print_timing_statistics (the log is deleted)."""
    text = log.read_text()
    log.unlink()
    out = {"iterations": int(re.search(r"Number of Iterations\.*:\s*(\d+)", text).group(1))}
    for key, label in TIMING_LINES.items():
        out[key] = float(re.search(re.escape(label) + r"\.*:.*wall:\s*([\d.]+)", text).group(1))
    return out


def timing_line(parts):
    """One line of --timing: iterations and Ipopt's wall seconds (KKT solves, evaluations) summed."""
    it = sum(p["iterations"] for p in parts)
    tot = {k: sum(p[k] for p in parts) for k in TIMING_LINES}
    return (f"{it} it, {tot['algorithm']:.2f} s in Ipopt: KKT solves {tot['kkt']:.2f} s "
            f"({1e3 * tot['kkt'] / max(it, 1):.0f} ms/it), evaluations {tot['evaluations']:.2f} s "
            f"({1e3 * tot['evaluations'] / max(it, 1):.0f} ms/it)")


def skills():
    print(f"{'problem':>16} {'alpha':>6} {'status':>10} {'iter':>5} {'wall s':>7} {'eval s':>7} {'build s':>7} "
          f"{'J':>8} {'T s':>6} {'EoM res':>8} {'H drift':>8}")
    for path, alpha in SKILLS:
        r = run(alpha, None, None, problem=path, overrides={"alpha": alpha})
        status = "optimal" if r["success"] else r["status"][:10]
        phys = r["physics"] or {}
        flight = phys.get("flight") or [{}]
        drift = flight[0].get("angular_momentum", {}).get("relative_drift")
        print(f"{path.stem:>16} {alpha:>6} {status:>10} {r['iterations']:>5} {r['wall']:>7.2f} {r['eval']:>7.2f} "
              f"{r['build']:>7.2f} {r['J']:>8.4g} {r['duration']:>6.3g} "
              f"{phys.get('eom_residual', {}).get('max', float('nan')):>8.2g} "
              f"{'-' if drift is None else format(drift, '.1e'):>8}", flush=True)


def phases():
    print(f"{'problem':>10} {'status':>10} {'iter':>5} {'wall s':>7} {'eval s':>7} {'build s':>7} {'total s':>7} "
          f"{'J':>8}  phases: duration s, EoM residual, flight H drift")
    for path in PHASED:
        r = run(None, None, None, problem=path, overrides={})
        status = "optimal" if r["success"] else r["status"][:10]
        parts = []
        for p in r["phases"]:
            phys = p["physics"] or {}
            flight = phys.get("flight") or [{}]
            drift = flight[0].get("angular_momentum", {}).get("relative_drift")
            parts.append(f"{p['name']} {p['duration']:.3g} s, {phys.get('eom_residual', {}).get('max', float('nan')):.2g}"
                         + ("" if drift is None else f", {drift:.1e}"))
        print(f"{path.stem:>10} {status:>10} {r['iterations']:>5} {r['wall']:>7.2f} {r['eval']:>7.2f} "
              f"{r['build']:>7.2f} {r['total']:>7.2f} {r['J']:>8.4g}  " + "; ".join(parts), flush=True)


def main_command(repeat):
    import shutil
    import tempfile
    import time

    exe = shutil.which("ocframe") or sys.exit("ocframe is not on PATH: pip install -e . first")
    print(f"{'command':>28} {'status':>8} {'iter':>5} {'Ipopt s':>8} {'end to end s':>13} {'outside Ipopt s':>16} {'J':>9}")
    for _ in range(repeat):
        for extra in ([], ["--no-plots"]):
            with tempfile.TemporaryDirectory() as out:
                t0 = time.perf_counter()
                done = subprocess.run([exe, "solve", "--out", out, *extra], capture_output=True, text=True)
                wall = time.perf_counter() - t0
                d = json.loads((Path(out) / "solution.json").read_text())
            status = "optimal" if done.returncode == 0 else f"rc {done.returncode}"
            print(f"{' '.join(['ocframe solve', *extra]):>28} {status:>8} {d['iterations']:>5} {d['wall_time_s']:>8.2f} "
                  f"{wall:>13.2f} {wall - d['wall_time_s']:>16.2f} {d['J']:>9.6g}", flush=True)


#: The shipped examples --examples times: the README's main command first (its default problem).
EXAMPLES = [("main", "handstand/constrained.toml"), ("somersault", "somersault/somersault.toml"),
            ("giant circle", "giant-circle/giant.toml"), ("floating", "handstand/floating.toml"),
            ("back tuck", "back-tuck/back-tuck.toml"), ("flyaway", "flyaway/flyaway.toml")]


def end_to_end(tree, problem):
    """``ocframe solve PROBLEM --no-plots`` with the code of checkout ``tree``, in a fresh process
    started in an empty directory (so that nothing but PYTHONPATH picks the code): (wall seconds,
    CPU seconds of the process, solution.json, exit code)."""
    import resource
    import tempfile
    import time

    cli = "ocframe.cli" if (tree / "ocframe" / "cli.py").exists() else "ocframe._cli"  # c974614: _cli
    env = {**os.environ, "PYTHONPATH": f"{tree}{os.pathsep}{tree / 'plugins'}"}
    with tempfile.TemporaryDirectory() as out:
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.perf_counter()
        done = subprocess.run([sys.executable, "-c", f"import sys; from {cli} import main; sys.exit(main())",
                               "solve", str(problem), "--out", out, "--no-plots"],
                              capture_output=True, text=True, env=env, cwd=out)
        wall = time.perf_counter() - t0
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpu = after.ru_utime - before.ru_utime + after.ru_stime - before.ru_stime
        path = Path(out) / "solution.json"
        return wall, cpu, (json.loads(path.read_text()) if path.exists() else {}), done.returncode


def examples(baseline, problems, repeat, only, tree=ROOT):
    """The --examples table (see the module's docstring); each example solved once per tree first
    (the code cache filled), then ``repeat`` pairs, the baseline first in each."""
    import statistics

    trees = ([("base", Path(baseline).resolve())] if baseline else []) + [("now", Path(tree).resolve())]
    for tree in trees:
        print(f"{tree[0]}: {tree[1]} ({git_commit(tree[1])})")
    rows = [(name, Path(problems) / rel) for name, rel in EXAMPLES if not only or name in only]
    head = (f"{'problem':>12} " + (f"{'base s':>8} " if baseline else "") + f"{'now s':>8} "
            + (f"{'ratio':>6} " if baseline else "")
            + (f"{'base CPU s':>10} " if baseline else "") + f"{'now CPU s':>9} " + (f"{'CPU ratio':>9} " if baseline else "")
            + (f"{'base Ipopt s, it':>17} " if baseline else "")
            + f"{'now Ipopt s, it':>17} {'outside':>7} {'CPU outside':>11} " + (f"{'J base':>11} " if baseline else "")
            + f"{'J now':>11}" + (f" {'rel. dJ':>8}" if baseline else ""))
    print(head, flush=True)
    for name, problem in rows:
        for _, tree in trees:  # the code cache, and a first look at what each tree finds
            end_to_end(tree, problem)
        runs = {label: [] for label, _ in trees}
        for _ in range(repeat):
            for label, tree in trees:
                runs[label].append(end_to_end(tree, problem))
        med = {label: statistics.median(w for w, _, _, _ in r) for label, r in runs.items()}
        cpu = {label: statistics.median(c for _, c, _, _ in r) for label, r in runs.items()}
        last = {label: r[-1][2] for label, r in runs.items()}

        def ipopt(label):
            d = last[label]
            return f"{d.get('wall_time_s', float('nan')):.1f}, {d.get('iterations', '-')}"

        now = last["now"]
        nan = float("nan")
        share = statistics.median((w - d.get("wall_time_s", nan)) / w for w, _, d, _ in runs["now"])
        cpu_share = statistics.median((c - d.get("cpu_time_s", nan)) / c for _, c, d, _ in runs["now"])
        line = f"{name:>12} " + (f"{med['base']:>8.1f} " if baseline else "") + f"{med['now']:>8.1f} "
        if baseline:
            ratio = statistics.median(a[0] / b[0] for a, b in zip(runs["now"], runs["base"]))
            cpu_ratio = statistics.median(a[1] / b[1] for a, b in zip(runs["now"], runs["base"]))
            line += f"{ratio:>6.2f} {cpu['base']:>10.1f} {cpu['now']:>9.1f} {cpu_ratio:>9.2f} {ipopt('base'):>17} "
        else:
            line += f"{cpu['now']:>9.1f} "
        line += f"{ipopt('now'):>17} {share:>7.0%} {cpu_share:>11.0%} "
        if baseline:
            jb, jn = last["base"].get("J", nan), now.get("J", nan)
            line += f"{jb:>11.7g} {jn:>11.7g} {abs(jn - jb) / abs(jb):>8.1e}"
        else:
            line += f"{now.get('J', nan):>11.7g}"
        print(line, flush=True)


def git_commit(tree):
    out = subprocess.run(["git", "-C", str(tree), "log", "-1", "--format=%h"], capture_output=True, text=True)
    return out.stdout.strip() or "?"


def machine_line():
    """The CPU, its vector extensions (OpenBLAS picks its kernels by them, and the optima reached
    can depend on them: docs/benchmarks.md), the cores and Python."""
    model, flags = platform.processor() or "?", set()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name") and model == "?":
                model = line.split(":", 1)[1].strip()
            elif line.startswith("flags"):
                flags = set(line.split(":", 1)[1].split())
    except OSError:
        pass
    vector = "AVX-512" if "avx512f" in flags else "AVX2" if "avx2" in flags else "no AVX2"
    kernel = os.environ.get("OPENBLAS_CORETYPE")
    return (f"machine: {platform.machine()}, {model}, {vector}, {os.cpu_count()} cores"
            + (f", OPENBLAS_CORETYPE={kernel}" if kernel else "") + f"; python {platform.python_version()}")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--N", type=int, default=20)
    ap.add_argument("--mode", choices=("knots", "dense"), default="knots")
    ap.add_argument("--skills", action="store_true", help="time the giant circle, somersault, floating handstand")
    ap.add_argument("--phases", action="store_true", help="time the multi-phase skills: back tuck, flyaway")
    ap.add_argument("--main", action="store_true", help="time the README's main command end to end")
    ap.add_argument("--repeat", type=int, default=2, help="with --main or --examples: runs of each variant")
    ap.add_argument("--timing", action="store_true",
                    help="with --mode dense: Ipopt's own timing statistics of the knots-mode start and the rounds")
    ap.add_argument("--oracle", action="store_true",
                    help="with --mode dense: also one dense solve that knows the last round's points from the start")
    ap.add_argument("--examples", action="store_true", help="time every shipped example end to end")
    ap.add_argument("--baseline", help="with --examples: another checkout's tree to time alternately")
    ap.add_argument("--problems", default=str(ROOT / "examples"), help="with --examples: the examples' directory")
    ap.add_argument("--only", nargs="*", help="with --examples: these examples only (main, somersault, ...)")
    ap.add_argument("--tree", default=str(ROOT), help="with --examples: the checkout timed as 'now' (default: this one)")
    args = ap.parse_args()
    print(machine_line())
    if args.examples:
        examples(args.baseline, args.problems, args.repeat, args.only, args.tree)
        return
    if args.main:
        main_command(args.repeat)
        return
    if args.phases:
        phases()
        return
    if args.skills:
        for path, alpha in SKILLS[::2]:  # fill the code cache
            run(alpha, None, None, problem=path, overrides={"alpha": alpha, "N": 4})
        skills()
        return
    for problem in HANDSTANDS:  # fill the code cache
        run(1.0, 2, "exact", problem=problem)
    print(f"{'problem':>12} {'alpha':>6} {'hessian':>15} {'status':>10} {'iter':>5} {'wall s':>7} {'eval s':>7} "
          f"{'build s':>7} {'total s':>7} {'outside':>7} {'J':>8} {'J_s':>8} {'J_e':>8} {'viol':>7} {'cpu s':>7}"
          + (f" {'x knots':>7} {'x cpu':>6}" if args.mode == "dense" else ""))
    for problem in HANDSTANDS:
        for alpha in (1.0, 0.01):
            for hessian in (("exact", "limited-memory") if args.mode == "knots" else ("exact",)):
                r = run(alpha, args.N, hessian, args.mode, problem=problem, timing=args.timing, oracle=args.oracle)
                status = "optimal" if r["success"] else r["status"][:10]
                start = r["start"] or {}
                ratio = (f" {r['wall'] / start['wall_time_s']:>7.2f} {r['cpu'] / start['cpu_time_s']:>6.2f}"
                         if start.get("wall_time_s") and start.get("cpu_time_s") else "")
                print(f"{problem.stem:>12} {alpha:>6} {hessian:>15} {status:>10} {r['iterations']:>5} "
                      f"{r['wall']:>7.2f} {r['eval']:>7.2f} {r['build']:>7.2f} {r['total']:>7.2f} "
                      f"{outside(r):>7} {r['J']:>8.4g} "
                      f"{r['J_s']:>8.4g} {r['J_e']:>8.4g} {r['violation']:>7.1e} {r['cpu']:>7.2f}{ratio}", flush=True)
                if args.mode == "dense":
                    print(f"{'':>12} knots-mode start: {start.get('iterations', '-')} it, "
                          f"{start.get('wall_time_s', float('nan')):.2f} s "
                          f"({start.get('cpu_time_s', float('nan')):.2f} s CPU), "
                          f"J {start.get('J', float('nan')):.4g}; "
                          f"rounds (added points, iterations): "
                          f"{[(h['added_points'], h['iterations']) for h in r['rounds']]}; "
                          f"rounds x knots {rounds_ratio(r, start)}", flush=True)
                    if args.timing and r["ipopt_timing"]:
                        k = 1 if start.get("iterations") else 0  # the first log is the knots-mode start's
                        first, rest = r["ipopt_timing"][:k], r["ipopt_timing"][k:]
                        if first:
                            print(f"{'':>12} Ipopt, knots-mode start: {timing_line(first)}", flush=True)
                        print(f"{'':>12} Ipopt, dense rounds:     {timing_line(rest)}", flush=True)
                    o = r.get("oracle")
                    if o and start.get("wall_time_s"):
                        print(f"{'':>12} oracle, one cold solve with the last round's {o['points']} points: "
                              f"{o['iterations']} it, {o['wall']:.2f} s, J {o['J']:.4g}, violation "
                              f"{o['violation']:.1e}; x knots {1 + o['wall'] / start['wall_time_s']:.2f}", flush=True)


if __name__ == "__main__":
    main()
