"""Convergence of collocation's schemes: Hermite-Simpson against Radau of degree 2, 3, 4 on the
somersault flight (examples/somersault/somersault.toml, free flight time) and the giant circle
(examples/giant-circle/giant.toml), each on its file's defaults but N, at about equal numbers of
collocation points (HS 2N + 1, Radau dN + 1: the size of the NLP).

Per solve: the largest equations-of-motion residual on the saved grid (``physics.eom_residual``,
50 samples per element along the interpolants), the flight's angular-momentum drift about the
centre of mass on that grid (``physics.flight``) and at the element ends, J, Ipopt's iterations
(dense-mode rounds included), Ipopt's wall time and the whole ``solve()``'s. Each solve runs in a
subprocess of its own, with a code cache of this script's (a first solve of a shape compiles
its families: "total s" counts that, "ipopt s" does not).

    python benchmarks/convergence.py [--problems somersault giant] [--points 31 61 121] [--out table.md]
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PROBLEMS = {"somersault": ROOT / "examples" / "somersault" / "somersault.toml",
            "giant": ROOT / "examples" / "giant-circle" / "giant.toml"}
SCHEMES = [("hermite-simpson", None), ("radau", 2), ("radau", 3), ("radau", 4)]

CHILD = """
import json, sys, time
import numpy as np
from ocframe import load_model, solve
from ocframe.problem.files import load_problem
path, scheme, degree, N = sys.argv[1], sys.argv[2], json.loads(sys.argv[3]), int(sys.argv[4])
p = load_problem(path, {"N": N})
p.parameterization.options["scheme"] = scheme
if degree is not None:
    p.parameterization.options["degree"] = degree
t0 = time.perf_counter()
sol = solve(p)
total = time.perf_counter() - t0
phys = sol.extra["physics"]
out = {"status": sol.status, "J": sol.objective, "iterations": sol.iterations, "ipopt_s": sol.wall_time_s,
       "total_s": total, "eom_max": phys["eom_residual"]["max"], "eom_unit": phys["eom_residual"].get("unit"),
       "eom_relative": phys["eom_residual"].get("relative"), "T": sol.duration,
       "points": sol.parameterization.get("n_collocation_points")}
if phys.get("flight"):
    out["drift_grid"] = max(f["angular_momentum"]["relative_drift"] for f in phys["flight"])
    tr = sol.trajectory(np.asarray(sol.knots, float))
    H = load_model(p.model_path).momentum(tr["q"], tr["qd"])[:, 2]
    out["drift_ends"] = float(np.ptp(H) / np.abs(H).max())
print("RESULT " + json.dumps(out))
"""


def elements(scheme, degree, points):
    """N for about ``points`` collocation points."""
    per = 2 if scheme == "hermite-simpson" else degree
    return max(1, round((points - 1) / per))


def run(problem, scheme, degree, N, env):
    t0 = time.perf_counter()
    r = subprocess.run([sys.executable, "-c", CHILD, str(PROBLEMS[problem]), scheme, json.dumps(degree), str(N)],
                       check=False, capture_output=True, text=True, env=env, cwd=ROOT)
    line = next((x for x in r.stdout.splitlines() if x.startswith("RESULT ")), None)
    if line is None:
        return {"error": (r.stderr or r.stdout).strip().splitlines()[-1:], "total_s": time.perf_counter() - t0}
    return json.loads(line[len("RESULT "):])


def fmt(v, spec):
    return "-" if v is None else format(v, spec)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--problems", nargs="+", default=list(PROBLEMS), choices=list(PROBLEMS))
    ap.add_argument("--points", nargs="+", type=int, default=[31, 61, 121])
    ap.add_argument("--schemes", nargs="+", default=None, help="e.g. hermite-simpson radau:3")
    ap.add_argument("--out", type=Path, default=None, help="also append the table (markdown) to this file")
    args = ap.parse_args()
    schemes = SCHEMES if not args.schemes else [
        (s.split(":")[0], int(s.split(":")[1]) if ":" in s else (3 if s == "radau" else None)) for s in args.schemes]
    env = {**os.environ, "OCFRAME_CACHE_DIR": os.environ.get("OCFRAME_CACHE_DIR", "/tmp/ocframe-convergence-cache")}
    head = ("| problem | scheme | N | points | status | J | iterations | ipopt s | total s | max EoM residual | "
            "H drift (grid) | H drift (ends) |")
    lines = [head, "|" + "---|" * (head.count("|") - 1)]
    print("\n".join(lines), flush=True)
    for problem in args.problems:
        for points in args.points:
            for scheme, degree in schemes:
                N = elements(scheme, degree, points)
                r = run(problem, scheme, degree, N, env)
                name = scheme if degree is None else f"{scheme} d={degree}"
                if "error" in r:
                    row = f"| {problem} | {name} | {N} | - | error: {r['error']} | | | | {r['total_s']:.1f} | | | |"
                else:
                    res = f"{r['eom_max']:.3g} {r['eom_unit'] or ''}".strip()
                    row = (f"| {problem} | {name} | {N} | {r['points']} | {r['status']} | {r['J']:.6g} | "
                           f"{r['iterations']} | {r['ipopt_s']:.1f} | {r['total_s']:.1f} | {res} | "
                           f"{fmt(r.get('drift_grid'), '.2e')} | {fmt(r.get('drift_ends'), '.2e')} |")
                print(row, flush=True)
                lines.append(row)
    if args.out:
        with open(args.out, "a") as f:
            f.write("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
