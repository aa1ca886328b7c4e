"""The model file (TOML) of a planar tree of rigid links: its schema and its validation.

File format (see also ``docs/models.md``)::

    name = "gymnast"            # required, a string
    gravity = 9.81              # optional (default 9.81), m/s^2, acts along -y

    [root]                      # required: the link without a parent
    link = "hand"               # required: names the one link without a parent
    position = [0.0, 0.0]       # optional (default [0, 0]): the root's proximal point, m
    angle = 0.0                 # optional (default 0): the root's absolute angle, rad
    floating = false            # optional: true frees the root in the plane (no position, angle)

    [[links]]                   # required, one table per link
    name = "hand"               # required, unique
    length = 0.093              # required, > 0, m
    mass = 0.408                # required, > 0, kg
    com = 0.046                 # required, 0 <= com <= length: CoM distance from the proximal joint, m
    inertia = 0.005             # required, >= 0: moment of inertia about the CoM, kg m^2

    [[links]]
    name = "forearm"
    parent = "hand"             # required on every link but the root
    joint = "wrist"             # required on every link but the root, unique: names q_wrist
    at = 0.093                  # optional: where on the parent the joint sits (default: its length)
    passive = false             # optional: true makes the joint unactuated (no torque)
    length = 0.201; mass = 3.808; com = 0.114; inertia = 0.016

    [points]                    # optional named points: a link and a distance along it
    A0 = { link = "hand", at = 0.093 }   # 0 <= at <= that link's length

Conventions: x horizontal, y up, angles counter-clockwise.  The order of ``q`` is the order of the
non-root links in the file, after the three coordinates ``root_x``, ``root_y`` (m) and ``root_angle``
(rad) of a floating root, which are unactuated.  ``theta_k = theta_parent + q_k``; distal point = proximal + length *
(cos theta, sin theta); CoM = proximal + com * (cos theta, sin theta).  Unknown fields are errors (a
misspelt ``lenght`` would otherwise silently fall back to nothing).
"""
from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from pathlib import Path

from ocframe.core.errors import OcframeError

#: The generalized coordinates of a floating root, ahead of the joints in q (metres, metres, radians).
ROOT_COORDINATES = ("root_x", "root_y", "root_angle")


@dataclass(frozen=True)
class Link:
    name: str
    parent: str | None
    joint: str | None
    length: float
    mass: float
    com: float
    inertia: float
    at: float | None = None  # attachment distance along the parent; None = the parent's distal point
    passive: bool = False  # an unactuated joint: no torque, its equation of motion a constraint


def read_model_file(path: Path) -> dict:
    """The validated content of a model file; raises OcframeError naming the file, item, field and fix."""
    try:
        text = path.read_bytes().decode("utf-8")
    except FileNotFoundError:
        raise OcframeError(f"{path}: model file not found; give the path of a .toml model file") from None
    except (OSError, UnicodeDecodeError) as e:
        raise OcframeError(f"{path}: cannot read the model file ({e})") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise OcframeError(f"{path}: TOML syntax error: {e}; fix the file at that line") from None
    return validate(data, str(path))


class _Checker:
    def __init__(self, src):
        self.src = src

    def fail(self, where, field, problem, fix):
        raise OcframeError(f"{self.src}: {where}: field '{field}' {problem}; fix: {fix}")

    def number(self, table, where, field, *, required=True, default=None, cond=None, cond_text="", unit=""):
        if field not in table:
            if required:
                self.fail(where, field, "is missing", f"add {field} = <number{unit}>")
            return default
        v = table[field]
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            self.fail(where, field, f"must be a number, given {v!r} ({type(v).__name__})",
                      f"write {field} = <number{unit}> without quotes")
        v = float(v)
        if not math.isfinite(v):
            self.fail(where, field, f"must be finite, given {v}", f"give a finite {field}")
        if cond is not None and not cond(v):
            self.fail(where, field, f"must be {cond_text}, given {v}", f"give {field} {cond_text}")
        return v

    def string(self, table, where, field, *, required=True):
        if field not in table:
            if required:
                self.fail(where, field, "is missing", f'add {field} = "<name>"')
            return None
        v = table[field]
        if not isinstance(v, str) or not v:
            self.fail(where, field, f"must be a non-empty string, given {v!r}", f'write {field} = "<name>"')
        return v

    def known(self, table, where, allowed):
        for k in table:
            if k not in allowed:
                self.fail(where, k, "is not a known field", f"use only {', '.join(allowed)} (check the spelling)")


