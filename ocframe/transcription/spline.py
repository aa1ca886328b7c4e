"""The C³ quartic spline of the paper (section 4.1, equations (19)-(23)), pure NumPy.

[0, T] is cut into N equal subintervals with knots t_1 = 0, ..., t_{N+1} = T, h = T/N
(this module indexes knots and pieces from 0: knot k is t_{k+1}, piece j spans [t_{j+1}, t_{j+2}]).
On piece j the coordinate is a quartic in the normalized time s = (t - t_j)/h in [0, 1]:

    q(t) = P_j(s) = c_j0 + c_j1 s + c_j2 s² + c_j3 s³ + c_j4 s⁴,

the last piece being a cubic (c_{N-1,4} = 0), so that the 5N - 1 remaining coefficients are
fixed by: C³ continuity at the N - 1 inner knots (value and three derivatives), the end values
and slopes, and the values at the inner knots. The free parameters of one joint are (eq. (22))

    X = (q'(0), q(0), q(t_2), ..., q(t_N), q(T), q'(T))        (N + 3 of them),

where q' = dq/dt. The coefficients are linear in X: C = Φ X.

Everything that depends only on N (the normalized map Φ) is computed once per N and cached.
Arrays returned from the cache are read-only so that a caller cannot corrupt later results.
"""
from __future__ import annotations

from functools import lru_cache
from math import factorial

import numpy as np

from ocframe.core.errors import OcframeError

__all__ = [
    "coefficient_map",
    "basis",
    "knots",
    "interval_of",
    "gauss_legendre",
    "parameters_from_function",
    "fit",
]

# Largest N we accept. The linear system stays well conditioned far beyond this (its 2-norm
# condition number grows slowly: ~4e2 at N = 2, ~1e3 at N = 7, ~4e3 at N = 30), the cap only
# guards against absurd sizes (the solve is dense, O(N³)).
_N_MAX = 2000

# Tolerance (relative to T) for accepting times slightly outside [0, T] (rounding in callers).
_T_TOL = 1e-12


def _check_N(N) -> int:
    if isinstance(N, bool) or not isinstance(N, (int, np.integer)):
        raise OcframeError(
            f"spline: the number of subintervals N must be an integer, got N={N!r} "
            f"({type(N).__name__}). Fix: pass an int such as N=10."
        )
    N = int(N)
    if not 1 <= N <= _N_MAX:
        raise OcframeError(
            f"spline: the number of subintervals N must satisfy 1 <= N <= {_N_MAX}, got N={N}."
        )
    return N


def _check_T(T) -> float:
    try:
        Tf = float(T)
    except (TypeError, ValueError):
        raise OcframeError(
            f"spline: the motion time T must be a positive real number, got T={T!r}."
        ) from None
    if not np.isfinite(Tf) or Tf <= 0.0:
        raise OcframeError(
            f"spline: the motion time T must be a positive finite number, got T={T!r}."
        )
    return Tf


def _deriv_row(m: int, s: float, ncoef: int) -> np.ndarray:
    """Row r with r @ (c_0, ..., c_{ncoef-1}) = d^m/ds^m of sum_k c_k s^k, at s.

    Shape (ncoef,)."""
    r = np.zeros(ncoef)
    for k in range(m, ncoef):
        r[k] = factorial(k) // factorial(k - m) * s ** (k - m)
    return r


