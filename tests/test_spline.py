"""Property tests of the C³ quartic spline (paper section 4.1, ocframe.transcription.spline)."""
from math import factorial

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from ocframe import OcframeError
from ocframe.transcription.spline import basis, coefficient_map, fit, gauss_legendre, knots, parameters_from_function

SETTINGS = settings(max_examples=60, deadline=None)

Ns = st.integers(min_value=1, max_value=30)
Ts = st.floats(min_value=0.1, max_value=5.0, allow_nan=False)
coef = st.floats(min_value=-10.0, max_value=10.0, allow_nan=False, allow_infinity=False)


@st.composite
def spline_case(draw, n_max=30):
    """(N, T, X) with X of shape (N+3,), |x| <= 10."""
    N = draw(st.integers(min_value=1, max_value=n_max))
    T = draw(Ts)
    X = draw(arrays(np.float64, N + 3, elements=coef))
    return N, T, X


def piece(N, T, X, j, s, m):
    """d^m q/dt^m on piece j at normalized time s, from Φ directly (no piece lookup).

    Returns (value, scale) where scale = sum_k (|Φ_jk| @ |X|) k!/(k-m)! s^(k-m) / h^m bounds the
    size of everything summed, i.e. the yardstick for rounding error."""
    h = T / N
    Phi = coefficient_map(N, T)[j]
    c, cabs = Phi @ X, np.abs(Phi) @ np.abs(X)           # (5,) each
    w = np.array([factorial(k) / factorial(k - m) * s ** (k - m) if k >= m else 0.0
                  for k in range(5)]) / h ** m
    return c @ w, cabs @ w


# --------------------------------------------------------------------------- structure

def test_shapes_and_last_piece_cubic():
    for N in (1, 2, 5, 30):
        Phi = coefficient_map(N)
        assert Phi.shape == (N, 5, N + 3)
        assert np.all(Phi[N - 1, 4] == 0.0)
        assert knots(N, 2.0).shape == (N + 1,)
        assert knots(N, 2.0)[-1] == 2.0
        assert basis(N, 2.0, [0.0, 1.0, 2.0]).shape == (3, N + 3)


def test_coefficient_map_T_scales_only_slope_columns():
    N, T = 4, 2.0
    h = T / N
    P1, PT = coefficient_map(N), coefficient_map(N, T)
    np.testing.assert_array_equal(PT[:, :, 1:N + 2], P1[:, :, 1:N + 2])
    np.testing.assert_allclose(PT[:, :, [0, N + 2]], h * P1[:, :, [0, N + 2]], rtol=1e-15)
    # The returned array is a copy: mutating it must not poison the cache.
    P1[...] = 0.0
    assert np.any(coefficient_map(N) != 0.0)


# --------------------------------------------------------------------------- continuity

@SETTINGS
@given(spline_case())
def test_c3_continuity_at_inner_knots(case):
    N, T, X = case
    for j in range(1, N):
        for m in range(4):
            left, sl = piece(N, T, X, j - 1, 1.0, m)
            right, sr = piece(N, T, X, j, 0.0, m)
            assert abs(left - right) <= 1e-9 * max(sl, sr, 1.0), (j, m, left, right)


@SETTINGS
@given(spline_case())
def test_interpolation_conditions(case):
    N, T, X = case
    tk = knots(N, T)
    # Values at all knots: q(0), q(t_2), ..., q(T) are X[1:N+2].
    np.testing.assert_allclose(basis(N, T, tk) @ X, X[1:N + 2], rtol=1e-12, atol=1e-11)
    # End slopes (d/dt).
    d = basis(N, T, [0.0, T], deriv=1) @ X
    scale = np.abs(X).max() / (T / N) + 1.0
    assert abs(d[0] - X[0]) <= 1e-11 * scale
    assert abs(d[1] - X[N + 2]) <= 1e-11 * scale


# --------------------------------------------------------------------------- basis vs Φ, linearity

@SETTINGS
@given(spline_case(), st.lists(st.floats(0.0, 1.0), min_size=1, max_size=8),
       st.integers(0, 4))
def test_basis_consistent_with_coefficient_map(case, fractions, m):
    N, T, X = case
    t = np.array(fractions) * T
    got = basis(N, T, t, deriv=m) @ X
    h = T / N
    for ti, gi in zip(t, got):
        j = min(int(np.floor(ti / h)), N - 1)
        s = min(max(ti / h - j, 0.0), 1.0)
        want, scale = piece(N, T, X, j, s, m)
        # j may differ from basis' lookup by one at a knot; continuity (m <= 3) makes that
        # harmless, and for m = 4 both use the right-hand piece by the same floor rule.
        assert abs(gi - want) <= 1e-9 * max(scale, 1.0)


