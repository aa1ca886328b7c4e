"""Rounding benchmark: one problem solved under each of OpenBLAS's x86 kernel sets.

The optimum Ipopt reaches on the handstand, and the iterations it takes, depend on the rounding of
the BLAS kernels that OpenBLAS (inside the Ipopt wheel's MUMPS) picks for the CPU: the problem has
many nearby local optima, and a difference in the last bit early on sends Ipopt down another path.
So a change measured on one machine, once, may only have drawn another path. This script draws
several on one machine: each solve runs in a fresh subprocess with ``OPENBLAS_CORETYPE`` forcing
one kernel set (after a warm-up solve has filled the code cache), and prints each solve's
iterations, Ipopt wall time, J and largest violation, then their spread. Compare a change by the
median and the spread over the same kernel sets, not by one solve.

    python benchmarks/rounding.py [PROBLEM.toml] [--set alpha=0.01 ...] [--kernels Haswell Nehalem ...]

The default problem is the README's main command's (examples/handstand/constrained.toml on its
defaults). A kernel set the CPU cannot run (Haswell needs AVX2) ends its subprocess; it is
reported and skipped; OpenBLAS does not refuse a name it does not know, it falls back to kernels of
its own choice. On a CPU that is not x86-64 the names differ (OpenBLAS's TargetList.txt).
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from solve import CHILD, ROOT  # noqa: E402  (the same child solve as benchmarks/solve.py)

from ocframe.problem.problem import parse_overrides  # noqa: E402  (what `ocframe solve --set` reads)

KERNELS = ["Haswell", "Sandybridge", "Nehalem", "Prescott", "Core2", "Barcelona", "Penryn", "Atom"]


def run(problem, overrides, kernel=None):
    env = dict(os.environ)
    if kernel is not None:
        env["OPENBLAS_CORETYPE"] = kernel
    out = subprocess.run([sys.executable, "-c", CHILD, str(problem), json.dumps(overrides)],
                         capture_output=True, text=True, env=env)
    if out.returncode != 0:
        return None
    return json.loads(out.stdout.strip().splitlines()[-1])


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("problem", nargs="?", default=str(ROOT / "examples" / "handstand" / "constrained.toml"))
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="a [parameters] value")
    ap.add_argument("--kernels", nargs="+", default=KERNELS)
    args = ap.parse_args()
    over = parse_overrides(args.set)
    print(f"machine: {platform.machine()}, {platform.processor() or '?'}; python {platform.python_version()}")
    print(f"problem: {args.problem} {over or ''}")
    run(args.problem, {**over, "N": 2})  # fill the code cache
    print(f"{'kernels':>12} {'status':>10} {'iter':>5} {'wall s':>7} {'J':>10} {'viol':>8}  "
          "dense mode: knots-mode start, rounds (added points, iterations)")
    done = []
    for kernel in args.kernels:
        r = run(args.problem, over, kernel)
        if r is None:
            print(f"{kernel:>12} {'failed':>10}  (this CPU cannot run these kernels, or the solve raised)")
            continue
        done.append(r)
        start = r["start"]
        dense = "" if start is None else (f"{start['iterations']} it, J {start['J']:.5g}; "
                                          f"{[(h['added_points'], h['iterations']) for h in r['rounds']]}")
        print(f"{kernel:>12} {'optimal' if r['success'] else r['status'][:10]:>10} {r['iterations']:>5} "
              f"{r['wall']:>7.2f} {r['J']:>10.6g} {r['violation']:>8.1e}  {dense}", flush=True)
    if len(done) > 1:
        its, walls, js = ([r[k] for r in done] for k in ("iterations", "wall", "J"))
        print(f"{len(done)} kernel sets: iterations {min(its)}-{max(its)} (median {statistics.median(its):g}), "
              f"Ipopt wall {min(walls):.1f}-{max(walls):.1f} s (median {statistics.median(walls):.1f}), "
              f"J {min(js):.6g}-{max(js):.6g} (median {statistics.median(js):.6g}); "
              f"{len({round(j, 4) for j in js})} distinct optima to 1e-4")


if __name__ == "__main__":
    main()
