"""``build(problem) -> Built``: the problem's Pyomo model with every plugin's rows in place (see
ocframe.transcription.assembly for its layout), refused with the fix before building when the model or
problem asks for what the parameterization cannot do."""
from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyomo.environ as pyo

import ocframe.core.registry as _registry
from ocframe.core.collector import collector_paused
from ocframe.core.errors import OcframeError
from ocframe.core.protocols import Context, check_options
from ocframe.model.model import load_model
from ocframe.problem.problem import Problem
from ocframe.transcription.assembly import (
    Transcription,
    add_contribution,
    add_dynamics,
    applied_forces,
    drop_repeated_rows,
    drop_unread_torques,
    drop_unused_jerk,
    hold_equal_torques,
    rows_as_variable_bounds,
    set_objective,
    set_scaling,
)
from ocframe.transcription.guess import guess_trajectory


@dataclass
class Built:
    problem: Problem
    ctx: Context
    transcription: Transcription
    contributions: dict  # block name -> (PluginSpec, Contribution, families)
    build_time: float


def _load(group, spec):
    """A plugin by name, its errors prefixed with the table that named it."""
    try:
        return _registry.load(group, spec.plugin)
    except OcframeError as exc:  # the same kind (a PluginError stays one), named by its table
        raise type(exc)(f"{spec.where}: {exc}") from None


def _call(fn, ctx, options, where):
    """A plugin's build, its errors prefixed with the problem file and table that named it."""
    try:
        return fn(ctx, options)
    except OcframeError as exc:
        raise OcframeError(f"{where}: {exc}") from None


_MODELS: dict = {}  # (path, text) -> Model: its SymPy derivations, made once per process


def _model(path):
    """The model of a file, shared by every build of this process while the file reads the same:
    a dense solve builds four times, and each fresh Model derived its SymPy equations again."""
    path = Path(path)
    try:
        key = (str(path.resolve()), path.read_bytes())
    except OSError:
        return load_model(path)  # its own clear error
    if key not in _MODELS:
        _MODELS[key] = load_model(path)
    return _MODELS[key]


@collector_paused()
def build(problem: Problem, guess=None) -> Built:
    """The Pyomo model of a problem (see ocframe.transcription.assembly for its layout)."""
    t0 = time.perf_counter()
    model = _model(problem.model_path)
    if not model.joint_names:
        raise OcframeError(
            f"{problem.path.name}: model: {Path(problem.model_path).name} has no coordinate to move (one link, its "
            "root fixed); add a link with a joint, or make the root floating ([root] floating = true)")
    ctx = Context(model, problem.duration, parameters=problem.parameters,
                  duration_bounds=problem.duration_bounds)
    ctx.guess = guess if guess is not None else problem.guess
    ctx.file_guess = problem.guess  # what a guess solution lacks (another model's) comes from it
    ctx.problem_dir = problem.path.parent
    _call(lambda c, _: guess_trajectory(c), ctx, None, problem.path.name)  # bad [guess]: before anything
    spec = problem.parameterization
    plugin = _load("parameterizations", spec)
    caps = getattr(plugin, "capabilities", frozenset())
    _check_capabilities(problem, model, caps)
    ctx.plugin = spec.plugin
    tr = _call(plugin.build, ctx, check_options(plugin, spec.options, spec.where), spec.where)
    ctx.knots_determine_motion = tr.knots_determine_motion
    contributions, forces, force_symbols = {}, [], []
    for k, cspec in enumerate(problem.constraints, start=1):
        cplug = _load("constraints", cspec)
        ctx.plugin = cspec.plugin
        contrib = _call(cplug.build, ctx, check_options(cplug, cspec.options, cspec.where), cspec.where)
        if contrib.generalized_force is not None:
            if "underactuated" not in caps:
                raise OcframeError(
                    f"{cspec.where}: [parameterization] {spec.plugin} cannot hold contact forces (it computes "
                    f"every torque by inverse dynamics); use plugin = \"collocation\" in [parameterization]")
            forces.append(contrib.generalized_force)
            force_symbols += [s for aux in contrib.auxiliaries for s in aux.symbols]
        name = f"c{k}_{cspec.plugin.replace('-', '_')}"
        fams, _ = add_contribution(ctx, tr, name, contrib, cspec.where, hold=problem.hold)
        contributions[name] = (cspec, contrib, fams)
    placed = [(c, fd) for _, contrib, fams in contributions.values() for c, fd in zip(contrib.constraints, fams)]
    drop_repeated_rows(tr, placed)
    _say_passive(contributions, hold_equal_torques(ctx, tr, placed))
    rows_as_variable_bounds(tr, placed)
    if forces:
        add_dynamics(ctx, tr, forces, force_symbols)
        _start_forces(ctx, tr, contributions)
    cost_plugin = _load("costs", problem.cost)
    ctx.plugin = problem.cost.plugin
    contrib = _call(cost_plugin.build, ctx, check_options(cost_plugin, problem.cost.options, problem.cost.where),
                    problem.cost.where)
    fams, terms = add_contribution(ctx, tr, "cost", contrib, problem.cost.where)
    contributions["cost"] = (problem.cost, contrib, fams)
    set_objective(tr, terms)
    drop_unused_jerk(tr)
    if not forces:  # after every reader of the torques is in place
        add_dynamics(ctx, tr, points=drop_unread_torques(ctx, tr))
    set_scaling(tr, ctx)
    return Built(problem, ctx, tr, contributions, time.perf_counter() - t0)


