"""Sthenic (effort) cost, the paper's (8): J_s = 1/2 integral of sum_i zeta_i tau_i^2 dt."""
from __future__ import annotations

from ocframe.plugin import Contribution, Integral, OcframeError, Option, Plugin


def weights(ctx, opts):
    """zeta_i: given per joint, or normalized, zeta_i = S / taubar_i^2, taubar_i = max(|tau_min|, tau_max)."""
    return _zeta(opts, ctx.actuated_names, ctx.torque_limits, ctx.error)


def _zeta(opts, actuated, torque_limits, error):
    n = len(actuated)
    w = opts["weights"]
    if w == "normalized":
        if not torque_limits:
            raise error("weights", "'normalized' needs torque limits: add a torque-bounds constraint "
                                   "with lower and upper per joint, or give the weights as numbers")
        return [_normalized(opts["S"], *torque_limits[j]) for j in actuated]
    if isinstance(w, (int, float)) and not isinstance(w, bool):
        return [float(w)] * n
    if isinstance(w, list) and len(w) == n and all(isinstance(v, (int, float)) for v in w):
        return [float(v) for v in w]
    raise error("weights", f"expected \"normalized\", a number, or {n} numbers (one per actuated joint: "
                           f"{', '.join(actuated)}), given {w!r}")


def _normalized(S, lo, hi):
    """S / taubar^2; 0 for a joint whose bounds are both 0: its torque is fixed there (a joint made
    passive by its bounds), so its effort is no choice to weigh."""
    taubar = max(abs(lo), abs(hi))
    return S / taubar**2 if taubar > 0 else 0.0


def integrand(ctx, opts):
    return sum(z * tau**2 for z, tau in zip(weights(ctx, opts), ctx.tau)) / 2


def build(ctx, opts):
    return Contribution(terms=[Integral("J_s", integrand(ctx, opts))])


def pmp(opts, actuated, torque_limits):
    """xi = 0, c = zeta: the integrand is sum zeta_i tau_i^2 / 2."""
    return [0.0] * len(actuated), _zeta(opts, actuated, torque_limits, _option_error)


def _option_error(option, message):
    return OcframeError(f"plugin 'sthenic', option {option!r}: {message}")


plugin = Plugin(
    name="sthenic",
    description="Effort: J_s = 1/2 integral sum zeta_i tau_i^2 dt (paper eq. 8)",
    options={
        "weights": Option("normalized", "zeta_i per joint (list or number), or \"normalized\": "
                          "zeta_i = S / max(|tau_min|, tau_max)^2 from the torque-bounds constraint"),
        "S": Option(20.0, "scale of the normalized weights", unit="1/s", kind="float"),
    },
    build=build,
    pmp=pmp,
)
