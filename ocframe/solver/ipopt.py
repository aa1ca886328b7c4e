"""The solver backend: Ipopt (cyipopt) on a built problem through ocframe's own NLP, with ocframe's
options, warm starts from an earlier round's primal-dual point, and Ctrl-C that returns the iterate
reached. ``solve_built(built) -> Solution``."""
from __future__ import annotations

import signal
import time

import numpy as np

from ocframe.core.errors import OcframeError
from ocframe.problem.modes import refines
from ocframe.problem.problem import SOLVER_KEYS
from ocframe.solver.nlp import OcframeNLP
from ocframe.solver.reading import Solution, read_solution
from ocframe.transcription.build import Built

#: Ipopt options ocframe sets unless the problem's [solver.ipopt] says otherwise.
#: MUMPS ordering AMF: what MUMPS picks itself on knots-mode problems; the QAMD it would pick on
#: dense-mode ones makes each iteration slower (docs/benchmarks.md).
DEFAULT_IPOPT = {"tol": 1e-8, "max_iter": 3000, "print_level": 0, "sb": "yes", "mu_strategy": "adaptive",
                 "mumps_pivot_order": 2}


#: ... and with ``hessian = "limited-memory"``. Three L-BFGS pairs instead of Ipopt's 6: every
#: iteration's low-rank KKT solve gets cheaper and the iteration counts stay comparable
#: (docs/benchmarks.md).
DEFAULT_LIMITED_MEMORY = {"hessian_approximation": "limited-memory", "limited_memory_max_history": 3}


#: Ipopt's warm start from the previous round's optimum: its primal-dual point, each variable,
#: slack and multiplier pushed 1e-4 inside its bounds: the rows a round adds are violated there,
#: and with everything left at its bound Ipopt's barrier starts near zero and the round falls into
#: the restoration phase. Only rounds that add few points start warm: warming every round ended
#: in worse optima under some BLAS kernels (docs/benchmarks.md).
WARM_IPOPT = {"warm_start_init_point": "yes", "warm_start_bound_push": 1e-4, "warm_start_bound_frac": 1e-4,
              "warm_start_slack_bound_push": 1e-4, "warm_start_slack_bound_frac": 1e-4,
              "warm_start_mult_bound_push": 1e-4, "mu_init": 1e-3}


class _Interrupt:
    """Ctrl-C stops Ipopt at the end of its iteration (status User_Requested_Stop), so the iterate
    reached so far is returned and saved instead of lost."""

    def __init__(self):
        self.hit = False

    def __enter__(self):
        try:
            self._old = signal.signal(signal.SIGINT, self._handler)
        except ValueError:  # not the main thread
            self._old = None
        return self

    def _handler(self, *_):
        self.hit = True

    def __exit__(self, *exc):
        if self._old is not None:
            signal.signal(signal.SIGINT, self._old)


def solve_built(built: Built, progress=None, warm=None) -> "Solution":
    """Ipopt on a built problem; ``warm``: an earlier Solution of the same problem (a refinement
    round's predecessor) whose primal-dual point starts this one where the two NLPs share
    variables and rows."""
    start = None if warm is None or getattr(warm, "ipopt_point", None) is None else (
        lambda nlp: _warm_point(built, nlp, warm.ipopt_point))
    nlp, info, wall, history, hessian, interrupted = run_ipopt(built.transcription.model, built.problem, progress,
                                                               start=start)
    sol = read_solution(built, nlp, info, wall, history, hessian, interrupted=interrupted)
    if "x" in info and refines(built.problem):  # what a refinement round may start from
        xk, gk = _nlp_keys(built, nlp)
        sol.ipopt_point = (dict(zip(xk, info["x"])), dict(zip(xk, info["mult_x_L"])), dict(zip(xk, info["mult_x_U"])),
                      dict(zip(gk, info["mult_g"])))
    return sol


def _nlp_keys(built, nlp):
    """A key per primal and per row that names the same quantity in the NLP of the next
    refinement round, whose added points shift every point index: pointwise variables and family
    rows by (component, time as a fraction of the duration, index), the rest by their names."""
    tr = built.transcription
    frac = np.round(np.asarray(tr.times, float) / tr.knots[-1], 9)
    at = {}
    for p, d in tr.aux.items():
        for v in d.values():
            if getattr(v, "is_variable_type", lambda: False)():
                at[id(v)] = (v.parent_component().name, frac[p], v.index()[-1])
    for name in ("q", "qd", "qdd", "tau", "qddd"):  # the model's own pointwise variables
        comp = tr.model.component(name)
        for (p, j), v in (() if comp is None else comp.items()):
            at.setdefault(id(v), (name, frac[p], j))
    # One pass over each component rather than parent_component() and index() per variable: a
    # tenth of a second of each round's start.
    xk = [at[id(v)] if id(v) in at else v.name for v in nlp.variables]
    gk = [None] * len(nlp.constraint_datas)
    for fd, _, row0 in nlp.families:
        P, r = fd.lower.shape
        keys = [(fd.qualified_name, frac[p], k) for p in fd.points for k in range(r)]
        held = fd.held()
        if held is not None:
            keys = [keys[i] for i in held]
        gk[row0:row0 + len(keys)] = keys
    # Pyomo's names only for the other rows: generating them is slow, and most rows are families'.
    return xk, [k if k is not None else cd.name for k, cd in zip(gk, nlp.constraint_datas)]


