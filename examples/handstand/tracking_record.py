"""Make tracking-record.csv, a recorded-like movement whose truth is known.

The free handstand's optimum at ALPHA, N = 10 (free.toml), sampled at 100 Hz, with independent
Gaussian noise of NOISE_DEG degrees added to every joint angle (NumPy seed SEED): what a motion
capture of a gymnast who moved by that criterion might give. Run from anywhere:

    python examples/handstand/tracking_record.py

It writes the truth too, tracking-truth.csv (the optimum's joint angles at the record's times), and
the tracking test and docs/tracking.md compare with that file rather than with a fresh solve: the
same solve may stop at another local optimum on another machine (Ipopt's path follows the rounding
of the CPU's BLAS kernels). Measured: on an AMD EPYC the solve from free.toml's guess stops at
J = 0.4699, its left ankle up to 92 degrees from the committed truth (made on an Intel Xeon).
"""
from pathlib import Path

import numpy as np

import ocframe

HERE = Path(__file__).resolve().parent
ALPHA, N = 0.05, 10
RATE_HZ, NOISE_DEG, SEED = 100, 0.5, 0


def solve_truth():
    """The optimum the record is made from, solved afresh."""
    sol = ocframe.solve(HERE / "free.toml", overrides={"alpha": ALPHA, "N": N, "mode": "knots"})
    if not sol.success:
        raise SystemExit(f"the source optimum did not converge: {sol.status_msg}")
    return sol


class Movement:
    """Joint angles sampled in time (tracking-truth.csv), read like a Solution: duration,
    joint_names, trajectory(t)["q"] (piecewise linear between the samples)."""

    def __init__(self, path):
        data = np.genfromtxt(path, delimiter=",", names=True)
        self.joint_names = [n[2:] for n in data.dtype.names[1:]]
        self.t = np.asarray(data["t"])
        self.q = np.column_stack([data[f"q_{j}"] for j in self.joint_names])
        self.duration = float(self.t[-1])

    def trajectory(self, t):
        t = np.atleast_1d(np.asarray(t, float))
        return {"t": t, "q": np.stack([np.interp(t, self.t, self.q[:, j]) for j in range(self.q.shape[1])], -1)}


def truth():
    """The optimum the record was made from, as committed (tracking-truth.csv)."""
    return Movement(HERE / "tracking-truth.csv")


def record(sol, rate_hz=RATE_HZ, noise_deg=NOISE_DEG, seed=SEED):
    """(header, table) of the sampled, noisy joint angles, radians."""
    t = np.linspace(0.0, sol.duration, int(round(sol.duration * rate_hz)) + 1)
    q = np.asarray(sol.trajectory(t)["q"])
    q = q + np.random.default_rng(seed).normal(0.0, np.radians(noise_deg), q.shape)
    return ["t"] + [f"q_{j}" for j in sol.joint_names], np.column_stack([t, q])


if __name__ == "__main__":
    sol = solve_truth()
    header, exact = record(sol, noise_deg=0.0)
    np.savetxt(HERE / "tracking-truth.csv", exact, delimiter=",", header=",".join(header), comments="", fmt="%.9f")
    header, table = record(sol)
    out = HERE / "tracking-record.csv"
    np.savetxt(out, table, delimiter=",", header=",".join(header), comments="", fmt="%.6f")
    print(f"{out}: {len(table)} samples of {len(header) - 1} joint angles (rad), noise sd {NOISE_DEG} deg, "
          f"and its truth, tracking-truth.csv (J = {sol.costs['J']:.6g})")
