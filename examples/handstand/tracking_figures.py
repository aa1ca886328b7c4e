"""The figures of docs/tracking.md, from a saved tracking solve and the tracking sweep.

    ocframe solve examples/handstand/tracking.toml --out results/tracking
    ocframe sweep examples/handstand/tracking-sweep.toml --out results/tracking-sweep
    python examples/handstand/tracking_figures.py results/tracking results/tracking-sweep docs/figures
"""
import importlib.util
import sys
from pathlib import Path

import numpy as np

import ocframe

HERE = Path(__file__).resolve().parent


def _load(name):
    spec = importlib.util.spec_from_file_location(name, HERE / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def fit_figure(tracked, truth, record_csv, path, joints=("shoulder", "hip_l", "knee_u")):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    data = np.genfromtxt(record_csv, delimiter=",", names=True)
    t = np.linspace(0, truth.duration, 301)
    qt, qs = np.asarray(truth.trajectory(t)["q"]), np.asarray(tracked.trajectory(t)["q"])
    fig, axes = plt.subplots(2, len(joints), figsize=(9, 4.6), sharex=True,
                             gridspec_kw={"height_ratios": [2, 1]})
    for k, j in enumerate(joints):
        i = truth.joint_names.index(j)
        ax = axes[0, k]
        ax.plot(data["t"], np.degrees(data[f"q_{j}"]), ".", ms=3, color="0.6", label="record (100 Hz, noisy)")
        ax.plot(t, np.degrees(qt[:, i]), "--", color="C0", label="optimum it was made from")
        ax.plot(t, np.degrees(qs[:, i]), "-", color="C3", lw=1, label="tracked")
        ax.set_title(j)
        axes[1, k].plot(t, np.degrees(qs[:, i] - qt[:, i]), color="C3", lw=1)
        axes[1, k].axhline(0, color="0.5", lw=0.5)
        axes[1, k].set_xlabel("t (s)")
    axes[0, 0].set_ylabel("angle (deg)")
    axes[1, 0].set_ylabel("tracked - optimum (deg)")
    axes[0, 0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def main(tracked_dir, sweep_dir, out):
    out = Path(out)
    rec = _load("tracking_record")
    tracked = ocframe.Solution.load(tracked_dir)
    fit_figure(tracked, rec.truth(), HERE / "tracking-record.csv", out / "tracking-fit.png")
    alpha = _load("tracking_alpha")
    rows = alpha.distances(sweep_dir, HERE / "tracking-record.csv")
    alpha.plot(rows, alpha.closest(rows), out / "tracking-alpha.png", rec.NOISE_DEG)
    from ocframe.reports.plots import plot_solution

    gif = [f for f in plot_solution(Path(tracked_dir)) if f.name == "stick.gif"][0]
    (out / "tracking-stick.gif").write_bytes(gif.read_bytes())
    print(out / "tracking-fit.png", out / "tracking-alpha.png", out / "tracking-stick.gif")


if __name__ == "__main__":
    main(*sys.argv[1:4])
