"""Bounds along the path: joint torques (``torque-bounds``) and joint angles (``joint-range``)."""
from __future__ import annotations

import math

from ocframe.plugin import Contribution, Option, Plugin, PointwiseConstraint


def _is_num(x):
    return isinstance(x, (int, float)) and not isinstance(x, bool) and not math.isnan(x)


def per_joint(ctx, opts, key, default, coordinates=False):
    """One bound per actuated joint (per coordinate of q with ``coordinates``), from a number, a
    list (in that order) or a table joint = value (joints not named get ``default``, as does an
    option left at None)."""
    v = opts[key]
    if coordinates:
        names, index, what, note = ctx.joint_names, ctx.joint, "coordinate", ""
    else:
        names, index, what = ctx.actuated_names, ctx.actuated, "actuated joint"
        note = (f"; {', '.join(ctx.model.passive_names)} "
                f"{'is' if len(ctx.model.passive_names) == 1 else 'are'} passive (no torque)"
                if ctx.model.passive_names else "")
    n = len(names)
    if v is None:
        return [default] * n
    if _is_num(v):
        return [float(v)] * n
    if isinstance(v, dict):
        out = [default] * n
        for name, x in v.items():
            out[index(name, key)] = x
        v = out
    if not isinstance(v, list) or not all(_is_num(x) for x in v):
        raise ctx.error(key, f"expected a number, a list or a table joint = number (not nan), given {v!r}")
    if len(v) != n:
        raise ctx.error(key, f"expected a number or {n} numbers, one per {what} "
                             f"({', '.join(names)}){note}; given {len(v)} numbers")
    return [float(x) for x in v]


def build_torque(ctx, opts):
    lo, hi = per_joint(ctx, opts, "lower", -math.inf), per_joint(ctx, opts, "upper", math.inf)
    if not ctx.tau:
        raise ctx.error("lower", "the model has no actuated joint: there is no torque to bound")
    for j, a, b in zip(ctx.actuated_names, lo, hi):
        if a > b:
            raise ctx.error("lower", f"joint {j}: lower bound {a} above upper bound {b}")
    # Publish the actuator limits for the plugins built after the constraints (the cost: the
    # sthenic criterion's normalized weights); the first finite torque-bounds table wins.
    if not ctx.torque_limits and all(math.isfinite(v) for v in lo + hi):
        ctx.torque_limits = {j: (a, b) for j, a, b in zip(ctx.actuated_names, lo, hi)}
    return Contribution(constraints=[PointwiseConstraint("tau", list(ctx.tau), lo, hi, at=opts["at"],
                                                         labels=ctx.actuated_names, unit="N m")])


torque_bounds = Plugin(
    name="torque-bounds",
    description="tau_min <= tau_i <= tau_max per joint, at the path points (paper eq. 5)",
    options={
        "lower": Option(-math.inf, "lower bound per actuated joint (number, list, or table joint = number)",
                        unit="N m"),
        "upper": Option(math.inf, "upper bound per actuated joint (number, list, or table joint = number)",
                        unit="N m"),
        "at": Option("path", "where: path, all, knots", kind="str", choices=("path", "all", "knots")),
    },
    build=build_torque,
)


def build_range(ctx, opts):
    scales = ctx.angle_scale(opts["unit"])
    rows, lo, hi, labels = [], [], [], []
    for name, pair in opts["ranges"].items():
        j = ctx.joint(name, "ranges")
        rows.append(ctx.q[j])
        lo.append(pair[0] * scales[j])
        hi.append(pair[1] * scales[j])
        labels.append(name)
    if not rows:
        raise ctx.error("ranges", "expected at least one joint = [lower, upper]")
    units = ["rad" if ctx.model.angular[ctx.joint(n)] else "m" for n in labels]
    return Contribution(constraints=[PointwiseConstraint("q", rows, lo, hi, at=opts["at"], labels=labels,
                                                         unit=units)])


joint_range = Plugin(
    name="joint-range",
    description="q_min <= q_j <= q_max for the listed joints, at the path points (paper eq. 33)",
    options={
        "ranges": Option({}, "table joint = [lower, upper]", kind="pairs"),
        "unit": Option("deg", "unit of the angle ranges: 'deg' or 'rad' (root_x, root_y: always m)", kind="str",
                       choices=("deg", "rad")),
        "at": Option("path", "where: path, all, knots", kind="str", choices=("path", "all", "knots")),
    },
    build=build_range,
)
