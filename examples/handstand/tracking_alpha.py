"""Which alpha explains a recorded movement (docs/tracking.md).

Reads a sweep of tracking.toml over alpha (J = J_track + weight * J_mixed(alpha), made by
``ocframe sweep examples/handstand/tracking-sweep.toml --out DIR``), measures for each alpha the
distance of its optimum to the record -- the rms over time and joints of the joint-angle
difference, the record interpolated linearly onto the solution's saved grid -- and reports the
alpha whose optimum lies closest. ``--plot FILE`` draws the distance per alpha.

    python examples/handstand/tracking_alpha.py DIR [--record CSV] [--plot FILE]
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

import ocframe
from ocframe.problem.records import read_record

HERE = Path(__file__).resolve().parent


def distance(sol, times, record):
    """rms over the saved grid and the recorded joints of q - record, in radians."""
    traj = sol.trajectory()
    t = np.asarray(traj["t"])
    q = np.asarray(traj["q"])
    sq = [(q[:, sol.joint_names.index(c[2:])] - np.interp(t, times, v)) ** 2 for c, v in record.items()]
    return float(np.sqrt(np.trapezoid(np.mean(sq, axis=0), t) / (t[-1] - t[0])))


def distances(sweep_dir, record_path):
    """[(alpha, distance, success)] for every point of the sweep directory, in alpha order."""
    times, record = read_record(record_path, who="tracking_alpha")
    rows = []
    for d in sorted(Path(sweep_dir).iterdir()):
        if not (d / "solution.json").exists():
            continue
        sweep = json.loads((d / "solution.json").read_text()).get("sweep", {})
        alpha = float(sweep.get("values", {}).get("alpha", d.name.split("alpha=")[-1].split("_")[0]))
        sol = ocframe.Solution.load(d)
        rows.append((alpha, distance(sol, times, record), bool(sol.success)))
    if not rows:
        raise SystemExit(f"{sweep_dir}: no solved point; run ocframe sweep examples/handstand/"
                         "tracking-sweep.toml --out DIR first")
    return sorted(rows)


def closest(rows):
    ok = [r for r in rows if r[2]] or rows
    return min(ok, key=lambda r: r[1])


def plot(rows, best, path, noise_deg=None):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    a = np.array([r[0] for r in rows])
    dist = np.degrees([r[1] for r in rows])
    x = np.where(a > 0, a, min(a[a > 0]) / 3)  # alpha = 0 drawn left of the smallest positive alpha
    fig, ax = plt.subplots(figsize=(5.5, 3.4))
    ax.plot(x, dist, "o-", color="C0")
    ax.plot([x[list(a).index(best[0])]], [np.degrees(best[1])], "o", color="C3", ms=10, mfc="none",
            label=f"closest: alpha = {best[0]:g}")
    if noise_deg:
        ax.axhline(noise_deg, color="0.5", ls="--", lw=1, label=f"noise of the record ({noise_deg:g} deg sd)")
    ax.set_xscale("log")
    ax.set_xticks(x, [f"{v:g}" for v in a])
    ax.minorticks_off()
    ax.set_xlabel("alpha of J_mixed")
    ax.set_ylabel("distance to the record (deg rms)")
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv=None):
    p = argparse.ArgumentParser(description="the alpha whose optimum lies closest to a recorded movement")
    p.add_argument("dir", help="the sweep's output directory")
    p.add_argument("--record", default=str(HERE / "tracking-record.csv"), help="the recorded movement (CSV)")
    p.add_argument("--plot", help="write the distance per alpha to this figure (PNG)")
    p.add_argument("--noise-deg", type=float, help="the record's noise, drawn as a reference line")
    args = p.parse_args(argv)
    rows = distances(args.dir, args.record)
    best = closest(rows)
    print("alpha      distance (deg rms)  optimum")
    for a, dist, ok in rows:
        print(f"{a:<10g} {np.degrees(dist):18.3f}  {'yes' if ok else 'NO'}")
    print(f"closest: alpha = {best[0]:g} ({np.degrees(best[1]):.3f} deg rms)")
    if args.plot:
        plot(rows, best, args.plot, args.noise_deg)
        print(f"figure: {args.plot}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
