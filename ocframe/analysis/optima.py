"""The map of local optima of a multi-start point: which starts reached the same optimum.

Two successful starts (Ipopt status 0) reached the same local optimum when

- their costs agree: ``|J_a - J_b| <= J_rtol * max(|J_a|, |J_b|)`` (plus 1e-12 for J near zero), and
- their motions agree: :func:`distance` ``<= q_tol_deg``.

The distance between two motions is the largest, over the coordinates of q, of the root mean
square over normalized time of their difference: both trajectories sampled at 101 equally spaced
instants of t / T in [0, 1] (so motions of different free durations compare by phase), angles in
degrees, a floating root's root_x and root_y in centimetres (1 cm counts as 1 degree: a 1 degree
turn moves a point 1 m from the joint by 1.7 cm).

Grouping is greedy and deterministic: the starts in increasing J (ties: lower start first); each
joins the first group whose leader (its lowest-J start) is the same optimum by both tests, else it
leads a new group. Groups come in increasing J, so group 1 is the best optimum found. A group's
``best_start`` follows the sweep's rule for a point's best start (J equal to 1e-9 relative is a
tie, won by the lower start), so group 1's is the point's best start.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ocframe.model.model import ROOT_COORDINATES

#: Instants of t / T at which two motions are compared.
SAMPLES = 101


@dataclass
class Tolerances:
    J_rtol: float = 1e-4
    q_tol_deg: float = 1.0


def motion(sol) -> np.ndarray:
    """(SAMPLES, n): q at SAMPLES instants of t / T, angles in degrees, root_x/root_y in cm."""
    t = np.linspace(0.0, float(sol.duration), SAMPLES)
    q = np.asarray(sol.trajectory(t)["q"], float)
    scale = np.array([100.0 if name in ROOT_COORDINATES[:2] else 180.0 / math.pi for name in sol.joint_names])
    return q * scale


def distance(a: np.ndarray, b: np.ndarray) -> float:
    """The largest per-coordinate RMS difference of two motions (arrays of :func:`motion`)."""
    if a.shape != b.shape:
        return math.inf  # different models: never the same optimum
    return float(np.sqrt(np.mean((a - b) ** 2, axis=0)).max()) if a.size else 0.0


def same_J(ja: float, jb: float, rtol: float) -> bool:
    return abs(ja - jb) <= rtol * max(abs(ja), abs(jb)) + 1e-12


def group(starts: list[dict], load, tol: Tolerances = Tolerances()) -> list[dict]:
    """The distinct optima among ``starts`` (sweep start summaries: start, success, J, dir), as
    dicts {J, best_start, starts, count, max_distance_deg (within the group), distance_to_best_deg},
    best first. ``load(dir)`` gives a
    Solution; only successful starts with a finite J and a saved directory count."""
    ok = [s for s in starts if s.get("success") and s.get("dir") and isinstance(s.get("J"), (int, float))
          and math.isfinite(s["J"])]
    ok.sort(key=lambda s: (s["J"], s["start"]))
    groups: list[dict] = []
    for s in ok:
        m = motion(load(Path(s["dir"])))
        for g in groups:
            if same_J(g["J"], s["J"], tol.J_rtol):
                d = distance(g["_motion"], m)
                if d <= tol.q_tol_deg:
                    g["starts"].append(s["start"])
                    g["max_distance_deg"] = max(g["max_distance_deg"], d)
                    break
        else:
            groups.append({"J": s["J"], "best_start": s["start"], "starts": [s["start"]],
                           "max_distance_deg": 0.0, "_motion": m})
    for g in groups:
        # how far each optimum's motion is from the best one's: what makes it another optimum
        g["distance_to_best_deg"] = distance(groups[0]["_motion"], g["_motion"])
    J = {s["start"]: s["J"] for s in ok}
    for g in groups:
        g.pop("_motion")
        g["starts"].sort()
        g["count"] = len(g["starts"])
        # the sweep's own rule for the best start: J within 1e-9 relative is a tie, won by the lower start
        tie = 1e-9 * max(1.0, abs(g["J"]))
        g["best_start"] = min(k for k in g["starts"] if J[k] <= g["J"] + tie)
    return groups


def describe(groups: list[dict], n_starts: int) -> str:
    """One line: 'J = 0.3029 (9 starts: 0, 2, ...), J = 0.3093 (5), ...; 2 not converged'."""
    if not groups:
        return f"no converged start of {n_starts}"
    parts = [f"J = {g['J']:.6g} ({g['count']} start{'s' if g['count'] > 1 else ''}: "
             f"{', '.join(map(str, g['starts']))})" for g in groups]
    failed = n_starts - sum(g["count"] for g in groups)
    return "; ".join(parts) + (f"; {failed} not converged" if failed else "")
