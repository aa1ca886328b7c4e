"""The ocframe command line: plugins, model, solve, sweep, plot, report, check (docs/cli.md)."""
from __future__ import annotations

import argparse
import shutil
import sys
import time
from pathlib import Path

from ocframe.core.errors import OcframeError
from ocframe.core.examples import examples_dir, list_examples, main_problem


def _progress(stream=None):
    """Ipopt's progress in one line, rewritten in place on a terminal."""
    # sys.stderr when called, not when this module was imported: a caller (pytest's capsys) may have
    # swapped it in between, and the stream bound then may since be closed.
    stream = stream if stream is not None else sys.stderr
    tty = stream.isatty()
    start = time.perf_counter()

    def show(it, obj, inf_pr, inf_du):
        line = (f"  iter {it:4d}  objective {obj: .6e}  inf_pr {inf_pr:8.2e}  inf_du {inf_du:8.2e}"
                f"  {time.perf_counter() - start:6.1f} s")
        if tty:
            stream.write("\r" + line)
            stream.flush()
        elif it % 25 == 0:
            stream.write(line + "\n")

    def done():
        if tty:
            stream.write("\n")

    show.done = done
    return show


def cmd_plugins(args):
    from ocframe.core.registry import describe

    rows = describe()
    width = max(len(r[1]) for r in rows) if rows else 10
    group = None
    for g, name, provider, desc in rows:
        if g != group:
            print(f"{g}:")
            group = g
        print(f"  {name:<{width}}  {desc}\n  {'':<{width}}  ({provider})")


def cmd_model(args):
    from ocframe.model.model import load_model

    print(load_model(args.file).summary())


def _print_solution(sol, out):
    print(f"status: {sol.status_msg} (Ipopt code {sol.status}); success: {sol.success}")
    if sol.status == 1:
        print("  NOT CONVERGED to the requested tolerance (Ipopt's acceptable level): the numbers below "
              "are those of its last iterate")
    elif not sol.success:
        print("  NOT AN OPTIMUM: the numbers below are those of Ipopt's last iterate")
    print(f"iterations {sol.iterations}, wall {sol.wall_time_s:.2f} s, CPU {sol.cpu_time_s:.2f} s "
          f"(evaluations {sol.eval_time_s:.2f} s, "
          f"build {sol.build_time_s:.2f} s)")
    if sol.phases:
        print(f"  {'duration':<16} {sol.duration:.6g} s in {len(sol.phases)} phases")
        for k, v in sol.costs.items():
            print(f"  {k:<16} {v:.6g}  (all phases)")
        for ph in sol.phases:
            info = ph.extra["phase"]
            start = "start" if info["transition"] == "start" else f"{info['transition']} transition"
            print(f"phase {info['name']}: {info['start']:.4g} -> {info['start'] + ph.duration:.4g} s ({start})")
            if info.get("impulse"):
                print("  impulse " + ", ".join(f"{k} {v:.4g} N s" for k, v in info["impulse"].items()))
            _print_body(ph, "  ")
    else:
        _print_body(sol, "")
    mesh = sol.extra.get("mesh_refinement")
    if mesh:
        target = sol.extra.get("mesh_target", {})
        ring_tol = target.get("ringing_tol")
        verdict = ("" if not target else f" (target {target['residual_tol']:.3g}"
                   + (f", ringing {ring_tol:.3g} N" if ring_tol and mesh[0].get("max_ringing") else "") + ": "
                   + ("reached" if target["reached"] else _not_reached(target)) + ")")
        ring = (f", ringing {mesh[0]['max_ringing']:.3g} -> {mesh[-1]['max_ringing']:.3g} N"
                if mesh[0].get("max_ringing") else "")
        print(f"  mesh refinement: {mesh[0]['elements']} -> {mesh[-1]['elements']} elements, largest "
              f"equations-of-motion residual {mesh[0]['max_residual']:.3g} -> {mesh[-1]['max_residual']:.3g}"
              f"{ring}" + verdict)
    elif sol.extra.get("mesh_target", {}).get("reason"):  # residual_tol "auto" without a scale
        print(f"  mesh refinement: off ({sol.extra['mesh_target']['reason']})")
    for w in sol.extra.get("warnings", []) or []:
        print(f"  WARNING: {w}")
    print(f"written to {out}/")


