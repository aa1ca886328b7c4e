"""The figures of a saved flyaway solution (docs/flyaway.md), from its files alone.

    python examples/flyaway/report.py results/flyaway            # prints them
    python examples/flyaway/report.py results/flyaway --json     # the same as JSON

Reads solution.json and trajectory.csv (through ocframe.Solution.load) and the model of
gymnast-flyaway.toml, and reports per phase: duration and cost; the swing's bar force and the hands'
largest distance from the bar; the release (arm angle, centre-of-mass position and velocity, the
hands' velocity); the flight (angular momentum about the centre of mass and its drift, the trunk's
turn, the apex, the smallest distance of a body point from the bar's vertical, the clearance above
the floor); the touch-down (velocities, kinetic energy before and after the impact, the impulse, the
plastic condition); the stance (the toe's contact force against its unilateral bound and friction
cone, on the saved grid).
"""
from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np

from ocframe import Solution, load_model

HERE = Path(__file__).resolve().parent
POINTS = ("hands", "shoulder", "hip", "knee", "toe")


def _trunk_angle(model, q):
    """Absolute angle of the trunk (shoulder -> hip), continuous: root_angle + shoulder (rad)."""
    return q[:, model.joint_names.index("root_angle")] + q[:, model.joint_names.index("shoulder")]


def _kinetic(model, q, qd):
    """Kinetic energy 1/2 q'^T M(q) q' of one state (arrays of one row), J."""
    return float(0.5 * qd[0] @ model.mass_matrix(q)[0] @ qd[0])


