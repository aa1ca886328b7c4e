"""Physics checks of a trajectory: what the equations of motion and the conservation laws say of it.

``physics_report(model, traj, actuated, forces)`` works on any time grid of a solution (ocframe
runs it on the saved grid, 50 points per subinterval, and writes it to ``solution.json`` under
``physics``; the ``physics`` checker recomputes it from the saved files). It reports:

* ``eom_residual``: the largest |M q'' + C + G - S^T tau - sum J_P^T F_P| over the grid and the
  coordinates, in N m (N for a floating root's root_x, root_y), where and when, and relative to
  the largest generalized force max(1, |M q'' + C + G|). A parameterization that holds the
  equations only at its points (collocation) shows here what it leaves between them.
* ``flight``: for a floating root, every stretch of the grid where no contact force acts (all
  forces below 1e-6 of the body weight), at least three grid points long. There the angular
  momentum about the centre of mass H must stay constant and the centre of mass must follow the
  ballistic path of its initial position and velocity. ``angular_momentum.relative_drift`` is
  (max H - min H) / max |H| over the stretch (0 when H is 0 throughout); ``com.relative_deviation``
  is the largest distance from the ballistic path divided by the largest distance the centre of
  mass travels from its start over the stretch.
* ``contacts``: for every contact whose forces declare their cone (the ``contact`` plugin's, one
  cone per contact: its points' forces summed), the smallest normal force of any of its points
  (N; below 0 the floor pulls, which a unilateral contact forbids) and the smallest friction
  margin f sum F_y - |sum F_x| (N; below 0 the foot would slide), each with where and when, and
  ``ok``: whether the unilateral and friction conditions hold to 1e-6 of the body weight.
* ``ringing``: for every held force (a contact force, an auxiliary the parameterization knows at
  its points), the largest deviation, over those points, of the force from the least-squares
  quadratic through its two neighbours on each side (``ringing(t, values, weight)``), in N and in
  body weights, where and when. A force as smooth as the motion deviates by the quadratic's error
  of O(h^3); one that alternates between neighbouring points by +-a deviates by 8a/3. It needs the
  values at the points, so a report made from the saved grid alone (no ``points``) has none.
"""
from __future__ import annotations

import numpy as np

__all__ = ["physics_report", "residual", "ringing"]


def _forces_of(model, traj, forces):
    """The generalized force (len(t), n) of the listed contact forces, and their summed magnitude."""
    q = np.asarray(traj["q"], float)
    Q = np.zeros_like(q)
    mag = np.zeros(len(q))
    for f in forces:
        F = np.stack([np.zeros(len(q)) if c is None else np.asarray(traj[c], float)
                      for c in f["columns"]], axis=-1)  # (len(t), 2); None: a component not held
        J = model.point_jacobian(f["point"], q)  # (len(t), 2, n)
        Q += np.einsum("tk,tkn->tn", F, J)
        mag += np.linalg.norm(F, axis=-1)
    return Q, mag


def residual(model, traj, actuated, forces=()):
    """(len(t), n) residual of the equations of motion and (len(t), n) generalized forces M q'' + C + G."""
    q, qd, qdd = (np.asarray(traj[k], float) for k in ("q", "qd", "qdd"))
    gen = model.inverse_dynamics(q, qd, qdd)
    rhs, _ = _forces_of(model, traj, forces)
    tau = np.asarray(traj["tau"], float).reshape(len(q), -1)
    for a, name in enumerate(actuated):
        rhs[:, model.joint_names.index(name)] += tau[:, a]
    return gen - rhs, gen


def _stretches(mask, minimum=3):
    out, start = [], None
    for i, m in enumerate(list(mask) + [False]):
        if m and start is None:
            start = i
        elif not m and start is not None:
            if i - start >= minimum:
                out.append((start, i))
            start = None
    return out


def _contacts(model, traj, forces):
    t = np.asarray(traj["t"], float)
    tol = 1e-6 * model.total_mass * max(model.gravity, 1.0)
    groups = {}
    for f in forces:
        if "cone" in f:
            groups.setdefault(tuple(f["cone"]["points"]), (f["cone"], []))[1].append(f)
    out = []
    for points, (cone, fs) in groups.items():
        col = lambda c: np.zeros(len(t)) if c is None else np.asarray(traj[c], float)  # noqa: E731
        normal = np.stack([col(f["columns"][1]) for f in fs])  # (points, len(t))
        i, k = np.unravel_index(np.argmin(normal), normal.shape)
        entry = {"points": list(points), "unilateral": cone["unilateral"], "friction": cone["friction"],
                 "min_normal": {"value": float(normal[i, k]), "point": fs[i]["point"], "t": float(t[k]), "unit": "N"}}
        ok = not cone["unilateral"] or normal[i, k] >= -tol
        if cone["friction"] is not None:
            margin = cone["friction"] * normal.sum(axis=0) - np.abs(sum(col(f["columns"][0]) for f in fs))
            k = int(np.argmin(margin))
            entry["friction_margin"] = {"min": float(margin[k]), "t": float(t[k]), "unit": "N"}
            ok = ok and margin[k] >= -tol
        entry["ok"] = bool(ok)
        out.append(entry)
    return out


