"""The stick figure: segments of the links, the postures drawn in shades of time, the floor and
the points a contact holds; the stick diagram (``stick.png``) and its animation (``stick.gif``)."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.cm import ScalarMappable
from matplotlib.colors import LinearSegmentedColormap, Normalize, to_rgb
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Rectangle

from ocframe.reports.common import GROUP_COLORS, GROUP_LABELS, Loaded, new_figure, save, short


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


def draw_pose(ax, segs, k, root, s=1.0, lw=2.0, zorder=3, joints=True):
    """One posture (index k of segs); ``s`` the shade (time)."""
    for name, (p, d) in segs.items():
        color = _shade(GROUP_COLORS[_group(name)], s)
        width = lw * (1.8 if name == root else 1.0)
        ax.plot([p[k, 0], d[k, 0]], [p[k, 1], d[k, 1]], color=color, lw=width,
                solid_capstyle="round", zorder=zorder + (0.5 if _group(name) == "body" else 0))
        if joints:
            ax.plot(p[k, 0], p[k, 1], "o", ms=lw * 1.1, color=color, zorder=zorder + 1)


PAD = 0.08  # m of margin around the drawing


def extent(segs, pad=PAD, floor=0.0):
    """(lo, hi) of the drawing; the floor y = ``floor`` is in view unless the body goes below it."""
    pts = np.concatenate([np.concatenate([p, d]) for p, d in segs.values()])
    lo, hi = pts.min(0), pts.max(0)
    if lo[1] >= floor - 1e-3:
        lo = np.array([lo[0], floor])
    return lo - pad, hi + pad


def floor_extent(lo, hi, floor=0.0):
    """(bottom of the axes, depth of the floor hatching or None when there is no floor in view)."""
    depth = 0.05 * (hi[1] - lo[1])
    if lo[1] < floor - PAD - 1e-3:  # the body goes below the floor (extent did not clip it): none
        return lo[1], None
    return floor - depth, depth


def ground(ax, lo, hi, floor=0.0):
    bottom, depth = floor_extent(lo, hi, floor)
    if depth is not None:
        _draw_ground(ax, (lo[0], hi[0]), depth, floor)
    return bottom



def draw_held(ax, L):
    for p in L.held:
        ax.plot(p[0], p[1], "o", ms=7, mfc="white", mec="#444444", mew=1.8, zorder=40)


def scene(ax, L, lo, hi, bottom):
    """The floor and the held points, in the drawing's extent at equal scale."""
    ground(ax, lo, hi, L.floor)
    draw_held(ax, L)
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(bottom, hi[1])
    ax.set_aspect("equal")


def instants(t, n):
    ts = np.linspace(t[0], t[-1], n)
    return ts, np.array([int(np.argmin(np.abs(t - x))) for x in ts])


def group_legend(ax, extra=(), model=None):
    present = {_group(l.name) for l in model.links} if model is not None else set(GROUP_COLORS)
    handles = [Line2D([], [], color=GROUP_COLORS[g], lw=2.5,
                      label="body" if present == {"body"} else GROUP_LABELS[g]) for g in GROUP_COLORS if g in present]
    ax.legend(handles=handles + list(extra), loc="upper left", fontsize=8, framealpha=0.9)


def _stick_layout(r, n_strip):
    """The figure of the stick diagram for data of width / height ``r``: (figure, the big axes, its
    colorbar's axes, the cells of the ``n_strip`` small multiples)."""
    if r < 1.2:  # tall: the big diagram on the left, small multiples in 2 rows on the right
        srows, scols = 2, math.ceil(n_strip / 2)
        H = 7.2
        big_w = (H - 1.3) * r
        small_w = ((H - 1.3) / 2 - 0.35) * r
        W = big_w + 1.05 + scols * (small_w + 0.15) + 0.9
        fig = new_figure(W, H)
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
        fig = new_figure(W, H)
        gs = fig.add_gridspec(2, n_strip, height_ratios=[big_h, small_h], left=0.8 / W,
                              right=1 - 0.9 / W, top=1 - 0.85 / H, bottom=0.15 / H, hspace=0.35, wspace=0.08)
        ax = fig.add_subplot(gs[0, :])
        cax = ax.inset_axes([1.02, 0.1, 0.025, 0.8])
        cells = [gs[1, j] for j in range(n_strip)]
    return fig, ax, cax, cells


