"""The flyaway drawn with its bar and floor (docs/flyaway.md), from a saved solution:

    python examples/flyaway/figure.py results/flyaway docs/figures/flyaway

writes ``flyaway.png`` (the movement, one pose every ``--every`` s, coloured by phase, the centre of
mass's path dotted) and ``flyaway.gif`` (animated, half speed). ``ocframe plot`` draws the floor at
y = 0 only, and the held points at the solution's start; here the bar is at (0, 0) and the floor at
the problem's ``floor`` parameter.
"""
from __future__ import annotations

import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ocframe import Solution, load_model  # noqa: E402

HERE = Path(__file__).resolve().parent
COLORS = {"swing": "#1f77b4", "flight": "#d62728", "landing": "#2ca02c"}
CHAIN = ("hands", "shoulder", "hip", "knee", "toe")


def _poses(sol, model, dt):
    out = []
    for p in sol.phases:
        name = p.extra["phase"]["name"]
        n = max(2, int(round(p.duration / dt)) + 1)
        t = np.linspace(0.0, p.duration, n)
        q = np.asarray(p.trajectory(t)["q"])
        out.append((name, t + p.extra["phase"]["start"], q))
    return out


def _frame(ax, model, floor, xlim):
    ax.plot(xlim, [floor, floor], color="#444444", lw=1.2, zorder=1)
    ax.fill_between(xlim, floor - 0.12, floor, color="#dddddd", zorder=0)
    ax.plot([0.0, 0.0], [floor, 0.0], color="#999999", lw=1.0, ls="--", zorder=0)  # the upright
    ax.plot(0.0, 0.0, "o", ms=7, mfc="white", mec="#222222", mew=1.8, zorder=40)  # the bar
    ax.set_aspect("equal")


def draw(directory, out_dir, every=0.1, frames=40):
    directory, out_dir = Path(directory), Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    sol = Solution.load(directory)
    model = load_model(HERE / "gymnast-flyaway.toml")
    floor = float(sol.parameters.get("floor", -2.8))
    poses = _poses(sol, model, every)
    allq = np.concatenate([q for _, _, q in poses])
    pts = np.stack([model.point(n, allq) for n in CHAIN])
    xlim = (min(pts[..., 0].min(), 0.0) - 0.3, max(pts[..., 0].max(), 0.0) + 0.3)
    ylim = (floor - 0.15, pts[..., 1].max() + 0.2)

    fig, ax = plt.subplots(figsize=(9, 9 * (ylim[1] - ylim[0]) / (xlim[1] - xlim[0]) * 0.9 + 0.6))
    _frame(ax, model, floor, xlim)
    for name, t, q in poses:
        xy = np.stack([model.point(n, q) for n in CHAIN], 1)  # (len(t), 5, 2)
        for k in range(len(t)):
            s = 0.35 + 0.65 * (t[k] - t[0]) / max(t[-1] - t[0], 1e-9)
            ax.plot(xy[k, :, 0], xy[k, :, 1], color=COLORS.get(name, "k"), alpha=s, lw=1.6,
                    solid_capstyle="round", label=name if k == len(t) - 1 else None)
        c = model.point("com", q)
        ax.plot(c[:, 0], c[:, 1], ":", color="#555555", lw=1.0)
    ax.set_xlim(*xlim)
    ax.set_ylim(*ylim)
    ax.set_xlabel("x (m), the bar at 0")
    ax.set_ylabel("y (m)")
    ax.grid(True, lw=0.3, alpha=0.5)
    ax.legend(loc="upper right", fontsize=8)
    ax.set_title(f"flyaway: one pose every {every:g} s; J = {sol.objective:.4g}; "
                 + ", ".join(f"{p.extra['phase']['name']} {p.duration:.3f} s" for p in sol.phases), fontsize=9)
    fig.tight_layout()
    fig.savefig(out_dir / "flyaway.png", dpi=110)
    plt.close(fig)

    from PIL import Image

    T = sol.duration
    ts = np.linspace(0.0, T, frames)
    tr = sol.trajectory(ts)
    q = np.asarray(tr["q"])
    which = np.rint(np.asarray(tr["phase"])).astype(int)
    names = [p.extra["phase"]["name"] for p in sol.phases]
    xy = np.stack([model.point(n, q) for n in CHAIN], 1)
    com = model.point("com", q)
    images = []
    for k in range(frames):
        fig, ax = plt.subplots(figsize=(5.2, 5.2 * (ylim[1] - ylim[0]) / (xlim[1] - xlim[0]) + 0.3), dpi=80)
        _frame(ax, model, floor, xlim)
        ax.plot(com[: k + 1, 0], com[: k + 1, 1], ":", color="#555555", lw=1.0)
        ax.plot(xy[k, :, 0], xy[k, :, 1], "-o", color=COLORS.get(names[which[k]], "k"), lw=2.4, ms=3)
        ax.set_xlim(*xlim)
        ax.set_ylim(*ylim)
        ax.axis("off")
        ax.set_title(f"{names[which[k]]}   t = {ts[k]:.2f} s", fontsize=10)
        fig.canvas.draw()
        buf = np.asarray(fig.canvas.buffer_rgba())
        images.append(Image.fromarray(buf[..., :3].copy()).convert("P", palette=Image.ADAPTIVE, colors=32))
        plt.close(fig)
    ms = int(1000 * T / (frames - 1) * 2)  # half speed
    images[0].save(out_dir / "flyaway.gif", save_all=True, append_images=images[1:], duration=ms, loop=0,
                   disposal=2)
    return out_dir / "flyaway.png", out_dir / "flyaway.gif"


if __name__ == "__main__":
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    print(*draw(args[0] if args else "results/flyaway", args[1] if len(args) > 1 else "docs/figures/flyaway"))
