"""Problem files: TOML into plain dataclasses.

::

    model = "gymnast.toml"          # path relative to this file
    duration = "$T"                 # seconds; "$name" refers to [parameters]
    duration = { guess = 1.0, lower = 0.5, upper = 2.0 }   # or free within bounds (collocation)

    [parameters]                    # named values; `ocframe solve --set name=value` overrides them
    T = 1.0
    alpha = 0.01

    [parameterization]
    plugin = "spline-c3"            # any ocframe.parameterizations plugin
    N = 20                          # ...and its options

    [cost]
    plugin = "mixed"
    alpha = "$alpha"

    [[constraints]]                 # any number of ocframe.constraints plugins
    plugin = "torque-bounds"
    enabled = "$safeguards"         # optional: false drops the table
    ...

    [guess]                         # initial guess (see ocframe.transcription.guess)
    [report]                        # extra numbers for solution.json, e.g.
    foot_hand_distance = { point = "A6", coordinate = "x", at = "initial", absolute = true }

    extends = "base.toml"           # start from another problem file: its [parameters] are updated,
                                    # its [[constraints]] kept and these appended, other tables replaced
    [solver]                        # hessian = "exact" | "limited-memory"; [solver.ipopt] options
    [starts]                        # optional: parallel starts of `ocframe solve` (ocframe.sweep.multistart)
    count = 2                       # the file's guess and count - 1 perturbed ones; the best is kept
    sd_deg = 10.0                   # the perturbation of the initial posture, N(0, sd_deg^2) per joint
    time_limit = 600                # optional: seconds per start (only with count >= 2)

Every error names the file, the key and the fix.
"""
from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from ocframe.core.errors import OcframeError

TOP_KEYS = {"model", "duration", "parameters", "parameterization", "cost", "constraints", "guess",
        "solver", "name", "description", "extends", "report", "phases", "starts"}

#: The keys of a problem file's [starts] (those of a sweep file's [starts], ocframe.sweep.spec).
STARTS_KEYS = ("count", "sd_deg", "time_limit")


@dataclass
class PluginSpec:
    plugin: str
    options: dict
    where: str  # e.g. "free.toml: [[constraints]] #2 (joint-range)"


@dataclass
class Problem:
    path: Path
    name: str
    model_path: Path
    duration: float  # seconds; with a free duration, its guess
    parameters: dict
    parameterization: PluginSpec
    cost: PluginSpec
    constraints: list[PluginSpec] = field(default_factory=list)
    guess: dict = field(default_factory=dict)
    solver: dict = field(default_factory=dict)
    report: dict = field(default_factory=dict)
    duration_bounds: tuple | None = None  # (lower, upper) of a free duration, None when fixed
    # Dense-mode refinement's choice ({"<block>.<constraint>": subintervals per row}): where each
    # row of a path constraint is held between the knots. None: everywhere (ocframe.solver.refine.held_pieces).
    hold: dict | None = None
    # [starts]: {"count", "sd_deg", "time_limit"} as the file gives them ({} without the table)
    starts: dict = field(default_factory=dict)


def duration_spec(value, name):
    """A fixed duration (a number) or a free one ({ guess, lower, upper }): (guess, bounds)."""
    def num(v):
        return isinstance(v, (int, float)) and not isinstance(v, bool)

    if isinstance(value, dict):
        unknown = sorted(set(value) - {"guess", "lower", "upper"})
        if unknown:
            raise OcframeError(f"{name}: duration: unknown key {unknown[0]!r}; a free duration is "
                               "{ guess = <s>, lower = <s>, upper = <s> }")
        for key in ("guess", "lower", "upper"):
            if key not in value or not num(value[key]):
                raise OcframeError(f"{name}: duration.{key}: expected a number of seconds, given "
                                   f"{value.get(key)!r}; a free duration is {{ guess = 1.0, lower = 0.5, upper = 2.0 }}")
        lo, hi, g = float(value["lower"]), float(value["upper"]), float(value["guess"])
        if lo <= 0:
            raise OcframeError(f"{name}: duration.lower: expected a positive number of seconds, given {lo!r}; "
                               "give lower > 0")
        if not lo <= g <= hi:
            raise OcframeError(f"{name}: duration: expected lower <= guess <= upper, given lower = {lo}, "
                               f"guess = {g}, upper = {hi}; fix the bounds or the guess")
        return g, (lo, hi)
    if not num(value) or value <= 0:
        raise OcframeError(f"{name}: duration: expected a positive number of seconds, or a free duration "
                           f"{{ guess = 1.0, lower = 0.5, upper = 2.0 }}, given {value!r}")
    return float(value), None


