"""Direct collocation, Hermite-Simpson (separated form), with q and q' as first-order states.

N elements of length h; time points are the element ends (nodes) and midpoints, P = 2N + 1. At every
point Pyomo holds q, q', q'' and tau; the collocation equations are linear,

    q_{k+1} = q_k + h/6 (q'_k + 4 q'_m + q'_{k+1}),   q_m = (q_k + q_{k+1})/2 + h/8 (q'_k - q'_{k+1}),

and the same for q' with q''; the dynamics are the inverse-dynamics residuals
M(q) q'' + C(q, q') + G(q) - tau = 0 at every point (added by ocframe). Costs integrate by
Simpson's rule. q'' is a variable of its own, never a second derivative of q: velocity continuity
between elements holds by construction.

A free duration (``duration = { guess, lower, upper }`` in the problem) makes T a variable: the
collocation equations, with h = T / N, become one compiled family over the elements (bilinear in
T and the derivatives), and ocframe scales the cost integrals and times by T / T_guess.
"""
from __future__ import annotations

import numpy as np
import pyomo.environ as pyo

from ocframe.transcription import Transcription, add_constraint_family, add_pointwise_variables, guess_trajectory
from ocframe.protocols import Option, Plugin


def _quadratic(t, t0, h, y0, ym, y1):
    """Quadratic through (t0, y0), (t0 + h/2, ym), (t0 + h, y1), and its integral from t0."""
    s = ((t - t0) / h)[:, None]
    l0, lm, l1 = 2 * (s - 0.5) * (s - 1), -4 * s * (s - 1), 2 * s * (s - 0.5)
    i0 = h * (2 * s**3 / 3 - 1.5 * s**2 + s)
    im = h * (-4 * s**3 / 3 + 2 * s**2)
    i1 = h * (2 * s**3 / 3 - 0.5 * s**2)
    return l0 * y0 + lm * ym + l1 * y1, i0 * y0 + im * ym + i1 * y1


def _element_equations(ctx, n):
    """The four collocation equations of one element per coordinate with the duration T a
    variable (h = T / N makes them bilinear): SymPy rows in fresh symbols of the element's points."""
    sp = __import__("sympy")
    names = [f"{v}{k}_{j}" for v in ("q", "v", "a") for k in "0m1" for j in range(n)]
    sym = dict(zip(names, sp.symbols(names)))
    T, N = ctx.duration_symbol, sp.Symbol("N_elements")
    rows = []
    for x, d in (("q", "v"), ("v", "a")):
        for j in range(n):
            x0, xm, x1 = (sym[f"{x}{k}_{j}"] for k in "0m1")
            d0, dm, d1 = (sym[f"{d}{k}_{j}"] for k in "0m1")
            rows.append(x1 - x0 - T / (6 * N) * (d0 + 4 * dm + d1))
            rows.append(xm - (x0 + x1) / 2 - T / (8 * N) * (d0 - d1))
    return rows, sym, N


