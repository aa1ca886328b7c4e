"""Joint speeds along the path (``joint-speed``): qd_min <= q_j' <= qd_max for the listed joints."""
from __future__ import annotations

import math

from ocframe.plugin import Contribution, Option, Plugin, PointwiseConstraint
from ocframe_std.bounds import per_joint


def build(ctx, opts):
    if opts["limits"] and (opts["lower"] is not None or opts["upper"] is not None):
        raise ctx.error("limits", "give either limits = { joint = [lower, upper] } or lower/upper, not both")
    if opts["limits"]:
        lo, hi = [-math.inf] * len(ctx.joint_names), [math.inf] * len(ctx.joint_names)
        for name, (a, b) in opts["limits"].items():
            j = ctx.joint(name, "limits")
            lo[j], hi[j] = a, b
    else:
        lo, hi = (per_joint(ctx, opts, "lower", -math.inf, coordinates=True),
                  per_joint(ctx, opts, "upper", math.inf, coordinates=True))
    scales = ctx.angle_scale(opts["unit"])
    rows, lower, upper, labels, units = [], [], [], [], []
    for j, name in enumerate(ctx.joint_names):
        if lo[j] > hi[j]:
            raise ctx.error("lower", f"joint {name}: lower bound {lo[j]} above upper bound {hi[j]}; "
                                     "give lower <= upper")
        if math.isinf(lo[j]) and math.isinf(hi[j]):
            continue
        rows.append(ctx.qd[j])
        lower.append(lo[j] * scales[j])
        upper.append(hi[j] * scales[j])
        labels.append(name)
        units.append("rad/s" if ctx.model.angular[j] else "m/s")
    if not rows:
        raise ctx.error("limits", "expected at least one joint = [lower, upper] (or finite lower/upper)")
    return Contribution(constraints=[PointwiseConstraint("qd", rows, lower, upper, at=opts["at"],
                                                         labels=labels, unit=units)])


_UNIT = 'deg/s (rad/s with unit = "rad"; root_x, root_y: m/s)'
joint_speed = Plugin(
    name="joint-speed",
    description="qd_min <= q_j' <= qd_max for the listed joints, at the path points",
    options={
        "limits": Option({}, "table joint = [lower, upper] of joint speeds", kind="pairs"),
        "lower": Option(None, "lower speed bound per coordinate (number, list in q order, or table joint = number)",
                        unit=_UNIT),
        "upper": Option(None, "upper speed bound per coordinate (number, list in q order, or table joint = number)",
                        unit=_UNIT),
        "unit": Option("deg", "unit of the speeds: 'deg' (deg/s) or 'rad' (rad/s); root_x, root_y: always m/s",
                       kind="str", choices=("deg", "rad")),
        "at": Option("path", "where: path, all, knots", kind="str", choices=("path", "all", "knots")),
    },
    build=build,
)
