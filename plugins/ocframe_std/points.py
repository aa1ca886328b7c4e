"""Conditions on named points: ``point`` (position or velocity, at t = 0, t = T or along the path)
and ``ground-clearance`` (points at y >= 0 along the path)."""
from __future__ import annotations

from ocframe.plugin import Contribution, Option, Plugin, PointwiseConstraint

_COORD = {"x": (0,), "y": (1,), "both": (0, 1)}


def build_point(ctx, opts):
    pos, vel, _ = ctx.point(opts["point"], "point")
    vec = pos if opts["quantity"] == "position" else vel
    if opts["relative_to"] is not None:  # e.g. the centre of mass over the toes
        opos, ovel, _ = ctx.point(opts["relative_to"], "relative_to")
        vec = vec - (opos if opts["quantity"] == "position" else ovel)
    axes = _COORD[opts["coordinate"]]
    rows = [vec[a] for a in axes]
    eq, within = opts["equal"], opts["within"]
    if (eq is None) == (within is None):
        raise ctx.error("equal", "give exactly one of 'equal' (a number, or one per coordinate) "
                                 "and 'within' (a pair [lower, upper])")
    if eq is not None:
        vals = [eq] * len(rows) if isinstance(eq, float) else eq
        if len(vals) != len(rows):
            raise ctx.error("equal", f"expected {len(rows)} numbers for coordinate "
                                     f"{opts['coordinate']!r}, given {len(vals)}")
        lo = hi = vals
    else:
        lo, hi = [within[0]] * len(rows), [within[1]] * len(rows)
    rel = f"-{opts['relative_to']}" if opts["relative_to"] is not None else ""
    labels = [f"{opts['point']}{rel}.{opts['quantity'][0]}{'xy'[a]}" for a in axes]
    return Contribution(constraints=[PointwiseConstraint(
        "point", rows, lo, hi, at=opts["at"], labels=labels,
        unit="m" if opts["quantity"] == "position" else "m/s")])


point = Plugin(
    name="point",
    description="Position or velocity of a named point (or 'com') equal to or within values, at t=0, T or along the path",
    options={
        "point": Option("com", "a named point of the model, 'com' (whole body) or 'com:<link>'", kind="str"),
        "quantity": Option("position", "'position' or 'velocity'", kind="str", choices=("position", "velocity")),
        "coordinate": Option("both", "'x', 'y' or 'both'", kind="str", choices=("x", "y", "both")),
        "equal": Option(None, "value(s) to equal", unit="m or m/s", kind="floats"),
        "within": Option(None, "a pair [lower, upper]", unit="m or m/s", kind="pair"),
        "relative_to": Option(None, "another point: constrain the difference point - relative_to", kind="str"),
        "at": Option("initial", "'initial', 'final', 'path', 'all' or 'knots'", kind="str",
                     choices=("initial", "final", "path", "all", "knots")),
    },
    build=build_point,
)


def build_clearance(ctx, opts):
    names = opts["points"]
    if names == ["all"]:
        names = [f"distal:{link.name}" for link in ctx.model.links if link.parent is not None]
    rows = [ctx.point(n, "points")[0][1] for n in names]
    return Contribution(constraints=[PointwiseConstraint("y", rows, opts["height"], None, at=opts["at"], unit="m",
                                                         labels=names)])


ground_clearance = Plugin(
    name="ground-clearance",
    description="Listed points (default: every joint and tip) stay at y >= height along the path",
    options={
        "points": Option(["all"], "point names, or ['all'] for the distal point of every moving link", kind="names"),
        "height": Option(0.0, "the ground height", unit="m", kind="float"),
        "at": Option("path", "where: path, all, knots", kind="str", choices=("path", "all", "knots")),
    },
    build=build_clearance,
)
