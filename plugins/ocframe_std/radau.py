"""Orthogonal collocation on Legendre-Gauss-Radau points, the ``scheme = "radau"`` of the
collocation parameterization (``ocframe_std.collocation`` imports it; no entry point of its own).

Each element k of length h_k carries the points s_0 = 0 and the d flipped Radau points
0 < s_1 < ... < s_d = 1 (the roots of P_{d-1} + P_d on [-1, 1], mirrored so that the element's end
is one of them: Radau IIA). The end point is shared with the next element, so q and q' are
continuous; there are N d + 1 points. q and q' are the degree-d Lagrange polynomials through the
element's d + 1 values, and the collocation equations hold at s_1 ... s_d,

    sum_j D_ij q_j = h q'_i,   sum_j D_ij q'_j = h q''_i        (i = 1 .. d, j = 0 .. d),

D the differentiation matrix of the Lagrange basis. They are those of the Radau IIA Runge-Kutta
method of d stages on the first-order system (q, q')' = (q', q''): order 2d - 1 at the element
ends, d + 1 in between (stage order d). q'' and tau (and contact forces) are the degree d - 1
polynomials through their values at the element's d collocation points: q'' is then the slope of
q' along the whole element, and a torque or a force may jump at an element end, as the scheme
lets it (algebraic_basis). The equations of motion hold at every point (ocframe adds them at
the "dynamics" points, all of them; see build for point 0).
"""
from __future__ import annotations

import numpy as np
import pyomo.environ as pyo
import sympy as sp
from numpy.polynomial import legendre as _leg

from ocframe.plugin import Transcription, add_constraint_family, add_pointwise_variables, locate_in_elements
from ocframe_std.elements import interpolated_points, linear, point_sets, rows_of, start_points


def nodes(d):
    """The element fractions of the points: 0 and the d flipped Radau points, the last one 1."""
    if d < 1:
        raise ValueError(f"degree {d} < 1")
    if d == 1:
        return np.array([0.0, 1.0])
    x = np.sort(-_leg.legroots(np.r_[np.zeros(d - 1), 1.0, 1.0]))
    x[-1] = 1.0  # the root at +1 exactly, not to rounding
    return np.r_[0.0, (x + 1.0) / 2.0]


def basis(s_nodes, s, der=0):
    """(len(s), d + 1): the Lagrange basis on s_nodes at s (der = 1: its derivative in s), in
    product form (power-series coefficients lose digits from d = 6 on)."""
    z = np.asarray(s_nodes, float)
    x = np.asarray(s, float)[:, None]
    n = len(z)
    denom = np.array([np.prod([z[j] - z[k] for k in range(n) if k != j]) for j in range(n)])
    out = np.zeros((x.shape[0], n))
    for j in range(n):
        others = [k for k in range(n) if k != j]
        if der == 0:
            out[:, j] = np.prod(x - z[others], axis=1)
        elif der == 1:
            out[:, j] = sum(np.prod(x - z[[k for k in others if k != m]], axis=1) for m in others)
        else:
            raise ValueError("der must be 0 or 1")
    return out / denom


def algebraic_basis(s_nodes, s, der=0):
    """(len(s), d + 1): the basis of q'', tau and the contact forces at element fractions ``s``:
    the degree d - 1 Lagrange basis through the element's d collocation points alone (column 0,
    the element's start, zero). The start of an element is the last collocation point of the one
    before, and its q'', tau and forces are that element's; taken through it, a jump of tau at an
    element end (a bang-off-bang switch, a new contact force) rang through the next element as
    jump x l_0(s), and q'' between the points was not the slope of q'."""
    out = basis(s_nodes[1:], s, der)
    return np.hstack([np.zeros((len(out), 1)), out])


def differentiation_matrix(d):
    """(d + 1, d + 1): D[i, j] = l_j'(s_i), the slope in s of the basis at every node (row 0, at
    s = 0, is no collocation equation; the jerk reads it)."""
    s = nodes(d)
    return basis(s, s, der=1)


