"""Pointwise families: SymPy functions of one time point, placed into a Pyomo model.

Every nonlinear part of an ocframe problem -- the dynamics, torque bounds, contact forces, the cost
integrands -- is a function of the variables of a single time point p (q_p, q'_p, q''_p, tau_p and
any auxiliary variables a plugin declares) and of its time t_p. Such a *family* is compiled once from
SymPy with its exact Jacobian and Hessian and evaluated vectorized over all its points.

This module puts a family into a Pyomo model twice over:

* as ordinary Pyomo components (an indexed ``Constraint`` over (point, row), or an ``Expression`` for a
  cost term), whose bodies are real Pyomo expressions converted from the same SymPy expressions --
  the Pyomo model stays the single source of truth, and ``pyomo.environ.value`` gives every number;
* as a :class:`FamilyData` record attached to that component (``component._ocframe_family``), holding
  the compiled family and, per point, the Pyomo variable data objects that feed its inputs. The fast
  NLP in :mod:`ocframe._nlp` uses the record and never walks the expressions.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pyomo.environ as pyo
import sympy as sp

from ._codegen import Family, compile_family


@dataclass
class FamilyData:
    """What the fast evaluator needs of one family placed at P points.

    inputs[p][k] is the Pyomo VarData feeding input k of the family at its p-th point; params is
    (P, n_par); lower/upper are (P, n_out) (constraints) and weights (P,) (cost terms, where the
    value is sum_p weights[p] * f(z_p)).
    """

    name: str
    family: Family
    inputs: list  # P lists of VarData
    params: np.ndarray
    lower: np.ndarray | None = None
    upper: np.ndarray | None = None
    weights: np.ndarray | None = None
    points: np.ndarray = field(default_factory=lambda: np.zeros(0, int))
    labels: tuple = ()
    # What the Pyomo component held when ocframe built it; the fast NLP falls back to the generic
    # path for a component a user has since edited (a row deactivated, a body replaced).
    exprs: list = field(default_factory=list)
    expr: object = None
    qualified_name: str = ""


_UNARY = {
    sp.sin: pyo.sin,
    sp.cos: pyo.cos,
    sp.tan: pyo.tan,
    sp.exp: pyo.exp,
    sp.log: pyo.log,
    sp.atan: pyo.atan,
    sp.asin: pyo.asin,
    sp.acos: pyo.acos,
    sp.tanh: pyo.tanh,
}


def _pyomo_of(expr, env: dict):
    """A Pyomo expression of a SymPy expression; env maps symbols (and cse temporaries) to Pyomo."""
    if expr in env:
        return env[expr]
    if expr.is_Number:
        return float(expr)
    if isinstance(expr, sp.Add):
        out = 0
        for a in expr.args:
            out = out + _pyomo_of(a, env)
        return out
    if isinstance(expr, sp.Mul):
        out = 1
        for a in expr.args:
            out = out * _pyomo_of(a, env)
        return out
    if isinstance(expr, sp.Pow):
        base = _pyomo_of(expr.base, env)
        if expr.exp == sp.Rational(1, 2):
            return pyo.sqrt(base)
        if expr.exp.is_Integer and int(expr.exp) == -1:
            return 1.0 / base
        return base ** _pyomo_of(expr.exp, env)
    if isinstance(expr, sp.Abs):
        return abs(_pyomo_of(expr.args[0], env))
    for fn, pfn in _UNARY.items():
        if isinstance(expr, fn):
            return pfn(_pyomo_of(expr.args[0], env))
    if expr in (sp.pi, sp.E):
        return float(expr)
    raise NotImplementedError(f"ocframe cannot convert {type(expr).__name__} ({expr}) to Pyomo")


class _PyomoBuilder:
    """Converts one family's SymPy rows to Pyomo, point by point, sharing its common subexpressions."""

    def __init__(self, exprs, inputs, params):
        self.inputs, self.params = tuple(inputs), tuple(params)
        self.reps, self.reduced = sp.cse(list(exprs), symbols=sp.numbered_symbols("_pw"))

    def rows(self, in_values, par_values):
        env = dict(zip(self.inputs, in_values))
        env.update({s: float(v) for s, v in zip(self.params, par_values)})
        for sym, sub in self.reps:
            env[sym] = _pyomo_of(sub, env)
        return [_pyomo_of(r, env) for r in self.reduced]


