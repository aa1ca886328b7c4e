"""Unilateral contact of the root link with flat ground (paper eq. 35).

Two support points on the root link share the vertical load: N_1 + N_2 = F_y and
(x_1 - x_O) N_1 + (x_2 - x_O) N_2 = M_z, with (F_x, F_y, M_z) the root wrench about the root joint
O. Constraints: N_1 >= 0, N_2 >= 0 and |F_x| <= f (N_1 + N_2).
"""
from __future__ import annotations

import numpy as np

from ocframe.protocols import Contribution, Option, Plugin, PointwiseConstraint


def _supports(ctx, opts):
    names = opts["supports"]
    if len(names) != 2:
        raise ctx.error("supports", f"expected two point names on the root link, given {names!r}")
    xs = []
    root = ctx.model.root_position
    for name in names:
        pos = ctx.point(name, "supports")[0]
        if pos.free_symbols:
            raise ctx.error("supports", f"point {name!r} moves: the supports must lie on the root link")
        xs.append(float(pos[0]) - float(root[0]))
    if xs[0] == xs[1]:
        raise ctx.error("supports", f"the two supports {names} coincide")
    return names, xs


def forces(Fx, Fy, Mz, xs):
    """(N_1, N_2, T_x) from the root wrench; works on SymPy and NumPy alike."""
    x1, x2 = xs
    n2 = (Mz - x1 * Fy) / (x2 - x1)
    return Fy - n2, n2, Fx


def build(ctx, opts):
    names, xs = _supports(ctx, opts)
    Fx, Fy, Mz = ctx.root_wrench()
    n1, n2, tx = forces(Fx, Fy, Mz, xs)
    f = opts["friction"]
    rows = [n1, n2, f * (n1 + n2) - tx, f * (n1 + n2) + tx]
    labels = [f"N_{names[0]}", f"N_{names[1]}", "friction+", "friction-"]

    def columns(traj):
        w = np.asarray(traj["wrench"])
        a, b, c = forces(w[:, 0], w[:, 1], w[:, 2], xs)
        return {labels[0]: a, labels[1]: b, "T_x": c}

    return Contribution(constraints=[PointwiseConstraint("contact", rows, 0.0, None, at=opts["at"], labels=labels)],
                        columns=columns)


plugin = Plugin(
    name="unilateral-contact",
    description="Root link on flat ground: both normal forces >= 0, |T_x| <= f (N_1 + N_2) (paper eq. 35)",
    options={
        "supports": Option(["O1", "A0"], "the two support points (named points on the root link)", kind="names"),
        "friction": Option(0.6, "dry friction coefficient f", kind="float"),
        "at": Option("path", "where: path, all, knots", kind="str", choices=("path", "all", "knots")),
    },
    build=build,
)
