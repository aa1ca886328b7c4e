"""The energetic cost J_e = integral sum xi_i |q_i' tau_i| dt in its two forms (tests/data/plugins/
rotor_energetic.toml: the rotor q'' = tau moved 0 -> 1 at rest in 1 s with |tau| <= 8, whose continuous
optimum is bang-coast-bang with J_e = 1.372583 J):

* ``split`` (exact slacks p+ - p- = q' tau) and ``smooth`` (sqrt((q' tau)^2 + eps^2)) reach the same
  optimum as eps -> 0;
* the reported ``J_e`` (recomputed on the dense grid after the solve) is the integral of |q' tau|
  computed here independently from ``sol.trajectory``; ``J_e_quadrature`` is the optimized term.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from ocframe import solve

PROBLEM = Path(__file__).resolve().parent / "data" / "plugins" / "rotor_energetic.toml"
J_E_CONTINUOUS = 1.372583  # (b t1)^2 with b = 8, t1 = (1 - sqrt(1 - 4/8)) / 2
FINE = np.linspace(0.0, 1.0, 20001)


def work(sol, t=FINE):
    """integral of |q' tau| from the solution's trajectory, by the trapezoid rule on a fine grid."""
    tr = sol.trajectory(t)
    return float(np.trapezoid(np.abs(tr["qd"][:, 0] * tr["tau"][:, 0]), t))


@pytest.fixture(scope="module", params=["spline-c3", "collocation"])
def scheme(request):
    return request.param


@pytest.fixture(scope="module")
def split(scheme):
    sol = solve(PROBLEM, overrides={"scheme": scheme})
    assert sol.success, sol
    return sol


@pytest.fixture(scope="module")
def smooth(scheme):
    out = {}
    for eps in (1.0, 0.1, 0.01):
        sol = solve(PROBLEM, overrides={"scheme": scheme, "method": "smooth", "epsilon": eps})
        assert sol.success, (eps, sol)
        out[eps] = sol
    return out


def test_split_is_near_the_continuous_optimum(split):
    # N = 10 on a bang-coast-bang control: within a few % of the continuous value, and above it
    assert J_E_CONTINUOUS * (1 - 1e-3) < split.costs["J_e"] < J_E_CONTINUOUS * 1.05
    # bang at both ends: the torque bound is reached where it is imposed (spline-c3: at the knots)
    fam = split.multipliers["c1_torque_bounds.tau"]
    tau = split.trajectory(np.asarray(fam["t"]))["tau"][:, 0]
    assert tau.max() == pytest.approx(8.0, abs=1e-6) and tau.min() == pytest.approx(-8.0, abs=1e-6)


def test_reported_work_is_the_integral_of_the_power(split, smooth):
    for sol in [split, *smooth.values()]:
        assert sol.costs["J_e"] == pytest.approx(work(sol), rel=1e-3)


def test_quadrature_value_of_the_split_form(split, scheme):
    """The optimized split term is the quadrature of p+ + p- = |q' tau|: for the spline (Gauss
    points inside C3 pieces) it matches the dense integral closely."""
    assert split.costs["J_e_quadrature"] == pytest.approx(split.objective, rel=1e-12)
    rel = 1e-4 if scheme == "spline-c3" else 2e-3
    assert split.costs["J_e_quadrature"] == pytest.approx(work(split), rel=rel)


def test_smooth_converges_to_split(split, smooth):
    eps = sorted(smooth, reverse=True)
    # the optimized smooth objective (which carries about eps T of smoothing) ...
    gap_obj = [abs(smooth[e].objective - split.objective) for e in eps]
    # ... and the exact work of the smooth optimum, both approach the split optimum
    gap_work = [abs(smooth[e].costs["J_e"] - split.costs["J_e"]) for e in eps]
    gap_traj = [np.abs(smooth[e].trajectory(FINE)["q"] - split.trajectory(FINE)["q"]).max() for e in eps]
    for gaps in (gap_obj, gap_work, gap_traj):
        assert all(a > b for a, b in zip(gaps, gaps[1:])), gaps
    assert gap_obj[-1] < 0.01 * split.objective  # eps = 0.01: within 1 %
    assert gap_work[-1] < 0.01 * split.costs["J_e"]
    assert gap_obj[0] > 0.1 * split.objective  # eps = 1 is far: the test can tell the forms apart
    # the smooth objective overestimates the work it optimizes: sqrt(x^2 + eps^2) >= |x|
    for e in eps:
        assert smooth[e].objective >= smooth[e].costs["J_e"] - 1e-6