@SETTINGS
@given(spline_case(n_max=12), st.integers(0, 3), coef, coef)
def test_evaluation_is_linear(case, m, a, b):
    N, T, X = case
    Y = np.cos(np.arange(N + 3) * 1.7) * 5.0
    t = np.linspace(0.0, T, 17)
    B = basis(N, T, t, deriv=m)
    lhs = B @ (a * X + b * Y)
    rhs = a * (B @ X) + b * (B @ Y)
    scale = (np.abs(B) @ (np.abs(a * X) + np.abs(b * Y))) + 1.0
    assert np.all(np.abs(lhs - rhs) <= 1e-12 * scale)


@SETTINGS
@given(Ns, Ts, arrays(np.float64, 4, elements=coef))
def test_cubic_reproduced_exactly(N, T, p):
    # A cubic satisfies every condition with c_j4 = 0, so by uniqueness the spline is the cubic.
    poly = np.polynomial.Polynomial(p)
    X = parameters_from_function(N, T, poly, poly.deriv())
    t = np.concatenate([knots(N, T), np.linspace(0.0, T, 23)])
    for m in range(4):
        want = poly.deriv(m)(t) if m else poly(t)
        scale = np.polynomial.Polynomial(np.abs(p)).deriv(m)(np.maximum(t, 1.0)) + 1.0
        got = basis(N, T, t, deriv=m) @ X
        # Error yardstick: rounding in X and Φ amplified by 1/h^m.
        tol = 1e-9 * (scale + np.abs(X).max() / (T / N) ** m)
        assert np.all(np.abs(got - want) <= tol), m
    assert np.all(np.abs(basis(N, T, t, deriv=4) @ X) <= 1e-9 * (np.abs(X).max() + 1)
                  / (T / N) ** 4)


def test_vector_valued_parameters_from_function():
    N, T = 6, 1.5
    f = lambda t: np.array([t ** 3 - t, 2.0 * t ** 2])
    fd = lambda t: np.array([3 * t ** 2 - 1, 4.0 * t])
    X = parameters_from_function(N, T, f, fd)
    assert X.shape == (N + 3, 2)
    t = np.linspace(0, T, 11)
    np.testing.assert_allclose(basis(N, T, t) @ X, np.stack([f(x) for x in t]), atol=1e-12)
    np.testing.assert_allclose(basis(N, T, t, 1) @ X, np.stack([fd(x) for x in t]), atol=1e-11)


# --------------------------------------------------------------------------- 4th derivative

@SETTINGS
@given(spline_case())
def test_fourth_derivative_piecewise_constant_zero_on_last_piece(case):
    N, T, X = case
    h = T / N
    tk = knots(N, T)
    s = np.array([0.0, 0.3, 0.71, 0.999])
    c4 = coefficient_map(N, T)[:, 4] @ X
    for j in range(N):
        t = tk[j] + s * h
        d4 = basis(N, T, t, deriv=4) @ X
        scale = (np.abs(coefficient_map(N, T)[j]) @ np.abs(X)).sum() * 24 / h ** 4 + 1.0
        assert np.ptp(d4) <= 1e-9 * scale
        np.testing.assert_allclose(d4, 24 * c4[j] / h ** 4, rtol=0, atol=1e-9 * scale)
    # The last piece is cubic, including at t = T.
    assert np.all(basis(N, T, [tk[-2], 0.5 * (tk[-2] + T), T], deriv=4) == 0.0)


# --------------------------------------------------------------------------- quadrature

@SETTINGS
@given(Ns, Ts, st.integers(1, 7), st.data())
def test_gauss_legendre_exact_for_degree_2n_minus_1(N, T, n, data):
    p = np.array(data.draw(st.lists(coef, min_size=2 * n, max_size=2 * n)))
    poly = np.polynomial.Polynomial(p)
    pts, wts = gauss_legendre(N, T, n)
    assert pts.shape == wts.shape == (N * n,)
    assert np.all(np.diff(pts) > 0) and pts[0] > 0 and pts[-1] < T
    assert np.all(wts > 0)
    exact = poly.integ()(T) - poly.integ()(0.0)
    scale = np.polynomial.Polynomial(np.abs(p)).integ()(max(T, 1.0)) + 1.0
    assert abs(wts @ poly(pts) - exact) <= 1e-12 * scale