def starts_spec(value, where) -> dict:
    """A problem file's [starts], checked: the keys it gives (count, sd_deg, time_limit)."""
    if not isinstance(value, dict):
        raise OcframeError(f"{where}: [starts]: expected a table, e.g. [starts] count = 2, sd_deg = 10.0")
    unknown = sorted(set(value) - set(STARTS_KEYS))
    if unknown:
        raise OcframeError(f"{where}: [starts]: unknown key {unknown[0]!r}; the keys are {', '.join(STARTS_KEYS)}")

    def num(v):
        return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)

    out = {}
    if "count" in value:
        c = value["count"]
        if not isinstance(c, int) or isinstance(c, bool) or c < 1:
            raise OcframeError(f"{where}: [starts] count: expected an integer >= 1 (the starts of one solve), "
                               f"given {c!r}")
        out["count"] = c
    if "sd_deg" in value:
        if not num(value["sd_deg"]) or value["sd_deg"] < 0:
            raise OcframeError(f"{where}: [starts] sd_deg: expected a number of degrees >= 0, given {value['sd_deg']!r}")
        out["sd_deg"] = float(value["sd_deg"])
    if "time_limit" in value:
        if not num(value["time_limit"]) or value["time_limit"] <= 0:
            raise OcframeError(f"{where}: [starts] time_limit: expected seconds > 0 per start, given "
                               f"{value['time_limit']!r}")
        out["time_limit"] = float(value["time_limit"])
    return out


#: The keys of [solver] (docs/problems.md); ocframe.solver reads them.
SOLVER_KEYS = ("hessian", "ipopt", "refine", "refine_tol", "dense_start", "residual_tol", "ringing_tol",
               "mesh_rounds", "hold_margin")


def solver_spec(value, where) -> dict:
    """A problem file's [solver], checked when the file is read (before any solve, where a bad value
    surfaced after the first solve, or as a ValueError from float()): its keys and their types."""
    if not isinstance(value, dict):
        raise OcframeError(f"{where}: [solver]: expected a table, e.g. [solver] refine = 5")
    unknown = [k for k in value if k not in SOLVER_KEYS]
    if unknown:
        raise OcframeError(f"{where}: [solver]: unknown key {unknown[0]!r}; the keys are {', '.join(SOLVER_KEYS)}")

    def num(v):
        return isinstance(v, (int, float)) and not isinstance(v, bool) and not math.isnan(v)

    def fail(key, expected):
        raise OcframeError(f"{where}: [solver] {key}: expected {expected}, given {value[key]!r}")

    choices = {"hessian": ("exact", "limited-memory"), "dense_start": ("knots", "guess")}
    for key, allowed in choices.items():
        if key in value and value[key] not in allowed:
            fail(key, " or ".join(f'"{c}"' for c in allowed))
    for key, what in (("refine", "rounds of refinement"), ("mesh_rounds", "rounds of mesh refinement")):
        if key in value and (not isinstance(value[key], int) or isinstance(value[key], bool) or value[key] < 0):
            fail(key, f"an integer >= 0 ({what}; 0: none)")
    if "refine_tol" in value and not (num(value["refine_tol"]) and value["refine_tol"] > 0):
        fail("refine_tol", "a relative violation > 0, e.g. 1e-6")
    if "hold_margin" in value and not (num(value["hold_margin"]) and value["hold_margin"] >= 0):
        fail("hold_margin", "a fraction >= 0 (inf: every constraint on every subinterval)")
    for key, what in (("residual_tol", "a positive residual in N m"), ("ringing_tol", "a positive force in N")):
        v = value.get(key)
        if key in value and v not in ("auto", "off") and not (num(v) and v > 0):
            fail(key, f'{what}, "auto" or "off"')
    if "ipopt" in value and not isinstance(value["ipopt"], dict):
        fail("ipopt", "a table of Ipopt's options, e.g. [solver.ipopt] max_iter = 500")
    return value


