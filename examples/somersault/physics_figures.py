"""Physics figures of the somersault (docs/somersault.md): the angular momentum about the centre
of mass and the centre of mass's distance from its ballistic path, on the saved grid of each
solution directory given.

    python examples/somersault/physics_figures.py OUT.png results/somersault-a1 results/somersault-a001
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


def main(out, dirs):
    model = load_model(HERE / "gymnast-flight.toml")
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 3.6))
    for d in dirs:
        alpha = json.loads((Path(d) / "solution.json").read_text())["parameters"]["alpha"]
        tr = Solution.load(d).trajectory()
        t, q, qd = tr["t"], tr["q"], tr["qd"]
        H = model.momentum(q, qd)[:, 2]
        c, v = model.point("com", q, qd)
        ballistic = c[0] + v[0] * t[:, None] + 0.5 * np.array([0.0, -model.gravity]) * t[:, None] ** 2
        ax1.plot(t, (H - H[0]) / np.abs(H).max(), label=f"α = {alpha:g} (H(0) = {H[0]:.2f} kg m²/s)")
        ax2.semilogy(t, np.maximum(np.linalg.norm(c - ballistic, axis=1), 1e-12), label=f"α = {alpha:g}")
    ax1.set(xlabel="t (s)", ylabel="(H(t) − H(0)) / max |H|", title="angular momentum about the CoM")
    ax2.set(xlabel="t (s)", ylabel="|c(t) − ballistic| (m)", title="CoM off its ballistic path")
    for ax in (ax1, ax2):
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out, dpi=110)


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2:])
