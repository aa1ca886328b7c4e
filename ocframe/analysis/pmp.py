"""Pontryagin maximality condition for the energetic cost: the dead-zone function (Appendix).

With the energetic Lagrangian ξ_i |q̇_i τ_i| and box bounds τ_min <= τ <= τ_max, maximizing
the Pontryagin function splits joint by joint (eq. (16)) into the elementary problem (17)

    maximize  φ(u) = α u - β |u|   over u in [a, b],   a < 0 < b,  β >= 0,

with α = y_{n+i} (the costate of q̇_i), β = ξ_i |q̇_i|, a = τ_min, b = τ_max. φ is concave and
piecewise linear (slope α + β for u < 0, α - β for u > 0), so the set of maximizers is

    α < -β        : {a}
    α = -β (β > 0): [a, 0]
    -β < α < β    : {0}
    α =  β (β > 0): [0, b]
    α >  β        : {b}
    α = β = 0     : [a, b]      (φ ≡ 0)

For β > 0 this is the asymmetric dead zone dez(α/β, a, b) of (A2); for β = 0 the sign form.

Corrections to the paper (the formulas above are the correct ones):

* Appendix, Case 3 (β < α): the paper says "φ reaches its maximum for u = a"; both slopes are
  positive there, so the maximizer is u = b.
* (A3), β = 0: the paper writes u = a·sign(α), which gives the wrong bound for α > 0 (a < 0)
  and 0 for α = 0. The maximizer is u = b if α > 0, u = a if α < 0, and any u in [a, b] if
  α = 0 (see ``sign_form``).
* (18), q̇_i = 0: the paper writes τ_max·sign(y_{n+i}); with asymmetric bounds this is wrong for
  y < 0 (the answer is τ_min) and for y = 0 (any torque in [τ_min, τ_max]).

All functions broadcast NumPy-style over their arguments. Set-valued answers are returned as
intervals (lo, hi) with lo <= hi; lo == hi wherever the maximizer is unique.

Implementation note: the intervals are decided by comparing α with ±β directly rather than
forming α/β. That is the same case analysis (for β > 0, α < -β ⟺ α/β < -1, and in IEEE
arithmetic α/β == ±1 exactly iff α == ±β), but it needs no division, so β = 0 (and α = β = 0)
go through the same two comparisons without 0/0 or x/0 warnings, and no overflow can occur.
"""
from __future__ import annotations

import numpy as np

from ocframe.core.errors import OcframeError

__all__ = ["dez", "dez_interval", "elementary_max", "sign_form", "optimal_torque"]


def _as_float(name: str, fn: str, value) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise OcframeError(
            f"{fn}: argument {name!r} must be a real number or array of real numbers, "
            f"got {name}={value!r}."
        ) from None
    if np.any(np.isnan(arr)):
        raise OcframeError(
            f"{fn}: argument {name!r} contains NaN (got {name}={value!r}); the maximizer is "
            "undefined. Fix the computation that produced it."
        )
    return arr


def _first_bad(arr: np.ndarray, bad: np.ndarray):
    """The first offending element, as a Python float, for error messages."""
    return float(np.broadcast_to(arr, bad.shape)[bad].flat[0])


def _check_bounds(fn: str, a, b, names=("a", "b")) -> tuple[np.ndarray, np.ndarray]:
    na, nb = names
    a = _as_float(na, fn, a)
    b = _as_float(nb, fn, b)
    bad = ~(a < 0) | ~np.isfinite(a)
    if np.any(bad):
        raise OcframeError(
            f"{fn}: argument {na!r} (lower bound) must be finite and < 0, "
            f"got {na}={_first_bad(a, bad)!r}. Fix: give a negative lower bound; the dead-zone "
            "result of the appendix assumes lower < 0 < upper."
        )
    bad = ~(b > 0) | ~np.isfinite(b)
    if np.any(bad):
        raise OcframeError(
            f"{fn}: argument {nb!r} (upper bound) must be finite and > 0, "
            f"got {nb}={_first_bad(b, bad)!r}. Fix: give a positive upper bound; the dead-zone "
            "result of the appendix assumes lower < 0 < upper."
        )
    return a, b


def _interval(alpha: np.ndarray, beta: np.ndarray, a: np.ndarray, b: np.ndarray):
    """Maximizer set of α u - β|u| over [a, b] (validated, broadcastable inputs), as (lo, hi).

    See the case table in the module docstring; β = 0 falls out of the same comparisons."""
    lo = np.where(alpha <= -beta, a, np.where(alpha <= beta, 0.0, b))
    hi = np.where(alpha >= beta, b, np.where(alpha >= -beta, 0.0, a))
    # np.where broadcasts all operands; scalar inputs give 0-d arrays.
    return np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)