def parse_value(text: str):
    """A --set value: TOML syntax (1.5, true, "x", [1, 2]); a bare word is a string."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def parse_overrides(items) -> dict:
    out = {}
    for item in items or ():
        name, eq, value = item.partition("=")
        if not eq or not name.strip():
            raise OcframeError(f"--set {item!r}: expected name=value, e.g. --set alpha=0.01")
        out[name.strip()] = parse_value(value.strip())
    return out


def resolve(value, params, where):
    if isinstance(value, str) and value.startswith("$"):
        key = value[1:]
        if key not in params:
            raise OcframeError(f"{where}: refers to parameter {key!r}, which [parameters] does not define "
                               f"(defined: {', '.join(params) or 'none'}); add it to [parameters]")
        return params[key]
    if isinstance(value, dict):
        return {k: resolve(v, params, f"{where}.{k}") for k, v in value.items()}
    if isinstance(value, list):
        return [resolve(v, params, f"{where}[{i}]") for i, v in enumerate(value)]
    return value


def _spec(table, where, params) -> PluginSpec:
    if not isinstance(table, dict):
        raise OcframeError(f"{where}: expected a table with a 'plugin' key")
    table = dict(table)
    if "plugin" in table:
        table["plugin"] = resolve(table["plugin"], params, f"{where}.plugin")
    if "plugin" not in table or not isinstance(table["plugin"], str):
        raise OcframeError(f"{where}: missing 'plugin' (the name of the plugin to use; "
                           "`ocframe plugins` lists them)")
    opts = {k: v for k, v in table.items() if k not in ("plugin", "enabled")}
    return PluginSpec(table["plugin"], resolve(opts, params, where), f"{where} ({table['plugin']})")


def read_toml(path: Path, kind: str = "problem") -> dict:
    """A TOML file as a dict; a missing file or a syntax error is an OcframeError naming the file."""
    try:
        return tomllib.loads(Path(path).read_text())
    except FileNotFoundError:
        raise OcframeError(f"{kind} file {path} does not exist") from None
    except tomllib.TOMLDecodeError as exc:
        raise OcframeError(f"{Path(path).name}: not valid TOML: {exc}") from None


def problem_from(path: Path, data: dict, params: dict, where: str, problem_name=None) -> Problem:
    """One Problem from a file's merged tables; ``where`` prefixes every error (the file, and for a
    phase the phase)."""
    for key in ("model", "parameterization", "cost"):
        if key not in data:
            raise OcframeError(f"{where}: missing key {key!r}")
    model_path = (path.parent / resolve(data["model"], params, f"{where}: model")).resolve()
    if not model_path.exists():
        raise OcframeError(f"{where}: model: file {model_path} does not exist")
    duration, duration_bounds = duration_spec(resolve(data.get("duration", None), params, f"{where}: duration"), where)
    constraints = []
    for k, table in enumerate(data.get("constraints", []), start=1):
        cwhere = f"{where}: [[constraints]] #{k}"
        enabled = resolve(table.get("enabled", True), params, f"{cwhere}.enabled")
        if not isinstance(enabled, bool):
            raise OcframeError(f"{cwhere}.enabled: expected true or false, given {enabled!r}")
        if enabled:
            constraints.append(_spec(table, cwhere, params))
    return Problem(
        path=path,
        name=problem_name or data.get("name", path.stem),
        model_path=model_path,
        duration=duration,
        duration_bounds=duration_bounds,
        parameters=params,
        parameterization=_spec(data["parameterization"], f"{where}: [parameterization]", params),
        cost=_spec(data["cost"], f"{where}: [cost]", params),
        constraints=constraints,
        guess=resolve(data.get("guess", {}), params, f"{where}: [guess]"),
        solver=solver_spec(resolve(data.get("solver", {}), params, f"{where}: [solver]"), where),
        report=resolve(data.get("report", {}), params, f"{where}: [report]"),
        starts=starts_spec(resolve(data.get("starts", {}), params, f"{where}: [starts]"), where),
    )
