"""Checker ``pmp-bang-off-bang``: is a solution's torque bang-off-bang, and does it obey (18)?

Two independent reports per joint (see docs/pmp.md for the theory and the derivation):

* **Structure.** Every sample of tau_i on the solution's grid (50 points per subinterval) is
  classified as ``lower`` (tau <= tau_min + tol_bound * span), ``upper`` (tau >= tau_max -
  tol_bound * span), ``off`` (|tau| <= tol_off * span) or ``interior``, span = tau_max - tau_min
  (bounds come first if the classes overlap). Time fractions are trapezoid-weighted;
  ``bang_off_bang_fraction`` = lower + off + upper. Arcs are maximal runs of one class, after
  single-sample blips between two samples of one class are given that class. ``switches`` counts
  class changes between *significant* arcs (longer than ``min_arc``, default one subinterval): a
  short transitional arc between two other arcs (e.g. the few interior samples of a steep
  bang -> off descent) is not a switch of its own; the switch time is the middle of it.

* **Maximum principle.** For a collocation solution the costate of the generalized momentum is
  y_{n+i}(t_p) = + lambda_p / w_p, lambda_p the Ipopt multiplier of the dynamics residual
  M q'' + C + G - tau = 0 of joint i at point p and w_p its quadrature weight: Simpson's for
  Hermite-Simpson, Radau's for ``scheme = "radau"`` (no costate at its t = 0, whose weight is 0);
  derivation and sign in docs/pmp.md. tau_i(t) agrees with the maximum principle where it lies in the set of maximizers
  of  y u - beta |u| - c u^2 / 2  over [tau_min, tau_max], beta = xi_e |q_i'|, c the effort weight
  (c = 0: exactly formula (18), with the corrected sign form at q_i' = 0). y is interpolated
  linearly between the collocation points; the switching function is given a relative slack
  ``tol_switch`` (the maximizer set of every y' in [y - d, y + d], d = tol_switch * (beta + |y|))
  plus an absolute floor ``tol_y`` * max_p(|y_p| + beta_p), and tau a slack ``tol_pmp`` * span.
  Spline-c3 solutions get ``{"available": false}``: their dynamics multipliers are only the
  subgradients of the cost at tau_p (no adjoint equation links them), so any tau would "agree".

  xi_e and c come from the options ``xi`` and ``zeta`` if given, else from the cost plugin's
  ``pmp`` hook (``ocframe.plugin.Plugin.pmp``; sthenic, energetic and mixed have one), else --
  for a solution.json that does not name its cost -- from the multipliers. A cost without the
  hook gets ``{"available": false}``: its Lagrangian is not known to be of this form.
"""
from __future__ import annotations

import math

import numpy as np

from ocframe.plugin import OcframeError, Option, Plugin, PluginError, check_options, elementary_max, load_plugin
from ocframe_std.radau import radau_rule

CLASSES = ("lower", "off", "upper", "interior")


# ---- torque limits and cost weights -------------------------------------------------------------

def _torque_limits(solution, options):
    """{joint: (lo, hi)} from the solution (in memory or solution.json), else the options."""
    names = list(getattr(solution, "actuated_names", None) or solution.joint_names)
    found = getattr(solution, "torque_limits", None) or (getattr(solution, "extra", {}) or {}).get("torque_limits")
    if not found:
        built = getattr(solution, "built", None)
        found = dict(built.ctx.torque_limits) if built is not None else {}
    out, source = {}, "solution"
    for k, j in enumerate(names):
        pair = (found or {}).get(j)
        if pair is None or pair[0] is None or pair[1] is None:
            lo, hi = options["tau_min"], options["tau_max"]
            lo = lo[k] if isinstance(lo, list) else lo
            hi = hi[k] if isinstance(hi, list) else hi
            pair, source = (lo, hi), "options"
        out[j] = (float(pair[0]), float(pair[1]))
    return out, source


