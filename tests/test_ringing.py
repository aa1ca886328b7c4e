"""The ringing figure of the physics report: zero for a force as smooth as a quadratic, 8a/3 for
one that alternates by +-a between neighbouring points, whatever the spacing of the points."""
from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from ocframe.model.physics import ringing

times = st.lists(st.floats(0.01, 1.0), min_size=5, max_size=30).map(lambda h: np.cumsum([0.0] + h))


@settings(max_examples=60, deadline=None)
@given(t=times, a=st.floats(-1e3, 1e3), b=st.floats(-1e3, 1e3), c=st.floats(-1e3, 1e3))
def test_a_quadratic_does_not_ring(t, a, b, c):
    f = a + b * t + c * t * t
    scale = max(1.0, float(np.abs(f).max()))
    assert ringing(t, f).max() <= 1e-7 * scale


@settings(max_examples=60, deadline=None)
@given(n=st.integers(5, 40), h=st.floats(1e-3, 1.0), amp=st.floats(1.0, 1e3), c=st.floats(-10, 10))
def test_alternation_between_points_rings_by_eight_thirds_of_its_amplitude(n, h, amp, c):
    t = np.arange(n) * h
    f = c * t * t + amp * (-1.0) ** np.arange(n)
    dev = ringing(t, f)[:, 0]
    assert np.allclose(dev[2:-2], 8 * amp / 3, rtol=1e-6)
    assert np.all(dev[:2] == 0) and np.all(dev[-2:] == 0)  # no two neighbours on a side: not judged


def test_smooth_motion_rings_at_the_third_order_of_the_spacing():
    """A smooth force (a sine) sampled ever finer: the deviation from the neighbours' quadratic is
    the quadratic's own error, O(h^3) -- halving h divides it by about 8."""
    devs = []
    for n in (41, 81, 161):
        t = np.linspace(0.0, 1.0, n)
        devs.append(ringing(t, np.sin(3 * t)).max())
    rates = np.log2(np.array(devs[:-1]) / np.array(devs[1:]))
    assert np.all(rates > 2.7)


def _fake_solution(knots, t, forces):
    from types import SimpleNamespace

    return SimpleNamespace(knots=list(knots), extra={"point_forces": {"t": list(t), **forces}})


def test_element_ringing_marks_the_elements_of_an_alternating_stretch_and_both_sides_of_its_ends():
    """Mesh refinement splits the elements whose points ring (refine.element_ringing): a smooth force
    marks none; a force alternating by +-a on the points of elements 3 and 4 (of 8, Hermite-Simpson's
    layout: ends and midpoints) marks those elements by 8a/3 and their neighbours, whose stencils
    reach into the stretch, by less; an element end counts for the elements on both of its sides."""
    from ocframe.solver.refine import element_ringing

    knots = np.linspace(0.0, 1.0, 9)
    t = np.linspace(0.0, 1.0, 17)  # ends and midpoints
    smooth = 300.0 + 50.0 * t - 20.0 * t * t
    assert np.all(element_ringing(_fake_solution(knots, t, {"F_y_toe": smooth.tolist()})) < 1e-9)
    wiggle = smooth.copy()
    wiggle[7:10] += 40.0 * np.array([1.0, -1.0, 1.0])  # the points of element 3 and the start of 4
    out = element_ringing(_fake_solution(knots, t, {"F_x_toe": smooth.tolist(), "F_y_toe": wiggle.tolist()}))
    assert out.shape == (8,)
    assert out[3] == out.max() and out[4] == out.max()  # t[8] = 0.5 ends element 3 and starts 4
    assert np.all(out[[0, 7]] < 1e-9)  # beyond the stencils' reach


def test_ringing_tol_is_checked_and_auto_is_two_percent_of_the_body_weight():
    import pytest

    from ocframe.core.errors import OcframeError
    from ocframe.solver.refine import ringing_tol

    assert ringing_tol({}, "x.toml", 663.0) == pytest.approx(13.26)
    assert ringing_tol({"ringing_tol": "off"}, "x.toml", 663.0) == np.inf
    assert ringing_tol({}, "x.toml", 0.0) == np.inf  # no weight, no scale: off, not 0 N
    assert ringing_tol({"ringing_tol": 5}, "x.toml", 663.0) == 5.0
    for bad in (-1.0, "loud", True):
        with pytest.raises(OcframeError, match=r"x\.toml: \[solver\] ringing_tol: expected a positive force in N"):
            ringing_tol({"ringing_tol": bad}, "x.toml", 663.0)


def test_an_element_that_two_splits_in_a_row_did_not_quiet_is_split_no_more():
    """refine.ringing_strikes: a split that left more than 90 % of its element's ringing is a strike
    for both halves, one that left less clears them, an unsplit element keeps its count; two
    strikes in a row stop the splitting for ringing there (a jump, chattering torques), one (an
    impact's boundary layer that smaller elements then resolve) does not."""
    from ocframe.solver.refine import STALL_STRIKES, ringing_strikes

    assert STALL_STRIKES == 2
    frac0 = np.linspace(0.0, 1.0, 5)  # 4 elements, 1 and 2 split
    ring0 = np.array([0.0, 40.0, 40.0, 20.0])
    assert ringing_strikes(frac0, ring0, None).tolist() == [0, 0, 0, 0]
    earlier = (frac0, ring0, np.array([False, True, True, False]), np.array([0, 0, 1, 1]))
    frac1 = np.array([0.0, 0.25, 0.375, 0.5, 0.625, 0.75, 1.0])
    # element 1's halves ring 39 and 45 (strikes), element 2's 30 and 5 (cleared); element 3,
    # unsplit, keeps its strike whatever it rings
    ring1 = np.array([0.0, 39.0, 45.0, 30.0, 5.0, 50.0])
    strikes = ringing_strikes(frac1, ring1, earlier)
    assert strikes.tolist() == [0, 1, 1, 0, 0, 1]
    earlier1 = (frac1, ring1, np.array([False, True, False, True, False, True]), strikes)
    frac2 = np.array([0.0, 0.25, 0.3125, 0.375, 0.5, 0.5625, 0.625, 0.75, 0.875, 1.0])
    ring2 = np.array([0.0, 38.0, 12.0, 45.0, 29.0, 1.0, 5.0, 46.0, 20.0])
    assert ringing_strikes(frac2, ring2, earlier1).tolist() == [0, 2, 0, 1, 1, 0, 0, 2, 0]
