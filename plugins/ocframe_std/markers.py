"""Marker tracking: named model points follow the markers of a C3D file (motion capture).

J_markers = integral of sum_m w_m k_m(t) |p_m(q(t)) - r_m(t)|^2 dt / integral of sum_m w_m k_m(t) dt

the weighted mean squared distance (m^2) between each model point p_m and its marker r_m over the
window, so that sqrt(J_markers) is an rms distance. The file is read with ezc3d: its markers
(POINT:LABELS), their positions in the file's unit (POINT:UNITS, converted to metres), frame k at
time (first frame + k) / frame rate. Two of its three axes, ``plane``, span the model's sagittal
plane: the first becomes the model's x (horizontal), the second its y (vertical), each with a sign
("-x": the model's x is the lab's -x); the third is dropped. ``offset`` is the lab position (in
the plane, metres) of the model's origin, subtracted from every marker.

``window = [t0, t1]`` picks the part of the trial the problem covers: the problem's time 0 is the
file's t0, and t1 - t0 must be the problem's duration. A sample is missing when its residual is
negative (the C3D convention for a marker the cameras lost) or a coordinate is NaN: a missing sample
carries no cost. Between samples the marker and its weight k_m (1 where it is seen, 0 where it is
missing) are interpolated linearly, in closed form in t as the tracking criterion does
(``hinge_interpolant``), so the integral is taken by the parameterization's own quadrature and no
missing value, NaN, reaches the NLP.

``with`` and ``with_weight`` add another cost, as for ``tracking``.
"""
from __future__ import annotations

import numpy as np
import sympy as sp

from ocframe.plugin import REQUIRED, Integral, OcframeError, Option, Plugin, hinge_interpolant
from ocframe_std.tracking import all_reports, problem_path, weights_option, with_other

#: Metres per unit of POINT:UNITS.
UNITS = {"mm": 1e-3, "cm": 1e-2, "m": 1.0}
_PLANE_FIX = "expected two different C3D axes, each \"x\", \"y\" or \"z\" with an optional sign, e.g. [\"y\", \"z\"] or [\"-x\", \"z\"]"


def plane_axes(plane):
    """The ``plane`` option as ((axis index, sign) of the model's x, (axis index, sign) of its y),
    or None if it is not two different axes among x, y, z, each signed or not."""
    if not isinstance(plane, (list, tuple)) or len(plane) != 2:
        return None
    out = []
    for a in plane:
        if not isinstance(a, str):
            return None
        a = a.strip().lower()
        sign = -1.0 if a.startswith("-") else 1.0
        a = a[1:] if a[:1] in ("+", "-") else a
        if a not in ("x", "y", "z"):
            return None
        out.append(("xyz".index(a), sign))
    return tuple(out) if out[0][0] != out[1][0] else None


def to_plane(xyz, axes):
    """Positions (..., 3) in the lab's axes as (..., 2) in the model's plane."""
    xyz = np.asarray(xyz, float)
    return np.stack([s * xyz[..., k] for k, s in axes], axis=-1)


def read_c3d(path, *, units=None, who="marker-tracking"):
    """(times, labels, positions, unit) of the markers of the C3D file at ``path``: positions an
    array (frames, markers, 3) in metres, NaN where the sample is missing (residual < 0 or a NaN
    coordinate); unit the file's POINT:UNITS, or ``units`` ("mm", "cm", "m") when given instead.
    Faults raise one OcframeError line starting ``who: file <path>``."""
    import ezc3d  # only a problem that tracks markers pays for it

    where = f"{who}: file {path}"
    if not path.is_file():
        raise OcframeError(f"{where} does not exist; give the trial's C3D file as file = \"...\" (relative to the "
                           "problem file)")
    try:
        c3d = ezc3d.c3d(str(path))
    except (OSError, RuntimeError, ValueError) as exc:
        raise OcframeError(f"{where} is not a C3D file ezc3d reads ({exc}); give a C3D file") from None
    point = c3d["parameters"]["POINT"]
    # a file of more than 255 markers goes on in LABELS2, LABELS3, ... (the C3D standard's limit)
    labels = [str(s).strip() for key in ["LABELS"] + [f"LABELS{k}" for k in range(2, 100)] if key in point
              for s in point[key]["value"]]
    pts = np.asarray(c3d["data"]["points"], float)
    rate = float(c3d["header"]["points"]["frame_rate"])
    if not labels or pts.ndim != 3 or pts.shape[2] < 2 or not rate > 0:
        raise OcframeError(f"{where} has {len(labels)} markers and {pts.shape[-1] if pts.ndim == 3 else 0} frames "
                           f"at {rate:g} Hz; a trial to track needs markers, 2 frames or more and a frame rate")
    file_unit = str(point["UNITS"]["value"][0]).strip() if "UNITS" in point and point["UNITS"]["value"] else ""
    unit = units or file_unit
    if unit.lower() not in UNITS:
        raise OcframeError(f"{where}: its POINT:UNITS is {file_unit!r}, not one of {', '.join(UNITS)}; give the "
                           "markers' unit as units = \"mm\" (or \"cm\", \"m\")")
    xyz = np.transpose(pts[:3], (2, 1, 0)) * UNITS[unit.lower()]  # (frames, markers, 3)
    residuals = np.asarray(c3d["data"]["meta_points"]["residuals"], float)
    if residuals.shape == (1,) + pts.shape[1:]:
        xyz[residuals[0].T < 0] = np.nan
    xyz[np.isnan(xyz).any(axis=-1)] = np.nan
    first = int(c3d["header"]["points"]["first_frame"])
    times = (first + np.arange(xyz.shape[0])) / rate
    return times, labels[:xyz.shape[1]], xyz, unit


