"""Figures across solutions: :func:`plot_comparison` (torques overlaid, or stick diagrams side by
side) and the map of local optima of a sweep point's starts (:func:`plot_optima`,
:func:`plot_sweep_optima`)."""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
from matplotlib.lines import Line2D

from ocframe.core.errors import OcframeError
from ocframe.reports.common import COMPARE_COLORS, Loaded, finite, grid_shape, new_figure, pad_ylim, save, short
from ocframe.reports.scene import draw_held, draw_pose, extent, ground, group_legend, instants, stick_segments


def _label(L: Loaded, all_loaded) -> str:
    alphas = [x.alpha for x in all_loaded]
    if L.alpha is not None and len(set(map(str, alphas))) == len(alphas):
        return f"α = {short(L.alpha)}"
    return L.directory.name


def plot_comparison(dirs, out_png, kind="torques", *, model=None, torque_limits=None) -> Path:
    """Several solutions in one figure, labelled by alpha (by directory name if the alphas clash).

    kind="torques": the torques overlaid, one panel per joint, bounds dashed.
    kind="stick": the stick diagrams side by side, one panel per solution (needs a model).
    """
    Ls = [Loaded(d, model=model, torque_limits=torque_limits) for d in dirs]
    if not Ls:
        raise ValueError("plot_comparison: no solutions given")
    problem = ", ".join(dict.fromkeys(L.sol.problem for L in Ls))
    if kind == "torques":
        return _compare_torques(Ls, problem, out_png)
    if kind == "stick":
        return _compare_sticks(Ls, problem, out_png)
    raise ValueError(f"plot_comparison: kind must be 'torques' or 'stick', given {kind!r}")


def _costs(L: Loaded) -> str:
    return ", ".join(f"{k} = {short(L.sol.costs[k])}" for k in ("J_s", "J_e") if finite(L.sol.costs.get(k)))


def _compare_torques(Ls: list[Loaded], problem: str, out_png) -> Path:
    """The torques of every solution overlaid, one panel per joint of the first."""
    names = list(Ls[0].sol.actuated_names)
    rows, cols = grid_shape(len(names))
    fig = new_figure(3.4 * cols, 2.3 * rows + 0.9)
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
        pad_ylim(ax, np.concatenate(ys), lim)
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
        cost = _costs(L)
        handles.append(Line2D([], [], color=COMPARE_COLORS[i % len(COMPARE_COLORS)], lw=1.5,
                              ls=["-", "--", "-.", ":"][(i // len(COMPARE_COLORS)) % 4],
                              label=_label(L, Ls) + (f" ({cost})" if cost else "")))
    if limits:
        handles.append(Line2D([], [], color="#777777", ls="--", lw=0.9, label="bounds"))
    fig.legend(handles=handles, loc="lower center", ncol=min(len(handles), 3), fontsize=9, frameon=False)
    fig.suptitle(f"Joint torques compared: {problem}", fontsize=11)
    fig.tight_layout(rect=(0, 0.03 + 0.03 * math.ceil(len(handles) / 3), 1, 0.96))
    return save(fig, out_png)


def _compare_sticks(Ls: list[Loaded], problem: str, out_png) -> Path:
    """The stick diagrams side by side, one panel per solution with a model, at one scale."""
    Ls = [L for L in Ls if L.model is not None]
    if not Ls:
        raise ValueError("plot_comparison(kind='stick'): no model for these solutions "
                         "(no model_path in solution.json; pass model=)")
    segss = [stick_segments(L.model, L.traj["q"]) for L in Ls]
    ext = [extent(s, floor=L.floor) for s, L in zip(segss, Ls)]
    lo = np.min([e[0] for e in ext], 0)
    hi = np.max([e[1] for e in ext], 0)
    n = len(Ls)
    w = 4.6 * n
    h = 4.6 * (hi[1] - lo[1]) / (hi[0] - lo[0]) + 1.2
    fig = new_figure(w, min(max(h, 3.5), 8))
    axes = fig.subplots(1, n, squeeze=False)[0]
    for ax, L, segs in zip(axes, Ls, segss):
        _, idx = instants(L.t, 11)
        for j, k in enumerate(idx):
            draw_pose(ax, segs, k, L.model.root_link, s=j / 10, lw=1.5, zorder=3 + j, joints=False)
        com = L.model.point("com", L.traj["q"])
        ax.plot(com[:, 0], com[:, 1], ":", color="#2e8b57", lw=1.4, zorder=20)
        bottom = ground(ax, lo, hi, L.floor)
        draw_held(ax, L)
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(bottom, hi[1])
        ax.set_aspect("equal")
        ax.set_xlabel("x (m)")
        ax.grid(True, lw=0.3, alpha=0.5)
        cost = _costs(L)
        ax.set_title(_label(L, Ls) + (f"\n{cost}" if cost else ""), fontsize=10)
    axes[0].set_ylabel("y (m)")
    group_legend(axes[0], [Line2D([], [], ls=":", color="#2e8b57", lw=1.4, label="centre of mass")],
                 Ls[0].model)
    fig.suptitle(f"Stick diagrams compared (t = 0 pale → T dark): {problem}", fontsize=11)
    fig.tight_layout()
    return save(fig, out_png)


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
    drawn = [L for L in (Loaded(point_dir / f"start-{g['best_start']}") for g in optima[:best]) if L.model is not None]
    n = max(1, len(drawn))
    fig = new_figure(max(7.0, 3.6 * n), 7.2)
    grid = fig.add_gridspec(2, n, height_ratios=(1.0, 1.7))
    ax = fig.add_subplot(grid[0, :])
    for s in starts:
        k, J, i = s["start"], s.get("J"), group_of.get(s["start"])
        if i is not None:
            color = COMPARE_COLORS[i] if i < best else "#999999"
            ax.plot(k, J, "o", ms=7, color=color, zorder=3)
        elif finite(J):
            ax.plot(k, J, "x", ms=7, color="#555555", zorder=3)  # no optimum: Ipopt's last iterate
        else:
            ax.axvline(k, color="#dddddd", lw=4, zorder=0)  # no J at all (error, time limit)
    handles = [Line2D([], [], ls="", marker="o", color=COMPARE_COLORS[i] if i < best else "#999999",
                      label=f"optimum {i + 1}: J = {short(g['J'])}, {g['count']} start{'s' if g['count'] > 1 else ''}")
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
        ext = [extent(sg) for sg in segss]
        lo, hi = np.min([e[0] for e in ext], 0), np.max([e[1] for e in ext], 0)
        for j, (L, segs) in enumerate(zip(drawn, segss)):
            a = fig.add_subplot(grid[1, j])
            _, idx = instants(L.t, 11)
            for m, k in enumerate(idx):
                draw_pose(a, segs, k, L.model.root_link, s=m / 10, lw=1.4, zorder=3 + m, joints=False)
            a.set_ylim(ground(a, lo, hi), hi[1])
            a.set_xlim(lo[0], hi[0])
            a.set_aspect("equal")
            a.set_xlabel("x (m)")
            i = optima.index(next(g for g in optima if g["best_start"] == int(L.directory.name.split("-")[1])))
            a.set_title(f"optimum {i + 1}: J = {short(optima[i]['J'])}\n(start {optima[i]['best_start']}, "
                        f"{optima[i]['count']} of {len(starts)})", fontsize=9, color=COMPARE_COLORS[i])
        fig.axes[1].set_ylabel("y (m)")
    fig.tight_layout()
    return save(fig, out_png or point_dir / "optima.png")