def _warm_point(built, nlp, point):
    """(x0, multipliers of the rows, of the lower and upper bounds) for ``nlp`` from an earlier
    round's optimum: shared quantities keep their values, new ones their start (multipliers 0)."""
    xs, zl, zu, lam = point
    xk, gk = _nlp_keys(built, nlp)
    x0 = nlp.init_primals()
    for i, k in enumerate(xk):
        x0[i] = xs.get(k, x0[i])
    return (x0, np.array([lam.get(k, 0.0) for k in gk]), np.array([zl.get(k, 0.0) for k in xk]),
            np.array([zu.get(k, 0.0) for k in xk]))


def run_ipopt(model, problem, progress=None, start=None):
    """Ipopt on a Pyomo model with ocframe's options and the problem's [solver]; the solution is
    loaded into the model. ``start(nlp) -> (x0, lam, zl, zu)``: a warm start (WARM_IPOPT).
    Returns (nlp, info, wall time, history, hessian, interrupted)."""
    from pyomo.contrib.pynumero.interfaces.cyipopt_interface import CyIpoptNLP

    solver = dict(problem.solver)
    hessian = solver.pop("hessian", "exact")
    for key in SOLVER_KEYS:  # every key but Ipopt's own table is ocframe's (the refinement loops')
        if key not in ("hessian", "ipopt"):
            solver.pop(key, None)
    if hessian not in ("exact", "limited-memory"):
        raise OcframeError(f"{problem.path.name}: [solver] hessian: expected \"exact\" or "
                           f"\"limited-memory\", given {hessian!r}")
    ipopt_opts = dict(DEFAULT_IPOPT)
    if hessian == "limited-memory":
        ipopt_opts.update(DEFAULT_LIMITED_MEMORY)
    user_opts = solver.pop("ipopt", {})
    ipopt_opts.update(user_opts)
    if solver:
        raise OcframeError(f"{problem.path.name}: [solver]: unknown key {next(iter(solver))!r}; "
                           f"the keys are {', '.join(SOLVER_KEYS)}")
    nlp = OcframeNLP(model, hessian=(hessian == "exact"))
    stop = _Interrupt()
    history = []

    def callback(_nlp, alg_mod, it, obj, inf_pr, inf_du, *rest):
        history.append((it, obj, inf_pr, inf_du))
        if progress is not None:
            progress(it, obj, inf_pr, inf_du)
        return not stop.hit

    point = None if start is None else start(nlp)
    if point is not None:
        ipopt_opts = {**ipopt_opts, **{k: v for k, v in WARM_IPOPT.items() if k not in user_opts}}
    cy = CyIpoptNLP(nlp, intermediate_callback=callback)
    if nlp.has_scaling() and "nlp_scaling_method" not in ipopt_opts:
        cy.set_problem_scaling(nlp.get_obj_scaling(), nlp.get_primals_scaling(), nlp.get_constraints_scaling())
        ipopt_opts["nlp_scaling_method"] = "user-scaling"
    for key, value in ipopt_opts.items():
        try:
            cy.add_option(key, value)
        except (TypeError, ValueError) as exc:
            raise OcframeError(f"{problem.path.name}: [solver.ipopt] {key} = {value!r}: "
                               f"Ipopt rejects it ({exc})") from None
    t0, c0 = time.perf_counter(), time.process_time()
    nlp.eval_time = 0.0
    with stop:
        if point is None:
            x, info = cy.solve(nlp.init_primals())
        else:
            x, info = cy.solve(point[0], lagrange=point[1], zl=point[2], zu=point[3])
    wall = time.perf_counter() - t0
    # CPU time beside the wall time: the wall time also counts the time other processes on the
    # machine (a test run, a second solve) take from this one. Neither removes a slower CPU: on a
    # virtual machine the same 441 iterations took 32 to 44 s of CPU within minutes.
    nlp.cpu_time = time.process_time() - c0
    nlp.load_into_model(x)
    return nlp, info, wall, history, hessian, stop.hit


