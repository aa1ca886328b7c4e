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
   what keeps the derivation of a many-link inverse dynamics fast.
3. The Hessian of ``lam^T f`` is forward-over-reverse: a reverse sweep (adjoints, ``lam`` as extra
   symbols) gives the gradient ``J^T lam`` as more small assignments, and forward mode over that
   gives its Jacobian, of which the lower triangle is kept.

Structural nonzeros are the entries whose derivative, as built this way, is not the number 0.

Generated modules are cached on disk, in ``$OCFRAME_CACHE_DIR``, else ``$XDG_CACHE_HOME/ocframe``,
else ``~/.cache/ocframe``, under a key hashing the expressions (``srepr``), inputs, parameters, the
Hessian flag and :data:`~ocframe.codegen.source.CODE_VERSION`.  They are plain ``.py`` files
imported with ``importlib``, so Python's bytecode cache makes warm loads cheap.  :func:`cached_family` adds a caller-chosen alias key
so that a caller (the model) can skip even the SymPy derivation on a warm start.

The package in modules, each one concern: :mod:`~ocframe.codegen.tape` (the tape and its forward
and reverse derivatives), :mod:`~ocframe.codegen.source` (the generated Python module),
:mod:`~ocframe.codegen.cbuild` (its C twin and the background build), :mod:`~ocframe.codegen.family`
(:func:`compile_family`, :func:`cached_family` and the :class:`Family` they return) and
:mod:`~ocframe.codegen.cache` (the disk cache: directory, keys, loading).
"""
from ocframe.codegen.cache import cache_dir, family_key, files_digest
from ocframe.codegen.cbuild import c_source
from ocframe.codegen.family import Family, cached_family, compile_family
from ocframe.codegen.source import CODE_VERSION, generate_source

__all__ = ["CODE_VERSION", "Family", "c_source", "cache_dir", "cached_family", "compile_family", "family_key",
           "files_digest", "generate_source"]