def dez_interval(x, a, b) -> tuple[np.ndarray, np.ndarray]:
    """Set of maximizers of x u - |u| over [a, b], i.e. (A2) as an interval.

    Shapes: x, a, b broadcast together; returns (lo, hi) of the broadcast shape.
    lo == hi == a for x < -1, 0 for -1 < x < 1, b for x > 1; (lo, hi) = (a, 0) at x = -1 and
    (0, b) at x = +1. x may be ±inf. Requires a < 0 < b (OcframeError otherwise).
    """
    x = _as_float("x", "dez_interval", x)
    a, b = _check_bounds("dez_interval", a, b)
    return _interval(x, np.ones_like(x), a, b)


def dez(x, a, b) -> np.ndarray:
    """Asymmetric dead-zone function (A2), vectorized: a if x < -1; 0 if -1 < x < 1; b if x > 1.

    Shapes: x, a, b broadcast together; the result has the broadcast shape.
    At the switching points the maximizer is set-valued ([a, 0] at x = -1, [0, b] at x = +1);
    dez returns the midpoint of that interval there (a/2 at x = -1, b/2 at x = +1), a
    single-valued convention only — use ``dez_interval`` when the whole set matters.
    Requires a < 0 < b (OcframeError otherwise).
    """
    x = _as_float("x", "dez", x)
    a, b = _check_bounds("dez", a, b)
    lo, hi = _interval(x, np.ones_like(x), a, b)
    return 0.5 * (lo + hi)


def sign_form(alpha, a, b) -> tuple[np.ndarray, np.ndarray]:
    """Maximizers of α u over [a, b] (the β = 0 case, (A3) corrected), as (lo, hi).

    b where α > 0, a where α < 0, the whole interval (a, b) where α = 0. The paper's
    "u = a·sign(α)" is a typo. Shapes broadcast; requires a < 0 < b.
    """
    alpha = _as_float("alpha", "sign_form", alpha)
    a, b = _check_bounds("sign_form", a, b)
    return _interval(alpha, np.zeros_like(alpha), a, b)


def _nonnegative(name, fn, x, fix, what=""):
    """x as a float array, or an error naming the function and argument if any entry is < 0 or
    not finite."""
    x = _as_float(name, fn, x)
    bad = ~(x >= 0) | ~np.isfinite(x)
    if np.any(bad):
        raise OcframeError(
            f"{fn}: argument '{name}'{what} must be finite and >= 0, got {name}={_first_bad(x, bad)!r}.{fix}"
        )
    return x


def elementary_max(alpha, beta, a, b) -> tuple[np.ndarray, np.ndarray]:
    """Set of maximizers (lo, hi) of α u - β|u| over [a, b], problem (17).

    Any real α (±inf allowed), β >= 0, a < 0 < b; all four broadcast together.
    β > 0 → dez_interval(α/β, a, b); β == 0 → sign_form(α, a, b) (A3, corrected). Computed
    without dividing (see the module docstring), so β = 0 needs no special casing.
    """
    alpha = _as_float("alpha", "elementary_max", alpha)
    beta = _nonnegative("beta", "elementary_max", beta,
                        " Fix: beta is xi*|qdot| (a weight times a speed), so it cannot be negative.")
    a, b = _check_bounds("elementary_max", a, b)
    return _interval(alpha, beta, a, b)


def optimal_torque(y, qd, xi, tau_min, tau_max) -> tuple[np.ndarray, np.ndarray]:
    """Optimal torque set from the maximality condition, formula (18), as (lo, hi).

    y: costate y_{n+i} of the joint velocity; qd: joint velocity q̇_i; xi: energetic weight
    ξ_i >= 0; tau_min < 0 < tau_max: the torque bounds. All broadcast (e.g. arrays over time).
    Equals elementary_max(y, xi*|qd|, tau_min, tau_max): the dead zone dez(y/(ξ|q̇|)) where
    q̇ ≠ 0, and where q̇ = 0 the corrected sign form (tau_max if y > 0, tau_min if y < 0, any
    torque in [tau_min, tau_max] if y = 0) — not the paper's tau_max·sign(y).
    """
    y = _as_float("y", "optimal_torque", y)
    qd = _as_float("qd", "optimal_torque", qd)
    xi = _nonnegative("xi", "optimal_torque", xi, "", what=" (energetic weight)")
    if np.any(~np.isfinite(qd)):
        raise OcframeError(
            f"optimal_torque: argument 'qd' must be finite, got "
            f"qd={_first_bad(qd, ~np.isfinite(qd))!r}."
        )
    tau_min, tau_max = _check_bounds("optimal_torque", tau_min, tau_max,
                                     names=("tau_min", "tau_max"))
    return _interval(y, xi * np.abs(qd), tau_min, tau_max)
