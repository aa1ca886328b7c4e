"""Solving a multi-phase problem: one Ipopt run over all its phases (ocframe.transcription.link
builds them as one NLP), its dense-mode and mesh refinement rounds, and the Solution that holds one
Solution per phase."""
from __future__ import annotations

import copy

import numpy as np
import pyomo.environ as pyo

from ocframe.problem.modes import refines
from ocframe.problem.phases import PhasedProblem
from ocframe.results.solution import Solution
from ocframe.solver.ipopt import run_ipopt
from ocframe.solver.reading import read_solution
from ocframe.solver.refine import (
    DEFAULT_REFINE,
    count_earlier,
    element_residuals,
    lay_out_mesh_round,
    lay_out_round,
    mesh_round_solver,
    refinement_round,
    residual_tol,
    violated_fractions,
)
from ocframe.transcription.link import BuiltPhases, build_phases, phase_guess


def solve_phases(pp: PhasedProblem, guess=None, progress=None):
    """One Ipopt run over all phases; the Solution holds one Solution per phase (``phases``). In
    dense mode, refinement as for one phase (ocframe.solver.refine.refine_dense): the grid times where a
    phase's path constraints are violated become constraint points of that phase, and all phases
    are solved again from the previous solution. With ``[solver] residual_tol`` (N m), mesh
    refinement as for one phase (ocframe.solver.refine.refine_mesh): the elements of any phase whose
    equations-of-motion residual on the grid exceeds it are halved, and all phases are solved
    again (at most ``mesh_rounds``, default 4)."""
    pp = copy.deepcopy(pp)  # refinement writes the phases' extra_times, meshes and durations
    for k, ph in enumerate(pp.phases):  # a free duration starts where the guess has it
        part = phase_guess(guess, k) if guess is not None and not isinstance(guess, dict) else None
        if part is not None and ph.problem.duration_bounds is not None:
            lo, hi = ph.problem.duration_bounds
            ph.problem.duration = float(np.clip(part.duration, lo, hi))
    tol = residual_tol(pp.solver, pp.path.name, [ph.problem for ph in pp.phases])
    sol = _solve_refined(pp, guess, progress)
    if tol is None:
        return sol
    history, rounds = [], int(pp.solver.get("mesh_rounds", 4))
    for k in range(rounds + 1):
        worst = [element_residuals(p) for p in sol.phases]
        bad = [np.nonzero(w > tol)[0] for w in worst]
        history.append({"round": k, "elements": sum(map(len, worst)), "max_residual": max(float(w.max()) for w in worst),
                        "split": sum(map(len, bad)), "per_phase": {p.extra["phase"]["name"]: {
                            "elements": len(w), "max_residual": float(w.max()), "split": len(b)}
                            for p, w, b in zip(sol.phases, worst, bad)}, "status": sol.status_msg})
        if not any(map(len, bad)) or sol.status not in (0, 1) or k == rounds:
            break
        for ph, p, b in zip(pp.phases, sol.phases, bad):
            lay_out_mesh_round(ph.problem, p, b)
        pp.solver = mesh_round_solver(pp.solver)
        sol = _continued(_solve_refined(pp, sol, progress), sol)
    sol.extra["mesh_refinement"] = history
    return sol


def _continued(new, earlier):
    """A solve continued from ``earlier`` reports the iterations and times of both, the whole and
    each phase alike (one Ipopt run per round for all phases: the same totals)."""
    count_earlier(new, earlier)
    for part in new.phases:
        part.iterations, part.wall_time_s, part.cpu_time_s, part.eval_time_s = (
            new.iterations, new.wall_time_s, new.cpu_time_s, new.eval_time_s)
    return new


def _solve_refined(pp, guess, progress):
    """One solve of all phases and its dense-mode refinement rounds."""
    rounds = int(pp.solver.get("refine", DEFAULT_REFINE))
    tol = float(pp.solver.get("refine_tol", 1e-6))
    added = [[t / ph.problem.duration for t in ph.problem.parameterization.options.get("extra_times", [])]
             for ph in pp.phases]
    history, sol = [], None
    for k in range(rounds + 1):
        built = build_phases(pp, guess if sol is None else sol)
        new = combine(built, *run_ipopt(built.model, pp, progress))
        sol = new if sol is None else _continued(new, sol)
        times = [violated_fractions(p, a, tol) if refines(ph.problem) else []
                 for ph, p, a in zip(pp.phases, sol.phases, added)]
        history.append(refinement_round(k, sol, sum(map(len, times)), history))
        if not any(times) or sol.status not in (0, 1) or k == rounds:
            break
        for ph, p, a, extra in zip(pp.phases, sol.phases, added, times):
            a[:] = sorted(a + extra)
            lay_out_round(ph.problem, p, a)
    if len(history) > 1 or history[0]["added_points"]:
        sol.extra["refinement"] = history
    return sol


def combine(built: BuiltPhases, nlp, info, wall, history, hessian, interrupted):
    pp = built.problem
    parts, start = [], 0.0
    for k, (ph, b) in enumerate(zip(pp.phases, built.phases)):
        m = b.transcription.model
        fams = {id(c._ocframe_family) for c in m.component_objects(pyo.Constraint, descend_into=True)
                if getattr(c, "_ocframe_family", None) is not None}
        own = dict(info)
        own["obj_val"] = float(sum(float(c) * pyo.value(comp) for c, comp in m.objective._ocframe_terms))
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
    total._built = built
    return total


def _knots(parts):
    out = []
    for sol in parts:
        k = np.asarray(sol.knots, float) + sol.extra["phase"]["start"]
        out += k[1:].tolist() if out else k.tolist()
    return out
