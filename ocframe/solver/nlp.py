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

import sys
import time

import numpy as np
import pyomo.common.dependencies as _pyomo_deps
import pyomo.environ as pyo


def _skip_pyomo_scipy_imports():
    """Pyomo imports scipy.stats, .integrate and .spatial the first time anything imports scipy
    ("key subpackages that we will want to assume are present"); ocframe needs scipy.sparse here,
    and those took 1.2-2 s of every process's start, a tenth of a short solve (docs/benchmarks.md).
    Pyomo's deferred ``scipy.stats`` still imports it for whoever asks. Without the attribute (a
    Pyomo that does this otherwise) nothing changes."""
    indicator = getattr(_pyomo_deps, "scipy_available", None)
    if "scipy" not in sys.modules and hasattr(indicator, "_callback"):
        indicator._callback = None


_skip_pyomo_scipy_imports()

import scipy.sparse as sps  # noqa: E402 - after the line above
from pyomo.common.numeric_types import native_numeric_types
from pyomo.contrib.pynumero.interfaces.nlp import NLP
from pyomo.core.expr.calculus.derivatives import Modes, differentiate
from pyomo.core.expr.numeric_expr import LinearExpression, MonomialTermExpression
from pyomo.core.expr.visitor import identify_variables
from pyomo.repn.standard_repn import generate_standard_repn

from ocframe.solver.nlp_inputs import Inputs, Scatter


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

        self._zs = {}  # id(Inputs) -> (the primals, the family's inputs there): _z
        self._x = self.init_primals()
        self._y = np.zeros(self._m)
        self._obj_factor = 1.0
        self.eval_time = 0.0

    # ---- layout -------------------------------------------------------------------------------
    def _resolve(self, obj):
        """(columns, coefficients, constant) of a family input: a VarData or a linear expression.
        Shared by every family that reads the same object (the spline's q(t_p) feeds them all),
        which resolving each anew would make a large part of a dense NLP's set-up."""
        key = id(obj)
        if key not in self._resolved:
            self._resolved[key] = self._resolve_anew(obj)
        return self._resolved[key]

    def _resolve_anew(self, obj):
        if isinstance(obj, pyo.Var) or getattr(obj, "is_variable_type", lambda: False)():
            if obj.fixed:
                return [], [], float(pyo.value(obj))
            return [self._col[id(obj)]], [1.0], 0.0
        expr = obj.expr if hasattr(obj, "expr") else obj
        quick = self._resolve_linear(expr)
        if quick is not None:
            return quick
        repn = generate_standard_repn(expr, compute_values=True)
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

    def _resolve_linear(self, expr):
        """_resolve_anew's answer for a sum of variables with constant coefficients (a
        LinearExpression, a MonomialTermExpression) read off its terms, None for anything else:
        the collocation's interpolants are thousands of these, and generate_standard_repn took
        most of a dense NLP's set-up resolving them. The same columns, coefficients and constant
        as generate_standard_repn (a variable twice: its coefficients summed)."""
        if isinstance(expr, LinearExpression):
            terms = expr.args
        elif isinstance(expr, MonomialTermExpression):
            terms = (expr,)
        else:
            return None
        coefs, const = {}, 0.0
        for term in terms:
            if term.__class__ in native_numeric_types:
                const += term
                continue
            if isinstance(term, MonomialTermExpression):
                c, v = term.args
                if c.__class__ not in native_numeric_types:
                    return None
            elif getattr(term, "is_variable_type", lambda: False)():
                c, v = 1, term
            else:
                return None
            if v.fixed:
                const += c * v.value
            else:
                coefs[id(v)] = coefs.get(id(v), 0) + c
        return [self._col[k] for k in coefs], [float(c) for c in coefs.values()], float(const)

    @staticmethod
    def _family_intact(con, fd):
        """A family is evaluated fast only while the Pyomo component is still what ocframe built."""
        datas = list(con.values())
        if len(datas) != len(fd.exprs) or not all(cd.active for cd in datas):
            return False
        return all(cd.expr is e for cd, e in zip(datas, fd.exprs))

    def _build_constraints(self, model):
        self._families = []  # (FamilyData, Inputs, row0)
        self._generic = []  # (row, body, vars, cols): nonlinear rows handled generically
        lin_r, lin_c, lin_v, lin_const = [], [], [], {}
        lb, ub, datas = [], [], []
        row = 0
        for con in model.component_objects(pyo.Constraint, active=True, sort=True):
            fd = getattr(con, "_ocframe_family", None)
            if fd is not None and self._family_intact(con, fd):
                inp = Inputs(fd, self._resolve, self._n)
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
        self._obj_terms = []  # (coef, FamilyData, Inputs)
        self._obj_generic = None
        terms = getattr(self._objective, "_ocframe_terms", None)
        intact = terms is not None and expr is getattr(self._objective, "_ocframe_expr", None) and all(
            comp.expr is comp._ocframe_family.expr for _, comp in terms)
        if intact:
            for coef, comp in terms:
                fd = comp._ocframe_family
                self._obj_terms.append((float(coef), fd, Inputs(fd, self._resolve, self._n)))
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
        self._hess_scatter = Scatter(rows, cols, (self._n, self._n))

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
    def _z(self, inp):
        """A family's inputs at the current primals, computed once per primal vector: Ipopt asks
        for the constraints, their Jacobian and the Hessian at the same point. The vector is
        replaced, never changed in place (set_primals copies), so its identity says it is the same."""
        hit = self._zs.get(id(inp))
        if hit is None or hit[0] is not self._x:
            hit = self._zs[id(inp)] = (self._x, inp.z(self._x))
        return hit[1]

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
            total += coef * float(fd.weights @ fd.family.value(self._z(inp), fd.params)[:, 0])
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
                jv = fd.family.jacobian(self._z(inp), fd.params)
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
            vals = fd.family.value(self._z(inp), fd.params).ravel()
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
            vals = inp.jac_values(fd.family.jacobian(self._z(inp), fd.params))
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
            parts.append(inp.hess_values(f.hessian(self._z(inp), lam, fd.params)))
        sigma = self._obj_factor * self._sense
        for coef, fd, inp in self._obj_terms:
            lam = (sigma * coef * fd.weights)[:, None]
            parts.append(inp.hess_values(fd.family.hessian(self._z(inp), lam, fd.params)))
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

    def term_values(self):
        """{id(FamilyData): value} of every cost term the objective sums (without its
        coefficient), at the values the Pyomo model holds (after a solve, its solution), from the
        compiled families: Pyomo's own value of a term walks an expression of every quadrature
        point, half a second of reading each giant-circle round. {} when the objective is
        evaluated generically."""
        x = self.init_primals()
        return {id(fd): float(fd.weights @ fd.family.value(inp.z(x), fd.params)[:, 0]) for _, fd, inp in self._obj_terms}

    def load_into_model(self, x):
        """Write a primal vector back into the Pyomo variables."""
        for v, val in zip(self._vars, x):
            v.set_value(float(val), skip_validation=True)
