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

``plot_optima(point_dir)`` (:mod:`ocframe.reports.compare`; ``optima.png``, also drawn by ``plot_solution`` on a sweep point with
several starts, and for every such point of a sweep directory): J of every start, coloured by the
distinct local optimum it reached, above the stick figures of the best few optima side by side.

``plot_comparison(dirs, out_png)`` (:mod:`ocframe.reports.compare`) overlays the torques (or sets the stick diagrams side by side) of
several solutions, labelled by alpha.

The stick diagram and the GIF are drawn by :mod:`ocframe.reports.scene`; this module draws the
torques and the contact forces and :func:`plot_solution` chooses. Every figure is a bare
:class:`matplotlib.figure.Figure` on an Agg canvas (:mod:`ocframe.reports.common`).
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from matplotlib.collections import LineCollection
from matplotlib.lines import Line2D

from ocframe.reports.common import COMPARE_COLORS, Loaded, grid_shape, new_figure, pad_ylim, save, short
from ocframe.reports.compare import plot_comparison, plot_optima, plot_sweep_optima
from ocframe.reports.scene import plot_gif, plot_stick, stick_segments

__all__ = ["plot_solution", "plot_comparison", "plot_optima", "stick_segments"]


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



def plot_torques(L: Loaded, path):
    names = list(L.sol.actuated_names)
    tau = np.asarray(L.traj["tau"])
    rows, cols = grid_shape(len(names))
    fig = new_figure(3.4 * cols, 2.3 * rows + 0.9)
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
        pad_ylim(ax, tau[:, j], lim)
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
    return save(fig, path)



# ----------------------------------------------------------------------------------- contact
CONTACT_COLUMNS = ("N_O1", "N_A0", "T_x")


def has_contact(traj) -> bool:
    return all(k in traj for k in CONTACT_COLUMNS)


def plot_contact(L: Loaded, path):
    tr, t = L.traj, L.t
    f = float(L.parameters.get("friction", 0.6))
    n1, n0, tx = (np.asarray(tr[k]) for k in CONTACT_COLUMNS)
    cone = f * (n1 + n0)
    fig = new_figure(10.0, 4.8)
    ax = fig.add_subplot(1, 1, 1)
    _knot_lines(ax, L.sol.knots, L.sol)
    ax.axhline(0, color="#444444", lw=0.9)
    ax.fill_between(t, -cone, cone, color="#999999", alpha=0.15, lw=0, label=f"friction cone, f = {short(f)}")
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
    return save(fig, path)


def plot_forces(L: Loaded, path):
    """The contact forces of every held point (columns F_x_<point>, F_y_<point>)."""
    forces = L.sol.extra.get("contact_forces", []) or []
    fig = new_figure(10.0, 4.8)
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
    return save(fig, path)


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
    L = Loaded(directory, model=model, torque_limits=torque_limits)
    out = []
    if "optima" in figures and len(L.sol.extra.get("sweep", {}).get("starts", [])) > 1:
        out.append(plot_optima(directory))
    if "stick" in figures and L.model is not None:
        out.append(plot_stick(L, directory / "stick.png"))
    if "torques" in figures and L.sol.actuated_names:  # no torque plot where nothing is actuated
        out.append(plot_torques(L, directory / "torques.png"))
    if "contact" in figures and has_contact(L.traj):
        out.append(plot_contact(L, directory / "contact.png"))
    if "forces" in figures and L.sol.extra.get("contact_forces"):
        out.append(plot_forces(L, directory / "forces.png"))
    if "gif" in figures and gif and L.model is not None:
        out.append(plot_gif(L, directory / "stick.gif"))
    return out