def window_frames(times, window, duration, *, who="marker-tracking", where=""):
    """(t0, the frames' slice): the frames that cover ``window`` ([t0, t1] seconds of the file, None:
    the whole file), with a frame either side of an edge that falls between two frames."""
    tol = 1e-9 * max(1.0, abs(times[-1]))
    t0, t1 = (times[0], times[-1]) if window is None else window
    if t0 < times[0] - tol or t1 > times[-1] + tol:
        raise OcframeError(f"plugin {who!r}, option 'window': [{t0:g}, {t1:g}] s is outside {where}'s time range "
                           f"[{times[0]:g}, {times[-1]:g}] s; give window = [t0, t1] within it")
    T = duration
    if abs((t1 - t0) - T) > 1e-9 * max(1.0, T):
        raise OcframeError(f"plugin {who!r}, option 'window': [{t0:g}, {t1:g}] s lasts {t1 - t0:g} s but the problem's duration "
                           f"is {T:g} s; give window = [{t0:g}, {t0 + T:g}] or set duration = {t1 - t0:g}")
    lo = max(int(np.searchsorted(times, t0 + tol, side="right")) - 1, 0)
    hi = min(int(np.searchsorted(times, t1 - tol, side="left")) + 1, len(times))
    return t0, slice(lo, hi)


def _markers_option(ctx, value, labels, path):
    """Option 'markers' checked: {marker label: model point}, every label one of the file's."""
    if not isinstance(value, dict) or not value or not all(isinstance(v, str) for v in value.values()):
        raise ctx.error("markers", f"expected a table of the file's markers and the model's points they are, "
                                   f"{{ RTOE = \"toe\", ... }}; given {value!r}")
    for label in value:
        if label not in labels:
            raise ctx.error("markers", f"{path} has no marker {label!r}; its markers are {', '.join(labels)}: "
                                       "fix the label or the file")
    return dict(value)


def _offset(ctx, value):
    if isinstance(value, float):
        value = [value, value]
    if len(value) != 2:
        raise ctx.error("offset", f"expected [x, y], the model origin's position in the plane in metres; given {value!r}")
    return np.asarray(value, float)


def samples(ctx, opts):
    """The markers of the problem's window: (the C3D path, {label: point}, times from 0 (frames,),
    {label: plane positions (frames, 2), NaN where missing})."""
    path = problem_path(ctx, opts["file"])
    axes = plane_axes(opts["plane"])
    if axes is None:
        raise ctx.error("plane", f"{_PLANE_FIX}; given {opts['plane']!r}")
    times, labels, xyz, _ = read_c3d(path, units=opts["units"])
    markers = _markers_option(ctx, opts["markers"], labels, path)
    t0, frames = window_frames(times, opts["window"], ctx.duration, where=str(path))
    offset = _offset(ctx, opts["offset"])
    data = {m: to_plane(xyz[frames, labels.index(m)], axes) - offset for m in markers}
    for m, xy in data.items():
        if np.isnan(xy[:, 0]).all():
            raise ctx.error("markers", f"marker {m!r} of {path} is missing in every frame of the window; leave it "
                                       "out or choose another window")
    return path, markers, times[frames] - t0, data


def _interpolants(t, times, xy):
    """(k(t), r_x(t), r_y(t)): the seen-weight and the marker, linear between its frames; the
    marker through its seen frames only, so a missing frame's NaN never enters an expression."""
    seen = ~np.isnan(xy[:, 0])
    ts, rs = times[seen], xy[seen]
    # held before its first and after its last seen frame, as numpy.interp (the report's) holds it
    if ts[0] > times[0]:
        ts, rs = np.r_[times[0], ts], np.vstack([rs[:1], rs])
    if ts[-1] < times[-1]:
        ts, rs = np.r_[ts, times[-1]], np.vstack([rs, rs[-1:]])
    k = hinge_interpolant(t, times, seen.astype(float))
    return k, hinge_interpolant(t, ts, rs[:, 0]), hinge_interpolant(t, ts, rs[:, 1])


