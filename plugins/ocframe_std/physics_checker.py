"""The ``physics`` checker: equations-of-motion residual, in flight the conservation laws, in
stance the contact forces against their cones and how much they ring.

Recomputes :func:`ocframe.plugin.physics_report` from the saved files (trajectory.csv on its
own grid, the model of ``model_path`` and the contact forces that solution.json lists), so that
it checks what was saved, not what the solver believed.
"""
from __future__ import annotations

import numpy as np

from ocframe.plugin import OcframeError, Plugin, load_model, physics_report


def check(solution, options):
    path = (solution.extra or {}).get("model_path")
    if not path:
        raise OcframeError("physics: solution.json has no model_path: the model is needed")
    model = load_model(path)
    saved = getattr(solution, "_saved", None)
    t = np.asarray(saved["t"] if saved is not None else solution.grid(), float)
    traj = solution.trajectory(t)
    extra = solution.extra or {}
    # the forces at the parameterization's own points, which solution.json keeps for the ringing figure
    return physics_report(model, traj, list(solution.actuated_names), extra.get("contact_forces", []) or [],
                          extra.get("point_forces"))


plugin = Plugin(
    name="physics",
    description="Equations-of-motion residual on the saved grid; in flight, angular momentum drift "
                "and the centre of mass against its ballistic path; contact forces against their cones",
    check=check,
)
