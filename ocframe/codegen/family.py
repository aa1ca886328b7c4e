"""Compile SymPy vector expressions into vectorized NumPy functions with exact derivatives.

A :class:`Family` is a pointwise function ``f(z; p): R^n_in x R^n_par -> R^n_out`` evaluated over
any leading shape of points, with its sparse Jacobian ``df/dz`` and the sparse lower triangle of the
Hessian of ``lam^T f`` (the form an NLP Lagrangian needs).

How the derivatives are built (and why not by ``sympy.diff`` on whole expressions):

1. ``sympy.cse`` turns the outputs into a list of small assignments ``c_i = e_i(z, p, c_<i)``,
   which is lowered to a tape of elementary operations (add, mul, pow, sin, cos, ...).
2. The Jacobian is forward-mode differentiation *of that tape*: each operation gets one small
   derivative operation per input it depends on.  Differentiating the shared form keeps the size
   of the code proportional to the cse'd graph instead of to the expanded expressions, which is
   what makes a 9-link inverse dynamics derive in well under a second.
3. The Hessian of ``lam^T f`` is forward-over-reverse: a reverse sweep (adjoints, ``lam`` as extra
   symbols) gives the gradient ``J^T lam`` as more small assignments, and forward mode over that
   gives its Jacobian, of which the lower triangle is kept.

Structural nonzeros are the entries whose derivative, as built this way, is not the number 0.

Generated modules are cached on disk, in ``$OCFRAME_CACHE_DIR``, else ``$XDG_CACHE_HOME/ocframe``,
else ``~/.cache/ocframe``, under a key hashing the expressions (``srepr``), inputs, parameters, the
Hessian flag and :data:`CODE_VERSION`.  They are plain ``.py`` files imported with ``importlib``, so
Python's bytecode cache makes warm loads cheap.  :func:`cached_family` adds a caller-chosen alias key
so that a caller (the model) can skip even the SymPy derivation on a warm start.
"""
from __future__ import annotations

import atexit
import hashlib
import importlib.util
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from ocframe.core.errors import OcframeError

# Bump whenever the generated code or its layout changes: old cache files then never match.
CODE_VERSION = "3"

_MEMO: dict[str, "Family"] = {}


# --------------------------------------------------------------------------------------- Family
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
        try:
            shape = np.broadcast_shapes(*shapes)
        except ValueError:
            raise OcframeError(
                f"family '{self.name}': leading shapes of the arguments do not broadcast, given {shapes}") from None
        return z, p, lam, shape

    def compiled(self):
        """The family's functions compiled to C (ctypes handles), once their build is done; None:
        it runs on NumPy (no compiler, OCFRAME_NATIVE=0, or a failed build)."""
        if isinstance(self._native, _Build):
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
            a = np.ascontiguousarray(np.broadcast_to(a, shape + a.shape[-1:]))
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


# ------------------------------------------------------------------------------------ cache dir
def cache_dir() -> Path:
    d = os.environ.get("OCFRAME_CACHE_DIR")
    if d:
        return Path(d)
    xdg = os.environ.get("XDG_CACHE_HOME")
    return (Path(xdg) if xdg else Path.home() / ".cache") / "ocframe"


def _digest(*parts: str) -> str:
    h = hashlib.sha256()
    for s in parts:
        h.update(s.encode())
        h.update(b"\0")
    return h.hexdigest()[:32]


def family_key(exprs, inputs, params=(), hessian=True) -> str:
    """The disk-cache key of a family: changes whenever anything that shapes the code changes."""
    import sympy

    return _digest(CODE_VERSION, _source_digest(), _tree_digest(exprs), sympy.srepr(list(inputs)),
                   sympy.srepr(list(params)), str(bool(hessian)))


