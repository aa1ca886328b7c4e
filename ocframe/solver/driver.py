"""``solve(problem) -> Solution``: build the Pyomo model, hand it to Ipopt, keep everything.

The pipeline, one module per step: ``ocframe.transcription.build`` (problem -> Pyomo model),
``ocframe.solver.ipopt`` (the solver backend), ``ocframe.solver.reading`` (the result),
``ocframe.solver.refine`` (dense mode's rounds, collocation's mesh rounds). In dense mode the problem
is solved first in knots mode (``knots_start``).

A failed or interrupted solve is data, not an exception: it returns a Solution with
``success = False`` and Ipopt's own status, which ``save`` writes like any other. Bad input raises
:class:`ocframe.OcframeError` before Ipopt starts.
"""
from __future__ import annotations

import copy
import math

from ocframe.core.collector import collector_paused
from ocframe.core.errors import OcframeError
from ocframe.problem.files import load_problem
from ocframe.problem.modes import starts_from_knots
from ocframe.problem.phases import PhasedProblem
from ocframe.problem.problem import Problem
from ocframe.results.solution import Solution
from ocframe.solver.ipopt import solve_built
from ocframe.solver.phases import solve_phases
from ocframe.solver.refine import (
    Stage,
    count_earlier,
    held_pieces,
    hold_margin,
    refine_dense,
    refine_mesh,
    residual_tol,
)
from ocframe.transcription.build import build


@collector_paused()
def solve(problem, *, guess=None, progress=None, overrides=None) -> "Solution":
    """Solve a problem (a Problem or the path of a problem file). ``progress(it, obj, inf_pr,
    inf_du)`` is called at each Ipopt iteration; ``guess`` may be a Solution to start from.
    In dense mode the same problem is solved first in knots mode and the dense solve starts from
    that optimum (see knots_start), then refines (refine_dense); iterations and wall time add up.
    A multi-phase problem (ocframe.problem.phases) is solved as one NLP over all its phases. A
    Problem passed in is left as it was: refinement lays its rounds out on a copy."""
    if not isinstance(problem, (Problem, PhasedProblem)):
        problem = load_problem(problem, overrides)
    if isinstance(problem, PhasedProblem):
        return solve_phases(problem, guess=guess, progress=progress)
    problem = copy.deepcopy(problem)
    residual_tol(problem.solver, problem.path.name, [problem])  # bad input fails before the first solve
    guess, start = knots_start(problem, guess, progress)
    if start is not None and start.message == "interrupted by the user":
        return start
    # Held near their bounds from the knots-mode start on; from a given start, everywhere at first.
    problem.hold = None
    margin = hold_margin(problem) if start is not None and start.status in (0, 1) else math.inf
    if math.isfinite(margin):
        problem.hold = held_pieces(start, None, margin, float(problem.solver.get("refine_tol", 1e-6)))
    stage = SinglePhase(problem, progress)
    sol = stage.solve(guess, warm=False)
    if start is None:
        return refine_mesh(stage, refine_dense(stage, sol, progress), progress)
    count_earlier(sol, start)
    sol = refine_dense(stage, sol, progress, base_iterations=start.iterations)
    sol.extra["dense_start"] = {"mode": "knots", "status": start.status_msg, "J": start.costs.get("J"),
                                "iterations": start.iterations, "wall_time_s": start.wall_time_s,
                                "cpu_time_s": start.cpu_time_s,
                                "used": start.status in (0, 1)}
    return refine_mesh(stage, sol, progress)


class SinglePhase(Stage):
    """A single-phase problem as the refinement loops see it (ocframe.solver.refine.Stage)."""

    warm_rounds = True

    def __init__(self, problem, progress):
        self.problems, self.progress, self.name, self.n_points = [problem], progress, problem.path.name, 0

    @property
    def solver(self):
        return self.problems[0].solver

    @solver.setter
    def solver(self, value):
        self.problems[0].solver = value

    def parts(self, sol):
        return [sol]

    def solve(self, guess, warm):
        built = build(self.problems[0], guess)
        self.n_points = len(built.transcription.times)
        return solve_built(built, progress=self.progress, warm=guess if warm else None)

    def continued(self, new, earlier):
        count_earlier(new, earlier)
        return new


def knots_start(problem, guess, progress):
    """Dense mode starts from the knots-mode optimum of the same problem (``[solver] dense_start =
    "knots"``, the default; ``"guess"`` starts from the problem's guess). From the file's guess
    the dense solve ends in worse local minima (docs/benchmarks.md). A Solution
    passed as ``guess`` (continuation) is used as it is: a neighbouring dense optimum is the
    better start. Returns the guess to use and the knots-mode Solution (None when not used); a
    failed knots solve leaves the guess as it was."""
    choice = problem.solver.get("dense_start", "knots")
    if choice not in ("knots", "guess"):
        raise OcframeError(f"{problem.path.name}: [solver] dense_start: expected \"knots\" or \"guess\", "
                           f"given {choice!r}")
    if isinstance(guess, Solution) or not starts_from_knots(problem):
        return guess, None
    knots = copy.deepcopy(problem)
    knots.parameterization.options["mode"] = "knots"
    knots.parameterization.options.pop("extra_times", None)
    start = solve_built(build(knots, guess), progress=progress)
    return (start if start.status in (0, 1) else guess), start