def weights(d):
    """Quadrature on the element's points: the integral over [0, 1] of the Lagrange interpolant
    through them. For d >= 2 the weight of s = 0 vanishes and the rest are the Radau weights (exact
    for degree 2d - 2); for d = 1, the trapezoidal rule (exact for degree 1, where the one-point
    Radau rule is exact for constants only)."""
    x, w = _leg.leggauss(d + 1)
    return (w / 2) @ basis(nodes(d), (x + 1) / 2)


def _element_rows(n, D):
    """The 2 d n collocation equations of one element, h = T f (T the duration symbol, f the
    element's fraction, a parameter): SymPy rows in fresh symbols of its d + 1 points."""
    d = D.shape[0] - 1
    names = [f"{v}{k}_{j}" for v in ("q", "v", "a") for k in range(d + 1) for j in range(n)]
    sym = dict(zip(names, sp.symbols(names)))
    T, f = sp.symbols("T_duration f_element")
    rows = []
    for x, dx in (("q", "v"), ("v", "a")):
        for i in range(1, d + 1):
            for j in range(n):
                rows.append(sum(sp.Float(D[i, k]) * sym[f"{x}{k}_{j}"] for k in range(d + 1))
                            - T * f * sym[f"{dx}{i}_{j}"])
    return rows, sym, T, f


def build(ctx, opts, frac):
    """The Radau transcription on the mesh ``frac`` (element ends as fractions of T)."""
    d = opts["degree"]
    if not isinstance(d, int) or d < 1:
        raise ctx.error("degree", f"expected a polynomial degree >= 1, given {d}")
    n, T = len(ctx.q), ctx.duration
    N = len(frac) - 1
    ends = frac * T
    h = np.diff(ends)
    free = ctx.duration_bounds is not None
    c = nodes(d)
    D = differentiation_matrix(d)
    P = N * d + 1
    ctimes = np.r_[(ends[:-1, None] + c[None, :-1] * h[:, None]).ravel(), ends[-1]]
    knots = np.arange(0, P, d)
    m = pyo.ConcreteModel(name="collocation")
    # No jerk with a free duration: the slope of q'' divided by h = T f is not linear in T.
    add_pointwise_variables(m, P, ctx, names=("q", "qd", "qdd", "tau") + (() if free else ("qddd",)))
    # Gauss-Legendre with at least d + 1 points per sub-interval: exact for a product of two of
    # the element's degree-d interpolants (tau^2, q' tau), whatever gauss_points says.
    g = max(opts["gauss_points"], d + 1)
    tq, elem, s, times, weights_all = interpolated_points(ctx, opts, ends, h, ctimes, radau_rule(d), g)
    lag, alg, alg_slope = basis(c, s), algebraic_basis(c, s), algebraic_basis(c, s, der=1)
    V = len(elem)
    if free:
        _free_collocation(m, ctx, frac, D, knots)
    else:
        _fixed_collocation(m, h, D, n)
    expressions, between = _interpolated_values(m, ctx, h, elem, lag, alg, alg_slope, d, P, free)
    # t = 0 is no collocation point: its torques are the first element's polynomial at s = 0
    # (an equation each; free, they and q''(0) are a direction nothing in a stance's cost or
    # constraints sees, and Ipopt's restoration failed on it), its contact forces are set so after
    # the solve (Transcription.extrapolated). The equations of motion hold there too: they give
    # q''(0), which the "initial" rows read (q''(0) = 0: a static start) and which adds no
    # condition on the motion (q, q'), so the order of the scheme stays; q''(0) held to the slope of
    # q' as well would be one condition too many on a passive coordinate's row.
    start = algebraic_basis(c, [0.0])[0]
    extrapolated = {0: (np.arange(1, d + 1), start[1:])}
    if len(ctx.tau):
        m.tau_start = pyo.Constraint(range(len(ctx.tau)), rule=lambda _, a: m.tau[0, a] == sum(
            float(w) * m.tau[i, a] for i, w in zip(*extrapolated[0])))
    sets = point_sets(opts, knots, times, P, len(tq))
    start_points(m, ctx, ctimes)
    sample, interpolate = _evaluators(m, ctx, ends, h, c, free)
    info = {"plugin": "collocation", "scheme": "radau", "degree": d, "N": N, "mode": opts["mode"],
            "quadrature": opts["quadrature"], "n_points": P + V, "n_collocation_points": P,
            **({"mesh": frac.tolist()} if opts["mesh"] else {}),
            **({"gauss_points": g, "gauss_intervals": opts["gauss_intervals"]}
               if opts["quadrature"] == "gauss" else {})}
    tr = Transcription(m, times, sets, weights_all, sample, ends, info,
                       jerk_components=() if free else ("jerk",) + (("qddd_i",) if V else ()),
                       interpolate=interpolate, expressions=expressions, between=between,
                       extrapolated=extrapolated, torque_jumps=True,
                       knots_determine_motion=d == 1)  # degree 1: the element is its two ends
    if free:
        tr.duration_var = m.T
    return tr


