"""A sweep file (see docs/sweeps.md): the :class:`Sweep` it describes, read and checked by
:func:`load_sweep`, and its grid as :class:`Point` s in chains along the continuation parameter
(:func:`sweep_points`)."""
from __future__ import annotations

import itertools
import math
import os
from dataclasses import dataclass, field
from pathlib import Path

from ocframe.analysis.optima import Tolerances
from ocframe.core.errors import OcframeError
from ocframe.problem.problem import read_toml

_KEYS = {"problem", "name", "description", "grid", "continuation", "starts", "set", "optima"}


@dataclass
class Sweep:
    path: Path
    problem: Path
    name: str
    grid: dict                       # parameter -> list of values, in file order
    continuation: str | None = None
    starts: int = 1
    sd_deg: float = 10.0
    fixed: dict = field(default_factory=dict)
    time_limit: float | None = None  # seconds per start; None: no limit
    optima: Tolerances = field(default_factory=Tolerances)



def load_sweep(path) -> Sweep:
    """The sweep file at ``path``, checked: an OcframeError names the key and what it expects."""
    path = Path(path)
    where = path.name
    data = read_toml(path, "sweep")
    unknown = sorted(set(data) - _KEYS)
    if unknown:
        raise OcframeError(f"{where}: unknown key {unknown[0]!r}; the keys are {', '.join(sorted(_KEYS))}")
    if not isinstance(data.get("problem"), str):
        raise OcframeError(f"{where}: missing 'problem' (the problem file, relative to the sweep file)")
    problem = (path.parent / data["problem"]).resolve()
    if not problem.exists():
        raise OcframeError(f"{where}: problem: file {problem} does not exist")
    grid = _grid(where, data.get("grid"))
    cparam = _continuation(where, data.get("continuation", {}), grid)
    count, sd, limit = _starts(where, data.get("starts", {}))
    tol = _optima(where, data.get("optima", {}))
    fixed = data.get("set", {})
    if not isinstance(fixed, dict):
        raise OcframeError(f"{where}: [set]: expected a table of parameter values")
    both = sorted(set(fixed) & set(grid))
    if both:
        raise OcframeError(f"{where}: {both[0]!r} is in both [grid] and [set]; keep one")
    name = data.get("name", path.stem)
    return Sweep(path, problem, str(name), dict(grid), cparam, count, float(sd), dict(fixed),
                 float(limit) if limit is not None else None, tol)


def _grid(where: str, grid) -> dict:
    """[grid]: parameter -> a non-empty list of distinct values."""
    if not isinstance(grid, dict) or not grid:
        raise OcframeError(f"{where}: [grid]: expected at least one parameter with a list of values, "
                           "e.g. alpha = [1.0, 0.01]")
    for k, v in grid.items():
        if not isinstance(v, list) or not v:
            raise OcframeError(f"{where}: [grid] {k}: expected a non-empty list of values, given {v!r}")
        if len(set(map(repr, v))) != len(v):
            raise OcframeError(f"{where}: [grid] {k}: a value is listed twice")
    return grid


def _continuation(where: str, cont, grid: dict) -> str | None:
    """[continuation]: the [grid] parameter along which the points chain, or None."""
    unknown = sorted(set(cont) - {"parameter"}) if isinstance(cont, dict) else ["(not a table)"]
    if unknown:
        raise OcframeError(f"{where}: [continuation]: unknown key {unknown[0]!r}; the key is parameter")
    cparam = cont.get("parameter")
    if cparam is not None and cparam not in grid:
        raise OcframeError(f"{where}: [continuation] parameter = {cparam!r}: not a [grid] parameter "
                           f"({', '.join(grid)})")
    return cparam


def _starts(where: str, st) -> tuple:
    """[starts]: (count, sd_deg, time_limit or None)."""
    unknown = sorted(set(st) - {"count", "sd_deg", "time_limit"}) if isinstance(st, dict) else ["(not a table)"]
    if unknown:
        raise OcframeError(f"{where}: [starts]: unknown key {unknown[0]!r}; the keys are count, sd_deg, time_limit")
    count = st.get("count", 1)
    if not isinstance(count, int) or isinstance(count, bool) or count < 1:
        raise OcframeError(f"{where}: [starts] count: expected an integer >= 1, given {count!r}")
    sd = st.get("sd_deg", 10.0)
    if not isinstance(sd, (int, float)) or isinstance(sd, bool) or sd < 0:
        raise OcframeError(f"{where}: [starts] sd_deg: expected a number >= 0, given {sd!r}")
    limit = st.get("time_limit")
    if limit is not None and not positive(limit):
        raise OcframeError(f"{where}: [starts] time_limit: expected seconds > 0 per start, given {limit!r}")
    return count, sd, limit


def _optima(where: str, opt) -> Tolerances:
    """[optima]: the tolerances under which two starts reached the same local optimum."""
    unknown = sorted(set(opt) - {"J_rtol", "q_tol_deg"}) if isinstance(opt, dict) else ["(not a table)"]
    if unknown:
        raise OcframeError(f"{where}: [optima]: unknown key {unknown[0]!r}; the keys are J_rtol, q_tol_deg")
    for key in ("J_rtol", "q_tol_deg"):
        if key in opt and not positive(opt[key]):
            raise OcframeError(f"{where}: [optima] {key}: expected a number > 0, given {opt[key]!r}")
    return Tolerances(**{k: float(v) for k, v in opt.items()})


def positive(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and v > 0


def _value_text(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v)
    return str(v).replace("/", "-").replace(os.sep, "-")


@dataclass
class Point:
    index: int
    name: str
    values: dict          # grid values
    overrides: dict       # grid values + [set]
    chain: int
    pos: int              # position along the continuation parameter (0 without continuation)
    dir: Path
    pred: int | None = None  # the previous point of the chain (its best solution = continuation guess)
    succ: int | None = None


def sweep_points(sweep: Sweep, out: Path) -> tuple[list[Point], list[list[int]]]:
    """Every grid point (product in file order), and the chains along the continuation parameter."""
    keys = list(sweep.grid)
    points = []
    for combo in itertools.product(*(sweep.grid[k] for k in keys)):
        values = dict(zip(keys, combo))
        name = "_".join(f"{k}={_value_text(v)}" for k, v in values.items())
        points.append(Point(len(points), name, values, {**sweep.fixed, **values}, 0, 0, out / name))
    chains: dict = {}
    others = [k for k in keys if k != sweep.continuation]
    for p in points:
        key = tuple(repr(p.values[k]) for k in others) if sweep.continuation else (p.index,)
        chains.setdefault(key, []).append(p.index)
    chain_list = []
    for c, members in enumerate(chains.values()):
        if sweep.continuation:
            order = [repr(v) for v in sweep.grid[sweep.continuation]]
            members.sort(key=lambda i: order.index(repr(points[i].values[sweep.continuation])))
        for pos, i in enumerate(members):
            points[i].chain, points[i].pos = c, pos
            if pos:
                points[i].pred = members[pos - 1]
                points[members[pos - 1]].succ = i
        chain_list.append(members)
    return points, chain_list

