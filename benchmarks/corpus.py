"""The regression corpus (corpus/, docs/problems.md "The regression corpus"): every problem file of
corpus/ solved by ``ocframe solve`` in a process of its own under a time limit, its J and
iterations compared with corpus/expected.toml, and every bad file refused as a user would see it:
exit status 2, one line ``ocframe: error: <file>: ...`` naming the file, no traceback.

Verdicts: ``ok``; ``slow`` (more iterations than the budget, at most twice it: worth a look);
``FAIL`` (not an optimum, J off the expected beyond its tolerance, more than twice the budget, past
the time limit, or a bad file not refused in one line). tests/test_corpus.py runs the quick part
(``quick = true`` in expected.toml, and every bad file).

    python benchmarks/corpus.py [--quick] [--time-limit S] [FILE ...]
"""
from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
import time
import tomllib
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CORPUS = ROOT / "corpus"
#: J's default tolerance, relative (with an absolute floor for optima at zero).
RTOL, ATOL = 1e-4, 1e-8
#: A case fails when its iterations exceed this many times its budget.
BUDGET_FACTOR = 2.0
TIME_LIMIT = 300.0


@dataclass
class Case:
    file: str
    kind: str  # "solve" or "bad"
    J: float = math.nan
    budget: int = 0
    rtol: float = RTOL
    atol: float = ATOL
    quick: bool = False
    error: str = ""  # bad files: what the one-line message must say
    needs: str = ""  # a case solved first, its directory passed as --set start=DIR (a guess from it)
    known: str = ""  # a failure known and not fixed yet: reported, not counted


@dataclass
class Result:
    case: Case
    status: str
    J: float = math.nan
    iterations: int | None = None
    wall: float = 0.0
    verdict: str = ""
    detail: str = ""


def load_cases(root: Path = CORPUS) -> list[Case]:
    """corpus/expected.toml's cases, checked against the folder: a problem file with no entry, or an
    entry with no file, is an error (the corpus is the files and their answers together)."""
    data = tomllib.loads((root / "expected.toml").read_text())
    cases = [Case(name, "solve", **v) for name, v in data.get("solve", {}).items()]
    cases += [Case(name, "bad", quick=True, **v) for name, v in data.get("bad", {}).items()]
    listed = {c.file for c in cases}
    present = {p.name for p in root.glob("*.toml") if p.name != "expected.toml"}
    if present - listed or listed - present:
        raise SystemExit(f"corpus/expected.toml: files without an entry {sorted(present - listed)}, "
                         f"entries without a file {sorted(listed - present)}")
    return cases


def _command(path: Path, out: Path, start: Path | None = None):
    extra = ["--set", f'start="{start}"'] if start is not None else []
    return [sys.executable, "-m", "ocframe.cli", "solve", str(path), "--no-plots", "--out", str(out)] + extra


def run_case(case: Case, root: Path = CORPUS, time_limit: float = TIME_LIMIT) -> Result:
    """One case in a fresh process (the CLI, as a user runs it)."""
    env = dict(os.environ, OCFRAME_DEBUG="")
    with tempfile.TemporaryDirectory(prefix="ocframe-corpus-") as tmp:
        out = Path(tmp) / "out"
        start = None
        if case.needs:
            start = Path(tmp) / "start"
            subprocess.run(_command(root / case.needs, start), capture_output=True, timeout=time_limit, env=env, cwd=tmp)
        t0 = time.perf_counter()
        try:
            proc = subprocess.run(_command(root / case.file, out, start), capture_output=True, text=True,
                                  timeout=time_limit, env=env, cwd=tmp)
        except subprocess.TimeoutExpired:
            return Result(case, "timeout", wall=time.perf_counter() - t0, verdict="FAIL",
                          detail=f"no answer in {time_limit:g} s")
        wall = time.perf_counter() - t0
        if case.kind == "bad":
            return _judge_bad(case, proc, wall)
        sol = out / "solution.json"
        if not sol.exists():
            last = (proc.stderr.strip().splitlines() or ["(no output)"])[-1]
            return Result(case, f"exit {proc.returncode}", wall=wall, verdict="known" if case.known else "FAIL",
                          detail=case.known or last)
        d = json.loads(sol.read_text())
    res = Result(case, "optimal" if d["success"] else f"ipopt {d['status']}", J=float(d["objective"]),
                 iterations=int(d["iterations"]), wall=wall)
    return _judge_solve(res)


