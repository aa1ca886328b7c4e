"""Recorded movements: a CSV of samples read with one-line errors, and its interpolant in t.

A record is a header line and rows of numbers: a time column and one column per quantity
(``q_<joint>``, ``x_<point>``, ...), at any sampling, lines starting with ``#`` skipped. ocframe's
own trajectory.csv is one. The tracking criterion and ``[guess] from = "<file>.csv"`` read records
with :func:`read_record`; a plugin of one's own (a record followed as a constraint, say) can too.
"""
from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np
import sympy as sp

from ocframe.core.errors import OcframeError


def read_record(path, time_column: str = "t", columns=None, *, who: str = "record", fixes=None):
    """(times, {column: values}) of the record at ``path``: the ``columns`` asked for (default:
    every column but the time), each a float array; times strictly increasing, every sample finite.

    Every fault raises one OcframeError line that starts with ``who`` (the asking part of the
    problem file) and names the file, line and column. ``fixes`` may word the fix for a missing
    ``"file"``, ``"time"`` column or other ``"column"`` the way the caller's options spell it."""
    path = Path(path)
    fix = {"file": "give the path of a CSV file", "time": "name it in the header",
           "column": "add it to the file's header", **(fixes or {})}
    where = f"{who}: file {path}"
    if not path.is_file():
        raise OcframeError(f"{where} does not exist; {fix['file']}")
    with path.open(newline="") as fh:
        rows = [r for r in csv.reader(fh) if r and not r[0].lstrip().startswith("#")]
    if len(rows) < 3:
        raise OcframeError(f"{where} has {max(len(rows) - 1, 0)} data rows; a record needs a header line and "
                           "at least 2 rows of samples")
    header = [h.strip() for h in rows[0]]
    if time_column not in header:
        raise OcframeError(f"{where} has no time column {time_column!r} (its columns are {', '.join(header)}); "
                           f"{fix['time']}")
    wanted = [h for h in header if h != time_column] if columns is None else list(columns)
    for c in wanted:
        if c not in header:
            raise OcframeError(f"{where} has no column {c!r} (its columns are {', '.join(header)}); {fix['column']}")
    data = {}
    for c in [time_column] + wanted:
        k = header.index(c)
        vals = []
        for line, row in enumerate(rows[1:], start=2):
            cell = row[k].strip() if k < len(row) else ""
            try:
                v = float(cell)
            except ValueError:
                v = math.nan
            if not math.isfinite(v):
                raise OcframeError(f"{where}, line {line}, column {c!r}: {cell!r} is not a finite number; write "
                                   "every sample as a number (no gaps)")
            vals.append(v)
        data[c] = np.asarray(vals)
    t = data.pop(time_column)
    if np.any(np.diff(t) <= 0):
        k = int(np.argmax(np.diff(t) <= 0))
        raise OcframeError(f"{where}, column {time_column!r}: times must increase, line {k + 3} has {t[k + 1]:g} s "
                           f"after {t[k]:g} s; sort the samples and drop repeated times")
    return t, data


def hinge_interpolant(t_sym, times, values):
    """The piecewise-linear interpolant of (times, values) as a SymPy expression of ``t_sym``,
    A + B t + sum_k c_k |t - t_k|: it equals numpy.interp inside [times[0], times[-1]], and
    compiled families see time only as a symbol, so a record enters them in closed form."""
    times, values = np.asarray(times, float), np.asarray(values, float)
    s = np.diff(values) / np.diff(times)  # slope of each interval
    c = np.diff(s) / 2  # half the change of slope at each inner sample
    inner = times[1:-1]
    b = s[0] + c.sum()
    a = values[0] - s[0] * times[0] - float(c @ inner)
    return sp.Float(a) + sp.Float(b) * t_sym + sum(sp.Float(ck) * sp.Abs(t_sym - sp.Float(tk))
                                                   for ck, tk in zip(c, inner) if ck != 0.0)
