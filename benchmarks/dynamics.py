"""Benchmark of the handstand dynamics: cold and warm derivation + compile, and evaluation speed.

    python benchmarks/dynamics.py

Cold: fresh subprocess, empty cache (a temporary OCFRAME_CACHE_DIR): load the 9-DOF model, derive
and compile the inverse-dynamics and root-wrench families with Jacobians and Hessians.  Warm: a fresh
subprocess on the same cache.  Imports (numpy, sympy) are timed separately from the work.
Targets on the 2-core reference machine: cold <= 5 s, warm <= 0.5 s, tau + Jacobian at 1000 points
<= 20 ms.
"""
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MODEL = ROOT / "examples" / "handstand" / "gymnast.toml"

CHILD = r"""
import json, sys, time
t0 = time.perf_counter()
import numpy
from ocframe import load_model
t1 = time.perf_counter()
m = load_model(sys.argv[1])
fams = [m.family("inverse_dynamics"), m.family("root_wrench")]
t2 = time.perf_counter()
print(json.dumps({"import_s": t1 - t0, "work_s": t2 - t1, "sympy_loaded": "sympy" in sys.modules,
                  "nnz": [[len(f.jac_rows), len(f.hess_rows)] for f in fams]}))
"""


def run_child(cache):
    env = dict(os.environ, OCFRAME_CACHE_DIR=cache, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    t = time.perf_counter()
    out = subprocess.run([sys.executable, "-c", CHILD, str(MODEL)], env=env, capture_output=True, text=True, check=True)
    res = json.loads(out.stdout)
    res["process_s"] = time.perf_counter() - t
    return res


def main():
    with tempfile.TemporaryDirectory() as cache:
        cold = run_child(cache)
        warm = min((run_child(cache) for _ in range(3)), key=lambda r: r["work_s"])
        os.environ["OCFRAME_CACHE_DIR"] = cache
        sys.path.insert(0, str(ROOT))
        import numpy as np

        from ocframe import load_model

        m = load_model(MODEL)
        fam = m.family("inverse_dynamics")
        z = np.random.default_rng(0).normal(size=(1000, 3 * m.n_dof))
        best = float("inf")
        for _ in range(20):
            t = time.perf_counter()
            fam.value(z)
            fam.jacobian(z)
            best = min(best, time.perf_counter() - t)
        hbest = float("inf")
        lam = np.ones((1000, m.n_dof))
        for _ in range(10):
            t = time.perf_counter()
            fam.hessian(z, lam)
            hbest = min(hbest, time.perf_counter() - t)

    print(f"handstand model: n_dof = {m.n_dof}; inverse dynamics jac/hess nnz = {cold['nnz'][0]}, "
          f"root wrench = {cold['nnz'][1]}")
    for label, r, target in (("cold", cold, 5.0), ("warm", warm, 0.5)):
        print(f"{label}: derive + compile {r['work_s']:.3f} s (target <= {target} s; imports {r['import_s']:.3f} s, "
              f"whole process {r['process_s']:.3f} s, sympy imported: {r['sympy_loaded']})")
    print(f"tau + Jacobian at 1000 points: {best * 1e3:.2f} ms (best of 20; target <= 20 ms)")
    print(f"lambda-Hessian at 1000 points: {hbest * 1e3:.2f} ms (best of 10)")


if __name__ == "__main__":
    main()
