"""``ocframe check DIR``: run every installed checker on a saved solution.

Each plugin of the ``ocframe.checkers`` group gets the loaded :class:`~ocframe.Solution` and
its declared default options; the results go to ``DIR/checks.json`` keyed by checker name, and a
table per checker is printed. A checker that raises is reported (``{"error": ...}``) without
stopping the others.
"""
from __future__ import annotations

import json
import sys
import traceback
from pathlib import Path

import ocframe.core.registry as _registry
from ocframe.core.protocols import check_options
from ocframe.model.physics import summary_lines
from ocframe.results.solution import Solution, jsonable


def _pct(x):
    return "   -  " if x is None else f"{100 * x:5.1f}%"


def _table(name, result, out):
    if isinstance(result, dict) and set(result) == {"phases"} and isinstance(result["phases"], dict):
        for phase, part in result["phases"].items():  # a multi-phase solution, checked per phase
            print(f" phase {phase}:", file=out)
            _table(name, part, out)
        return
    if isinstance(result, dict) and "eom_residual" in result:
        for line in summary_lines(result):
            print(f"  {line}", file=out)
        return
    joints = result.get("joints") if isinstance(result, dict) else None
    if not isinstance(joints, dict) or not all(isinstance(v, dict) and "fractions" in v for v in joints.values()):
        print(json.dumps(jsonable(result), indent=1)[:2000], file=out)
        return
    width = max([len("joint"), len("overall")] + [len(j) for j in joints])
    head = (f"  {'joint':<{width}}  {'lower':>6} {'off':>6} {'upper':>6} {'interior':>8}  "
            f"{'b-o-b':>6}  {'switches':>8}  {'PMP (18)':>8}")
    print(head, file=out)
    print("  " + "-" * (len(head) - 2), file=out)
    rows = list(joints.items())
    if "overall" in result and len(joints) > 1:
        rows.append(("overall", result["overall"]))
    for j, r in rows:
        f = r["fractions"]
        print(f"  {j:<{width}}  {_pct(f['lower'])} {_pct(f['off'])} {_pct(f['upper'])} "
              f"{_pct(f['interior']):>8}  {_pct(r['bang_off_bang_fraction'])}  {r['switches']:>8}  "
              f"{_pct(r.get('pmp_agreement')):>8}", file=out)
    pmp = result.get("pmp", {})
    if pmp and not pmp.get("available", True):
        print(f"  PMP: not available: {pmp.get('reason')}", file=out)
    elif pmp:
        print(f"  PMP: {pmp.get('formula')}; cost weights {pmp.get('weights_source')}", file=out)


def _check(plugin, sol, opts):
    """A checker's report; a multi-phase solution is checked phase by phase, each phase in its own
    time (its contacts, its flight, its arcs): ``{"phases": {name: report}}``."""
    if sol.phases:
        return {"phases": {p.extra["phase"]["name"]: plugin.check(p, opts) for p in sol.phases}}
    return plugin.check(sol, opts)


def run_checks(directory, out=None) -> int:
    """Run every installed checker on the solution saved in ``directory``; write checks.json there.
    Returns 0 (a checker's findings are data, not an exit status)."""
    out = out or sys.stdout
    directory = Path(directory)
    sol = Solution.load(directory)
    results = {}
    plugin = sol.parameterization.get("plugin") or ", ".join(
        dict.fromkeys(p.parameterization.get("plugin", "?") for p in sol.phases)) or "?"
    print(f"checks of {directory}/ ({sol.problem}, {plugin}{f', {len(sol.phases)} phases' if sol.phases else ''}, "
          f"success {sol.success})", file=out)
    for name in _registry.available("checkers"):
        print(f"\n{name}:", file=out)
        try:
            plugin = _registry.load("checkers", name)
            opts = check_options(plugin, {}, f"checker {name!r}")
            results[name] = _check(plugin, sol, opts)
            _table(name, results[name], out)
        except Exception as exc:  # one broken checker must not hide the others
            results[name] = {"error": f"{type(exc).__name__}: {exc}",
                             "traceback": traceback.format_exc()}
            print(f"  error: {type(exc).__name__}: {exc}", file=out)
    path = directory / "checks.json"
    path.write_text(json.dumps(jsonable(results), indent=1))
    print(f"\nwritten to {path}", file=out)
    return 0
