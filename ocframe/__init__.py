"""ocframe: optimal control of planar multibody movement, SymPy -> Pyomo -> cyipopt.

Data flows one way: model (SymPy tree) -> problem (declarative) -> parameterization plugin
(a Pyomo model) -> solver backend (cyipopt, ``OcframeNLP``) -> Solution -> checkers and plots.

    import ocframe
    model = ocframe.load_model("examples/handstand/gymnast.toml")
    sol = ocframe.solve("examples/handstand/free.toml", overrides={"alpha": 0.01})
"""
from ._errors import OcframeError, PluginError
from ._model import Model, load_model
from ._nlp import OcframeNLP
from ._problem import Problem, load_problem
from ._registry import available as available_plugins
from ._registry import load as load_plugin
from ._build import build
from ._solution import Solution
from ._solve import solve
from .protocols import (Auxiliary, Context, Contribution, Integral, Option, Plugin,
                        PointwiseConstraint)

__all__ = [
    "OcframeError", "PluginError",
    "Model", "load_model",
    "Problem", "load_problem",
    "build", "solve", "Solution", "OcframeNLP",
    "available_plugins", "load_plugin",
    "Plugin", "Option", "Context", "Contribution", "Integral", "PointwiseConstraint", "Auxiliary",
]
__version__ = "0.1.0"
