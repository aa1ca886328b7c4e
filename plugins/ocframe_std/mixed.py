"""Mixed criterion, the paper's (10): J = alpha J_s + (1 - alpha) J_e / E_ref.

Composed from the installed ``sthenic`` and ``energetic`` plugins, options included, through the
registry alone (like any plugin would), so an installed replacement of either is what this cost
builds, declares and describes to the maximum-principle checker.
"""
from __future__ import annotations

import numpy as np

from ocframe.plugin import Contribution, Option, Plugin, PluginError, load_plugin

_STHENIC = load_plugin("costs", "sthenic")
_ENERGETIC = load_plugin("costs", "energetic")
_OWN = {
    "alpha": Option(1.0, "weight of the sthenic term, in [0, 1]", kind="float"),
    "E_ref": Option(174.0, "energy that makes J_e adimensional", unit="J", kind="float"),
}


def _declared():
    """Its own options, then the two parts' (one table: a problem file gives them side by side)."""
    clash = (set(_OWN) & set(_STHENIC.options)) | (set(_OWN) & set(_ENERGETIC.options)) | (
        set(_STHENIC.options) & set(_ENERGETIC.options))
    if clash:
        raise PluginError(f"costs plugin 'mixed': the options {', '.join(sorted(clash))} are declared twice "
                          "(by mixed, the installed sthenic or energetic), so one table cannot give both")
    return {**_OWN, **_STHENIC.options, **_ENERGETIC.options}


def _part(plugin, opts):
    return {k: opts[k] for k in plugin.options}


def build(ctx, opts):
    alpha = opts["alpha"]
    if not 0.0 <= alpha <= 1.0:
        raise ctx.error("alpha", f"expected a weight in [0, 1], given {alpha}")
    if opts["E_ref"] <= 0:
        raise ctx.error("E_ref", f"expected a positive energy in J, given {opts['E_ref']}")
    s = _STHENIC.build(ctx, _part(_STHENIC, opts))
    for term in s.terms:
        term.coefficient *= alpha
    e = _ENERGETIC.build(ctx, _part(_ENERGETIC, opts))
    for term in e.terms:
        term.coefficient *= (1.0 - alpha) / opts["E_ref"]
    if alpha == 1.0:
        # Unweighted slacks would float free (p+ + p- > |q' tau|); J_e is still reported exactly.
        e.terms, e.constraints, e.auxiliaries = [], [], []
    return Contribution(terms=s.terms + e.terms, constraints=s.constraints + e.constraints,
                        auxiliaries=s.auxiliaries + e.auxiliaries, report=e.report)


def pmp(opts, actuated, torque_limits):
    """The parts' weights mixed as ``build`` mixes their terms: alpha (sthenic) + (1 - alpha) /
    E_ref (energetic); None if a part has no ``pmp`` or is not of the form."""
    hooks = (getattr(_STHENIC, "pmp", None), getattr(_ENERGETIC, "pmp", None))
    if None in hooks:
        return None
    alpha, scale = opts["alpha"], (1.0 - opts["alpha"]) / opts["E_ref"]
    e = hooks[1](_part(_ENERGETIC, opts), actuated, torque_limits)
    # alpha = 0 leaves the effort out, so weights it could not compute (e.g. "normalized" without
    # torque limits) do not matter.
    s = hooks[0](_part(_STHENIC, opts), actuated, torque_limits) if alpha > 0 else None
    if e is None or (alpha > 0 and s is None):
        return None
    xi = np.asarray(e[0], float) * (1.0 - alpha) / opts["E_ref"]
    c = np.asarray(e[1], float) * scale
    if s is not None:
        xi, c = xi + alpha * np.asarray(s[0], float), alpha * np.asarray(s[1], float) + c
    return xi, c


plugin = Plugin(
    name="mixed",
    description="Mixture: J = alpha J_s + (1 - alpha) J_e / E_ref (paper eq. 10)",
    options=_declared(),
    build=build,
    pmp=pmp,
)
