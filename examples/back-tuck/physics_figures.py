"""Physics figure of the back tuck (docs/back-tuck.md), from a saved solution directory, on its
saved grid (50 points per element): the angular momentum about the centre of mass over the whole
movement (constant in flight), the floor's normal forces and the friction ratio |F_x| / F_y
against the friction coefficient in the stances; and a few numbers per phase on stdout.

    python examples/back-tuck/physics_figures.py results/back-tuck docs/figures/back-tuck/physics.png
"""
import json
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from ocframe import Solution, load_model

HERE = Path(__file__).resolve().parent


def main(directory, out):
    d = json.loads((Path(directory) / "solution.json").read_text())
    friction = d["parameters"]["friction"]
    sol = Solution.load(directory)
    model = load_model(HERE / "gymnast-tuck.toml")
    weight = model.total_mass * model.gravity
    fig, (ax1, ax2, ax3) = plt.subplots(1, 3, figsize=(13, 3.6))
    for k, p in enumerate(sol.phases):
        name, start = p.extra["phase"]["name"], p.extra["phase"]["start"]
        tr = p.trajectory()
        t = tr["t"] + start
        H = model.momentum(tr["q"], tr["qd"])[:, 2]
        ax1.plot(t, H, label=name)
        line = f"{name}: {start:.4f} -> {start + p.duration:.4f} s (duration {p.duration:.4f} s)"
        held = [f["point"] for f in p.extra.get("contact_forces", [])]
        if held:
            fy = {pt: tr[f"F_y_{pt}"] for pt in held}
            ny = sum(fy.values())
            for pt, v in fy.items():
                ax2.plot(t, v / weight, label=f"{name}: F_y {pt}")
            ratio = np.where(ny > 1e-3 * weight, np.abs(tr["F_x_toe"]) / np.maximum(ny, 1e-12), np.nan)
            ax3.plot(t, ratio, label=name)
            cone = friction * ny - np.abs(tr["F_x_toe"])
            line += (f"; smallest normal force {min(v.min() for v in fy.values()):.4g} N, largest "
                     f"{ny.max():.5g} N ({ny.max() / weight:.3g} body weights), smallest margin to the "
                     f"friction cone f sum F_y - |F_x| {cone.min():.4g} N")
        else:
            line += (f"; angular momentum {H.mean():.5g} kg m^2/s, relative drift "
                     f"{(H.max() - H.min()) / np.abs(H).max():.3g} on the saved grid")
        if p.extra["phase"].get("impulse"):
            line += f"; impulse {p.extra['phase']['impulse']} N s"
        print(line)
    ax3.axhline(friction, color="k", ls="--", lw=0.8, label=f"f = {friction:g}")
    for ax in (ax1, ax2, ax3):
        for p in sol.phases[1:]:
            ax.axvline(p.extra["phase"]["start"], color="0.5", ls="-.", lw=0.8)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
        ax.set_xlabel("t (s)")
    ax1.set(ylabel="H (kg m²/s)", title="angular momentum about the CoM")
    ax2.set(ylabel="F_y / body weight", title="normal forces of the floor")
    ax3.set(ylabel="|F_x| / sum F_y", title="friction ratio (stances)")
    fig.tight_layout()
    fig.savefig(out, dpi=90)


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
