"""What collocation's two schemes (Hermite-Simpson in collocation.py, Radau in radau.py) share:
the interpolated points (the cost's quadrature times, dense mode's extra constraint times), the
point sets of the Transcription and the start values at the collocation points."""
from __future__ import annotations

import numpy as np
import pyomo.environ as pyo
from pyomo.core.expr.numeric_expr import LinearExpression, MonomialTermExpression

from ocframe.plugin import guess_trajectory, interval_of


def rows_of(var, n):
    """A Var indexed (point, column), n columns, as nested lists of its VarData, [p][j]:
    ``var[p, j]`` validates its index on every call, which was most of the cost of placing the
    element families and the interpolants (docs/benchmarks.md)."""
    if n == 0:  # no column (tau of a model with no actuated coordinate): an empty row per point
        return [[] for _ in next(iter(var.index_set().subsets()))]
    data = list(var.values())  # in the order of its index set: point-major
    return [data[i:i + n] for i in range(0, len(data), n)]


def linear(coefs, variables):
    """``sum(c * v)`` over the nonzero c: the expression Pyomo's operators build (a coefficient 1
    keeps the bare variable, one term stays that term), built directly, without an operator
    call and a copy of the sum per term."""
    terms = []
    for c, v in zip(coefs, variables):
        if c != 0.0:
            c = float(c)
            terms.append(v if c == 1.0 else MonomialTermExpression((c, v)))
    if not terms:
        return 0
    return terms[0] if len(terms) == 1 else LinearExpression(terms)


def indexed_expression(values, *index):
    """An Expression over ``index`` of the expressions ``values`` ({key: expression}) made
    beforehand: read by a rule, whose keys come from the index itself, where Pyomo validates
    every key of an initialize dict again (twice the time: docs/benchmarks.md)."""
    return pyo.Expression(*index, rule=lambda _, *key: values[key])


def interpolated_times(ctx, opts, ends, h, ctimes, at_least=1):
    """The interpolated times: the composite Gauss rule's times and weights
    (``quadrature = "gauss"``, at least ``at_least`` points per sub-interval) and dense mode's
    extra constraint times (dense_points, extra_times), less those that are points already."""
    T = ctx.duration
    if opts["quadrature"] == "gauss":
        g = opts["gauss_points"]
        if g < 1:
            raise ctx.error("gauss_points", f"expected a number of points >= 1, given {g}")
        g = max(g, at_least)
        x, w = np.polynomial.legendre.leggauss(g)
        ms = opts["gauss_intervals"]
        if ms < 1:
            raise ctx.error("gauss_intervals", f"expected a number of sub-intervals >= 1, given {ms}")
        # composite rule: ms sub-intervals per element, g points each (a kink of |q' tau| then
        # costs the rule only its own small sub-interval)
        s_el = ((np.arange(ms)[:, None] + (x[None, :] + 1) / 2) / ms).ravel()
        w_el = np.tile(w / 2 / ms, ms)
        tq = (ends[:-1, None] + s_el[None, :] * h[:, None]).ravel()
        wq = (w_el[None, :] * h[:, None]).ravel()
    else:
        tq, wq = np.zeros(0), np.zeros(0)
    extra = np.zeros(0)
    k = opts["dense_points"]
    if k < 0:
        raise ctx.error("dense_points", f"expected a number of points per element >= 0, given {k}")
    if opts["mode"] == "dense":
        if k > 0:
            s = np.arange(1, k + 1) / (k + 1)
            extra = (ends[:-1, None] + s[None, :] * h[:, None]).ravel()
        if opts["extra_times"]:
            more = np.atleast_1d(np.asarray(opts["extra_times"], float))
            if more.min() < 0 or more.max() > T:
                raise ctx.error("extra_times", f"expected times in [0, {T}]")
            extra = np.concatenate([extra, more])
        have = np.concatenate([ctimes, tq])
        keep = []
        for t in extra:  # skip times that are points already
            if np.min(np.abs(have - t)) > 1e-9 * T and all(abs(t - u) > 1e-9 * T for u in keep):
                keep.append(t)
        extra = np.asarray(keep)
    return tq, wq, extra


def interpolated_points(ctx, opts, ends, h, ctimes, own_rule, at_least=1):
    """The interpolated points: the quadrature times, each one's element and fraction s in it;
    then every point's time (collocation points first) and quadrature weight. ``own_rule(weights,
    h)`` adds the scheme's own rule on its collocation points for ``quadrature = "simpson"``."""
    P = len(ctimes)
    tq, wq, extra = interpolated_times(ctx, opts, ends, h, ctimes, at_least)
    vt = np.concatenate([tq, extra])
    elem = interval_of(ends, vt)
    s = (vt - ends[elem]) / h[elem]
    times = np.concatenate([ctimes, vt])
    weights = np.concatenate([np.zeros(P), wq])
    if opts["quadrature"] == "simpson":
        own_rule(weights, h)
    return tq, elem, s, times, weights


def point_sets(opts, knots, times, P, n_quadrature):
    """The point sets of Transcription.sets: the collocation points 0..P-1 first, then the
    interpolated ones (the quadrature's, then dense mode's)."""
    V = len(times) - P
    allp = np.arange(P + V)
    by_time = allp[np.argsort(times, kind="stable")]
    # Dense mode: the collocation points, the dense points and refinement's extra times (the
    # quadrature points carry the cost only: constraints there would add little between points
    # already held and make the active sets of bounds degenerate).
    dense = np.concatenate([np.arange(P), np.arange(P + n_quadrature, P + V)])
    return {"knots": knots, "quadrature": np.arange(P, P + n_quadrature) if n_quadrature else np.arange(P),
            "path": knots if opts["mode"] == "knots" else dense[np.argsort(times[dense], kind="stable")],
            "initial": np.array([0]), "final": np.array([P - 1]), "all": by_time, "dynamics": np.arange(P)}


def start_points(m, ctx, ctimes):
    """Start values from the guess at the collocation points (tau by inverse dynamics); returns
    the guess's q and q' there."""
    P, J, na = len(ctimes), range(len(ctx.q)), len(ctx.tau)
    q, qd, qdd = guess_trajectory(ctx)(ctimes)
    tau = ctx.model.inverse_dynamics(q, qd, qdd)[:, list(ctx.model.actuated_index)]
    for p in range(P):
        for j in J:
            m.q[p, j].set_value(float(q[p, j]))
            m.qd[p, j].set_value(float(qd[p, j]))
            m.qdd[p, j].set_value(float(qdd[p, j]))
        for a in range(na):
            m.tau[p, a].set_value(float(tau[p, a]))
    return q, qd
