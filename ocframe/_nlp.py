"""A PyNumero ``NLP`` that evaluates a Pyomo model without the ASL library.

Layout of the NLP (built once, in ``OcframeNLP.__init__``):

* primals x: every active, unfixed ``VarData`` of the model, in Pyomo's sorted component order
  (fixed variables enter the evaluation as constants);
* constraints g: every active ``ConstraintData``, in the same order; a family constraint
  ``block.name[i, r]`` is row-major in (point i, row r).

Two evaluation paths:

* **fast** -- components that carry a :class:`~ocframe._pointwise.FamilyData` record (everything
  ocframe and its plugins build: dynamics, path constraints, cost integrals) are evaluated by their
  compiled SymPy families, vectorized over points, with exact Jacobians and Hessians scattered into
  fixed sparsity patterns; linear constraints (spline maps, collocation equations, linear boundary
  conditions) are held as a constant sparse matrix;
* **generic** -- any other nonlinear constraint or objective a user adds by hand to the Pyomo model is
  evaluated with ``pyomo.environ.value`` and differentiated by Pyomo's reverse mode (gradient) and
  reverse-symbolic mode (Hessian). Correct, but orders of magnitude slower per row.
"""
from __future__ import annotations

import time

import numpy as np
import pyomo.environ as pyo
import scipy.sparse as sps
from pyomo.contrib.pynumero.interfaces.nlp import NLP
from pyomo.core.expr.calculus.derivatives import Modes, differentiate
from pyomo.core.expr.visitor import identify_variables
from pyomo.repn.standard_repn import generate_standard_repn

from ._pointwise import FamilyData


def _timed(method):
    """Adds the time spent in an evaluation to ``self.eval_time`` (reported by solve)."""

    def wrapper(self, *args, **kwargs):
        t0 = time.perf_counter()
        try:
            return method(self, *args, **kwargs)
        finally:
            self.eval_time += time.perf_counter() - t0

    wrapper.__name__ = method.__name__
    wrapper.__doc__ = method.__doc__
    return wrapper


class _Scatter:
    """Accumulates (row, col, value) triplets into a fixed COO pattern (duplicates summed)."""

    def __init__(self, rows, cols, shape):
        rows, cols = np.asarray(rows, np.int64), np.asarray(cols, np.int64)
        key = rows * shape[1] + cols
        uniq, self.target = np.unique(key, return_inverse=True)
        self.rows, self.cols = uniq // shape[1], uniq % shape[1]
        self.shape = shape

    def __call__(self, values):
        return np.bincount(self.target, weights=values, minlength=len(self.rows))


