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
  NLP in :mod:`ocframe.solver.nlp` uses the record and never walks the expressions.
"""
from __future__ import annotations

import importlib.util
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pyomo.environ as pyo
import sympy as sp

from ocframe.codegen.cache import cache_dir, files_digest
from ocframe.codegen.family import Family, compile_family
from ocframe.codegen.files import write_atomic


@dataclass
class FamilyData:
    """What the fast evaluator needs of one family placed at P points.

    inputs[p][k] is the Pyomo VarData feeding input k of the family at its p-th point; params is
    (P, n_par); lower/upper are (P, n_out) (constraints) and weights (P,) (cost terms, where the
    value is sum_p weights[p] * f(z_p)). mask (P, n_out), when not None, says which rows exist at
    each point: the Pyomo component has ``[p, r]`` only where it is True, the NLP a row only there.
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
    symbols: tuple = ()  # the SymPy symbol of each input
    # What the Pyomo component held when ocframe built it; the fast NLP falls back to the generic
    # path for a component a user has since edited (a row deactivated, a body replaced).
    exprs: list = field(default_factory=list)
    expr: object = None
    qualified_name: str = ""
    mask: np.ndarray | None = None

    def held(self):
        """Flat indices (point-major) of the rows that exist, or None when every row does."""
        return None if self.mask is None else np.flatnonzero(self.mask)

    def existing(self):
        """A fresh (P, n_out) bool array: True where a row exists."""
        return np.ones(self.lower.shape, bool) if self.mask is None else self.mask.copy()

    def spread(self, values, row0, held=None):
        """This family's values in the NLP-wide ``values`` (one per existing row, in row order,
        from ``row0``) as a new flat (P * n_out) array, 0 where a row does not exist; ``held``:
        self.held(), when the caller has it already."""
        held = self.held() if held is None else held
        if held is None:
            return np.array(values[row0:row0 + self.lower.size], float)
        out = np.zeros(self.lower.size)
        out[held] = values[row0:row0 + len(held)]
        return out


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


def _source(expr, names: dict, lines: list) -> str:
    """Python source of a SymPy expression in terms of ``names`` (symbol -> name), one statement per
    operation appended to ``lines``: flat, so no expression is too deep for the parser. Add and Mul
    fold left from 0 and 1, and Pow is sqrt, 1/x or **, as ocframe built the Pyomo trees before."""
    if expr in names:
        return names[expr]
    if expr.is_Number or expr in (sp.pi, sp.E):
        return repr(float(expr))
    if isinstance(expr, (sp.Add, sp.Mul)):
        start, op = ("0", " + ") if isinstance(expr, sp.Add) else ("1", " * ")
        code = op.join([start] + [_source(a, names, lines) for a in expr.args])
    elif isinstance(expr, sp.Pow):
        base = _source(expr.base, names, lines)
        if expr.exp == sp.Rational(1, 2):
            code = f"sqrt({base})"
        elif expr.exp.is_Integer and int(expr.exp) == -1:
            code = f"1.0 / {base}"
        else:
            code = f"{base} ** {_source(expr.exp, names, lines)}"
    elif isinstance(expr, sp.Abs):
        code = f"abs({_source(expr.args[0], names, lines)})"
    else:
        fn = next((f.__name__ for f in _UNARY if isinstance(expr, f)), None)
        if fn is None:
            raise NotImplementedError(f"ocframe cannot convert {type(expr).__name__} ({expr}) to Pyomo")
        code = f"{fn}({_source(expr.args[0], names, lines)})"
    tmp = f"_t{len(lines)}"
    lines.append(f"    {tmp} = {code}")
    names[expr] = tmp
    return tmp


def _converter_source(exprs, inputs, params):
    """The source of a module defining ``_rows(inputs..., params...)``: the rows as Pyomo
    expressions, their common subexpressions computed once."""
    reps, reduced = sp.cse(list(exprs), symbols=sp.numbered_symbols("_pw"))
    args = [f"_a{i}" for i in range(len(inputs) + len(params))]
    names = dict(zip(tuple(inputs) + tuple(params), args))
    lines = []
    for sym, sub in reps:
        names[sym] = _source(sub, names, lines)
    out = [_source(r, names, lines) for r in reduced]
    return "from pyomo.environ import {}\n\n\ndef _rows({}):\n{}\n    return [{}]\n".format(
        ", ".join(sorted({f.__name__ for f in _UNARY} | {"sqrt"})), ", ".join(args), "\n".join(lines) or "    pass",
        ", ".join(out))


def _converter(exprs, inputs, params, key=None):
    """A Python function (inputs..., params...) -> the rows as Pyomo expressions. With ``key`` (the
    family's disk-cache key) its module is kept in the code cache beside the family, so that a
    warm process skips the common-subexpression search (most of a first build of the main
    problem's families: docs/benchmarks.md); the key names this module's text too, so an edit of
    the converter makes new files."""
    if key is None:
        env = {}
        exec(compile(_converter_source(exprs, inputs, params), "<ocframe pyomo rows>", "exec"), env)
        return env["_rows"]
    path = cache_dir() / f"{key}-rows-{files_digest(str(Path(__file__).parent), ('pointwise.py',))}.py"
    mod = _load_rows(path)
    if mod is None:
        try:
            write_atomic(path, _converter_source(exprs, inputs, params))
        except OSError:  # an unwritable cache: from memory
            return _converter(exprs, inputs, params)
        mod = _load_rows(path)
    return mod._rows if mod is not None else _converter(exprs, inputs, params)