def plot_stick(L: Loaded, path, n_instants=11, n_strip=6):
    """The overlapping stick diagram (left or top) and a grid of small multiples (right or below)."""
    model = L.model
    segs = stick_segments(model, L.traj["q"])
    root = model.root_link
    com = model.point("com", L.traj["q"])
    lo, hi = extent(segs, floor=L.floor)
    bottom, _ = floor_extent(lo, hi, L.floor)
    T0, T1 = L.t[0], L.t[-1]
    span = hi - lo
    r = span[0] / (hi[1] - bottom)  # width / height of the data

    fig, ax, cax, cells = _stick_layout(r, n_strip)
    ts, idx = instants(L.t, n_instants)
    for j, k in enumerate(idx):
        s = (L.t[k] - T0) / max(T1 - T0, 1e-12)
        draw_pose(ax, segs, k, root, s=s, lw=1.8, zorder=3 + j, joints=False)
    top = 3 + n_instants + 2
    ax.plot(com[:, 0], com[:, 1], ls=":", color="#2e8b57", lw=1.4, zorder=top)
    ax.plot(com[idx, 0], com[idx, 1], "o", ms=3, color="#2e8b57", zorder=top)
    scene(ax, L, lo, hi, bottom)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.grid(True, lw=0.3, alpha=0.5)
    extra = [Line2D([], [], ls=":", color="#2e8b57", lw=1.4, marker="o", ms=3, label="centre of mass")]
    group_legend(ax, extra, model)
    cmap = LinearSegmentedColormap.from_list("time", [_shade("#222222", 0.0), _shade("#222222", 1.0)])
    cb = fig.colorbar(ScalarMappable(norm=Normalize(T0, T1), cmap=cmap), cax=cax)
    cb.set_label(f"t (s): {n_instants} instants, pale → dark", fontsize=8)
    cb.ax.tick_params(labelsize=8)

    ts, idx = instants(L.t, n_strip)
    for cell, k in zip(cells, idx):
        a = fig.add_subplot(cell)
        ground(a, lo, hi, L.floor)
        draw_held(a, L)
        draw_pose(a, segs, k, root, s=1.0, lw=1.3)
        a.plot(com[k, 0], com[k, 1], "o", ms=3, color="#2e8b57", zorder=10)
        a.set_xlim(lo[0], hi[0])
        a.set_ylim(bottom, hi[1])
        a.set_aspect("equal")
        a.set_xticks([])
        a.set_yticks([])
        a.set_title(f"t = {L.t[k]:.2f} s", fontsize=8)
    fig.suptitle(L.title("Stick diagram"), fontsize=10)
    return save(fig, path)


def plot_gif(L: Loaded, path, frames=25, height=3.6, dpi=60):
    """The stick figure animated: ``frames`` instants, with a faint trace of the centre of mass."""
    from PIL import Image

    model = L.model
    segs = stick_segments(model, L.traj["q"])
    com = model.point("com", L.traj["q"])
    lo, hi = extent(segs, floor=L.floor)
    bottom, _ = floor_extent(lo, hi, L.floor)
    _, idx = instants(L.t, frames)
    r = (hi[0] - lo[0]) / (hi[1] - bottom)
    size = (max(2.6, 0.86 * height * r / 0.96 + 0.1), height)
    images = []
    # One figure for every frame: the ground and the held points drawn once, each frame's trace and
    # posture removed after it is rendered, which is cheaper than a new figure per frame.
    fig = Figure(figsize=size, dpi=dpi)
    canvas = FigureCanvasAgg(fig)
    ax = fig.add_axes([0.02, 0.02, 0.96, 0.86])
    scene(ax, L, lo, hi, bottom)
    ax.axis("off")
    alpha = L.alpha
    head = f"{L.sol.problem}" + (f", α = {short(alpha)}" if alpha is not None else "")
    static = len(ax.lines)
    for k in idx:
        ax.plot(com[: k + 1, 0], com[: k + 1, 1], ":", color="#2e8b57", lw=1.2)
        draw_pose(ax, segs, k, model.root_link, lw=2.2)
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