_TOP = ("name", "gravity", "root", "links", "points")
_LINK = ("name", "parent", "joint", "at", "passive", "length", "mass", "com", "inertia")


def validate(data: dict, src: str) -> dict:
    """The model's content (name, gravity, root, links, points) from a parsed mapping with the
    file's layout; the first error found raises OcframeError naming the item, the field and the fix."""
    ck = _Checker(src)
    ck.known(data, "model", _TOP)
    name = ck.string(data, "model", "name")
    gravity = ck.number(data, "model", "gravity", required=False, default=9.81, unit=" m/s^2")
    links = _links(ck, data.get("links"))
    by_name = {l.name: l for l in links}
    root, floating, pos, angle = _root(ck, data.get("root"))
    _check_tree(ck, links, by_name, root)
    points = _points(ck, data.get("points", {}), by_name)
    return dict(name=name, gravity=gravity, root=root, root_position=(float(pos[0]), float(pos[1])),
                root_angle=angle, floating=floating, links=links, points=points, source=src)


def _links(ck: _Checker, raw_links) -> list[Link]:
    """The [[links]] tables, each checked, in the file's order."""
    if not isinstance(raw_links, list) or not raw_links or not all(isinstance(t, dict) for t in raw_links):
        ck.fail("model", "links", f"must be a non-empty array of [[links]] tables, given {raw_links!r}",
                "add [[links]] tables with name, length, mass, com, inertia")
    links, seen_joint = [], {}
    for i, t in enumerate(raw_links):
        links.append(_link(ck, i, t, links, seen_joint))
    return links


def _link(ck: _Checker, i: int, t: dict, links: list[Link], seen_joint: dict) -> Link:
    """The link of table #i+1, checked against the links before it (``seen_joint``: joint -> link)."""
    where = f"link #{i + 1}"
    lname = ck.string(t, where, "name")
    where = f"link '{lname}'"
    ck.known(t, where, _LINK)
    if any(l.name == lname for l in links):
        ck.fail(where, "name", "is used by two links", "give every link a unique name")
    parent = ck.string(t, where, "parent", required=False)
    joint = ck.string(t, where, "joint", required=False)
    length = ck.number(t, where, "length", cond=lambda v: v > 0, cond_text="> 0", unit=" m")
    mass = ck.number(t, where, "mass", cond=lambda v: v > 0, cond_text="> 0", unit=" kg")
    com = ck.number(t, where, "com", cond=lambda v: 0 <= v <= length,
                    cond_text=f"within [0, length={length}] (distance from the proximal joint)", unit=" m")
    inertia = ck.number(t, where, "inertia", cond=lambda v: v >= 0, cond_text=">= 0", unit=" kg m^2")
    at = ck.number(t, where, "at", required=False, unit=" m")
    passive = t.get("passive", False)
    if not isinstance(passive, bool):
        ck.fail(where, "passive", f"must be true or false, given {passive!r}", "write passive = true")
    if parent is None and passive:
        ck.fail(where, "passive", "is given on a link without parent (the root has no joint)",
                "remove passive, or make the root floating ([root] floating = true: its coordinates "
                "are unactuated)")
    if joint in ROOT_COORDINATES:
        ck.fail(where, "joint", f"'{joint}' is reserved for the coordinates of a floating root",
                "rename the joint")
    if parent is not None and joint is None:
        ck.fail(where, "joint", "is missing (every link with a parent has a joint)", 'add joint = "<name>"')
    if parent is None and (joint is not None or at is not None):
        ck.fail(where, "joint" if joint is not None else "at",
                "is given on a link without parent (the root has no joint)",
                "add parent = \"<link>\" or remove the field")
    if joint is not None:
        if joint in seen_joint:
            ck.fail(where, "joint", f"'{joint}' is also the joint of link '{seen_joint[joint]}'",
                    "give every joint a unique name")
        seen_joint[joint] = lname
    return Link(lname, parent, joint, length, mass, com, inertia, at, passive)


