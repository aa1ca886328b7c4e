"""ocframe.codegen: values, exact derivatives against finite differences, broadcasting, cache."""
import os
from dataclasses import fields

import numpy as np
import pytest
import sympy as sp
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

import ocframe.codegen.cache as _cache
import ocframe.codegen.cbuild as _cbuild
import ocframe.codegen.family as _codegen
from ocframe import OcframeError
from ocframe.codegen import compile_family, family_key

x, y, w = sp.symbols("x y w")
a = sp.Symbol("a")


def fd_jacobian(fam, z, p=None, h=1e-6):
    cols = []
    for k in range(fam.n_in):
        e = np.zeros(fam.n_in)
        e[k] = h
        cols.append((fam.value(z + e, p) - fam.value(z - e, p)) / (2 * h))
    return np.stack(cols, axis=-1)


def fd_hessian(fam, z, lam, p=None, h=1e-5):
    def grad(zz):
        return lam @ fam.jacobian_dense(zz, p)

    cols = []
    for k in range(fam.n_in):
        e = np.zeros(fam.n_in)
        e[k] = h
        cols.append((grad(z + e) - grad(z - e)) / (2 * h))
    return np.stack(cols, axis=-1)


def assert_derivatives(fam, z, p=None, rtol=1e-6, seed=0):
    rng = np.random.default_rng(seed)
    J = fam.jacobian_dense(z, p)
    Jfd = fd_jacobian(fam, z, p)
    assert np.abs(J - Jfd).max() <= rtol * (1 + np.abs(Jfd).max())
    # Structural zeros really are zeros.
    mask = np.ones_like(J, bool)
    mask[fam.jac_rows, fam.jac_cols] = False
    assert np.all(Jfd[mask] == pytest.approx(0, abs=1e-7))
    if fam.has_hessian:
        lam = rng.normal(size=fam.n_out)
        H = fam.hessian_dense(z, lam, p)
        Hfd = fd_hessian(fam, z, lam, p)
        assert np.allclose(H, H.T)
        assert np.abs(H - Hfd).max() <= rtol * (1 + np.abs(Hfd).max())


EXPRS = {
    "constants": ([sp.Integer(2), sp.Float(3.5), 2 * x], [x, y]),
    "products": ([x * y, x**2 * y**3, x * y * w], [x, y, w]),
    "functions": ([sp.sin(x) * sp.cos(y), sp.exp(x * y), sp.log(1 + x**2), sp.sqrt(2 + y), sp.tan(x / 3)], [x, y]),
    "more": ([sp.atan(x) + sp.asin(y / 3) - sp.acos(x / 4), sp.tanh(x * y) + sp.cosh(x) * sp.sinh(y),
              1 / (1 + x**2 + y**2), x**y], [x, y]),
    "linear": ([x + 2 * y - 1, 3 * x], [x, y]),
}


@pytest.mark.parametrize("case", sorted(EXPRS))
def test_hand_written_values_and_derivatives(case):
    exprs, ins = EXPRS[case]
    fam = compile_family(f"test-{case}", exprs, ins)
    rng = np.random.default_rng(1)
    z = rng.uniform(0.3, 1.2, size=len(ins))
    f = sp.lambdify(ins, exprs, "numpy")
    assert fam.value(z) == pytest.approx(np.array(f(*z), float), rel=1e-13)
    assert_derivatives(fam, z)


def test_parameters_and_exact_sparsity():
    fam = compile_family("test-params", [a * x**2, y, sp.Integer(7)], [x, y], [a])
    assert (fam.n_in, fam.n_out, fam.n_par) == (2, 3, 1)
    assert list(zip(fam.jac_rows, fam.jac_cols)) == [(0, 0), (1, 1)]
    assert list(zip(fam.hess_rows, fam.hess_cols)) == [(0, 0)]
    assert fam.value([2.0, 5.0], [3.0]) == pytest.approx([12.0, 5.0, 7.0])
    assert fam.jacobian([2.0, 5.0], [3.0]) == pytest.approx([12.0, 1.0])
    assert fam.hessian([2.0, 5.0], [0.5, 1.0, 1.0], [3.0]) == pytest.approx([3.0])
    assert_derivatives(fam, np.array([0.7, -0.2]), np.array([1.3]))


def test_row_major_sorted_and_lower_triangle():
    exprs = [x * y * w, sp.sin(w) * x, y**3]
    fam = compile_family("test-order", exprs, [x, y, w])
    jac = list(zip(fam.jac_rows, fam.jac_cols))
    assert jac == sorted(jac)
    hess = list(zip(fam.hess_rows, fam.hess_cols))
    assert hess == sorted(hess) and all(r >= c for r, c in hess)
    assert set(hess) == {(1, 0), (2, 0), (2, 1), (1, 1), (2, 2)}


