"""Direct collocation: orthogonal collocation on Legendre-Gauss-Radau points of degree ``degree``
(``scheme = "radau"``, the default, d = 3: ocframe_std/radau.py, which shares the mesh, the
interpolated points and the options below), or Hermite-Simpson (``scheme = "hermite-simpson"``,
separated form, described here), with q and q' as first-order states. Radau d = 3 with the mesh
rounds ([solver] residual_tol, "auto" by default for collocation) is what met the accuracy targets
of the measured skills; Hermite-Simpson's held contact forces can alternate between points, which
Radau's cannot (docs/collocation.md).

Hermite-Simpson: N elements (equal, or the fractions of ``mesh``) of lengths h_k; the collocation
points are the element ends (nodes) and midpoints, 2N + 1 of them. There Pyomo holds q, q', q''
and tau as variables; the collocation equations are linear,

    q_{k+1} = q_k + h/6 (q'_k + 4 q'_m + q'_{k+1}),   q_m = (q_k + q_{k+1})/2 + h/8 (q'_k - q'_{k+1}),

and the same for q' with q''; the equations of motion hold at every collocation point (added by
ocframe). q'' is a variable of its own, never a second derivative of q: velocity continuity
between elements holds by construction.

Between the collocation points the solution is what the scheme itself says it is: q', q'', tau
(and contact forces) the quadratic of the element through its three values, q the integral of q'
(a cubic). At *interpolated points* -- times inside the elements where the problem evaluates
something -- q, q', q'', tau are linear Pyomo Expressions of the element's variables along those
interpolants:

* the cost integrals use ``quadrature = "gauss"`` (the default): ``gauss_points`` Gauss-Legendre
  points per element, so an integrand such as |q' tau| is integrated along the interpolants, the
  same functions the dense-grid check evaluates, and the optimizer cannot make it vanish at the
  collocation points and work between them. ``"simpson"`` integrates on the collocation points
  (Simpson's rule), the classical transcription;
* in ``mode = "dense"``, path constraints hold at the collocation points, ``dense_points`` more
  per element (none by default) and the ``extra_times`` that dense-mode refinement adds where the
  50-points-per-element check finds them violated.

A free duration (``duration = { guess, lower, upper }`` in the problem) makes T a variable: the
collocation equations, with h_k = T f_k, become one compiled family over the elements (bilinear in
T and the derivatives), q at interpolated points a variable pinned by one more family, and ocframe
scales the cost integrals and times by T / T_guess.
"""
from __future__ import annotations

import numpy as np
import pyomo.environ as pyo
import sympy as sp

from ocframe.plugin import (
    Option,
    Plugin,
    Transcription,
    add_constraint_family,
    add_pointwise_variables,
    locate_in_elements,
)
from ocframe_std import radau
from ocframe_std.elements import indexed_expression, interpolated_points, linear, point_sets, rows_of, start_points


def _basis(s):
    """At element fractions s: the quadratic Lagrange basis on (0, 1/2, 1), its integral from 0
    (to multiply by h) and its derivative in s (to divide by h); each (len(s), 3)."""
    s = np.asarray(s, float)[:, None]
    lag = np.hstack([2 * (s - 0.5) * (s - 1), -4 * s * (s - 1), 2 * s * (s - 0.5)])
    integral = np.hstack([2 * s**3 / 3 - 1.5 * s**2 + s, -4 * s**3 / 3 + 2 * s**2, 2 * s**3 / 3 - 0.5 * s**2])
    slope = np.hstack([4 * s - 3, -8 * s + 4, 4 * s - 1])
    return lag, integral, slope


def _mesh(ctx, opts):
    N = opts["N"]
    if N < 1:
        raise ctx.error("N", f"expected a number of elements >= 1, given {N}")
    mesh = opts["mesh"]
    if mesh is None or mesh == []:
        return np.linspace(0.0, 1.0, N + 1)
    f = np.asarray([mesh] if isinstance(mesh, float) else mesh, float)
    if len(f) != N + 1 or f[0] != 0.0 or f[-1] != 1.0 or np.any(np.diff(f) <= 0):
        raise ctx.error("mesh", f"expected N + 1 = {N + 1} increasing fractions of the duration from 0 to 1 "
                                f"(the element ends), given {list(f)}")
    return f


def _element_rows(n):
    """The four collocation equations of one element per coordinate, h = T f (T the duration
    symbol, f the element's fraction, a parameter): SymPy rows in fresh symbols of its points."""
    names = [f"{v}{k}_{j}" for v in ("q", "v", "a") for k in "0m1" for j in range(n)]
    sym = dict(zip(names, sp.symbols(names)))
    T, f = sp.symbols("T_duration f_element")
    rows = []
    for x, d in (("q", "v"), ("v", "a")):
        for j in range(n):
            x0, xm, x1 = (sym[f"{x}{k}_{j}"] for k in "0m1")
            d0, dm, d1 = (sym[f"{d}{k}_{j}"] for k in "0m1")
            rows.append(x1 - x0 - T * f / 6 * (d0 + 4 * dm + d1))
            rows.append(xm - (x0 + x1) / 2 - T * f / 8 * (d0 - d1))
    return rows, sym, T, f


