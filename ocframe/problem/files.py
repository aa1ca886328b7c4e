"""Reading a problem file: ``extends`` chains merged, ``--set`` overrides checked against
[parameters], and the result a Problem, or a PhasedProblem when the file lists ``[[phases]]``."""
from __future__ import annotations

from pathlib import Path

from ocframe.core.errors import OcframeError
from ocframe.problem.phases import load_phases
from ocframe.problem.problem import TOP_KEYS, problem_from, read_toml

#: The tables whose options are a plugin's: an option ``file`` there names a file (tracking's record,
#: marker-tracking's C3D trial), also in a table nested in them (``with = { plugin, file }``).
PLUGIN_TABLES = ("parameterization", "cost", "constraints")


def rebased(data: dict, directory: Path) -> dict:
    """``data`` (a problem file's tables, or a phase's) with its relative paths made absolute from
    ``directory``, the folder of the file that states them: ``model``, ``[guess] from`` and every
    plugin option ``file``, in each phase too. A path given as a parameter ("$name") is left as is:
    its value is read relative to the problem file."""
    def path(value):
        if not isinstance(value, str) or value.startswith("$") or not value.strip():
            return value
        return str((directory / value).resolve())

    def files(obj):
        if isinstance(obj, dict):
            return {k: path(v) if k == "file" else files(v) for k, v in obj.items()}
        if isinstance(obj, list):
            return [files(v) for v in obj]
        return obj

    out = dict(data)
    if "model" in out:
        out["model"] = path(out["model"])
    if isinstance(out.get("guess"), dict) and "from" in out["guess"]:
        out["guess"] = {**out["guess"], "from": path(out["guess"]["from"])}
    for key in PLUGIN_TABLES:
        if key in out:
            out[key] = files(out[key])
    if isinstance(out.get("phases"), list):
        out["phases"] = [rebased(ph, directory) if isinstance(ph, dict) else ph for ph in out["phases"]]
    return out


#: What each top-level key of a problem file holds (the TOML type a user sees), where a wrong one
#: reached Python as a TypeError or AttributeError; [parameterization], [cost], [solver], [starts],
#: duration and [[phases]] say it themselves.
SHAPES = {"extends": (str, 'a file name, extends = "base.toml"'), "model": (str, 'a file name, model = "gymnast.toml"'),
          "name": (str, "a string"), "description": (str, "a string"),
          "parameters": (dict, "a table, [parameters] N = 20"), "guess": (dict, "a table, [guess] initial = [...]"),
          "report": (dict, 'a table, [report] d = { point = "A6", coordinate = "x", at = "final" }'),
          "constraints": (list, '[[constraints]] tables, each with plugin = "..."')}


def check_shapes(data: dict, where: str) -> None:
    """One line naming the key when a top-level key (or a phase's) holds the wrong kind of value."""
    tables = [(data, where)] + [(ph, f"{where}: [[phases]] #{k}") for k, ph in
                                enumerate(data.get("phases") or [], start=1) if isinstance(ph, dict)]
    for table, at in tables:
        for key, (kind, expected) in SHAPES.items():
            if key in table and not isinstance(table[key], kind):
                raise OcframeError(f"{at}: {key}: expected {expected}, given {table[key]!r}")
        for k, c in enumerate(table.get("constraints", []), start=1):
            if not isinstance(c, dict):
                raise OcframeError(f"{at}: constraints #{k}: expected a [[constraints]] table with plugin = "
                                   f"\"...\", given {c!r}")


def read_merged(path: Path, chain=()) -> dict:
    data = read_toml(path)
    check_shapes(data, path.name)
    if "extends" not in data:
        return data
    base_path = (path.parent / data.pop("extends")).resolve()
    if base_path in chain:
        raise OcframeError(f"{path.name}: extends: {base_path.name} extends itself (a cycle)")
    base = rebased(read_merged(base_path, chain + (base_path,)), base_path.parent)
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
            kind = {int: "an integer", float: "a number", str: "a string", bool: "true or false"}.get(
                type(params[key]), f"a {type(params[key]).__name__}")
            raise OcframeError(f"{name}: --set {key}={value!r}: expected {kind} like the default {params[key]!r}")
        params[key] = value
    if "phases" in data:
        return load_phases(path, data, params)
    return problem_from(path, data, params, name)
