"""The ``joint-speed`` constraint plugin (plugins/ocframe_std/speed.py): |q'| <= v along the path.

The check is a closed form: the double integrator (tests/data/rotor.toml, q'' = tau) moved from
q = 0 to q = D at rest to rest in minimum time with |tau| <= a and |q'| <= v takes the trapezoidal
profile's T = D/v + v/a when D > v^2/a (accelerate, cruise at v, decelerate), and the bang-bang
2 sqrt(D/a) otherwise (the speed bound is then inactive). Collocation (hermite-simpson, N = 20,
dense mode, a free duration) cannot put a jump of tau between its points, so the switching elements
take a little longer: measured T / T* - 1 = 1.08e-3 (D = 1, a = 1, v = 0.5; 2.6e-4 at N = 40, the
scheme's h^2), 1.3e-3 (D = 1.3, a = 2, v = 0.7) and 7.2e-4 for the bang-bang case. ``dense_points
= 2`` lets refinement hold q' between the collocation points in 4 rounds (without, q' overshoots
the bound by 2e-3 between them after the 5 rounds).
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from ocframe import OcframeError, solve

DATA = Path(__file__).resolve().parent / "data"
TOL = 2e-3  # relative: the collocation's switching elements (module docstring)


def _problem(tmp_path, D, a, speed, name="p.toml"):
    """The minimum-time double integrator with a joint-speed table ``speed`` (TOML lines)."""
    path = tmp_path / name
    path.write_text(f"""model = "{(DATA / "rotor.toml").as_posix()}"
duration = {{ guess = 2.0, lower = 0.2, upper = 20.0 }}
[parameterization]
plugin = "collocation"
N = 20
dense_points = 2
[cost]
plugin = "minimum-time"
[[constraints]]
plugin = "torque-bounds"
lower = {-a}
upper = {a}
[[constraints]]
plugin = "joint-speed"
{speed}
[[constraints]]
plugin = "initial-state"
q = 0.0
qd = 0.0
[[constraints]]
plugin = "final-state"
q = {D}
qd = 0.0
""")
    return path


def _closed_form(D, a, v):
    return D / v + v / a if D > v * v / a else 2 * math.sqrt(D / a)


def _check(sol, D, a, v):
    T = _closed_form(D, a, v)
    assert sol.success, sol
    assert T * (1 - 1e-6) < sol.duration < T * (1 + TOL), (sol.duration, T)
    assert sol.violations["c2_joint_speed.qd"]["relative"] <= 1e-6, sol.violations
    assert sol.violations["c2_joint_speed.qd"]["unit"] == "rad/s"
    tr = sol.trajectory()
    assert np.abs(tr["qd"][:, 0]).max() <= v * (1 + 1e-6)
    assert tr["q"][-1, 0] == pytest.approx(D, abs=1e-8)
    return T


@pytest.mark.parametrize("D, a, v", [(1.0, 1.0, 0.5), (1.3, 2.0, 0.7), (1.0, 1.0, 2.0)])
def test_minimum_time_under_a_speed_limit_is_the_trapezoid(tmp_path, D, a, v):
    sol = solve(_problem(tmp_path, D, a, f'unit = "rad"\nlimits = {{ x = [{-v}, {v}] }}'))
    _check(sol, D, a, v)
    tr = sol.trajectory()
    t, qd, h = tr["t"], tr["qd"][:, 0], sol.duration / 20
    if D > v * v / a:  # the cruise at v between the elements of the switches (q' within 1e-3 v there)
        cruise = (t > v / a + h) & (t < sol.duration - v / a - h)
        assert cruise.any() and qd[cruise].min() > v * (1 - 1e-2)
    else:  # the bang-bang peak sqrt(a D), below v (the switching element rounds it: 0.97 measured)
        assert qd.max() == pytest.approx(math.sqrt(a * D), rel=0.05) and qd.max() < 0.9 * v


def test_degrees_and_lower_upper_are_the_same_bound(tmp_path):
    D, a, v = 1.0, 1.0, 0.5
    rad = solve(_problem(tmp_path, D, a, f'unit = "rad"\nlower = {-v}\nupper = [{v}]', "rad.toml"))
    deg = solve(_problem(tmp_path, D, a, f"limits = {{ x = [{-math.degrees(v)}, {math.degrees(v)}] }}",
                         "deg.toml"))  # unit = "deg", the default: deg/s
    _check(rad, D, a, v)
    _check(deg, D, a, v)
    assert deg.duration == pytest.approx(rad.duration, rel=1e-7)


@pytest.mark.parametrize("speed, message", [
    ('limits = { knee = [-300.0, 300.0] }',
     (r"p\.toml: \[\[constraints\]\] #2 \(joint-speed\): plugin 'joint-speed', option 'limits': "
      r"unknown joint 'knee'; the joints are x")),
    ('limits = { x = [300.0, -300.0] }',
     r"plugin 'joint-speed', option 'limits\.x': expected a pair \[lower, upper\] with lower <= upper"),
    ("lower = 300.0\nupper = -300.0",
     (r"plugin 'joint-speed', option 'lower': joint x: lower bound 300\.0 above upper bound -300\.0; "
      r"give lower <= upper")),
    ('unit = "rpm"\nlimits = { x = [-1.0, 1.0] }',
     r"plugin 'joint-speed', option 'unit': expected one of 'deg', 'rad', given 'rpm'"),
    ("lower = [-1.0, -1.0]",
     r"plugin 'joint-speed', option 'lower': expected a number or 1 numbers, one per coordinate \(x\); given 2"),
    ("limits = { x = [-1.0, 1.0] }\nupper = 1.0",
     (r"plugin 'joint-speed', option 'limits': give either limits = \{ joint = \[lower, upper\] \} or "
      r"lower/upper, not both")),
    ("",
     r"plugin 'joint-speed', option 'limits': expected at least one joint = \[lower, upper\]"),
])
def test_bad_input_is_one_line_naming_the_option(tmp_path, speed, message):
    with pytest.raises(OcframeError, match=message) as err:
        solve(_problem(tmp_path, 1.0, 1.0, speed))
    assert "\n" not in str(err.value)
