"""Minimum squared joint acceleration: J_a = 1/2 integral of sum_i w_i q_i''^2 dt.

Minimum *jerk* (integral of q'''^2) is the classic smoothness criterion of human reaching, but ocframe
costs are pointwise in (q, q', q'', tau, t) and q''' is not among them. Penalizing q'' instead keeps
the spirit (smooth, unhurried joint motion that ignores the torques) and is pointwise.

Registered in this distribution's pyproject.toml as ``min-accel`` in the group ``ocframe.costs``;
a problem file selects it with::

    [cost]
    plugin = "min-accel"
    weights = 1.0          # optional: w_i, a number or one per joint
"""
from __future__ import annotations

import numpy as np

from ocframe.protocols import Contribution, Integral, Option, Plugin


def _weights(ctx, opts):
    w = opts["weights"]                       # already checked by ocframe: a float or a list of floats
    n = len(ctx.qdd)
    if isinstance(w, float):
        w = [w] * n
    if len(w) != n:
        # ctx.error names the plugin and the option; ocframe adds the problem file.
        raise ctx.error("weights", f"expected a number or {n} numbers (one per joint: "
                                   f"{', '.join(ctx.joint_names)}), given {len(w)}")
    if any(v < 0 for v in w):
        raise ctx.error("weights", f"expected weights >= 0, given {w}")
    return w


def build(ctx, opts):
    w = _weights(ctx, opts)
    # A SymPy expression in the pointwise symbols of one time point; ocframe places it at every
    # quadrature point, differentiates it exactly and sums it with the quadrature weights.
    integrand = sum(wi * a**2 for wi, a in zip(w, ctx.qdd)) / 2

    def report(sol, traj):
        # After the solve: extra numbers for solution.costs / solution.json, on the dense grid.
        return {"peak_accel": float(np.max(np.abs(traj["qdd"])))}

    return Contribution(terms=[Integral("J_a", integrand)], report=report)


plugin = Plugin(
    name="min-accel",
    description="Smoothness: J_a = 1/2 integral sum w_i q_i''^2 dt (pointwise stand-in for minimum jerk)",
    options={
        "weights": Option(1.0, "w_i per joint (a number or one per joint)", unit="s^3/rad^2", kind="floats"),
    },
    build=build,
)
