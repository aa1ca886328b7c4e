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
