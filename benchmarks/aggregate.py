"""Experiment: dense mode by constraint aggregation instead of constraint points.

Dense mode's rounds hold each path constraint at many time points, and every such row enlarges
Ipopt's KKT system (docs/handstand.md, "What dense mode costs"). This script measures the
alternative: after the knots-mode solve, solve the same knots-mode NLP once more with, per held
(row, side, subinterval), one Kreisselmeier-Steinhauser row

    KS = -(1/rho) log sum_j exp(-rho g_j) >= 0

over the subinterval's grid points (the 50 per subinterval that the checks use, less the knots,
which the knots-mode rows hold already). g_j is the row's slack at point j relative to the row's
excursion over the grid at the start, with the torques replaced by the inverse dynamics, so a
subinterval adds one row per held row instead of one per point. KS <= min_j g_j, so KS >= 0 holds
every grid point of the subinterval, a little conservatively (by at most log(50) / rho of the
excursion).

The rows are held on the subintervals where the knots-mode optimum violates a row or runs within
``--margin`` of its bound (as dense mode holds its points), except the first and last subinterval:
there the boundary conditions hold some rows at their bounds (the final knees at 0 deg, the end of
their range, with q' = q'' = 0), which no conservative aggregate can satisfy -- with them included
(``--keep-ends``) Ipopt ends at a point of local infeasibility. So this is not a complete dense
solve: its "largest violation" is what the end subintervals and the rows not yet held leave, and a
refinement round would still have to follow. What it measures is the part that matters here: the
iterations of one aggregated solve from the knots-mode optimum and their KKT cost, against the
knots-mode solve's.

The aggregate rows are evaluated by this script in NumPy (slowly: its evaluation times say nothing);
Ipopt's own timing statistics give the KKT (primal-dual system) seconds.

    python benchmarks/aggregate.py [free|constrained] [ALPHA] [--rho 1000] [--margin 0.05] [--keep-ends]
"""
from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import scipy.sparse as sps
import sympy as sp
from ocframe_std.spline_c3 import _bspline
from pyomo.contrib.pynumero.interfaces.cyipopt_interface import CyIpoptNLP

from ocframe import build, load_problem
from ocframe.codegen import compile_family
from ocframe.results.solution import SAMPLES_PER_INTERVAL
from ocframe.solver.ipopt import DEFAULT_IPOPT, solve_built
from ocframe.solver.nlp import OcframeNLP
from ocframe.solver.nlp_inputs import Scatter as _Scatter
from ocframe.solver.reading import read_solution
from ocframe.solver.refine import held_pieces
from ocframe.transcription.pointwise import as_rows, used_inputs

sys.path.insert(0, str(Path(__file__).resolve().parent))
from solve import ROOT, ipopt_timing  # noqa: E402  (benchmarks/solve.py's reader of Ipopt's timing log)


def timed(problem):
    """Ipopt options that write a log with Ipopt's timing statistics; returns (options, log path)."""
    log = tempfile.mkstemp(suffix=".ipopt.log")[1]
    return {**problem.solver.get("ipopt", {}), "output_file": log, "file_print_level": 5,
            "print_timing_statistics": "yes"}, log


def pieces_of(tr, col, m, n):
    """Per subinterval: its grid times (knots left out), the map A (P, 3n, 5n) from the 5 live
    B-spline coefficients of each joint to (q, q', q''), and those coefficients' NLP columns."""
    N, T = len(tr.knots) - 1, float(tr.knots[-1])
    bs = _bspline(N, T)
    out = []
    for k in range(N):
        t = np.linspace(tr.knots[k], tr.knots[k + 1], SAMPLES_PER_INTERVAL, endpoint=False)[1:]
        B = [bs(t), bs.derivative(1)(t), bs.derivative(2)(t)]
        assert all(np.abs(np.delete(Bd, range(k, k + 5), axis=1)).max() < 1e-12 for Bd in B)
        A = np.zeros((len(t), 3 * n, 5 * n))
        for d in range(3):
            for i in range(n):
                A[:, d * n + i, i * 5:(i + 1) * 5] = B[d][:, k:k + 5]
        out.append((t, A, np.array([col[id(m.coef[i, k + j])] for i in range(n) for j in range(5)])))
    return out


