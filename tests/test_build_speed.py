"""The shortcuts that make building and reading a round cheap (issue 33) give what the long ways
gave: the interpolants as Pyomo's operators build them, the NLP's reading of linear expressions as
generate_standard_repn's, start values as pyo.value's, the cost terms as Pyomo's value of them, a
remembered family or converter instead of a new one, and no scipy.stats on import."""
from __future__ import annotations

import copy
import subprocess
import sys
from pathlib import Path

import numpy as np
import pyomo.environ as pyo
import pytest
from ocframe_std.elements import linear
from pyomo.repn.standard_repn import generate_standard_repn

import ocframe.codegen.family as family_module
import ocframe.transcription.pointwise as pointwise
from ocframe import build, load_problem, solve
from ocframe.solver.nlp import OcframeNLP
from ocframe.transcription.assembly import value_of

ROOT = Path(__file__).resolve().parents[1]
DATA = Path(__file__).resolve().parent / "data"


def _model():
    m = pyo.ConcreteModel()
    m.x = pyo.Var(range(6), initialize=lambda _, i: 0.5 + i)
    return m


@pytest.mark.parametrize("coefs", [[0.25, -1.5, 3.0], [1.0, 0.0, 2.0], [0.0, 2.0, 0.0], [1.0, 1.0, -1.0],
                                   [0.0, 0.0, 0.0], [1.0]])
def test_linear_is_what_the_operators_build(coefs):
    m = _model()
    xs = [m.x[i] for i in range(len(coefs))]
    direct = linear(coefs, xs)
    operators = sum(float(c) * x for c, x in zip(coefs, xs) if c != 0.0)
    assert type(direct) is type(operators)
    assert str(direct) == str(operators)


def test_resolve_linear_agrees_with_standard_repn():
    m = _model()
    m.x[4].fix(2.0)
    exprs = [linear([0.5, -2.0, 1.0], [m.x[0], m.x[1], m.x[2]]),
             linear([0.5, 3.0, -1.25], [m.x[0], m.x[3], m.x[0]]),  # one variable twice
             linear([2.0, 1.0, 0.75], [m.x[4], m.x[1], m.x[2]]),  # a fixed one: a constant
             linear([0.0, 7.0], [m.x[0], m.x[5]])]  # one term: a monomial
    m.e = pyo.Expression(range(len(exprs)), rule=lambda _, i: exprs[i])
    m.c = pyo.Constraint(expr=sum(m.x[i] for i in range(6)) >= 0)
    m.objective = pyo.Objective(expr=m.x[0] ** 2)
    nlp = OcframeNLP(m)
    for i in range(len(exprs)):
        cols, coefs, const = nlp._resolve_linear(m.e[i].expr)
        repn = generate_standard_repn(m.e[i].expr, compute_values=True)
        want = {nlp._col[id(v)]: float(c) for v, c in zip(repn.linear_vars, repn.linear_coefs)}
        assert dict(zip(cols, coefs)) == want
        assert const == float(pyo.value(repn.constant))
    assert nlp._resolve_linear(m.x[0] ** 2) is None  # anything else: generate_standard_repn


@pytest.mark.parametrize("path, over", [(ROOT / "examples" / "handstand" / "free.toml", {"N": 3}),
                                        (ROOT / "examples" / "somersault" / "somersault.toml", {"N": 3}),
                                        (ROOT / "examples" / "giant-circle" / "giant.toml", {"N": 3})])
def test_value_of_is_pyomo_value(path, over):
    m = build(load_problem(path, over)).transcription.model
    rng = np.random.default_rng(3)
    for v in m.component_data_objects(pyo.Var):
        v.set_value(float(rng.standard_normal()), skip_validation=True)
    exprs = list(m.component_data_objects(pyo.Expression))
    assert exprs
    for e in exprs:
        assert value_of(e) == pyo.value(e)  # bit for bit: the same sum in the same order