def _cost_weights(solution, options):
    """(xi_e, c, source): per-joint effective energetic weight and effort weight of the
    Lagrangian l = sum xi_e |q' tau| + c tau^2 / 2, as the options or the cost plugin's ``pmp``
    hook give them; None if the cost is unknown (an older solution.json); a str, the reason, if
    the cost is known and does not describe itself so."""
    n = len(solution.joint_names)

    def per_joint(v):
        return np.broadcast_to(np.asarray(v, float), (n,)).copy()

    if options.get("xi") is not None:
        return per_joint(options["xi"]), per_joint(options.get("zeta") or 0.0), "options"
    spec = (getattr(solution, "extra", {}) or {}).get("cost")
    built = getattr(solution, "built", None)
    if built is not None:
        spec = {"plugin": built.problem.cost.plugin, "options": built.problem.cost.options}
        actuated, limits = tuple(built.ctx.actuated_names), dict(built.ctx.torque_limits)
    else:
        actuated = tuple(getattr(solution, "actuated_names", None) or solution.joint_names)
        limits = _torque_limits(solution, {"tau_min": -math.inf, "tau_max": math.inf})[0]
    if not (isinstance(spec, dict) and "plugin" in spec):
        return None
    name = spec["plugin"]
    try:
        plugin = load_plugin("costs", name)
    except PluginError as exc:
        return f"not applicable: the cost plugin cannot be asked for its Lagrangian: {exc}"
    hook = getattr(plugin, "pmp", None)
    form = "sum xi_i |q_i' tau_i| + c_i tau_i^2 / 2"
    if hook is None:
        return f"not applicable: cost plugin {name!r} does not describe its Lagrangian as {form} (no pmp hook)"
    opts = check_options(plugin, dict(spec.get("options", {})), "pmp-bang-off-bang")
    try:
        w = hook(opts, actuated, limits)
    except OcframeError as exc:
        raise OcframeError(f"pmp-bang-off-bang: cost {name!r}: {exc}") from exc
    if w is None:
        return f"not applicable: cost plugin {name!r} with these options is not of the form {form}"
    return per_joint(w[0]), per_joint(w[1]), f"cost plugin {name!r}"


def _infer_weights(solution, y, w, traj_pts, tol_abs, lo, hi):
    """Cost weights from the multipliers when the cost options are not known (loaded solution):
    xi_e = |mu_p| / w_p (mu the split multiplier) where |q' tau| is clearly nonzero; c from the
    tau-stationarity y = c tau + xi_e |q'| sign(tau) at points where tau is strictly interior (off
    the bounds, whose multipliers would enter) and clearly nonzero; c = 0 without such points."""
    n = len(solution.joint_names)
    qd, tau = traj_pts["qd"], traj_pts["tau"]
    xi = np.zeros(n)
    split = solution.multipliers.get("split") or next(
        (v for k, v in solution.multipliers.items() if k.endswith(".split")), None)
    if split is not None and len(split["t"]) != len(w):
        # the split at the Gauss points of the elements (quadrature = "gauss"): their weights
        ts = np.asarray(split["t"], float)
        info = solution.parameterization or {}
        g, ms = int(info.get("gauss_points", 0)), int(info.get("gauss_intervals", 1))
        k = np.asarray(solution.knots, float)
        if g and len(ts) == g * ms * (len(k) - 1):
            _, gw = np.polynomial.legendre.leggauss(g)
            w = (np.tile(gw / 2 / ms, ms)[None, :] * np.diff(k)[:, None]).ravel()
            pts = solution.trajectory(ts)
            qd, tau = np.asarray(pts["qd"], float), np.asarray(pts["tau"], float)
    if split is not None and len(split["t"]) == len(w):
        mu = np.asarray(split["values"], float)
        for j in range(n):
            power = np.abs(qd[:, j] * tau[:, j])
            sel = (power > 1e-3 * max(power.max(), 1e-300)) & (w > 0)
            if sel.any():
                xi[j] = float(np.median(np.abs(mu[sel, j]) / w[sel]))
    qd, tau = traj_pts["qd"], traj_pts["tau"]
    c = np.zeros(n)
    for j in range(n):
        x = tau[:, j]
        sel = (np.abs(x) > tol_abs[j]) & (x > lo[j] + tol_abs[j]) & (x < hi[j] - tol_abs[j])
        if sel.any():
            r = y[sel, j] - xi[j] * np.abs(qd[sel, j]) * np.sign(x[sel])
            cj = max(float(np.dot(r, x[sel]) / np.dot(x[sel], x[sel])), 0.0)
            # an effort weight only if it explains the residual (with Gauss quadrature the
            # point relation y = l'(tau) is approximate, which a pure work cost leaves as noise)
            if np.linalg.norm(r - cj * x[sel]) < 0.1 * np.linalg.norm(r):
                c[j] = cj
    return xi, c


# ---- the maximizer --------------------------------------------------------------------------------

