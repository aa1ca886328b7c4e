"""The one rule for a problem's mode: the file's ``mode``, else its parameterization plugin's own
default. Dense mode holds the path constraints between the points too; every step that asks
(the knots-mode start, refinement rounds) asks here."""
from __future__ import annotations

import ocframe.core.registry as registry


def mode_of(problem) -> str | None:
    """The problem's mode ("knots", "dense"), or None when its parameterization has no modes."""
    plugin = registry.load("parameterizations", problem.parameterization.plugin)
    option = plugin.options.get("mode")
    if option is None:
        return None
    return problem.parameterization.options.get("mode", option.default)


def refines(problem) -> bool:
    """Whether the problem takes refinement's points: its parameterization has the "refine"
    capability and the problem is in dense mode."""
    plugin = registry.load("parameterizations", problem.parameterization.plugin)
    return "refine" in getattr(plugin, "capabilities", ()) and mode_of(problem) == "dense"


def starts_from_knots(problem) -> bool:
    """Whether a dense solve starts from the same problem's knots-mode optimum: in dense mode, with
    a parameterization that also has a knots mode, unless ``[solver] dense_start = "guess"``."""
    plugin = registry.load("parameterizations", problem.parameterization.plugin)
    option = plugin.options.get("mode")
    return (problem.solver.get("dense_start", "knots") == "knots" and mode_of(problem) == "dense"
            and option is not None and "knots" in (option.choices or ()))
