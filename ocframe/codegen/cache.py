"""The disk cache of generated modules: its directory, the keys, and loading a cached module (or
running a source that could not be written)."""
from __future__ import annotations

import functools
import hashlib
import importlib.util
import os
from pathlib import Path

from ocframe.codegen.source import CODE_VERSION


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


def alias_key(alias: str) -> str:
    """The disk-cache key of a family loaded by a caller-chosen alias (see ``cached_family``)."""
    return "a" + _digest(CODE_VERSION, _source_digest(), alias)[:31]


def family_key(exprs, inputs, params=(), hessian=True) -> str:
    """The disk-cache key of a family: changes whenever anything that shapes the code changes."""
    import sympy

    return _digest(CODE_VERSION, _source_digest(), _tree_digest(exprs), sympy.srepr(list(inputs)),
                   sympy.srepr(list(params)), str(bool(hessian)))


def _tree_digest(exprs) -> str:
    """A structural digest of SymPy expressions, equal exactly when their ``srepr`` would be.

    Each distinct subtree is digested once (the Newton-Euler expressions share most of theirs), so
    this costs a fraction of ``srepr``."""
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


# The modules whose text shapes the generated code (Python and C) and how it is loaded.
_GENERATOR = ("tape.py", "source.py", "cbuild.py", "cache.py")


@functools.lru_cache(maxsize=None)
def files_digest(directory: str, names: tuple) -> str:
    """A digest of the text of the files ``names`` in ``directory`` (once per process): a cache key
    part that changes when the code that made the cached thing is edited."""
    h = hashlib.sha256()
    for name in names:
        h.update((Path(directory) / name).read_bytes())
    return h.hexdigest()[:16]


def _source_digest() -> str:
    """A digest of the generator's modules: in a development checkout, editing the generator
    invalidates the cache even when CODE_VERSION was not bumped."""
    return files_digest(str(Path(__file__).parent), _GENERATOR)


def load_module(path: Path, key: str):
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


def exec_source(source: str, key: str):
    import types

    mod = types.ModuleType(f"_ocframe_gen_{key}")
    exec(compile(source, f"<ocframe family {key}>", "exec"), mod.__dict__)
    return mod