def _tree_digest(exprs) -> str:
    """A structural digest of SymPy expressions, equal exactly when their ``srepr`` would be.

    Each distinct subtree is digested once (the Newton-Euler expressions share most of theirs), so
    this costs a fraction of ``srepr`` (measured: 0.7 s for the handstand dynamics)."""
    import sympy

    memo = {}
    for root in exprs:
        stack = [root]
        while stack:  # post-order without recursion: deep trees exceed Python's recursion limit
            e = stack[-1]
            if e in memo:
                stack.pop()
                continue
            pending = [a for a in e.args if a not in memo]
            if pending:
                stack.extend(pending)
                continue
            stack.pop()
            text = sympy.srepr(e) if not e.args else \
                type(e).__name__ + "(" + ",".join(memo[a] for a in e.args) + ")"
            memo[e] = hashlib.sha1(text.encode()).hexdigest()[:20]
    return ",".join(memo[e] for e in exprs)


_SOURCE_DIGEST = None


def _source_digest() -> str:
    """A digest of this file: in a development checkout, editing the generator invalidates the cache
    even when CODE_VERSION was not bumped."""
    global _SOURCE_DIGEST
    if _SOURCE_DIGEST is None:
        _SOURCE_DIGEST = hashlib.sha256(Path(__file__).read_bytes()).hexdigest()[:16]
    return _SOURCE_DIGEST


def _write_atomic(path: Path, text: str) -> None:
    # Two processes may compile the same family at once: each writes its own temp file and the
    # rename is atomic, so a reader sees a complete file or none.
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.stem, suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as f:
            f.write(text)
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise


def _load_module(path: Path, key: str):
    """Import a generated module; None if it is missing, corrupt or from another code version."""
    if not path.is_file():
        return None
    modname = f"_ocframe_gen_{path.stem.replace('-', '_')}"
    try:
        spec = importlib.util.spec_from_file_location(modname, path)
        mod = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(mod)
        if getattr(mod, "CODE_VERSION", None) != CODE_VERSION or getattr(mod, "KEY", None) != key:
            return None
        for fn in ("value", "jacobian", "hessian"):
            if not callable(getattr(mod, fn, None)):
                return None
        return mod
    except Exception:  # a corrupt cache file is rebuilt, never fatal
        return None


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
    mod = _load_module(path, key)
    if mod is not None:
        source = ""  # only read when someone asks, keeps warm loads cheap
    else:
        source = build_source()
        try:
            _write_atomic(path, source)
            mod = _load_module(path, key)
        except OSError:
            mod = None
        if mod is None:  # unwritable cache dir: still work, from memory
            mod = _exec_source(source, key)
    fam = _family_from_module(mod, source)
    if mod.__dict__.get("__file__"):  # a cached file: its C twin sits beside it
        object.__setattr__(fam, "_native", _native(path, mod))
    _MEMO[key] = fam
    return fam


# ------------------------------------------------------------------------------------ native code
# The generated functions are straight-line code over arrays of points; NumPy pays its per-call
# overhead (a few microseconds) on every one of their thousands of operations whatever the number
# of points. The same lines compiled as a C loop over points run 9-10 times faster (measured on
# the handstand's contact family, 201 points: Jacobian 1.4 ms against 13 ms, gcc -O0), and -O0
# compiles the largest family in about a second where -O1 took 9 s for code 25-45 % faster.
# OCFRAME_NATIVE=0, no C compiler, or a failed build: the NumPy functions, as before.

_C_FN = {"arcsin": "asin", "arccos": "acos", "arctan": "atan", "abs": "fabs", "sign": "_sgn"}


