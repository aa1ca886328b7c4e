"""What every figure of a saved solution shares: the solution loaded with its model, the colours,
short number formats, and a bare Agg figure and its saving.

Every figure is a bare :class:`matplotlib.figure.Figure` on an Agg canvas, never registered with
pyplot, so nothing accumulates across the many calls of a sweep.
"""
from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import matplotlib

if "matplotlib.pyplot" not in sys.modules:  # never switch the backend under an interactive session
    matplotlib.use("Agg")

import numpy as np  # noqa: E402
from matplotlib.backends.backend_agg import FigureCanvasAgg  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

from ocframe.core.errors import OcframeError  # noqa: E402
from ocframe.solver.reading import Solution  # noqa: E402

#: Colours of the three groups of links: trunk and arms, lower leg (``_l``), upper leg (``_u``).
GROUP_COLORS = {"body": "#222222", "lower": "#c0392b", "upper": "#1f5fa8"}
GROUP_LABELS = {"body": "trunk, arms", "lower": "lower leg (_l)", "upper": "upper leg (_u)"}
COMPARE_COLORS = ["#1f5fa8", "#c0392b", "#2e8b57", "#8e44ad", "#d35400", "#555555"]
DPI = 110


class Loaded:
    """A saved solution with what the figures need: trajectory, bounds, model (or None)."""

    def __init__(self, directory, model=None, torque_limits=None):
        self.directory = Path(directory)
        self.sol = Solution.load(self.directory)
        raw = json.loads((self.directory / "solution.json").read_text())
        self.traj = self.sol.trajectory()
        self.t = np.asarray(self.traj["t"], float)
        self.torque_limits = torque_limits if torque_limits is not None else (raw.get("torque_limits") or {})
        self.model = model if model is not None else load_model_quietly(raw.get("model_path"))
        self.parameters = self.sol.parameters or {}
        self.held = held_points(self.sol, self.model, self.traj)
        # The floor: the ground line of the contacts that hold points on it (y = 0 without any).
        grounds = [f["ground"] for f in self.sol.extra.get("contact_forces", []) or [] if "ground" in f]
        self.floor = float(min(grounds)) if grounds else 0.0

    @property
    def alpha(self):
        return self.parameters.get("alpha")

    def title(self, what: str) -> str:
        s, p = self.sol, self.parameters
        bits = [s.problem]
        if "alpha" in p:
            bits.append(f"α = {short(p['alpha'])}")
        # The mesh the solution is on: the mesh rounds may have split the file's N elements.
        given, n = p.get("N"), (s.parameterization or {}).get("N", p.get("N"))
        if n is not None:
            bits.append(f"N = {n}" + (f" (from {given})" if given is not None and given != n else ""))
        costs = [f"{k} = {short(s.costs[k])}" for k in ("J_s", "J_e") if finite(s.costs.get(k))]
        if not costs and finite(s.costs.get("J")):
            costs = [f"J = {short(s.costs['J'])}"]
        line = f"{what}: " + ", ".join(bits) + ("   (" + ", ".join(costs) + ")" if costs else "")
        if not s.success:
            line += f"\nNOT CONVERGED: {s.status_msg}"
        return line


def load_model_quietly(path):
    if not path:
        return None
    try:
        from ocframe.model.model import load_model

        return load_model(path)
    except Exception:  # a moved or broken model file costs the stick figure, never the plots
        return None


def finite(x):
    return isinstance(x, (int, float)) and math.isfinite(x)


def short(x):
    return f"{x:.4g}" if isinstance(x, (int, float)) else str(x)


def new_figure(w, h):
    fig = Figure(figsize=(w, h), dpi=DPI)
    FigureCanvasAgg(fig)
    return fig


def save(fig, path):
    fig.savefig(path, dpi=DPI)
    fig.clear()  # drop the artists now; the Figure itself is garbage once we return
    return Path(path)



def held_points(sol, model, traj):
    """Positions of the points a contact holds in both directions (the bar, a pivot) where it
    starts holding them: at t = 0, or at the start of the phase that holds them."""
    if model is None:
        return []
    phase = np.asarray(traj.get("phase", np.zeros(len(traj["t"]))))
    out = []
    try:
        for k, part in enumerate(sol.phases or [sol]):
            rows = np.nonzero(np.rint(phase) == k)[0][:1]
            q0 = np.asarray(traj["q"])[rows]
            out += [np.asarray(model.point(f["point"], q0))[0] for f in part.extra.get("contact_forces", []) or []
                    if len(rows) and f.get("columns", [None])[0] is not None]
    except OcframeError:  # a model file edited since the solve: no marks, the plots still come
        return []
    return out


def grid_shape(n):
    cols = 3 if n > 4 else max(n, 1)
    return math.ceil(n / cols), cols



def pad_ylim(ax, y, lim=None):
    vals = [np.nanmin(y), np.nanmax(y)]
    if lim is not None:
        vals += [b for b in lim if b is not None and math.isfinite(b)]
    lo, hi = min(vals), max(vals)
    pad = 0.08 * max(hi - lo, 1e-9)
    ax.set_ylim(lo - pad, hi + pad)