@SETTINGS
@given(spline_case(n_max=15))
def test_gauss_legendre_integrates_the_spline(case):
    # Degree 4 per piece: 3 points per subinterval are exact.
    N, T, X = case
    pts, wts = gauss_legendre(N, T, 3)
    Phi = coefficient_map(N, T)
    c = Phi @ X                                       # (N, 5)
    exact = T / N * (c / np.arange(1, 6)).sum()       # ∫_0^1 s^k ds = 1/(k+1), dt = h ds
    scale = T / N * np.abs(c).sum() + 1.0
    assert abs(wts @ (basis(N, T, pts) @ X) - exact) <= 1e-12 * scale


# --------------------------------------------------------------------------- fit

@SETTINGS
@given(spline_case(), st.integers(1, 3))
def test_fit_reproduces_spline_from_its_samples(case, ncols):
    N, T, X = case
    Xs = np.stack([X * (k + 1) - k for k in range(ncols)], axis=1)   # (N+3, ncols)
    t, _ = gauss_legendre(N, T, 4)            # 4N >= N+3 samples, every subinterval covered
    Y = basis(N, T, t) @ Xs
    Xfit = fit(N, T, t, Y)
    assert Xfit.shape == (N + 3, ncols)
    scale = np.abs(Xs).max() + 1.0
    # Slopes are recovered with an error ~ value error / h.
    tol = np.full(N + 3, 1e-9 * scale)
    tol[[0, N + 2]] /= T / N
    assert np.all(np.abs(Xfit - Xs) <= tol[:, None])
    # 1-D y gives 1-D X.
    assert fit(N, T, t, Y[:, 0]).shape == (N + 3,)


def test_fit_too_few_samples_raises():
    with pytest.raises(OcframeError, match="determine only"):
        fit(10, 1.0, np.linspace(0, 1, 5), np.zeros(5))
    with pytest.raises(OcframeError, match="shape"):
        fit(3, 1.0, np.linspace(0, 1, 20), np.zeros(7))


# --------------------------------------------------------------------------- bad input

def test_bad_input_raises():
    with pytest.raises(OcframeError, match="outside|lie in"):
        basis(4, 1.0, [1.0 + 1e-6])
    with pytest.raises(OcframeError, match="lie in"):
        basis(4, 1.0, [-1e-6])
    with pytest.raises(OcframeError, match="lie in"):
        basis(4, 1.0, [np.nan])
    # Within 1e-12·T is accepted (rounding in callers) and clamped.
    B = basis(4, 2.0, [-1e-13, 2.0 + 1e-13])
    np.testing.assert_allclose(B, basis(4, 2.0, [0.0, 2.0]))
    with pytest.raises(OcframeError, match="N"):
        coefficient_map(0)
    with pytest.raises(OcframeError, match="integer"):
        coefficient_map(2.5)
    with pytest.raises(OcframeError, match="deriv"):
        basis(3, 1.0, [0.5], deriv=5)
    with pytest.raises(OcframeError, match="T"):
        knots(3, 0.0)
    with pytest.raises(OcframeError, match="n_per_interval"):
        gauss_legendre(3, 1.0, 0)


def test_single_interval_is_hermite_cubic():
    # N = 1: one cubic with 4 parameters (q'(0), q(0), q(T), q'(T)) -- cubic Hermite.
    T = 2.0
    X = np.array([1.0, -1.0, 3.0, 0.5])
    t = np.linspace(0, T, 9)
    s = t / T
    h00, h10 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s
    h01, h11 = -2 * s**3 + 3 * s**2, s**3 - s**2
    want = h00 * X[1] + h10 * T * X[0] + h01 * X[2] + h11 * T * X[3]
    np.testing.assert_allclose(basis(1, T, t) @ X, want, atol=1e-14)


@SETTINGS
@given(spline_case())
def test_inner_knot_belongs_to_right_piece(case):
    # Only visible through the (discontinuous) 4th derivative.
    N, T, X = case
    h = T / N
    tk = knots(N, T)
    c4 = coefficient_map(N, T)[:, 4] @ X
    d4 = basis(N, T, tk, deriv=4) @ X
    want = 24 * np.append(c4, c4[-1]) / h ** 4     # t = T belongs to the last piece
    scale = 24 * (np.abs(coefficient_map(N, T)[:, 4]) @ np.abs(X)) / h ** 4
    tol = 1e-12 * np.append(scale, scale[-1]) + 1e-300
    # Adjacent pieces' c4 differ by O(scale) in general, so this tolerance does tell them apart.
    assert np.all(np.abs(d4 - want) <= tol)
