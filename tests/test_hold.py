"""Dense mode's economy: each path constraint held between the knots only on the subintervals where
it runs near its bound (held_pieces / held_points), the equations of motion dropped where nothing
else reads the torques (drop_unread_torques), refinement rounds warm-started -- and the answer the
same as holding everything everywhere."""
from pathlib import Path

import numpy as np
import pyomo.environ as pyo
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ocframe import build, load_problem, solve
from ocframe.transcription.assembly import Transcription, held_points

DATA = Path(__file__).resolve().parent / "data"


@settings(max_examples=60, deadline=None)
@given(N=st.integers(1, 12), per=st.integers(0, 6), rows=st.integers(1, 4), data=st.data())
def test_held_points_are_the_knots_and_the_points_inside_held_pieces(N, per, rows, data):
    """Against a plain loop over intervals: row r is held at a point if it is a knot or lies in
    [k_i, k_i+1) of a piece i held for that row (the last piece closed); a point is kept if some
    row is held there."""
    T = data.draw(st.floats(0.1, 10.0))
    knots = np.linspace(0.0, T, N + 1)
    inner = (knots[:-1, None] + (np.arange(1, per + 1) / (per + 1))[None, :] * T / N).ravel()
    times = np.sort(np.concatenate([knots, inner]))
    is_knot = np.isin(times, knots)
    pieces = [data.draw(st.sets(st.integers(0, N - 1))) for _ in range(rows)]
    tr = Transcription(model=None, times=times, sets={"knots": np.nonzero(is_knot)[0]}, weights=None,
                       sample=None, knots=knots)
    got, mask = held_points(tr, np.arange(len(times)), pieces, rows)
    want = [[bool(is_knot[p] or any(knots[i] <= t < knots[i + 1] or (i == N - 1 and t == T) for i in held))
             for held in pieces] for p, t in enumerate(times)]
    assert got.tolist() == [p for p, w in enumerate(want) if any(w)]
    assert mask.tolist() == [w for w in want if any(w)]


def test_holding_near_the_bound_reaches_the_optimum_of_holding_everywhere():
    """Bryson-Denham (x <= 1/9 active on [1/3, 2/3], J = 4) on the spline in dense mode: held only
    where it runs near its bound, the state bound is left out of most subintervals, and the optimum,
    its violation on the grid and its value are those of holding it at every point."""
    def run(margin):
        p = load_problem(DATA / "state_constrained.toml", {"scheme": "spline-c3"})
        if margin is not None:
            p.solver["hold_margin"] = margin
        return solve(p)

    near, everywhere = run(None), run(float("inf"))
    for sol in (near, everywhere):
        assert sol.success
        assert sol.violations["c3_joint_range.q"]["relative"] <= 1e-6
    held = near.extra["refinement"][0]["held_pieces"]["c3_joint_range.q"]
    assert 0 < held < 10  # of N = 10 subintervals
    assert "held_pieces" not in everywhere.extra["refinement"][0]
    assert near.objective == pytest.approx(everywhere.objective, rel=1e-5)
    assert near.objective == pytest.approx(4.0, rel=2e-2)


def test_hold_margin_must_be_a_fraction():
    p = load_problem(DATA / "state_constrained.toml", {"scheme": "spline-c3"})
    p.solver["hold_margin"] = -1
    with pytest.raises(Exception, match=r"\[solver\] hold_margin: expected a fraction >= 0"):
        solve(p)


def test_torques_only_the_dynamics_read_are_dropped_and_set_by_inverse_dynamics():
    """The double integrator x'' = u on the spline in dense mode, no torque bound: the cost reads u
    at its Gauss points only, so the dense points' equations of motion are dropped (fewer rows,
    u fixed there), and after the solve u there is x'' (the rotor's inertia is 1), to 1e-9."""
    p = load_problem(DATA / "state_constrained.toml", {"scheme": "spline-c3"})
    b = build(p)
    tr = b.transcription
    dropped = tr.unread_tau
    assert len(dropped) > 0
    assert not np.isin(dropped, tr.sets["quadrature"]).any()
    assert len(tr.model.dynamics) == len(tr.sets["dynamics"]) - len(dropped)
    assert all(tr.model.tau[int(p_), 0].fixed for p_ in dropped)
    from ocframe.solver.ipopt import solve_built

    assert solve_built(b).success
    u = np.array([tr.model.tau[int(i), 0].value for i in dropped])
    qdd = np.array([pyo.value(tr.model.qdd[int(i), 0]) for i in dropped])
    assert np.abs(u).max() > 1.0  # the torques were set, not left at their start
    assert np.allclose(u, qdd, atol=1e-9)


class _FakeRound:
    """What refine_dense reads of a solved round: its grid violations and slacks per family."""

    def __init__(self, t, rel, slack):
        from ocframe import Solution

        self.violation_rows = (t, rel)
        self.family_rows = {"c3_joint_range.q": (rel[:, None], slack[:, None])}
        self.violating_times = Solution.violating_times.__get__(self)
        self.knots, self.duration, self.status, self.status_msg = np.linspace(0.0, 1.0, 11), 1.0, 0, "ok"
        self.violations = {"c3_joint_range.q": {"relative": float(rel.max())}}
        self.iterations, self.wall_time_s, self.cpu_time_s, self.eval_time_s, self.extra = 10, 0.0, 0.0, 0.0, {}


@pytest.mark.parametrize("violated_at_a_point, resolves", [(False, False), (True, True)])
def test_refinement_stops_once_the_grid_is_held_even_if_more_rows_come_near_their_bounds(
        monkeypatch, violated_at_a_point, resolves):
    """A round whose grid holds every path constraint is an optimum of the problem with more rows
    held (rows it satisfies, zero multipliers): refinement ends there instead of solving again. A
    violation left at one of the constraint points already added (on a subinterval where the family
    is not held yet) is no such grid: refinement holds it there and solves again."""
    import ocframe.solver.refine as R

    p = load_problem(DATA / "state_constrained.toml", {"scheme": "spline-c3"})
    p.parameterization.options["mode"] = "dense"
    t = np.linspace(0.0, 1.0, 501)
    slack = np.ones_like(t)
    slack[(t > 0.55) & (t < 0.6)] = 0.01  # runs near its bound on subinterval 5, not held yet
    rel = np.zeros_like(t)
    if violated_at_a_point:
        rel[t == 0.556] = 1e-3
        p.parameterization.options["extra_times"] = [0.556]
    p.hold = {"c3_joint_range.q": [[2, 3]]}

    calls = []

    class OneSolve(R.Stage):  # a single-phase problem whose every round holds its grid
        name, problems, solver, n_points, warm_rounds = "state_constrained.toml", [p], p.solver, 100, True

        def parts(self, sol):
            return [sol]

        def solve(self, guess, warm):
            calls.append("solve")
            return _FakeRound(t, np.zeros_like(t), np.ones_like(t))

        def continued(self, new, earlier):
            return new

    out = R.refine_dense(OneSolve(), _FakeRound(t, rel, slack), None)
    assert ("solve" in calls) == resolves
    assert len(out.extra["refinement"]) == (2 if resolves else 1)
