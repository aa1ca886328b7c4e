"""A compiled family: :func:`compile_family` and :func:`cached_family` (memoized in-process, cached
on disk), and the :class:`Family` they return, which checks and broadcasts its arguments and calls
the generated NumPy functions or their compiled C twin."""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from ocframe.codegen.cache import alias_key, cache_dir, exec_source, family_key, load_module
from ocframe.codegen.cbuild import Build, native
from ocframe.codegen.files import write_atomic
from ocframe.codegen.source import generate_source
from ocframe.core.errors import OcframeError


@dataclass(frozen=True, eq=False)
class Family:
    """A compiled pointwise vector function f(z; p): R^n_in x R^n_par -> R^n_out, with exact derivatives.

    ``jac_rows/jac_cols`` are the structural nonzeros of df/dz, sorted row-major; ``hess_rows/
    hess_cols`` those of the lower triangle (rows >= cols) of sum_k lam_k d2f_k/dz2, sorted row-major.
    """

    name: str
    n_in: int
    n_out: int
    n_par: int
    jac_rows: np.ndarray
    jac_cols: np.ndarray
    hess_rows: np.ndarray
    hess_cols: np.ndarray
    key: str = ""
    has_hessian: bool = True
    source: str = field(default="", repr=False)
    _module: object = field(default=None, repr=False)
    _native: object = field(default=None, repr=False)  # the same functions compiled to C (ctypes), or None

    # -- argument handling
    def _args(self, z, p, lam=None):
        z = np.asarray(z, dtype=float)
        if z.ndim == 0 or z.shape[-1] != self.n_in:
            raise OcframeError(
                f"family '{self.name}': z must have last dimension n_in={self.n_in}, given shape {z.shape}")
        shapes = [z.shape[:-1]]
        if self.n_par:
            if p is None:
                raise OcframeError(f"family '{self.name}': needs parameters p of length {self.n_par}, given none")
            p = np.asarray(p, dtype=float)
            if p.ndim == 0 or p.shape[-1] != self.n_par:
                raise OcframeError(
                    f"family '{self.name}': p must have last dimension n_par={self.n_par}, given shape {p.shape}")
            shapes.append(p.shape[:-1])
        else:
            p = np.zeros((0,))
        if lam is not None:
            lam = np.asarray(lam, dtype=float)
            if lam.ndim == 0 or lam.shape[-1] != self.n_out:
                raise OcframeError(
                    f"family '{self.name}': lam must have last dimension n_out={self.n_out}, given shape {lam.shape}")
            shapes.append(lam.shape[:-1])
        if all(s == shapes[0] for s in shapes):  # the NLP's calls: no broadcasting to work out
            return z, p, lam, shapes[0]
        try:
            shape = np.broadcast_shapes(*shapes)
        except ValueError:
            raise OcframeError(
                f"family '{self.name}': leading shapes of the arguments do not broadcast, given {shapes}") from None
        return z, p, lam, shape

    def compiled(self):
        """The family's functions compiled to C (ctypes handles), once their build is done; None:
        it runs on NumPy (no compiler, OCFRAME_NATIVE=0, or a failed build)."""
        if isinstance(self._native, Build):
            object.__setattr__(self, "_native", self._native.result())
        return self._native

    # The generated code works on component-major arrays (z[k] contiguous): strided z[..., k]
    # columns made every NumPy operation slower.
    def _call(self, fn, n, z, p, lam=None):
        z, p, lam, shape = self._args(z, p, lam)
        native = self.compiled()
        if native is not None:
            return self._call_native(getattr(native, fn), n, z, p, lam, shape)
        out = np.empty((n,) + shape)
        zt = np.ascontiguousarray(np.moveaxis(z, -1, 0))
        pt = np.moveaxis(p, -1, 0)
        if lam is None:
            getattr(self._module, fn)(zt, pt, out)
        else:
            getattr(self._module, fn)(zt, np.ascontiguousarray(np.moveaxis(lam, -1, 0)), pt, out)
        return np.ascontiguousarray(np.moveaxis(out, 0, -1))

    @staticmethod
    def _call_native(fn, n, z, p, lam, shape):
        """The C twin works point-major, each argument with its own row stride: 0 for a vector
        shared by every point (the parameters of a whole family), so nothing is copied."""
        def rows(a):
            if a.ndim == 1:
                return np.ascontiguousarray(a), 0
            if a.shape[:-1] != shape:  # broadcast_to's own cost was a fifth of an evaluation's
                a = np.broadcast_to(a, shape + a.shape[-1:])
            a = np.ascontiguousarray(a)
            return a, a.shape[-1]

        out = np.empty(shape + (n,))
        args = [*rows(z)] + ([] if lam is None else [*rows(lam)]) + [*rows(p)]
        fn(int(np.prod(shape, dtype=np.int64)), *(a.ctypes.data if isinstance(a, np.ndarray) else a for a in args),
           out.ctypes.data, n)
        return out

    def value(self, z, p=None) -> np.ndarray:
        return self._call("value", self.n_out, z, p)

    def jacobian(self, z, p=None) -> np.ndarray:
        return self._call("jacobian", len(self.jac_rows), z, p)

    def hessian(self, z, lam, p=None) -> np.ndarray:
        if not self.has_hessian:
            raise OcframeError(f"family '{self.name}' was compiled with hessian=False; recompile with hessian=True")
        return self._call("hessian", len(self.hess_rows), z, p, lam)

    def jacobian_dense(self, z, p=None) -> np.ndarray:
        vals = self.jacobian(z, p)
        out = np.zeros(vals.shape[:-1] + (self.n_out, self.n_in))
        out[..., self.jac_rows, self.jac_cols] = vals
        return out

    def hessian_dense(self, z, lam, p=None) -> np.ndarray:
        vals = self.hessian(z, lam, p)
        out = np.zeros(vals.shape[:-1] + (self.n_in, self.n_in))
        out[..., self.hess_rows, self.hess_cols] = vals
        off = self.hess_rows != self.hess_cols
        out[..., self.hess_cols[off], self.hess_rows[off]] = vals[..., off]
        return out


