"""The plugin contract: what ocframe hands to a plugin and what the plugin gives back.

There are four entry-point groups (see ``ocframe.core.registry``). A plugin is any object -- a module
or an instance -- with these attributes. Plugin authors import these names from ``ocframe.plugin``.

``ocframe.costs`` and ``ocframe.constraints``
    ``name`` (str), ``description`` (str, first line shown by ``ocframe plugins``),
    ``options`` (dict name -> ``Option``), and
    ``build(ctx: Context, options: dict) -> Contribution``, called once per problem, after the
    parameterization has laid out its time points and before the solve. ``options`` holds every
    declared option (given or default), already checked. A cost may also provide ``pmp`` (see
    ``Plugin.pmp``): the weights of its Lagrangian, for the ``pmp-bang-off-bang`` checker.

``ocframe.parameterizations``
    ``name``, ``description``, ``options``, ``capabilities`` (a set: ``"underactuated"`` -- it
    holds every row of the equations of motion at its points, so passive coordinates and contact
    forces may be posed; ``"free-duration"`` -- it makes ``ctx.duration_bounds`` a variable;
    ``"refine"`` -- it takes ``extra_times``; ``"hold"`` -- dense-mode refinement holds each path
    constraint between its knots only near its bounds by default), and
    ``build(ctx: Context, options: dict) -> ocframe.transcription.assembly.Transcription``, built from the
    names of ``ocframe.plugin`` only (see docs/plugins.md).

``ocframe.checkers``
    ``name``, ``description``, ``options``, and ``check(solution, options: dict) -> dict``
    (JSON-serializable), run by ``ocframe check`` on a saved solution (on each phase of a
    multi-phase solution in turn).

Everything a cost or constraint says is written in the *pointwise* SymPy symbols of one time point,
found on the ``Context``: ``ctx.q``, ``ctx.qd``, ``ctx.qdd``, ``ctx.tau`` and ``ctx.qddd`` (the
jerk d3q/dt3, for criteria such as minimum jerk; tuples, one per joint), ``ctx.t``, named points' kinematics ``ctx.point(name)``, and the root wrench
``ctx.root_wrench()``. ocframe places each expression at the time points the plugin asks for
(``at``), compiles it once with exact derivatives, and evaluates it vectorized.

Errors: a plugin raises ``ocframe.OcframeError`` (``ctx.error(...)`` builds one that names the
plugin and option) for bad options; ocframe adds the problem file and key.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Callable, Sequence

import sympy as sp

from ocframe.core.errors import OcframeError

AT = ("path", "initial", "final", "quadrature", "knots", "all", "dynamics")


@dataclass(frozen=True)
class Option:
    """One declared option of a plugin: default (``REQUIRED`` if none), unit, description, kind.

    kind is a short type name used to check values: "float", "int", "bool", "str",
    "floats" (a number or a list of numbers, one per joint/row), "pair" (two numbers [lo, hi]),
    "pairs" (a table name -> [lo, hi]), "names" (a list of str), "table" (any TOML table), "any".
    """

    default: Any
    description: str
    unit: str = ""
    kind: str = "any"
    choices: tuple = ()


REQUIRED = object()


@dataclass(frozen=True)
class Plugin:
    """The usual way to write a plugin: ``plugin = Plugin(name, description, options, build=...)``
    (or ``check=...`` for a checker). Any object with the same attributes works as well."""

    name: str
    description: str
    options: dict = field(default_factory=dict)
    build: Callable | None = None
    check: Callable | None = None
    # What the plugin can do beyond its protocol, e.g. {"refine"}: a parameterization that takes
    # an ``extra_times`` option of additional path-constraint points (dense-mode refinement).
    capabilities: frozenset = frozenset()
    # Optional, for costs: ``pmp(options, actuated, torque_limits) -> (xi, c) | None``. The
    # maximum-principle checker cannot read a Lagrangian off compiled integrals, so a cost whose
    # integrand is  sum_i xi_i |q_i' tau_i| + c_i tau_i^2 / 2  says so here: xi_i, c_i >= 0 per
    # actuated joint (in the order of ``actuated``, a tuple of names), for its checked
    # ``options`` and the solve's ``torque_limits`` {joint: (lo, hi)}. Without it, or if it
    # returns None (not of that form for these options), the checker reports "not applicable".
    pmp: Callable | None = None


@dataclass
class Auxiliary:
    """Pointwise auxiliary variables a plugin needs (e.g. the slacks p+, p- of an absolute value).

    One Pyomo variable per symbol and per point of ``at``; bounds and initial value apply to all.
    The symbols may then appear in the plugin's constraints and integrands.
    """

    name: str
    symbols: tuple
    lower: float | None = None
    upper: float | None = None
    init: float = 0.0
    at: str = "quadrature"
    # Names of the symbols as columns of trajectory.csv (e.g. contact forces F_x_O1): ocframe then
    # interpolates them over the solution's grid with the parameterization's own interpolant.
    # Needs ``at = "dynamics"`` (every point of the parameterization).
    labels: tuple = ()


@dataclass
class PointwiseConstraint:
    """lower <= exprs(z_p) <= upper at every point p of ``at`` (lower == upper: an equality)."""

    name: str
    exprs: Sequence
    lower: Any = None  # number, one per row, or None (unbounded)
    upper: Any = None
    at: str = "path"
    labels: Sequence[str] = ()
    # Physical unit of the rows (one string, or one per row), for the violation reports.
    unit: Any = ""
    # A set of points left out of ``at`` (e.g. "final": a bound that an equality of the same
    # plugin already decides there, which would otherwise be held twice).
    except_at: str = ""


@dataclass
class Integral:
    """A cost term: coefficient * integral over [0, T] of integrand(z(t)) dt, by the quadrature of
    the parameterization. ``name`` is what results report (e.g. "J_s")."""

    name: str
    integrand: Any
    coefficient: float = 1.0


@dataclass
class Contribution:
    """What a cost or constraint plugin adds to a problem."""

    terms: list[Integral] = field(default_factory=list)
    constraints: list[PointwiseConstraint] = field(default_factory=list)
    auxiliaries: list[Auxiliary] = field(default_factory=list)
    # Called after the solve with the Solution; returns extra numbers to report (e.g. J_e on a
    # dense grid), merged into ``solution.costs``.
    report: Callable | None = None
    # Called with a trajectory dict (t, q, qd, qdd, tau, wrench arrays); returns extra columns
    # {name: array (len(t),)} for trajectory.csv and plots (e.g. the contact forces).
    columns: Callable | None = None
    # Forces the environment exerts, as n expressions (one per coordinate of q) added to the
    # right-hand side of the equations of motion: M q'' + C + G = S^T tau + sum of these. A contact
    # force F at point P gives J_P(q)^T F (``ctx.generalized_force``). Its variables are
    # auxiliaries ``at = "dynamics"``.
    generalized_force: Sequence | None = None
    # What ``ocframe.model.physics`` needs to recompute the generalized force from the saved trajectory:
    # [{"point": name, "columns": [F_x column, F_y column]}], written to solution.json.
    forces: list = field(default_factory=list)


class Context:
    """What a plugin sees of the problem being built. Created by ocframe, one per problem."""

    def __init__(self, model, duration, plugin="", torque_limits=None, parameters=None, duration_bounds=None):
        self.model = model
        # The duration in seconds; with a free duration, its guess (and duration_bounds its bounds).
        self.duration = float(duration)
        self.duration_bounds = tuple(duration_bounds) if duration_bounds is not None else None
        #: the duration as a pointwise symbol (a free duration's variable), for parameterizations
        self.duration_symbol = sp.Symbol("T_duration")
        self.q, self.qd, self.qdd = tuple(model.q), tuple(model.qd), tuple(model.qdd)
        # One torque per actuated coordinate: passive joints and a floating root's coordinates have none.
        self.tau = tuple(sp.Symbol(f"tau_{j}") for j in model.actuated_names)
        self.qddd = tuple(sp.Symbol(f"qddd_{j}") for j in model.joint_names)
        self.t = sp.Symbol("t")
        self.plugin = plugin
        # {joint: (tau_min, tau_max)}, set by the torque-bounds constraint when it is built (the
        # constraints are built before the cost), empty if the problem has none.
        self.torque_limits = dict(torque_limits or {})
        self.parameters = dict(parameters or {})
        #: Whether q and q' at the knots fix the motion between them (Hermite-Simpson's cubic of its
        #: ends' values and slopes; a Radau element's interior points are variables of their own):
        #: set from the parameterization's Transcription before the constraints are built.
        self.knots_determine_motion = True
        self._n_aux = 0

    # -- symbols ---------------------------------------------------------------------------------
    @property
    def joint_names(self):
        """Names of the coordinates of q (with root_x, root_y, root_angle first for a floating root)."""
        return tuple(self.model.joint_names)

    @property
    def actuated_names(self):
        """Names of the actuated coordinates, the order of ``ctx.tau``."""
        return tuple(self.model.actuated_names)

    def actuated(self, name, option="joints") -> int:
        """Index in ``ctx.tau`` of an actuated joint, or an error naming passive joints as such."""
        if name in self.model.passive_names:
            raise self.error(option, f"joint {name!r} is passive (no torque); the actuated joints are "
                                     f"{', '.join(self.actuated_names)}")
        if name not in self.actuated_names:
            raise self.error(option, f"unknown joint {name!r}; the actuated joints are "
                                     f"{', '.join(self.actuated_names)}")
        return self.actuated_names.index(name)

    def angle_scale(self, unit):
        """Per coordinate of q, the factor from ``unit`` ("deg" or "rad") to SI: degrees apply to
        the angles only, a floating root's root_x and root_y stay in metres."""
        f = math.pi / 180 if unit == "deg" else 1.0
        return [f if a else 1.0 for a in self.model.angular]

    def generalized_force(self, point, force, option="point"):
        """J_P(q)^T F: the n generalized forces of a force F = (F_x, F_y) (SymPy) acting at a point."""
        pos = self.point(point, option)[0]
        J = pos.jacobian(sp.Matrix(self.q))
        return list(J.T * sp.Matrix(force))

    def joint(self, name, option="joints") -> int:
        """Index of a joint by name, or an error naming the plugin, option and the joints."""
        try:
            return self.joint_names.index(name)
        except ValueError:
            raise self.error(option, f"unknown joint {name!r}; the joints are {', '.join(self.joint_names)}")

    def point(self, name, option="point"):
        """(position, velocity, acceleration) of a named point, 'com' or 'com:<link>': SymPy 2-vectors."""
        try:
            return self.model.sym_point(name)
        except (KeyError, OcframeError, ValueError):
            names = ", ".join(list(self.model.point_names) + ["com"])
            raise self.error(option, f"unknown point {name!r}; the points are {names} "
                                     "(or 'com:<link>', 'distal:<link>')") from None

    def root_wrench(self):
        """(F_x, F_y, M_z): the force and moment about the root joint that the ground exerts."""
        return self.model.sym_root_wrench()

    def symbols(self, prefix, n):
        """n fresh pointwise symbols, unique in this problem (for auxiliary variables)."""
        self._n_aux += 1
        return tuple(sp.Symbol(f"{prefix}{self._n_aux}_{k}") for k in range(n))

    def error(self, option, message) -> OcframeError:
        return OcframeError(f"plugin {self.plugin!r}, option {option!r}: {message}")