def _load_rows(path):
    """The module of a cached converter (its bytecode cached by Python), None if missing or broken."""
    if not path.is_file():
        return None
    try:
        spec = importlib.util.spec_from_file_location(f"_ocframe_rows_{path.stem.replace('-', '_')}", path)
        mod = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(mod)
        return mod if callable(getattr(mod, "_rows", None)) else None
    except Exception:  # a corrupt cache file is written again, never fatal
        return None


_CONVERTERS: dict = {}


class _PyomoBuilder:
    """Converts one family's SymPy rows to Pyomo, point by point, sharing its common subexpressions.

    The rows become a Python function of a point's Pyomo objects once per process (cached by rows,
    inputs and parameters: every refinement round rebuilds the same families; on disk by the
    family's key), so a point costs Pyomo's operator calls only, not a walk of the SymPy tree and
    SymPy's float conversions, which halves a build."""

    def __init__(self, exprs, inputs, params, key=None):
        memo = (tuple(exprs), tuple(inputs), tuple(params))
        if memo not in _CONVERTERS:
            _CONVERTERS[memo] = _converter(exprs, inputs, params, key)
        self._fn = _CONVERTERS[memo]

    def rows(self, in_values, par_values):
        return self._fn(*in_values, *(float(v) for v in par_values))


def as_rows(exprs) -> list:
    """A constraint's or integrand's ``exprs`` (one expression, a list, a Matrix) as a list of rows."""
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
                          lower, upper, points, labels=(), mask=None) -> FamilyData:
    """Place the rows ``exprs`` at every point as ``block.<name>[p, row]`` with lower/upper bounds.

    symbols: the candidate input symbols; point_vars(p) -> {symbol: VarData} for the p-th point;
    param_values (P, n_par). lower/upper broadcast to (P, n_rows); None or +-inf means unbounded.
    mask (P, n_rows) bool: only these rows (a point left without any is left out); a row unbounded
    on both sides is left out as well.
    """
    rows = as_rows(exprs)
    inputs = used_inputs(rows, symbols)
    fam = compile_family(f"{name}", rows, inputs, params)
    P, m = len(points), len(rows)
    lo = np.broadcast_to(np.asarray(-np.inf if lower is None else lower, float), (P, m)).copy()
    up = np.broadcast_to(np.asarray(np.inf if upper is None else upper, float), (P, m)).copy()
    par = np.asarray(param_values, float).reshape(P, len(params))
    free = np.isneginf(lo) & np.isposinf(up)  # no bound on either side (a joint a table leaves out)
    if free.any():  # is no constraint: Pyomo refuses a row (None, body, None)
        mask = ~free if mask is None else np.asarray(mask, bool).reshape(P, m) & ~free
    if mask is not None:
        mask = np.asarray(mask, bool).reshape(P, m)
        some = mask.any(axis=1)
        points, lo, up, par, mask = np.asarray(points)[some], lo[some], up[some], par[some], mask[some]
        P = len(points)
        if mask.all():
            mask = None
    vars_at = [[point_vars(p)[s] for s in inputs] for p in points]
    builder = _PyomoBuilder(rows, inputs, params, fam.key)
    bodies = {}
    for i, p in enumerate(points):
        for r, body in enumerate(builder.rows(vars_at[i], par[i])):
            bodies[i, r] = body

    def rule(_, i, r):
        if mask is not None and not mask[i, r]:
            return pyo.Constraint.Skip
        lb = None if math.isinf(lo[i, r]) else float(lo[i, r])
        ub = None if math.isinf(up[i, r]) else float(up[i, r])
        body = bodies[i, r]
        if lb is not None and ub is not None and lb == ub:
            return body == lb
        return (lb, body, ub)

    con = pyo.Constraint(range(P), range(m), rule=rule)
    block.add_component(name, con)
    data = FamilyData(name, fam, vars_at, par, lower=lo, upper=up, points=np.asarray(points),
                      labels=tuple(labels), symbols=tuple(inputs), mask=mask)
    data.exprs = [cd.expr for cd in con.values()]
    data.qualified_name = con.name  # "<block>.<name>", how results refer to the family
    con._ocframe_family = data
    return data


def drop_rows(con, keep):
    """Deletes the rows of a family's component where ``keep`` (P, n_out) is False."""
    fd = con._ocframe_family
    mask = fd.existing()
    for i, r in zip(*np.nonzero(mask & ~keep)):
        del con[int(i), int(r)]
    fd.mask = None if (mask & keep).all() else mask & keep
    fd.exprs = [cd.expr for cd in con.values()]


def add_integral_family(block, name, integrand, symbols, point_vars, params, param_values,
                        weights, points) -> FamilyData:
    """``block.<name>`` = sum_p weights[p] * integrand(z_p): a Pyomo Expression of a cost term."""
    rows = as_rows(integrand)
    inputs = used_inputs(rows, symbols)
    fam = compile_family(f"{name}", rows, inputs, params)
    P = len(points)
    vars_at = [[point_vars(p)[s] for s in inputs] for p in points]
    par = np.asarray(param_values, float).reshape(P, len(params))
    w = np.asarray(weights, float)
    total = 0.0
    builder = _PyomoBuilder(rows, inputs, params, fam.key)
    for i in range(P):
        total = total + float(w[i]) * builder.rows(vars_at[i], par[i])[0]
    expr = pyo.Expression(expr=total)
    block.add_component(name, expr)
    data = FamilyData(name, fam, vars_at, par, weights=w, points=np.asarray(points), symbols=tuple(inputs))
    data.expr = expr.expr
    expr._ocframe_family = data
    return data