def test_broadcasting_over_leading_shapes():
    fam = compile_family("test-bcast", [a * x * y, sp.Float(2.0), 3 * y], [x, y], [a])
    z = np.random.default_rng(2).normal(size=(3, 4, 2))
    p = np.array([1.5])
    v = fam.value(z, p)
    assert v.shape == (3, 4, 3)
    assert np.all(v[..., 1] == 2.0)
    assert fam.jacobian(z, p).shape == (3, 4, len(fam.jac_rows))
    assert fam.hessian(z, np.ones(3), p).shape == (3, 4, len(fam.hess_rows))
    assert fam.hessian_dense(z, np.ones((4, 3)), p).shape == (3, 4, 2, 2)
    # p with its own leading shape broadcasts against z
    pv = np.array([[1.0], [2.0], [3.0]])[:, None, :]
    assert fam.value(z, pv)[..., 0] == pytest.approx(pv[..., 0] * z[..., 0] * z[..., 1])
    # no leading shape at all
    assert fam.value(z[0, 0], p).shape == (3,)
    assert fam.jacobian_dense(z[0, 0], p).shape == (3, 2)


def test_hessian_false():
    fam = compile_family("test-nohess", [x * y], [x, y], hessian=False)
    assert len(fam.hess_rows) == 0
    with pytest.raises(OcframeError, match="hessian=False"):
        fam.hessian([1.0, 2.0], [1.0])


def test_bad_arguments_are_clear():
    fam = compile_family("test-args", [x * y], [x, y])
    with pytest.raises(OcframeError, match="n_in=2"):
        fam.value([1.0, 2.0, 3.0])
    with pytest.raises(OcframeError, match=r"symbols \['y'\] that are neither inputs nor parameters"):
        compile_family("test-stray", [x * y], [x])
    with pytest.raises(OcframeError, match="cannot compile Max"):
        compile_family("test-max", [sp.Max(x, y)], [x, y])


def test_key_changes_with_expression_and_flags():
    k = family_key([x * y], [x, y])
    assert k == family_key([x * y], [x, y])
    assert k != family_key([x * y + 1], [x, y])
    assert k != family_key([x * y], [y, x])
    assert k != family_key([x * y], [x, y], hessian=False)
    assert k != family_key([x * y], [x], [y])


def test_memo_disk_cache_and_corrupt_file_rebuilt(tmp_path, monkeypatch):
    monkeypatch.setenv("OCFRAME_CACHE_DIR", str(tmp_path))
    exprs = [sp.sin(x) * y**2]
    fam = compile_family("test-cache", exprs, [x, y])
    assert compile_family("test-cache", exprs, [x, y]) is fam  # in-process memo
    path = tmp_path / f"{fam.key}.py"
    assert path.is_file()
    _codegen._MEMO.clear()
    warm = compile_family("test-cache", exprs, [x, y])
    assert warm is not fam and warm.source == ""  # loaded from disk, not regenerated
    _codegen._MEMO.clear()
    path.write_text("this is )( not python\n")
    rebuilt = compile_family("test-cache", exprs, [x, y])
    assert rebuilt.value([0.5, 2.0]) == pytest.approx([4 * np.sin(0.5)])
    assert "def jacobian" in path.read_text()
    _codegen._MEMO.clear()
    path.write_text("CODE_VERSION = 'stale'\n")  # loads, but from another version: rebuilt too
    assert compile_family("test-cache", exprs, [x, y]).jacobian([0.5, 2.0]) == pytest.approx(
        [4 * np.cos(0.5), 4 * np.sin(0.5)])


def test_cached_family_alias_skips_build(tmp_path, monkeypatch):
    monkeypatch.setenv("OCFRAME_CACHE_DIR", str(tmp_path))
    calls = []

    def build():
        calls.append(1)
        return [x * x], [x], (), True

    f1 = _codegen.cached_family("alias", "some-alias", build)
    _codegen._MEMO.clear()
    f2 = _codegen.cached_family("alias", "some-alias", build)
    assert len(calls) == 1 and f2.value([3.0]) == pytest.approx([9.0])
    assert f1.key == f2.key != _codegen.cached_family("alias", "other-alias", build).key


def _expressions():
    from hypothesis import strategies as st

    leaves = st.sampled_from([x, y, w, sp.Integer(2), sp.Rational(1, 3), sp.Float(0.5), sp.Float(0.25)])

    def grow(children):
        return st.one_of(
            st.tuples(children, children).map(lambda t: t[0] + t[1]),
            st.tuples(children, children).map(lambda t: t[0] * t[1]),
            children.map(sp.sin), children.map(sp.cos),
            st.tuples(children, st.integers(2, 3)).map(lambda t: t[0] ** t[1]))

    return st.recursive(leaves, grow, max_leaves=12)


