"""Inputs.jac_values and hess_values, sparse maps built from A_p's nonzeros, against the dense
batched products they replaced (J_p A_p and A_p^T H_p A_p over all L columns of every point, kept
here as the reference): on random family structures (no linear inputs, no mixed ones, P = 0, no
Hessian entries among them) and on the families of real problems at random points within bounds.
The NLP's Hessian against finite differences of its gradient is tests/test_nlp.py's."""
from __future__ import annotations

from functools import cache
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from ocframe import build, load_problem
from ocframe.solver.nlp import OcframeNLP
from ocframe.solver.nlp_inputs import Inputs

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "tests" / "data"
HANDSTAND = ROOT / "examples" / "handstand"
RTOL = 1e-12

PROBLEMS = {  # spline (knots and dense mode, mixed inputs in the energetic split) and collocation
    "pendulum": (DATA / "pendulum_swingup.toml", {}),
    "state-constrained": (DATA / "state_constrained.toml", {}),
    "bang-handstand-collocation": (DATA / "bang_handstand_collocation.toml", {}),
    "handstand-free": (HANDSTAND / "free.toml", {"N": 2, "alpha": 0.5}),
    "handstand-constrained-knots": (HANDSTAND / "constrained.toml", {"N": 2, "mode": "knots"}),
    "handstand-constrained-dense": (HANDSTAND / "constrained.toml", {"N": 2}),
}


def dense_jac_values(inp, jv):
    f = inp.f
    parts = [jv[:, inp._jsel].ravel()]
    if inp._lin_rows.size:
        J = np.zeros((inp.P, f.n_out, f.n_in))
        J[:, f.jac_rows, f.jac_cols] = jv
        parts.append((J[:, inp._lin_rows][:, :, inp.lin] @ inp.A)[inp._jmask])
    return np.concatenate(parts)


def dense_hess_values(inp, hv):
    f = inp.f
    parts = [hv[:, inp._hs].ravel()]
    if inp.lin.size and len(f.hess_rows):
        H = np.zeros((inp.P, f.n_in, f.n_in))
        H[:, f.hess_rows, f.hess_cols] = hv
        H[:, f.hess_cols, f.hess_rows] = hv
        full = np.matmul(np.swapaxes(inp.A, 1, 2), H[:, inp.lin][:, :, inp.lin] @ inp.A)
        parts.append(full[inp._hmask])
        if inp._sm.size:
            parts.append((H[:, inp._sel_mixed][:, :, inp.lin] @ inp.A)[inp._smask])
    return np.concatenate(parts)


def assert_maps_match(inp, jv, hv):
    jac_rows, _ = inp.jac_pattern(0)
    for got, want, n in [(inp.jac_values(jv), dense_jac_values(inp, jv), len(jac_rows)),
                         (inp.hess_values(hv), dense_hess_values(inp, hv), len(inp.hess_pattern()[0]))]:
        assert got.shape == want.shape == (n,)
        assert np.abs(got - want).max(initial=0) <= RTOL * np.abs(want).max(initial=0)


# ---- random family structures -----------------------------------------------------------------------
def _family(n_in, inputs, jac, hess, n, seed=0):
    """Inputs of a family of n_in inputs over n primals, inputs[p][k] = (primals, coefficients,
    constant), with Jacobian entries jac (row, input) and lower-triangle Hessian entries hess, and
    random Jacobian and Hessian values at its points."""
    rng = np.random.default_rng(seed)
    ix = lambda pairs, i: np.array([pair[i] for pair in pairs], np.int64)
    family = SimpleNamespace(n_in=n_in, n_out=1 + max((r for r, _ in jac), default=0),
                             jac_rows=ix(jac, 0), jac_cols=ix(jac, 1), hess_rows=ix(hess, 0), hess_cols=ix(hess, 1))
    inp = Inputs(SimpleNamespace(inputs=inputs, family=family), lambda term: term, n)
    return inp, rng.standard_normal((len(inputs), len(jac))), rng.standard_normal((len(inputs), len(hess)))


@st.composite
def families(draw):
    """Each input a selection (one primal, coefficient 1) or linear (up to 3 primals, possibly
    none, and a constant) at P = 0-4 points; random Jacobian and Hessian patterns."""
    P, n_in, n = draw(st.integers(0, 4)), draw(st.integers(1, 5)), draw(st.integers(1, 10))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    kinds = draw(st.lists(st.booleans(), min_size=n_in, max_size=n_in))  # True: linear
    inputs = []
    for _ in range(P):
        cols = [rng.choice(n, int(rng.integers(0, min(3, n) + 1)), replace=False) if lin else [rng.integers(n)]
                for lin in kinds]
        inputs.append([(tuple(int(c) for c in cs), tuple(rng.standard_normal(len(cs))) if lin else (1.0,),
                        float(rng.standard_normal()) if lin else 0.0) for cs, lin in zip(cols, kinds)])
    pj, ph = draw(st.sampled_from([0.0, 0.5, 1.0])), draw(st.sampled_from([0.0, 0.5, 1.0]))
    jac = [(r, k) for r in range(draw(st.integers(1, 3))) for k in range(n_in) if rng.random() < pj]
    hess = [(k, m) for k in range(n_in) for m in range(k + 1) if rng.random() < ph]
    return _family(n_in, inputs, jac, hess, n, int(rng.integers(2**31)))