class Aggregated:
    """The knots-mode NLP ``base`` plus one KS row per (family, row, side, bound, scale, piece)."""

    def __init__(self, base, families, ks, pieces, rho):
        self.base, self.families, self.ks, self.pieces, self.rho = base, families, ks, pieces, rho
        self.mb, self.n = base.n_constraints(), base.n_primals()
        self.nl = pieces[0][1].shape[2]
        self._x, self._y, self._sig, self._cache = base.init_primals(), np.zeros(self.mb + len(ks)), 1.0, None
        jb = base.evaluate_jacobian()
        self._jr = np.concatenate([jb.row, np.repeat(self.mb + np.arange(len(ks)), self.nl)])
        self._jc = np.concatenate([jb.col] + [pieces[k][2] for *_, k in ks])
        base.set_duals(np.zeros(self.mb))
        hb = base.evaluate_hessian_lag()
        self._used = sorted({k for *_, k in ks})
        self._tri = np.tril_indices(self.nl)
        hr, hc = [hb.row], [hb.col]
        for k in self._used:
            a, b = pieces[k][2][self._tri[0]], pieces[k][2][self._tri[1]]
            hr.append(np.maximum(a, b))
            hc.append(np.minimum(a, b))
        self._hs = _Scatter(np.concatenate(hr), np.concatenate(hc), (self.n, self.n))
        g = self._rows()[1]  # Ipopt's gradient-based scaling for the new rows, at the start
        self._scale = np.minimum(1.0, 100.0 / np.maximum(np.abs(g).max(axis=1), 1e-12))

    # -- the NLP interface CyIpoptNLP reads --------------------------------------------------------
    def n_primals(self): return self.n
    def n_constraints(self): return self.mb + len(self.ks)
    def nnz_jacobian(self): return len(self._jr)
    def nnz_hessian_lag(self): return len(self._hs.rows)
    def primals_lb(self): return self.base.primals_lb()
    def primals_ub(self): return self.base.primals_ub()
    def constraints_lb(self): return np.concatenate([self.base.constraints_lb(), np.zeros(len(self.ks))])
    def constraints_ub(self): return np.concatenate([self.base.constraints_ub(), np.full(len(self.ks), np.inf)])
    def init_primals(self): return self.base.init_primals()
    def init_duals(self): return np.zeros(self.n_constraints())
    def get_primals(self): return self._x.copy()
    def get_duals(self): return self._y.copy()
    def get_obj_factor(self): return self._sig
    def has_scaling(self): return self.base.has_scaling()
    def get_obj_scaling(self): return self.base.get_obj_scaling()
    def get_primals_scaling(self): return self.base.get_primals_scaling()
    def report_solver_status(self, *args): pass
    def evaluate_objective(self): return self.base.evaluate_objective()
    def evaluate_grad_objective(self, out=None): return self.base.evaluate_grad_objective(out)

    def get_constraints_scaling(self):
        s = self.base.get_constraints_scaling()
        return None if s is None else np.concatenate([s, self._scale])

    def set_primals(self, x):
        self._x, self._cache = np.array(x, float), None
        self.base.set_primals(x)

    def set_duals(self, y):
        self._y = np.array(y, float)
        self.base.set_duals(self._y[:self.mb])

    def set_obj_factor(self, s):
        self._sig = s
        self.base.set_obj_factor(s)

    # -- the KS rows -----------------------------------------------------------------------------
    def _pointwise(self):
        """(z, values, gradients in the piece's coefficients) per (family, piece) at the current x."""
        if self._cache is None:
            self._cache = {}
            for fi, _, _, _, _, k in self.ks:
                if (fi, k) not in self._cache:
                    _, fam, sel = self.families[fi]
                    t, A, cols = self.pieces[k]
                    z = (A @ self._x[cols])[:, sel]
                    self._cache[fi, k] = (z, fam.value(z, t[:, None]), fam.jacobian_dense(z, t[:, None]) @ A[:, sel, :])
        return self._cache

    def _rows(self):
        cache, rho = self._pointwise(), self.rho
        vals, grads, parts = np.zeros(len(self.ks)), np.zeros((len(self.ks), self.nl)), []
        for i, (fi, r, side, bound, scale, k) in enumerate(self.ks):
            _, v, Jl = cache[fi, k]
            g = side * (v[:, r] - bound) / scale
            e = np.exp(-rho * (g - g.min()))
            w = e / e.sum()
            vals[i] = g.min() - np.log(e.sum()) / rho
            G = side * Jl[:, r, :] / scale
            grads[i] = w @ G
            parts.append((w, G))
        return vals, grads, parts

    def evaluate_constraints(self, out=None):
        c = np.concatenate([self.base.evaluate_constraints(), self._rows()[0]])
        if out is None:
            return c
        out[:] = c
        return out

    def evaluate_jacobian(self, out=None):
        data = np.concatenate([self.base.evaluate_jacobian().data, self._rows()[1].ravel()])
        if out is None:
            return sps.coo_matrix((data, (self._jr, self._jc)), shape=(self.n_constraints(), self.n))
        out.data[:] = data
        return out

    def evaluate_hessian_lag(self, out=None):
        """The base Hessian plus y_i times KS_i's: sum_j w_j g_j'' - rho (sum_j w_j g_j' g_j'^T - KS' KS'^T)."""
        hb = self.base.evaluate_hessian_lag()
        _, grads, parts = self._rows()
        y = self._y[self.mb:]
        H = {k: np.zeros((self.nl, self.nl)) for k in self._used}
        lam = {}
        for i, (fi, r, side, bound, scale, k) in enumerate(self.ks):
            if y[i] == 0.0:
                continue
            w, G = parts[i]
            H[k] -= y[i] * self.rho * ((G.T * w) @ G - np.outer(grads[i], grads[i]))
            lam.setdefault((fi, k), np.zeros((len(w), self.families[fi][1].n_out)))[:, r] += y[i] * w * side / scale
        cache = self._pointwise()
        for (fi, k), la in lam.items():
            _, fam, sel = self.families[fi]
            t, A, _ = self.pieces[k]
            As = A[:, sel, :]
            H[k] += np.einsum("pia,pij,pjb->ab", As, fam.hessian_dense(cache[fi, k][0], la, t[:, None]), As,
                              optimize=True)
        data = self._hs(np.concatenate([hb.data] + [H[k][self._tri] for k in self._used]))
        if out is None:
            return sps.coo_matrix((data, (self._hs.rows, self._hs.cols)), shape=(self.n, self.n))
        out.data[:] = data
        return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("problem", nargs="?", default="constrained", choices=("free", "constrained"))
    ap.add_argument("alpha", nargs="?", type=float, default=0.01)
    ap.add_argument("--rho", type=float, default=1000.0)
    ap.add_argument("--margin", type=float, default=0.05, help="hold within this fraction of a bound (dense mode's)")
    ap.add_argument("--keep-ends", action="store_true", help="aggregate on the first and last subinterval too")
    args = ap.parse_args()

    p = load_problem(ROOT / "examples" / "handstand" / f"{args.problem}.toml",
                     {"alpha": args.alpha, "mode": "knots", "N": 20})
    opts, log = timed(p)
    p.solver = {**p.solver, "ipopt": opts}
    start = solve_built(build(p))
    t0 = ipopt_timing(Path(log))
    print(f"{args.problem}, alpha = {args.alpha:g}: knots-mode solve {t0['iterations']} it, {t0['algorithm']:.2f} s in "
          f"Ipopt (KKT {t0['kkt']:.2f} s, {1e3 * t0['kkt'] / t0['iterations']:.0f} ms/it), J {start.costs['J']:.5g}")

    b = start.built  # its model holds the knots-mode optimum: the aggregated solve starts there
    ctx, tr, m = b.ctx, b.transcription, b.transcription.model
    n, N = len(ctx.q), len(tr.knots) - 1
    base = OcframeNLP(m)
    pieces = pieces_of(tr, base._col, m, n)
    hold = held_pieces(start, None, args.margin, 1e-6)
    cand = tuple(ctx.q) + tuple(ctx.qd) + tuple(ctx.qdd)
    where = {s: d * n + i for d, group in enumerate((ctx.q, ctx.qd, ctx.qdd)) for i, s in enumerate(group)}
    by_dynamics = dict(zip(ctx.tau, ctx.model.sym_inverse_dynamics()))
    x0 = base.init_primals()
    families, ks = [], []
    for name, (_, contrib, _) in b.contributions.items():
        for c in contrib.constraints:
            if c.at != "path":
                continue
            key = f"{name}.{c.name}"
            rows = [sp.sympify(r).xreplace(by_dynamics) for r in as_rows(c.exprs)]
            inputs = used_inputs(rows, cand)
            fam = compile_family(f"aggregate_{key}", rows, inputs, (ctx.t,))
            sel = np.array([where[s] for s in inputs])
            span = np.maximum(np.ptp(np.concatenate([fam.value((A @ x0[cols])[:, sel], t[:, None])
                                                     for t, A, cols in pieces]), axis=0), 1e-6)
            lo = np.broadcast_to(np.asarray(-np.inf if c.lower is None else c.lower, float), (len(rows),))
            hi = np.broadcast_to(np.asarray(np.inf if c.upper is None else c.upper, float), (len(rows),))
            for r, held in enumerate(hold.get(key, [()] * len(rows))):
                for k in held:
                    if not args.keep_ends and k in (0, N - 1):
                        continue
                    for side, bound in ((1, lo[r]), (-1, hi[r])):
                        if np.isfinite(bound):
                            ks.append((len(families), r, side, float(bound), float(span[r]), int(k)))
            families.append((key, fam, sel))
    nlp = Aggregated(base, families, ks, pieces, args.rho)
    v0 = nlp._rows()[0]
    print(f"{len(ks)} aggregate rows (rho {args.rho:g}), {(v0 < -1e-6).sum()} violated at the start "
          f"(worst {v0.min():.3g} of the row's excursion)")

    history = []
    cy = CyIpoptNLP(nlp, intermediate_callback=lambda *a: history.append(a[2:6]) or True)
    log = tempfile.mkstemp(suffix=".ipopt.log")[1]
    options = {**DEFAULT_IPOPT, **opts, "output_file": log}
    if nlp.has_scaling():
        cy.set_problem_scaling(nlp.get_obj_scaling(), nlp.get_primals_scaling(), nlp.get_constraints_scaling())
        options["nlp_scaling_method"] = "user-scaling"
    for key, value in options.items():
        cy.add_option(key, value)
    t = time.perf_counter()
    x, info = cy.solve(nlp.init_primals())
    wall = time.perf_counter() - t
    t1 = ipopt_timing(Path(log))
    base.load_into_model(x)
    base.cpu_time = 0.0
    sol = read_solution(b, base, {**info, "mult_g": info["mult_g"][:nlp.mb]}, wall, history, "exact", False)
    print(f"aggregated solve: {info['status_msg'].decode()}")
    print(f"  {t1['iterations']} it (the knots-mode solve: {t0['iterations']}), KKT {t1['kkt']:.2f} s "
          f"({1e3 * t1['kkt'] / max(t1['iterations'], 1):.0f} ms/it), J {sol.costs['J']:.5g}")
    print(f"  with a knots-mode iteration's cost per iteration, x knots would be at least "
          f"{1 + t1['iterations'] / t0['iterations']:.2f}")
    print("  largest grid violation left (end subintervals, rows not held):",
          ", ".join(f"{k} {v['relative']:.2e}" for k, v in sol.violations.items()))


if __name__ == "__main__":
    main()