def radau_rule(d):
    """quadrature = "simpson": the scheme's own rule on its points, Radau's weights, added into
    ``weights_all`` for elements of lengths ``h`` (the PMP checker's costate reads them too)."""
    b = weights(d)

    def add(weights_all, h):
        for k in range(len(h)):
            weights_all[k * d:k * d + d + 1] += h[k] * b

    return add


def _free_collocation(m, ctx, frac, D, knots):
    """A free duration: T a variable, the collocation equations one compiled family over the
    elements (h = T f_k)."""
    n, T, d = len(ctx.q), ctx.duration, D.shape[0] - 1
    J = range(n)
    lo, hi = ctx.duration_bounds
    m.T = pyo.Var(bounds=(lo, hi), initialize=T)
    rows, sym, Tsym, fsym = _element_rows(n, D)
    rows = [r.xreplace({Tsym: ctx.duration_symbol}) for r in rows]

    grids = [(v, rows_of(m.component(name), n)) for v, name in (("q", "q"), ("v", "qd"), ("a", "qdd"))]
    keys = [(sym[f"{v}{k}_{j}"], rows, k, j) for v, rows in grids for k in range(d + 1) for j in J]

    def element_vars(p):  # p: the element's first point
        out = {s: rows[p + k][j] for s, rows, k, j in keys}
        out[ctx.duration_symbol] = m.T
        return out

    labels = [f"radau_{x}_{i}_{name}" for x in ("q", "qd") for i in range(1, d + 1) for name in ctx.joint_names]
    add_constraint_family(m, "collocation", rows, list(sym.values()) + [ctx.duration_symbol], element_vars,
                          (fsym,), (frac[1:] - frac[:-1])[:, None], 0.0, 0.0, knots[:-1], labels=labels)


def _fixed_collocation(m, h, D, n):
    """A fixed duration: the collocation equations as linear Constraints, and the jerk's."""
    N, d, J = len(h), D.shape[0] - 1, range(n)
    P = N * d + 1
    for name, x, dx in (("q", m.q, m.qd), ("qd", m.qd, m.qdd)):
        def row(_, k, i, j, x=x, dx=dx):
            return sum(float(D[i, l]) * x[k * d + l, j] for l in range(d + 1)) - float(h[k]) * dx[k * d + i, j] == 0

        m.add_component(f"radau_{name}", pyo.Constraint(range(N), range(1, d + 1), J, rule=row))

    # Jerk: the slope of the element's q'' polynomial (algebraic_basis; at a shared element end,
    # the mean of the two elements' slopes).
    Da = algebraic_basis(nodes(d), nodes(d), der=1)

    def jerk(_, p, j):
        a = m.qdd
        sides = []
        k, i = divmod(p, d)
        if k < N:  # the element starting at or containing p
            sides.append(sum(float(Da[i, l]) * a[k * d + l, j] for l in range(1, d + 1)) / float(h[k]))
        if i == 0 and k > 0:  # the end of the element before
            sides.append(sum(float(Da[d, l]) * a[(k - 1) * d + l, j] for l in range(1, d + 1)) / float(h[k - 1]))
        return m.qddd[p, j] == sum(sides) / len(sides)

    m.jerk = pyo.Constraint(range(P), J, rule=jerk)