def c_source(py_source: str) -> str:
    """The C twin of a generated module: each of its functions as a loop over P points of the same
    assignments, on point-major arrays with row strides (input k of point i at z[i * sz + k])."""
    import re

    lines = ["#include <math.h>", "static double _sgn(double x) { return (x > 0) - (x < 0); }"]
    fn = None
    for line in py_source.splitlines():
        head = re.match(r"def (value|jacobian|hessian)\(", line)
        if head:
            if fn:
                lines.append("}}")
            fn = head.group(1)
            lam = "const double *lam, long sl, " if fn == "hessian" else ""
            lines.append(f"void {fn}(long P, const double *z, long sz, {lam}const double *p, long sp, "
                         "double *out, long so) {\nfor (long i = 0; i < P; i++) {")
            continue
        text = line.strip()
        if fn is None or not line.startswith("    ") or not text:
            continue
        if text.startswith("raise"):  # compiled with hessian=False
            lines.append("return;")
            continue
        lhs, rhs = text.split(" = ", 1)
        rhs = re.sub(r"\b(z|p|lam)\[(\d+)\]", lambda m: f"{m[1]}[i * s{m[1][0]} + {m[2]}]", rhs)
        rhs = re.sub(r"(\w+)\*\*(-?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)", r"pow(\1, \2)", rhs)
        rhs = re.sub(r"\b(arcsin|arccos|arctan|abs|sign)\(", lambda m: _C_FN[m.group(1)] + "(", rhs)
        out = re.fullmatch(r"out\[(\d+)\]", lhs)
        lines.append(f"out[i * so + {out.group(1)}] = {rhs};" if out else f"const double {lhs} = {rhs};")
    lines.append("}}")
    return "\n".join(lines) + "\n"


def _compiler():
    import shutil

    if os.environ.get("OCFRAME_NATIVE", "1") == "0":
        return None
    return shutil.which(os.environ.get("CC", "cc")) or shutil.which("gcc")


def _native(path: Path, mod):
    """The module's functions compiled to C (built once beside the .py): their ctypes handles when
    the library is there, a _Build under way when it is not, None without a compiler."""
    cc = _compiler()
    if cc is None:
        return None
    lib = path.with_suffix(".so")
    return _load_native(lib, mod, cc) if lib.is_file() else _Build(cc, path, lib, mod)


