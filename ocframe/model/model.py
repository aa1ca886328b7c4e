"""Model files (TOML) of planar trees of rigid links, their SymPy dynamics and the :class:`Model`.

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

Dynamics: ``tau = M(q) q'' + C(q, q') q' + G(q)`` are Lagrange's equations.  ``sym_inverse_dynamics``
evaluates them in their projected Newton-Euler form, ``tau_i = sum_{k in subtree(i)} [ (C_k - P_i) x
m_k (a_Ck + g y) + I_k theta_k'' ]`` (the generalized force of joint i, since dC_k/dq_i = z x (C_k -
P_i)), computed by a recursion from the leaves.  That is the same function as ``M q'' + C + G``
but its expression grows like n instead of n^3, which keeps derivation and code fast.
``sym_mass_matrix`` builds ``M = sum m Jv^T Jv + I Jw^T Jw`` and ``sym_gravity`` ``G = dV/dq``
independently; the tests check that the two agree and agree with ``sympy.physics.mechanics``.
"""
from __future__ import annotations

import hashlib
import json
import math
import tomllib
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from ocframe.codegen import Family, cached_family
from ocframe.core.errors import OcframeError

# SymPy is imported inside the functions that derive: a warm start (everything cached on disk)
# then never pays for importing it.

FAMILY_KINDS = ("inverse_dynamics", "root_wrench", "energy", "momentum", "mass_matrix", "point:<name>")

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


# ------------------------------------------------------------------------------------- loading
def load_model(path) -> "Model":
    """Read and validate a model file; raises OcframeError naming the file, item, field and fix."""
    path = Path(path)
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
    return Model(_validate(data, str(path)), path)


def model_from_dict(data: dict, source: str = "<dict>") -> "Model":
    """A model from an already parsed mapping with the file's layout (used by tests and tools)."""
    return Model(_validate(data, source), None)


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


def _validate(data: dict, src: str) -> dict:
    ck = _Checker(src)
    ck.known(data, "model", _TOP)
    name = ck.string(data, "model", "name")
    gravity = ck.number(data, "model", "gravity", required=False, default=9.81, unit=" m/s^2")

    raw_links = data.get("links")
    if not isinstance(raw_links, list) or not raw_links or not all(isinstance(t, dict) for t in raw_links):
        ck.fail("model", "links", f"must be a non-empty array of [[links]] tables, given {raw_links!r}",
                "add [[links]] tables with name, length, mass, com, inertia")
    links, seen_joint = [], {}
    for i, t in enumerate(raw_links):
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
        links.append(Link(lname, parent, joint, length, mass, com, inertia, at, passive))
    by_name = {l.name: l for l in links}

    root_t = data.get("root")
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

    raw_points = data.get("points", {})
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

    return dict(name=name, gravity=gravity, root=root, root_position=(float(pos[0]), float(pos[1])),
                root_angle=angle, floating=floating, links=links, points=points, source=src)