def test_tree_digest_equal_exactly_when_srepr_is():
    """The cache key's structural digest separates what srepr separates, and nothing else."""
    from hypothesis import given, settings

    @settings(max_examples=200, deadline=None)
    @given(_expressions(), _expressions())
    def check(e1, e2):
        same = sp.srepr(e1) == sp.srepr(e2)
        assert (_cache._tree_digest([e1]) == _cache._tree_digest([e2])) == same
        assert _cache._tree_digest([e1, e2]) != _cache._tree_digest([e2, e1]) or same

    check()


EVERY_FUNCTION = [sp.sin(x) * y**3, sp.Abs(x) * sp.sign(y - a), sp.sqrt(x * x + 1), 1 / (x + 3), x**-2,
                  sp.atan(x) * sp.asin(y / 2) * sp.acos(y / 3), (x * x + 1)**sp.Rational(3, 2),
                  sp.exp(x) * sp.log(y + 1), sp.tanh(x) * sp.cosh(y) * sp.sinh(x) * sp.tan(y), a * x * y]


@settings(max_examples=40, deadline=None)
@given(z=arrays(float, (7, 2), elements=st.floats(0.05, 0.95)), par=st.floats(-2, 2),
       lam=arrays(float, (7, len(EVERY_FUNCTION)), elements=st.floats(-3, 3)))
def test_compiled_c_equals_numpy(z, par, lam):
    """The C twin of a generated module (every operation the generator emits) gives the NumPy
    functions' values, Jacobian and Hessian at any points, to rounding."""
    fam = compile_family("test-native", EVERY_FUNCTION, [x, y], [a])
    if fam.compiled() is None:
        pytest.skip("no C compiler here: the NumPy functions are all there is")
    p = np.array([par])
    got = fam.value(z, p), fam.jacobian(z, p), fam.hessian(z, lam, p)
    numpy_only = _codegen.Family(**{f.name: getattr(fam, f.name) for f in fields(fam) if f.name != "_native"})
    want = numpy_only.value(z, p), numpy_only.jacobian(z, p), numpy_only.hessian(z, lam, p)
    for g, w_ in zip(got, want):
        assert np.allclose(g, w_, rtol=1e-12, atol=1e-12)


def test_a_failed_c_build_falls_back_to_numpy_with_a_warning(tmp_path, monkeypatch):
    monkeypatch.setenv("OCFRAME_CACHE_DIR", str(tmp_path))
    monkeypatch.setenv("CC", "false")  # a "compiler" that fails
    monkeypatch.setattr(_codegen, "_MEMO", {})
    fam = compile_family("test-nocc", [x * y + 1], [x, y])  # the build runs in the background
    with pytest.warns(RuntimeWarning, match="runs on NumPy"):
        assert fam.value(np.array([2.0, 3.0]))[0] == 7.0  # waits for it: failed, so NumPy
    assert fam.compiled() is None
    assert not list(tmp_path.glob("*.so*"))  # no library, no temporary file left


def test_background_c_builds_finish_and_load(tmp_path, monkeypatch):
    """Families compiled on a cold cache start their C builds in the background, at most one per
    core at a time; each family waits for its own at its first evaluation, which then runs in C
    and gives the NumPy values; a later process finds the libraries and loads them at once."""
    monkeypatch.setenv("OCFRAME_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(_codegen, "_MEMO", {})
    if _cbuild._compiler() is None:
        pytest.skip("no C compiler here")
    fams = [compile_family(f"test-bg{k}", [x * y + k, sp.sin(x) * k], [x, y]) for k in range(5)]
    assert len(_cbuild.Build.running) <= (os.cpu_count() or 1)
    z = np.array([[0.3, 0.7], [1.1, -0.4]])
    for k, fam in enumerate(fams):
        got = fam.value(z)
        assert fam.compiled() is not None
        assert np.allclose(got, np.stack([z[:, 0] * z[:, 1] + k, np.sin(z[:, 0]) * k], axis=-1), rtol=1e-14)
    assert len(list(tmp_path.glob("*.so"))) == 5 and not list(tmp_path.glob("*.tmp"))
    monkeypatch.setattr(_codegen, "_MEMO", {})
    again = compile_family("test-bg3", [x * y + 3, sp.sin(x) * 3], [x, y])
    assert not isinstance(again._native, _cbuild.Build) and again.compiled() is not None