def _judge_solve(res: Result) -> Result:
    c = res.case
    if c.known:
        res.verdict, res.detail = "known", c.known
    elif res.status != "optimal":
        res.verdict, res.detail = "FAIL", "not an optimum"
    elif not abs(res.J - c.J) <= max(c.rtol * abs(c.J), c.atol):
        res.verdict, res.detail = "FAIL", f"J off by {abs(res.J - c.J):.3g} (tolerance {max(c.rtol * abs(c.J), c.atol):.3g})"
    elif res.iterations > BUDGET_FACTOR * c.budget:
        res.verdict, res.detail = "FAIL", f"{res.iterations} iterations, more than {BUDGET_FACTOR:g} x the budget"
    elif res.iterations > c.budget:
        res.verdict = "slow"
    else:
        res.verdict = "ok"
    return res


def _judge_bad(case: Case, proc, wall) -> Result:
    lines = proc.stderr.strip().splitlines()
    lines = [ln for ln in lines if not ln.startswith("solving ")]  # the CLI's own announcement
    msg = lines[-1] if lines else ""
    res = Result(case, f"exit {proc.returncode}", wall=wall, detail=msg)
    problems = []
    if proc.returncode != 2:
        problems.append(f"exit status {proc.returncode}, not 2")
    if "Traceback" in proc.stderr or "Traceback" in proc.stdout:
        problems.append("a traceback")
    if len(lines) != 1 or not msg.startswith("ocframe: error: "):
        problems.append(f"{len(lines)} lines of error")
    if case.file not in msg:
        problems.append("the message does not name the file")
    if case.error and case.error.lower() not in msg.lower():
        problems.append(f"the message does not say {case.error!r}")
    res.verdict = "FAIL" if problems else "ok"
    if problems:
        res.detail = "; ".join(problems) + f": {msg[:200]}"
    return res


def table(results) -> str:
    head = ("file", "status", "J", "expected", "iterations", "budget", "wall s", "verdict")
    rows = []
    for r in results:
        c = r.case
        bad = c.kind == "bad"
        rows.append((c.file, r.status, "" if math.isnan(r.J) else f"{r.J:.6g}",
                     "refused" if bad else f"{c.J:.6g}", "" if r.iterations is None else str(r.iterations),
                     "" if bad else str(c.budget), f"{r.wall:.1f}",
                     r.verdict + (f" ({r.detail})" if r.detail and r.verdict != "ok" else "")))
    widths = [max(len(h), *(len(row[i]) for row in rows)) for i, h in enumerate(head)] if rows else [len(h) for h in head]
    fmt = "| " + " | ".join(f"{{:<{w}}}" for w in widths) + " |"
    lines = [fmt.format(*head), "|" + "|".join("-" * (w + 2) for w in widths) + "|"]
    lines += [fmt.format(*row) for row in rows]
    return "\n".join(lines)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("files", nargs="*", help="corpus files to run (default: all)")
    p.add_argument("--quick", action="store_true", help="only the quick cases and the bad files")
    p.add_argument("--time-limit", type=float, default=TIME_LIMIT, help="seconds per case")
    args = p.parse_args(argv)
    cases = load_cases()
    if args.files:
        names = {Path(f).name for f in args.files}
        cases = [c for c in cases if c.file in names]
    if args.quick:
        cases = [c for c in cases if c.quick]
    results = []
    for c in cases:
        results.append(run_case(c, time_limit=args.time_limit))
        r = results[-1]
        print(f"  {c.file}: {r.status}, {r.verdict} ({r.wall:.1f} s)", file=sys.stderr)
    print(table(results))
    return 1 if any(r.verdict == "FAIL" for r in results) else 0


if __name__ == "__main__":
    sys.exit(main())