def _not_reached(target):
    if target["max_residual"] <= target["residual_tol"] and target.get("ringing_stalled"):
        return (f"ringing NOT reached in {target['ringing_stalled']} elements that splitting did not quiet: the "
                "force jumps there, or the torques chatter")
    return f"NOT reached in {target['rounds']} rounds; raise [solver] mesh_rounds or N"


def _print_body(sol, pre):
    """Duration, costs, violations and physics of one solution (or one phase of it)."""
    if sol.extra.get("duration_bounds"):
        lo, hi = sol.extra["duration_bounds"]
        print(f"{pre}  {'duration':<16} {sol.duration:.6g} s (free in [{lo:g}, {hi:g}])")
    for k, v in sol.costs.items():
        print(f"{pre}  {k:<16} {v:.6g}")
    print(f"{pre}  {'initial KE':<16} {sol.initial_kinetic_energy:.6g} J")
    for k, v in sol.extra.items():
        if isinstance(v, (int, float)):
            print(f"{pre}  {k:<16} {v:.6g}")
    if sol.violations:
        from ocframe.solver.reading import describe_violation

        print(f"{pre}  largest violation of each path constraint on the saved grid (50 points per subinterval):")
        for name, v in sol.violations.items():
            if "value" in v:
                print(f"{pre}    {describe_violation(name, v)}")
            else:
                print(f"{pre}    {name}: {v.get('relative', 0):.2e} relative")
    if isinstance(sol.extra.get("physics"), dict):
        from ocframe.model.physics import summary_lines

        for line in summary_lines(sol.extra["physics"]):
            print(f"{pre}  {line}")


def cmd_solve(args):
    from ocframe.problem.files import load_problem
    from ocframe.problem.problem import parse_overrides
    from ocframe.solver.driver import solve

    path = Path(args.problem) if args.problem else main_problem()
    if not path.exists():
        raise OcframeError(f"problem file {path} does not exist")
    overrides = parse_overrides(args.set)
    problem = load_problem(path, overrides)
    out = Path(args.out or Path("results") / problem.name)
    try:  # before the solve: a bad --out must not cost the result
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OcframeError(f"--out {out}: cannot create the output directory ({exc.strerror}); "
                           "give a directory path that can be created") from None
    from ocframe.sweep.multistart import solve_starts, starts_options, summary_line

    count, _, _ = starts_options(problem, args.starts)
    if args.scheduler and count < 2:
        raise OcframeError(f"--scheduler {args.scheduler}: runs the starts of a solve with --starts K >= 2 "
                           "(or [starts] count); one start solves in this process")
    print(f"solving {path} -> {out}/", file=sys.stderr)
    # With several starts the cores are theirs: the figure workers start after them.
    workers = None if args.no_plots or count > 1 else figure_workers(getattr(problem, "model_path", None))
    try:
        if count > 1:
            sol = solve_starts(path, overrides, count, scheduler=args.scheduler,
                               starts_dir=out / "starts")
            workers = None if args.no_plots else figure_workers(getattr(problem, "model_path", None))
        else:
            progress = _progress()
            sol = solve(problem, progress=progress)
            progress.done()
        sol.save(out)
        if not args.no_plots:
            draw_figures(out, workers)
        if args.report:
            from ocframe.reports.html import write_report

            print(f"report: {write_report(out, problem_file=path)}", file=sys.stderr)
    finally:
        # Waited for: left running (wait=False), the pool's manager thread can close its wake-up
        # pipe just as the interpreter's exit hook writes to it (Python 3.11 checks the pipe without
        # a lock; later versions lock it, CPython gh-125451), and `ocframe solve` ended with
        # "OSError: [Errno 9] Bad file descriptor" once in three README main commands. The
        # workers are idle by now: joining them takes milliseconds.
        if workers is not None:
            workers.shutdown(wait=True, cancel_futures=True)
    _print_solution(sol, out)
    if "starts" in sol.extra and count > 1:
        print(f"starts: {summary_line(sol.extra['starts'])}")
    return 0 if sol.success else 1


# The figures of `ocframe solve` are drawn by two worker processes started with the solve: on the
# other core, while Ipopt runs, they import matplotlib and load the model's kinematics, then each
# draws its share, so that the figures cost little after the solve (docs/benchmarks.md).
#: The workers' shares of plot_solution's figures (about equal times on the handstand).
FIGURE_SHARES = (("torques", "contact", "forces"), ("optima", "stick", "gif"))


