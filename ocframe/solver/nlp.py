"""A PyNumero ``NLP`` that evaluates a Pyomo model without the ASL library.

Layout of the NLP (built once, in ``OcframeNLP.__init__``):

* primals x: every active, unfixed ``VarData`` of the model, in Pyomo's sorted component order
  (fixed variables enter the evaluation as constants);
* constraints g: every active ``ConstraintData``, in the same order; a family constraint
  ``block.name[i, r]`` is row-major in (point i, row r).

Two evaluation paths:

* **fast** -- components that carry a :class:`~ocframe.transcription.pointwise.FamilyData` record (everything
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

from ocframe.transcription.pointwise import FamilyData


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


class _Inputs:
    """How one family's inputs at its P points depend on the NLP primals.

    Each input k is either a *selection* (at every point one free variable, coefficient 1: the
    pointwise q, tau, slacks of a collocation model) or *linear* (a linear Pyomo expression of
    variables: the spline's q(t_p) = B(t_p) c). Linear inputs are held per point as a dense map
    A_p (n_lin, L) onto that point's own columns S_p (L of them, padded), so a local basis (the
    B-splines) keeps every row and Hessian block local; the chain rule is batched products and
    only structurally nonzero entries enter the patterns. z_p = const_p + (selection, A_p x[S_p]).
    """

    def __init__(self, fd: FamilyData, resolve, n: int):
        P, nin = len(fd.inputs), fd.family.n_in
        terms = [[resolve(obj) for obj in row] for row in fd.inputs]  # (cols, coefs, const)
        self.P, self.nin = P, nin
        self.const = np.zeros((P, nin))
        sel = [k for k in range(nin)
               if all(len(terms[p][k][0]) == 1 and terms[p][k][1][0] == 1.0 and terms[p][k][2] == 0.0
                      for p in range(P))]
        while True:  # a selected variable that a linear input also uses is itself handled as linear
            lin = [k for k in range(nin) if k not in sel]
            shared = {c for p in range(P) for k in lin for c in terms[p][k][0]}
            demote = [k for k in sel if any(terms[p][k][0][0] in shared for p in range(P))]
            if not demote:
                break
            sel = [k for k in sel if k not in demote]
        self.sel = np.array(sel, np.int64)
        self.lin = np.array(lin, np.int64)
        self.selidx = np.array([[terms[p][k][0][0] for k in self.sel] for p in range(P)],
                               np.int64).reshape(P, len(self.sel))
        per_point = [sorted({c for k in lin for c in terms[p][k][0]}) for p in range(P)]
        L = max((len(c) for c in per_point), default=0)
        self.Sp = np.zeros((P, L), np.int64)
        self.A = np.zeros((P, len(self.lin), L))
        for p, cols in enumerate(per_point):
            if cols:  # padding repeats the last column with zero coefficients
                self.Sp[p] = cols + [cols[-1]] * (L - len(cols))
            where = {c: i for i, c in enumerate(cols)}
            for a, k in enumerate(self.lin):
                cs, vs, c0 = terms[p][k]
                for c, v in zip(cs, vs):
                    self.A[p, a, where[c]] += v
                self.const[p, k] = c0
        f = self.f = fd.family
        anz = (self.A != 0).astype(float)  # (P, n_lin, L)
        # Structural patterns of f (which output depends on which input; Hessian couplings).
        jpat = np.zeros((f.n_out, nin))
        jpat[f.jac_rows, f.jac_cols] = 1.0
        hpat = np.zeros((nin, nin))
        hpat[f.hess_rows, f.hess_cols] = hpat[f.hess_cols, f.hess_rows] = 1.0
        is_sel = np.isin(f.jac_cols, self.sel)
        self._jsel = np.nonzero(is_sel)[0]
        self._jsel_k = np.searchsorted(self.sel, f.jac_cols[self._jsel])
        self._lin_rows = np.unique(f.jac_rows[~is_sel]) if self.lin.size else np.zeros(0, np.int64)
        # Jacobian of the linear part: entry (p, row, l) is structural if the row depends on an
        # input that uses column S_p[l].
        self._jmask = (jpat[self._lin_rows][:, self.lin] @ anz) > 0  # (P, n_lin_rows, L)
        self._hs = np.nonzero(np.isin(f.hess_rows, self.sel) & np.isin(f.hess_cols, self.sel))[0]
        tril = np.tril(np.ones((L, L), bool))
        # A_p^T H A_p's structure as two batched products (a three-operand einsum took 0.6 s here)
        self._hmask = ((np.swapaxes(anz, 1, 2) @ hpat[np.ix_(self.lin, self.lin)]) @ anz > 0) \
            & tril[None] if self.lin.size else np.zeros((P, 0, 0), bool)
        # Selected inputs that the Hessian couples with a linear one.
        hr, hc = f.hess_rows, f.hess_cols
        mixed = (np.isin(hr, self.sel) & np.isin(hc, self.lin)) | (np.isin(hc, self.sel) & np.isin(hr, self.lin))
        self._sel_mixed = np.array(sorted(set(np.where(np.isin(hr[mixed], self.sel), hr[mixed], hc[mixed]))),
                                   np.int64)
        self._sm = np.searchsorted(self.sel, self._sel_mixed)
        self._smask = (hpat[np.ix_(self._sel_mixed, self.lin)] @ anz) > 0 if self._sm.size else None

    def z(self, x):
        z = self.const.copy()
        if self.sel.size:
            z[:, self.sel] += x[self.selidx]
        if self.lin.size:
            z[:, self.lin] += np.einsum("pkl,pl->pk", self.A, x[self.Sp])
        return z

    # -- Jacobian of the P * n_out rows (row-major in point, row) -------------------------------
    def jac_pattern(self, row0):
        f, P = self.f, self.P
        rows = [row0 + np.arange(P)[:, None] * f.n_out + f.jac_rows[self._jsel][None, :]]
        cols = [self.selidx[:, self._jsel_k]]
        if self._lin_rows.size:
            r = row0 + np.arange(P)[:, None, None] * f.n_out + self._lin_rows[None, :, None]
            c = np.broadcast_to(self.Sp[:, None, :], self._jmask.shape)
            rows.append(np.broadcast_to(r, self._jmask.shape)[self._jmask])
            cols.append(c[self._jmask])
        return (np.concatenate([np.ravel(r) for r in rows]), np.concatenate([np.ravel(c) for c in cols]))

    def _dense_jac(self, jv):
        f = self.f
        J = np.zeros((self.P, f.n_out, f.n_in))
        J[:, f.jac_rows, f.jac_cols] = jv
        return J

    def jac_values(self, jv):
        parts = [jv[:, self._jsel].ravel()]
        if self._lin_rows.size:
            J = self._dense_jac(jv)[:, self._lin_rows][:, :, self.lin]
            parts.append((J @ self.A)[self._jmask])
        return np.concatenate(parts)

    def gradient(self, jv, w, n):
        """sum_p w_p df/dx for a scalar family (objective term)."""
        g = np.zeros(n)
        if self._jsel.size:
            np.add.at(g, self.selidx[:, self._jsel_k].ravel(), (jv[:, self._jsel] * w[:, None]).ravel())
        if self.lin.size:
            J = self._dense_jac(jv)[:, 0, self.lin] * w[:, None]
            np.add.at(g, self.Sp.ravel(), np.einsum("pk,pkl->pl", J, self.A).ravel())
        return g

    # -- Hessian (lower triangle) ---------------------------------------------------------------
    def hess_pattern(self):
        f = self.f
        rs, cs = self.selidx[:, np.searchsorted(self.sel, f.hess_rows[self._hs])], \
            self.selidx[:, np.searchsorted(self.sel, f.hess_cols[self._hs])]
        rows, cols = [np.maximum(rs, cs).ravel()], [np.minimum(rs, cs).ravel()]
        if self.lin.size:
            P, L = self.Sp.shape
            ra = np.broadcast_to(self.Sp[:, :, None], (P, L, L))[self._hmask]
            cb = np.broadcast_to(self.Sp[:, None, :], (P, L, L))[self._hmask]
            rows.append(np.maximum(ra, cb))
            cols.append(np.minimum(ra, cb))
            if self._sm.size:
                sr = np.broadcast_to(self.selidx[:, self._sm, None], self._smask.shape)[self._smask]
                sc = np.broadcast_to(self.Sp[:, None, :], self._smask.shape)[self._smask]
                rows.append(np.maximum(sr, sc))
                cols.append(np.minimum(sr, sc))
        return np.concatenate(rows), np.concatenate(cols)

    def hess_values(self, hv):
        f = self.f
        parts = [hv[:, self._hs].ravel()]
        if self.lin.size and len(f.hess_rows):
            H = np.zeros((self.P, f.n_in, f.n_in))
            H[:, f.hess_rows, f.hess_cols] = hv
            H[:, f.hess_cols, f.hess_rows] = hv
            Hll = H[:, self.lin][:, :, self.lin]
            full = np.matmul(np.swapaxes(self.A, 1, 2), Hll @ self.A)  # A_p^T H_p A_p
            parts.append(full[self._hmask])
            if self._sm.size:
                Hsl = H[:, self._sel_mixed][:, :, self.lin] @ self.A  # (P, n_mixed, L)
                parts.append(Hsl[self._smask])
        return np.concatenate(parts)


class OcframeNLP(NLP):
    def __init__(self, model: pyo.ConcreteModel, hessian: bool = True):
        super().__init__()
        self._model = model
        self._with_hessian = hessian
        objs = list(model.component_data_objects(pyo.Objective, active=True))
        if len(objs) != 1:
            raise ValueError(f"the Pyomo model must have exactly one active objective, found {len(objs)}")
        self._objective = objs[0]
        # Ipopt minimizes; a maximized objective is evaluated as -f.
        self._sense = 1.0 if self._objective.sense == pyo.minimize else -1.0

        self._vars = [v for v in model.component_data_objects(pyo.Var, active=True, sort=True)
                      if not v.fixed]
        self._col = {id(v): i for i, v in enumerate(self._vars)}
        self._n = len(self._vars)
        self._resolved = {}  # id(input object) -> _resolve's answer
        self._build_constraints(model)
        self._build_objective()
        self._build_hessian()

        self._x = self.init_primals()
        self._y = np.zeros(self._m)
        self._obj_factor = 1.0
        self.eval_time = 0.0

    # ---- layout -------------------------------------------------------------------------------
    def _resolve(self, obj):
        """(columns, coefficients, constant) of a family input: a VarData or a linear expression.
        Shared by every family that reads the same object (the spline's q(t_p) feeds them all):
        measured, resolving each anew took 1.3 s of each dense handstand NLP's set-up."""
        key = id(obj)
        if key not in self._resolved:
            self._resolved[key] = self._resolve_anew(obj)
        return self._resolved[key]

    def _resolve_anew(self, obj):
        if isinstance(obj, pyo.Var) or getattr(obj, "is_variable_type", lambda: False)():
            if obj.fixed:
                return [], [], float(pyo.value(obj))
            return [self._col[id(obj)]], [1.0], 0.0
        repn = generate_standard_repn(obj.expr if hasattr(obj, "expr") else obj, compute_values=True)
        if not repn.is_linear():
            raise ValueError(f"family input {obj} is not linear in the model's variables")
        cols, coefs, const = [], [], float(pyo.value(repn.constant))
        for v, c in zip(repn.linear_vars, repn.linear_coefs):
            if v.fixed:
                const += float(c) * pyo.value(v)
            else:
                cols.append(self._col[id(v)])
                coefs.append(float(c))
        return cols, coefs, const

    @staticmethod
    def _family_intact(con, fd):
        """A family is evaluated fast only while the Pyomo component is still what ocframe built."""
        datas = list(con.values())
        if len(datas) != len(fd.exprs) or not all(cd.active for cd in datas):
            return False
        return all(cd.expr is e for cd, e in zip(datas, fd.exprs))

    def _build_constraints(self, model):
        self._families = []  # (FamilyData, _Inputs, row0)
        self._generic = []  # (row, body, vars, cols): nonlinear rows handled generically
        lin_r, lin_c, lin_v, lin_const = [], [], [], {}
        lb, ub, datas = [], [], []
        row = 0
        for con in model.component_objects(pyo.Constraint, active=True, sort=True):
            fd = getattr(con, "_ocframe_family", None)
            if fd is not None and self._family_intact(con, fd):
                inp = _Inputs(fd, self._resolve, self._n)
                inp.held = fd.held()  # the family's rows that exist (None: all)
                self._families.append((fd, inp, row))
                datas.extend(con.values())
                held = slice(None) if inp.held is None else inp.held
                lb.append(fd.lower.ravel()[held])
                ub.append(fd.upper.ravel()[held])
                row += len(lb[-1])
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
                    vs = list(identify_variables(body, include_fixed=False))
                    self._generic.append((row, body, vs, [self._col[id(v)] for v in vs]))
                lb.append([lo])
                ub.append([hi])
                datas.append(cd)
                row += 1
        self._m = row
        self._g_lb = np.concatenate(lb) if lb else np.zeros(0)
        self._g_ub = np.concatenate(ub) if ub else np.zeros(0)
        self._con_datas = datas  # one ConstraintData per row
        self._lin = sps.csr_matrix((lin_v, (lin_r, lin_c)), shape=(self._m, self._n))
        self._lin_const = np.zeros(self._m)
        for r, c in lin_const.items():
            self._lin_const[r] = c

        lc = self._lin.tocoo()
        jr, jc = [lc.row], [lc.col]
        self._jac_lin_data = lc.data
        for fd, inp, row0 in self._families:
            r, c = inp.jac_pattern(0)
            inp.jac_keep = None
            if inp.held is not None:  # the pattern's entries of existing rows, renumbered
                rank = np.full(fd.lower.size, -1, np.int64)
                rank[inp.held] = np.arange(len(inp.held))
                inp.jac_keep = rank[r] >= 0
                r, c = rank[r[inp.jac_keep]], c[inp.jac_keep]
            jr.append(row0 + r)
            jc.append(c)
        for r, _, _, cols in self._generic:
            jr.append(np.full(len(cols), r))
            jc.append(np.asarray(cols, np.int64))
        self._jac_rows = np.concatenate(jr).astype(np.int64)
        self._jac_cols = np.concatenate(jc).astype(np.int64)

    def _build_objective(self):
        expr = self._objective.expr
        self._obj_terms = []  # (coef, FamilyData, _Inputs)
        self._obj_generic = None
        terms = getattr(self._objective, "_ocframe_terms", None)
        intact = terms is not None and expr is getattr(self._objective, "_ocframe_expr", None) and all(
            comp.expr is comp._ocframe_family.expr for _, comp in terms)
        if intact:
            for coef, comp in terms:
                fd = comp._ocframe_family
                self._obj_terms.append((float(coef), fd, _Inputs(fd, self._resolve, self._n)))
        else:
            vs = list(identify_variables(expr, include_fixed=False))
            self._obj_generic = (expr, vs, [self._col[id(v)] for v in vs])

    def _build_hessian(self):
        if not self._with_hessian:
            return
        hr, hc = [], []
        for _, inp, _ in self._families:
            r, c = inp.hess_pattern()
            hr.append(r)
            hc.append(c)
        for _, _, inp in self._obj_terms:
            r, c = inp.hess_pattern()
            hr.append(r)
            hc.append(c)
        # Generic rows: symbolic gradients once, so each Hessian costs one numeric pass per entry.
        self._gen_hess = []
        generic = list(self._generic)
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
        return [cd.name for cd in self._con_datas]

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

    # ---- scaling -------------------------------------------------------------------------------
    # Variables: Pyomo's ``scaling_factor`` suffixes (ocframe sets them for the pointwise torques and
    # auxiliaries: see ocframe.transcription.assembly.set_scaling). Constraints and objective: a suffix value
    # where given, else Ipopt's own gradient-based rule (largest scaled gradient entry at most
    # MAX_GRADIENT at the starting point) computed here, because user scaling replaces Ipopt's.
    MAX_GRADIENT = 100.0

    def _scaling(self):
        """(objective, primals, constraints) scaling factors, computed once at the starting point;
        None when the model has no ``scaling_factor`` suffix."""
        if not hasattr(self, "_scales"):
            self._scales = self._compute_scaling()
        return self._scales

    def _compute_scaling(self):
        suffixes = [s for s in self._model.component_data_objects(pyo.Suffix, descend_into=True)
                    if s.local_name == "scaling_factor"]
        if not suffixes:
            return None

        def given(datas):  # the suffix value of each component, NaN where none is set
            out = np.full(len(datas), np.nan)
            for s in suffixes:
                for i, d in enumerate(datas):
                    v = s.get(d)
                    if v is not None:
                        out[i] = float(v)
            return out

        def gradient_rule(grad_max):
            return np.minimum(1.0, self.MAX_GRADIENT / np.maximum(grad_max, 1e-300))

        sx = given(self._vars)
        sx = np.where(np.isnan(sx), 1.0, sx)
        keep = self._x
        self._x = self.init_primals()
        try:
            J = abs(self.evaluate_jacobian().tocsr()) @ sps.diags(1.0 / sx)
            g = self.evaluate_grad_objective() / sx
        finally:
            self._x = keep
        sg = given(self._con_datas)
        sg = np.where(np.isnan(sg), gradient_rule(J.max(axis=1).toarray().ravel()), sg)
        so = given([self._objective])[0]
        so = float(gradient_rule(np.abs(g).max(initial=0.0)) if np.isnan(so) else so)
        return so, sx, sg

    def has_scaling(self):
        return self._scaling() is not None

    def get_obj_scaling(self):
        s = self._scaling()
        return None if s is None else s[0]

    def get_primals_scaling(self):
        s = self._scaling()
        return None if s is None else s[1]

    def get_constraints_scaling(self):
        s = self._scaling()
        return None if s is None else s[2]

    def report_solver_status(self, status_code, status_message):
        pass

    # ---- evaluation ----------------------------------------------------------------------------
    def _set_pyomo(self):
        for v, val in zip(self._vars, self._x):
            v.set_value(float(val), skip_validation=True)

    @_timed
    def evaluate_objective(self):
        if self._obj_generic is not None:
            self._set_pyomo()
            return self._sense * float(pyo.value(self._obj_generic[0]))
        total = 0.0
        for coef, fd, inp in self._obj_terms:
            total += coef * float(fd.weights @ fd.family.value(inp.z(self._x), fd.params)[:, 0])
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
            for coef, fd, inp in self._obj_terms:
                jv = fd.family.jacobian(inp.z(self._x), fd.params)
                g += inp.gradient(jv, coef * fd.weights, self._n)
        g *= self._sense
        if out is not None:
            out[:] = g
            return out
        return g

    @_timed
    def evaluate_constraints(self, out=None):
        c = self._lin @ self._x + self._lin_const
        for fd, inp, row0 in self._families:
            vals = fd.family.value(inp.z(self._x), fd.params).ravel()
            if inp.held is not None:
                vals = vals[inp.held]
            c[row0:row0 + vals.size] = vals
        if self._generic:
            self._set_pyomo()
            for r, body, _, _ in self._generic:
                c[r] = pyo.value(body)
        if out is not None:
            out[:] = c
            return out
        return c

    @_timed
    def evaluate_jacobian(self, out=None):
        parts = [self._jac_lin_data]
        for fd, inp, _ in self._families:
            vals = inp.jac_values(fd.family.jacobian(inp.z(self._x), fd.params))
            parts.append(vals if inp.jac_keep is None else vals[inp.jac_keep])
        if self._generic:
            self._set_pyomo()
            for r, body, vs, _ in self._generic:
                parts.append(np.asarray(differentiate(body, wrt_list=vs, mode=Modes.reverse_numeric), float))
        data = np.concatenate(parts)
        if out is not None:
            out.data[:] = data
            return out
        return sps.coo_matrix((data, (self._jac_rows, self._jac_cols)), shape=(self._m, self._n))

    @_timed
    def evaluate_hessian_lag(self, out=None):
        if not self._with_hessian:
            raise NotImplementedError("limited-memory Hessian")
        parts = []
        y = self._y
        for fd, inp, row0 in self._families:
            f = fd.family
            lam = fd.spread(y, row0, inp.held).reshape(inp.P, f.n_out)  # absent rows: no multiplier
            parts.append(inp.hess_values(f.hessian(inp.z(self._x), lam, fd.params)))
        sigma = self._obj_factor * self._sense
        for coef, fd, inp in self._obj_terms:
            lam = (sigma * coef * fd.weights)[:, None]
            parts.append(inp.hess_values(fd.family.hessian(inp.z(self._x), lam, fd.params)))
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

    @property
    def constraint_datas(self):
        """One ConstraintData per row, in row order."""
        return self._con_datas

    @property
    def families(self):
        """(FamilyData, inputs, first row) of every family evaluated fast."""
        return self._families

    def load_into_model(self, x):
        """Write a primal vector back into the Pyomo variables."""
        for v, val in zip(self._vars, x):
            v.set_value(float(val), skip_validation=True)