def ringing(t, values):
    """Per point of ``values`` (len(t), k) at the increasing times ``t``: |value - the least-squares
    quadratic in t through the two points before it and the two after it, evaluated at its time|
    (zero where a point lacks two neighbours on either side). Exact quadratics give zero."""
    t = np.asarray(t, float)
    v = np.asarray(values, float).reshape(len(t), -1)
    out = np.zeros_like(v)
    for i in range(2, len(t) - 2):
        idx = [i - 2, i - 1, i + 1, i + 2]
        scale = max(t[i + 2] - t[i - 2], 1e-300)
        x = (t[idx] - t[i]) / scale  # centred and scaled: a well-conditioned 4 x 3 system
        A = np.stack([np.ones(4), x, x * x], axis=1)
        coef, *_ = np.linalg.lstsq(A, v[idx], rcond=None)
        out[i] = np.abs(v[i] - coef[0])
    return out


def _ringing(model, points):
    """The ``ringing`` entries of the held forces at the points: ``points`` = {"t": [...], label:
    [...] per force column}, the values at the parameterization's points."""
    weight = model.total_mass * max(model.gravity, 1e-12)
    t = np.asarray(points.get("t", []), float)
    out = []
    for label, values in points.items():
        if label == "t" or len(t) < 5:
            continue
        dev = ringing(t, np.asarray(values, float))[:, 0]
        k = int(np.argmax(dev))
        out.append({"force": label, "max": float(dev[k]), "body_weights": float(dev[k] / weight),
                    "t": float(t[k]), "unit": "N"})
    return out


def physics_report(model, traj, actuated, forces=(), points=None) -> dict:
    """The report of a trajectory on its grid; ``points``: the held forces' values at the
    parameterization's points, {"t": [...], label: [...]}, for their ``ringing``."""
    t = np.asarray(traj["t"], float)
    res, gen = residual(model, traj, actuated, forces)
    i, j = np.unravel_index(np.argmax(np.abs(res)), res.shape) if res.size else (0, 0)
    worst = float(np.abs(res).max()) if res.size else 0.0
    name = model.joint_names[j] if res.size else ""
    report = {"eom_residual": {
        "max": worst, "unit": "N" if name in ("root_x", "root_y") else "N m", "coordinate": name,
        "t": float(t[i]) if len(t) else 0.0,
        "relative": worst / max(1.0, float(np.abs(gen).max()) if gen.size else 1.0),
        "per_coordinate": {c: float(np.abs(res[:, k]).max()) for k, c in enumerate(model.joint_names)},
    }, "flight": [], "contacts": _contacts(model, traj, forces), "ringing": _ringing(model, points or {})}
    if not model.floating:
        return report
    _, mag = _forces_of(model, traj, forces)
    weight = model.total_mass * max(model.gravity, 1e-12)
    q, qd = np.asarray(traj["q"], float), np.asarray(traj["qd"], float)
    for a, b in _stretches(mag <= 1e-6 * weight):
        H = model.momentum(q[a:b], qd[a:b])[:, 2]
        c, v = model.point("com", q[a:b], qd[a:b])
        tau_t = (t[a:b] - t[a])[:, None]
        ballistic = c[0] + v[0] * tau_t + 0.5 * np.array([0.0, -model.gravity]) * tau_t ** 2
        dev = np.linalg.norm(c - ballistic, axis=1)
        travel = np.linalg.norm(c - c[0], axis=1).max()
        hmax = float(np.abs(H).max())
        report["flight"].append({
            "t0": float(t[a]), "t1": float(t[b - 1]), "points": int(b - a),
            "angular_momentum": {"mean": float(H.mean()), "drift": float(H.max() - H.min()),
                                 "relative_drift": float((H.max() - H.min()) / hmax) if hmax > 0 else 0.0,
                                 "unit": "kg m^2/s"},
            "com": {"max_deviation": float(dev.max()),
                    "relative_deviation": float(dev.max() / travel) if travel > 0 else 0.0, "unit": "m"},
        })
    return report


def summary_lines(report) -> list[str]:
    """The report in a few lines for a terminal."""
    r = report["eom_residual"]
    lines = [f"equations of motion: largest residual {r['max']:.3g} {r['unit']} ({r['coordinate']}, "
             f"t = {r['t']:.4g} s), {r['relative']:.2e} relative"]
    for f in report.get("flight", []):
        h, c = f["angular_momentum"], f["com"]
        lines.append(f"flight {f['t0']:.4g}-{f['t1']:.4g} s: angular momentum {h['mean']:.4g} {h['unit']}, "
                     f"drift {h['drift']:.2e} {h['unit']} ({h['relative_drift']:.2e} relative); centre of mass off the ballistic path by "
                     f"{c['max_deviation']:.3g} m ({c['relative_deviation']:.2e} relative)")
    for c in report.get("contacts", []):
        n = c["min_normal"]
        line = (f"contact {'+'.join(c['points'])}: smallest normal force {n['value']:.4g} N ({n['point']}, "
                f"t = {n['t']:.4g} s{'' if c['unilateral'] else '; not unilateral: it may pull'})")
        if "friction_margin" in c:
            m = c["friction_margin"]
            line += f", smallest friction margin {m['min']:.4g} N (f = {c['friction']:g}, t = {m['t']:.4g} s)"
        lines.append(line + ("" if c["ok"] else ": VIOLATED (the floor pulls or the contact slides)"))
    if report.get("ringing"):
        r = max(report["ringing"], key=lambda e: e["max"])
        lines.append(f"ringing: largest {r['max']:.3g} N ({r['body_weights']:.2%} of the body weight), "
                     f"{r['force']} at t = {r['t']:.4g} s")
    return lines