def build(ctx, opts):
    n, T = len(ctx.q), ctx.duration
    frac = _mesh(ctx, opts)
    if opts["scheme"] == "radau":
        return radau.build(ctx, opts, frac)
    N = len(frac) - 1
    ends = frac * T
    h = np.diff(ends)
    free = ctx.duration_bounds is not None
    P = 2 * N + 1
    ctimes = np.empty(P)
    ctimes[0::2], ctimes[1::2] = ends, (ends[:-1] + ends[1:]) / 2
    nodes = np.arange(0, P, 2)
    m = pyo.ConcreteModel(name="collocation")
    # No jerk with a free duration: its equations would be nonlinear in T as well.
    add_pointwise_variables(m, P, ctx, names=("q", "qd", "qdd", "tau") + (() if free else ("qddd",)))
    tq, elem, s, times, weights = interpolated_points(ctx, opts, ends, h, ctimes, _simpson)
    lag, integ, slope = _basis(s)
    V = len(elem)
    if free:
        _free_collocation(m, ctx, frac, nodes)
    else:
        _fixed_collocation(m, h, n)
    expressions, between = _interpolated_values(m, ctx, frac, h, elem, (lag, integ, slope), P, free)
    sets = point_sets(opts, nodes, times, P, len(tq))
    _start_values(m, ctx, ctimes, elem, h, integ, free)
    sample, interpolate = _evaluators(m, ctx, ends, h, free)
    info = {"plugin": "collocation", "scheme": "hermite-simpson", "N": N, "mode": opts["mode"],
            "quadrature": opts["quadrature"], "n_points": P + V, "n_collocation_points": P,
            **({"mesh": frac.tolist()} if opts["mesh"] else {}),
            **({"gauss_points": opts["gauss_points"], "gauss_intervals": opts["gauss_intervals"]}
               if opts["quadrature"] == "gauss" else {})}
    if opts["degree"] != 3:
        # A warning, not a refusal: a file that names its Radau degree stays usable with --set
        # scheme=hermite-simpson, and nobody takes the solution for one of that degree.
        info["warnings"] = [f"option 'degree' = {opts['degree']} has no effect with scheme = "
                            "\"hermite-simpson\" (q cubic, q' quadratic on each element); scheme = \"radau\" "
                            "takes a degree"]
    tr = Transcription(m, times, sets, weights, sample, ends, info,
                       jerk_components=() if free else ("jerk",) + (("qddd_i",) if V else ()),
                       interpolate=interpolate, expressions=expressions, between=between)
    if free:
        tr.duration_var = m.T
    return tr


def _free_collocation(m, ctx, frac, nodes):
    """A free duration: T a variable, the collocation equations one compiled family over the
    elements (h = T f_k, bilinear in T and the derivatives)."""
    n, T = len(ctx.q), ctx.duration
    J = range(n)
    lo, hi = ctx.duration_bounds
    m.T = pyo.Var(bounds=(lo, hi), initialize=T)
    rows, sym, Tsym, fsym = _element_rows(n)
    rows = [r.xreplace({Tsym: ctx.duration_symbol}) for r in rows]

    grids = [(v, rows_of(m.component(name), n)) for v, name in (("q", "q"), ("v", "qd"), ("a", "qdd"))]
    keys = [(sym[f"{v}{tag}_{j}"], rows, off, j) for v, rows in grids for off, tag in ((0, "0"), (1, "m"), (2, "1"))
            for j in J]

    def element_vars(p):  # p: the first node of the element
        out = {s: rows[p + off][j] for s, rows, off, j in keys}
        out[ctx.duration_symbol] = m.T
        return out

    labels = [f"{e}_{j}" for x in ("q", "qd") for j in ctx.joint_names for e in (f"simpson_{x}", f"hermite_{x}")]
    add_constraint_family(m, "collocation", rows, list(sym.values()) + [ctx.duration_symbol], element_vars,
                          (fsym,), (frac[1:] - frac[:-1])[:, None], 0.0, 0.0, nodes[:-1], labels=labels)


