"""Minimum time: J_T = integral of 1 dt = T, for a problem whose duration is free."""
from __future__ import annotations

from ocframe.plugin import Contribution, Integral, Option, Plugin


def build(ctx, opts):
    if ctx.duration_bounds is None:
        raise ctx.error("weight", "the duration is fixed, so T is a constant: give the problem a free "
                                  "duration = { guess = <s>, lower = <s>, upper = <s> }")
    return Contribution(terms=[Integral("J_T", 1, coefficient=opts["weight"])])


plugin = Plugin(
    name="minimum-time",
    description="Minimum time: J_T = T, the free duration (weight * T)",
    options={"weight": Option(1.0, "weight of T in the objective", unit="1/s", kind="float")},
    build=build,
)