def check_options(plugin, given: dict, where: str) -> dict:
    """Declared options with defaults filled in; unknown or ill-typed options raise, naming them."""
    declared: dict = getattr(plugin, "options", {}) or {}
    unknown = [k for k in given if k not in declared]
    if unknown:
        raise OcframeError(
            f"{where}: plugin {plugin.name!r} has no option {unknown[0]!r}; "
            f"its options are {', '.join(declared) or '(none)'}"
        )
    out = {}
    for key, opt in declared.items():
        if key in given:
            out[key] = _check_kind(plugin.name, key, opt, given[key], where)
        elif opt.default is REQUIRED:
            raise OcframeError(f"{where}: plugin {plugin.name!r} needs option {key!r} ({opt.description})")
        else:
            out[key] = opt.default
    return out


def _is_num(v):
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _check_kind(pname, key, opt: Option, value, where):
    def bad(expected):
        unit = f" in {opt.unit}" if opt.unit else ""
        return OcframeError(
            f"{where}: plugin {pname!r}, option {key!r}: expected {expected}{unit}, given {value!r}"
        )

    k = opt.kind
    if opt.choices and value not in opt.choices:
        raise bad("one of " + ", ".join(repr(c) for c in opt.choices))
    if k == "float":
        if not _is_num(value) or math.isnan(value):
            raise bad("a number")
        return float(value)
    if k == "int":
        if not isinstance(value, int) or isinstance(value, bool):
            raise bad("an integer")
        return value
    if k == "bool":
        if not isinstance(value, bool):
            raise bad("true or false")
        return value
    if k == "str":
        if not isinstance(value, str):
            raise bad("a string")
        return value
    if k == "floats":
        if _is_num(value) and not math.isnan(value):
            return float(value)
        if isinstance(value, dict) and set(value) == {"deg"}:
            return _deg(value["deg"], bad)
        if isinstance(value, list) and all(_is_num(v) and not math.isnan(v) for v in value):
            return [float(v) for v in value]
        raise bad("a number or a list of numbers, not nan (or { deg = [...] })")
    if k == "pair":
        if isinstance(value, dict) and set(value) == {"deg"}:
            value = _deg(value["deg"], bad)
        if isinstance(value, list) and len(value) == 2 and all(_is_num(v) and not math.isnan(v) for v in value):
            if value[0] > value[1]:
                raise bad("a pair [lower, upper] with lower <= upper")
            return [float(v) for v in value]
        raise bad("a pair [lower, upper] (or { deg = [lower, upper] })")
    if k == "pairs":
        if not isinstance(value, dict):
            raise bad("a table name = [lower, upper]")
        return {n: _check_kind(pname, f"{key}.{n}", Option(None, opt.description, opt.unit, "pair"), v, where)
                for n, v in value.items()}
    if k == "names":
        if isinstance(value, str):
            value = [value]
        if not (isinstance(value, list) and all(isinstance(v, str) for v in value)):
            raise bad("a list of names")
        return value
    if k == "table":
        if not isinstance(value, dict):
            raise bad("a table")
        return value
    return value


def _deg(v, bad):
    if _is_num(v) and not math.isnan(v):
        return math.radians(v)
    if isinstance(v, list) and all(_is_num(x) and not math.isnan(x) for x in v):
        return [math.radians(x) for x in v]
    raise bad("degrees: a number or a list of numbers")
