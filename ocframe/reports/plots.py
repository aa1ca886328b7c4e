"""Figures of a saved solution, in the manner of the paper (Figs 5-9).

``plot_solution(directory)`` writes into the solution's directory:

- ``stick.png``: the gymnast at regular instants, overlapping in one axes (time by shade, a colorbar),
  with a strip of small multiples below; lower leg (``*_l``), upper leg (``*_u``) and trunk/arms in
  three colours, the ground hatched at y = 0. Needs ``model_path`` in solution.json.
- ``torques.png``: the joint torques against time, one panel per joint, with their bounds (dashed)
  and the spline knots (dotted). Bounds come from ``torque_limits`` in solution.json, when present.
- ``contact.png``: the hand's contact forces N_O1, N_A0, T_x with the friction cone
  ``+-f (N_O1 + N_A0)``, when the trajectory has those columns (a fixed root's unilateral contact).
- ``forces.png``: the contact forces F_x, F_y of every point the ``contact`` plugin holds, when
  solution.json lists them (``contact_forces``).

A skill that goes below y = 0 (a swing under the bar) is drawn without the floor; points held
``fixed`` by a contact (the bar) are marked.
- ``stick.gif``: the stick figure animated (``gif=True``, needs the model).

``plot_optima(point_dir)`` (``optima.png``, also drawn by ``plot_solution`` on a sweep point with
several starts, and for every such point of a sweep directory): J of every start, coloured by the
distinct local optimum it reached, above the stick figures of the best few optima side by side.

``plot_comparison(dirs, out_png)`` overlays the torques (or sets the stick diagrams side by side) of
several solutions, labelled by alpha.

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
from matplotlib.cm import ScalarMappable  # noqa: E402
from matplotlib.collections import LineCollection  # noqa: E402
from matplotlib.colors import LinearSegmentedColormap, Normalize, to_rgb  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402
from matplotlib.patches import Rectangle  # noqa: E402

from ocframe.core.errors import OcframeError  # noqa: E402
from ocframe.solver.reading import Solution  # noqa: E402

__all__ = ["plot_solution", "plot_comparison", "plot_optima", "stick_segments"]

#: Colours of the three groups of links: trunk and arms, lower leg (``_l``), upper leg (``_u``).
GROUP_COLORS = {"body": "#222222", "lower": "#c0392b", "upper": "#1f5fa8"}
GROUP_LABELS = {"body": "trunk, arms", "lower": "lower leg (_l)", "upper": "upper leg (_u)"}
COMPARE_COLORS = ["#1f5fa8", "#c0392b", "#2e8b57", "#8e44ad", "#d35400", "#555555"]
DPI = 110


# ----------------------------------------------------------------------------------- loading
class _Loaded:
    """A saved solution with what the figures need: trajectory, bounds, model (or None)."""

    def __init__(self, directory, model=None, torque_limits=None):
        self.directory = Path(directory)
        self.sol = Solution.load(self.directory)
        raw = json.loads((self.directory / "solution.json").read_text())
        self.traj = self.sol.trajectory()
        self.t = np.asarray(self.traj["t"], float)
        self.torque_limits = torque_limits if torque_limits is not None else (raw.get("torque_limits") or {})
        self.model = model if model is not None else _load_model(raw.get("model_path"))
        self.parameters = self.sol.parameters or {}
        self.held = _held_points(self.sol, self.model, self.traj)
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
            bits.append(f"α = {_g(p['alpha'])}")
        n = p.get("N", (s.parameterization or {}).get("N"))
        if n is not None:
            bits.append(f"N = {n}")
        costs = [f"{k} = {_g(s.costs[k])}" for k in ("J_s", "J_e") if _finite(s.costs.get(k))]
        if not costs and _finite(s.costs.get("J")):
            costs = [f"J = {_g(s.costs['J'])}"]
        line = f"{what}: " + ", ".join(bits) + ("   (" + ", ".join(costs) + ")" if costs else "")
        if not s.success:
            line += f"\nNOT CONVERGED: {s.status_msg}"
        return line


def _load_model(path):
    if not path:
        return None
    try:
        from ocframe.model.model import load_model

        return load_model(path)
    except Exception:  # a moved or broken model file costs the stick figure, never the plots
        return None


def _finite(x):
    return isinstance(x, (int, float)) and math.isfinite(x)


def _g(x):
    return f"{x:.4g}" if isinstance(x, (int, float)) else str(x)


def _new_figure(w, h):
    fig = Figure(figsize=(w, h), dpi=DPI)
    FigureCanvasAgg(fig)
    return fig


def _save(fig, path):
    fig.savefig(path, dpi=DPI)
    fig.clear()  # drop the artists now; the Figure itself is garbage once we return
    return Path(path)


# ------------------------------------------------------------------------------------ sticks
def _group(link_name: str) -> str:
    if link_name.endswith("_l"):
        return "lower"
    if link_name.endswith("_u"):
        return "upper"
    return "body"


def stick_segments(model, q) -> dict:
    """{link: (proximal (T, 2), distal (T, 2))} for the configurations q (T, n)."""
    q = np.atleast_2d(np.asarray(q, float))
    return {l.name: (model.point(f"proximal:{l.name}", q), model.point(f"distal:{l.name}", q))
            for l in model.links}


def _shade(color, s):
    """``color`` blended with white: s = 0 pale, s = 1 full."""
    c = np.asarray(to_rgb(color))
    w = 0.22 + 0.78 * s
    return tuple(w * c + (1 - w) * np.ones(3))


def _draw_ground(ax, xlim, depth, floor=0.0):
    x0, x1 = xlim
    ax.add_patch(Rectangle((x0, floor - depth), x1 - x0, depth, facecolor="none", edgecolor="#888888",
                           hatch="////", linewidth=0, zorder=0))
    ax.plot([x0, x1], [floor, floor], color="#444444", lw=1.2, zorder=1)


def _draw_pose(ax, segs, k, root, s=1.0, lw=2.0, zorder=3, joints=True):
    """One posture (index k of segs); ``s`` the shade (time)."""
    for name, (p, d) in segs.items():
        color = _shade(GROUP_COLORS[_group(name)], s)
        width = lw * (1.8 if name == root else 1.0)
        ax.plot([p[k, 0], d[k, 0]], [p[k, 1], d[k, 1]], color=color, lw=width,
                solid_capstyle="round", zorder=zorder + (0.5 if _group(name) == "body" else 0))
        if joints:
            ax.plot(p[k, 0], p[k, 1], "o", ms=lw * 1.1, color=color, zorder=zorder + 1)


PAD = 0.08  # m of margin around the drawing


def _extent(segs, pad=PAD, floor=0.0):
    """(lo, hi) of the drawing; the floor y = ``floor`` is in view unless the body goes below it."""
    pts = np.concatenate([np.concatenate([p, d]) for p, d in segs.values()])
    lo, hi = pts.min(0), pts.max(0)
    if lo[1] >= floor - 1e-3:
        lo = np.array([lo[0], floor])
    return lo - pad, hi + pad


def _floor(lo, hi, floor=0.0):
    """(bottom of the axes, depth of the floor hatching or None when there is no floor in view)."""
    depth = 0.05 * (hi[1] - lo[1])
    if lo[1] < floor - PAD - 1e-3:  # the body goes below the floor (_extent did not clip it): none
        return lo[1], None
    return floor - depth, depth


def _ground(ax, lo, hi, floor=0.0):
    bottom, depth = _floor(lo, hi, floor)
    if depth is not None:
        _draw_ground(ax, (lo[0], hi[0]), depth, floor)
    return bottom


def _held_points(sol, model, traj):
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


def _draw_held(ax, L):
    for p in L.held:
        ax.plot(p[0], p[1], "o", ms=7, mfc="white", mec="#444444", mew=1.8, zorder=40)


def _scene(ax, L, lo, hi, bottom):
    """The floor and the held points, in the drawing's extent at equal scale."""
    _ground(ax, lo, hi, L.floor)
    _draw_held(ax, L)
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(bottom, hi[1])
    ax.set_aspect("equal")


