"""The C twin of a generated module, built by the C compiler in a background process beside the
cached ``.py`` and loaded with ctypes; without a compiler (or OCFRAME_NATIVE=0) nothing is built."""
from __future__ import annotations

import atexit
import os
import tempfile
from pathlib import Path

from ocframe.codegen.files import write_atomic

# The generated functions are straight-line code over arrays of points; NumPy pays its per-call
# overhead on every one of their thousands of operations whatever the number of points, which the
# same lines compiled as a C loop over points do not. -O0, because it compiles the largest family
# many times faster than -O1 for code only somewhat slower (docs/benchmarks.md).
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


def native(path: Path, mod):
    """The module's functions compiled to C (built once beside the .py): their ctypes handles when
    the library is there, a Build under way when it is not, None without a compiler."""
    cc = _compiler()
    if cc is None:
        return None
    lib = path.with_suffix(".so")
    return _load_native(lib, mod, cc) if lib.is_file() else Build(cc, path, lib, mod)


class Build:
    """A C build in its own process (cc), started when its family is compiled and waited for when
    the family is first evaluated: on a first run the builds go on beside the derivation and the
    Pyomo build of the rest. At most one build per core runs at a time."""

    running: list = []

    def __init__(self, cc, path, lib, mod):
        import subprocess

        self.cc, self.lib, self.mod, self.pid = cc, lib, mod, os.getpid()
        self.proc = self.tmp = self.error = self.fns = None
        self.done = False
        while len(Build.running) >= (os.cpu_count() or 1):
            Build.running[0].result()
        try:
            src = path.with_suffix(".c")
            write_atomic(src, c_source(path.read_text()))
            fd, self.tmp = tempfile.mkstemp(dir=path.parent, prefix=path.stem, suffix=".so.tmp")
            os.close(fd)
            self.proc = subprocess.Popen([cc, "-O0", "-shared", "-fPIC", "-o", self.tmp, str(src), "-lm"],
                                         stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        except OSError as exc:
            self.error = exc
            return
        Build.running.append(self)

    def result(self):
        """The ctypes handles once the build is done (None, with a warning, if it failed)."""
        import subprocess

        if self.done:
            return self.fns
        self.done = True
        if self in Build.running:
            Build.running.remove(self)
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
    for build in list(Build.running):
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
