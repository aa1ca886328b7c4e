"""Perturbed starts: the other starts of a sweep point or of one solve, from the problem's guess."""
from __future__ import annotations

import numpy as np

from ocframe.model.model import load_model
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