def _interpolated_values(m, ctx, h, elem, lag, alg, alg_slope, d, P, free):
    """Values at the interpolated points: linear Expressions along the interpolants, as
    Transcription.expressions and .between."""
    n, na, V = len(ctx.q), len(ctx.tau), len(elem)
    first = d * np.asarray(elem, int)  # each interpolated point's element's first point
    expressions = {}
    if V:
        def along(name, c, k):
            """{(v, j): sum_i c[v, i] var[first point + i, j]} for every interpolated point v."""
            rows = rows_of(m.component(name), k)
            return {(v, j): linear(c[v], [rows[first[v] + i][j] for i in range(d + 1)])
                    for v in range(V) for j in range(k)}

        J = range(n)
        # q too is the Lagrange polynomial of its values (linear in them even with a free
        # duration, unlike Hermite-Simpson's integral of q', which needs h).
        m.q_i = pyo.Expression(range(V), J, initialize=along("q", lag, n))
        m.qd_i = pyo.Expression(range(V), J, initialize=along("qd", lag, n))
        m.qdd_i = pyo.Expression(range(V), J, initialize=along("qdd", alg, n))
        m.tau_i = pyo.Expression(range(V), range(na), initialize=along("tau", alg, na))
        if not free:
            m.qddd_i = pyo.Expression(range(V), J, initialize=along("qdd", alg_slope / h[elem][:, None], n))
        for v in range(V):
            expressions[P + v] = {
                "q": [m.q_i[v, j] for j in J], "qd": [m.qd_i[v, j] for j in J],
                "qdd": [m.qdd_i[v, j] for j in J], "tau": [m.tau_i[v, a] for a in range(na)],
                **({} if free else {"qddd": [m.qddd_i[v, j] for j in J]})}
    between = {P + v: (first[v] + np.arange(d + 1), alg[v]) for v in range(V)}  # contact forces: algebraic
    return expressions, between


def _evaluators(m, ctx, ends, h, c, free):
    """sample(t) and interpolate(values, t) along the elements' degree-d polynomials (times scaled
    by T / T_guess with a free duration)."""
    T, N, d = ctx.duration, len(h), len(c) - 1
    P, J, na = N * d + 1, range(len(ctx.q)), len(ctx.tau)

    def scale():
        return float(pyo.value(m.T)) / T if free else 1.0

    def locate(t):
        return locate_in_elements(ends, t, scale())

    def locate_left(t):
        """locate, but an inner element end in the element it ends: q'' and tau may jump there,
        and the point's own values are that element's."""
        k, s, hk = locate(t)
        back = (s <= 1e-9) & (k > 0)  # an element end given by a sum of times: its rounding decides nothing
        k = np.where(back, k - 1, k)
        return k, np.where(back, 1.0, s), np.where(back, h[k] * scale(), hk)

    def combine(bas, values, k):
        """Per time, sum_i bas[:, i] * values at the i-th point of its element."""
        return sum(bas[:, i:i + 1] * values[d * k + i] for i in range(d + 1))

    def interpolate(values, t):
        """Pointwise values at the points (the "dynamics" set: forces, wrenches) along the element's
        algebraic polynomial (algebraic_basis)."""
        k, s, _ = locate_left(t)
        return combine(algebraic_basis(c, s), np.asarray(values, float), k)

    def sample(t):
        val = {key: np.array([[pyo.value(var[p, j]) for j in cols] for p in range(P)]).reshape(P, len(cols))
               for key, var, cols in (("q", m.q, J), ("qd", m.qd, J), ("qdd", m.qdd, J), ("tau", m.tau, range(na)))}
        k, s, _ = locate(t)
        out = {key: combine(basis(c, s), val[key], k) for key in ("q", "qd")}
        k, s, hk = locate_left(t)
        out["tau"] = combine(algebraic_basis(c, s), val["tau"], k)
        # q'' the slope of q' (also the polynomial of the q'' values where the collocation
        # equations hold): the motion's own acceleration, so that the residual on the saved grid
        # is the scheme's error along the motion it returns.
        out["qdd"] = combine(basis(c, s, der=1), val["qd"], k) / hk[:, None]
        out["qddd"] = combine(algebraic_basis(c, s, der=1), val["qdd"], k) / hk[:, None]
        return out

    return sample, interpolate
