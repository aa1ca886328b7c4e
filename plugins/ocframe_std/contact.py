"""Contacts: ``contact`` holds named points to the environment with the contact forces as
variables; ``unilateral-contact`` reads the root wrench of a fixed root (paper eq. 35).

``contact`` -- each listed point is held one of three ways:

* ``hold = "fixed"``: at ``position = [x, y]`` (or, without it, wherever it is at t = 0) and at
  rest; force (F_x, F_y) -- a hand on the bar, a foot that sticks to the floor;
* ``hold = "ground"``: on the ground line y = ``height``, at rest where it touches; force (F_x, F_y);
* ``hold = "normal"``: on the ground line in the normal direction only (it may slide), normal
  force F_y only -- the second support of a body another point of which is already held (the
  finger tip A0 beside the wrist O1). A second point of the same link held "ground" (or "fixed"
  where it starts) is held so too: the split of the tangential force between two points of one
  rigid link is statically indeterminate, and the first point listed takes all of it.

The forces enter the equations of motion as J_P(q)^T F. A component held at a given value is held
(``rest = "start"``, the default) at every point of the parameterization, its velocity and
acceleration at t = 0; a component held where it starts has its velocity held at every point and
its acceleration at t = 0 (holding more would repeat the same condition and break Ipopt's
constraint qualification). The position is held at the points only, and the point's height is not
linear in q, so the velocity at the phase's end is free in effect: a stance that ends in a
take-off may leave with its point already moving (the back tuck's feet left at 4 m/s so).
``rest = "both"`` holds the components held at a value by their position and velocity at the knots
(a collocation's element ends: the phase's last point among them) instead: as many conditions,
the same ones for a point that moves linearly with q, and the point exactly at rest at every
element end. (The velocity at the end added to the default's rows would nearly repeat them, the
constraints' gradients nearly dependent.) ``release = true`` makes the contact's forces zero at the phase's end (it
lets go as the normal force reaches zero), ``release = ["heel"]`` those of the points named only
(a heel that leaves the floor while the toe pushes on). ``unilateral`` bounds every normal force
F_y >= 0; ``friction = f`` bounds the resultant tangential force of the contact by the resultant
normal force, |sum F_x| <= f sum F_y (one friction cone for the body the points belong to). At
the release these bounds are left out where the zero forces already decide them (the released
points' normal bounds, and the cone when every point is released). Columns ``F_x_<point>``,
``F_y_<point>`` go to trajectory.csv.

``unilateral-contact`` (root wrench, fixed root):

Two support points on the root link share the vertical load: N_1 + N_2 = F_y and
(x_1 - x_O) N_1 + (x_2 - x_O) N_2 = M_z, with (F_x, F_y, M_z) the root wrench about the root joint
O. Constraints: N_1 >= 0, N_2 >= 0 and |F_x| <= f (N_1 + N_2).
"""
from __future__ import annotations

import numpy as np

from ocframe.plugin import REQUIRED, Auxiliary, Contribution, Option, Plugin, PointwiseConstraint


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


_HOLDS = ("fixed", "ground", "normal")


def _released(ctx, opts, spec):
    """The points whose forces are zero at the phase's end: all (release = true), none, or a list."""
    value = opts["release"]
    if isinstance(value, bool):
        return list(spec) if value else []
    if isinstance(value, str):
        value = [value]
    if not (isinstance(value, list) and all(isinstance(v, str) for v in value)):
        raise ctx.error("release", f"expected true, false or a list of the contact's points, given {value!r}")
    unknown = [v for v in value if v not in spec]
    if unknown:
        raise ctx.error("release", f"{unknown[0]!r} is not one of the contact's points ({', '.join(spec)})")
    return value