def _as_rows(exprs) -> list:
    if isinstance(exprs, sp.MatrixBase):
        return list(exprs)
    if isinstance(exprs, (list, tuple)):
        return [sp.sympify(e) for e in exprs]
    return [sp.sympify(exprs)]


def used_inputs(exprs, candidates) -> list:
    """The candidate symbols that the expressions use, in candidate order (keeps families small)."""
    free = set().union(*(sp.sympify(e).free_symbols for e in exprs)) if exprs else set()
    return [s for s in candidates if s in free]


def add_constraint_family(block, name, exprs, symbols, point_vars, params, param_values,
                          lower, upper, points, labels=()) -> FamilyData:
    """Place the rows ``exprs`` at every point as ``block.<name>[p, row]`` with lower/upper bounds.

    symbols: the candidate input symbols; point_vars(p) -> {symbol: VarData} for the p-th point;
    param_values (P, n_par). lower/upper broadcast to (P, n_rows); None or +-inf means unbounded.
    """
    rows = _as_rows(exprs)
    inputs = used_inputs(rows, symbols)
    fam = compile_family(f"{name}", rows, inputs, params)
    P, m = len(points), len(rows)
    lo = np.broadcast_to(np.asarray(-np.inf if lower is None else lower, float), (P, m)).copy()
    up = np.broadcast_to(np.asarray(np.inf if upper is None else upper, float), (P, m)).copy()
    vars_at = [[point_vars(p)[s] for s in inputs] for p in points]
    par = np.asarray(param_values, float).reshape(P, len(params))
    builder = _PyomoBuilder(rows, inputs, params)
    bodies = {}
    for i, p in enumerate(points):
        for r, body in enumerate(builder.rows(vars_at[i], par[i])):
            bodies[i, r] = body

    def rule(_, i, r):
        lb = None if math.isinf(lo[i, r]) else float(lo[i, r])
        ub = None if math.isinf(up[i, r]) else float(up[i, r])
        body = bodies[i, r]
        if lb is not None and ub is not None and lb == ub:
            return body == lb
        return (lb, body, ub)

    con = pyo.Constraint(range(P), range(m), rule=rule)
    block.add_component(name, con)
    data = FamilyData(name, fam, vars_at, par, lower=lo, upper=up, points=np.asarray(points),
                      labels=tuple(labels))
    data.exprs = [cd.expr for cd in con.values()]
    data.qualified_name = con.name  # "<block>.<name>", how results refer to the family
    con._ocframe_family = data
    return data


def add_integral_family(block, name, integrand, symbols, point_vars, params, param_values,
                        weights, points) -> FamilyData:
    """``block.<name>`` = sum_p weights[p] * integrand(z_p): a Pyomo Expression of a cost term."""
    rows = _as_rows(integrand)
    inputs = used_inputs(rows, symbols)
    fam = compile_family(f"{name}", rows, inputs, params)
    P = len(points)
    vars_at = [[point_vars(p)[s] for s in inputs] for p in points]
    par = np.asarray(param_values, float).reshape(P, len(params))
    w = np.asarray(weights, float)
    total = 0.0
    builder = _PyomoBuilder(rows, inputs, params)
    for i in range(P):
        total = total + float(w[i]) * builder.rows(vars_at[i], par[i])[0]
    expr = pyo.Expression(expr=total)
    block.add_component(name, expr)
    data = FamilyData(name, fam, vars_at, par, weights=w, points=np.asarray(points))
    data.expr = expr.expr
    expr._ocframe_family = data
    return data
