"""Property tests of the dead-zone maximizer of the appendix (ocframe.analysis.pmp)."""
import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from ocframe import OcframeError
from ocframe.analysis.pmp import dez, dez_interval, elementary_max, optimal_torque, sign_form

SETTINGS = settings(max_examples=200, deadline=None)

lower = st.floats(min_value=-100.0, max_value=-0.01)
upper = st.floats(min_value=0.01, max_value=100.0)
alphas = st.floats(min_value=-300.0, max_value=300.0)
betas = st.floats(min_value=1e-3, max_value=100.0)
xs = st.floats(min_value=-5.0, max_value=5.0)


def phi(alpha, beta, u):
    return alpha * u - beta * np.abs(u)


def grid(a, b, n=2001):
    """u grid over [a, b] containing a, 0 and b exactly."""
    return np.unique(np.concatenate([np.linspace(a, b, n), [a, 0.0, b]]))


# --------------------------------------------------------------------------- argmax vs brute force

@SETTINGS
@given(alphas, betas, lower, upper)
def test_dez_is_the_argmax_against_a_grid(alpha, beta, a, b):
    u = grid(a, b)
    vals = phi(alpha, beta, u)
    best = vals.max()
    scale = (abs(alpha) + beta) * max(-a, b)
    tol = 1e-12 * scale
    got = float(dez(alpha / beta, a, b))
    assert a <= got <= b
    assert phi(alpha, beta, got) >= best - tol
    # φ is concave piecewise linear with its kink at 0: the candidates are a, 0, b. Where one
    # of them beats the others by a clear margin, the maximizer is unique and must be it.
    cand = np.array([a, 0.0, b])
    cv = phi(alpha, beta, cand)
    order = np.argsort(cv)
    if cv[order[2]] - cv[order[1]] > 1e-9 * scale:
        assert got == cand[order[2]] == u[np.argmax(vals)]


@SETTINGS
@given(alphas, betas, lower, upper)
def test_interval_endpoints_attain_the_max(alpha, beta, a, b):
    lo, hi = elementary_max(alpha, beta, a, b)
    assert a <= lo <= hi <= b
    u = grid(a, b)
    best = phi(alpha, beta, u).max()
    tol = 1e-12 * (abs(alpha) + beta) * max(-a, b)
    assert phi(alpha, beta, lo) >= best - tol
    assert phi(alpha, beta, hi) >= best - tol
    # A singleton answer is a strict maximizer: φ drops linearly away from it, with a slope
    # of at least min(|α - β|, |α + β|) (when that slope is clearly nonzero).
    slope = min(abs(alpha - beta), abs(alpha + beta))
    if lo == hi and slope > 1e-6 * (abs(alpha) + beta):
        others = u[u != lo]
        drop = best - phi(alpha, beta, others)
        assert np.all(drop >= 0.5 * slope * np.abs(others - lo) - tol)


@pytest.mark.parametrize("a,b", [(-2.0, 3.0), (-5.0, 0.5), (-1.0, 1.0)])
def test_switching_points_are_set_valued(a, b):
    lo, hi = dez_interval([-1.0, 1.0], a, b)
    np.testing.assert_array_equal(lo, [a, 0.0])
    np.testing.assert_array_equal(hi, [0.0, b])
    # dez's single-valued convention there: the midpoint of the set.
    np.testing.assert_array_equal(dez([-1.0, 1.0], a, b), [a / 2, b / 2])
    # Every point of the set is a maximizer (φ is flat on it).
    for x, (l, h) in zip([-1.0, 1.0], [(a, 0.0), (0.0, b)]):
        u = np.linspace(l, h, 11)
        np.testing.assert_allclose(phi(x, 1.0, u), 0.0, atol=1e-15)
        assert phi(x, 1.0, grid(a, b)).max() <= 1e-15


def test_exact_ties_and_beta_zero_without_warnings():
    import warnings
    beta = 1.9999999999999998
    with warnings.catch_warnings():
        warnings.simplefilter("error")          # no 0/0 or x/0 RuntimeWarning
        assert elementary_max(np.nextafter(beta, 3.0), beta, -1.0, 2.0) == (2.0, 2.0)
        assert elementary_max(beta, beta, -1.0, 2.0) == (0.0, 2.0)
        assert elementary_max(-beta, beta, -1.0, 2.0) == (-1.0, 0.0)
        lo, hi = elementary_max([0.0, 1e-300, -1e-300], 0.0, -1.0, 2.0)
        np.testing.assert_array_equal(lo, [-1.0, 2.0, -1.0])
        np.testing.assert_array_equal(hi, [2.0, 2.0, -1.0])
        # Huge alpha over tiny beta: no overflow trouble.
        assert elementary_max(1e300, 1e-300, -1.0, 2.0) == (2.0, 2.0)


# --------------------------------------------------------------------------- shape of dez

@SETTINGS
@given(st.lists(xs, min_size=2, max_size=30), lower, upper)
def test_dez_non_decreasing(x, a, b):
    x = np.sort(np.concatenate([x, [-1.0, 1.0, -np.inf, np.inf]]))
    d = dez(x, a, b)
    assert np.all(np.diff(d) >= 0)
    assert d[0] == a and d[-1] == b


@SETTINGS
@given(xs, lower, upper)
def test_dez_values_away_from_switches(x, a, b):
    assume(abs(x - 1) > 1e-9 and abs(x + 1) > 1e-9)
    d = float(dez(x, a, b))
    assert d in (a, 0.0, b)
    if abs(x) < 1:
        assert d == 0.0
    elif x > 1:
        assert d == b
    else:
        assert d == a
    lo, hi = dez_interval(x, a, b)
    assert lo == hi == d


