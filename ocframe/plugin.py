"""The plugin authors' API: everything a cost, constraint, parameterization or checker imports.

A plugin -- the standard ones in ``plugins/ocframe_std`` as much as a third party's -- imports
from here (or from ``ocframe``) and nowhere else, so the layers below (``ocframe.core``,
``ocframe.transcription``, ...) may be reorganized without breaking plugins. This module only
re-exports; ocframe's own modules never import it (see tests/test_plugins.py).

    from ocframe.plugin import Contribution, Integral, Option, Plugin

    def build(ctx, opts):
        return Contribution(terms=[Integral("J_j", sum(j**2 for j in ctx.qddd) / 2)])

    plugin = Plugin("min-jerk", "Minimum jerk", {"weights": Option(1.0, "w_i", kind="floats")},
                    build=build)

The names, by what they are for (docs/plugins.md explains each with examples):

The protocol (every plugin)
    ``Plugin`` (the object an entry point names; its optional ``pmp`` hook describes a cost's
    Lagrangian to the maximum-principle checker), ``Option`` and ``REQUIRED`` (declared options),
    ``check_options`` (a plugin's options with defaults filled in and checked, for a plugin that
    composes another), ``Context`` (what ``build`` receives), ``Contribution`` and its parts
    ``Integral``, ``PointwiseConstraint``, ``Auxiliary``, and ``AT``, the names of the point sets.

Errors
    ``OcframeError`` (bad input: raise it, or ``ctx.error(option, message)``, for bad options),
    ``PluginError`` (a plugin that cannot be found or does not follow the protocol).

Other plugins
    ``load_plugin(group, name)``: an installed plugin through the registry, as a problem file
    would get it (a cost composed of others, e.g. ``mixed``); ``available_plugins(group)``.

Parameterizations
    ``Transcription`` (what ``build`` returns), ``add_pointwise_variables``,
    ``add_constraint_family`` (rows over any grouping of variables, compiled once),
    ``guess_trajectory`` (the problem's initial guess as functions of time), ``interval_of``
    (the interval of a partition that holds each time), ``locate_in_elements`` (each time's
    element, its fraction of it and its length), and ``spline``, the paper's C3 quartic
    spline (``spline.knots``, ``spline.basis``, ``spline.gauss_legendre``, ``spline.fit``, ...).

Recorded movements
    ``read_record`` (a CSV record, with one-line errors), ``hinge_interpolant`` (its
    piecewise-linear interpolant in closed form, a SymPy expression of ``ctx.t``).

Checkers
    ``Solution`` (what ``check`` receives), ``load_model`` and ``Model``, ``physics_report``
    (equations-of-motion residual and conservation laws of a trajectory), ``elementary_max``
    (the maximizers of the maximum principle's elementary problem, formula (18)).
"""
from ocframe.analysis.pmp import elementary_max
from ocframe.core.errors import OcframeError, PluginError
from ocframe.core.protocols import (
    AT,
    REQUIRED,
    Auxiliary,
    Context,
    Contribution,
    Integral,
    Option,
    Plugin,
    PointwiseConstraint,
    check_options,
)
from ocframe.core.registry import available as available_plugins
from ocframe.core.registry import load as load_plugin
from ocframe.model.model import Model, load_model
from ocframe.model.physics import physics_report
from ocframe.problem.records import hinge_interpolant, read_record
from ocframe.results.solution import Solution
from ocframe.transcription import spline
from ocframe.transcription.assembly import (
    Transcription,
    add_constraint_family,
    add_pointwise_variables,
    guess_trajectory,
)
from ocframe.transcription.spline import interval_of, locate_in_elements

__all__ = [  # noqa: RUF022 -- grouped as the docstring groups them, not sorted
    # the protocol
    "Plugin", "Option", "REQUIRED", "check_options", "Context", "Contribution", "Integral",
    "PointwiseConstraint", "Auxiliary", "AT",
    # errors
    "OcframeError", "PluginError",
    # other plugins
    "load_plugin", "available_plugins",
    # parameterizations
    "Transcription", "add_pointwise_variables", "add_constraint_family", "guess_trajectory",
    "interval_of", "locate_in_elements", "spline",
    # recorded movements
    "read_record", "hinge_interpolant",
    # checkers
    "Solution", "load_model", "Model", "physics_report", "elementary_max",
]