@lru_cache(maxsize=None)
def _normalized_map(N: int) -> np.ndarray:
    """Φ for h = 1 (slopes in X taken per unit s), shape (N, 5, N+3), read-only.

    Unknown ordering: piece j, coefficient k -> 5j + k (the last piece stops at k = 3), so the
    system is banded and ordered piece by piece. The equations are those of (20) and (21).
    """
    n_unk = 5 * N - 1
    A = np.zeros((n_unk, n_unk))
    R = np.zeros((n_unk, N + 3))

    def ncoef(j):
        return 4 if j == N - 1 else 5

    def put(row, j, m, s):
        A[row, 5 * j: 5 * j + ncoef(j)] += _deriv_row(m, s, ncoef(j))

    row = 0
    # (21): end values and slopes (h = 1 here; the 1/h of the slopes is applied by the caller).
    put(row, 0, 0, 0.0); R[row, 1] = 1.0; row += 1            # P_1(0) = q(0)
    put(row, 0, 1, 0.0); R[row, 0] = 1.0; row += 1            # P_1'(0) = q'(0)
    put(row, N - 1, 0, 1.0); R[row, N + 1] = 1.0; row += 1    # P_N(1) = q(T)
    put(row, N - 1, 1, 1.0); R[row, N + 2] = 1.0; row += 1    # P_N'(1) = q'(T)
    # (21): inner knot values, P_j(0) = q(t_j) for 2 <= j <= N (here pieces 1..N-1).
    for j in range(1, N):
        put(row, j, 0, 0.0); R[row, j + 1] = 1.0; row += 1
    # (20): C³ continuity at the inner knots. With equal h, d^m/dt^m = h^-m d^m/ds^m on both
    # sides, so continuity in s is the same as continuity in t.
    for j in range(N - 1):
        for m in range(4):
            put(row, j, m, 1.0)
            A[row, 5 * (j + 1): 5 * (j + 1) + ncoef(j + 1)] -= _deriv_row(m, 0.0, ncoef(j + 1))
            row += 1
    assert row == n_unk

    # The matrix has small integer entries and a modest condition number (~4e3 at N = 30), so
    # LU in float64 plus one step of iterative refinement gives Φ to ~1e-14 (checked against
    # an exact rational solve for N = 1, 2, 7, 30 during development). The residual check
    # guards the claim at run time.
    C = np.linalg.solve(A, R)
    C += np.linalg.solve(A, R - A @ C)
    resid = np.max(np.abs(A @ C - R))
    if not resid < 1e-12 * max(1.0, np.max(np.abs(C))):
        raise OcframeError(  # pragma: no cover - would indicate a bug, not bad input
            f"spline: could not solve the coefficient system accurately for N={N} "
            f"(residual {resid:.3g})."
        )

    Phi = np.zeros((N, 5, N + 3))
    Phi.reshape(5 * N, N + 3)[: n_unk] = C   # the final slot is c_{N-1,4} = 0
    Phi.setflags(write=False)
    return Phi


def coefficient_map(N: int, T: float | None = None) -> np.ndarray:
    """Φ, shape (N, 5, N+3): normalized-time coefficients c[j, k] = Φ[j, k] @ X.

    ``Φ[N-1, 4]`` is zero (the last piece is cubic). Piece j (0-based) covers
    [j h, (j+1) h] and is evaluated as sum_k c[j, k] s^k with s = (t - j h)/h.

    The slopes q'(0) = X[0] and q'(T) = X[N+2] are derivatives with respect to t, while the
    coefficients are in normalized time, so the true map depends on h = T/N through those two
    columns only (c_11 = h q'(0)). With ``T`` given, the returned Φ is exact for X as defined
    in the paper (slopes in d/dt). With ``T=None`` (the default) h = 1 is used, i.e. X[0] and
    X[N+2] are read as slopes per unit s (dq/ds = h dq/dt); multiply columns 0 and N+2 by h
    to convert, or pass T.

    A fresh, writable array is returned each call.
    """
    N = _check_N(N)
    Phi = np.array(_normalized_map(N))
    if T is not None:
        h = _check_T(T) / N
        Phi[:, :, 0] *= h
        Phi[:, :, N + 2] *= h
    return Phi


def knots(N: int, T: float) -> np.ndarray:
    """The N+1 knot times t_1 = 0, ..., t_{N+1} = T, shape (N+1,). The last is exactly T."""
    N = _check_N(N)
    T = _check_T(T)
    t = np.arange(N + 1) * (T / N)
    t[-1] = T   # avoid N*(T/N) != T by rounding
    return t


