"""The :class:`Model`: a validated model file with its SymPy dynamics and the compiled (numeric)
functions over (q, qd, qdd); :func:`load_model` and :func:`model_from_dict` make one. The file's
schema is in :mod:`ocframe.model.schema`, the derivation in :mod:`ocframe.model.dynamics`."""
from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from ocframe.codegen import Family, cached_family, files_digest
from ocframe.core.errors import OcframeError
from ocframe.model.dynamics import Dynamics
from ocframe.model.schema import ROOT_COORDINATES, Link, read_model_file, validate

# SymPy is imported inside the functions that derive: a warm start (everything cached on disk)
# then never pays for importing it.

FAMILY_KINDS = ("inverse_dynamics", "root_wrench", "energy", "momentum", "mass_matrix", "point:<name>")

__all__ = ["FAMILY_KINDS", "ROOT_COORDINATES", "Link", "Model", "load_model", "model_from_dict"]


def load_model(path) -> Model:
    """Read and validate a model file; raises OcframeError naming the file, item, field and fix."""
    path = Path(path)
    return Model(read_model_file(path), path)


def model_from_dict(data: dict, source: str = "<dict>") -> Model:
    """A model from an already parsed mapping with the file's layout (used by tests and tools)."""
    return Model(validate(data, source), None)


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
        self._dyn: Dynamics | None = None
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
    def dyn(self) -> Dynamics:
        if self._dyn is None:
            self._dyn = Dynamics(self)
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

    def point_link(self, name: str):
        """The link a named point is on (None for 'com' and the like)."""
        p = self._points.get(name)
        return p.link if p is not None else None

    def sym_point(self, name: str):
        """(pos, vel, acc), each a SymPy Matrix (2, 1), of a named point, 'com', 'com:<link>',
        'proximal:<link>' or 'distal:<link>'."""
        # Kept per model: every build of a dense solve asks again for the same points.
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


# The modules whose text shapes the derived expressions.
_DERIVATION = ("dynamics.py", "model.py")


def _derivation_version() -> str:
    """A digest of the derivation's source: editing it invalidates the model-level cache."""
    return files_digest(str(Path(__file__).parent), _DERIVATION)