@SETTINGS
@given(st.floats(min_value=-1.0, max_value=1.0, exclude_min=True, exclude_max=True), lower, upper)
def test_dez_zero_inside_dead_zone(x, a, b):
    assert dez(x, a, b) == 0.0


@SETTINGS
@given(st.floats(min_value=-1e6, max_value=1e6), upper)
def test_dez_odd_when_symmetric(x, b):
    np.testing.assert_array_equal(dez(-x, -b, b), -dez(x, -b, b))
    np.testing.assert_array_equal(dez([-1.0, 1.0], -b, b), [-b / 2, b / 2])


@SETTINGS
@given(st.floats(min_value=-1e3, max_value=1e3), lower, upper)
def test_dez_interval_contains_dez(x, a, b):
    for xx in (x, 1.0, -1.0):
        lo, hi = dez_interval(xx, a, b)
        assert lo <= dez(xx, a, b) <= hi


# --------------------------------------------------------------------------- β = 0, β > 0, (18)

@SETTINGS
@given(st.one_of(alphas, st.just(0.0)), lower, upper)
def test_beta_zero_is_sign_form(alpha, a, b):
    lo, hi = elementary_max(alpha, 0.0, a, b)
    slo, shi = sign_form(alpha, a, b)
    assert (lo, hi) == (slo, shi)
    if alpha > 0:
        assert lo == hi == b
    elif alpha < 0:
        assert lo == hi == a
    else:
        assert (lo, hi) == (a, b)
    # And it is the argmax of αu over [a, b].
    u = grid(a, b)
    assert alpha * lo >= (alpha * u).max() - 1e-12 * abs(alpha) * max(-a, b)


@SETTINGS
@given(alphas, betas, lower, upper)
def test_beta_positive_is_dez_of_ratio(alpha, beta, a, b):
    x = alpha / beta
    assume(abs(x - 1) > 1e-9 and abs(x + 1) > 1e-9)
    lo, hi = elementary_max(alpha, beta, a, b)
    dlo, dhi = dez_interval(x, a, b)
    assert (lo, hi) == (dlo, dhi)


@SETTINGS
@given(alphas, st.floats(-50.0, 50.0), st.floats(0.0, 5.0), lower, upper)
def test_optimal_torque_is_formula_18(y, qd, xi, tmin, tmax):
    lo, hi = optimal_torque(y, qd, xi, tmin, tmax)
    elo, ehi = elementary_max(y, xi * abs(qd), tmin, tmax)
    assert (lo, hi) == (elo, ehi)


def test_optimal_torque_at_rest_corrects_paper():
    tmin, tmax = -40.0, 100.0
    y = np.array([2.0, -2.0, 0.0])
    lo, hi = optimal_torque(y, 0.0, 1.0, tmin, tmax)
    np.testing.assert_array_equal(lo, [tmax, tmin, tmin])
    np.testing.assert_array_equal(hi, [tmax, tmin, tmax])
    # The paper's τ_max·sign(y) would give -100 for y < 0, outside [τ_min, τ_max].
    assert tmax * np.sign(-2.0) < tmin


def test_broadcasting_shapes():
    x = np.linspace(-3, 3, 7)[:, None]               # (7, 1)
    a = np.array([-1.0, -2.0])                       # (2,)
    assert dez(x, a, 4.0).shape == (7, 2)
    lo, hi = dez_interval(x, a, 4.0)
    assert lo.shape == hi.shape == (7, 2)
    lo, hi = elementary_max(np.ones((3, 1)), np.array([0.0, 0.5, 2.0]), -1.0, 1.0)
    assert lo.shape == (3, 3)
    np.testing.assert_array_equal(lo[0], [1.0, 1.0, 0.0])
    assert np.ndim(dez(0.3, -1.0, 1.0)) == 0


# --------------------------------------------------------------------------- bad input

@pytest.mark.parametrize("call, match", [
    (lambda: dez(0.0, 0.0, 1.0), r"'a'.*a=0\.0"),
    (lambda: dez(0.0, 1.0, 2.0), r"'a'.*a=1\.0"),
    (lambda: dez(0.0, -1.0, -0.5), r"'b'.*b=-0\.5"),
    (lambda: dez(0.0, [-1.0, 0.5], 1.0), r"'a'.*a=0\.5"),
    (lambda: dez_interval(0.0, -1.0, 0.0), r"'b'.*b=0\.0"),
    (lambda: dez(np.nan, -1.0, 1.0), r"'x'.*NaN"),
    (lambda: elementary_max(1.0, -0.5, -1.0, 1.0), r"'beta'.*beta=-0\.5"),
    (lambda: elementary_max(1.0, [1.0, -2.0], -1.0, 1.0), r"'beta'.*beta=-2\.0"),
    (lambda: elementary_max(1.0, np.inf, -1.0, 1.0), r"'beta'.*inf"),
    (lambda: sign_form(1.0, -np.inf, 1.0), r"'a'.*-inf"),
    (lambda: optimal_torque(1.0, 1.0, -1.0, -1.0, 1.0), r"'xi'.*xi=-1\.0"),
    (lambda: optimal_torque(1.0, 1.0, 1.0, 5.0, 10.0), r"'tau_min'.*tau_min=5\.0"),
    (lambda: optimal_torque(1.0, 1.0, 1.0, -5.0, -1.0), r"'tau_max'.*tau_max=-1\.0"),
    (lambda: dez("abc", -1.0, 1.0), r"'x'.*real"),
])
def test_bad_input_raises_with_clear_message(call, match):
    with pytest.raises(OcframeError, match=match):
        call()
