"""Resolution study of the somersault (docs/somersault.md): the same local optimum solved at several
N, each warm-started from the saved N = 40 solution (dense mode refines each solve as usual), and
the angular momentum drift measured on the saved grid (50 points per element) and at the element
ends.

    python examples/somersault/resolution.py results/somersault-a1 10 20 40 80 160 [--set alpha=0.01]

One JSON line per N (J, T, iterations, wall time, both drifts, refinement rounds, largest violation).
"""
import json
import sys
import time
from pathlib import Path

import numpy as np

from ocframe import Solution, load_model, solve

HERE = Path(__file__).resolve().parent


def drift(H):
    return float((H.max() - H.min()) / np.abs(H).max())


def main(argv):
    start, rest = argv[0], argv[1:]
    overrides = {}
    Ns = []
    it = iter(rest)
    for a in it:
        if a == "--set":
            k, _, v = next(it).partition("=")
            overrides[k] = float(v)
        else:
            Ns.append(int(a))
    model = load_model(HERE / "gymnast-flight.toml")
    guess = Solution.load(start)
    rows = []
    for N in Ns:
        t0 = time.perf_counter()
        sol = solve(HERE / "somersault.toml", overrides={**overrides, "N": N}, guess=guess)
        wall = time.perf_counter() - t0
        grid = sol.trajectory()
        ends = sol.trajectory(np.asarray(sol.knots))
        Hg = model.momentum(grid["q"], grid["qd"])[:, 2]
        He = model.momentum(ends["q"], ends["qd"])[:, 2]
        refinement = sol.extra.get("refinement", [])
        row = {"N": N, "success": bool(sol.success), "J": sol.costs.get("J"), "T": sol.duration,
               "iterations": sol.iterations, "wall_s": round(wall, 2),
               "drift_grid": drift(Hg), "drift_element_ends": drift(He), "H": float(He.mean()),
               # re-solves of the dense refinement (rounds that added constraint points) and the
               # largest relative path-constraint violation on the saved grid at the end
               "refinement_rounds": sum(1 for r in refinement if r["added_points"]),
               "max_violation": max((v["relative"] for v in sol.violations.values()), default=0.0)}
        rows.append(row)
        print(json.dumps(row), flush=True)
    return rows


if __name__ == "__main__":
    main(sys.argv[1:])
