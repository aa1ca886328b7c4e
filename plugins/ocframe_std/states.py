"""Joint states at t = 0 (``initial-state``) and t = T (``final-state``): values, velocities and
accelerations fixed per joint, or bounded. Omitted quantities are free."""
from __future__ import annotations

from ocframe.plugin import Contribution, Option, Plugin, PointwiseConstraint


def _build(at):
    def build(ctx, opts):
        scales = ctx.angle_scale(opts["unit"])
        names = list(ctx.joint_names) if opts["joints"] is None else opts["joints"]
        idx = [ctx.joint(name, "joints") for name in names]
        n = len(idx)
        out = []
        for key, syms in (("q", ctx.q), ("qd", ctx.qd), ("qdd", ctx.qdd)):
            v = opts[key]
            if v is None:
                continue
            vals = [v] * n if isinstance(v, float) else v
            if len(vals) != n:
                raise ctx.error(key, f"expected a number or {n} numbers (one per coordinate of 'joints': "
                                     f"{', '.join(names)}), given {len(vals)}")
            vals = [x * scales[j] for x, j in zip(vals, idx)]
            out.append(PointwiseConstraint(key, [syms[j] for j in idx], vals, vals, at=at, labels=names))
        for key, syms in (("q_range", ctx.q), ("qd_range", ctx.qd)):
            rows, lo, hi, labels = [], [], [], []
            for name, (a, b) in opts[key].items():
                j = ctx.joint(name, key)
                rows.append(syms[j])
                lo.append(a * scales[j])
                hi.append(b * scales[j])
                labels.append(name)
            if rows:
                out.append(PointwiseConstraint(key, rows, lo, hi, at=at, labels=labels))
        if not out:
            raise ctx.error("q", "nothing to impose: give q, qd, qdd, q_range or qd_range")
        return Contribution(constraints=out)

    return build


#: The values' unit follows the option ``unit`` (a floating root's root_x, root_y: m).
_IN_UNIT = 'rad{0} (deg{0} with unit = "deg")'


def _options(when):
    return {
        "q": Option(None, f"joint values at {when} (number or one per joint)", unit=_IN_UNIT.format(""),
                    kind="floats"),
        "qd": Option(None, f"joint velocities at {when}", unit=_IN_UNIT.format("/s"), kind="floats"),
        "qdd": Option(None, f"joint accelerations at {when}", unit=_IN_UNIT.format("/s^2"), kind="floats"),
        "q_range": Option({}, f"table joint = [lower, upper] at {when}", kind="pairs"),
        "qd_range": Option({}, f"table joint = [lower, upper] of velocities at {when}", kind="pairs"),
        "joints": Option(None, "the coordinates q, qd, qdd list values for (default: all of q, in order)",
                         kind="names"),
        "unit": Option("rad", "unit of the angles: 'rad' or 'deg' (a floating root's root_x, root_y: always m)",
                       kind="str", choices=("rad", "deg")),
    }


initial_state = Plugin("initial-state", "Joint values, velocities, accelerations fixed or bounded at t = 0",
                       _options("t = 0"), build=_build("initial"))
final_state = Plugin("final-state", "Joint values, velocities, accelerations fixed or bounded at t = T "
                     "(the handstand: q(T) = q_T, q'(T) = 0, q''(T) = 0)", _options("t = T"), build=_build("final"))
