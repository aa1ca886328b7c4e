"""Bounds along the path: joint torques (``torque-bounds``) and joint angles (``joint-range``)."""
from __future__ import annotations

import math

from ocframe.protocols import Contribution, Option, Plugin, PointwiseConstraint


def _per_joint(ctx, opts, key):
    v = opts[key]
    n = len(ctx.tau)
    if isinstance(v, float):
        return [v] * n
    if len(v) != n:
        raise ctx.error(key, f"expected a number or {n} numbers (one per joint: "
                             f"{', '.join(ctx.joint_names)}), given {len(v)} numbers")
    return v


def build_torque(ctx, opts):
    lo, hi = _per_joint(ctx, opts, "lower"), _per_joint(ctx, opts, "upper")
    for j, a, b in zip(ctx.joint_names, lo, hi):
        if a > b:
            raise ctx.error("lower", f"joint {j}: lower bound {a} above upper bound {b}")
    # Publish the actuator limits for the plugins built after the constraints (the cost: the
    # sthenic criterion's normalized weights); the first finite torque-bounds table wins.
    if not ctx.torque_limits and all(math.isfinite(v) for v in lo + hi):
        ctx.torque_limits = {j: (a, b) for j, a, b in zip(ctx.joint_names, lo, hi)}
    return Contribution(constraints=[PointwiseConstraint("tau", list(ctx.tau), lo, hi, at=opts["at"],
                                                         labels=ctx.joint_names)])


torque_bounds = Plugin(
    name="torque-bounds",
    description="tau_min <= tau_i <= tau_max per joint, at the path points (paper eq. 5)",
    options={
        "lower": Option(-math.inf, "lower bound per joint (number or list)", unit="N m", kind="floats"),
        "upper": Option(math.inf, "upper bound per joint (number or list)", unit="N m", kind="floats"),
        "at": Option("path", "where: path, all, knots", kind="str", choices=("path", "all", "knots")),
    },
    build=build_torque,
)


def build_range(ctx, opts):
    scale = math.pi / 180 if opts["unit"] == "deg" else 1.0
    rows, lo, hi, labels = [], [], [], []
    for name, pair in opts["ranges"].items():
        j = ctx.joint(name, "ranges")
        rows.append(ctx.q[j])
        lo.append(pair[0] * scale)
        hi.append(pair[1] * scale)
        labels.append(name)
    if not rows:
        raise ctx.error("ranges", "expected at least one joint = [lower, upper]")
    return Contribution(constraints=[PointwiseConstraint("q", rows, lo, hi, at=opts["at"], labels=labels)])


joint_range = Plugin(
    name="joint-range",
    description="q_min <= q_j <= q_max for the listed joints, at the path points (paper eq. 33)",
    options={
        "ranges": Option({}, "table joint = [lower, upper]", kind="pairs"),
        "unit": Option("deg", "unit of the ranges: 'deg' or 'rad'", kind="str", choices=("deg", "rad")),
        "at": Option("path", "where: path, all, knots", kind="str", choices=("path", "all", "knots")),
    },
    build=build_range,
)