def figure_workers(model_path):
    """The pool of figure workers, warming up; None on a single core, where they would slow the solve."""
    import os

    if (os.cpu_count() or 1) < 2:  # the count the sweeps and the C builds go by
        return None
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    # Forked, not spawned: a spawned process runs the caller's main module again, and a script that
    # calls main() without an `if __name__ == "__main__"` guard would solve once more in each.
    method = "fork" if "fork" in multiprocessing.get_all_start_methods() else "spawn"
    pool = ProcessPoolExecutor(len(FIGURE_SHARES), mp_context=multiprocessing.get_context(method),
                               initializer=_warm_figures, initargs=(model_path and str(model_path),))
    for _ in FIGURE_SHARES:  # the pool starts a process per task submitted: both, now
        pool.submit(int)
    return pool


def _warm_figures(model_path):
    import signal

    import numpy as np

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the solve's (it returns what it has)
    import ocframe.reports.plots as plots
    from ocframe.reports.common import load_model_quietly

    model = load_model_quietly(model_path)
    if model is not None:
        plots.stick_segments(model, np.zeros((1, len(model.joint_names))))


def _share(out, figures=None):
    """plot_solution by way of this module: submitted to the workers by reference, plot_solution
    itself would have this process import matplotlib, the workers' job."""
    from ocframe.reports.plots import FIGURES, plot_solution

    return plot_solution(out, figures=figures or FIGURES)


def draw_figures(out, workers):
    """The saved solution's figures, by the workers (in this process if there are none or they broke)."""
    from concurrent.futures.process import BrokenProcessPool

    if workers is not None:
        try:
            return [p for f in [workers.submit(_share, out, s) for s in FIGURE_SHARES] for p in f.result()]
        except BrokenProcessPool:
            pass
    return _share(out)


def cmd_examples(args):
    root = examples_dir()
    if args.copy:
        dest = Path(args.copy)
        if dest.exists() and any(dest.iterdir()):
            raise OcframeError(f"--copy {dest}: the directory is not empty; give a new or empty directory")
        shutil.copytree(root, dest, dirs_exist_ok=True, ignore=shutil.ignore_patterns("__pycache__", "__init__.py"))
        print(f"copied the examples to {dest}/ (solve one with: ocframe solve {dest}/handstand/free.toml)")
        return 0
    print(f"examples in {root}/  (copy them to edit: ocframe examples --copy DIR)")
    for path in list_examples():
        print(f"  {path.relative_to(root)}")
    return 0


def cmd_check(args):
    from ocframe.analysis.checks import run_checks

    return run_checks(Path(args.dir))


def cmd_plot(args):
    from ocframe.reports.plots import plot_solution

    for f in plot_solution(Path(args.dir), gif=not args.no_gif):
        print(f)


def cmd_report(args):
    from ocframe.reports.html import report

    if args.problem and not Path(args.problem).is_file():
        raise OcframeError(f"--problem {args.problem}: no such file; give the problem file the solution was solved from")
    print(report(Path(args.dir), problem_file=args.problem))


def cmd_sweep(args):
    from ocframe.sweep.runner import run_sweep

    return run_sweep(Path(args.sweep), Path(args.out) if args.out else None, workers=args.workers,
                     scheduler=args.scheduler, tries=args.tries, time_limit=args.time_limit,
                     connect_timeout=args.connect_timeout)


DESCRIPTION = """\
ocframe: optimal control of planar multibody movement, gymnastic skills first.

A model file describes the body (a tree of rigid links), a problem file the movement to find
(its cost, constraints and duration); ocframe builds the discretized problem and solves it with
Ipopt. Run 'ocframe solve' with no argument for the reference example, the raising phase of a
floor handstand."""

EPILOG = """\
examples:
  ocframe solve                                     the constrained handstand, alpha = 0.01, N = 20
  ocframe solve examples/handstand/free.toml --set alpha=0.05 --set N=10 --out results/free
  ocframe sweep examples/handstand/table2.toml --out results/table2
  ocframe check results/free

'ocframe COMMAND --help' describes one command."""