class OcframeNLP(NLP):
    def __init__(self, model: pyo.ConcreteModel, hessian: bool = True):
        super().__init__()
        self._model = model
        self._with_hessian = hessian
        objs = list(model.component_data_objects(pyo.Objective, active=True))
        if len(objs) != 1:
            raise ValueError(f"the Pyomo model must have exactly one active objective, found {len(objs)}")
        self._objective = objs[0]
        self._sense = 1.0 if self._objective.sense == pyo.minimize else -1.0

        self._vars = [v for v in model.component_data_objects(pyo.Var, active=True, sort=True)
                      if not v.fixed]
        fixed = [v for v in model.component_data_objects(pyo.Var, active=True, sort=True) if v.fixed]
        self._col = {id(v): i for i, v in enumerate(self._vars)}
        n = len(self._vars)
        # Fixed variables sit after the free ones in the "full" vector that families gather from.
        self._fixed_col = {id(v): n + i for i, v in enumerate(fixed)}
        self._fixed_values = np.array([pyo.value(v) for v in fixed], float)
        self._n = n

        self._build_constraints(model)
        self._build_objective()
        self._build_hessian()

        self._x = self.init_primals()
        self._y = np.zeros(self._m)
        self._obj_factor = 1.0
        self._cache = {}
        self.eval_time = 0.0

    # ---- layout -------------------------------------------------------------------------------
    def _full_index(self, var):
        i = self._col.get(id(var))
        return i if i is not None else self._fixed_col[id(var)]

    def _family_index(self, fd: FamilyData):
        idx = np.array([[self._full_index(v) for v in row] for row in fd.inputs], np.int64)
        return idx.reshape(len(fd.inputs), fd.family.n_in)

    def _build_constraints(self, model):
        self._families = []  # (FamilyData, idx (P, n_in), row0)
        self._generic = []  # (row, expr, var cols) nonlinear constraints handled generically
        lin_r, lin_c, lin_v, lin_const = [], [], [], {}
        lb, ub, names = [], [], []
        row = 0
        seen = set()
        for con in model.component_objects(pyo.Constraint, active=True, sort=True):
            fd = getattr(con, "_ocframe_family", None)
            if fd is not None:
                idx = self._family_index(fd)
                self._families.append((fd, idx, row))
                for i in range(len(fd.inputs)):
                    for r in range(fd.family.n_out):
                        names.append(f"{con.name}[{i},{r}]")
                lb.append(fd.lower.ravel())
                ub.append(fd.upper.ravel())
                row += fd.lower.size
                seen.add(id(con))
                continue
            for cd in con.values():
                if not cd.active:
                    continue
                body = cd.body
                repn = generate_standard_repn(body, compute_values=True, quadratic=False)
                lo = -np.inf if cd.lower is None else pyo.value(cd.lower)
                hi = np.inf if cd.upper is None else pyo.value(cd.upper)
                if repn.is_linear():
                    const = float(pyo.value(repn.constant))
                    for v, c in zip(repn.linear_vars, repn.linear_coefs):
                        if v.fixed:
                            const += float(c) * pyo.value(v)
                        else:
                            lin_r.append(row)
                            lin_c.append(self._col[id(v)])
                            lin_v.append(float(c))
                    lin_const[row] = const
                else:
                    vs = [v for v in identify_variables(body, include_fixed=False)]
                    self._generic.append((row, body, vs, [self._col[id(v)] for v in vs]))
                lb.append([lo])
                ub.append([hi])
                names.append(cd.name)
                row += 1
        self._m = row
        self._g_lb = np.concatenate(lb) if lb else np.zeros(0)
        self._g_ub = np.concatenate(ub) if ub else np.zeros(0)
        self._con_names = names
        self._lin = sps.csr_matrix((lin_v, (lin_r, lin_c)), shape=(self._m, self._n))
        self._lin_const = np.zeros(self._m)
        for r, c in lin_const.items():
            self._lin_const[r] = c

        # Jacobian pattern: linear part, then each family, then generic rows.
        lc = self._lin.tocoo()
        jr, jc = [lc.row], [lc.col]
        self._jac_lin_data = lc.data
        self._fam_jac = []  # (mask of kept entries) per family
        for fd, idx, row0 in self._families:
            f = fd.family
            P = idx.shape[0]
            rows = row0 + np.arange(P)[:, None] * f.n_out + f.jac_rows[None, :]
            cols = idx[:, f.jac_cols]
            keep = cols < self._n
            jr.append(rows[keep])
            jc.append(cols[keep])
            self._fam_jac.append(keep)
        self._gen_jac = []
        for r, _, _, cols in self._generic:
            jr.append(np.full(len(cols), r))
            jc.append(np.asarray(cols, np.int64))
        self._jac_rows = np.concatenate(jr).astype(np.int64) if jr else np.zeros(0, np.int64)
        self._jac_cols = np.concatenate(jc).astype(np.int64) if jc else np.zeros(0, np.int64)

    def _build_objective(self):
        expr = self._objective.expr
        self._obj_terms = []  # (coef, FamilyData, idx)
        self._obj_generic = None
        terms = getattr(self._objective, "_ocframe_terms", None)
        if terms is not None and expr is getattr(self._objective, "_ocframe_expr", None):
            for coef, comp in terms:
                fd = comp._ocframe_family
                self._obj_terms.append((float(coef), fd, self._family_index(fd)))
        else:
            vs = list(identify_variables(expr, include_fixed=False))
            self._obj_generic = (expr, vs, [self._col[id(v)] for v in vs])

    def _build_hessian(self):
        if not self._with_hessian:
            return
        hr, hc = [], []
        self._hess_parts = []  # (kind, payload)
        for fd, idx, _ in self._families:
            if fd.family.hess_rows.size == 0:
                continue
            r, c = idx[:, fd.family.hess_rows], idx[:, fd.family.hess_cols]
            keep = (r < self._n) & (c < self._n)
            hr.append(np.maximum(r, c)[keep])
            hc.append(np.minimum(r, c)[keep])
        for _, fd, idx in self._obj_terms:
            if fd.family.hess_rows.size == 0:
                continue
            r, c = idx[:, fd.family.hess_rows], idx[:, fd.family.hess_cols]
            keep = (r < self._n) & (c < self._n)
            hr.append(np.maximum(r, c)[keep])
            hc.append(np.minimum(r, c)[keep])
        # Generic rows: symbolic gradients once, so each Hessian costs one numeric pass per entry.
        self._gen_hess = []
        generic = [(r, e, vs, cols) for r, e, vs, cols in self._generic]
        if self._obj_generic is not None:
            e, vs, cols = self._obj_generic
            generic.append((None, e, vs, cols))
        for r, e, vs, cols in generic:
            grads = differentiate(e, wrt_list=vs, mode=Modes.reverse_symbolic)
            for a, ga in enumerate(grads):
                if isinstance(ga, (int, float)):
                    continue
                for b in range(a + 1):
                    hr.append(np.array([max(cols[a], cols[b])]))
                    hc.append(np.array([min(cols[a], cols[b])]))
                    self._gen_hess.append((r, ga, vs[b]))
        rows = np.concatenate(hr) if hr else np.zeros(0, np.int64)
        cols = np.concatenate(hc) if hc else np.zeros(0, np.int64)
        self._hess_scatter = _Scatter(rows, cols, (self._n, self._n))

    # ---- NLP interface: sizes and bounds -------------------------------------------------------
    def n_primals(self):
        return self._n

    def primals_names(self):
        return [v.name for v in self._vars]

    def n_constraints(self):
        return self._m

    def constraint_names(self):
        return list(self._con_names)

    def nnz_jacobian(self):
        return len(self._jac_rows)

    def nnz_hessian_lag(self):
        if not self._with_hessian:
            raise NotImplementedError("limited-memory Hessian")
        return len(self._hess_scatter.rows)

    def primals_lb(self):
        return np.array([-np.inf if v.lb is None else v.lb for v in self._vars], float)

    def primals_ub(self):
        return np.array([np.inf if v.ub is None else v.ub for v in self._vars], float)

    def constraints_lb(self):
        return self._g_lb.copy()

    def constraints_ub(self):
        return self._g_ub.copy()

    def init_primals(self):
        x = np.array([0.0 if v.value is None else v.value for v in self._vars], float)
        return x

    def init_duals(self):
        return np.zeros(self._m)

    def create_new_vector(self, vector_type):
        if vector_type in ("primals", "primals_lb", "primals_ub"):
            return np.zeros(self._n)
        if vector_type in ("constraints", "duals", "constraints_lb", "constraints_ub"):
            return np.zeros(self._m)
        raise ValueError(f"unknown vector type {vector_type!r}")

    def set_primals(self, primals):
        self._x = np.array(primals, float, copy=True)
        self._cache.clear()

    def get_primals(self):
        return self._x.copy()

    def set_duals(self, duals):
        self._y = np.array(duals, float, copy=True)

    def get_duals(self):
        return self._y.copy()

    def set_obj_factor(self, obj_factor):
        self._obj_factor = float(obj_factor)

    def get_obj_factor(self):
        return self._obj_factor

    def get_obj_scaling(self):
        return None

    def get_primals_scaling(self):
        return None

    def get_constraints_scaling(self):
        return None

    def report_solver_status(self, status_code, status_message):
        pass

    # ---- evaluation ----------------------------------------------------------------------------
    def _full(self):
        return np.concatenate([self._x, self._fixed_values])

    def _z(self, fd, idx):
        return self._full()[idx]

    def _set_pyomo(self):
        for v, val in zip(self._vars, self._x):
            v.set_value(float(val), skip_validation=True)

    @_timed
    def evaluate_objective(self):
        if self._obj_generic is not None:
            self._set_pyomo()
            return self._sense * float(pyo.value(self._obj_generic[0]))
        full = self._full()
        total = 0.0
        for coef, fd, idx in self._obj_terms:
            total += coef * float(fd.weights @ fd.family.value(full[idx], fd.params)[:, 0])
        return self._sense * total

    @_timed
    def evaluate_grad_objective(self, out=None):
        g = np.zeros(self._n)
        if self._obj_generic is not None:
            self._set_pyomo()
            e, vs, cols = self._obj_generic
            vals = differentiate(e, wrt_list=vs, mode=Modes.reverse_numeric)
            np.add.at(g, cols, vals)
        else:
            full = self._full()
            for coef, fd, idx in self._obj_terms:
                f = fd.family
                J = f.jacobian(full[idx], fd.params) * (coef * fd.weights)[:, None]
                cols = idx[:, f.jac_cols]
                keep = cols < self._n
                np.add.at(g, cols[keep], J[keep])
        g *= self._sense
        if out is not None:
            out[:] = g
            return out
        return g

    @_timed
    def evaluate_constraints(self, out=None):
        c = self._lin @ self._x + self._lin_const
        full = self._full()
        for fd, idx, row0 in self._families:
            vals = fd.family.value(full[idx], fd.params)
            c[row0:row0 + vals.size] = vals.ravel()
        if self._generic:
            self._set_pyomo()
            for r, body, _, _ in self._generic:
                c[r] = pyo.value(body)
        if out is not None:
            out[:] = c
            return out
        return c

    def _jacobian_data(self):
        parts = [self._jac_lin_data]
        full = self._full()
        for (fd, idx, _), keep in zip(self._families, self._fam_jac):
            parts.append(fd.family.jacobian(full[idx], fd.params)[keep])
        if self._generic:
            self._set_pyomo()
            for r, body, vs, _ in self._generic:
                parts.append(np.asarray(differentiate(body, wrt_list=vs, mode=Modes.reverse_numeric), float))
        return np.concatenate(parts) if parts else np.zeros(0)

    @_timed
    def evaluate_jacobian(self, out=None):
        data = self._jacobian_data()
        if out is not None:
            out.data[:] = data
            return out
        return sps.coo_matrix((data, (self._jac_rows, self._jac_cols)), shape=(self._m, self._n))

    @_timed
    def evaluate_hessian_lag(self, out=None):
        if not self._with_hessian:
            raise NotImplementedError("limited-memory Hessian")
        parts = []
        full = self._full()
        y = self._y
        for fd, idx, row0 in self._families:
            f = fd.family
            if f.hess_rows.size == 0:
                continue
            P = idx.shape[0]
            lam = y[row0:row0 + P * f.n_out].reshape(P, f.n_out)
            H = f.hessian(full[idx], lam, fd.params)
            r, c = idx[:, f.hess_rows], idx[:, f.hess_cols]
            parts.append(H[(r < self._n) & (c < self._n)])
        sigma = self._obj_factor * self._sense
        for coef, fd, idx in self._obj_terms:
            f = fd.family
            if f.hess_rows.size == 0:
                continue
            lam = (sigma * coef * fd.weights)[:, None]
            H = f.hessian(full[idx], lam, fd.params)
            r, c = idx[:, f.hess_rows], idx[:, f.hess_cols]
            parts.append(H[(r < self._n) & (c < self._n)])
        if self._gen_hess:
            self._set_pyomo()
            for r, ga, vb in self._gen_hess:
                w = sigma if r is None else y[r]
                d = differentiate(ga, wrt=vb, mode=Modes.reverse_numeric)
                parts.append(np.array([w * float(d)]))
        data = self._hess_scatter(np.concatenate(parts) if parts else np.zeros(0))
        if out is not None:
            out.data[:] = data
            return out
        s = self._hess_scatter
        return sps.coo_matrix((data, (s.rows, s.cols)), shape=s.shape)

    # ---- helpers for the solver layer ----------------------------------------------------------
    @property
    def variables(self):
        return self._vars

    def load_into_model(self, x):
        """Write a primal vector back into the Pyomo variables."""
        for v, val in zip(self._vars, x):
            v.set_value(float(val), skip_validation=True)
