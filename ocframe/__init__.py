"""ocframe: optimal control of planar multibody movement, SymPy -> Pyomo -> cyipopt.

Data flows one way: model (SymPy tree) -> problem (declarative) -> parameterization plugin
(a Pyomo model) -> solver backend (cyipopt, ``OcframeNLP``) -> Solution -> checkers and plots.

    import ocframe
    model = ocframe.load_model("examples/handstand/gymnast.toml")
    sol = ocframe.solve("examples/handstand/free.toml", overrides={"alpha": 0.01})
"""
from ocframe.core.errors import OcframeError, PluginError
from ocframe.core.protocols import Auxiliary, Context, Contribution, Integral, Option, Plugin, PointwiseConstraint
from ocframe.core.registry import available as available_plugins
from ocframe.core.registry import load as load_plugin
from ocframe.model.model import Model, load_model
from ocframe.problem.files import load_problem
from ocframe.problem.problem import Problem
from ocframe.results.solution import Solution, register_report_view
from ocframe.solver.driver import solve
from ocframe.solver.nlp import OcframeNLP
from ocframe.transcription.build import build

__all__ = [
    "OcframeError", "PluginError",
    "Model", "load_model",
    "Problem", "load_problem",
    "build", "solve", "Solution", "OcframeNLP",
    "available_plugins", "load_plugin",
    "Plugin", "Option", "Context", "Contribution", "Integral", "PointwiseConstraint", "Auxiliary",
]
__version__ = "0.1.0"


def _report_view(sol):
    """A Solution's interactive report, for ``Solution._repr_html_`` in a notebook: ocframe.reports.html
    (and Plotly) imported on the first call, not by ``import ocframe``; that import registers its own
    view in this one's place. The results layer cannot import the reports layer above it; this
    package, above every layer, can."""
    from ocframe.reports.html import report_page

    return report_page(sol)


register_report_view(_report_view)
