"""Initial guesses: what a parameterization starts its variables from.

The problem's ``[guess]`` table (all keys optional)::

    initial = { deg = [87, 0, ...] }   # posture at t = 0 (radians as a plain list)
    final = [...]                      # posture at t = T
    postures = [ { t = 0.5, q = { deg = [...] } } ]   # more postures, piecewise-linear in time
    from = "results/free-a1"           # a saved solution directory (relative to the problem file)
    from = "record.csv"                # or a CSV of a movement: column t (s), q_<joint> for every joint

or a Solution object passed to ``solve(..., guess=solution)`` (continuation). With no guess, every
joint stays at zero.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ocframe.core.errors import OcframeError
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
    if not isinstance(g, dict):  # a Solution
        return _from_solution(g, T)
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
        return _from_solution(Solution.load(path), T)
    knots_t, knots_q = [], []
    if "initial" in g:
        knots_t.append(0.0)
        knots_q.append(angles(g["initial"], n, "initial", angular))
    for k, p in enumerate(g.get("postures", [])):
        knots_t.append(float(p["t"]))
        knots_q.append(angles(p["q"], n, f"postures[{k}].q", angular))
    if "final" in g:
        knots_t.append(T)
        knots_q.append(angles(g["final"], n, "final", angular))
    if not knots_t:
        knots_q = [np.zeros(n)]
        knots_t = [0.0]
    order = np.argsort(knots_t)
    kt, kq = np.asarray(knots_t)[order], np.asarray(knots_q)[order]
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


def _from_solution(sol, T):
    scale = float(sol.duration) / T

    def f(t):
        tr = sol.trajectory(np.clip(np.atleast_1d(t) * scale, 0, sol.duration))
        return np.asarray(tr["q"]), np.asarray(tr["qd"]) * scale, np.asarray(tr["qdd"]) * scale**2

    return f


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
