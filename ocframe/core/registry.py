"""Plugin discovery through entry points.

Every plugin, the standard ones included, is found through one of four entry-point groups, so a
third-party distribution extends ocframe by one line in its own ``pyproject.toml``::

    [project.entry-points."ocframe.costs"]
    minjerk = "my_package.minjerk:plugin"

Entry points are read when a name is first asked for and a plugin object is imported only when it
is used, so a broken third-party plugin cannot stop ocframe from starting.
"""
from __future__ import annotations

import importlib.metadata as md
from dataclasses import dataclass

from ocframe.core.errors import PluginError

GROUPS = {
    "costs": "ocframe.costs",
    "constraints": "ocframe.constraints",
    "parameterizations": "ocframe.parameterizations",
    "checkers": "ocframe.checkers",
}

# What each group's plugin object must provide (checked at load, not at first call).
REQUIRED = {
    "costs": ("name", "description", "options", "build"),
    "constraints": ("name", "description", "options", "build"),
    "parameterizations": ("name", "description", "options", "build"),
    "checkers": ("name", "description", "options", "check"),
}


@dataclass(frozen=True)
class Entry:
    group: str
    name: str
    value: str  # "module:attribute"
    distribution: str


def _entries(group: str) -> dict[str, list[Entry]]:
    if group not in GROUPS:
        raise PluginError(f"unknown plugin group {group!r}; the groups are {', '.join(GROUPS)}")
    found: dict[str, list[Entry]] = {}
    for ep in md.entry_points(group=GROUPS[group]):
        dist = ep.dist.name if ep.dist is not None else "?"
        entry = Entry(group, ep.name, ep.value, dist)
        # The same distribution may be seen twice on sys.path (editable installs); that is one provider.
        if entry not in found.setdefault(ep.name, []):
            found[ep.name].append(entry)
    return found


def available(group: str) -> dict[str, Entry]:
    """Every plugin name of a group, with its provider; two providers of one name is an error."""
    out = {}
    for name, entries in sorted(_entries(group).items()):
        if len(entries) > 1:
            who = " and ".join(f"{e.value} (distribution {e.distribution})" for e in entries)
            raise PluginError(
                f"{GROUPS[group]} plugin {name!r} is provided twice: by {who}; "
                "uninstall one of the distributions or rename its entry point"
            )
        out[name] = entries[0]
    return out


_loaded: dict[tuple[str, str], object] = {}


def load(group: str, name: str):
    """The plugin object registered as ``name`` in ``group``, checked against its protocol."""
    key = (group, name)
    if key in _loaded:
        return _loaded[key]
    entries = available(group)
    if name not in entries:
        names = ", ".join(entries) or "(none installed)"
        raise PluginError(f"no {GROUPS[group]} plugin named {name!r}; available: {names}")
    entry = entries[name]
    module_name, _, attr = entry.value.partition(":")
    try:
        obj = __import__(module_name, fromlist=["_"])
        for part in attr.split(".") if attr else ():
            obj = getattr(obj, part)
    except Exception as exc:  # a broken plugin must name itself, not surface as a bare ImportError
        raise PluginError(
            f"error loading {GROUPS[group]} plugin {name!r} from {entry.value} "
            f"(distribution {entry.distribution}): {type(exc).__name__}: {exc}"
        ) from exc
    missing = [a for a in REQUIRED[group] if getattr(obj, a, None) is None]
    if missing:
        raise PluginError(
            f"{GROUPS[group]} plugin {name!r} ({entry.value}, distribution {entry.distribution}) "
            f"does not follow the protocol: missing {', '.join(missing)}; "
            f"a {group[:-1]} plugin provides {', '.join(REQUIRED[group])} (see docs/plugins.md)"
        )
    _loaded[key] = obj
    return obj


def describe() -> list[tuple[str, str, str, str]]:
    """(group, name, provider, one-line description) for every installed plugin."""
    rows = []
    for group in GROUPS:
        for name, entry in available(group).items():
            try:
                desc = str(load(group, name).description).strip().splitlines()[0]
            except PluginError as exc:
                desc = f"BROKEN: {exc}"
            rows.append((GROUPS[group], name, f"{entry.value} [{entry.distribution}]", desc))
    return rows