def build_contact(ctx, opts):
    spec = opts["points"]
    if not spec:
        raise ctx.error("points", 'expected at least one point, e.g. points = { O1 = { hold = "fixed" } }')
    held = []  # (position, velocity, acceleration) of one held component, its target or None, its label
    syms, labels, normals, tangentials = [], [], [], []
    gen = [0] * len(ctx.q)
    forces = []
    sliding_held = set()  # links one point of which already stops them sliding
    for name, table in spec.items():
        hold, position, kinematics = _point_table(ctx, name, table)
        axes = (0, 1) if hold in ("fixed", "ground") else (1,)
        link = ctx.model.point_link(name)
        if 0 in axes and position is None and link is not None:
            # A second point of one rigid link held along the ground too: how the two share the
            # tangential force is statically indeterminate (and, the link flat, their velocity rows
            # are one row), so nothing decides the split and Ipopt lets it run away. Held in its
            # normal direction only, as hold = "normal" says; the first point takes the tangential force.
            if link in sliding_held:
                axes = (1,)
            sliding_held.add(link)
        target = {0: None, 1: None}
        if hold == "fixed" and position is not None:
            target = {0: float(position[0]), 1: float(position[1])}
        elif hold in ("ground", "normal"):
            target[1] = opts["height"]
        f = ctx.symbols(f"F_{name}_", len(axes))
        F = [0, 0]
        for a, s in zip(axes, f):
            F[a] = s
            labels.append(f"F_{'xy'[a]}_{name}")
            held.append((tuple(k[a] for k in kinematics), target[a], f"{name}.{'xy'[a]}"))
        syms += list(f)
        normals.append(F[1])
        if 0 in axes:
            tangentials.append(F[0])
        gen = [g + e for g, e in zip(gen, ctx.generalized_force(name, F, "points"))]
        forces.append({"point": name, "columns": [f"F_x_{name}" if 0 in axes else None, f"F_y_{name}"],
                       **({"ground": opts["height"]} if hold in ("ground", "normal") else {})})
    # "both" holds the knots' positions and velocities, which fix the point between them only where
    # the knots fix the motion (Hermite-Simpson); elsewhere (Radau) the position at every point, as
    # "start" holds it, keeps the point at rest at every collocated point, the phase's end included.
    cons = _hold_rows(held, opts["rest"] == "both" and ctx.knots_determine_motion)
    release = _released(ctx, opts, spec)
    if release:
        rel = [i for i, lab in enumerate(labels) if lab[len("F_x_"):] in release]
        cons.append(PointwiseConstraint("release", [syms[i] for i in rel], 0.0, 0.0, at="final",
                                        labels=[labels[i] for i in rel], unit="N"))
    cons += _force_bounds(ctx, opts, list(spec), release, normals, tangentials)
    cone = {"points": list(spec), "unilateral": bool(opts["unilateral"]), "friction": opts["friction"]}
    for f in forces:  # what the physics report checks the saved forces against
        f["cone"] = cone
    aux = [Auxiliary("force", tuple(syms), at="dynamics", labels=tuple(labels))]
    return Contribution(constraints=cons, auxiliaries=aux, generalized_force=gen, forces=forces)


def _point_table(ctx, name, table):
    """(hold, position or None, (position, velocity, acceleration) of the point) from its table."""
    if isinstance(table, str):
        table = {"hold": table}
    if not isinstance(table, dict):
        raise ctx.error(f"points.{name}", f'expected a table {{ hold = "fixed" | "ground" | "normal", '
                                          f'position = [x, y] }}, given {table!r}')
    unknown = sorted(set(table) - {"hold", "position"})
    if unknown:
        raise ctx.error(f"points.{name}", f"unknown key {unknown[0]!r}; the keys are hold and position")
    hold = table.get("hold", "fixed")
    if hold not in _HOLDS:
        raise ctx.error(f"points.{name}.hold", f"expected one of {', '.join(_HOLDS)}, given {hold!r}")
    pos, vel, acc = ctx.point(name, "points")
    if not (pos.free_symbols & set(ctx.q)):
        raise ctx.error("points", f"point {name!r} does not move (it lies on a fixed root): a fixed "
                                  "root's contact is the unilateral-contact plugin")
    position = table.get("position")
    if position is not None:
        if hold != "fixed":
            raise ctx.error(f"points.{name}.position", f"is for hold = \"fixed\"; hold = {hold!r} "
                                                       "puts the point on the ground line (option height)")
        if not (isinstance(position, list) and len(position) == 2
                and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in position)):
            raise ctx.error(f"points.{name}.position", f"expected [x, y] in m, given {position!r}")
    return hold, position, (pos, vel, acc)


