"""From a problem to one Pyomo model: the parameterization's time points, then every plugin's rows.

The public part -- what a parameterization plugin needs (docs/plugins.md, "Writing a
parameterization") -- is ``Transcription``, ``add_pointwise_variables``,
``guess_trajectory`` (the problem's initial guess as functions of time) and
``add_constraint_family`` (rows over any grouping of variables, e.g. the elements of a
collocation whose equations are nonlinear, compiled once and evaluated vectorized). The rest is
ocframe's own assembly.

A parameterization plugin returns a ``Transcription``: a ``pyomo.environ.ConcreteModel``
holding, at each of its P time points p, ``q[p, j]``, ``qd[p, j]``, ``qdd[p, j]`` and ``tau[p, j]``
-- variables linked to its own parameters by linear constraints (the collocation equations) or
linear Expressions of them (the spline's q, q', q'') -- plus named sets of points where things are
imposed. This module
then adds, in this order and always under the same component names:

* ``dynamics[i, j]`` -- equations of motion M q'' + C + G - S^T tau - (contact forces) = 0 at the
  "dynamics" points, one row per coordinate of q (added after the plugins, which may contribute
  generalized forces; S selects the actuated coordinates; without such forces after the cost too,
  and only where some row or cost term reads the torques: drop_unread_torques);
* one ``Block`` per constraint plugin, ``c_<k>_<plugin>``, holding its families (and auxiliaries);
* one ``Block`` ``cost`` holding one ``Expression`` per cost term and the auxiliaries of the cost;
* the ``Objective`` ``objective`` = sum of coefficient * term;
* the ``Suffix`` ``scaling_factor`` (Pyomo's convention) for the torques and auxiliaries.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable

import numpy as np
import pyomo.environ as pyo
import sympy as sp
from pyomo.common.numeric_types import native_numeric_types
from pyomo.core.expr.numeric_expr import LinearExpression, MonomialTermExpression
from pyomo.core.expr.visitor import identify_variables

from ocframe.core.errors import OcframeError
from ocframe.core.protocols import AT, Context, Contribution
from ocframe.transcription.guess import guess_trajectory
from ocframe.transcription.pointwise import add_constraint_family, add_integral_family, as_rows, drop_rows, used_inputs
from ocframe.transcription.spline import interval_of

__all__ = ["Transcription", "add_pointwise_variables", "guess_trajectory", "add_constraint_family"]


@dataclass
class Transcription:
    """What a parameterization builds. ``sets`` maps each name of ``protocols.AT`` (and
    "dynamics") to point indices; ``weights`` are the quadrature weights (zero off quadrature)."""

    model: pyo.ConcreteModel
    times: np.ndarray
    sets: dict
    weights: np.ndarray
    # sample(t) -> dict(q=, qd=, qdd=, tau=) arrays (len(t), n) from the current variable values
    sample: Callable
    knots: np.ndarray
    info: dict = field(default_factory=dict)
    aux: dict = field(default_factory=dict)  # point -> {symbol: VarData}
    # Components that only define the jerk (``qddd`` and its linear equations), which ocframe
    # drops when no cost or constraint uses the jerk, so that the NLP does not carry them.
    jerk_components: tuple = ()
    # interpolate(values (P, k) at the "dynamics" points, t) -> (len(t), k): the parameterization's
    # own interpolant of pointwise values (collocation: the element's quadratic), used for
    # auxiliaries reported as trajectory columns (contact forces). None: not offered.
    interpolate: Callable | None = None
    # A free duration's Pyomo variable (None when the duration is fixed). ``times`` and ``weights``
    # are then those of the guessed duration; ocframe scales them by T / T_guess.
    duration_var: object = None
    # Interpolated points: p -> {"q": [...], "qd": [...], "qdd": [...], "tau": [...], "qddd": [...]}
    # of Pyomo objects (linear Expressions of the parameterization's variables) used instead of
    # q[p, j], ... at that point; and p -> (indices of "dynamics" points, coefficients): how a
    # quantity known at those points (an auxiliary declared there, e.g. a contact force) is
    # interpolated at p.
    expressions: dict = field(default_factory=dict)
    between: dict = field(default_factory=dict)
    # "dynamics" point -> (indices of other "dynamics" points, coefficients): a point that is no
    # collocation point (Radau's t = 0), whose auxiliaries declared at the "dynamics" points (contact
    # forces) ocframe sets after the solve to that combination of the others' (the first element's
    # polynomial there), for the reports. The solve leaves them to the point's own equations of
    # motion, which nothing else reads; held to the combination by equations, they made Ipopt
    # correct the inertia at every other iteration of a stance at rest (18 iterations, J 9e-9,
    # against 8 and 1e-23).
    extrapolated: dict = field(default_factory=dict)
    _extrapolated_aux: list = field(default_factory=list, repr=False)
    # point -> point_vars' answer, cleared where ocframe adds auxiliaries (every family asks for
    # every point, and answering again was a third of a dense build).
    _point_vars: dict = field(default_factory=dict, repr=False)
    # "dynamics" points whose torques nothing but the equations of motion read: ocframe drops those
    # rows and fixes the torques there, then sets them by inverse dynamics after the solve.
    unread_tau: np.ndarray = field(default_factory=lambda: np.zeros(0, int), repr=False)
    # Whether q and q' at the "knots" fix q between them (Context.knots_determine_motion), so that
    # a condition held at the knots holds along the elements: true of Hermite-Simpson's cubics, not
    # of a Radau element, whose interior points are variables of their own.
    knots_determine_motion: bool = True
    # Whether the torques may jump at the element ends (Radau: each element's torques are the
    # polynomial of its own collocation points). Then a continuous transition into this phase
    # lets them jump there too, as at any other element end, and a problem cut at an element end
    # is the same problem.
    torque_jumps: bool = False

    def point_vars(self, ctx: Context, p: int) -> dict:
        """{symbol: Pyomo object} at point p (read only: the answer is shared)."""
        if p in self._point_vars:
            return self._point_vars[p]
        self._point_vars[p] = out = self._collect_point_vars(ctx, p)
        return out

    def _collect_point_vars(self, ctx, p):
        m = self.model
        out = {}
        special = self.expressions.get(p)
        for key, syms, var in (("q", ctx.q, m.component("q")), ("qd", ctx.qd, m.component("qd")),
                               ("qdd", ctx.qdd, m.component("qdd")), ("tau", ctx.tau, m.component("tau")),
                               ("qddd", ctx.qddd, m.component("qddd"))):
            if special is not None:
                if key in special and (key != "qddd" or var is not None):
                    out.update(zip(syms, special[key]))
                continue
            if var is None:
                continue
            for j in range(len(syms)):
                out[syms[j]] = var[p, j]
        if self.duration_var is not None:
            out[ctx.duration_symbol] = self.duration_var
        out.update(self.aux.get(p, {}))
        return out


def add_pointwise_variables(m, n_points, ctx: Context, names=("q", "qd", "qdd", "tau")):
    """q, qd, qdd [p, j] (one per coordinate) and tau [p, a] (one per actuated coordinate): what
    every parameterization exposes at its points, as variables (a parameterization may instead
    define some as linear Pyomo Expressions of its own variables, as the spline does for q, q', q'')."""
    P = range(n_points)
    for name in names:
        m.add_component(name, pyo.Var(P, range(len(ctx.tau) if name == "tau" else len(ctx.q)), initialize=0.0))


def _points(tr: Transcription, at: str, who: str):
    if at not in tr.sets:
        raise OcframeError(f"{who}: 'at' must be one of {', '.join(AT)}, given {at!r}")
    return np.asarray(tr.sets[at], int)


def _params(tr, pts):
    return tr.times[pts][:, None]


def _free_time(ctx, tr, expr):
    """With a free duration the parameter t of a point is its time at the guessed duration: the
    true time is t T / T_guess."""
    if tr.duration_var is None:  # a fixed duration: the symbol T is a number
        rep = {ctx.duration_symbol: sp.Float(ctx.duration)}
    else:
        rep = {ctx.t: ctx.t * ctx.duration_symbol / ctx.duration}
    if isinstance(expr, (list, tuple)):
        return [sp.sympify(e).xreplace(rep) for e in expr]
    if isinstance(expr, sp.MatrixBase):
        return expr.xreplace(rep)
    return sp.sympify(expr).xreplace(rep)


def held_points(tr: Transcription, pts, pieces, n_rows):
    """Where a family's rows are held when refinement holds each between the knots only on some
    subintervals (``pieces``: one list of indices of subintervals between consecutive ``tr.knots``
    per row): at the knots, and at every point inside those subintervals. Returns the points and
    the (point, row) mask."""
    pts = np.asarray(pts, int)
    piece = interval_of(tr.knots, tr.times[pts])
    pieces = list(pieces) or [()] * n_rows
    mask = np.isin(pts, tr.sets["knots"])[:, None] | np.column_stack(
        [np.isin(piece, np.asarray(list(p), int)) for p in pieces])
    some = mask.any(axis=1)
    return pts[some], mask[some]


def _place(block, ctx: Context, tr: Transcription, contrib: Contribution, who: str, hold=None):
    symbols = _all_symbols(ctx, tr)
    for aux in contrib.auxiliaries:
        pts = _points(tr, aux.at, who)
        var = pyo.Var(range(len(pts)), range(len(aux.symbols)), bounds=(aux.lower, aux.upper))
        block.add_component(f"aux_{aux.name}", var)
        _initialize(var, aux, pts, symbols, ctx, tr)
        for i, p in enumerate(pts):
            tr.aux.setdefault(int(p), {}).update({s: var[i, k] for k, s in enumerate(aux.symbols)})
        pos = {int(p): i for i, p in enumerate(pts)}
        if aux.at == "dynamics" and tr.between:  # along the interpolant at the interpolated points
            for p, (idx, coef) in tr.between.items():
                tr.aux.setdefault(int(p), {}).update({s: sum(float(c) * var[pos[int(i)], k] for i, c in zip(idx, coef)
                                                             if c != 0.0) for k, s in enumerate(aux.symbols)})
        if aux.at == "dynamics" and tr.extrapolated:
            tr._extrapolated_aux.append((var, pos, len(aux.symbols)))
        tr._point_vars.clear()
        ctx_syms = tuple(aux.symbols)
        symbols = symbols + ctx_syms
    fams = []
    for c in contrib.constraints:
        pts = _points(tr, c.at, f"{who}, constraint {c.name!r}")
        if c.except_at:
            pts = pts[~np.isin(pts, _points(tr, c.except_at, f"{who}, constraint {c.name!r}"))]
        mask = None
        if c.at == "path" and hold is not None:
            pts, mask = held_points(tr, pts, hold.get(f"{block.local_name}.{c.name}", ()), len(as_rows(c.exprs)))
        _check_symbols(c.exprs, symbols, tr, ctx, pts, f"{who}, constraint {c.name!r}")
        fams.append(add_constraint_family(
            block, c.name, _free_time(ctx, tr, c.exprs), symbols, lambda p: tr.point_vars(ctx, p), (ctx.t,),
            _params(tr, pts), c.lower, c.upper, pts, labels=c.labels, mask=mask))
    terms = []
    for term in contrib.terms:
        pts = _points(tr, "quadrature", who)
        _check_symbols([term.integrand], symbols, tr, ctx, pts, f"{who}, term {term.name!r}")
        integrand = _free_time(ctx, tr, term.integrand)
        if tr.duration_var is not None:  # the quadrature weights are those of the guessed duration
            integrand = integrand * ctx.duration_symbol / ctx.duration
        add_integral_family(block, term.name, integrand, symbols, lambda p: tr.point_vars(ctx, p),
                            (ctx.t,), _params(tr, pts), tr.weights[pts], pts)
        terms.append((term.coefficient, block.component(term.name)))
    return fams, terms


def _initialize(var, aux, pts, symbols, ctx, tr):
    """Auxiliary start values: a number, or SymPy expressions (one per symbol) of the point's
    variables, evaluated at their initial values (e.g. p+ = max(q' tau, 0))."""
    init = aux.init
    if isinstance(init, (int, float)):
        for idx in var:
            var[idx].set_value(float(init))
        return
    rows = list(init) if isinstance(init, (list, tuple, sp.MatrixBase)) else [init]
    # Only the symbols the expressions read: pyo.value of a spline's q(t_p) Expression walks its
    # tree, and evaluating every symbol at every point doubled a build.
    used = used_inputs(rows, symbols)
    f = sp.lambdify(used, rows, "numpy")
    for i, p in enumerate(pts):
        pv = tr.point_vars(ctx, int(p))
        vals = f(*[value_of(pv[s]) if s in pv else 0.0 for s in used])
        for k in range(len(aux.symbols)):
            var[i, k].set_value(float(vals[k]))


def value_of(obj):
    """pyo.value of a point's variable or expression, a sum of variables with constant
    coefficients (the spline's q(t_p), collocation's interpolants) read off its terms: the same
    sum in Pyomo's order, without its expression walker (0.4 s of starting the auxiliaries of each
    build of the main problem, docs/benchmarks.md)."""
    expr = obj if isinstance(obj, LinearExpression) else getattr(obj, "expr", None)
    if isinstance(expr, LinearExpression):
        total = 0
        for term in expr.args:
            if isinstance(term, MonomialTermExpression):
                c, v = term.args
                if c.__class__ not in native_numeric_types or v.value is None:
                    return pyo.value(obj)
                total += c * v.value
            elif getattr(term, "is_variable_type", lambda: False)() and term.value is not None:
                total += term.value
            else:
                return pyo.value(obj)
        return total
    return pyo.value(obj)


def _all_symbols(ctx, tr):
    jerk = ctx.qddd if tr.model.component("qddd") is not None else ()
    free = (ctx.duration_symbol,) if tr.duration_var is not None else ()
    return ctx.q + ctx.qd + ctx.qdd + ctx.tau + jerk + free


def _check_symbols(exprs, symbols, tr, ctx, pts, who):
    rows = list(exprs) if isinstance(exprs, (list, tuple, sp.MatrixBase)) else [exprs]
    free = set()
    for e in rows:
        free |= sp.sympify(e).free_symbols
    free.discard(ctx.t)
    free.discard(ctx.duration_symbol)
    unknown = free - set(symbols)
    if unknown:
        raise OcframeError(f"{who}: uses symbols {sorted(map(str, unknown))} that are not pointwise "
                           "variables of the problem (q, qd, qdd, tau, t, declared auxiliaries, and "
                           "qddd with a parameterization that provides the jerk)")
    for p in pts:
        pv = tr.point_vars(ctx, int(p))
        missing = [s for s in free if s not in pv]
        if missing:
            raise OcframeError(f"{who}: auxiliaries {sorted(map(str, missing))} are not defined at the "
                               f"point t = {tr.times[p]:g}; declare them 'at' the same points")


def applied_forces(ctx: Context, forces=()):
    """The right-hand side of the equations of motion, one SymPy expression per coordinate of q:
    S^T tau (the torques on the actuated coordinates) plus the plugins' generalized forces."""
    rhs = [sp.S.Zero] * len(ctx.q)
    for a, j in enumerate(ctx.model.actuated_index):
        rhs[j] = ctx.tau[a]
    for gf in forces:
        rhs = [r + sp.sympify(g) for r, g in zip(rhs, gf)]
    return rhs


def add_dynamics(ctx: Context, tr: Transcription, forces=(), force_symbols=(), points=None):
    """The equations of motion at the "dynamics" points (or ``points``); ``forces``: the plugins'
    generalized forces (lists of n expressions). A fully actuated model without forces keeps the
    residual M q'' + C + G - tau it always had."""
    model = ctx.model
    if not model.underactuated and not forces:
        residual = model.sym_inverse_dynamics() - sp.Matrix(ctx.tau)
    else:
        residual = model.sym_inverse_dynamics() - sp.Matrix(applied_forces(ctx, forces))
    pts = np.asarray(tr.sets["dynamics"] if points is None else points, int)
    return add_constraint_family(
        tr.model, "dynamics", residual if tr.duration_var is None else _free_time(ctx, tr, residual),
        _all_symbols(ctx, tr) + tuple(force_symbols), lambda p: tr.point_vars(ctx, p),
        (ctx.t,), _params(tr, pts), 0.0, 0.0, pts, labels=ctx.joint_names)


def add_contribution(ctx, tr, name, contrib: Contribution, who, hold=None):
    """A plugin's Block; ``hold`` ({"<block>.<constraint>": pieces per row}, dense-mode refinement's):
    where each row of a path constraint is held between the knots (None: at every path point)."""
    block = pyo.Block()
    tr.model.add_component(name, block)
    return _place(block, ctx, tr, contrib, who, hold)


def drop_repeated_rows(tr: Transcription, placed):
    """Where two constraint rows are the same expression at the same point and the bounds of one
    lie within the other's (a problem's joint range inside the safeguards' range of the same joint),
    only the tighter row is kept (the first of equal ones). Held twice, both rows go active
    together: their gradients are equal, which breaks Ipopt's constraint qualification (and costs
    iterations, docs/benchmarks.md).
    ``placed``: (PointwiseConstraint, FamilyData) pairs in the order the plugins were placed."""
    rows = {}
    for c, fd in placed:
        for r, e in enumerate(as_rows(c.exprs)):
            rows.setdefault(e, []).append((fd, r))
    keep = {}
    for same in rows.values():
        if len(same) < 2:
            continue
        for k, (b, rb) in enumerate(same):
            kb = keep.setdefault(id(b), b.existing())
            at_b = {int(p): i for i, p in enumerate(b.points)}
            for j, (a, ra) in enumerate(same):
                if a is b and ra == rb:
                    continue
                ka = keep.setdefault(id(a), a.existing())
                for ia, p in enumerate(a.points):
                    ib = at_b.get(int(p))
                    if ib is None or not (ka[ia, ra] and kb[ib, rb]):
                        continue
                    la, ua, lb, ub = a.lower[ia, ra], a.upper[ia, ra], b.lower[ib, rb], b.upper[ib, rb]
                    if la >= lb and ua <= ub and (j < k or la > lb or ua < ub):
                        kb[ib, rb] = False
    for c, fd in placed:
        if id(fd) in keep and not keep[id(fd)].all():
            drop_rows(tr.model.find_component(fd.qualified_name), keep[id(fd)])


def hold_equal_torques(ctx: Context, tr: Transcription, placed):
    """A joint whose torque bounds are equal (lower = upper = c) along the whole path, the way a
    joint was made passive before models said ``passive = true``, gets its torque fixed at c at
    every point instead of the rows tau = c. Held as rows, the equalities were fine at the knots,
    but dense mode holds path rows at points between them too, where the torque is an interpolant
    of the torques at the points: more equalities than that torque's variables (Ipopt: "too few
    degrees of freedom"). Fixed, they leave the NLP (as ocframe's other fixed variables do).
    Returns [(joint name, c)], the joints so treated; their rows in any family are dropped."""
    tau = tr.model.component("tau")
    if tau is None:
        return []
    held = {}
    for c, fd in placed:
        if c.at not in ("path", "all"):
            continue
        keep = fd.existing()
        for r, e in enumerate(as_rows(c.exprs)):
            if e not in ctx.tau or not keep[:, r].any():
                continue
            lo, up = fd.lower[keep[:, r], r], fd.upper[keep[:, r], r]
            if np.isfinite(lo[0]) and np.all(lo == lo[0]) and np.all(up == lo[0]):
                held.setdefault(e, float(lo[0]))
    if not held:
        return []
    for e, value in held.items():
        a = ctx.tau.index(e)
        for (p, k), v in tau.items():
            if k == a:
                v.fix(value)
    for c, fd in placed:
        keep = fd.existing()
        rows = [r for r, e in enumerate(as_rows(c.exprs)) if e in held and keep[:, r].any()]
        for r in rows:
            value = held[as_rows(c.exprs)[r]]
            if np.any(fd.lower[keep[:, r], r] > value) or np.any(fd.upper[keep[:, r], r] < value):
                raise OcframeError(
                    f"{ctx.actuated_names[ctx.tau.index(as_rows(c.exprs)[r])]}: torque bounds lower = upper = "
                    f"{value:g} N m and a constraint {c.name!r} that excludes {value:g}; remove one")
            keep[:, r] = False
        if rows:
            drop_rows(tr.model.find_component(fd.qualified_name), keep)
    return [(ctx.actuated_names[ctx.tau.index(e)], v) for e, v in held.items()]


def rows_as_variable_bounds(tr: Transcription, placed):
    """A row that is one variable between constant bounds (a torque bound where tau is a variable
    of the point) becomes that variable's bounds: Ipopt holds a bound by its barrier term alone,
    without the row and the slack a row adds to every KKT system. The family keeps its FamilyData
    (the dense-grid checks and drop_unread_torques read it); only its rows there are dropped, and
    recorded in ``fd.as_bounds`` ((point, row, VarData)) for their multipliers (z_U - z_L, each
    side where the row's bound is the variable's).
    ``placed``: (PointwiseConstraint, FamilyData) pairs."""
    for c, fd in placed:
        fd.as_bounds = []
        keep = fd.existing()
        for r, e in enumerate(as_rows(c.exprs)):
            if not e.is_Symbol or e not in fd.symbols:
                continue
            k = fd.symbols.index(e)
            for i in np.nonzero(keep[:, r])[0]:
                v = fd.inputs[i][k]
                if not getattr(v, "is_variable_type", lambda: False)() or v.fixed:
                    continue
                lo, up = float(fd.lower[i, r]), float(fd.upper[i, r])
                if lo == up:  # an equality stays a row: its multiplier, Ipopt's fixed variables aside
                    continue
                if math.isfinite(lo):
                    v.setlb(lo if v.lb is None else max(v.lb, lo))
                if math.isfinite(up):
                    v.setub(up if v.ub is None else min(v.ub, up))
                keep[i, r] = False
                fd.as_bounds.append((int(i), r, v))
        if fd.as_bounds:
            drop_rows(tr.model.find_component(fd.qualified_name), keep)


def drop_unused_jerk(tr: Transcription):
    m = tr.model
    var = m.component("qddd")
    if var is None:
        return
    jerk = {id(x) for x in var.values()}
    interpolated = m.component("qddd_i")  # the jerk at interpolated points (collocation)
    if interpolated is not None:
        jerk |= {id(x) for x in interpolated.values()}
    used = any(id(v) in jerk
               for comp in m.component_objects((pyo.Constraint, pyo.Expression), descend_into=True)
               if getattr(comp, "_ocframe_family", None) is not None
               for row in comp._ocframe_family.inputs for v in row)
    if not used:
        for name in tr.jerk_components:
            m.del_component(name)
        m.del_component("qddd")
        tr._point_vars.clear()


def drop_unread_torques(ctx: Context, tr: Transcription):
    """The "dynamics" points at which a fully actuated model's equations of motion are needed, to be
    called before they are added (build, without plugin forces): there they only pin the point's
    torques (tau = M q'' + C + G), so where no other row or cost term reads those torques (dense
    mode's constraint points that hold no torque bound) ocframe fixes them instead, which leaves
    the same NLP in the other variables with a KKT system smaller by two rows per torque;
    restore_unread_torques sets them after the solve."""
    m = tr.model
    pts = np.asarray(tr.sets["dynamics"], int)
    if ctx.model.underactuated or m.component("tau") is None or tr.duration_var is not None:
        return pts
    taus = set(ctx.tau)
    read, seen = set(), set()
    for comp in m.component_objects((pyo.Constraint, pyo.Expression), descend_into=True):
        fd = getattr(comp, "_ocframe_family", None)
        if fd is None:
            if comp.ctype is pyo.Constraint:
                read.update(id(v) for cd in comp.values() for v in identify_variables(cd.body))
            continue
        cols = [k for k, s in enumerate(fd.symbols) if s in taus] if fd.symbols else range(len(fd.inputs[0]))
        for row in fd.inputs:
            for k in cols:
                v = row[k]
                if getattr(v, "is_variable_type", lambda: False)():
                    read.add(id(v))
                elif id(v) not in seen:  # a linear expression of some (an interpolated point's torque)
                    seen.add(id(v))
                    read.update(id(x) for x in identify_variables(getattr(v, "expr", v)))
    own = [[tr.point_vars(ctx, int(p)).get(s) for s in ctx.tau] for p in pts]
    unread = np.array([all(getattr(v, "is_variable_type", lambda: False)() and id(v) not in read for v in vs)
                       for vs in own], bool)
    for i in np.nonzero(unread)[0]:
        for v in own[i]:
            v.fix()
    tr.unread_tau = pts[unread]
    return pts[~unread]


def restore_unread_torques(ctx: Context, tr: Transcription):
    """The torques drop_unread_torques fixed, by inverse dynamics of the solved motion."""
    if not len(tr.unread_tau):
        return
    pv = [tr.point_vars(ctx, int(p)) for p in tr.unread_tau]
    q, qd, qdd = (np.array([[value_of(v[s]) for s in syms] for v in pv]) for syms in (ctx.q, ctx.qd, ctx.qdd))
    tau = ctx.model.inverse_dynamics(q, qd, qdd)
    for i, v in enumerate(pv):
        for a, s in enumerate(ctx.tau):
            v[s].set_value(float(tau[i, a]), skip_validation=True)


def restore_extrapolated(tr: Transcription):
    """The auxiliaries at Transcription.extrapolated's points, set to their combinations."""
    for var, pos, k in tr._extrapolated_aux:
        for p, (idx, coef) in tr.extrapolated.items():
            for j in range(k):
                value = sum(float(c) * pyo.value(var[pos[int(i)], j]) for i, c in zip(idx, coef))
                var[pos[int(p)], j].set_value(value, skip_validation=True)


def set_scaling(tr: Transcription, ctx: Context):
    """Pyomo ``scaling_factor`` suffix for the pointwise torques and auxiliaries (slacks), one
    factor per component: torques 1 / the largest torque limit (when a torque-bounds plugin set
    them), otherwise 1 / (the largest start magnitude, at least 1), so that Ipopt sees torques of
    ~100 N m and powers of ~100 W at the order of the joint angles; per-joint factors ended in worse
    local minima (docs/benchmarks.md). A suffix value the user sets on the model
    before solving wins (ocframe only fills missing entries)."""
    m = tr.model
    suffix = m.component("scaling_factor")
    if suffix is None:
        suffix = m.scaling_factor = pyo.Suffix(direction=pyo.Suffix.EXPORT)
    pointwise = [m.tau] if m.component("tau") is not None else []
    pointwise += [v for v in m.component_objects(pyo.Var, descend_into=True) if v.local_name.startswith("aux_")]
    limits = [abs(b) for lim in ctx.torque_limits.values() for b in lim]
    for var in pointwise:
        if var.local_name == "tau" and limits:
            typical = max(limits)
        else:
            typical = max((abs(vd.value or 0.0) for vd in var.values()), default=1.0)
        scale = 1.0 / max(1.0, typical)
        for vd in var.values():
            if suffix.get(vd) is None:
                suffix[vd] = scale


def set_objective(tr: Transcription, terms):
    """objective = sum coefficient * term; the record lets the fast NLP skip Pyomo's expression."""
    m = tr.model
    expr = sum(float(c) * comp for c, comp in terms) if terms else 0.0
    m.objective = pyo.Objective(expr=expr, sense=pyo.minimize)
    m.objective._ocframe_terms = list(terms)
    m.objective._ocframe_expr = m.objective.expr
