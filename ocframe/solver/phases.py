"""Solving a multi-phase problem: one Ipopt run over all its phases (ocframe.transcription.link
builds them as one NLP), its dense-mode and mesh refinement rounds, and the Solution that holds one
Solution per phase."""
from __future__ import annotations

import copy

import numpy as np
import pyomo.environ as pyo

from ocframe.problem.phases import PhasedProblem
from ocframe.results.solution import Solution
from ocframe.solver.ipopt import run_ipopt
from ocframe.solver.reading import read_solution, term_values
from ocframe.solver.refine import Stage, count_earlier, refine_dense, refine_mesh, residual_tol
from ocframe.transcription.link import BuiltPhases, build_phases, phase_guess


def solve_phases(pp: PhasedProblem, guess=None, progress=None):
    """One Ipopt run over all phases; the Solution holds one Solution per phase (``phases``). The
    refinement loops are the single-phase ones (ocframe.solver.refine): in dense mode the grid
    times where a phase's path constraints are violated become constraint points of that phase;
    with ``[solver] residual_tol`` (N m) the elements of any phase whose equations-of-motion
    residual on the grid exceeds it are halved; after each round all phases are solved again."""
    pp = copy.deepcopy(pp)  # refinement writes the phases' extra_times, meshes and durations
    for k, ph in enumerate(pp.phases):  # a free duration starts where the guess has it
        part = phase_guess(guess, k) if guess is not None and not isinstance(guess, dict) else None
        if part is not None and ph.problem.duration_bounds is not None:
            lo, hi = ph.problem.duration_bounds
            ph.problem.duration = float(np.clip(part.duration, lo, hi))
    stage = Phases(pp, progress)
    residual_tol(stage.solver, stage.name, stage.problems)  # bad input fails before the first solve
    sol = refine_dense(stage, stage.solve(guess, warm=False), progress)
    return refine_mesh(stage, sol, progress)


class Phases(Stage):
    """A multi-phase problem as the refinement loops see it (ocframe.solver.refine.Stage). Its
    rounds start cold: warm starts were measured and tuned on single-phase problems only."""

    warm_rounds = False

    def __init__(self, pp, progress):
        self.pp, self.progress, self.name, self.n_points = pp, progress, pp.path.name, 0
        self.problems = [ph.problem for ph in pp.phases]

    @property
    def solver(self):
        return self.pp.solver

    @solver.setter
    def solver(self, value):
        self.pp.solver = value

    def parts(self, sol):
        return list(sol.phases)

    def solve(self, guess, warm):
        built = build_phases(self.pp, guess)
        self.n_points = sum(len(b.transcription.times) for b in built.phases)
        return combine(built, *run_ipopt(built.model, self.pp, self.progress))

    def continued(self, new, earlier):
        """Each phase reports the totals too (one Ipopt run per round for all phases)."""
        count_earlier(new, earlier)
        for part in new.phases:
            part.iterations, part.wall_time_s, part.cpu_time_s, part.eval_time_s = (
                new.iterations, new.wall_time_s, new.cpu_time_s, new.eval_time_s)
        return new


def combine(built: BuiltPhases, nlp, info, wall, history, hessian, interrupted):
    pp = built.problem
    parts, start = [], 0.0
    for k, (ph, b) in enumerate(zip(pp.phases, built.phases)):
        m = b.transcription.model
        fams = {id(c._ocframe_family) for c in m.component_objects(pyo.Constraint, descend_into=True)
                if getattr(c, "_ocframe_family", None) is not None}
        own = dict(info)
        terms = m.objective._ocframe_terms
        own["obj_val"] = float(sum(float(c) * v for (c, _), (_, v) in zip(terms, term_values(nlp, terms))))
        sol = read_solution(b, nlp, own, wall, history, hessian, interrupted, families=fams)
        sol.extra["phase"] = {"name": ph.name, "index": k, "start": start, "transition": ph.transition}
        if k in built.impulses:
            labels, var = built.impulses[k]
            sol.extra["phase"]["impulse"] = {lab: float(pyo.value(var[i])) for i, lab in enumerate(labels)}
        start += sol.duration
        parts.append(sol)
    first = parts[0]
    costs = {"J": float(info["obj_val"])}
    for sol in parts:
        for key, v in sol.costs.items():
            if key != "J" and isinstance(v, (int, float)):
                costs[key] = costs.get(key, 0.0) + float(v)
    if not first.success:
        costs["J"] = float(sum(sol.costs["J"] for sol in parts))
    total = Solution(
        problem=pp.name, success=first.success, status=first.status, status_msg=first.status_msg,
        message=first.message, iterations=first.iterations, wall_time_s=wall, cpu_time_s=nlp.cpu_time,
        eval_time_s=nlp.eval_time,
        build_time_s=built.build_time, objective=costs["J"], parameters=dict(pp.parameters),
        parameterization={"phases": [sol.parameterization for sol in parts]}, hessian=hessian,
        joint_names=list(first.joint_names), actuated_names=list(first.actuated_names), duration=start,
        knots=_knots(parts), history=history, costs=costs,
        violations={f"{sol.extra['phase']['name']}.{key}": v for sol in parts for key, v in sol.violations.items()},
        initial_kinetic_energy=first.initial_kinetic_energy)
    total.phases = parts
    total.extra["model_path"] = first.extra.get("model_path")
    total.extra["torque_limits"] = first.extra.get("torque_limits", {})
    forces = {f["point"]: f for sol in parts for f in sol.extra.get("contact_forces", [])}
    if forces:
        total.extra["contact_forces"] = list(forces.values())
    warnings = [f"phase {sol.extra['phase']['name']}: {w}" for sol in parts for w in sol.extra.get("warnings", [])]
    if warnings:
        total.extra["warnings"] = warnings
    total.built = built
    return total


def _knots(parts):
    out = []
    for sol in parts:
        k = np.asarray(sol.knots, float) + sol.extra["phase"]["start"]
        out += k[1:].tolist() if out else k.tolist()
    return out