def maximizer(y, beta, c, a, b):
    """(lo, hi): maximizers of y u - beta |u| - c u^2 / 2 over [a, b] (c >= 0, beta >= 0).
    c == 0: the dead zone / sign form of formula (18) (``ocframe.plugin.elementary_max``);
    c > 0: the unique saturated soft threshold clip(sign(y) max(|y| - beta, 0) / c, a, b)."""
    y, beta, c = np.broadcast_arrays(*(np.asarray(v, float) for v in (y, beta, c)))
    lo, hi = elementary_max(y, beta, a, b)
    csafe = np.where(c > 0, c, 1.0)
    u = np.clip(np.sign(y) * np.maximum(np.abs(y) - beta, 0.0) / csafe, a, b)
    return np.where(c > 0, u, lo), np.where(c > 0, u, hi)


# ---- structure ------------------------------------------------------------------------------------

def _classify(tau, lo, hi, tol_bound, tol_off):
    finite = math.isfinite(lo) and math.isfinite(hi)
    span = hi - lo if finite else max(float(np.max(np.abs(tau))), 1e-12)
    cls = np.full(tau.shape, 3, int)
    cls[np.abs(tau) <= tol_off * span] = 1
    if math.isfinite(hi):
        cls[tau >= hi - tol_bound * span] = 2
    if math.isfinite(lo):
        cls[tau <= lo + tol_bound * span] = 0
    return cls, span


def _trapezoid_weights(t):
    dt = np.diff(t)
    w = np.zeros_like(t)
    w[:-1] += dt / 2
    w[1:] += dt / 2
    return w


def _runs(cls):
    """[(class, i0, i1)] maximal runs, i1 inclusive."""
    edges = np.flatnonzero(np.diff(cls)) + 1
    starts = np.concatenate([[0], edges])
    ends = np.concatenate([edges - 1, [len(cls) - 1]])
    return [(int(cls[a]), int(a), int(b)) for a, b in zip(starts, ends)]


def _structure(t, tau, lo, hi, opts, min_arc):
    cls, span = _classify(tau, lo, hi, opts["tol_bound"], opts["tol_off"])
    # single-sample blips between two samples of one class take that class
    blip = np.zeros(len(cls), bool)
    blip[1:-1] = (cls[1:-1] != cls[:-2]) & (cls[:-2] == cls[2:])
    cls = np.where(blip, np.roll(cls, 1), cls)
    wt = _trapezoid_weights(t)
    total = t[-1] - t[0]
    fractions = {name: float(wt[cls == k].sum() / total) for k, name in enumerate(CLASSES)}
    runs = _runs(cls)
    # arc [t_start, t_end]: from the midpoint with the previous run to the midpoint with the next
    bounds = [t[0]] + [0.5 * (t[r[2]] + t[r[2] + 1]) for r in runs[:-1]] + [t[-1]]
    arcs = [[CLASSES[r[0]], float(bounds[k]), float(bounds[k + 1])] for k, r in enumerate(runs)]
    significant = [a for a in arcs if a[2] - a[1] > min_arc]
    switch_times = []
    for prev, nxt in zip(significant[:-1], significant[1:]):
        if prev[0] != nxt[0]:
            switch_times.append(0.5 * (prev[2] + nxt[1]))
    return {
        "fractions": fractions,
        "bang_off_bang_fraction": fractions["lower"] + fractions["off"] + fractions["upper"],
        "switches": len(switch_times),
        "switch_times": [float(s) for s in switch_times],
        "arcs": arcs,
        "span": float(span),
    }


# ---- costate reconstruction -----------------------------------------------------------------------

def _simpson_weights(times):
    """Hermite-Simpson quadrature weights of the collocation points (h/6, 4h/6, h/6 per element,
    elements of any lengths). They are also the integrals of the points' quadratic Lagrange
    functions, which is the weight a collocation point's torque carries when the cost is
    integrated by Gauss points along the element's interpolants: either way lambda_p / w_p is the
    costate at the point."""
    t = np.asarray(times, float)
    h = t[2::2] - t[0:-1:2]
    w = np.zeros(len(t))
    w[0:-1:2] += h / 6
    w[1::2] += 2 * h / 3
    w[2::2] += h / 6
    return w


