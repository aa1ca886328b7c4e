"""Multi-phase problems: one movement as a sequence of phases, each with its own contacts.

A problem file that lists ``[[phases]]`` poses them in order; every top-level table is the default
of every phase, which may override it::

    model = "gymnast.toml"            # shared (a phase may name its own, with the same coordinates)
    duration = { guess = 1.2, lower = 0.9, upper = 1.6 }   # optional: the total of the phases
    [parameterization]                # defaults; a phase's own table is merged over it
    plugin = "collocation"
    N = 10
    [cost]                            # shared unless a phase gives its own
    plugin = "sthenic"
    [[constraints]]                   # held in every phase, before the phase's own
    plugin = "torque-bounds"

    [[phases]]
    name = "stance"
    duration = { guess = 0.3, lower = 0.15, upper = 0.6 }   # fixed (a number) or free
    parameterization = { N = 8 }
    guess = { initial = [...], final = [...] }              # in the phase's own time
    [[phases.constraints]]
    plugin = "contact"
    points = { toe = "ground", heel = "ground" }

    [[phases]]
    name = "landing"
    transition = "impact"             # how it starts: "continuous" (default) or "impact"

Time inside a phase starts at 0: constraints ``at = "initial"``/``"final"`` hold at the phase's
start and end (a release, a take-off). Transitions:

* ``"continuous"``: q, q' and the torques equal on both sides (what a contact that ends, a
  take-off or a release, leaves continuous; the contact forces and q'' may jump);
* ``"impact"``: q continuous; q' jumps by the impulse Lambda of the contacts that start with the
  phase, M(q) (q'+ - q'-) = J_c(q)^T Lambda, plastic: the phase's contact plugin holds the contact
  points at rest from its first point on, so they are at rest just after. Lambda has the components
  the contact holds (both for ``fixed``/``ground``, the normal for ``normal``); its normal component
  is >= 0 when the contact is ``unilateral`` and within the friction cone when it has ``friction``.
  The torques may jump with the impact.

The phases are solved together, as one NLP (one Ipopt run): each phase is built as a single-phase
problem would be (its own Pyomo block ``phase_<k>``), then the transitions and the objective, the
sum of every phase's cost terms, are added around them.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from ocframe.core.errors import OcframeError
from ocframe.problem.problem import Problem, duration_spec, problem_from, resolve

TRANSITIONS = ("continuous", "impact")
_PHASE_KEYS = {"name", "duration", "transition", "model", "parameterization", "cost", "constraints", "guess"}


@dataclass
class Phase:
    name: str
    problem: Problem  # the phase as a single-phase problem (its time starts at 0)
    transition: str  # how it starts: "continuous" or "impact" ("start" for the first phase)


@dataclass
class PhasedProblem:
    path: Path
    name: str
    parameters: dict
    phases: list
    solver: dict = field(default_factory=dict)
    # The total duration: None (free, the sum of the phases), or (guess, bounds) as for a duration.
    total: tuple | None = None

    @property
    def duration(self):
        return sum(ph.problem.duration for ph in self.phases)

    @property
    def model_path(self):  # the shared model (a phase may name its own with the same coordinates)
        return self.phases[0].problem.model_path

    @property
    def guess(self):  # each phase has its own [guess]; a sweep's perturbed starts ask the whole
        return {}

    @property
    def report(self):  # [report] entries are single-phase; a sweep asks every problem for them
        return {}


def load_phases(path: Path, data: dict, params: dict) -> PhasedProblem:
    """The [[phases]] of a problem file (read by ocframe.problem.files.load_problem)."""
    name = path.name
    tables = data["phases"]
    if not isinstance(tables, list) or not tables:
        raise OcframeError(f"{name}: phases: expected a list of [[phases]] tables, each with a name and a duration")
    if data.get("report"):
        raise OcframeError(f"{name}: [report]: not available for a multi-phase problem; solution.json has each "
                           "phase's states at its start and end in trajectory.csv (the phase column)")
    if "dense_start" in data.get("solver", {}):
        raise OcframeError(f"{name}: [solver] dense_start: not available for a multi-phase problem (its phases "
                           "are solved together from their guesses); remove it")
    shared = {k: v for k, v in data.items() if k not in ("phases", "duration", "name", "description", "report")}
    phases, seen = [], set()
    for k, table in enumerate(tables, start=1):
        if not isinstance(table, dict):
            raise OcframeError(f"{name}: [[phases]] #{k}: expected a table with name, duration, constraints")
        pname = table.get("name", f"phase{k}")
        where = f"{name}: phase {pname!r}"
        if not isinstance(pname, str) or not pname.isidentifier():
            raise OcframeError(f"{name}: [[phases]] #{k}: name: expected a word (letters, digits, _), given {pname!r}")
        if pname in seen:
            raise OcframeError(f"{where}: two phases have this name; give each phase its own name")
        seen.add(pname)
        unknown = sorted(set(table) - _PHASE_KEYS)
        if unknown:
            raise OcframeError(f"{where}: unknown key {unknown[0]!r}; a phase's keys are {', '.join(sorted(_PHASE_KEYS))}")
        if "duration" not in table:
            raise OcframeError(f"{where}: missing duration (seconds, or {{ guess, lower, upper }} for a free one)")
        transition = table.get("transition", "continuous" if k > 1 else "start")
        if k == 1 and "transition" in table:
            raise OcframeError(f"{where}: transition: the first phase has none (it starts the movement); "
                               "remove it, or give it to the phase that follows")
        if k > 1 and transition not in TRANSITIONS:
            raise OcframeError(f"{where}: transition: expected one of {', '.join(TRANSITIONS)}, given {transition!r}")
        merged = dict(shared)
        merged["duration"] = table["duration"]
        for key in ("model", "cost", "guess"):
            if key in table:
                merged[key] = table[key]
        if "parameterization" in table:
            if not isinstance(table["parameterization"], dict):
                raise OcframeError(f"{where}: parameterization: expected a table, e.g. {{ N = 10 }}")
            merged["parameterization"] = {**shared.get("parameterization", {}), **table["parameterization"]}
        merged["constraints"] = list(shared.get("constraints", [])) + list(table.get("constraints", []))
        problem = problem_from(path, merged, params, where, problem_name=pname)
        phases.append(Phase(pname, problem, transition))
    total = None
    if "duration" in data:
        total = duration_spec(resolve(data["duration"], params, f"{name}: duration"), name)
        _check_total(name, phases, total)
        if all(ph.problem.duration_bounds is None for ph in phases):
            total = None  # fixed phases that add up to it decide the total: nothing left to hold
    return PhasedProblem(path=path, name=data.get("name", path.stem), parameters=params, phases=phases,
                         solver=resolve(data.get("solver", {}), params, f"{name}: [solver]"), total=total)


def _check_total(name, phases, total):
    """Durations that cannot add up to the total are refused before anything is built."""
    lo = sum((ph.problem.duration_bounds or (ph.problem.duration,) * 2)[0] for ph in phases)
    hi = sum((ph.problem.duration_bounds or (ph.problem.duration,) * 2)[1] for ph in phases)
    guess, bounds = total
    tlo, thi = bounds or (guess, guess)
    if lo == hi and not tlo * (1 - 1e-12) <= lo <= thi * (1 + 1e-12):
        raise OcframeError(
            f"{name}: duration: the phases' fixed durations add up to {lo:g} s, not the total of "
            f"{guess if bounds is None else f'[{tlo:g}, {thi:g}]'} s; make them add up to it, or leave out the "
            "top-level duration (the phases' sum is the total)")
    if lo > thi * (1 + 1e-12) or hi < tlo * (1 - 1e-12):
        raise OcframeError(
            f"{name}: duration: the phases' durations add up to between {lo:g} and {hi:g} s, which cannot "
            f"make the total {'of ' + format(guess, 'g') if bounds is None else f'in [{tlo:g}, {thi:g}]'} s; "
            "widen a phase's duration bounds or the total")
