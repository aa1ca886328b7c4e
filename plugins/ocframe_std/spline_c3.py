"""The paper's parameterization (section 4): a C3 spline of quartics per joint, tau by inverse dynamics.

Per joint the free parameters are X = (q'(0), q(0), q(t_2), ..., q(t_N), q(T), q'(T)), 9 (N + 3) of
them for the handstand; Pyomo holds the same spline space in the local quartic B-spline basis
(``coef[j, k]``, option ``variables``). At each time point p, q, q', q'' are Pyomo Expressions,
linear in the coefficients of the (at most 5) B-splines alive there, and tau is a variable pinned by
the inverse-dynamics equality ``dynamics``. Eliminating tau gives back the paper's reduced problem
in X alone -- the optimum is the same; holding it keeps every nonlinear row a function of one time
point and of the coefficients of one piece, so the Hessian stays exact, sparse and cheap.

Time points: the N + 1 knots and ``quadrature`` Gauss-Legendre points per subinterval (the cost
integrals). Path constraints go at the knots (``mode = "knots"``, the paper) or at every point
(``mode = "dense"``: knots, quadrature points, and ``dense_points`` more per subinterval).
"""
from __future__ import annotations

import numpy as np
import pyomo.environ as pyo
from pyomo.core.expr.numeric_expr import LinearExpression, MonomialTermExpression

from ocframe.plugin import Option, Plugin, Transcription, add_pointwise_variables, guess_trajectory, spline


def build(ctx, opts):
    N, T, n = opts["N"], ctx.duration, len(ctx.q)
    if N < 1:
        raise ctx.error("N", f"expected a number of subintervals >= 1, given {N}")
    knots = spline.knots(N, T)
    times, sets, weights = _time_points(ctx, opts, knots)
    P = len(times)
    m = pyo.ConcreteModel(name="spline-c3")
    basis, to_x, d4 = _spline_variables(m, opts, N, T, n, times, knots)
    add_pointwise_variables(m, P, ctx, names=("tau",))
    _add_expressions(m, basis, n, P)
    _set_guess(m, ctx, N, T, basis, to_x, d4)
    nb = to_x.shape[1]

    def parameters():
        """The paper's X (N + 3, n) of the current solution."""
        C = np.array([[pyo.value(m.coef[j, k]) for j in range(n)] for k in range(nb)])
        return to_x @ C

    def sample(t):
        t = np.clip(np.asarray(t, float), 0.0, T)
        X = parameters()
        q, qd, qdd, qddd = (spline.basis(N, T, t, d) @ X for d in range(4))
        return {"q": q, "qd": qd, "qdd": qdd, "tau": ctx.model.inverse_dynamics(q, qd, qdd), "qddd": qddd}

    info = {"plugin": "spline-c3", "N": N, "mode": opts["mode"], "quadrature": opts["quadrature"],
            "dense_points": opts["dense_points"] if opts["mode"] == "dense" else 0,
            "n_parameters": n * (N + 3), "variables": opts["variables"], "n_points": P}
    tr = Transcription(m, times, sets, weights, sample, knots, info)
    tr.parameters = parameters
    return tr


def _time_points(ctx, opts, knots):
    """(times, sets, weights): the knots, the Gauss points and in dense mode the extra constraint
    points, in time order; the named point sets; the quadrature weights (zero off the Gauss points)."""
    N, T = opts["N"], ctx.duration
    tq, wq = spline.gauss_legendre(N, T, opts["quadrature"])
    extra = np.zeros(0)
    if opts["mode"] == "dense" and opts["dense_points"] > 0:
        k = opts["dense_points"]
        s = np.arange(1, k + 1) / (k + 1)
        extra = (knots[:-1, None] + s[None, :] * (T / N)).ravel()
    if opts["mode"] == "dense" and opts["extra_times"]:
        more = np.asarray(opts["extra_times"], float)
        if more.min() < 0 or more.max() > T:
            raise ctx.error("extra_times", f"expected times in [0, {T}]")
        # Skip times that are already points (knots, quadrature, dense points).
        have = np.concatenate([knots, tq, extra])
        more = more[np.min(np.abs(more[:, None] - have[None, :]), axis=1) > 1e-9 * T]
        extra = np.concatenate([extra, more])
    times = np.concatenate([knots, tq, extra])
    kind = np.concatenate([np.zeros(len(knots), int), np.ones(len(tq), int), np.full(len(extra), 2)])
    order = np.argsort(times, kind="stable")
    times, kind = times[order], kind[order]
    weights = np.zeros(len(times))
    weights[kind == 1] = wq[np.argsort(tq, kind="stable")]
    P = len(times)
    all_pts = np.arange(P)
    sets = {
        "knots": all_pts[kind == 0],
        "quadrature": all_pts[kind == 1],
        "path": all_pts[kind == 0] if opts["mode"] == "knots" else all_pts,
        "initial": np.array([0]),
        "final": np.array([P - 1]),
        "all": all_pts,
        "dynamics": all_pts,
    }
    return times, sets, weights