def costate(solution):
    """(t_p, y (P, n), w_p) from the dynamics multipliers of a collocation solution, or a string:
    the reason it cannot be done. y_{n+i}(t_p) = + lambda_p,i / w_p (see docs/pmp.md)."""
    info = solution.parameterization or {}
    plugin = info.get("plugin")
    if plugin != "collocation":
        if plugin == "spline-c3":
            return ("spline-c3: the dynamics multipliers (knots and Gauss points) equal the cost "
                    "subgradient at tau_p by the tau-stationarity alone; q is a global spline, so no "
                    "adjoint equation makes lambda_p/w_p a costate (the 'agreement' would hold for any "
                    "tau; at the knots w_p = 0). Re-solve with [parameterization] plugin = \"collocation\".")
        return f"parameterization {plugin!r}: costate reconstruction is implemented for collocation only"
    dyn = solution.multipliers.get("dynamics")
    if dyn is None:
        return "no multipliers of the 'dynamics' family in the solution"
    t = np.asarray(dyn["t"], float)
    lam = np.asarray(dyn["values"], float)
    P, N = len(t), int(info.get("N", 0))
    if info.get("scheme", "hermite-simpson") == "radau":
        d = int(info.get("degree", 0))
        if P != N * d + 1 or N < 1:
            return f"dynamics multipliers at {P} points, expected N d + 1 = {N * d + 1}"
        w = _radau_weights(t, d)
    else:
        if P != 2 * N + 1 or P < 3:
            return f"dynamics multipliers at {P} points, expected 2N + 1 = {2 * N + 1}"
        w = _simpson_weights(t)
    keep = w > 1e-12 * w.max()  # Radau's t = 0 (d >= 2): no weight, its tau enters no quadrature
    return t[keep], lam[keep] / w[keep, None], w[keep]


def _radau_weights(times, d):
    """The points' Radau weights h_k b_j, summed where two elements share an end: the integrals of
    their Lagrange functions, as _simpson_weights are for Hermite-Simpson (Garg et al. 2010's
    costate mapping of Legendre-Gauss-Radau collocation: lambda_p / w_p)."""
    t = np.asarray(times, float)
    w = np.zeros(len(t))
    radau_rule(d)(w, np.diff(t[::d]))
    return w