def build(ctx, opts):
    N, T, n = opts["N"], ctx.duration, len(ctx.q)
    if N < 1:
        raise ctx.error("N", f"expected a number of elements >= 1, given {N}")
    free = ctx.duration_bounds is not None
    h = T / N
    P = 2 * N + 1
    times = np.linspace(0.0, T, P)
    nodes = np.arange(0, P, 2)
    weights = np.zeros(P)
    weights[nodes] = h / 3
    weights[[0, P - 1]] = h / 6
    weights[1::2] = 2 * h / 3
    m = pyo.ConcreteModel(name="collocation")
    # No jerk with a free duration: its equations would be nonlinear in T as well.
    add_pointwise_variables(m, P, ctx, names=("q", "qd", "qdd", "tau") + (() if free else ("qddd",)))
    E, J = range(N), range(n)
    if free:
        lo, hi = ctx.duration_bounds
        m.T = pyo.Var(bounds=(lo, hi), initialize=T)
        rows, sym, Nsym = _element_equations(ctx, n)
        rows = [r.subs(Nsym, N) for r in rows]
        symbols = list(sym.values()) + [ctx.duration_symbol]

        def element_vars(p):  # p: the first node of the element
            k = p // 2
            out = {ctx.duration_symbol: m.T}
            for v, var in (("q", m.q), ("v", m.qd), ("a", m.qdd)):
                for off, tag in ((0, "0"), (1, "m"), (2, "1")):
                    for j in J:
                        out[sym[f"{v}{tag}_{j}"]] = var[2 * k + off, j]
            return out

        add_constraint_family(m, "collocation", rows, symbols, element_vars, (), np.zeros((N, 0)),
                              0.0, 0.0, nodes[:-1], labels=[f"{e}_{j}" for e in ("simpson_q", "hermite_q")
                                                             for j in ctx.joint_names]
                              + [f"{e}_{j}" for e in ("simpson_qd", "hermite_qd") for j in ctx.joint_names])
    else:
        for name, x, dx in (("q", m.q, m.qd), ("qd", m.qd, m.qdd)):
            m.add_component(f"simpson_{name}", pyo.Constraint(E, J, rule=lambda _, k, j, x=x, dx=dx: (
                x[2 * k + 2, j] - x[2 * k, j] - h / 6 * (dx[2 * k, j] + 4 * dx[2 * k + 1, j] + dx[2 * k + 2, j]) == 0)))
            m.add_component(f"hermite_{name}", pyo.Constraint(E, J, rule=lambda _, k, j, x=x, dx=dx: (
                x[2 * k + 1, j] - (x[2 * k, j] + x[2 * k + 2, j]) / 2 - h / 8 * (dx[2 * k, j] - dx[2 * k + 2, j]) == 0)))

        # Jerk: the slope of the quadratic q'' of each element (at an inner node, the mean of the two
        # elements' slopes: q'' is only continuous there).
        def jerk(_, p, j):
            a = m.qdd
            if p % 2:  # midpoint of element k
                return m.qddd[p, j] == (a[p + 1, j] - a[p - 1, j]) / h
            left = (a[p - 2, j] - 4 * a[p - 1, j] + 3 * a[p, j]) / h if p > 0 else None
            right = (-3 * a[p, j] + 4 * a[p + 1, j] - a[p + 2, j]) / h if p < P - 1 else None
            slopes = [x for x in (left, right) if x is not None]
            return m.qddd[p, j] == sum(slopes) / len(slopes)

        m.jerk = pyo.Constraint(range(P), J, rule=jerk)
    all_pts = np.arange(P)
    sets = {"knots": nodes, "quadrature": all_pts, "path": nodes if opts["mode"] == "knots" else all_pts,
            "initial": np.array([0]), "final": np.array([P - 1]), "all": all_pts, "dynamics": all_pts}

    q, qd, qdd = guess_trajectory(ctx)(times)
    tau = ctx.model.inverse_dynamics(q, qd, qdd)[:, list(ctx.model.actuated_index)]
    for p in range(P):
        for j in J:
            m.q[p, j].set_value(float(q[p, j]))
            m.qd[p, j].set_value(float(qd[p, j]))
            m.qdd[p, j].set_value(float(qdd[p, j]))
        for a in range(len(ctx.tau)):
            m.tau[p, a].set_value(float(tau[p, a]))

    def duration():
        return float(pyo.value(m.T)) if free else T

    def interpolate(values, t):
        """The element's quadratic through its node, midpoint and node values."""
        Tn = duration()
        hn = Tn / N
        t = np.clip(np.asarray(t, float), 0.0, Tn)
        k = np.minimum((t // hn).astype(int), N - 1)
        values = np.asarray(values, float)
        return _quadratic(t, k * hn, hn, values[2 * k], values[2 * k + 1], values[2 * k + 2])[0]

    def sample(t):
        Tn = duration()
        hn = Tn / N
        t = np.clip(np.asarray(t, float), 0.0, Tn)
        val = {k: np.array([[pyo.value(v[p, j]) for j in cols] for p in range(P)]).reshape(P, len(cols))
               for k, v, cols in (("q", m.q, J), ("qd", m.qd, J), ("qdd", m.qdd, J),
                                  ("tau", m.tau, range(len(ctx.tau))))}
        k = np.minimum((t // hn).astype(int), N - 1)
        t0 = k * hn
        out = {}
        qd_t, q_int = _quadratic(t, t0, hn, val["qd"][2 * k], val["qd"][2 * k + 1], val["qd"][2 * k + 2])
        out["q"] = val["q"][2 * k] + q_int
        out["qd"] = qd_t
        out["qdd"] = _quadratic(t, t0, hn, val["qdd"][2 * k], val["qdd"][2 * k + 1], val["qdd"][2 * k + 2])[0]
        out["tau"] = _quadratic(t, t0, hn, val["tau"][2 * k], val["tau"][2 * k + 1], val["tau"][2 * k + 2])[0]
        return out

    info = {"plugin": "collocation", "scheme": "hermite-simpson", "N": N, "mode": opts["mode"],
            "n_points": P}
    tr = Transcription(m, times, sets, weights, sample, times[nodes], info,
                       jerk_components=() if free else ("jerk",), interpolate=interpolate)
    if free:
        tr.duration_var = m.T
    return tr


plugin = Plugin(
    name="collocation",
    description="Hermite-Simpson direct collocation: q, q' states, q'' and tau at nodes and midpoints",
    options={
        "N": Option(20, "number of elements", kind="int"),
        "mode": Option("dense", "where path constraints apply: 'knots' (element ends) or 'dense' (every point)",
                       kind="str", choices=("knots", "dense")),
    },
    build=build,
    # Passive coordinates and contact forces: their equations of motion hold at every collocation
    # point like the others. A free duration: h = T / N with T a variable.
    capabilities=frozenset({"underactuated", "free-duration"}),
)
