"""The handstand in dense mode: between the knots, where the paper reports infringements, ocframe
holds the torque bounds and the unilateral contact to 1e-6 (relative to the bound, floor 1) on the
grid of 50 points per subinterval. Long solves (refinement rounds included), at the issue's N = 20:
measured 23 s (alpha = 1: knots-mode start + 3 rounds, 159 iterations) and 70-80 s (alpha = 0.01:
knots-mode start + 3 rounds, 509 iterations) end to end on the 2-core machine; the main command's
problem (constrained.toml on its defaults, dense mode) about 30 s idle (340 iterations)."""
from pathlib import Path

import pytest

from ocframe import solve

FREE = Path(__file__).resolve().parent.parent / "examples" / "handstand" / "free.toml"
CONSTRAINED = FREE.parent / "constrained.toml"


@pytest.mark.slow
@pytest.mark.parametrize("alpha", [1.0, 0.01])
def test_dense_mode_has_no_violation_between_knots(alpha):
    sol = solve(FREE, overrides={"alpha": alpha, "N": 20, "mode": "dense"})
    # Optimal, or converged to Ipopt's acceptable tolerances in a refinement round (seen on CI:
    # the refined re-solves are not bitwise reproducible across processes).
    assert sol.status in (0, 1), sol.status_msg
    fams = {k: v for k, v in sol.violations.items() if k.endswith((".tau", ".contact"))}
    assert {k.split(".")[1] for k in fams} == {"tau", "contact"}
    for name, v in fams.items():
        assert v["relative"] <= 1e-6, (name, v)
    # Every other path constraint too (joint ranges, ground clearance).
    assert max(v["relative"] for v in sol.violations.values()) <= 1e-6
    assert sol.extra["refinement"][-1]["added_points"] == 0


@pytest.mark.slow
def test_main_command_problem_is_dense_and_valid():
    """What `ocframe solve` with no argument solves: constrained.toml on its own defaults is a dense
    solve from the file's guess whose every path constraint holds on the grid, at J = 0.558674:
    the optimum OpenBLAS's Haswell, Sandybridge and Nehalem kernels all reach from that start (393,
    372, 370 iterations; from a knots-mode start they reached 0.559364, 0.558939, 0.558580), below
    the 0.5710 dense mode reached before it was the default."""
    sol = solve(CONSTRAINED)
    assert sol.status in (0, 1), sol.status_msg
    assert sol.parameterization["mode"] == "dense" and sol.parameters["alpha"] == 0.01
    assert "dense_start" not in sol.extra  # no knots-mode start: the file says dense_start = "guess"
    assert max(v["relative"] for v in sol.violations.values()) <= 1e-6
    assert sol.costs["J"] == pytest.approx(0.558674, rel=1e-4)