def test_cost_terms_read_from_the_families():
    sol = solve(ROOT / "examples" / "somersault" / "somersault.toml", overrides={"N": 4, "mode": "knots"})
    m = sol.built.transcription.model
    for _, comp in m.objective._ocframe_terms:
        assert sol.costs[comp.local_name] == pytest.approx(pyo.value(comp), rel=1e-12, abs=1e-14)


def test_nlp_inputs_follow_the_primals():
    """_z's values are the primals' of the moment: a new vector, new inputs."""
    m = build(load_problem(ROOT / "examples" / "handstand" / "free.toml", {"N": 3})).transcription.model
    nlp = OcframeNLP(m)
    x0 = nlp.init_primals()
    rng = np.random.default_rng(4)
    for x in (x0, x0 + 0.01 * rng.standard_normal(len(x0)), x0):
        nlp.set_primals(x)
        fresh = OcframeNLP(m)
        fresh.set_primals(x)
        assert np.array_equal(nlp.evaluate_constraints(), fresh.evaluate_constraints())
        assert np.array_equal(nlp.evaluate_jacobian().data, fresh.evaluate_jacobian().data)


def test_a_family_compiled_again_is_remembered(monkeypatch):
    import sympy as sp

    x, y = sp.symbols("x y")
    first = family_module.compile_family("memo", [sp.sin(x) * y], [x, y])

    def no_digest(*_):
        raise AssertionError("the rows were digested again")

    monkeypatch.setattr(family_module, "family_key", no_digest)
    assert family_module.compile_family("memo", [sp.sin(x) * y], [x, y]) is first
    with pytest.raises(AssertionError):  # other rows: digested
        family_module.compile_family("memo", [sp.cos(x) * y], [x, y])


def test_the_pyomo_converter_comes_from_the_cache(monkeypatch, tmp_path):
    import sympy as sp

    monkeypatch.setenv("OCFRAME_CACHE_DIR", str(tmp_path))
    x, y, t = sp.symbols("x y t")
    rows = [sp.sin(x) * y + t, x**2 - y]
    fam = family_module.compile_family("rows", rows, [x, y], [t])
    made = pointwise._converter(rows, [x, y], [t], fam.key)
    assert list(tmp_path.glob(f"{fam.key}-rows-*.py"))

    def no_cse(*_, **__):
        raise AssertionError("cse ran again")

    monkeypatch.setattr(pointwise.sp, "cse", no_cse)
    again = pointwise._converter(rows, [x, y], [t], fam.key)
    m = _model()
    assert [str(e) for e in again(m.x[0], m.x[1], 0.5)] == [str(e) for e in made(m.x[0], m.x[1], 0.5)]
    with pytest.raises(AssertionError):  # without a key: derived again
        pointwise._converter(rows, [x, y], [t])


def test_importing_ocframe_skips_scipy_stats():
    code = "import sys, ocframe, ocframe.solver.nlp; print('scipy.stats' in sys.modules, 'scipy.sparse' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=ROOT)
    assert out.stdout.split() == ["False", "True"]


def test_an_impact_is_derived_once(monkeypatch):
    """The second build of a problem with an impact reuses its SymPy (link._impact_rows)."""
    import ocframe.transcription.link as link
    from ocframe.transcription.link import build_phases

    pp = load_problem(DATA / "rod_impact.toml")
    first = build_phases(copy.deepcopy(pp))
    monkeypatch.setattr(link, "_impulse_symbols", lambda *_: (_ for _ in ()).throw(AssertionError("derived")))
    again = build_phases(copy.deepcopy(pp))

    def momentum(b):
        return [str(cd.body) for cd in b.model.component_data_objects(pyo.Constraint) if "momentum" in cd.name]

    assert momentum(first) and momentum(again) == momentum(first)


def test_the_command_leaves_its_objects_to_the_exit():
    """ocframe's command registers gc.freeze to run at exit once, however often main() runs in a
    process: the interpreter then does not free the rounds' models object by object."""
    code = ("import atexit; from ocframe.cli import main; n = atexit._ncallbacks(); main(['plugins']); "
            "main(['plugins']); print(atexit._ncallbacks() - n)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=ROOT)
    assert out.stdout.strip().splitlines()[-1] == "1"