def _hold_rows(held, both):
    """The equalities that hold the components: at a value by its position, where they start by
    their velocity; the acceleration at t = 0 for all."""
    given = [h for h in held if h[1] is not None]  # held at a value: its position
    free = [h for h in held if h[1] is None]  # held where it starts: its velocity
    cons = []
    if given:
        # rest = "start": the position at every point, the velocity at t = 0. rest = "both": the
        # position and the velocity at the knots (a collocation's element ends), the last one
        # included. Both hold two conditions per element, and for a point that moves linearly
        # with q they are the same conditions; the velocity at the end added to the first would
        # nearly repeat them (Ipopt's constraint qualification).
        targets = [t for _, t, _ in given]
        cons.append(PointwiseConstraint("position", [k[0] for k, _, _ in given], targets, targets,
                                        at="knots" if both else "dynamics", labels=[lab for *_, lab in given]))
    if free:
        cons.append(PointwiseConstraint("rest", [k[1] for k, _, _ in free], 0.0, 0.0, at="dynamics",
                                        labels=[lab for *_, lab in free]))
    if given:
        cons.append(PointwiseConstraint("velocity" if both else "velocity0", [k[1] for k, _, _ in given], 0.0, 0.0,
                                        at="knots" if both else "initial", labels=[lab for *_, lab in given]))
    cons.append(PointwiseConstraint("acceleration0", [k[2] for k, _, _ in held], 0.0, 0.0,
                                    at="initial", labels=[lab for *_, lab in held]))
    return cons


def _force_bounds(ctx, opts, names, release, normals, tangentials):
    """The unilateral bounds F_y >= 0 and the friction cone, as the options ask."""
    cons = []
    # At the release these bounds are decided by the forces' zeros: they are left out there
    # (held twice they would make the constraints' gradients dependent).
    if opts["unilateral"]:
        for kept, part in ((True, [n for n in names if n not in release]), (False, [n for n in names if n in release])):
            if part:
                cons.append(PointwiseConstraint("normal" if kept else "normal_released",
                                                [normals[names.index(n)] for n in part], 0.0, None, at=opts["at"],
                                                labels=[f"F_y_{n}" for n in part], unit="N",
                                                except_at="" if kept else "final"))
    if opts["friction"] is not None:
        fr = opts["friction"]
        if fr < 0:
            raise ctx.error("friction", f"expected a coefficient >= 0, given {fr}")
        N, T = sum(normals), sum(tangentials)
        cons.append(PointwiseConstraint("friction", [fr * N - T, fr * N + T], 0.0, None, at=opts["at"],
                                        labels=["friction+", "friction-"], unit="N",
                                        except_at="final" if set(release) == set(names) else ""))
    return cons


contact = Plugin(
    name="contact",
    description="Named points held to the environment (fixed, on the ground), contact forces as variables",
    options={
        "points": Option(REQUIRED, 'table point = { hold = "fixed" | "ground" | "normal", position = [x, y] }',
                         kind="table"),
        "unilateral": Option(False, "normal forces F_y >= 0 (the point may only push on the ground)", kind="bool"),
        "friction": Option(None, "Coulomb coefficient f: |sum F_x| <= f sum F_y (none: no bound)", kind="float"),
        "height": Option(0.0, "height of the ground line for hold = ground and normal", unit="m", kind="float"),
        "at": Option("path", "where the unilateral and friction bounds apply: path, all, knots",
                     kind="str", choices=("path", "all", "knots")),
        "rest": Option("start", "how the points held at a value are held: 'start' (their position at every point, "
                       "their velocity at t = 0), or 'both' (position and velocity at the knots, the end "
                       "included: a stance that ends in a take-off or a release, whose points must leave at "
                       "rest)", kind="str", choices=("start", "both")),
        "release": Option(False, "the contact forces are zero at the end (a take-off, a release: the contact "
                          "lets go smoothly): true (all its points), or a list of its points (a heel that "
                          "leaves the floor while the toe stays)", kind="any"),
    },
    build=build_contact,
)


def forces(Fx, Fy, Mz, xs):
    """(N_1, N_2, T_x) from the root wrench; works on SymPy and NumPy alike."""
    x1, x2 = xs
    n2 = (Mz - x1 * Fy) / (x2 - x1)
    return Fy - n2, n2, Fx


def build(ctx, opts):
    if ctx.model.floating:
        raise ctx.error("supports", "the root floats: hold its contact points with the contact plugin "
                                    "(plugin = \"contact\") instead")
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

    return Contribution(constraints=[PointwiseConstraint("contact", rows, 0.0, None, at=opts["at"], labels=labels,
                                                         unit="N")],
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