def figures(directory) -> dict:
    directory = Path(directory)
    sol = Solution.load(directory)
    model = load_model(HERE / "gymnast-flyaway.toml")
    names = [p.extra["phase"]["name"] for p in sol.phases]
    ph = dict(zip(names, sol.phases))
    weight = model.total_mass * model.gravity
    floor = float(sol.parameters.get("floor", -2.8))
    friction = float(sol.parameters.get("friction", 0.8))
    out = {"success": sol.success, "status": sol.status, "status_msg": sol.status_msg,
           "iterations": sol.iterations, "wall_time_s": sol.wall_time_s, "J": sol.objective,
           "costs": {k: v for k, v in sol.costs.items() if isinstance(v, (int, float))},
           "duration": sol.duration, "phases": {}}
    for name, p in ph.items():
        out["phases"][name] = {"duration": p.duration, "bounds": p.extra.get("duration_bounds"),
                               "J": p.objective, "start": p.extra["phase"]["start"]}

    # swing: the pin
    sw = ph["swing"]
    tr = sw.trajectory(np.asarray(sw.grid(), float))
    hands = model.point("hands", tr["q"])
    F = np.stack([tr["F_x_hands"], tr["F_y_hands"]], -1)
    out["swing"] = {"hands_off_bar_m": float(np.abs(hands).max()),
                    "bar_force_max_N": float(np.linalg.norm(F, axis=1).max()),
                    "bar_force_max_bw": float(np.linalg.norm(F, axis=1).max() / weight),
                    "bar_force_at_release_N": [float(v) for v in F[-1]]}

    # release = the end of the swing, the start of the flight
    end = sw.trajectory(np.array([sw.duration]))
    q, qd = end["q"], end["qd"]
    c, v = model.point("com", q, qd)
    _, vh = model.point("hands", q, qd)
    out["release"] = {"t": sw.duration, "root_angle_deg": math.degrees(q[0, 2]),
                      "posture_deg": {j: math.degrees(q[0, k]) for k, j in enumerate(model.joint_names) if k >= 3},
                      "com_m": c[0].tolist(), "com_velocity_m_s": v[0].tolist(),
                      "hands_velocity_m_s": vh[0].tolist(), "root_angle_rate": float(qd[0, 2])}

    # flight
    fl = ph["flight"]
    tf = np.asarray(fl.grid(), float)
    tr = fl.trajectory(tf)
    H = model.momentum(tr["q"], tr["qd"])[:, 2]
    c, v = model.point("com", tr["q"], tr["qd"])
    trunk = _trunk_angle(model, tr["q"])
    xs = np.stack([model.point(n, tr["q"])[:, 0] for n in POINTS])
    ys = np.stack([model.point(n, tr["q"])[:, 1] for n in POINTS])
    ia = model.joint_names.index("root_angle")
    knots = np.asarray(fl.knots, float)
    trk = fl.trajectory(knots)
    Hk = model.momentum(trk["q"], trk["qd"])[:, 2]
    out["flight"] = {
        "angular_momentum_mean": float(H.mean()),
        "angular_momentum_relative_drift": float((H.max() - H.min()) / np.abs(H).max()),
        "angular_momentum_relative_drift_element_ends": float((Hk.max() - Hk.min()) / np.abs(Hk).max()),
        "root_angle_turn_deg": math.degrees(tr["q"][-1, ia] - tr["q"][0, ia]),
        "trunk_turn_deg": math.degrees(trunk[-1] - trunk[0]),
        "trunk_release_deg": math.degrees(trunk[0]), "trunk_landing_deg": math.degrees(trunk[-1]),
        "com_apex_m": float(c[:, 1].max()), "com_apex_t": float(tf[np.argmax(c[:, 1])]),
        "com_travel_x_m": float(c[-1, 0] - c[0, 0]),
        "largest_x_of_body_m": float(xs.max()), "lowest_point_above_floor_m": float(ys.min() - floor),
        "deepest_hip_deg": math.degrees(tr["q"][:, model.joint_names.index("hip")].max()),
        "deepest_knee_deg": math.degrees(tr["q"][:, model.joint_names.index("knee")].min()),
    }
    d2 = xs ** 2 + ys ** 2  # distance of the joints and tips from the bar, after the hands have left
    after = tf > 0.1 * fl.duration
    out["flight"]["closest_to_bar_after_release_m"] = float(np.sqrt(d2[:, after].min()))

    # touch-down: the end of the flight and the start of the landing
    ld = ph["landing"]
    before = fl.trajectory(np.array([fl.duration]))
    after = ld.trajectory(np.array([0.0]))
    qb, vb, va = before["q"], before["qd"], after["qd"]
    _, vcb = model.point("com", qb, vb)
    _, vca = model.point("com", after["q"], va)
    _, vtb = model.point("toe", qb, vb)
    _, vta = model.point("toe", after["q"], va)
    lam = ld.extra["phase"].get("impulse", {})
    M = model.mass_matrix(qb)[0]
    J = model.point_jacobian("toe", qb)[0]
    L = np.array([lam.get("x_toe", 0.0), lam.get("y_toe", 0.0)])
    balance = M @ (va[0] - vb[0]) - J.T @ L
    toe = model.point("toe", qb)[0]
    com = model.point("com", qb)[0]
    out["touchdown"] = {
        "toe_m": toe.tolist(), "com_over_toe_m": float(com[0] - toe[0]), "com_height_m": float(com[1] - floor),
        "com_velocity_before_m_s": vcb[0].tolist(), "com_velocity_after_m_s": vca[0].tolist(),
        "toe_velocity_before_m_s": vtb[0].tolist(), "toe_velocity_after_m_s": vta[0].tolist(),
        "impulse_N_s": L.tolist(), "impulse_over_mass_m_s": (L / model.total_mass).tolist(),
        "impulse_friction_ratio": float(abs(L[0]) / L[1]) if L[1] > 0 else None,
        "momentum_balance_residual": float(np.abs(balance).max()),
        "posture_deg": {j: math.degrees(qb[0, k]) for k, j in enumerate(model.joint_names) if k >= 3},
        "trunk_deg": math.degrees(_trunk_angle(model, qb)[0]),
    }
    out["touchdown"]["kinetic_energy_before_J"] = _kinetic(model, qb, vb)
    out["touchdown"]["kinetic_energy_after_J"] = _kinetic(model, after["q"], va)

    # stance: the toe's force on the saved grid
    tl = np.asarray(ld.grid(), float)
    tr = ld.trajectory(tl)
    Fx, Fy = np.asarray(tr["F_x_toe"]), np.asarray(tr["F_y_toe"])
    toe = model.point("toe", tr["q"])
    out["stance"] = {"F_y_min_N": float(Fy.min()), "F_y_max_N": float(Fy.max()),
                     "F_y_max_bw": float(Fy.max() / weight),
                     "friction_margin_min_N": float((friction * Fy - np.abs(Fx)).min()),
                     "friction_ratio_max": float((np.abs(Fx) / np.maximum(Fy, 1e-9)).max()),
                     "toe_drift_m": float(np.abs(toe - toe[0]).max()),
                     "end_posture_deg": {j: math.degrees(tr["q"][-1, k]) for k, j in enumerate(model.joint_names) if k >= 3},
                     "end_kinetic_energy_J": _kinetic(model, tr["q"][-1:], tr["qd"][-1:]),
                     "hip_height_min_m": float(model.point("hip", tr["q"])[:, 1].min() - floor)}
    out["physics"] = {p.extra["phase"]["name"]: p.extra.get("physics") for p in sol.phases}
    return out


def _print(d, pre=""):
    for k, v in d.items():
        if isinstance(v, dict):
            print(f"{pre}{k}:")
            _print(v, pre + "  ")
        elif isinstance(v, float):
            print(f"{pre}{k}: {v:.6g}")
        elif isinstance(v, list) and v and all(isinstance(x, float) for x in v):
            print(f"{pre}{k}: [{', '.join(f'{x:.4g}' for x in v)}]")
        else:
            print(f"{pre}{k}: {v}")


if __name__ == "__main__":
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    r = figures(args[0] if args else "results/flyaway")
    if "--json" in sys.argv:
        print(json.dumps(r, indent=1, default=float))
    else:
        _print({k: v for k, v in r.items() if k != "physics"})
