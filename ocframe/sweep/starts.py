"""Starts: the perturbed ones of a sweep point or of one solve, from the problem's guess, and the
one kept among those solved."""
from __future__ import annotations

import math

import numpy as np

from ocframe.model.model import load_model
from ocframe.sweep.tables import num
from ocframe.transcription.guess import angles


def perturbed_guess(problem, k: int, sd_deg: float) -> dict:
    """Start k >= 1: the problem's [guess] with its initial posture perturbed per joint by
    N(0, sd_deg^2) degrees, numpy seed k (the same perturbation at every point of a sweep)."""
    g = dict(problem.guess or {})
    g.pop("from", None)
    if "initial" in g:
        base = g["initial"]
        n = len(base["deg"]) if isinstance(base, dict) and "deg" in base else len(base)
        q0 = angles(base, n, "initial")
    else:
        q0 = np.zeros(load_model(problem.model_path).n_dof)
    rng = np.random.default_rng(k)
    g["initial"] = [float(v) for v in q0 + np.radians(rng.normal(0.0, sd_deg, len(q0)))]
    return g


def best_start(starts: list[dict]) -> dict | None:
    """The start kept: among the saved ones, success first, then the lowest J; J equal to 1e-9
    (relative) is a tie, won by the lower start."""
    saved = [s for s in starts if s.get("dir")]
    if not saved:
        return None
    pool = [s for s in saved if s["success"]] or saved
    j_min = min(num(s["J"], math.inf) for s in pool)
    tie = 1e-9 * max(1.0, abs(j_min)) if math.isfinite(j_min) else 0.0
    return min((s for s in pool if num(s["J"], math.inf) <= j_min + tie or not math.isfinite(j_min)),
               key=lambda s: s["start"])