def interval_of(ends, t) -> np.ndarray:
    """Index i of the interval [ends[i], ends[i+1]) of a mesh (any increasing ends: knots, element
    ends) holding each time t; the last interval is closed and times outside are clipped to the
    first or last. Every part of ocframe that assigns times to subintervals uses this one rule."""
    ends = np.asarray(ends, float)
    return np.clip(np.searchsorted(ends, np.asarray(t, float), side="right") - 1, 0, len(ends) - 2)


def locate_in_elements(ends, t, scale=1.0):
    """For each time t: (its element k among the element ``ends``, its fraction s of that element,
    the element's length), the ends scaled by ``scale`` (a free duration's T / T_guess); times
    outside [0, end] are clipped to it."""
    ends = np.asarray(ends, float)
    e, h = ends * scale, np.diff(ends)
    t = np.clip(np.asarray(t, float), 0.0, e[-1])
    k = np.clip(np.searchsorted(e, t, side="right") - 1, 0, len(h) - 1)
    return k, (t - e[k]) / (h[k] * scale), h[k] * scale


def _locate(N: int, T: float, t) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Piece index j and normalized time s in [0, 1] for each time, all of shape (len(t),).

    An inner knot belongs to the piece on its right, t = T to the last piece. Times within
    1e-12 T outside [0, T] are clamped; further out is an error.
    """
    t = np.atleast_1d(np.asarray(t, dtype=float))
    if t.ndim != 1:
        raise OcframeError(
            f"spline: times t must be a scalar or a 1-D array, got an array of shape {t.shape}."
        )
    bad = ~np.isfinite(t) | (t < -_T_TOL * T) | (t > T * (1 + _T_TOL))
    if np.any(bad):
        raise OcframeError(
            f"spline: times must lie in [0, T] = [0, {T!r}], got t={t[bad][0]!r}."
        )
    h = T / N
    u = np.clip(t, 0.0, T) / h
    # A knot computed as k*h (e.g. by knots()) can land a few ulps below k after dividing by h;
    # snap such values so that the knot really belongs to the piece on its right.
    r = np.rint(u)
    u = np.where(np.abs(u - r) <= 8 * np.finfo(float).eps * np.maximum(r, 1.0), r, u)
    j = np.clip(np.floor(u).astype(int), 0, N - 1)
    s = np.clip(u - j, 0.0, 1.0)
    return t, j, s


def basis(N: int, T: float, t, deriv: int = 0) -> np.ndarray:
    """B, shape (len(t), N+3): q^(deriv)(t) = B @ X, derivatives with respect to t.

    ``deriv`` in 0..4 (the 4th derivative is piecewise constant and zero on the last piece).
    ``t`` is a scalar or 1-D array in [0, T]; an inner knot belongs to the piece on its right
    (values and derivatives up to order 3 are continuous there, so this only matters for
    deriv=4), t = T belongs to the last piece. Times outside [0, T] by more than 1e-12·T raise
    OcframeError.
    """
    N = _check_N(N)
    T = _check_T(T)
    if isinstance(deriv, bool) or not isinstance(deriv, (int, np.integer)) or not 0 <= deriv <= 4:
        raise OcframeError(
            f"spline.basis: deriv must be an integer in 0..4, got deriv={deriv!r}."
        )
    deriv = int(deriv)
    Phi = coefficient_map(N, T)                    # (N, 5, N+3), exact for d/dt slopes
    _, j, s = _locate(N, T, t)
    # d^m/ds^m s^k = k!/(k-m)! s^(k-m); then d/dt = (1/h) d/ds.
    k = np.arange(5)
    fall = np.array([factorial(kk) // factorial(kk - deriv) if kk >= deriv else 0 for kk in k],
                    dtype=float)
    powers = np.where(k >= deriv, s[:, None] ** np.maximum(k - deriv, 0), 0.0) * fall  # (M, 5)
    h = T / N
    return np.einsum("mk,mkp->mp", powers, Phi[j]) / h ** deriv


def gauss_legendre(N: int, T: float, n_per_interval: int = 5) -> tuple[np.ndarray, np.ndarray]:
    """Composite Gauss-Legendre rule on [0, T]: n points per subinterval.

    Returns (points, weights), each of shape (N * n_per_interval,), sorted in time. Exact for
    piecewise polynomials of degree <= 2n - 1 on each subinterval (so the spline itself and
    products of low-order quantities integrate exactly when n is large enough).
    """
    N = _check_N(N)
    T = _check_T(T)
    if (isinstance(n_per_interval, bool) or not isinstance(n_per_interval, (int, np.integer))
            or n_per_interval < 1):
        raise OcframeError(
            "spline.gauss_legendre: n_per_interval must be a positive integer, "
            f"got n_per_interval={n_per_interval!r}."
        )
    x, w = np.polynomial.legendre.leggauss(int(n_per_interval))   # on [-1, 1], ascending
    h = T / N
    left = knots(N, T)[:-1]
    pts = (left[:, None] + 0.5 * h * (x[None, :] + 1.0)).ravel()
    wts = np.broadcast_to(0.5 * h * w, (N, len(w))).ravel().copy()
    return pts, wts


def parameters_from_function(N: int, T: float, f, fd) -> np.ndarray:
    """X = (f'(0), f(0), f(t_2), ..., f(t_N), f(T), f'(T)), shape (N+3, ...).

    ``f`` and ``fd`` (its time derivative) are called with one float time at a time and may
    return scalars or arrays of any fixed shape (...), e.g. one value per joint. A convenience
    for initial guesses; note the spline only interpolates f, it does not reproduce it unless
    f is a cubic polynomial (or f is itself such a spline).
    """
    tk = knots(N, T)
    vals = [np.asarray(fd(float(tk[0])), dtype=float)]
    vals += [np.asarray(f(float(x)), dtype=float) for x in tk]
    vals.append(np.asarray(fd(float(tk[-1])), dtype=float))
    shapes = {v.shape for v in vals}
    if len(shapes) != 1:
        raise OcframeError(
            "spline.parameters_from_function: f and fd must return values of one shape at "
            f"every time, got shapes {sorted(shapes)}."
        )
    return np.stack(vals)


def fit(N: int, T: float, t, y) -> np.ndarray:
    """Least-squares X that best fits samples y(t), shape (N+3, ...) for y of shape (len(t), ...).

    Used for warm starts from other solutions. The samples must determine all N+3 parameters
    (at least N+3 well-spread times, including both slopes' neighbourhoods: in practice a few
    samples per subinterval); otherwise OcframeError is raised rather than returning an
    arbitrary minimum-norm answer.
    """
    N = _check_N(N)
    T = _check_T(T)
    t = np.atleast_1d(np.asarray(t, dtype=float))
    y = np.asarray(y, dtype=float)
    if y.ndim == 0 or y.shape[0] != t.shape[0]:
        raise OcframeError(
            f"spline.fit: y must have shape (len(t), ...) = ({t.shape[0]}, ...), "
            f"got shape {y.shape}."
        )
    B = basis(N, T, t)
    # Columns 0 and N+2 (slopes) scale like h, the others like 1; equilibrate before judging
    # the rank so the test does not depend on T.
    scale = np.ones(N + 3)
    scale[[0, N + 2]] = T / N
    Bs = B * scale
    Y = y.reshape(t.shape[0], -1)
    sol, _, rank, _ = np.linalg.lstsq(Bs, Y, rcond=None)
    if rank < N + 3:
        raise OcframeError(
            f"spline.fit: the {t.shape[0]} sample times determine only {rank} of the N+3 = "
            f"{N + 3} spline parameters. Fix: give more samples, spread over every subinterval "
            "(a few per subinterval), or lower N."
        )
    return (sol * scale[:, None]).reshape((N + 3,) + y.shape[1:])
