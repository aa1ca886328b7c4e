"""Direct collocation, Hermite-Simpson (separated form), with q and q' as first-order states.

N elements of length h; time points are the element ends (nodes) and midpoints, P = 2N + 1. At every
point Pyomo holds q, q', q'' and tau; the collocation equations are linear,

    q_{k+1} = q_k + h/6 (q'_k + 4 q'_m + q'_{k+1}),   q_m = (q_k + q_{k+1})/2 + h/8 (q'_k - q'_{k+1}),

and the same for q' with q''; the dynamics are the inverse-dynamics residuals
M(q) q'' + C(q, q') + G(q) - tau = 0 at every point (added by ocframe). Costs integrate by
Simpson's rule. q'' is a variable of its own, never a second derivative of q: velocity continuity
between elements holds by construction.
"""
from __future__ import annotations

import numpy as np
import pyomo.environ as pyo

from ocframe._guess import guess_trajectory
from ocframe._transcription import Transcription, add_pointwise_variables
from ocframe.protocols import Option, Plugin


def _quadratic(t, t0, h, y0, ym, y1):
    """Quadratic through (t0, y0), (t0 + h/2, ym), (t0 + h, y1), and its integral from t0."""
    s = ((t - t0) / h)[:, None]
    l0, lm, l1 = 2 * (s - 0.5) * (s - 1), -4 * s * (s - 1), 2 * s * (s - 0.5)
    i0 = h * (2 * s**3 / 3 - 1.5 * s**2 + s)
    im = h * (-4 * s**3 / 3 + 2 * s**2)
    i1 = h * (2 * s**3 / 3 - 0.5 * s**2)
    return l0 * y0 + lm * ym + l1 * y1, i0 * y0 + im * ym + i1 * y1


def build(ctx, opts):
    N, T, n = opts["N"], ctx.duration, len(ctx.q)
    if N < 1:
        raise ctx.error("N", f"expected a number of elements >= 1, given {N}")
    h = T / N
    P = 2 * N + 1
    times = np.linspace(0.0, T, P)
    nodes = np.arange(0, P, 2)
    weights = np.zeros(P)
    weights[nodes] = h / 3
    weights[[0, P - 1]] = h / 6
    weights[1::2] = 2 * h / 3
    m = pyo.ConcreteModel(name="collocation")
    add_pointwise_variables(m, P, n, names=("q", "qd", "qdd", "tau", "qddd"))
    E, J = range(N), range(n)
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
    tau = ctx.model.inverse_dynamics(q, qd, qdd)
    for p in range(P):
        for j in J:
            m.q[p, j].set_value(float(q[p, j]))
            m.qd[p, j].set_value(float(qd[p, j]))
            m.qdd[p, j].set_value(float(qdd[p, j]))
            m.tau[p, j].set_value(float(tau[p, j]))

    def sample(t):
        t = np.clip(np.asarray(t, float), 0.0, T)
        val = {k: np.array([[pyo.value(v[p, j]) for j in J] for p in range(P)])
               for k, v in (("q", m.q), ("qd", m.qd), ("qdd", m.qdd), ("tau", m.tau))}
        k = np.minimum((t // h).astype(int), N - 1)
        t0 = k * h
        out = {}
        qd_t, q_int = _quadratic(t, t0, h, val["qd"][2 * k], val["qd"][2 * k + 1], val["qd"][2 * k + 2])
        out["q"] = val["q"][2 * k] + q_int
        out["qd"] = qd_t
        out["qdd"] = _quadratic(t, t0, h, val["qdd"][2 * k], val["qdd"][2 * k + 1], val["qdd"][2 * k + 2])[0]
        out["tau"] = _quadratic(t, t0, h, val["tau"][2 * k], val["tau"][2 * k + 1], val["tau"][2 * k + 2])[0]
        return out

    info = {"plugin": "collocation", "scheme": "hermite-simpson", "N": N, "mode": opts["mode"],
            "n_points": P}
    return Transcription(m, times, sets, weights, sample, times[nodes], info, jerk_components=("jerk",))


plugin = Plugin(
    name="collocation",
    description="Hermite-Simpson direct collocation: q, q' states, q'' and tau at nodes and midpoints",
    options={
        "N": Option(20, "number of elements", kind="int"),
        "mode": Option("dense", "where path constraints apply: 'knots' (element ends) or 'dense' (every point)",
                       kind="str", choices=("knots", "dense")),
    },
    build=build,
)
