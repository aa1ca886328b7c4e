"""Energetic cost, the paper's (9): J_e = integral of sum_i xi_i |q_i' tau_i| dt, in joules.

``method = "split"`` (default) is exact: at each quadrature point and joint, slacks p+, p- >= 0 with
p+ - p- = q' tau and integrand p+ + p- (at an optimum one of the two is zero). ``"smooth"`` uses
sqrt((q' tau)^2 + epsilon^2). Either way the reported ``J_e`` is the exact integral of |q' tau|
recomputed on the solution's dense grid after the solve; ``J_e_quadrature`` is the optimized term.
"""
from __future__ import annotations

import numpy as np
import sympy as sp

from ocframe.plugin import Auxiliary, Contribution, Integral, OcframeError, Option, Plugin, PointwiseConstraint


def xi(ctx, opts):
    return _xi(opts, ctx.actuated_names, ctx.error)


def _xi(opts, actuated, error):
    v = opts["xi"]
    n = len(actuated)
    if isinstance(v, float):
        return [v] * n
    if len(v) != n:
        raise error("xi", f"expected a number or {n} numbers (one per actuated joint: "
                          f"{', '.join(actuated)}), given {len(v)}")
    return v


def pmp(opts, actuated, torque_limits):
    """xi, c = 0: the integrand is sum xi_i |q_i' tau_i| (split exactly, or smoothed: the checker
    reads the smoothed one as the exact one it approximates)."""
    return _xi(opts, actuated, _option_error), [0.0] * len(actuated)


def _option_error(option, message):
    return OcframeError(f"plugin 'energetic', option {option!r}: {message}")


def dense_work(sol, traj, weights, actuated=None):
    """Exact integral of sum xi |q' tau| on the trajectory's grid (trapezoid, with the kinks of |.|
    resolved by the grid of 50 points per subinterval); ``actuated``: the columns of q' that
    the torques drive (all when None)."""
    qd = np.asarray(traj["qd"])
    if actuated is not None:
        qd = qd[:, list(actuated)]
    power = np.abs(qd * np.asarray(traj["tau"])) @ np.asarray(weights)
    return float(np.trapezoid(power, traj["t"]))


#: Relative gap between the optimized J_e and its dense-grid value above which the solution warns.
GAP_WARNING = 0.02


def build(ctx, opts):
    w = xi(ctx, opts)
    act = ctx.model.actuated_index
    powers = [ctx.qd[j] * tau for j, tau in zip(act, ctx.tau)]

    def report(sol, traj):
        out = {"J_e": dense_work(sol, traj, w, act)}
        if "J_e" in sol.costs:
            out["J_e_quadrature"] = q = sol.costs["J_e"]
            gap = abs(out["J_e"] - q) / max(abs(out["J_e"]), 1e-12)
            if gap > GAP_WARNING:
                out["warning:J_e"] = (f"J_e as optimized ({q:.6g} J) differs from its value on the 50-point grid "
                                      f"({out['J_e']:.6g} J) by {100 * gap:.1f} %: the quadrature misses work done "
                                      "between its points; use more quadrature points or elements")
        return out

    if opts["method"] == "smooth":
        eps = opts["epsilon"]
        integrand = sum(wi * sp.sqrt(p**2 + eps**2) for wi, p in zip(w, powers))
        return Contribution(terms=[Integral("J_e", integrand)], report=report)
    n = len(ctx.tau)
    plus, minus = ctx.symbols("p_plus", n), ctx.symbols("p_minus", n)
    aux = [
        Auxiliary("p_plus", plus, lower=0.0, init=sp.Matrix([sp.Max(p, 0) for p in powers])),
        Auxiliary("p_minus", minus, lower=0.0, init=sp.Matrix([sp.Max(-p, 0) for p in powers])),
    ]
    split = PointwiseConstraint("split", [a - b - p for a, b, p in zip(plus, minus, powers)],
                                0.0, 0.0, at="quadrature", labels=ctx.actuated_names)
    integrand = sum(wi * (a + b) for wi, a, b in zip(w, plus, minus))
    return Contribution(terms=[Integral("J_e", integrand)], constraints=[split],
                        auxiliaries=aux, report=report)


plugin = Plugin(
    name="energetic",
    description="Actuating work: J_e = integral sum xi_i |q_i' tau_i| dt (paper eq. 9), exact split",
    options={
        "xi": Option(1.0, "weight xi_i per joint (number or list)", kind="floats"),
        "method": Option("split", "'split' (exact slacks p+ - p- = q' tau) or 'smooth' (sqrt(x^2 + eps^2))",
                         kind="str", choices=("split", "smooth")),
        "epsilon": Option(1.0, "smoothing of |x| in 'smooth' mode", unit="W", kind="float"),
    },
    build=build,
    pmp=pmp,
)