def _spline_variables(m, opts, N, T, n, times, knots):
    """Adds ``coef`` (and in the B-spline basis ``cubic_end``) to m; returns the basis values and
    derivatives 0..3 at the times (each (P, nb)), the map from coefficients to X (N + 3, nb) and
    the 4th derivative on the last piece (None in the paper's basis)."""
    K = N + 3
    # Pyomo's variables span the paper's spline space in one of two bases (same functions, same
    # optimum): "paper" -- X itself, whose every parameter moves the whole curve; "bspline" -- the
    # N + 4 quartic B-spline coefficients per joint with one linear condition (the last piece is
    # cubic), each moving at most 5 pieces, so the KKT matrix stays banded.
    d4 = None
    if opts["variables"] == "paper":
        nb = K
        basis = [spline.basis(N, T, times, d) for d in range(4)]
        to_x = np.eye(K)
    else:
        bs = _bspline(N, T)
        nb = N + 4
        basis = [bs.derivative(d)(times) if d else bs(times) for d in range(4)]
        # X of coefficients: slopes and values at the ends and knots.
        to_x = np.vstack([bs.derivative(1)(0.0), bs(knots), bs.derivative(1)(T)])
    m.coef = pyo.Var(range(n), range(nb), initialize=0.0)
    if opts["variables"] == "bspline":
        d4 = bs.derivative(4)(T - 0.5 * T / N)  # 4th derivative on the last piece
        m.cubic_end = pyo.Constraint(range(n), rule=lambda _, j: sum(
            float(d4[k]) * m.coef[j, k] for k in np.nonzero(np.abs(d4) > 1e-12 * np.abs(d4).max())[0]) == 0)
    return basis, to_x, d4


def _add_expressions(m, basis, n, P):
    """q, qd, qdd, qddd [p, j] as Pyomo Expressions, linear in the coefficients alive at p."""
    nb = basis[0].shape[1]
    coef = [[m.coef[j, k] for k in range(nb)] for j in range(n)]
    for d, name in enumerate(("q", "qd", "qdd", "qddd")):
        Bd = basis[d]
        nz = [np.nonzero(np.abs(Bd[p]) > 1e-15)[0].tolist() for p in range(P)]
        val = [[float(Bd[p, k]) for k in nz[p]] for p in range(P)]

        # The LinearExpression that sum(c * coef) would build, with its terms in the same order,
        # built directly: Pyomo's operators would build it one sum at a time (docs/benchmarks.md).
        def rule(_, p, j, nz=nz, val=val):
            return LinearExpression([MonomialTermExpression((c, coef[j][k])) for c, k in zip(val[p], nz[p])])

        m.add_component(name, pyo.Expression(range(P), range(n), rule=rule))


def _set_guess(m, ctx, N, T, basis, to_x, d4):
    """Initial guess: the spline that best fits the guessed q(t), then tau by inverse dynamics."""
    n, nb, P = len(ctx.q), to_x.shape[1], basis[0].shape[0]
    f = guess_trajectory(ctx)
    tg = np.linspace(0.0, T, 20 * N + 1)
    X0 = spline.fit(N, T, tg, f(tg)[0])  # (K, n)
    # Coefficients with to_x @ c = X0 (exact: both bases span the same space).
    C0 = np.linalg.lstsq(np.vstack([to_x, d4[None, :]]) if d4 is not None else to_x,
                         np.vstack([X0, np.zeros((1, n))]) if d4 is not None else X0,
                         rcond=None)[0]
    for j in range(n):
        for k in range(nb):
            m.coef[j, k].set_value(float(C0[k, j]))
    q, qd, qdd = (Bd @ C0 for Bd in basis[:3])
    tau = ctx.model.inverse_dynamics(q, qd, qdd)
    for p in range(P):
        for j in range(n):
            m.tau[p, j].set_value(float(tau[p, j]))


def _bspline(N, T):
    """The N + 4 quartic B-splines on N equal pieces (C3 at the inner knots), as one vector BSpline."""
    from scipy.interpolate import BSpline

    k = spline.knots(N, T)
    t = np.concatenate([[0.0] * 4, k, [T] * 4])
    return BSpline(t, np.eye(len(t) - 5), 4)


plugin = Plugin(
    name="spline-c3",
    description="The paper's C3 quartic spline (section 4): joint parameters, tau by inverse dynamics",
    options={
        "N": Option(10, "number of equal subintervals", kind="int"),
        "mode": Option("knots", "where path constraints apply: 'knots' (the paper) or 'dense'",
                       kind="str", choices=("knots", "dense")),
        "quadrature": Option(5, "Gauss-Legendre points per subinterval for the cost integrals", kind="int"),
        "dense_points": Option(4, "extra equally spaced constraint points per subinterval in 'dense' mode",
                               kind="int"),
        "extra_times": Option([], "more constraint times in 'dense' mode (added by refinement)", unit="s",
                              kind="floats"),
        "variables": Option("bspline", "basis of the optimization variables (same spline space): "
                            "'bspline' (local, banded KKT) or 'paper' (X itself)", kind="str",
                            choices=("bspline", "paper")),
    },
    build=build,
    capabilities=frozenset({"refine", "hold"}),
)