# ---------------------------------------------------------------------------------- derivation
class _Dynamics:
    """The SymPy layer of one model, derived once and kept."""

    def __init__(self, m: "Model"):
        import sympy as sp

        self.sp = sp
        joints = m.joint_names  # every coordinate of q, root coordinates first when floating
        self.q = tuple(sp.Symbol(f"q_{j}") for j in joints)
        self.qd = tuple(sp.Symbol(f"qd_{j}") for j in joints)
        self.qdd = tuple(sp.Symbol(f"qdd_{j}") for j in joints)
        F = lambda v: sp.Float(v) if v != 0 else sp.S.Zero  # noqa: E731
        g = F(m.gravity)
        idx = {j: k for k, j in enumerate(joints)}
        links = {l.name: l for l in m.links}
        children = {l.name: [] for l in m.links}
        for l in m.links:
            if l.parent is not None:
                children[l.parent].append(l.name)
        order, stack = [], [m._root]
        while stack:  # parents before children, whatever the file order
            n = stack.pop()
            order.append(n)
            stack.extend(reversed(children[n]))

        zero = sp.S.Zero
        th, om, al, P, V, A = {}, {}, {}, {}, {}, {}
        for n in order:
            l = links[n]
            if l.parent is None and m.floating:
                x, y, a = (idx[c] for c in ROOT_COORDINATES)
                th[n], om[n], al[n] = self.q[a], self.qd[a], self.qdd[a]
                P[n] = sp.Matrix([self.q[x], self.q[y]])
                V[n] = sp.Matrix([self.qd[x], self.qd[y]])
                A[n] = sp.Matrix([self.qdd[x], self.qdd[y]])
            elif l.parent is None:
                th[n], om[n], al[n] = F(m.root_angle), zero, zero
                P[n] = sp.Matrix([F(m.root_position[0]), F(m.root_position[1])])
                V[n] = A[n] = sp.zeros(2, 1)
            else:
                k, p = idx[l.joint], l.parent
                th[n] = th[p] + self.q[k]
                om[n] = om[p] + self.qd[k]
                al[n] = al[p] + self.qdd[k]
                d = F(links[p].length if l.at is None else l.at)
                P[n], V[n], A[n] = self._along(P[p], V[p], A[p], th[p], om[p], al[p], d)
        self.th, self.om, self.al, self.P, self.V, self.A = th, om, al, P, V, A
        self.links, self.children, self.order, self.g, self.F, self.idx = links, children, order, g, F, idx
        self.model = m
        self._tau = self._wrench = None

    def _along(self, P, V, A, th, om, al, d):
        sp = self.sp
        if d == 0:
            return P, V, A
        c, s = sp.cos(th), sp.sin(th)
        e, nrm = sp.Matrix([c, s]), sp.Matrix([-s, c])
        return P + d * e, V + d * om * nrm, A + d * (al * nrm - om ** 2 * e)

    def point_on(self, link, d):
        return self._along(self.P[link], self.V[link], self.A[link], self.th[link], self.om[link],
                           self.al[link], self.F(d))

    def com_of(self, link):
        return self.point_on(link, self.links[link].com)

    def _recursion(self):
        """Newton-Euler from the leaves: per link the subtree's force and moment about its proximal joint."""
        sp = self.sp
        cross = lambda a, b: a[0] * b[1] - a[1] * b[0]  # noqa: E731
        S, Mo = {}, {}
        for n in reversed(self.order):
            l = self.links[n]
            _, _, aC = self.com_of(n)
            Fk = self.F(l.mass) * (aC + sp.Matrix([0, self.g]))
            c, s = sp.cos(self.th[n]), sp.sin(self.th[n])
            e = sp.Matrix([c, s])
            m = cross(self.F(l.com) * e, Fk) + self.F(l.inertia) * self.al[n]
            f = Fk
            for ch in self.children[n]:
                d = self.links[ch]
                dist = self.F(l.length if d.at is None else d.at)
                m = m + Mo[ch] + cross(dist * e, S[ch])
                f = f + S[ch]
            S[n], Mo[n] = f, m
        tau = [None] * len(self.q)
        for n, l in self.links.items():
            if l.joint is not None:
                tau[self.idx[l.joint]] = Mo[n]
        root = self.model._root
        if self.model.floating:
            # The generalized forces of root_x, root_y, root_angle are the force on the root and
            # its moment about the root's proximal point: what the environment must supply.
            for c, v in zip(ROOT_COORDINATES, (S[root][0], S[root][1], Mo[root])):
                tau[self.idx[c]] = v
        self._tau = sp.Matrix(tau) if tau else sp.zeros(0, 1)
        self._wrench = sp.Matrix([S[root][0], S[root][1], Mo[root]])

    def inverse_dynamics(self):
        if self._tau is None:
            self._recursion()
        return self._tau

    def root_wrench(self):
        if self._wrench is None:
            self._recursion()
        return self._wrench

    def mass_matrix(self):
        sp = self.sp
        n = len(self.q)
        M = sp.zeros(n, n)
        q = sp.Matrix(self.q)
        for name, l in self.links.items():
            pos, _, _ = self.com_of(name)
            Jv = pos.jacobian(q)
            Jw = sp.Matrix([[self.th[name]]]).jacobian(q)
            M += self.F(l.mass) * (Jv.T * Jv) + self.F(l.inertia) * (Jw.T * Jw)
        return M

    def momentum(self):
        """(p_x, p_y, H): linear momentum and angular momentum about the whole-body centre of mass."""
        sp = self.sp
        M = sum(self.F(l.mass) for l in self.links.values())
        p, mc = sp.zeros(2, 1), sp.zeros(2, 1)
        Ho = sp.S.Zero  # about the origin
        for name, l in self.links.items():
            pos, vel, _ = self.com_of(name)
            m = self.F(l.mass)
            p += m * vel
            mc += m * pos
            Ho += m * (pos[0] * vel[1] - pos[1] * vel[0]) + self.F(l.inertia) * self.om[name]
        c = mc / M
        return sp.Matrix([p[0], p[1], Ho - (c[0] * p[1] - c[1] * p[0])])

    def energy(self):
        sp = self.sp
        T, U = sp.S.Zero, sp.S.Zero
        for name, l in self.links.items():
            pos, vel, _ = self.com_of(name)
            T += sp.Rational(1, 2) * (self.F(l.mass) * (vel[0] ** 2 + vel[1] ** 2) + self.F(l.inertia) * self.om[name] ** 2)
            U += self.F(l.mass) * self.g * pos[1]
        return T, U