def seen_weight(t, times, xy):
    """k(t) at the times t (numpy): 1 where the marker is seen, 0 where missing, linear between."""
    return np.interp(t, times, (~np.isnan(xy[:, 0])).astype(float))


def _denominator(T, times, data, weights):
    """integral over [0, T] of sum_m w_m k_m(t) dt, exact (k_m is linear between frames)."""
    grid = np.unique(np.concatenate([[0.0, T], times[(times > 0) & (times < T)]]))
    return float(sum(weights[m] * np.trapezoid(seen_weight(grid, times, xy), grid) for m, xy in data.items()))


def build(ctx, opts):
    if ctx.duration_bounds is not None:
        raise ctx.error("window", "a trial has its own time line, so marker tracking needs a fixed duration: give "
                                  "the problem duration = <s> (the window's length)")
    path, markers, times, data = samples(ctx, opts)
    weights = weights_option(ctx, opts["weights"], markers, what="marker")
    if not any(weights.values()):
        raise ctx.error("weights", "every marker has weight 0; give one marker a weight > 0")
    points = {m: ctx.point(p, f"markers.{m}")[0] for m, p in markers.items()}
    # normalized in the integrand, not by the term's coefficient, so that the J_markers reported is
    # the mean squared distance itself
    scale = 1.0 / _denominator(ctx.duration, times, data, weights)
    integrand = 0
    for m, xy in data.items():
        if weights[m] == 0.0:
            continue
        k, rx, ry = _interpolants(ctx.t, times, xy)
        integrand += weights[m] * scale * k * ((points[m][0] - rx) ** 2 + (points[m][1] - ry) ** 2)
    terms = [Integral("J_markers", integrand)]
    contrib, other_report = with_other(ctx, opts, terms, itself="list every marker in one table 'markers'")
    contrib.report = all_reports([_report(ctx, points, times, data, weights)]
                                 + ([other_report] if other_report is not None else []))
    return contrib


def _report(ctx, points, times, data, weights):
    where = {m: sp.lambdify(ctx.q, list(p), "numpy") for m, p in points.items()}

    def report(sol, traj):
        # The distances on the solution's dense grid, by numpy's own interpolation of the markers.
        t, q = np.asarray(traj["t"]), np.asarray(traj["q"])
        out, num, den = {}, 0.0, 0.0
        for m, xy in data.items():
            p = np.stack([np.broadcast_to(c, t.shape) for c in where[m](*q.T)], axis=-1)
            seen = ~np.isnan(xy[:, 0])
            r = np.stack([np.interp(t, times[seen], xy[seen, a]) for a in (0, 1)], axis=-1)
            k = seen_weight(t, times, xy)
            d2 = np.sum((p - r) ** 2, axis=-1)
            out[f"rms_{m}"] = float(np.sqrt(np.trapezoid(k * d2, t) / max(np.trapezoid(k, t), 1e-300)))
            num += weights[m] * np.trapezoid(k * d2, t)
            den += weights[m] * np.trapezoid(k, t)
        out["marker_rms"] = float(np.sqrt(num / max(den, 1e-300)))
        return out

    return report


plugin = Plugin(
    name="marker-tracking",
    description="Marker tracking: J_markers = weighted mean squared distance of model points to the markers of a "
                "C3D file (a sagittal plane, a time window, missing samples skipped)",
    options={
        "file": Option(REQUIRED, "the trial: a C3D file (relative to the problem file)", kind="str"),
        "markers": Option(REQUIRED, "the markers tracked and the model points they are: { RTOE = \"A6\", RSHO = "
                                    "\"distal:arm\", ... } (a named point, com, distal:<link>, ...)", kind="table"),
        "plane": Option(REQUIRED, "the two C3D axes that become the model's x (horizontal) and y (vertical), each "
                                  "signed or not: [\"y\", \"z\"], [\"-x\", \"z\"]", kind="names"),
        "window": Option(None, "[t0, t1], the part of the trial tracked, in the file's time (s); the problem's t = 0 "
                               "is t0 and t1 - t0 its duration (default: the whole file)", unit="s", kind="pair"),
        "offset": Option([0.0, 0.0], "the model origin's position in the plane (after the mapping), subtracted "
                                     "from the markers", unit="m", kind="floats"),
        "units": Option(None, "the markers' unit if not the file's POINT:UNITS", kind="str", choices=tuple(UNITS)),
        "weights": Option(None, "w_m per marker, { <marker> = <number> } (default 1)", kind="table"),
        "with": Option(None, "another cost added to J_markers, { plugin = \"<cost>\", <its options> }", kind="table"),
        "with_weight": Option(1.0, "weight of the other cost: J = J_markers + with_weight * J_other", kind="float"),
    },
    build=build,
)