def _say_passive(contributions, held):
    """The summary's line for joints made passive by equal torque bounds (hold_equal_torques)."""
    if not held:
        return
    text = ", ".join(f"{j} (torque {v:g} N m)" for j, v in held)
    line = (f"torque bounds lower = upper on {text}: {'that joint is' if len(held) == 1 else 'those joints are'} "
            "treated as passive, the torque fixed at that value (passive = true in the model file says so "
            "directly)")
    contrib = next(contrib for _, contrib, _ in contributions.values())
    before = contrib.report

    def report(sol, traj):
        out = dict(before(sol, traj) or {}) if before is not None else {}
        out["warning:passive_by_bounds"] = line
        return out

    contrib.report = report


def time_scale(built):
    """T / T_guess: a free duration's optimum rescales the times of the transcription, which is laid
    out at the guessed duration (1 when the duration is fixed)."""
    tr = built.transcription
    return float(pyo.value(tr.duration_var)) / built.ctx.duration if tr.duration_var is not None else 1.0


def _check_capabilities(problem, model, caps):
    """What a model or problem needs of its parameterization, refused with the fix before building."""
    name = problem.parameterization.plugin
    where = f"{problem.path.name}: [parameterization] plugin = {name!r}"
    if model.underactuated and "underactuated" not in caps:
        raise OcframeError(
            f"{where}: the model {Path(problem.model_path).name} has unactuated coordinates "
            f"({', '.join(model.passive_names)}) whose equations of motion {name} cannot hold between its "
            f"points (it computes every torque by inverse dynamics); use plugin = \"collocation\"")
    if problem.duration_bounds is not None and "free-duration" not in caps:
        raise OcframeError(f"{where}: cannot make the duration free; use plugin = \"collocation\", or give "
                           "duration as a number of seconds")


_FORCE_MAPS: dict = {}  # (model, forces, unknowns) -> (Model, _force_map's function)


def _force_map(ctx, forces, unknowns):
    """q -> the Jacobian of the equations' right-hand side in the torques and contact forces (it
    is linear in them), once per process for a model and its forces: every refinement round
    starts its forces again, and the Jacobian and its lambdify were a tenth of a contact build."""
    import sympy as sp

    key = (id(ctx.model), tuple(tuple(f) for f in forces), tuple(unknowns))
    hit = _FORCE_MAPS.get(key)
    if hit is None or hit[0] is not ctx.model:
        A = sp.Matrix(applied_forces(ctx, forces)).jacobian(sp.Matrix(unknowns))  # linear in the unknowns
        hit = _FORCE_MAPS[key] = (ctx.model, sp.lambdify(ctx.q, A, "numpy"))
    return hit[1]


def _start_forces(ctx, tr, contributions):
    """Start values of the torques and contact forces: at each point, the least-squares solution
    of S^T tau + sum J^T F = M q'' + C + G at the guessed motion (what the guess asks of the
    actuators and the environment together), instead of forces at zero."""
    model, m = ctx.model, tr.model
    unknowns, var_of, forces = list(ctx.tau), {}, []
    for name, (spec, contrib, fams) in contributions.items():
        if contrib.generalized_force is None:
            continue
        forces.append(contrib.generalized_force)
        block = m.component(name)
        for aux in contrib.auxiliaries:
            unknowns += list(aux.symbols)
            var_of.update({s: (block.component(f"aux_{aux.name}"), k) for k, s in enumerate(aux.symbols)})
    fA = _force_map(ctx, forces, unknowns)
    pts = np.asarray(tr.sets["dynamics"], int)
    q, qd, qdd = (np.array([[pyo.value(v[p, j]) for j in range(len(ctx.q))] for p in pts])
                  for v in (m.q, m.qd, m.qdd))
    b = model.inverse_dynamics(q, qd, qdd)
    tau = m.component("tau")
    for i, p in enumerate(pts):
        x = np.linalg.lstsq(np.asarray(fA(*q[i]), float), b[i], rcond=None)[0]
        for a in range(len(ctx.tau)):
            if tau[p, a].value is not None:  # a start: it may lie beyond a bound (Ipopt pushes it in)
                tau[p, a].set_value(float(x[a]), skip_validation=True)
        for k, s in enumerate(unknowns[len(ctx.tau):]):
            var, c = var_of[s]
            var[i, c].set_value(float(x[len(ctx.tau) + k]), skip_validation=True)
