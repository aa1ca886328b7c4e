"""Mixed criterion, the paper's (10): J = alpha J_s + (1 - alpha) J_e / E_ref.

Composed from the installed ``sthenic`` and ``energetic`` plugins (loaded through the registry,
like any plugin would), so a change to either shows up here.
"""
from __future__ import annotations

from ocframe import load_plugin
from ocframe.core.protocols import Contribution, Option, Plugin


def build(ctx, opts):
    alpha = opts["alpha"]
    if not 0.0 <= alpha <= 1.0:
        raise ctx.error("alpha", f"expected a weight in [0, 1], given {alpha}")
    if opts["E_ref"] <= 0:
        raise ctx.error("E_ref", f"expected a positive energy in J, given {opts['E_ref']}")
    sthenic = load_plugin("costs", "sthenic")
    energetic = load_plugin("costs", "energetic")
    s = sthenic.build(ctx, {"weights": opts["weights"], "S": opts["S"]})
    for term in s.terms:
        term.coefficient *= alpha
    e = energetic.build(ctx, {"xi": opts["xi"], "method": opts["method"], "epsilon": opts["epsilon"]})
    for term in e.terms:
        term.coefficient *= (1.0 - alpha) / opts["E_ref"]
    if alpha == 1.0:
        # Unweighted slacks would float free (p+ + p- > |q' tau|); J_e is still reported exactly.
        e.terms, e.constraints, e.auxiliaries = [], [], []
    return Contribution(terms=s.terms + e.terms, constraints=s.constraints + e.constraints,
                        auxiliaries=s.auxiliaries + e.auxiliaries, report=e.report)


_s = __import__("ocframe_std.sthenic", fromlist=["plugin"]).plugin.options
_e = __import__("ocframe_std.energetic", fromlist=["plugin"]).plugin.options

plugin = Plugin(
    name="mixed",
    description="Mixture: J = alpha J_s + (1 - alpha) J_e / E_ref (paper eq. 10)",
    options={
        "alpha": Option(1.0, "weight of the sthenic term, in [0, 1]", kind="float"),
        "E_ref": Option(174.0, "energy that makes J_e adimensional", unit="J", kind="float"),
        **_s,
        **_e,
    },
    build=build,
)