@dataclass(frozen=True)
class _Point:
    link: str
    at: float


class Model:
    """A planar tree of rigid links, its root fixed or floating: data, SymPy dynamics, compiled functions.

    ``joint_names`` are the names of the coordinates of q, in order (``root_x``, ``root_y``,
    ``root_angle`` first for a floating root); ``actuated_names`` those with a torque (every joint
    not declared passive), ``passive_names`` the others."""

    def __init__(self, d: dict, path: Path | None):
        self.name: str = d["name"]
        self.gravity: float = d["gravity"]
        self.links: tuple[Link, ...] = tuple(d["links"])
        self._root: str = d["root"]
        self.root_position: tuple[float, float] = d["root_position"]
        self.root_angle: float = d["root_angle"]
        self.floating: bool = d.get("floating", False)
        self.path = path
        self._points = {k: _Point(*v) for k, v in d["points"].items()}
        joints = tuple(l.joint for l in self.links if l.parent is not None)
        self.joint_names = (ROOT_COORDINATES if self.floating else ()) + joints
        passive = {l.joint for l in self.links if l.passive} | (set(ROOT_COORDINATES) if self.floating else set())
        self.actuated_names = tuple(j for j in self.joint_names if j not in passive)
        self.passive_names = tuple(j for j in self.joint_names if j in passive)
        #: index in q of each actuated coordinate (the order of tau)
        self.actuated_index = tuple(self.joint_names.index(j) for j in self.actuated_names)
        #: False for the root's translations root_x, root_y (metres), True for the angles
        self.angular = tuple(j not in ROOT_COORDINATES[:2] for j in self.joint_names)
        self.link_names = tuple(l.name for l in self.links)
        self.point_names = tuple(self._points)
        self.n_dof = len(self.joint_names)
        self.total_mass = float(sum(l.mass for l in self.links))
        content = dict(name=self.name, gravity=self.gravity, root=self._root, root_position=self.root_position,
                       root_angle=self.root_angle, links=[asdict(l) for l in self.links],
                       **({"floating": True} if self.floating else {}),
                       points={k: [p.link, p.at] for k, p in self._points.items()})
        self.hash = hashlib.sha256(json.dumps(content, sort_keys=True).encode()).hexdigest()
        self._dyn: _Dynamics | None = None
        self._families: dict = {}
        self._sym_points: dict = {}  # name -> sym_point's (pos, vel, acc), derived once

    def __repr__(self):
        return f"Model({self.name!r}, n_dof={self.n_dof}, links={self.link_names})"

    @property
    def root_link(self) -> str:
        return self._root

    @property
    def underactuated(self) -> bool:
        """True when some coordinate has no torque (a floating root or a passive joint)."""
        return bool(self.passive_names)

    # ----------------------------------------------------------------------------- SymPy layer
    @property
    def dyn(self) -> _Dynamics:
        if self._dyn is None:
            self._dyn = _Dynamics(self)
        return self._dyn

    @property
    def q(self):
        return self.dyn.q

    @property
    def qd(self):
        return self.dyn.qd

    @property
    def qdd(self):
        return self.dyn.qdd

    def sym_inverse_dynamics(self):
        """tau(q, qd, qdd) as a SymPy Matrix (n, 1)."""
        return self.dyn.inverse_dynamics()

    def sym_mass_matrix(self):
        """M(q) = sum m Jv^T Jv + I Jw^T Jw over the links' centres of mass."""
        return self.dyn.mass_matrix()

    def sym_bias(self):
        """C(q, qd) qd + G(q) = tau(q, qd, 0)."""
        return self.sym_inverse_dynamics().xreplace({a: 0 for a in self.qdd})

    def sym_gravity(self):
        """G(q) = dV/dq."""
        sp = self.dyn.sp
        _, U = self.sym_energy()
        return sp.Matrix([U.diff(a) for a in self.q])

    def sym_energy(self):
        """(kinetic, potential) energy as SymPy expressions (potential zero at y = 0)."""
        return self.dyn.energy()

    def sym_momentum(self):
        """(p_x, p_y, H): linear momentum, angular momentum about the centre of mass."""
        return self.dyn.momentum()

    def sym_root_wrench(self):
        """(Fx, Fy, Mz): force the ground exerts on the root, moment about the root's proximal point."""
        return self.dyn.root_wrench()

    def sym_point(self, name: str):
        """(pos, vel, acc), each a SymPy Matrix (2, 1), of a named point, 'com', 'com:<link>',
        'proximal:<link>' or 'distal:<link>'."""
        # Kept per model: every build of a dense solve asks again for the same points (the
        # handstand's clearance and point constraints: 15 derivations, about 0.4 s a build).
        if name not in self._sym_points:
            self._sym_points[name] = self._derive_point(name)
        return tuple(v.copy() for v in self._sym_points[name])  # copies: a caller may edit its matrices

    def _derive_point(self, name: str):
        dyn = self.dyn
        if name in self._points:
            p = self._points[name]
            return dyn.point_on(p.link, p.at)
        if name == "com":
            sp = dyn.sp
            tot = [sp.zeros(2, 1) for _ in range(3)]
            for l in self.links:
                for i, v in enumerate(dyn.com_of(l.name)):
                    tot[i] = tot[i] + dyn.F(l.mass) * v
            return tuple(v / dyn.F(self.total_mass) for v in tot)
        kind, _, link = name.partition(":")
        if kind in ("com", "proximal", "distal") and link in dyn.links:
            at = {"com": dyn.links[link].com, "proximal": 0.0, "distal": dyn.links[link].length}[kind]
            return dyn.point_on(link, at)
        raise OcframeError(
            f"model '{self.name}': unknown point '{name}'; expected a named point ({', '.join(self.point_names)}), "
            f"'com', or 'com:<link>', 'proximal:<link>', 'distal:<link>' with a link in {', '.join(self.link_names)}")

    # --------------------------------------------------------------------------- numeric layer
    def family(self, kind: str, *, hessian: bool = True) -> Family:
        """The compiled family of ``kind`` over z = (q, qd, qdd) (3n inputs), with its derivatives.

        kind: 'inverse_dynamics' (n outputs), 'root_wrench' (Fx, Fy, Mz), 'energy' (kinetic,
        potential), 'mass_matrix' (n*n, row-major), 'point:<name>' (x, y, vx, vy, ax, ay) for any
        name sym_point accepts.
        """
        key = (kind, hessian)
        fam = self._families.get(key)
        if fam is not None:
            return fam
        if kind.startswith("point:"):
            pname = kind[len("point:"):]
            self._check_point_name(pname)
            build = lambda: [e for v in self.sym_point(pname) for e in v]  # noqa: E731
        elif kind == "inverse_dynamics":
            build = lambda: list(self.sym_inverse_dynamics())  # noqa: E731
        elif kind == "root_wrench":
            build = lambda: list(self.sym_root_wrench())  # noqa: E731
        elif kind == "energy":
            build = lambda: list(self.sym_energy())  # noqa: E731
        elif kind == "momentum":
            build = lambda: list(self.sym_momentum())  # noqa: E731
        elif kind == "mass_matrix":
            build = lambda: list(self.sym_mass_matrix())  # noqa: E731
        else:
            raise OcframeError(f"model '{self.name}': unknown family kind '{kind}'; expected one of {FAMILY_KINDS}")
        # The alias lets a warm start skip SymPy: it changes with the model content and with the
        # code that derives the expressions.
        alias = f"{self.hash}|{kind}|{hessian}|{_derivation_version()}"
        fam = cached_family(
            f"{self.name}:{kind}", alias,
            lambda: (build(), self.q + self.qd + self.qdd, (), hessian))
        self._families[key] = fam
        return fam

    def _check_point_name(self, name):
        kind, _, link = name.partition(":")
        ok = name in self._points or name == "com" or (
            kind in ("com", "proximal", "distal") and link in self.link_names)
        if not ok:
            self.sym_point(name)  # raises the explanatory error

    def _z(self, q, qd=None, qdd=None):
        q = np.asarray(q, dtype=float)
        n = self.n_dof
        parts = [q, q * 0 if qd is None else np.asarray(qd, float), q * 0 if qdd is None else np.asarray(qdd, float)]
        for nm, a in zip(("q", "qd", "qdd"), parts):
            if a.ndim == 0 or a.shape[-1] != n:
                raise OcframeError(f"model '{self.name}': {nm} must have last dimension n_dof={n}, given shape {a.shape}")
        shape = np.broadcast_shapes(*(a.shape for a in parts))
        return np.concatenate([np.broadcast_to(a, shape) for a in parts], axis=-1)

    def inverse_dynamics(self, q, qd, qdd) -> np.ndarray:
        return self.family("inverse_dynamics").value(self._z(q, qd, qdd))

    def root_wrench(self, q, qd, qdd) -> np.ndarray:
        return self.family("root_wrench").value(self._z(q, qd, qdd))

    def mass_matrix(self, q) -> np.ndarray:
        v = self.family("mass_matrix", hessian=False).value(self._z(q))
        return v.reshape(v.shape[:-1] + (self.n_dof, self.n_dof))

    def energy(self, q, qd):
        v = self.family("energy").value(self._z(q, qd))
        return v[..., 0], v[..., 1]

    def momentum(self, q, qd) -> np.ndarray:
        """(..., 3): p_x, p_y (kg m/s) and the angular momentum about the centre of mass (kg m^2/s)."""
        return self.family("momentum", hessian=False).value(self._z(q, qd))

    def point_jacobian(self, name, q) -> np.ndarray:
        """(..., 2, n): d(position of the point)/dq, from its velocity (linear in q')."""
        q = np.asarray(q, float)
        cols = [self.point(name, q, np.broadcast_to(e, q.shape))[1] for e in np.eye(self.n_dof)]
        return np.stack(cols, axis=-1)

    def point(self, name, q, qd=None, qdd=None):
        v = self.family(f"point:{name}").value(self._z(q, qd, qdd))
        if qd is None:
            return v[..., 0:2]
        if qdd is None:
            return v[..., 0:2], v[..., 2:4]
        return v[..., 0:2], v[..., 2:4], v[..., 4:6]

    # ---------------------------------------------------------------------------------- summary
    def summary(self) -> str:
        import sympy as sp

        kids = {l.name: [] for l in self.links}
        for l in self.links:
            if l.parent is not None:
                kids[l.parent].append(l)
        lines = [f"model '{self.name}'" + (f" ({self.path})" if self.path else ""),
                 f"gravity {self.gravity} m/s^2, total mass {self.total_mass:.6g} kg", "tree:"]

        def walk(link, depth):
            if link.parent is None:
                j = ("root, floating: " + ", ".join(ROOT_COORDINATES) + " (unactuated)") if self.floating else "root, fixed"
            else:
                j = f"joint {link.joint}" + ("" if link.at is None else f" at {link.at} m along {link.parent}") + (
                    ", passive" if link.passive else "")
            lines.append(f"  {'  ' * depth}{link.name} ({j}): length {link.length} m, mass {link.mass} kg, "
                         f"com {link.com} m, inertia {link.inertia} kg m^2")
            for c in kids[link.name]:
                walk(c, depth + 1)

        walk(next(l for l in self.links if l.parent is None), 0)
        lines.append(f"coordinates (order of q): {', '.join(self.joint_names)}")
        lines.append(f"actuated (order of tau): {', '.join(self.actuated_names) or 'none'}"
                     + (f"; passive: {', '.join(self.passive_names)}" if self.passive_names else ""))
        pts = ", ".join(f"{k} on {p.link} at {p.at} m" for k, p in self._points.items()) or "none"
        lines.append(f"named points: {pts}")

        def ops(exprs):
            repl, red = sp.cse(list(exprs), order="none")
            return sum(sp.count_ops(e) for _, e in repl) + sum(sp.count_ops(e) for e in red)

        G = self.sym_gravity()
        C = self.sym_bias() - G
        lines.append(f"equations: n_dof = {self.n_dof}; operations after cse: "
                     f"M {ops(self.sym_mass_matrix())}, C {ops(C)}, G {ops(G)}")
        return "\n".join(lines)


_DERIVATION_VERSION = None


def _derivation_version() -> str:
    """A digest of this file's source: editing the derivation invalidates the model-level cache."""
    global _DERIVATION_VERSION
    if _DERIVATION_VERSION is None:
        _DERIVATION_VERSION = hashlib.sha256(Path(__file__).read_bytes()).hexdigest()[:16]
    return _DERIVATION_VERSION