def build_parser() -> argparse.ArgumentParser:
    """The command line's parser (docs/cli.md is tested against it)."""
    from ocframe import __version__

    p = argparse.ArgumentParser(prog="ocframe", description=DESCRIPTION, epilog=EPILOG,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--version", action="version", version=f"ocframe {__version__}")
    sub = p.add_subparsers(dest="cmd", required=True, metavar="COMMAND", help="the command to run")
    s = sub.add_parser("plugins", help="list every installed plugin",
                       description="List every installed plugin (parameterizations, costs, constraints, "
                                   "checkers) with its provider and a one-line description.")
    s.set_defaults(fn=cmd_plugins)
    s = sub.add_parser("model", help="print a model's tree, masses and equation sizes",
                       description="Read a model file and print its tree of links, masses and the sizes "
                                   "of its equations of motion.")
    s.add_argument("file", help="the model file (TOML), e.g. examples/handstand/gymnast.toml")
    s.set_defaults(fn=cmd_model)
    s = sub.add_parser("solve", help="solve a problem file (default: the constrained handstand)",
                       description="Solve one problem file and save solution.json, trajectory.csv and "
                                   "figures in the output directory.")
    s.add_argument("problem", nargs="?", help="the problem file (TOML); without it, the constrained "
                                              "handstand (handstand/constrained.toml of ocframe examples)")
    s.add_argument("--set", action="append", metavar="NAME=VALUE",
                   help="change one value of the problem's [parameters], e.g. --set alpha=0.05; repeat "
                        "for several")
    s.add_argument("--out", help="output directory (default results/<problem name>)")
    s.add_argument("--no-plots", action="store_true", help="save the solution without drawing its figures")
    s.add_argument("--starts", type=int, metavar="K",
                   help="solve from K starts side by side (the file's guess and K - 1 perturbed ones, one process "
                        "per core) and keep the best; overrides [starts] count; default 1 (one solve)")
    s.add_argument("--scheduler", metavar="ADDRESS",
                   help="with --starts K >= 2: run the starts on the Dask scheduler at ADDRESS (tcp://host:8786), "
                        "or 'local' for a LocalCluster on this machine; default a local process pool")
    s.add_argument("--report", action="store_true",
                   help="also write report.html, the interactive report (ocframe report), after solving")
    s.set_defaults(fn=cmd_solve)
    s = sub.add_parser("sweep", help="solve a grid of parameter values",
                       description="Solve a problem file at every point of a grid of its [parameters] "
                                   "(a sweep file, docs/sweeps.md) and tabulate the results, on a local "
                                   "process pool or a Dask cluster.")
    s.add_argument("sweep", help="the sweep file (TOML), e.g. examples/handstand/table2.toml")
    s.add_argument("--out", help="output directory (default results/<sweep name>)")
    s.add_argument("--workers", type=int, default=None,
                   help="local processes (the pool, or the LocalCluster of --scheduler local); default: one per core")
    s.add_argument("--scheduler", metavar="ADDRESS",
                   help="run the starts on the Dask scheduler at ADDRESS (tcp://host:8786), or 'local' for a "
                        "LocalCluster on this machine; default: a local process pool")
    s.add_argument("--tries", type=int, default=3,
                   help="with --scheduler local: solves of one start on workers that die before it is recorded "
                        "as failed (a running scheduler keeps its own allowed-failures)")
    s.add_argument("--time-limit", type=float, metavar="SECONDS",
                   help="stop a start after this long and record it as failed (overrides [starts] time_limit)")
    s.add_argument("--connect-timeout", type=float, default=10.0, metavar="SECONDS",
                   help="how long to try reaching --scheduler ADDRESS")
    s.set_defaults(fn=cmd_sweep)
    s = sub.add_parser("plot", help="figures of a saved solution",
                       description="Draw the figures of a saved solution (a directory written by "
                                   "ocframe solve) and print their paths.")
    s.add_argument("dir", help="the solution's directory (with solution.json and trajectory.csv)")
    s.add_argument("--no-gif", action="store_true", help="skip the animation (the slowest figure)")
    s.set_defaults(fn=cmd_plot)
    s = sub.add_parser("report", help="the interactive HTML report of a saved solution or a sweep",
                       description="Write report.html into a saved solution's directory: one self-contained "
                                   "page (it opens offline in any browser) with the stick figure animated "
                                   "under a time slider, the joint angles, torques, contact forces and power "
                                   "on the same cursor, and the costs, violations and physics report as "
                                   "tables. For a sweep directory: every point's report and index.html, "
                                   "which links them and maps the local optima. Prints the page's path.")
    s.add_argument("dir", help="the solution's directory (written by ocframe solve), or a sweep's (by ocframe sweep)")
    s.add_argument("--problem", metavar="FILE",
                   help="the problem file to show in the report (default: the .toml file in DIR, if there is one)")
    s.set_defaults(fn=cmd_report)
    s = sub.add_parser("check", help="run every checker on a saved solution",
                       description="Run every installed checker (the physics report, the PMP bang-off-bang "
                                   "report) on a saved solution.")
    s.add_argument("dir", help="the solution's directory (with solution.json and trajectory.csv)")
    s.set_defaults(fn=cmd_check)
    s = sub.add_parser("examples", help="list the shipped example problems, or copy them",
                       description="List the example problem files installed with ocframe (the folder "
                                   "they are in, then one per line), or copy them all to a directory "
                                   "to edit and solve.")
    s.add_argument("--copy", metavar="DIR", help="copy every example to DIR (new or empty)")
    s.set_defaults(fn=cmd_examples)
    return p


#: Set (to anything but "" or "0"), a failure that is not an OcframeError shows its traceback.
DEBUG_ENV = "OCFRAME_DEBUG"


def _subject(args):
    """The file a command works on, as its errors name it."""
    for key in ("problem", "sweep", "dir", "file"):
        value = getattr(args, key, None)
        if value:
            return Path(value).name
    return main_problem().name if getattr(args, "cmd", None) == "solve" else None


def _origin(exc):
    """The innermost frame of ocframe or a plugin that the exception passed through: where it failed."""
    import traceback

    frames = [f for f in traceback.extract_tb(exc.__traceback__) if "site-packages" not in f.filename
              and "/lib/python" not in f.filename]
    if not frames:
        return "a library"
    f = frames[-1]
    return f"{Path(f.filename).name}:{f.lineno} ({f.name})"


def _one_line(text):
    return " ".join(str(text).split())


def _no_collection_at_exit():
    """At the process's exit, no last walk of its objects by the cyclic garbage collector: after
    a solve the heap holds the models of every round, millions of Pyomo objects in reference
    cycles, and freeing them one by one as the interpreter shuts down took about a second of CPU,
    a tenth of a short solve (docs/benchmarks.md). gc.freeze() at exit leaves them to the
    operating system; atexit handlers and the flushing of files still run."""
    global _EXIT_REGISTERED
    if not _EXIT_REGISTERED:
        import atexit
        import gc

        atexit.register(gc.freeze)
        _EXIT_REGISTERED = True


_EXIT_REGISTERED = False


def main(argv=None):
    import logging
    import os

    _no_collection_at_exit()
    p = build_parser()
    args = p.parse_args(argv)
    debug = os.environ.get(DEBUG_ENV, "") not in ("", "0")
    subject = _subject(args)
    # Pyomo logs a failing rule as an ERROR of several lines before it raises: the exception is
    # what gets reported, in one line.
    pyomo_log = logging.getLogger("pyomo.core")
    level = pyomo_log.level
    if not debug:
        pyomo_log.setLevel(logging.CRITICAL)
    try:
        return args.fn(args) or 0
    except OcframeError as exc:
        msg = _one_line(exc)
        # an error of a command-line option names the option, not the file
        if subject and subject not in msg and not msg.startswith("--"):
            msg = f"{subject}: {msg}"
        print(f"ocframe: error: {msg}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("ocframe: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # a failure ocframe did not foresee: a bug, but the user's input is what set it off
        if debug:
            raise
        print(f"ocframe: error: {subject + ': ' if subject else ''}{args.cmd} failed in {_origin(exc)}: "
              f"{type(exc).__name__}: {_one_line(exc)[:300]}; this input is not handled by ocframe (a bug): "
              f"check the file against docs/problems.md, and rerun with {DEBUG_ENV}=1 for the traceback to "
              "report", file=sys.stderr)
        return 2
    finally:
        pyomo_log.setLevel(level)


if __name__ == "__main__":
    sys.exit(main())
