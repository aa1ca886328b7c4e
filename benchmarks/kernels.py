"""Kernel independence: every shipped example and the README's main problem, each on its file's
defaults, solved under two or more OpenBLAS kernel sets that this CPU can run, and whether they
reach the same optimum (J within 1e-4 relative).

OpenBLAS (inside the Ipopt wheel's MUMPS) picks its kernels by the CPU; ``OPENBLAS_CORETYPE``
forces a set. An AVX-512 CPU runs SkylakeX and Haswell, an AVX2 one Haswell and Sandybridge (and
the older sets); forcing a set the CPU lacks ends the solve, which is reported and skipped. Each
solve runs in a fresh subprocess (benchmarks/solve.py's child); only iterations and optima are
compared, which the code cache does not change. This is a benchmark, not a test: the suite and CI keep the machine's own
kernels.

    python benchmarks/kernels.py [--kernels Haswell Sandybridge] [--only main back-tuck ...]
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from rounding import run  # noqa: E402  (a child solve under one kernel set)
from solve import ROOT, machine_line  # noqa: E402

EX = ROOT / "examples"
#: name -> problem file (each on its own defaults; "main" is what `ocframe solve` solves)
PROBLEMS = {
    "main": EX / "handstand" / "constrained.toml",
    "handstand-free": EX / "handstand" / "free.toml",
    "handstand-floating": EX / "handstand" / "floating.toml",
    "giant-circle": EX / "giant-circle" / "giant.toml",
    "somersault": EX / "somersault" / "somersault.toml",
    "flyaway": EX / "flyaway" / "flyaway.toml",
    "back-tuck": EX / "back-tuck" / "back-tuck.toml",
}
RTOL = 1e-4


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--kernels", nargs="+", default=["Haswell", "Sandybridge"])
    ap.add_argument("--only", nargs="+", choices=sorted(PROBLEMS), help="a subset of the problems")
    args = ap.parse_args()
    print(machine_line())
    names = args.only or list(PROBLEMS)
    print(f"{'problem':>20} " + " ".join(f"{k + ' it':>16} {k + ' J':>16}" for k in args.kernels)
          + f" {'rel. spread':>11}  verdict")
    for name in names:
        path = PROBLEMS[name]
        results = [run(path, {}, kernel) for kernel in args.kernels]
        cells, js = [], []
        for r in results:
            if r is None:
                cells.append(f"{'failed':>16} {'-':>16}")
                continue
            cells.append(f"{r['iterations']:>16} {r['J']:>16.7g}")
            if r["success"]:
                js.append(r["J"])
        spread = (max(js) - min(js)) / max(abs(max(js)), 1e-12) if len(js) > 1 else float("nan")
        verdict = ("same optimum" if len(js) == len(results) and spread <= RTOL else
                   "DIFFERENT optima" if len(js) > 1 else "not comparable (a solve failed)")
        print(f"{name:>20} " + " ".join(cells) + f" {spread:>11.1e}  {verdict}", flush=True)


if __name__ == "__main__":
    main()
