"""Tracking: J_track = integral of sum_c w_c (y_c(t) - r_c(t))^2 dt, a recorded movement followed.

The record is a CSV file: a time column and one column per tracked quantity, at any sampling
(not necessarily uniform). ``q_<joint>`` is a joint coordinate (radians, or degrees with
``unit = "deg"``), ``x_<point>`` and ``y_<point>`` a point's position in metres (a named point of
the model, ``com``, ``com:<link>``, ``distal:<link>``, ...). ocframe's own trajectory.csv has this
form, so a saved solution can be tracked as it is (choose its ``q_*`` columns with ``columns``).

The record may also be an OpenSim motion, a ``.mot`` or ``.sto`` file (read by ``read_record``: a
header closed by ``endheader``, then tab-separated columns, the first ``time``). Its columns are
OpenSim's coordinate names; ``columns = { knee_angle_r = "knee_l", ... }`` maps them onto the
model's joints (a value is a joint's name, or ``q_<joint>``, ``x_<point>``, ``y_<point>``), a column
named as a joint needs no mapping, and its header's ``inDegrees`` says the angles' unit (``unit``
is for CSV files). The same table maps a CSV's columns.

Between samples the record is interpolated linearly. Compiled expressions see time only as the
symbol ``t``, so the interpolant is written in closed form, A + B t + sum_k c_k |t - t_k|: it
equals numpy.interp at every point, and as a function of the parameter t alone it adds nothing
to the derivatives.

``with = { plugin = "mixed", alpha = 0.01 }`` adds another cost's terms, times ``with_weight``:
J = J_track + with_weight * J_other, the composition that docs/tracking.md sweeps over alpha.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import sympy as sp

from ocframe.plugin import (
    REQUIRED,
    Contribution,
    Integral,
    OcframeError,
    Option,
    Plugin,
    check_options,
    hinge_interpolant,
    load_plugin,
    read_record,
)


def _quantities(ctx, columns, mapping, where):
    """Per column: (expression of the pointwise symbols, numeric function of a trajectory, angular).
    A column is the quantity ``mapping`` maps it to, else its own name: ``q_<joint>``, ``x_<point>``,
    ``y_<point>``, or a joint's bare name (an OpenSim coordinate's)."""
    out = {}
    for col in columns:
        quantity = mapping.get(col, col)
        kind, _, name = quantity.partition("_")
        if kind == "q" and name in ctx.joint_names:
            j = ctx.joint_names.index(name)
        elif quantity in ctx.joint_names:
            j = ctx.joint_names.index(quantity)
        elif kind in ("x", "y") and name:
            try:
                pos = ctx.model.sym_point(name)[0]
            except (KeyError, OcframeError, ValueError):
                raise _no_quantity(ctx, where, col, quantity) from None
            k = "xy".index(kind)
            f = sp.lambdify(ctx.q, pos[k], "numpy")
            out[col] = (pos[k], lambda traj, f=f: np.broadcast_to(f(*np.asarray(traj["q"]).T),
                                                                   (len(traj["t"]),)), False)
            continue
        else:
            raise _no_quantity(ctx, where, col, quantity)
        out[col] = (ctx.q[j], lambda traj, j=j: np.asarray(traj["q"])[:, j], ctx.model.angular[j])
    return out


def _no_quantity(ctx, where, col, quantity):
    mapped = f" (mapped to {quantity!r})" if quantity != col else ""
    return OcframeError(f"tracking: file {where}, column {col!r}{mapped} names no joint or point; name columns "
                        f"q_<joint> (joints: {', '.join(ctx.joint_names)}) or x_<point>, y_<point> "
                        f"(points: {', '.join(list(ctx.model.point_names) + ['com'])}), map them with "
                        f"columns = {{ {col} = \"<joint>\" }}, or leave it out of option 'columns'")


def _columns_option(ctx, value):
    """Option 'columns' as (the file's columns to read or None for all, {file column: quantity})."""
    if value is None:
        return None, {}
    if isinstance(value, str):
        value = [value]
    if isinstance(value, list) and all(isinstance(v, str) for v in value):
        return value, {}
    if isinstance(value, dict) and value and all(isinstance(v, str) for v in value.values()):
        return list(value), dict(value)
    raise ctx.error("columns", f"expected a list of the file's columns, [\"q_knee\", ...], or a table mapping them "
                               f"to the model's joints or points, {{ knee_angle_r = \"knee\", ... }}; given {value!r}")


def build(ctx, opts):
    if ctx.duration_bounds is not None:
        raise ctx.error("file", "a record has its own time line, so tracking needs a fixed duration: give the "
                                "problem duration = <s> (the record's length)")
    path, mapping, times, data, degrees = _record(ctx, opts)
    quantities = _quantities(ctx, list(data), mapping, path)
    weights = weights_option(ctx, opts["weights"], data)
    scale = [math.pi / 180 if (degrees and angular) else 1.0 for _, _, angular in quantities.values()]
    record = {c: data[c] * f for c, f in zip(data, scale)}
    integrand = sum(weights[c] * (expr - hinge_interpolant(ctx.t, times, record[c])) ** 2
                    for c, (expr, _, _) in quantities.items() if weights[c] != 0.0)
    terms = [Integral("J_track", integrand)]
    report = _report(quantities, times, record, weights)
    contrib, other_report = with_other(ctx, opts, terms)
    contrib.report = all_reports([report] + ([other_report] if other_report is not None else []))
    return contrib


def _record(ctx, opts):
    """The record read and checked: (its path, {file column: quantity}, its times, {column:
    values}, whether its angles are in degrees)."""
    path = problem_path(ctx, opts["file"])
    wanted, mapping = _columns_option(ctx, opts["columns"])
    header = {}
    times, data = read_record(path, opts["time"], wanted, who="tracking", header=header, fixes={
        "file": "give the recorded movement's CSV (or OpenSim .mot, .sto) as file = \"...\" (relative to the "
                "problem file)",
        "time": "name it in the header or set time = \"<column>\"",
        "column": "fix option 'columns' or the file's header"})
    opensim = "inDegrees" in header
    time_column = "time" if opensim else opts["time"]
    if opensim and opts["unit"] == "deg" and not header["inDegrees"]:
        raise ctx.error("unit", f"\"deg\", but {path} says inDegrees=no; an OpenSim file's header gives its "
                                "unit: drop option 'unit' or fix the header")
    degrees = header["inDegrees"] if opensim else opts["unit"] == "deg"
    T, tol = ctx.duration, 1e-9 * max(1.0, ctx.duration)
    if times[0] > tol or times[-1] < T - tol or times[0] < -tol or times[-1] > T + tol:
        raise OcframeError(f"tracking: file {path}, column {time_column!r}: the samples span "
                           f"[{times[0]:g}, {times[-1]:g}] s but the horizon is [0, {T:g}] s; the record must start "
                           "at 0 and end at the duration: shift or trim its times, or set the problem's duration")
    return path, mapping, times, data, degrees


def weights_option(ctx, given, tracked, what="column"):
    """Option 'weights' checked: w_c per tracked column (or marker: ``what``), 1 where not given."""
    given = given or {}
    for name in given:
        if name not in tracked:
            raise ctx.error("weights", f"{name!r} is not a tracked {what} (they are {', '.join(tracked)}); "
                                       f"give weights = {{ <{what}> = <number> }} for tracked {what}s")
    weights = {}
    for c in tracked:
        w = given.get(c, 1.0)
        if isinstance(w, bool) or not isinstance(w, (int, float)) or not math.isfinite(w) or w < 0:
            raise ctx.error("weights", f"{c} = {w!r}: expected a number >= 0")
        weights[c] = float(w)
    return weights


def _report(quantities, times, record, weights):
    def report(sol, traj):
        # The distance on the solution's dense grid, by numpy's own interpolation of the record.
        t = np.asarray(traj["t"])
        out = {}
        for c, (_, value, _) in quantities.items():
            out[f"rms_{c}"] = float(np.sqrt(np.mean((value(traj) - np.interp(t, times, record[c])) ** 2)))
        sq = sum(weights[c] * (value(traj) - np.interp(t, times, record[c])) ** 2
                 for c, (_, value, _) in quantities.items())
        out["track_rms"] = float(np.sqrt(np.trapezoid(sq, t) / (t[-1] - t[0]) / max(sum(weights.values()), 1e-300)))
        return out

    return report


def problem_path(ctx, file):
    """A file named in the problem file: relative to the problem file's folder."""
    path = Path(file)
    return path if path.is_absolute() else Path(getattr(ctx, "problem_dir", ".")) / path


def with_other(ctx, opts, terms, itself="list every column in one record"):
    """Option 'with': the criterion's terms and the other cost's (times with_weight) as one
    Contribution, and the other cost's report (None: none). ``ctx.plugin`` names the criterion
    (tracking, marker-tracking); ``itself`` is the fix when 'with' names it again."""
    who = ctx.plugin
    if opts["with_weight"] < 0:
        raise ctx.error("with_weight", f"expected a weight >= 0, given {opts['with_weight']}")
    other = opts["with"]
    if not other or opts["with_weight"] == 0.0:  # at weight 0 an energetic term's slacks would float free
        return Contribution(terms=terms), None
    other = dict(other)
    name = other.pop("plugin", None)
    if not isinstance(name, str):
        raise ctx.error("with", "expected a table naming the other cost, e.g. "
                                "with = { plugin = \"mixed\", alpha = 0.01 }")
    if name == who:
        raise ctx.error("with", f"{who} cannot be composed with itself; {itself}")
    plugin = load_plugin("costs", name)
    ctx.plugin = name  # its errors name it, not the criterion
    try:
        o = plugin.build(ctx, check_options(plugin, other, f"{who}, option 'with' ({name})"))
    finally:
        ctx.plugin = who
    for term in o.terms:
        term.coefficient *= opts["with_weight"]
    return Contribution(terms=terms + o.terms, constraints=o.constraints, auxiliaries=o.auxiliaries), o.report


def all_reports(reports):
    def report(sol, traj):
        out = {}
        for r in reports:
            out.update(r(sol, traj))
        return out

    return report


plugin = Plugin(
    name="tracking",
    description="Tracking: J_track = integral sum w_c (y_c - recorded_c)^2 dt of a CSV or OpenSim .mot/.sto "
                "record (joints, points)",
    options={
        "file": Option(REQUIRED, "the recorded movement: a CSV file (relative to the problem file) with a time "
                             "column and columns q_<joint>, x_<point>, y_<point>, or an OpenSim .mot or .sto "
                             "file", kind="str"),
        "columns": Option(None, "the columns to track (default: every column but the time), or a table mapping "
                                "them to the model: { knee_angle_r = \"knee\" } (a joint, q_<joint>, x_<point>)",
                          kind="any"),
        "time": Option("t", "name of the time column, in seconds", kind="str"),
        "unit": Option("rad", "unit of a CSV's q_<joint> columns' angles (an OpenSim file's inDegrees gives its "
                              "own)", kind="str", choices=("rad", "deg")),
        "weights": Option(None, "w_c per column, { <column> = <number> } (default 1; 1/rad^2 or 1/m^2)",
                          kind="table"),
        "with": Option(None, "another cost added to J_track, { plugin = \"<cost>\", <its options> }", kind="table"),
        "with_weight": Option(1.0, "weight of the other cost: J = J_track + with_weight * J_other", kind="float"),
    },
    build=build,
)