def _pmp(solution, traj, limits, opts):
    rec = costate(solution)
    if isinstance(rec, str):
        return {"available": False, "reason": rec}
    tp, yp, w = rec
    n = len(solution.joint_names)
    if not solution.success:
        note = "the solve did not succeed: the multipliers are those of the last iterate"
    else:
        note = None
    lo = np.array([limits[j][0] for j in solution.joint_names])
    hi = np.array([limits[j][1] for j in solution.joint_names])
    if not (np.all(lo < 0) and np.all(hi > 0) and np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
        return {"available": False, "reason": "formula (18) needs finite torque bounds tau_min < 0 < tau_max "
                                               "for every joint (give tau_min/tau_max options)"}
    span = hi - lo
    weights = _cost_weights(solution, opts)
    if isinstance(weights, str):
        return {"available": False, "reason": weights}
    if weights is None:
        pts = solution.trajectory(tp)
        xi, c = _infer_weights(solution, yp, w, pts, opts["tol_off"] * span, lo, hi)
        source = "inferred from the split and dynamics multipliers (cost options not in solution.json)"
    else:
        xi, c, source = weights
    t = np.asarray(traj["t"], float)
    y = np.stack([np.interp(t, tp, yp[:, j]) for j in range(n)], -1)
    qd, tau = np.asarray(traj["qd"], float), np.asarray(traj["tau"], float)
    beta = xi[None, :] * np.abs(qd)
    # switching-function slack: relative, plus an absolute floor tol_y * (scale of y and beta of the
    # joint), so that y ~ 1e-9 (barrier noise) at q' ~ 0 counts as the singular case y = beta = 0
    floor = opts["tol_y"] * np.max(np.abs(yp) + xi[None, :] * np.abs(np.asarray(
        solution.trajectory(tp)["qd"], float)), axis=0)[None, :]
    d = opts["tol_switch"] * (beta + np.abs(y)) + floor
    lo_set, _ = maximizer(y - d, beta, c[None, :], lo, hi)
    _, hi_set = maximizer(y + d, beta, c[None, :], lo, hi)
    slack = opts["tol_pmp"] * span[None, :]
    ok = (tau >= lo_set - slack) & (tau <= hi_set + slack)
    wt = _trapezoid_weights(t)
    agree = (wt[:, None] * ok).sum(0) / wt.sum()
    # the same test at the collocation points only: there it is the discrete tau-stationarity (KKT),
    # so a low value means an unconverged solve or wrong cost weights, not an unresolved optimum
    pts = solution.trajectory(tp)
    bp = xi[None, :] * np.abs(np.asarray(pts["qd"], float))
    dp = opts["tol_switch"] * (bp + np.abs(yp)) + floor
    lp, _ = maximizer(yp - dp, bp, c[None, :], lo, hi)
    _, hp = maximizer(yp + dp, bp, c[None, :], lo, hi)
    taup = np.asarray(pts["tau"], float)
    at_points = ((taup >= lp - slack) & (taup <= hp + slack)).mean(0)
    out = {
        "available": True,
        "costate": "y_{n+i}(t_p) = +lambda_p / w_p (Ipopt dynamics multiplier over the point's quadrature "
                   "weight, Simpson's or Radau's)",
        "weights_source": source,
        "xi_effective": xi.tolist(),
        "effort_weight": c.tolist(),
        "formula": "(18) dead zone" if np.all(c == 0) else "saturated soft threshold (mixed cost, c > 0)",
        "agreement": {j: float(agree[k]) for k, j in enumerate(solution.joint_names)},
        "agreement_at_points": {j: float(at_points[k]) for k, j in enumerate(solution.joint_names)},
        "costate_points": {"t": tp.tolist(), "y": yp.tolist()},
    }
    if note:
        out["note"] = note
    return out


# ---- the checker ----------------------------------------------------------------------------------

def check(solution, options: dict) -> dict:
    limits, lsource = _torque_limits(solution, options)
    traj = solution.trajectory()
    t = np.asarray(traj["t"], float)
    tau = np.asarray(traj["tau"], float)
    knots = np.asarray(solution.knots, float)
    min_arc = options["min_arc"]
    if min_arc is None or min_arc < 0:
        min_arc = float(np.max(np.diff(knots))) if len(knots) > 1 else 0.0
    joints = {}
    actuated = list(getattr(solution, "actuated_names", None) or solution.joint_names)
    for k, j in enumerate(actuated):
        joints[j] = _structure(t, tau[:, k], *limits[j], options, min_arc)
        joints[j]["limits"] = list(limits[j])
    if actuated != list(solution.joint_names):
        pmp = {"available": False, "reason": "the costate formula (18) is derived for a fully actuated "
                                             "model; this one has unactuated coordinates"}
    else:
        pmp = _pmp(solution, traj, limits, options)
    for j in joints:
        joints[j]["pmp_agreement"] = pmp["agreement"][j] if pmp["available"] else None
    names = list(joints)
    overall = {
        "fractions": {c: float(np.mean([joints[j]["fractions"][c] for j in names])) for c in CLASSES},
        "bang_off_bang_fraction": float(np.mean([joints[j]["bang_off_bang_fraction"] for j in names])),
        "switches": int(sum(joints[j]["switches"] for j in names)),
        "pmp_agreement": (float(np.mean([joints[j]["pmp_agreement"] for j in names]))
                          if pmp["available"] else None),
    }
    return {
        "joints": joints,
        "overall": overall,
        "pmp": pmp,
        "torque_limits_source": lsource,
        "options": {**options, "min_arc": min_arc},
    }


plugin = Plugin(
    name="pmp-bang-off-bang",
    description="Bang-off-bang structure of the torques and agreement with the maximum principle, formula (18)",
    options={
        "tol_bound": Option(0.02, "at a bound: within tol_bound * (tau_max - tau_min) of it", kind="float"),
        "tol_off": Option(0.02, "off: |tau| <= tol_off * (tau_max - tau_min)", kind="float"),
        "tol_pmp": Option(0.02, "agreement: tau within tol_pmp * span of the maximizer set", kind="float"),
        "tol_switch": Option(0.02, "relative slack of the switching function y vs xi |q'|", kind="float"),
        "tol_y": Option(1e-3, "absolute slack of the switching function, relative to the joint's "
                              "max |y| + xi |q'|", kind="float"),
        "min_arc": Option(None, "shorter arcs are transitions, not switches (default: one subinterval)",
                          unit="s"),
        "tau_min": Option(-math.inf, "lower torque bound if the solution has none (number or list)",
                          unit="N m", kind="floats"),
        "tau_max": Option(math.inf, "upper torque bound if the solution has none (number or list)",
                          unit="N m", kind="floats"),
        "xi": Option(None, "effective energetic weight per joint (default: from the cost)"),
        "zeta": Option(None, "effective effort weight c per joint, l = xi|q' tau| + c tau^2/2 "
                             "(default: from the cost)"),
    },
    check=check,
)