def _root(ck: _Checker, root_t) -> tuple:
    """The [root] table: (root link, floating, position, angle)."""
    if not isinstance(root_t, dict):
        ck.fail("model", "root", f"must be a [root] table, given {root_t!r}", '[root] with link = "<root link>"')
    ck.known(root_t, "[root]", ("link", "position", "angle", "floating"))
    root = ck.string(root_t, "[root]", "link")
    floating = root_t.get("floating", False)
    if not isinstance(floating, bool):
        ck.fail("[root]", "floating", f"must be true or false, given {floating!r}", "floating = true")
    if floating:
        for key in ("position", "angle"):
            if key in root_t:
                ck.fail("[root]", key, "is given for a floating root, whose position and angle are "
                        "coordinates (root_x, root_y, root_angle)",
                        f"remove {key}; pose the start in the problem's [guess] and constraints")
    pos = root_t.get("position", [0.0, 0.0])
    if (not isinstance(pos, list) or len(pos) != 2
            or not all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in pos)):
        ck.fail("[root]", "position", f"must be two finite numbers [x, y], given {pos!r}", "position = [0.0, 0.0]")
    angle = ck.number(root_t, "[root]", "angle", required=False, default=0.0, unit=" rad")
    return root, floating, pos, angle


def _check_tree(ck: _Checker, links: list[Link], by_name: dict, root: str) -> None:
    """One root, the one [root] names; every parent a link, every ``at`` on it; no cycle."""
    roots = [l.name for l in links if l.parent is None]
    if root not in by_name:
        ck.fail("[root]", "link", f"names '{root}', which is not a link (links: {', '.join(by_name)})",
                "name the link fixed to the ground")
    if by_name[root].parent is not None:
        ck.fail(f"link '{root}'", "parent", f"is '{by_name[root].parent}' but [root] names this link the root",
                "remove parent from the root link or name another link in [root]")
    for r in roots:
        if r != root:
            ck.fail(f"link '{r}'", "parent", f"is missing: only the root '{root}' may have no parent",
                    "add parent = \"<link>\"")
    for l in links:
        if l.parent is not None and l.parent not in by_name:
            ck.fail(f"link '{l.name}'", "parent", f"names '{l.parent}', which is not a link",
                    f"name one of {', '.join(by_name)}")
        if l.at is not None and l.parent in by_name:
            plen = by_name[l.parent].length
            if not 0 <= l.at <= plen:
                ck.fail(f"link '{l.name}'", "at", f"must be within [0, {plen}] (the parent's length), given {l.at}",
                        "give a distance along the parent link")
    for l in links:  # every chain must reach the root; anything else is a cycle
        chain, cur = [l.name], l
        while cur.parent is not None:
            cur = by_name[cur.parent]
            if cur.name in chain:
                ck.fail(f"link '{l.name}'", "parent", f"forms a cycle ({' -> '.join(chain + [cur.name])})",
                        "make the links a tree hanging from the root")
            chain.append(cur.name)


def _points(ck: _Checker, raw_points, by_name: dict) -> dict:
    """The [points] table: name -> (link, distance along it)."""
    if not isinstance(raw_points, dict):
        ck.fail("model", "points", f"must be a [points] table, given {raw_points!r}",
                'write [points] with NAME = { link = "<link>", at = <m> }')
    points = {}
    for pname, pt in raw_points.items():
        where = f"point '{pname}'"
        if pname == "com" or ":" in pname:
            ck.fail(where, "name", "is reserved ('com' and names with ':' mean built-in points)", "rename the point")
        if not isinstance(pt, dict):
            ck.fail(where, "link", f"point must be a table, given {pt!r}", '{ link = "<link>", at = <m> }')
        ck.known(pt, where, ("link", "at"))
        plink = ck.string(pt, where, "link")
        if plink not in by_name:
            ck.fail(where, "link", f"names '{plink}', which is not a link", f"name one of {', '.join(by_name)}")
        plen = by_name[plink].length
        at = ck.number(pt, where, "at", cond=lambda v: 0 <= v <= plen,
                       cond_text=f"within [0, {plen}] (the length of '{plink}')", unit=" m")
        points[pname] = (plink, at)
    return points