def _fixed_collocation(m, h, n):
    """A fixed duration: the collocation equations as linear Constraints, and the jerk's."""
    N, P, J = len(h), 2 * len(h) + 1, range(n)
    for name, x, dx in (("q", m.q, m.qd), ("qd", m.qd, m.qdd)):
        m.add_component(f"simpson_{name}", pyo.Constraint(range(N), J, rule=lambda _, k, j, x=x, dx=dx: (
            x[2 * k + 2, j] - x[2 * k, j] - h[k] / 6 * (dx[2 * k, j] + 4 * dx[2 * k + 1, j] + dx[2 * k + 2, j]) == 0)))
        m.add_component(f"hermite_{name}", pyo.Constraint(range(N), J, rule=lambda _, k, j, x=x, dx=dx: (
            x[2 * k + 1, j] - (x[2 * k, j] + x[2 * k + 2, j]) / 2 - h[k] / 8 * (dx[2 * k, j] - dx[2 * k + 2, j]) == 0)))

    # Jerk: the slope of the quadratic q'' of each element (at an inner node, the mean of the two
    # elements' slopes: q'' is only continuous there).
    def jerk(_, p, j):
        a = m.qdd
        if p % 2:  # midpoint of element k
            return m.qddd[p, j] == (a[p + 1, j] - a[p - 1, j]) / h[p // 2]
        left = (a[p - 2, j] - 4 * a[p - 1, j] + 3 * a[p, j]) / h[p // 2 - 1] if p > 0 else None
        right = (-3 * a[p, j] + 4 * a[p + 1, j] - a[p + 2, j]) / h[p // 2] if p < P - 1 else None
        slopes = [x for x in (left, right) if x is not None]
        return m.qddd[p, j] == sum(slopes) / len(slopes)

    m.jerk = pyo.Constraint(range(P), J, rule=jerk)


def _interpolated_values(m, ctx, frac, h, elem, bases, P, free):
    """Values at the interpolated points: linear Expressions along the interpolants (q with a free
    duration: a variable and a family), as Transcription.expressions and .between."""
    lag, integ, slope = bases
    n, na, V = len(ctx.q), len(ctx.tau), len(elem)
    first = 2 * np.asarray(elem, int)  # each interpolated point's element's first node
    expressions = {}
    if V:
        q, qd, qdd, tau = (rows_of(m.component(name), k) for name, k in (("q", n), ("qd", n), ("qdd", n),
                                                                          ("tau", na)))

        def along(rows, c, cols):
            """{(v, j): sum_i c[v, i] var[first node + i, j]} for every interpolated point v."""
            return {(v, j): linear(c[v], [rows[first[v] + i][j] for i in range(3)]) for v in range(V) for j in cols}

        J = range(n)
        m.qd_i = indexed_expression(along(qd, lag, J), range(V), J)
        m.qdd_i = indexed_expression(along(qdd, lag, J), range(V), J)
        m.tau_i = indexed_expression(along(tau, lag, range(na)), range(V), range(na))
        if free:
            _free_interpolated_q(m, ctx, frac, elem, integ, q, qd)
        else:
            m.q_i = indexed_expression({
                (v, j): linear([*integ[v] * h[elem[v]], 1.0], [*(qd[first[v] + i][j] for i in range(3)), q[first[v]][j]])
                for v in range(V) for j in J}, range(V), J)
            m.qddd_i = indexed_expression(along(qdd, slope / h[elem][:, None], J), range(V), J)
        at = {key: rows_of(m.component(name), na if key == "tau" else n)
              for key, name in (("q", "q_i"), ("qd", "qd_i"), ("qdd", "qdd_i"), ("tau", "tau_i"), ("qddd", "qddd_i"))
              if not (free and key == "qddd")}
        for v in range(V):
            expressions[P + v] = {key: rows[v] for key, rows in at.items()}
    between = {P + v: (first[v] + np.arange(3), lag[v]) for v in range(V)}
    return expressions, between


def _free_interpolated_q(m, ctx, frac, elem, integ, q, qd):
    """q = q_k + T f_k (integral of the quadratic q'): bilinear, so a variable and a family.
    ``q``, ``qd``: the collocation points' VarData (rows_of)."""
    V, J = len(elem), range(len(ctx.q))
    m.q_i = pyo.Var(range(V), J, initialize=0.0)
    qi = rows_of(m.q_i, len(J))
    qs = sp.symbols("qi q0 v0 vm v1")
    Tsym, fsym, c0, cm, c1 = ctx.duration_symbol, *sp.symbols("f_el c0 cm c1")
    row = qs[0] - qs[1] - Tsym * fsym * (c0 * qs[2] + cm * qs[3] + c1 * qs[4])
    f_el = (frac[1:] - frac[:-1])[elem]
    for j in J:
        def vars_at(v, j=j):
            p0 = 2 * int(elem[v])
            return {qs[0]: qi[v][j], qs[1]: q[p0][j], qs[2]: qd[p0][j], qs[3]: qd[p0 + 1][j],
                    qs[4]: qd[p0 + 2][j], Tsym: m.T}
        add_constraint_family(m, f"interpolated_q_{j}", [row], list(qs) + [Tsym], vars_at,
                              (fsym, c0, cm, c1), np.column_stack([f_el, integ]), 0.0, 0.0,
                              np.arange(V), labels=[ctx.joint_names[j]])


def _simpson(weights, h):
    """quadrature = "simpson": Simpson's rule on each element's node, midpoint and node."""
    for k in range(len(h)):
        weights[2 * k] += h[k] / 6
        weights[2 * k + 1] += 2 * h[k] / 3
        weights[2 * k + 2] += h[k] / 6


def _start_values(m, ctx, ctimes, elem, h, integ, free):
    """Start values at the collocation points (elements.start_points), and q at the interpolated
    points when it is a variable."""
    V, J = len(elem), range(len(ctx.q))
    q, qd = start_points(m, ctx, ctimes)
    if free and V:
        for v in range(V):
            for j in J:
                m.q_i[v, j].set_value(float(q[2 * elem[v], j] + h[elem[v]] * (integ[v] @ qd[2 * elem[v] + np.arange(3), j])))


def _evaluators(m, ctx, ends, h, free):
    """sample(t) and interpolate(values, t) along the elements' interpolants (times scaled by
    T / T_guess with a free duration)."""
    T, N = ctx.duration, len(h)
    P, J, na = 2 * N + 1, range(len(ctx.q)), len(ctx.tau)

    def scale():
        return float(pyo.value(m.T)) / T if free else 1.0

    def locate(t):
        return locate_in_elements(ends, t, scale())

    def combine(basis, values, k):
        """Per time, sum_i basis[:, i] * values at the i-th point (node, midpoint, node) of its element."""
        return sum(basis[:, i:i + 1] * values[2 * k + i] for i in range(3))

    def interpolate(values, t):
        """Pointwise values at the collocation points (the "dynamics" set) along the element's
        quadratic through its node, midpoint and node values."""
        k, s, _ = locate(t)
        return combine(_basis(s)[0], np.asarray(values, float), k)

    def sample(t):
        val = {key: np.array([[pyo.value(var[p, j]) for j in cols] for p in range(P)]).reshape(P, len(cols))
               for key, var, cols in (("q", m.q, J), ("qd", m.qd, J), ("qdd", m.qdd, J), ("tau", m.tau, range(na)))}
        k, s, hk = locate(t)
        lg, ig, sl = _basis(s)
        out = {key: combine(lg, val[key], k) for key in ("qd", "qdd", "tau")}
        out["q"] = val["q"][2 * k] + hk[:, None] * combine(ig, val["qd"], k)
        out["qddd"] = combine(sl, val["qdd"], k) / hk[:, None]
        return out

    return sample, interpolate


plugin = Plugin(
    name="collocation",
    description="Direct collocation, Legendre-Gauss-Radau of degree d (the default) or Hermite-Simpson "
                "(q, q' states, q'' and tau at nodes and midpoints)",
    options={
        "N": Option(20, "number of elements", kind="int"),
        "scheme": Option("radau", "'radau' (orthogonal collocation: the element start and its d Radau points; "
                         "the default, measured the fastest to the accuracy targets with the mesh rounds, "
                         "docs/collocation.md) or 'hermite-simpson' (element ends and midpoints)", kind="str",
                         choices=("hermite-simpson", "radau")),
        "degree": Option(3, "scheme = 'radau': degree d >= 1 of the element's polynomials (d points per "
                         "element, order 2d - 1 at the element ends)", kind="int"),
        "mode": Option("dense", "where path constraints apply: 'knots' (element ends) or 'dense' (collocation, "
                       "quadrature and dense points, and refinement's extra times)", kind="str",
                       choices=("knots", "dense")),
        "quadrature": Option("gauss", "cost integrals: 'gauss' (Gauss-Legendre points along the element's "
                             "interpolants) or 'simpson' (the scheme's rule on the collocation points: "
                             "Simpson's, or Radau's)", kind="str",
                             choices=("gauss", "simpson")),
        "gauss_points": Option(3, "Gauss-Legendre points per sub-interval for quadrature = 'gauss' (radau: "
                               "at least d + 1)", kind="int"),
        "gauss_intervals": Option(6, "sub-intervals per element of the composite Gauss rule", kind="int"),
        "dense_points": Option(0, "extra equally spaced constraint points per element in 'dense' mode "
                               "(refinement adds the violated ones)", kind="int"),
        "extra_times": Option([], "more constraint times in 'dense' mode (added by refinement)", unit="s",
                              kind="floats"),
        "mesh": Option(None, "element ends as N + 1 increasing fractions of the duration from 0 to 1 "
                       "(default: equal elements)", kind="floats"),
    },
    build=build,
    # Passive coordinates and contact forces: their equations of motion hold at every collocation
    # point like the others. A free duration: h = T f with T a variable. Refinement: extra_times.
    capabilities=frozenset({"underactuated", "free-duration", "refine"}),
)
