"""The figures of docs/tracking.md's marker section, from a saved solve of markers.toml:

    ocframe solve examples/handstand/markers.toml --out results/markers
    python examples/handstand/markers_figure.py results/markers docs/figures/markers

markers-fit.png: the tracked gymnast at six instants with the trial's markers (read back from
markers.c3d and mapped into the model's plane as the criterion maps them); markers-angles.png: three
joint angles of the tracked movement against the truth the trial was made from, and the toe marker
with its gap against the model's toe.
"""
import sys
import tomllib
from pathlib import Path

import numpy as np
from ocframe_std.markers import plane_axes, read_c3d, to_plane
from tracking_record import truth  # beside this file: a script's folder is on its path

import ocframe

HERE = Path(__file__).resolve().parent


def trial_in_plane(problem=HERE / "markers.toml"):
    """(times from the window's start, labels, positions (frames, markers, 2) in the model's plane)
    of the trial markers.toml tracks, mapped by its plane and offset."""
    cost = tomllib.loads(problem.read_text())["cost"]
    times, labels, xyz, _ = read_c3d(problem.parent / cost["file"])
    xy = to_plane(xyz, plane_axes(cost["plane"])) - np.asarray(cost["offset"])
    return times - cost["window"][0], labels, xy


def fit_figure(sol, model, path, instants=(0.0, 0.2, 0.4, 0.6, 0.8, 1.0)):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    times, labels, xy = trial_in_plane()
    fig, axes = plt.subplots(1, len(instants), figsize=(10, 2.9), sharey=True)
    q = np.asarray(sol.trajectory(np.asarray(instants))["q"])
    for k, (ax, t) in enumerate(zip(axes, instants)):
        for link in model.links:
            ends = np.array([model.point(f"{e}:{link.name}", q[k:k + 1])[0] for e in ("proximal", "distal")])
            ax.plot(ends[:, 0], ends[:, 1], "-", color="C0", lw=2, solid_capstyle="round")
        f = int(np.argmin(np.abs(times - t)))
        seen = ~np.isnan(xy[f, :, 0])
        ax.plot(xy[f, seen, 0], xy[f, seen, 1], "o", ms=4, mfc="none", color="C3")
        ax.axhline(0, color="0.5", lw=0.5)
        ax.set_title(f"t = {t:.1f} s", fontsize=9)
        ax.set_aspect("equal")
        ax.set_xlim(-1.0, 1.0)
        ax.set_xlabel("x (m)")
    axes[0].set_ylabel("y (m)")
    axes[0].plot([], [], "-", color="C0", lw=2, label="tracked model")
    axes[0].plot([], [], "o", mfc="none", color="C3", label="markers (C3D)")
    axes[0].legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    fig.savefig(path, dpi=100, bbox_inches="tight")  # equal aspects leave margins a tight box trims
    plt.close(fig)


def angles_figure(sol, model, truth, path, joints=("shoulder", "hip_l", "knee_u")):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = np.linspace(0, truth.duration, 301)
    qt, qs = np.asarray(truth.trajectory(t)["q"]), np.asarray(sol.trajectory(t)["q"])
    fig, axes = plt.subplots(2, len(joints) + 1, figsize=(11, 4.6), sharex=True,
                             gridspec_kw={"height_ratios": [2, 1]})
    for k, j in enumerate(joints):
        i = truth.joint_names.index(j)
        axes[0, k].plot(t, np.degrees(qt[:, i]), "--", color="C0", label="truth the trial was made from")
        axes[0, k].plot(t, np.degrees(qs[:, i]), "-", color="C3", lw=1, label="tracked")
        axes[0, k].set_title(j)
        axes[1, k].plot(t, np.degrees(qs[:, i] - qt[:, i]), color="C3", lw=1)
        axes[1, k].axhline(0, color="0.5", lw=0.5)
        axes[1, k].set_xlabel("t (s)")
    axes[0, 0].set_ylabel("angle (deg)")
    axes[1, 0].set_ylabel("tracked - truth (deg)")
    axes[0, 0].legend(fontsize=7)
    # the toe marker lost for 0.1 s: the model's toe goes on through the gap
    times, labels, xy = trial_in_plane()
    m = labels.index("TOE_U")
    inside = (times >= -1e-9) & (times <= truth.duration + 1e-9)
    toe = model.point("A9", qs)
    for row, (a, name) in enumerate(((1, "y"), (0, "x"))):
        ax = axes[row, -1]
        ax.plot(times[inside], xy[inside, m, a], ".", ms=3, color="0.5", label="TOE_U marker")
        ax.plot(t, toe[:, a], "-", color="C3", lw=1, label="model's toe A9")
        ax.set_ylabel(f"{name} (m)")
        gap = inside & np.isnan(xy[:, m, a])
        ax.axvspan(times[gap].min(), times[gap].max(), color="C1", alpha=0.2, lw=0)
    axes[0, -1].set_title("toe, lost 0.1 s")
    axes[0, -1].legend(fontsize=7)
    axes[1, -1].set_xlabel("t (s)")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def main(solved_dir, out):
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    sol = ocframe.Solution.load(solved_dir)
    model = ocframe.load_model(HERE / "gymnast.toml")
    fit_figure(sol, model, out / "markers-fit.png")
    angles_figure(sol, model, truth(), out / "markers-angles.png")
    print(f"wrote {out / 'markers-fit.png'} and {out / 'markers-angles.png'}")


if __name__ == "__main__":
    if len(sys.argv) != 3:
        raise SystemExit(__doc__)
    main(sys.argv[1], sys.argv[2])
