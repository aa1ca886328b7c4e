"""ocframe: optimal control of planar multibody movement, SymPy -> Pyomo -> cyipopt.

Data flows one way: model (SymPy tree) -> problem (declarative) -> parameterization plugin
(a Pyomo model) -> solver backend (cyipopt) -> Solution -> checkers and plots.
"""
from ._errors import OcframeError, PluginError

__all__ = ["OcframeError", "PluginError"]
__version__ = "0.1.0"
