"""Initial guesses: what a parameterization starts its variables from.

The problem's ``[guess]`` table (all keys optional)::

    initial = { deg = [87, 0, ...] }   # posture at t = 0 (radians as a plain list)
    final = [...]                      # posture at t = T
    postures = [ { t = 0.5, q = { deg = [...] } } ]   # more postures, piecewise-linear in time
    from = "results/free-a1"           # a saved solution directory (relative to the problem file)
    from = "record.csv"                # or a CSV of a movement: column t (s), q_<joint> for every joint

or a Solution object passed to ``solve(..., guess=solution)`` (continuation). With no guess, every
joint stays at zero.

A solution of another model of the same body (a fixed root where this model's floats, or the other
way round) is matched by the names of the coordinates. A floating root's root_x, root_y and
root_angle that the solution lacks are those of this model's root link in the solution's own
kinematics (its model file, which solution.json names); any other coordinate it lacks comes from
the postures given beside ``from`` (initial, final, postures), which must then be there.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ocframe.core.errors import OcframeError
from ocframe.model.model import load_model
from ocframe.model.schema import ROOT_COORDINATES
from ocframe.problem.records import read_record
from ocframe.results.solution import Solution
from ocframe.transcription.spline import interval_of


def angles(value, n, where, angular=None):
    """A posture: n values in radians, or { deg = [...] } (degrees for the angles; a floating
    root's root_x and root_y stay in metres)."""
    angular = angular if angular is not None else (True,) * n
    if isinstance(value, dict) and set(value) == {"deg"} and isinstance(value["deg"], list):
        value = [math.radians(v) if a else v for v, a in zip(value["deg"], angular)] + value["deg"][n:]
    if not (isinstance(value, list) and len(value) == n and all(isinstance(v, (int, float)) for v in value)):
        raise OcframeError(f"[guess] {where}: expected {n} values, one per coordinate of q (a list, or "
                           f"{{ deg = [...] }}), given {value!r}")
    if not all(math.isfinite(v) for v in value):
        raise OcframeError(f"[guess] {where}: expected finite numbers, given {value!r}; replace nan/inf")
    return np.asarray(value, float)


def guess_trajectory(ctx):
    """A function t -> (q, qd, qdd), arrays (len(t), n), from ctx.guess."""
    g, n, T = ctx.guess, len(ctx.q), ctx.duration
    angular = ctx.model.angular
    if g is None or (isinstance(g, dict) and not g):
        return lambda t: tuple(np.zeros((len(np.atleast_1d(t)), n)) for _ in range(3))
    own = getattr(ctx, "file_guess", None)
    if not isinstance(g, dict):  # a Solution
        return _from_solution(g, T, ctx, own if isinstance(own, dict) else {}, "the guess solution")
    unknown = set(g) - {"initial", "final", "postures", "from"}
    if unknown:
        raise OcframeError(f"[guess]: unknown key {sorted(unknown)[0]!r}; the keys are initial, final, "
                           "postures, from")
    if "from" in g:
        path = Path(g["from"])
        if not path.is_absolute():
            path = Path(getattr(ctx, "problem_dir", ".")) / path
        if path.suffix.lower() == ".csv":
            return _from_csv(path, ctx.model.joint_names, T)
        if path.is_file():
            raise OcframeError(f"[guess] from: {path} is a file, not a saved solution directory or a CSV; "
                               "give the directory ocframe solve wrote (solution.json, trajectory.csv), or a "
                               ".csv of the movement")
        return _from_solution(Solution.load(path), T, ctx, {k: v for k, v in g.items() if k != "from"},
                              f"[guess] from {g['from']}")
    return _postures(g, n, T, angular)


def _postures(g, n, T, angular):
    """initial, final and postures, piecewise linear in time (with none, every coordinate at zero)."""
    knots_t, knots_q = [], []
    if "initial" in g:
        knots_t.append(0.0)
        knots_q.append(angles(g["initial"], n, "initial", angular))
    postures = g.get("postures", [])
    if not isinstance(postures, list):
        raise OcframeError("[guess] postures: expected a list of tables, postures = [ { t = 0.5, q = [...] } ], "
                           f"given {postures!r}")
    for k, p in enumerate(postures):
        t = p.get("t") if isinstance(p, dict) else None
        if not isinstance(p, dict) or set(p) != {"t", "q"}:
            raise OcframeError(f"[guess] postures[{k}]: expected a table {{ t = <s>, q = [...] }} (t and q only), "
                               f"given {p!r}")
        if isinstance(t, bool) or not isinstance(t, (int, float)) or not t >= 0.0:
            raise OcframeError(f"[guess] postures[{k}].t: expected a time >= 0 in seconds, given {t!r}")
        knots_t.append(float(t))
        knots_q.append(angles(p["q"], n, f"postures[{k}].q", angular))
    if "final" in g:
        knots_t.append(T)
        knots_q.append(angles(g["final"], n, "final", angular))
    if not knots_t:
        knots_q = [np.zeros(n)]
        knots_t = [0.0]
    order = np.argsort(knots_t, kind="stable")
    kt, kq = np.asarray(knots_t)[order], np.asarray(knots_q)[order]
    if np.any(np.diff(kt) == 0):
        raise OcframeError(f"[guess]: two postures at t = {kt[np.flatnonzero(np.diff(kt) == 0)[0]]:g} s (initial is "
                           "t = 0, final t = T); give each time once")
    if len(kt) == 1:
        return lambda t: (np.tile(kq[0], (len(np.atleast_1d(t)), 1)),
                          np.zeros((len(np.atleast_1d(t)), n)), np.zeros((len(np.atleast_1d(t)), n)))

    def f(t):
        t = np.atleast_1d(np.asarray(t, float))
        q = np.stack([np.interp(t, kt, kq[:, j]) for j in range(n)], -1)
        seg = interval_of(kt, t)
        qd = (kq[seg + 1] - kq[seg]) / (kt[seg + 1] - kt[seg])[:, None]
        return q, qd, np.zeros_like(q)

    return f


def _from_solution(sol, T, ctx, own, who):
    """A solution's motion on [0, T]; ``own``: the file's postures, for coordinates it lacks."""
    scale = float(sol.duration) / T
    names, src = list(ctx.model.joint_names), list(sol.joint_names)

    def sampled(t):
        tr = sol.trajectory(np.clip(np.atleast_1d(t) * scale, 0, sol.duration))
        return np.asarray(tr["q"]), np.asarray(tr["qd"]) * scale, np.asarray(tr["qdd"]) * scale**2

    if names == src:
        return sampled
    take = [src.index(j) if j in src else None for j in names]
    missing = [j for j, k in zip(names, take) if k is None]
    root = None
    if ctx.model.floating and set(missing) & set(ROOT_COORDINATES):
        root = _root_in(sol, ctx.model.root_link)
        if root is not None:
            missing = [j for j in missing if j not in ROOT_COORDINATES]
    rest = None
    if missing:
        if not any(k in own for k in ("initial", "final", "postures")):
            raise OcframeError(
                f"{who}: the solution's model has the coordinates ({', '.join(src)}), this one "
                f"({', '.join(names)}): {', '.join(missing)} {'is' if len(missing) == 1 else 'are'} not in "
                f"it{_why_no_root(ctx, root)}; give [guess] initial (and final, postures) beside from: "
                "those coordinates are taken from them")
        rest = _postures(own, len(names), T, ctx.model.angular)

    def f(t):
        q, qd, qdd = sampled(t)
        out = [np.zeros((len(q), len(names))) for _ in range(3)]
        parts = [rest(t) if rest is not None else None, _frame(root, q, qd, qdd) if root is not None else None]
        for j, (name, k) in enumerate(zip(names, take)):
            for a in range(3):
                if k is not None:
                    out[a][:, j] = (q, qd, qdd)[a][:, k]
                elif root is not None and name in ROOT_COORDINATES:
                    out[a][:, j] = parts[1][a][:, ROOT_COORDINATES.index(name)]
                else:
                    out[a][:, j] = parts[0][a][:, j]
        return tuple(out)

    return f


def _why_no_root(ctx, root):
    if ctx.model.floating and root is None:
        return (f" (nor the root link {ctx.model.root_link!r} in a model file of the solution, which would give "
                "its root coordinates)")
    return ""


def _root_in(sol, link):
    """How to place ``link`` (this model's floating root) in a solution's kinematics: the chain of
    the solution's model from its root to that link, or None when the model or the link is not
    there."""
    path = (sol.extra or {}).get("model_path")
    if not path or not Path(path).exists():
        return None
    try:
        model = load_model(path)
    except OcframeError:
        return None
    links = {lk.name: lk for lk in model.links}
    if link not in links:
        return None
    chain = []  # (joint index in q or None for the root, offset along the parent) from the link to the root
    name = link
    while links[name].parent is not None:
        lk = links[name]
        parent = links[lk.parent]
        chain.append((list(sol.joint_names).index(lk.joint), parent.length if lk.at is None else lk.at))
        name = lk.parent
    return model, chain[::-1]


def _frame(root, q, qd, qdd):
    """root_x, root_y, root_angle of the link and their first two derivatives, (len(t), 3) each: the
    proximal point of each link is its parent's plus ``at`` along the parent, theta_k = theta_parent + q_k."""
    model, chain = root
    names = list(model.joint_names)
    if model.floating:
        ix, iy, ia = (names.index(c) for c in ROOT_COORDINATES)
        x, y, th = q[:, ix].copy(), q[:, iy].copy(), q[:, ia].copy()
        dx, dy, dth = qd[:, ix].copy(), qd[:, iy].copy(), qd[:, ia].copy()
        ddx, ddy, ddth = qdd[:, ix].copy(), qdd[:, iy].copy(), qdd[:, ia].copy()
    else:
        n = len(q)
        x, y, th = np.full(n, model.root_position[0]), np.full(n, model.root_position[1]), np.full(n, model.root_angle)
        dx, dy, dth, ddx, ddy, ddth = (np.zeros(n) for _ in range(6))
    for k, at in chain:
        c, s = np.cos(th), np.sin(th)
        x, y = x + at * c, y + at * s
        ddx, ddy = ddx + at * (-s * ddth - c * dth**2), ddy + at * (c * ddth - s * dth**2)
        dx, dy = dx - at * s * dth, dy + at * c * dth
        th, dth, ddth = th + q[:, k], dth + qd[:, k], ddth + qdd[:, k]
    return np.column_stack([x, y, th]), np.column_stack([dx, dy, dth]), np.column_stack([ddx, ddy, ddth])


def _from_csv(path, joints, T):
    """A movement from a CSV (a record, a trajectory.csv): q_<joint> against t, piecewise linear,
    its times scaled onto [0, T]; q' and q'' by finite differences of the samples."""
    t, data = read_record(path, "t", [f"q_{j}" for j in joints], who="[guess] from", fixes={
        "file": "give a saved solution directory or a CSV of the movement",
        "column": f"the guess needs t (s) and q_<joint> (rad) for every joint ({', '.join(joints)})"})
    q = np.column_stack([data[f"q_{j}"] for j in joints])
    s = (t - t[0]) * (T / (t[-1] - t[0]))
    qd = np.gradient(q, s, axis=0)
    qdd = np.gradient(qd, s, axis=0)

    def f(x):
        x = np.atleast_1d(np.asarray(x, float))
        return tuple(np.stack([np.interp(x, s, a[:, j]) for j in range(a.shape[1])], -1) for a in (q, qd, qdd))

    return f