@settings(max_examples=300, deadline=None)
@given(families())
def test_maps_match_dense_products_on_random_families(case):
    assert_maps_match(*case)


def _sel(c):
    return (c,), (1.0,), 0.0


FULL_JAC = [(0, 0), (0, 1), (1, 1)]
EDGES = {  # name: (n_in, inputs at 2 points, jac, hess, n, what the case must be)
    "P = 0": (2, [], FULL_JAC, [(0, 0), (1, 0), (1, 1)], 4,
              lambda inp: inp.P == 0),
    "no linear inputs": (2, [[_sel(0), _sel(1)], [_sel(2), _sel(3)]], FULL_JAC, [(0, 0), (1, 0), (1, 1)], 4,
                         lambda inp: inp.lin.size == 0),
    "no Hessian entries": (2, [[_sel(0), ((1, 2), (0.5, -2.0), 1.0)], [_sel(3), ((2,), (3.0,), 0.0)]], FULL_JAC, [], 4,
                           lambda inp: inp.lin.size and not len(inp.f.hess_rows)),
    "no Hessian among linear inputs": (2, [[_sel(0), ((1, 2), (0.5, -2.0), 1.0)], [_sel(3), ((2,), (3.0,), 0.0)]],
                                       FULL_JAC, [(0, 0)], 4, lambda inp: inp.lin.size and not inp._hmask.any()),
    "no mixed inputs": (2, [[_sel(0), ((1, 2), (0.5, -2.0), 1.0)], [_sel(3), ((2,), (3.0,), 0.0)]],
                        FULL_JAC, [(0, 0), (1, 1)], 4, lambda inp: inp.lin.size and not inp._sm.size),
    "mixed inputs": (2, [[_sel(0), ((1, 2), (0.5, -2.0), 1.0)], [_sel(3), ((2,), (3.0,), 0.0)]],
                     FULL_JAC, [(1, 0)], 4, lambda inp: inp._sm.size and inp._smask.any()),
    "a linear input without primals": (2, [[_sel(0), ((), (), 2.0)], [_sel(1), ((), (), -1.0)]],
                                       FULL_JAC, [(0, 0), (1, 0), (1, 1)], 4, lambda inp: inp.A.size == 0),
    "a selected primal that a linear input uses": (2, [[_sel(1), ((1, 2), (0.5, -2.0), 1.0)], [_sel(3), ((2,), (3.0,), 0.0)]],
                                                   FULL_JAC, [(0, 0), (1, 0), (1, 1)], 4, lambda inp: inp.sel.size == 0),
}


@pytest.mark.parametrize("name", EDGES)
def test_maps_match_dense_products_on_edge_cases(name):
    *args, what = EDGES[name]
    inp, jv, hv = _family(*args)
    assert what(inp)
    assert_maps_match(inp, jv, hv)


# ---- the families of real problems ----------------------------------------------------------------
@cache
def _nlp(name):
    path, over = PROBLEMS[name]
    return OcframeNLP(build(load_problem(path, over)).transcription.model, hessian=True)


def _families(nlp):
    return [(fd, inp) for fd, inp, _ in nlp._families] + [(fd, inp) for _, fd, inp in nlp._obj_terms]


def test_real_problems_exercise_linear_mixed_and_selection_families():
    kinds = {(bool(inp.lin.size), bool(inp._sm.size)) for name in PROBLEMS for _, inp in _families(_nlp(name))}
    assert {(False, False), (True, False), (True, True)} <= kinds


@settings(max_examples=30, deadline=None)
@given(st.sampled_from(sorted(PROBLEMS)), st.integers(0, 2**32 - 1), st.sampled_from([0.01, 0.1, 1.0]))
@example("handstand-constrained-dense", 0, 0.1)
def test_maps_match_dense_products_on_real_problems(name, seed, scale):
    """At the initial primals plus relative noise of ``scale``, kept within bounds, with random
    multipliers: every family's Jacobian and Hessian values."""
    nlp = _nlp(name)
    rng = np.random.default_rng(seed)
    x0 = nlp.init_primals()
    x = np.clip(x0 + scale * (1.0 + np.abs(x0)) * rng.standard_normal(len(x0)), nlp.primals_lb(), nlp.primals_ub())
    nlp.set_primals(x)
    for fd, inp in _families(nlp):
        z = nlp._z(inp)
        lam = rng.standard_normal((inp.P, fd.family.n_out))
        assert_maps_match(inp, fd.family.jacobian(z, fd.params), fd.family.hessian(z, lam, fd.params))