def _instants(t, n):
    ts = np.linspace(t[0], t[-1], n)
    return ts, np.array([int(np.argmin(np.abs(t - x))) for x in ts])


def _group_legend(ax, extra=(), model=None):
    present = {_group(l.name) for l in model.links} if model is not None else set(GROUP_COLORS)
    handles = [Line2D([], [], color=GROUP_COLORS[g], lw=2.5,
                      label="body" if present == {"body"} else GROUP_LABELS[g]) for g in GROUP_COLORS if g in present]
    ax.legend(handles=handles + list(extra), loc="upper left", fontsize=8, framealpha=0.9)


def plot_stick(L: _Loaded, path, n_instants=11, n_strip=6):
    """The overlapping stick diagram (left or top) and a grid of small multiples (right or below)."""
    model = L.model
    segs = stick_segments(model, L.traj["q"])
    root = model.root_link
    com = model.point("com", L.traj["q"])
    lo, hi = _extent(segs, floor=L.floor)
    bottom, _ = _floor(lo, hi, L.floor)
    T0, T1 = L.t[0], L.t[-1]
    span = hi - lo
    r = span[0] / (hi[1] - bottom)  # width / height of the data

    if r < 1.2:  # tall: the big diagram on the left, small multiples in 2 rows on the right
        srows, scols = 2, math.ceil(n_strip / 2)
        H = 7.2
        big_w = (H - 1.3) * r
        small_w = ((H - 1.3) / 2 - 0.35) * r
        W = big_w + 1.05 + scols * (small_w + 0.15) + 0.9
        fig = _new_figure(W, H)
        gs = fig.add_gridspec(srows, 2 + scols, width_ratios=[big_w, 0.75] + [small_w] * scols,
                              left=0.7 / W, right=1 - 0.15 / W, top=1 - 0.85 / H, bottom=0.6 / H,
                              wspace=0.12, hspace=0.25)
        ax = fig.add_subplot(gs[:, 0])
        cax = ax.inset_axes([1.04, 0.15, 0.05, 0.7])
        cells = [gs[i // scols, 2 + i % scols] for i in range(n_strip)]
    else:  # wide: the big diagram on top, the strip below
        W = 10.0
        big_h = min(max((W - 1.8) / r, 2.5), 6.5)
        small_h = min((W - 1.0) / n_strip / r, 2.2)
        H = big_h + small_h + 1.9
        fig = _new_figure(W, H)
        gs = fig.add_gridspec(2, n_strip, height_ratios=[big_h, small_h], left=0.8 / W,
                              right=1 - 0.9 / W, top=1 - 0.85 / H, bottom=0.15 / H, hspace=0.35, wspace=0.08)
        ax = fig.add_subplot(gs[0, :])
        cax = ax.inset_axes([1.02, 0.1, 0.025, 0.8])
        cells = [gs[1, j] for j in range(n_strip)]

    ts, idx = _instants(L.t, n_instants)
    for j, k in enumerate(idx):
        s = (L.t[k] - T0) / max(T1 - T0, 1e-12)
        _draw_pose(ax, segs, k, root, s=s, lw=1.8, zorder=3 + j, joints=False)
    top = 3 + n_instants + 2
    ax.plot(com[:, 0], com[:, 1], ls=":", color="#2e8b57", lw=1.4, zorder=top)
    ax.plot(com[idx, 0], com[idx, 1], "o", ms=3, color="#2e8b57", zorder=top)
    _scene(ax, L, lo, hi, bottom)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.grid(True, lw=0.3, alpha=0.5)
    extra = [Line2D([], [], ls=":", color="#2e8b57", lw=1.4, marker="o", ms=3, label="centre of mass")]
    _group_legend(ax, extra, model)
    cmap = LinearSegmentedColormap.from_list("time", [_shade("#222222", 0.0), _shade("#222222", 1.0)])
    cb = fig.colorbar(ScalarMappable(norm=Normalize(T0, T1), cmap=cmap), cax=cax)
    cb.set_label(f"t (s): {n_instants} instants, pale → dark", fontsize=8)
    cb.ax.tick_params(labelsize=8)

    ts, idx = _instants(L.t, n_strip)
    for cell, k in zip(cells, idx):
        a = fig.add_subplot(cell)
        _ground(a, lo, hi, L.floor)
        _draw_held(a, L)
        _draw_pose(a, segs, k, root, s=1.0, lw=1.3)
        a.plot(com[k, 0], com[k, 1], "o", ms=3, color="#2e8b57", zorder=10)
        a.set_xlim(lo[0], hi[0])
        a.set_ylim(bottom, hi[1])
        a.set_aspect("equal")
        a.set_xticks([])
        a.set_yticks([])
        a.set_title(f"t = {L.t[k]:.2f} s", fontsize=8)
    fig.suptitle(L.title("Stick diagram"), fontsize=10)
    return _save(fig, path)


def plot_gif(L: _Loaded, path, frames=25, height=3.6, dpi=60):
    """The stick figure animated: ``frames`` instants, with a faint trace of the centre of mass."""
    from PIL import Image

    model = L.model
    segs = stick_segments(model, L.traj["q"])
    com = model.point("com", L.traj["q"])
    lo, hi = _extent(segs, floor=L.floor)
    bottom, _ = _floor(lo, hi, L.floor)
    _, idx = _instants(L.t, frames)
    r = (hi[0] - lo[0]) / (hi[1] - bottom)
    size = (max(2.6, 0.86 * height * r / 0.96 + 0.1), height)
    images = []
    # One figure for every frame: the ground and the held points drawn once, each frame's trace and
    # posture removed after it is rendered (a new figure per frame took twice as long).
    fig = Figure(figsize=size, dpi=dpi)
    canvas = FigureCanvasAgg(fig)
    ax = fig.add_axes([0.02, 0.02, 0.96, 0.86])
    _scene(ax, L, lo, hi, bottom)
    ax.axis("off")
    alpha = L.alpha
    head = f"{L.sol.problem}" + (f", α = {_g(alpha)}" if alpha is not None else "")
    static = len(ax.lines)
    for k in idx:
        ax.plot(com[: k + 1, 0], com[: k + 1, 1], ":", color="#2e8b57", lw=1.2)
        _draw_pose(ax, segs, k, model.root_link, lw=2.2)
        fig.suptitle(f"{head}   t = {L.t[k]:.2f} s", fontsize=9, y=0.97)
        canvas.draw()
        buf = np.asarray(canvas.buffer_rgba())
        images.append(Image.fromarray(buf[..., :3].copy()).convert("P", palette=Image.ADAPTIVE, colors=64))
        for line in ax.lines[static:]:
            line.remove()
    fig.clear()
    duration_ms = int(1000 * max(L.t[-1] - L.t[0], 1e-3) / max(frames - 1, 1) * 2)  # half speed
    images[0].save(path, save_all=True, append_images=images[1:], duration=max(duration_ms, 40),
                   loop=0, disposal=2)
    return Path(path)


# ----------------------------------------------------------------------------------- torques
def _knot_lines(ax, knots, sol=None):
    """The knots (dotted) and, for a multi-phase solution, each phase's start (dash-dot, named)."""
    # One collection, not a line per knot: 21 knots on 9 panels were 189 artists to lay out and draw.
    # (autolim off: spanning the axes' height, they must not widen its data limits).
    ax.add_collection(LineCollection([[(x, 0.0), (x, 1.0)] for x in knots], transform=ax.get_xaxis_transform(),
                                     colors="#999999", linestyles=":", lw=0.8, zorder=0), autolim=False)
    for k, ph in enumerate(getattr(sol, "phases", None) or []):
        info = ph.extra["phase"]
        if k:
            ax.axvline(info["start"], color="#555555", ls="-.", lw=1.1, zorder=1)
        ax.text(info["start"] + 0.01 * (sol.duration or 1.0), 0.98, info["name"], transform=ax.get_xaxis_transform(),
                fontsize=7, color="#555555", va="top")


def _grid_shape(n):
    cols = 3 if n > 4 else max(n, 1)
    return math.ceil(n / cols), cols


def plot_torques(L: _Loaded, path):
    names = list(L.sol.actuated_names)
    tau = np.asarray(L.traj["tau"])
    rows, cols = _grid_shape(len(names))
    fig = _new_figure(3.4 * cols, 2.3 * rows + 0.9)
    axes = fig.subplots(rows, cols, sharex=True, squeeze=False)
    for j, name in enumerate(names):
        ax = axes.flat[j]
        _knot_lines(ax, L.sol.knots, L.sol)
        ax.axhline(0, color="#bbbbbb", lw=0.6, zorder=0)
        ax.plot(L.t, tau[:, j], color="#1f5fa8", lw=1.6)
        lim = L.torque_limits.get(name)
        if lim is not None:
            for b in lim:
                if b is not None and math.isfinite(b):
                    ax.axhline(b, color="#c0392b", ls="--", lw=1.0)
        _pad_ylim(ax, tau[:, j], lim)
        ax.set_title(name, fontsize=10)
        ax.grid(True, lw=0.3, alpha=0.5)
        if j % cols == 0:
            ax.set_ylabel("torque (N m)")
        if j // cols == rows - 1 or j + cols >= len(names):
            ax.set_xlabel("t (s)")
            ax.xaxis.set_tick_params(labelbottom=True)
    for ax in list(axes.flat)[len(names):]:
        ax.set_visible(False)
    handles = [Line2D([], [], color="#1f5fa8", lw=1.6, label="torque"),
               Line2D([], [], color="#c0392b", ls="--", lw=1.0, label="torque bounds"),
               Line2D([], [], color="#999999", ls=":", lw=0.8, label="knots")]
    if not L.torque_limits:
        handles[1] = Line2D([], [], color="none", label="(no bounds saved)")
    fig.legend(handles=handles, loc="lower center", ncol=3, fontsize=9, frameon=False)
    fig.suptitle(L.title("Joint torques"), fontsize=11)
    fig.tight_layout(rect=(0, 0.04, 1, 0.95 if L.sol.success else 0.92))
    return _save(fig, path)


def _pad_ylim(ax, y, lim=None):
    vals = [np.nanmin(y), np.nanmax(y)]
    if lim is not None:
        vals += [b for b in lim if b is not None and math.isfinite(b)]
    lo, hi = min(vals), max(vals)
    pad = 0.08 * max(hi - lo, 1e-9)
    ax.set_ylim(lo - pad, hi + pad)


# ----------------------------------------------------------------------------------- contact
CONTACT_COLUMNS = ("N_O1", "N_A0", "T_x")


def has_contact(traj) -> bool:
    return all(k in traj for k in CONTACT_COLUMNS)


def plot_contact(L: _Loaded, path):
    tr, t = L.traj, L.t
    f = float(L.parameters.get("friction", 0.6))
    n1, n0, tx = (np.asarray(tr[k]) for k in CONTACT_COLUMNS)
    cone = f * (n1 + n0)
    fig = _new_figure(10.0, 4.8)
    ax = fig.add_subplot(1, 1, 1)
    _knot_lines(ax, L.sol.knots, L.sol)
    ax.axhline(0, color="#444444", lw=0.9)
    ax.fill_between(t, -cone, cone, color="#999999", alpha=0.15, lw=0, label=f"friction cone, f = {_g(f)}")
    ax.plot(t, cone, color="#777777", ls="--", lw=1.0, label=r"$\pm f\,(N_{O1}+N_{A0})$")
    ax.plot(t, -cone, color="#777777", ls="--", lw=1.0)
    ax.plot(t, n1, color="#1f5fa8", lw=1.8, label=r"$N_{O1}$ (wrist)")
    ax.plot(t, n0, color="#c0392b", lw=1.8, label=r"$N_{A0}$ (finger tip)")
    ax.plot(t, tx, color="#2e8b57", lw=1.8, label=r"$T_x$ (friction)")
    ax.plot([], [], color="#999999", ls=":", lw=0.8, label="knots")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("force (N)")
    ax.set_xlim(t[0], t[-1])
    ax.grid(True, lw=0.3, alpha=0.5)
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
    ax.set_title(L.title("Hand contact forces"), fontsize=10)
    fig.tight_layout()
    return _save(fig, path)


def plot_forces(L: _Loaded, path):
    """The contact forces of every held point (columns F_x_<point>, F_y_<point>)."""
    forces = L.sol.extra.get("contact_forces", []) or []
    fig = _new_figure(10.0, 4.8)
    ax = fig.add_subplot(1, 1, 1)
    _knot_lines(ax, L.sol.knots, L.sol)
    ax.axhline(0, color="#444444", lw=0.9)
    k = 0
    for f in forces:
        for axis, col in zip("xy", f["columns"]):
            if col is None or col not in L.traj:
                continue
            ax.plot(L.t, np.asarray(L.traj[col]), color=COMPARE_COLORS[k % len(COMPARE_COLORS)],
                    lw=1.8, ls="-" if axis == "y" else "--", label=f"$F_{axis}$ at {f['point']}")
            k += 1
    ax.plot([], [], color="#999999", ls=":", lw=0.8, label="element ends")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("force on the body (N)")
    ax.set_xlim(L.t[0], L.t[-1])
    ax.grid(True, lw=0.3, alpha=0.5)
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
    ax.set_title(L.title("Contact forces"), fontsize=10)
    fig.tight_layout()
    return _save(fig, path)


# ------------------------------------------------------------------------------------ public
#: The figures of one solution, by the name ``plot_solution(figures=...)`` takes.
FIGURES = ("optima", "stick", "torques", "contact", "forces", "gif")


def plot_solution(directory, gif=True, *, model=None, torque_limits=None, figures=FIGURES) -> list[Path]:
    """Write the figures of the saved solution in ``directory`` there; return their paths.

    ``model`` (a loaded Model) and ``torque_limits`` ({joint: (lo, hi)}) override what
    solution.json says (its ``model_path`` and ``torque_limits`` keys); without a model there is
    no stick diagram and no GIF, without limits no bound lines. ``figures``: which of FIGURES to
    draw (each only where it applies: the map of optima after several starts, contact and forces
    where there are some).
    """
    directory = Path(directory)
    if not (directory / "solution.json").exists() and (directory / "table.csv").exists():
        return plot_sweep_optima(directory)  # a sweep's DIR: the map of optima of each point
    unknown = set(figures) - set(FIGURES)
    if unknown:
        raise ValueError(f"plot_solution: unknown figures {sorted(unknown)}; the figures are {', '.join(FIGURES)}")
    L = _Loaded(directory, model=model, torque_limits=torque_limits)
    out = []
    if "optima" in figures and len(L.sol.extra.get("sweep", {}).get("starts", [])) > 1:
        out.append(plot_optima(directory))
    if "stick" in figures and L.model is not None:
        out.append(plot_stick(L, directory / "stick.png"))
    if "torques" in figures:
        out.append(plot_torques(L, directory / "torques.png"))
    if "contact" in figures and has_contact(L.traj):
        out.append(plot_contact(L, directory / "contact.png"))
    if "forces" in figures and L.sol.extra.get("contact_forces"):
        out.append(plot_forces(L, directory / "forces.png"))
    if "gif" in figures and gif and L.model is not None:
        out.append(plot_gif(L, directory / "stick.gif"))
    return out


def _label(L: _Loaded, all_loaded) -> str:
    alphas = [x.alpha for x in all_loaded]
    if L.alpha is not None and len(set(map(str, alphas))) == len(alphas):
        return f"α = {_g(L.alpha)}"
    return L.directory.name


def plot_comparison(dirs, out_png, kind="torques", *, model=None, torque_limits=None) -> Path:
    """Several solutions in one figure, labelled by alpha (by directory name if the alphas clash).

    kind="torques": the torques overlaid, one panel per joint, bounds dashed.
    kind="stick": the stick diagrams side by side, one panel per solution (needs a model).
    """
    Ls = [_Loaded(d, model=model, torque_limits=torque_limits) for d in dirs]
    if not Ls:
        raise ValueError("plot_comparison: no solutions given")
    problem = ", ".join(dict.fromkeys(L.sol.problem for L in Ls))
    if kind == "torques":
        names = list(Ls[0].sol.actuated_names)
        rows, cols = _grid_shape(len(names))
        fig = _new_figure(3.4 * cols, 2.3 * rows + 0.9)
        axes = fig.subplots(rows, cols, sharex=True, squeeze=False)
        limits = next((L.torque_limits for L in Ls if L.torque_limits), {})
        for j, name in enumerate(names):
            ax = axes.flat[j]
            ys = []
            ax.axhline(0, color="#bbbbbb", lw=0.6, zorder=0)
            for i, L in enumerate(Ls):
                if name not in L.sol.actuated_names:
                    continue
                y = np.asarray(L.traj["tau"])[:, L.sol.actuated_names.index(name)]
                ys.append(y)
                ax.plot(L.t, y, color=COMPARE_COLORS[i % len(COMPARE_COLORS)], lw=1.5,
                        ls=["-", "--", "-.", ":"][(i // len(COMPARE_COLORS)) % 4])
            lim = limits.get(name)
            if lim is not None:
                for b in lim:
                    ax.axhline(b, color="#777777", ls="--", lw=0.9)
            _pad_ylim(ax, np.concatenate(ys), lim)
            ax.set_title(name, fontsize=10)
            ax.grid(True, lw=0.3, alpha=0.5)
            if j % cols == 0:
                ax.set_ylabel("torque (N m)")
            if j + cols >= len(names):
                ax.set_xlabel("t (s)")
                ax.xaxis.set_tick_params(labelbottom=True)
        for ax in list(axes.flat)[len(names):]:
            ax.set_visible(False)
        handles = []
        for i, L in enumerate(Ls):
            cost = ", ".join(f"{k} = {_g(L.sol.costs[k])}" for k in ("J_s", "J_e") if _finite(L.sol.costs.get(k)))
            handles.append(Line2D([], [], color=COMPARE_COLORS[i % len(COMPARE_COLORS)], lw=1.5,
                                  ls=["-", "--", "-.", ":"][(i // len(COMPARE_COLORS)) % 4],
                                  label=_label(L, Ls) + (f" ({cost})" if cost else "")))
        if limits:
            handles.append(Line2D([], [], color="#777777", ls="--", lw=0.9, label="bounds"))
        fig.legend(handles=handles, loc="lower center", ncol=min(len(handles), 3), fontsize=9, frameon=False)
        fig.suptitle(f"Joint torques compared: {problem}", fontsize=11)
        fig.tight_layout(rect=(0, 0.03 + 0.03 * math.ceil(len(handles) / 3), 1, 0.96))
        return _save(fig, out_png)
    if kind == "stick":
        Ls = [L for L in Ls if L.model is not None]
        if not Ls:
            raise ValueError("plot_comparison(kind='stick'): no model for these solutions "
                             "(no model_path in solution.json; pass model=)")
        segss = [stick_segments(L.model, L.traj["q"]) for L in Ls]
        ext = [_extent(s, floor=L.floor) for s, L in zip(segss, Ls)]
        lo = np.min([e[0] for e in ext], 0)
        hi = np.max([e[1] for e in ext], 0)
        n = len(Ls)
        w = 4.6 * n
        h = 4.6 * (hi[1] - lo[1]) / (hi[0] - lo[0]) + 1.2
        fig = _new_figure(w, min(max(h, 3.5), 8))
        axes = fig.subplots(1, n, squeeze=False)[0]
        for ax, L, segs in zip(axes, Ls, segss):
            _, idx = _instants(L.t, 11)
            for j, k in enumerate(idx):
                _draw_pose(ax, segs, k, L.model.root_link, s=j / 10, lw=1.5, zorder=3 + j, joints=False)
            com = L.model.point("com", L.traj["q"])
            ax.plot(com[:, 0], com[:, 1], ":", color="#2e8b57", lw=1.4, zorder=20)
            bottom = _ground(ax, lo, hi, L.floor)
            _draw_held(ax, L)
            ax.set_xlim(lo[0], hi[0])
            ax.set_ylim(bottom, hi[1])
            ax.set_aspect("equal")
            ax.set_xlabel("x (m)")
            ax.grid(True, lw=0.3, alpha=0.5)
            cost = ", ".join(f"{k} = {_g(L.sol.costs[k])}" for k in ("J_s", "J_e") if _finite(L.sol.costs.get(k)))
            ax.set_title(_label(L, Ls) + (f"\n{cost}" if cost else ""), fontsize=10)
        axes[0].set_ylabel("y (m)")
        _group_legend(axes[0], [Line2D([], [], ls=":", color="#2e8b57", lw=1.4, label="centre of mass")],
                      Ls[0].model)
        fig.suptitle(f"Stick diagrams compared (t = 0 pale → T dark): {problem}", fontsize=11)
        fig.tight_layout()
        return _save(fig, out_png)
    raise ValueError(f"plot_comparison: kind must be 'torques' or 'stick', given {kind!r}")


# ------------------------------------------------------------------------------------ sweep optima
def plot_sweep_optima(sweep_dir) -> list[Path]:
    """optima.png in every point of a sweep directory that has several starts."""
    out = []
    for point in sorted(Path(sweep_dir).iterdir()):
        sol = point / "solution.json"
        if sol.exists() and len(json.loads(sol.read_text()).get("sweep", {}).get("starts", [])) > 1:
            out.append(plot_optima(point))
    if not out:
        raise OcframeError(f"{sweep_dir}: no point with several starts to draw (a sweep directory's points "
                           "are its subdirectories with a solution.json)")
    return out


def plot_optima(point_dir, out_png=None, best=3) -> Path:
    """J across the starts of a sweep point, coloured by local optimum (ocframe.analysis.optima), and the
    stick figures (t = 0 pale to T dark) of the ``best`` lowest distinct optima side by side."""
    point_dir = Path(point_dir)
    info = json.loads((point_dir / "solution.json").read_text()).get("sweep", {})
    starts, optima = info.get("starts", []), info.get("optima") or []
    group_of = {k: i for i, g in enumerate(optima) for k in g["starts"]}
    drawn = [L for L in (_Loaded(point_dir / f"start-{g['best_start']}") for g in optima[:best]) if L.model is not None]
    n = max(1, len(drawn))
    fig = _new_figure(max(7.0, 3.6 * n), 7.2)
    grid = fig.add_gridspec(2, n, height_ratios=(1.0, 1.7))
    ax = fig.add_subplot(grid[0, :])
    for s in starts:
        k, J, i = s["start"], s.get("J"), group_of.get(s["start"])
        if i is not None:
            color = COMPARE_COLORS[i] if i < best else "#999999"
            ax.plot(k, J, "o", ms=7, color=color, zorder=3)
        elif _finite(J):
            ax.plot(k, J, "x", ms=7, color="#555555", zorder=3)  # no optimum: Ipopt's last iterate
        else:
            ax.axvline(k, color="#dddddd", lw=4, zorder=0)  # no J at all (error, time limit)
    handles = [Line2D([], [], ls="", marker="o", color=COMPARE_COLORS[i] if i < best else "#999999",
                      label=f"optimum {i + 1}: J = {_g(g['J'])}, {g['count']} start{'s' if g['count'] > 1 else ''}")
               for i, g in enumerate(optima) if i < best or i == best]
    if len(optima) > best:
        handles[-1].set_label(f"{len(optima) - best} other optima")
    if any(s["start"] not in group_of for s in starts):
        handles.append(Line2D([], [], ls="", marker="x", color="#555555", label="not converged (last iterate)"))
    ax.legend(handles=handles, fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
    ax.set_xlabel("start")
    ax.set_ylabel("J")
    ax.set_xticks([s["start"] for s in starts])
    ax.grid(True, lw=0.3, alpha=0.5)
    ax.set_title(f"{info.get('point', point_dir.name)}: {len(optima)} distinct local optima "
                 f"from {len(starts)} starts", fontsize=10)
    if drawn:
        segss = [stick_segments(L.model, L.traj["q"]) for L in drawn]
        ext = [_extent(sg) for sg in segss]
        lo, hi = np.min([e[0] for e in ext], 0), np.max([e[1] for e in ext], 0)
        for j, (L, segs) in enumerate(zip(drawn, segss)):
            a = fig.add_subplot(grid[1, j])
            _, idx = _instants(L.t, 11)
            for m, k in enumerate(idx):
                _draw_pose(a, segs, k, L.model.root_link, s=m / 10, lw=1.4, zorder=3 + m, joints=False)
            a.set_ylim(_ground(a, lo, hi), hi[1])
            a.set_xlim(lo[0], hi[0])
            a.set_aspect("equal")
            a.set_xlabel("x (m)")
            i = optima.index(next(g for g in optima if g["best_start"] == int(L.directory.name.split("-")[1])))
            a.set_title(f"optimum {i + 1}: J = {_g(optima[i]['J'])}\n(start {optima[i]['best_start']}, "
                        f"{optima[i]['count']} of {len(starts)})", fontsize=9, color=COMPARE_COLORS[i])
        fig.axes[1].set_ylabel("y (m)")
    fig.tight_layout()
    return _save(fig, out_png or point_dir / "optima.png")
