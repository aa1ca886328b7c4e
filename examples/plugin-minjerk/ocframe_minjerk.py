"""Minimum jerk: J_j = 1/2 integral of sum_i w_i (d3 q_i / dt3)^2 dt.

The classic smoothness criterion of human movement (Flash & Hogan): it ignores the torques and asks
for the smoothest joint motion. The jerk is one of the pointwise symbols a cost may use
(``ctx.qddd``), provided by both standard parameterizations.

Registered in this distribution's pyproject.toml as ``min-jerk`` in the group ``ocframe.costs``;
a problem file selects it with::

    [cost]
    plugin = "min-jerk"
    weights = 1.0          # optional: w_i, a number or one per joint
"""
from __future__ import annotations

import numpy as np

from ocframe.plugin import Contribution, Integral, Option, Plugin


def _weights(ctx, opts):
    w = opts["weights"]                       # already checked by ocframe: a float or a list of floats
    n = len(ctx.qddd)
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
    integrand = sum(wi * j**2 for wi, j in zip(w, ctx.qddd)) / 2

    def report(sol, traj):
        # After the solve: extra numbers for solution.costs / solution.json, on the dense grid.
        return {"peak_jerk": float(np.max(np.abs(traj["qddd"])))} if "qddd" in traj else {}

    return Contribution(terms=[Integral("J_j", integrand)], report=report)


plugin = Plugin(
    name="min-jerk",
    description="Smoothness: J_j = 1/2 integral sum w_i q_i'''^2 dt (minimum jerk)",
    options={
        "weights": Option(1.0, "w_i per joint (a number or one per joint)", unit="s^5/rad^2", kind="floats"),
    },
    build=build,
)