class _Build:
    """A C build in its own process (cc), started when its family is compiled and waited for when
    the family is first evaluated: on a first run the builds go on beside the derivation and the
    Pyomo build of the rest. Measured on the README's main problem, cold cache: 24 builds, 2.7 s
    of cc, of which the solve now waits 1.6 s (the inverse dynamics, say, is evaluated for the
    guess right after it is compiled); the solve took 27.3-27.9 s against 28.4-29.3 s with the
    builds one after the other, back to back. At most one build per core runs at a time."""

    running: list = []

    def __init__(self, cc, path, lib, mod):
        import subprocess

        self.cc, self.lib, self.mod, self.pid = cc, lib, mod, os.getpid()
        self.proc = self.tmp = self.error = self.fns = None
        self.done = False
        while len(_Build.running) >= (os.cpu_count() or 1):
            _Build.running[0].result()
        try:
            src = path.with_suffix(".c")
            _write_atomic(src, c_source(path.read_text()))
            fd, self.tmp = tempfile.mkstemp(dir=path.parent, prefix=path.stem, suffix=".so.tmp")
            os.close(fd)
            self.proc = subprocess.Popen([cc, "-O0", "-shared", "-fPIC", "-o", self.tmp, str(src), "-lm"],
                                         stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        except OSError as exc:
            self.error = exc
            return
        _Build.running.append(self)

    def result(self):
        """The ctypes handles once the build is done (None, with a warning, if it failed)."""
        import subprocess

        if self.done:
            return self.fns
        self.done = True
        if self in _Build.running:
            _Build.running.remove(self)
        if os.getpid() != self.pid:  # a forked process: the build is its parent's
            return _load_native(self.lib, self.mod, self.cc) if self.lib.is_file() else None
        try:
            if self.error is not None:
                raise self.error
            _, err = self.proc.communicate(timeout=300)
            if self.proc.returncode:
                raise subprocess.CalledProcessError(self.proc.returncode, self.cc, stderr=err)
            os.replace(self.tmp, self.lib)
        except (OSError, subprocess.SubprocessError) as exc:
            if self.proc is not None:
                self.proc.kill()
            _warn_numpy(self.mod, self.cc, exc)
            return None
        finally:
            if self.tmp is not None and os.path.exists(self.tmp):
                os.unlink(self.tmp)
        self.fns = _load_native(self.lib, self.mod, self.cc)
        return self.fns


@atexit.register
def _finish_builds():
    """A build still running at exit is finished, for the next process to load."""
    for build in list(_Build.running):
        build.result()


def _warn_numpy(mod, cc, exc):
    import warnings

    detail = getattr(exc, "stderr", b"") or b""
    warnings.warn(f"ocframe: family {mod.NAME!r} runs on NumPy, not compiled C ({cc} failed: "
                  f"{detail.decode(errors='replace')[:300] or exc}); set OCFRAME_NATIVE=0 to skip the attempt",
                  RuntimeWarning, stacklevel=3)


def _load_native(lib, mod, cc):
    """ctypes handles of a built library's functions (None, with a warning, if it cannot be loaded)."""
    import ctypes
    import types

    try:
        handle = ctypes.CDLL(str(lib))
    except OSError as exc:
        lib.unlink(missing_ok=True)  # a damaged library: the next process builds it again
        _warn_numpy(mod, cc, exc)
        return None
    fns = types.SimpleNamespace()
    for name in ("value", "jacobian", "hessian"):
        f = getattr(handle, name)
        f.restype = None
        f.argtypes = [ctypes.c_long] + [ctypes.c_void_p, ctypes.c_long] * (4 if name == "hessian" else 3)
        setattr(fns, name, f)
    fns.handle = handle
    return fns


def _exec_source(source: str, key: str):
    import types

    mod = types.ModuleType(f"_ocframe_gen_{key}")
    exec(compile(source, f"<ocframe family {key}>", "exec"), mod.__dict__)
    return mod


# ------------------------------------------------------------------------------ public compile
def compile_family(name: str, exprs, inputs, params=(), *, hessian: bool = True) -> Family:
    """Compile ``exprs`` (a sequence or SymPy Matrix) in ``inputs`` (and constant ``params``).

    The result is memoized in-process and cached on disk (see the module docstring).
    """

    exprs, inputs, params = _normalize(name, exprs, inputs, params)
    key = family_key(exprs, inputs, params, hessian)
    path = cache_dir() / f"{key}.py"
    return _load_or_build(key, path, lambda: generate_source(name, exprs, inputs, params, hessian, key))


def cached_family(name: str, alias: str, build: Callable[[], tuple]) -> Family:
    """Load a family by a caller-chosen ``alias`` key, deriving it with ``build()`` only on a miss.

    ``build()`` returns ``(exprs, inputs, params, hessian)``.  The alias must change whenever the
    expressions would (the model hashes its content and the source of its derivation code).
    """
    key = "a" + _digest(CODE_VERSION, _source_digest(), alias)[:31]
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


# ------------------------------------------------------------------------------ differentiation
# After sympy.cse the program is lowered to a tape of elementary operations on named operands (a
# name, or a float constant).  Derivatives are built on the tape in plain Python: SymPy's own diff
# and its constructors are what made the first version spend seconds per family.
#   ("add", ((coef, operand), ...), const)   sum of coef*operand + const
#   ("mul", coef, (operand, ...))            coef * product
#   ("pow", operand, exponent)               operand ** exponent (exponent a float)
#   ("fn", name, operand)                    numpy function of one operand

_FN = {"sin": "sin", "cos": "cos", "tan": "tan", "exp": "exp", "log": "log", "sinh": "sinh",
       "cosh": "cosh", "tanh": "tanh", "asin": "arcsin", "acos": "arccos", "atan": "arctan",
       "Abs": "abs", "sign": "sign"}


class _Tape:
    def __init__(self):
        self.nodes: dict[str, tuple] = {}
        self.order: list[str] = []
        self.memo: dict[tuple, str] = {}  # hash-consing: equal nodes share one name
        self.tan: dict[str, dict] = {}    # forward tangents: operand -> {input index: operand}

    # -- construction, with the algebra that keeps the tape small
    def _emit(self, node):
        name = self.memo.get(node)
        if name is None:
            name = f"t{len(self.order)}"
            self.nodes[name] = node
            self.order.append(name)
            self.memo[node] = name
        return name

    def add(self, terms, const=0.0):
        acc: dict = {}
        for c, a in terms:
            if isinstance(a, float):
                const += c * a
            elif c != 0:
                acc[a] = acc.get(a, 0.0) + c
        items = tuple(sorted((a, c) for a, c in acc.items() if c != 0))
        if not items:
            return float(const)
        if len(items) == 1 and items[0][1] == 1.0 and const == 0:
            return items[0][0]
        return self._emit(("add", tuple((c, a) for a, c in items), float(const)))

    def mul(self, coef, factors):
        ops = []
        for a in factors:
            if isinstance(a, float):
                coef *= a
            else:
                ops.append(a)
        if coef == 0:
            return 0.0
        if not ops:
            return float(coef)
        if len(ops) == 1 and coef == 1.0:
            return ops[0]
        if len(ops) == 1:
            return self._emit(("add", ((float(coef), ops[0]),), 0.0))
        return self._emit(("mul", float(coef), tuple(sorted(ops))))

    def pow(self, a, e):
        if isinstance(a, float):
            return a ** e
        if e == 0:
            return 1.0
        if e == 1:
            return a
        return self._emit(("pow", a, float(e)))

    def fn(self, f, a):
        if isinstance(a, float):
            return float(getattr(np, _FN[f])(a))
        return self._emit(("fn", f, a))

    # -- local partial derivatives of a node with respect to each operand
    def partials(self, name):
        node = self.nodes[name]
        kind = node[0]
        if kind == "add":
            return [(a, c) for c, a in node[1]]
        if kind == "mul":
            coef, ops = node[1], node[2]
            out = []
            for i, a in enumerate(ops):
                out.append((a, self.mul(coef, ops[:i] + ops[i + 1:])))
            return out
        if kind == "pow":
            a, e = node[1], node[2]
            return [(a, self.mul(e, [self.pow(a, e - 1)]))]
        f, a = node[1], node[2]
        if f == "sin":
            d = self.fn("cos", a)
        elif f == "cos":
            d = self.mul(-1.0, [self.fn("sin", a)])
        elif f == "exp":
            d = name
        elif f == "log":
            d = self.pow(a, -1.0)
        elif f == "tan":
            d = self.add([(1.0, self.pow(name, 2.0))], 1.0)
        elif f == "sinh":
            d = self.fn("cosh", a)
        elif f == "cosh":
            d = self.fn("sinh", a)
        elif f == "tanh":
            d = self.add([(-1.0, self.pow(name, 2.0))], 1.0)
        elif f == "Abs":  # not differentiable at 0; the subgradient sign(0) = 0 is used there
            d = self.fn("sign", a)
        elif f == "sign":
            d = 0.0
        elif f in ("asin", "acos"):
            d = self.pow(self.add([(-1.0, self.pow(a, 2.0))], 1.0), -0.5)
            d = d if f == "asin" else self.mul(-1.0, [d])
        else:  # atan
            d = self.pow(self.add([(1.0, self.pow(a, 2.0))], 1.0), -1.0)
        return [(a, d)]

    # -- forward mode
    def ensure_tangents(self, targets):
        """Tangents of the targets (and what they need), computed in dependency order."""
        stack = [t for t in targets if isinstance(t, str)]
        while stack:
            n = stack[-1]
            if n in self.tan:
                stack.pop()
                continue
            node = self.nodes[n]
            args = [a for _, a in node[1]] if node[0] == "add" else list(node[2]) if node[0] == "mul" else [
                node[1] if node[0] == "pow" else node[2]]
            pending = [a for a in args if isinstance(a, str) and a not in self.tan]
            if pending:
                stack.extend(pending)
                continue
            stack.pop()
            acc: dict = {}
            for a, p in self.partials(n):
                if isinstance(a, float) or isinstance(p, float) and p == 0:  # noqa: SIM114
                    continue
                for k, t in self.tan[a].items():
                    acc.setdefault(k, []).append((1.0, self.mul(1.0, [p, t])))
            tn = {}
            for k, terms in acc.items():
                v = self.add(terms)
                if not (isinstance(v, float) and v == 0):
                    tn[k] = v
            self.tan[n] = tn

    def tangent(self, op) -> dict:
        if isinstance(op, float):
            return {}
        self.ensure_tangents([op])
        return self.tan[op]

    # -- reverse mode
    def gradient(self, seeds, inputs):
        """d(sum_k seed_k * out_k)/d inputs; ``seeds`` is a list of (output operand, seed operand)."""
        index = {n: i for i, n in enumerate(self.order)}
        bars: dict = {}
        for out, seed in seeds:
            if isinstance(out, str) and self.tan.get(out):
                bars.setdefault(out, []).append((1.0, seed))
        pending = sorted((n for n in bars if n in self.nodes), key=index.__getitem__)
        # Visit nodes from the last to the first that holds an adjoint; only those with inputs
        # below them matter (tan non-empty).
        import heapq

        heap = [-index[n] for n in pending]
        heapq.heapify(heap)
        done = set()
        while heap:
            i = -heapq.heappop(heap)
            n = self.order[i]
            if n in done:
                continue
            done.add(n)
            bar = self.add(bars.pop(n))
            if isinstance(bar, float) and bar == 0:
                continue
            for a, p in self.partials(n):
                if isinstance(a, float) or not self.tan.get(a):
                    continue
                bars.setdefault(a, []).append((1.0, self.mul(1.0, [bar, p])))
                if a in self.nodes and a not in done:
                    heapq.heappush(heap, -index[a])
        return [self.add(bars.get(z, [])) for z in inputs]

    # -- emission
    def needed(self, outputs):
        need, stack = set(), [o for o in outputs if isinstance(o, str)]
        while stack:
            n = stack.pop()
            if n in need or n not in self.nodes:
                continue
            need.add(n)
            node = self.nodes[n]
            if node[0] == "add":
                stack.extend(a for _, a in node[1])
            elif node[0] == "mul":
                stack.extend(node[2])
            elif node[0] == "pow":
                stack.append(node[1])
            else:
                stack.append(node[2])
        return [n for n in self.order if n in need]

    def code(self, n) -> str:
        node = self.nodes[n]
        kind = node[0]
        if kind == "add":
            parts = []
            for c, a in node[1]:
                s = a if c == 1 else f"-{a}" if c == -1 else f"{c!r}*{a}"
                parts.append(s)
            if node[2] != 0:
                parts.append(repr(node[2]))
            return " + ".join(parts).replace("+ -", "- ")
        if kind == "mul":
            body = "*".join(node[2])
            return body if node[1] == 1 else f"-{body}" if node[1] == -1 else f"{node[1]!r}*{body}"
        if kind == "pow":
            a, e = node[1], node[2]
            if e == 2:
                return f"{a}*{a}"
            if e == -1:
                return f"1.0/{a}"
            if e == 0.5:
                return f"sqrt({a})"
            if e == -0.5:
                return f"1.0/sqrt({a})"
            if e == int(e):
                return f"{a}**{int(e)}"
            return f"{a}**{e!r}"
        return f"{_FN[node[1]]}({node[2]})"


def _lower(tape: _Tape, expr, names: dict, memo: dict, fname: str):
    """A SymPy expression as a tape operand (subtrees already lowered are shared)."""
    import sympy

    hit = memo.get(expr)
    if hit is not None:
        return hit
    if expr.is_Symbol:
        out = names[expr]
    elif expr.is_Number:
        if not expr.is_finite or expr.is_complex and not expr.is_extended_real:
            raise OcframeError(f"family '{fname}': the expressions contain the non-finite number {expr}")
        out = float(expr)
    elif expr.is_Add:
        terms, const = [], 0.0
        for arg in expr.args:
            c, rest = arg.as_coeff_Mul()
            terms.append((float(c), _lower(tape, rest, names, memo, fname)))
        out = tape.add(terms, const)
    elif expr.is_Mul:
        c, rest = expr.as_coeff_Mul()
        factors = rest.args if rest.is_Mul else (rest,)
        out = tape.mul(float(c), [_lower(tape, f, names, memo, fname) for f in factors])
    elif expr.is_Pow:
        b, e = expr.args
        if e.is_Number:
            out = tape.pow(_lower(tape, b, names, memo, fname), float(e))
        else:  # b**e = exp(e log b)
            lb = tape.fn("log", _lower(tape, b, names, memo, fname))
            out = tape.fn("exp", tape.mul(1.0, [_lower(tape, e, names, memo, fname), lb]))
    elif isinstance(expr, sympy.exp):
        out = tape.fn("exp", _lower(tape, expr.args[0], names, memo, fname))
    elif isinstance(expr, sympy.Function) and type(expr).__name__ in _FN and len(expr.args) == 1:
        out = tape.fn(type(expr).__name__, _lower(tape, expr.args[0], names, memo, fname))
    else:
        raise OcframeError(
            f"family '{fname}': cannot compile {type(expr).__name__} ({expr}); supported: +, *, powers, "
            f"{', '.join(_FN)}; rewrite the expression with those")
    memo[expr] = out
    return out


def generate_source(name, exprs, inputs, params, hessian, key) -> str:
    """The text of the generated module (also used by the tests to look at the code)."""
    import sympy

    n_in, n_out, n_par = len(inputs), len(exprs), len(params)
    tape = _Tape()
    names = {s: f"z{k}" for k, s in enumerate(inputs)} | {s: f"w{k}" for k, s in enumerate(params)}
    for k in range(n_in):
        tape.tan[f"z{k}"] = {k: 1.0}
    for k in range(n_par):
        tape.tan[f"w{k}"] = {}
    for k in range(n_out):
        tape.tan[f"l{k}"] = {}
    repl, reduced = sympy.cse(exprs, symbols=sympy.numbered_symbols("c"), order="none")
    memo: dict = {}
    for s, e in repl:
        names[s] = _lower(tape, e, names, memo, name)
    outs = [_lower(tape, e, names, memo, name) for e in reduced]

    tape.ensure_tangents(outs)
    jac = sorted((i, k, v) for i, o in enumerate(outs) for k, v in tape.tangent(o).items())
    hess = []
    if hessian:
        grad = tape.gradient([(o, f"l{k}") for k, o in enumerate(outs)], [f"z{k}" for k in range(n_in)])
        for a, ga in enumerate(grad):
            for b, v in tape.tangent(ga).items():
                if b <= a:
                    hess.append((a, b, v))
        hess.sort(key=lambda t: (t[0], t[1]))

    def body(outputs, with_lam=False):
        lines = [f"    z{k} = z[{k}]" for k in range(n_in)]
        lines += [f"    w{k} = p[{k}]" for k in range(n_par)]
        if with_lam:
            lines += [f"    l{k} = lam[{k}]" for k in range(n_out)]
        lines += [f"    {n} = {tape.code(n)}" for n in tape.needed(outputs)]
        lines += [f"    out[{j}] = {o if isinstance(o, str) else repr(o)}" for j, o in enumerate(outputs)]
        return lines

    src = [
        f'"""Generated by ocframe.codegen.family for family {name!r}. Do not edit: it is a cache file."""',
        "from numpy import sin, cos, tan, exp, log, sqrt, sinh, cosh, tanh, arcsin, arccos, arctan, abs, sign",
        f"CODE_VERSION = {CODE_VERSION!r}",
        f"KEY = {key!r}",
        f"NAME = {name!r}",
        f"N_IN, N_OUT, N_PAR = {n_in}, {n_out}, {n_par}",
        f"HESSIAN = {bool(hessian)}",
        f"JAC_ROWS = {[r for r, _, _ in jac]}",
        f"JAC_COLS = {[c for _, c, _ in jac]}",
        f"HESS_ROWS = {[r for r, _, _ in hess]}",
        f"HESS_COLS = {[c for _, c, _ in hess]}",
        "",
        "def value(z, p, out):",
        *body(outs),
        "",
        "def jacobian(z, p, out):",
        *body([v for _, _, v in jac]),
        "",
    ]
    if hessian:
        src += ["def hessian(z, lam, p, out):", *body([v for _, _, v in hess], True), ""]
    else:
        src += ["def hessian(z, lam, p, out):", "    raise ValueError('compiled with hessian=False')", ""]
    return "\n".join(src) + "\n"
