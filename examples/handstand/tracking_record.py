"""Make tracking-record.csv, a recorded-like movement whose truth is known.

The free handstand's optimum at ALPHA, N = 10 (free.toml), sampled at 100 Hz, with independent
Gaussian noise of NOISE_DEG degrees added to every joint angle (NumPy seed SEED): what a motion
capture of a gymnast who moved by that criterion might give. Run from anywhere:

    python examples/handstand/tracking_record.py

The tracking test and docs/tracking.md use the file; they re-solve the same optimum as the truth.
"""
from pathlib import Path

import numpy as np

import ocframe

HERE = Path(__file__).resolve().parent
ALPHA, N = 0.05, 10
RATE_HZ, NOISE_DEG, SEED = 100, 0.5, 0


def truth():
    """The optimum the record is made from."""
    sol = ocframe.solve(HERE / "free.toml", overrides={"alpha": ALPHA, "N": N, "mode": "knots"})
    if not sol.success:
        raise SystemExit(f"the source optimum did not converge: {sol.status_msg}")
    return sol


def record(sol, rate_hz=RATE_HZ, noise_deg=NOISE_DEG, seed=SEED):
    """(header, table) of the sampled, noisy joint angles, radians."""
    t = np.linspace(0.0, sol.duration, int(round(sol.duration * rate_hz)) + 1)
    q = np.asarray(sol.trajectory(t)["q"])
    q = q + np.random.default_rng(seed).normal(0.0, np.radians(noise_deg), q.shape)
    return ["t"] + [f"q_{j}" for j in sol.joint_names], np.column_stack([t, q])


if __name__ == "__main__":
    header, table = record(truth())
    out = HERE / "tracking-record.csv"
    np.savetxt(out, table, delimiter=",", header=",".join(header), comments="", fmt="%.6f")
    print(f"{out}: {len(table)} samples of {len(header) - 1} joint angles (rad), noise sd {NOISE_DEG} deg")
