"""Reading a problem file: ``extends`` chains merged, ``--set`` overrides checked against
[parameters], and the result a Problem, or a PhasedProblem when the file lists ``[[phases]]``."""
from __future__ import annotations

from pathlib import Path

from ocframe.core.errors import OcframeError
from ocframe.problem.phases import load_phases
from ocframe.problem.problem import TOP_KEYS, problem_from, read_toml


def read_merged(path: Path, chain=()) -> dict:
    data = read_toml(path)
    if "extends" not in data:
        return data
    base_path = (path.parent / data.pop("extends")).resolve()
    if base_path in chain:
        raise OcframeError(f"{path.name}: extends: {base_path.name} extends itself (a cycle)")
    base = read_merged(base_path, chain + (base_path,))
    if isinstance(base.get("model"), str) and not base["model"].startswith("$"):
        # The inherited model path is relative to the file that wrote it.
        base["model"] = str((base_path.parent / base["model"]).resolve())
    merged = dict(base)
    for key, value in data.items():
        if key == "parameters":
            merged[key] = {**base.get(key, {}), **value}
        elif key == "constraints":
            merged[key] = list(base.get(key, [])) + list(value)
        else:
            merged[key] = value
    return merged


def load_problem(path, overrides: dict | None = None):
    """A problem file as a :class:`Problem`, or as a :class:`PhasedProblem` when it lists
    ``[[phases]]``; ``overrides`` replace [parameters] (``--set``)."""
    path = Path(path)
    data = read_merged(path.resolve(), (path.resolve(),))
    name = path.name
    unknown = sorted(set(data) - TOP_KEYS)
    if unknown:
        raise OcframeError(f"{name}: unknown key {unknown[0]!r}; the keys are {', '.join(sorted(TOP_KEYS))}")
    params = dict(data.get("parameters", {}))
    for key, value in (overrides or {}).items():
        if key not in params:
            raise OcframeError(f"{name}: --set {key}: no such parameter; [parameters] defines "
                               f"{', '.join(params) or 'nothing'}")
        if type(params[key]) is float and type(value) is int:
            value = float(value)
        if type(value) is not type(params[key]):
            raise OcframeError(f"{name}: --set {key}={value!r}: expected a {type(params[key]).__name__} "
                               f"like the default {params[key]!r}")
        params[key] = value
    if "phases" in data:
        return load_phases(path, data, params)
    return problem_from(path, data, params, name)
