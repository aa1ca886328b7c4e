"""Recorded movements: a CSV of samples read with one-line errors, and its interpolant in t.

A record is a header line and rows of numbers: a time column and one column per quantity
(``q_<joint>``, ``x_<point>``, ...), at any sampling, lines starting with ``#`` skipped. ocframe's
own trajectory.csv is one. The tracking criterion and ``[guess] from = "<file>.csv"`` read records
with :func:`read_record`; a plugin of one's own (a record followed as a constraint, say) can too.
An OpenSim motion (``.mot``, ``.sto``: a header closed by ``endheader``, then tab-separated columns,
the first ``time``) is read by :func:`read_opensim`, to which :func:`read_record` hands those files.
"""
from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np
import sympy as sp

from ocframe.core.errors import OcframeError

#: Suffixes read as OpenSim motion files (Storage format) rather than CSV.
OPENSIM_SUFFIXES = (".mot", ".sto")


def read_record(path, time_column: str = "t", columns=None, *, who: str = "record", fixes=None, header=None):
    """(times, {column: values}) of the record at ``path``: the ``columns`` asked for (default:
    every column but the time), each a float array; times strictly increasing, every sample finite.

    A ``.mot`` or ``.sto`` file is read as an OpenSim motion (:func:`read_opensim`): its time is
    its first column, ``time``, whatever ``time_column`` says, and its values are as the file
    writes them (degrees if its header says ``inDegrees=yes``); a dict passed as ``header`` is
    filled with that header (``inDegrees`` a bool). Any other file is a CSV.

    Every fault raises one OcframeError line that starts with ``who`` (the asking part of the
    problem file) and names the file, line and column. ``fixes`` may word the fix for a missing
    ``"file"``, ``"time"`` column or other ``"column"`` the way the caller's options spell it."""
    path = Path(path)
    if path.suffix.lower() in OPENSIM_SUFFIXES:
        t, data, head = read_opensim(path, columns, who=who, fixes=fixes)
        if header is not None:
            header.update(head)
        return t, data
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
    labels = [h.strip() for h in rows[0]]
    if time_column not in labels:
        raise OcframeError(f"{where} has no time column {time_column!r} (its columns are {', '.join(labels)}); "
                           f"{fix['time']}")
    return _columns(where, labels, list(enumerate(rows[1:], start=2)), time_column, columns, fix)


def _columns(where, labels, rows, time_column, columns, fix):
    """(times, {column: values}) of a table: ``labels`` its header, ``rows`` (line number, cells)."""
    wanted = [h for h in labels if h != time_column] if columns is None else list(columns)
    for c in wanted:
        if c not in labels:
            raise OcframeError(f"{where} has no column {c!r} (its columns are {', '.join(labels)}); {fix['column']}")
    data = {}
    for c in [time_column] + wanted:
        k = labels.index(c)
        vals = []
        for line, row in rows:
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
        raise OcframeError(f"{where}, column {time_column!r}: times must increase, line {rows[k + 1][0]} has "
                           f"{t[k + 1]:g} s after {t[k]:g} s; sort the samples and drop repeated times")
    return t, data


def read_opensim(path, columns=None, *, who: str = "record", fixes=None):
    """(times, {column: values}, header) of an OpenSim motion file (.mot or .sto, the Storage format).

    The file is a header closed by a line ``endheader`` (its first line a name, then lines
    ``key=value``: ``version=1``, ``nRows=``, ``nColumns=`` counting the time column,
    ``inDegrees=yes|no``; other lines are comments), then a line of column labels, the first
    ``time``, and one row of numbers per sample, tab-separated (any whitespace is accepted). The
    header's ``nRows`` and ``nColumns``, when given, must be the table's; ``inDegrees`` must be given
    (OpenSim would take an old file without it to be in radians, and a 57-fold mistake is silent).
    Values are returned as written: ``header["inDegrees"]`` says whether the angles are in degrees
    (the reader cannot tell an angle from a translation: the caller, knowing the model, converts).

    ``header`` is {"name": first line, "inDegrees": bool, and every other ``key=value`` as strings}.
    Faults raise one OcframeError line naming the file (``who: file <path>``), line and column."""
    path = Path(path)
    fix = {"file": "give the path of an OpenSim .mot or .sto file", "column": "add it to the file",
           **(fixes or {})}
    where = f"{who}: file {path}"
    if not path.is_file():
        raise OcframeError(f"{where} does not exist; {fix['file']}")
    try:
        lines = path.read_text().splitlines()
    except UnicodeDecodeError:
        raise OcframeError(f"{where} is not a text file; an OpenSim motion is text: a header, endheader, "
                           "then tab-separated columns") from None
    end = next((k for k, line in enumerate(lines) if line.strip().lower() == "endheader"), None)
    if end is None:
        raise OcframeError(f"{where} has no 'endheader' line; an OpenSim motion (.mot, .sto) starts with a header "
                           "(a name, version=1, nRows=, nColumns=, inDegrees=yes|no) closed by a line endheader")
    header = {"name": lines[0].strip() if end > 0 else ""}
    for line in lines[1:end]:
        key, eq, value = line.partition("=")
        if eq and key.strip() and " " not in key.strip():
            header[key.strip()] = value.strip()
    degrees = header.get("inDegrees", "").lower()
    if degrees not in ("yes", "no"):
        given = f"inDegrees={header['inDegrees']}" if "inDegrees" in header else "no inDegrees= line"
        raise OcframeError(f"{where}: its header has {given}; write inDegrees=yes or inDegrees=no before "
                           "endheader (whether its angles are in degrees)")
    header["inDegrees"] = degrees == "yes"
    body = [(k + 1, line) for k, line in enumerate(lines[end + 1:], start=end + 1) if line.strip()]
    if not body:
        raise OcframeError(f"{where} has no column labels after endheader; write a line of labels, the first "
                           "'time', then the samples")
    split = (lambda line: line.split("\t")) if "\t" in body[0][1] else str.split
    labels = [h.strip() for h in split(body[0][1])]
    if labels[0] != "time":
        raise OcframeError(f"{where}, line {body[0][0]}: the first column is {labels[0]!r}, not 'time'; an OpenSim "
                           "motion's first column is its time in seconds, labelled time")
    twice = next((h for k, h in enumerate(labels) if h in labels[:k]), None)
    if twice is not None:
        raise OcframeError(f"{where}, line {body[0][0]}: column {twice!r} appears twice; give each column once")
    rows = [(line, split(text)) for line, text in body[1:]]
    for line, cells in rows:
        if len(cells) != len(labels):
            raise OcframeError(f"{where}, line {line}: {len(cells)} values for {len(labels)} columns; write one "
                               "value per column, tab-separated")
    for key, n in (("nRows", len(rows)), ("nColumns", len(labels))):
        if key in header and header[key] != str(n):
            raise OcframeError(f"{where}: its header says {key}={header[key]} but the table has {n} "
                               f"{'rows of samples' if key == 'nRows' else 'columns (with time)'}; fix {key}=")
    if len(rows) < 2:
        raise OcframeError(f"{where} has {len(rows)} data rows; a record needs at least 2 rows of samples")
    t, data = _columns(where, labels, rows, "time", columns, fix)
    return t, data, header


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