_MEMO: dict[str, Family] = {}
#: (rows, inputs, params, hessian) -> the family's key: the structural digest of the rows and
#: their checks cost about 10 ms a family, in every build of every round (docs/benchmarks.md).
_KEYS: dict = {}


def compile_family(name: str, exprs, inputs, params=(), *, hessian: bool = True) -> Family:
    """Compile ``exprs`` (a sequence or SymPy Matrix) in ``inputs`` (and constant ``params``).

    The result is memoized in-process and cached on disk (see the :mod:`ocframe.codegen` docstring).
    """

    try:  # the same rows again (every refinement round builds them): no digest of them again
        memo = (tuple(exprs), tuple(inputs), tuple(params), bool(hessian))
        fam = _MEMO.get(_KEYS.get(memo))
    except TypeError:  # rows that do not hash: _normalize says what they are
        memo, fam = None, None
    if fam is not None:
        return fam
    exprs, inputs, params = _normalize(name, exprs, inputs, params)
    key = family_key(exprs, inputs, params, hessian)
    path = cache_dir() / f"{key}.py"
    fam = _load_or_build(key, path, lambda: generate_source(name, exprs, inputs, params, hessian, key))
    if memo is not None:
        _KEYS[memo] = key
    return fam


def cached_family(name: str, alias: str, build: Callable[[], tuple]) -> Family:
    """Load a family by a caller-chosen ``alias`` key, deriving it with ``build()`` only on a miss.

    ``build()`` returns ``(exprs, inputs, params, hessian)``.  The alias must change whenever the
    expressions would (the model hashes its content and the source of its derivation code).
    """
    key = alias_key(alias)
    path = cache_dir() / f"{key}.py"

    def build_source():
        exprs, inputs, params, hessian = build()
        exprs, inputs, params = _normalize(name, exprs, inputs, params)
        return generate_source(name, exprs, inputs, params, hessian, key)

    return _load_or_build(key, path, build_source)


def _normalize(name, exprs, inputs, params):
    import sympy

    try:
        if isinstance(exprs, sympy.MatrixBase):
            exprs = list(exprs)
        exprs = [sympy.sympify(e) for e in exprs]
    except (sympy.SympifyError, TypeError) as e:
        raise OcframeError(f"family '{name}': expressions must be SymPy expressions, given {exprs!r} ({e})") from None
    inputs, params = tuple(inputs), tuple(params)
    for kind, syms in (("input", inputs), ("parameter", params)):
        for s in syms:
            if not isinstance(s, sympy.Symbol):
                raise OcframeError(f"family '{name}': every {kind} must be a SymPy Symbol, given {s!r}")
    if len(set(inputs + params)) != len(inputs + params):
        raise OcframeError(f"family '{name}': inputs and parameters must be distinct symbols, given {inputs + params}")
    known = set(inputs) | set(params)
    stray = set().union(*(e.free_symbols for e in exprs)) - known if exprs else set()
    if stray:
        raise OcframeError(
            f"family '{name}': expressions use symbols {sorted(map(str, stray))} that are neither inputs nor "
            f"parameters; pass them in inputs= or params=")
    return exprs, inputs, params


def _family_from_module(mod, source: str) -> Family:
    a = lambda v: np.asarray(v, dtype=np.intp)  # noqa: E731
    return Family(name=mod.NAME, n_in=mod.N_IN, n_out=mod.N_OUT, n_par=mod.N_PAR,
                  jac_rows=a(mod.JAC_ROWS), jac_cols=a(mod.JAC_COLS),
                  hess_rows=a(mod.HESS_ROWS), hess_cols=a(mod.HESS_COLS),
                  key=mod.KEY, has_hessian=mod.HESSIAN, source=source, _module=mod)


def _load_or_build(key: str, path: Path, build_source: Callable[[], str]) -> Family:
    fam = _MEMO.get(key)
    if fam is not None:
        return fam
    mod = load_module(path, key)
    if mod is not None:
        source = ""  # only read when someone asks, keeps warm loads cheap
    else:
        source = build_source()
        try:
            write_atomic(path, source)
            mod = load_module(path, key)
        except OSError:
            mod = None
        if mod is None:  # unwritable cache dir: still work, from memory
            mod = exec_source(source, key)
    fam = _family_from_module(mod, source)
    if mod.__dict__.get("__file__"):  # a cached file: its C twin sits beside it
        object.__setattr__(fam, "_native", native(path, mod))
    _MEMO[key] = fam
    return fam
