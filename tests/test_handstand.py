"""The handstand reference example, solved from the files in examples/handstand/ on their defaults
(dense mode) at N = 5, checked against the spec's boundary conditions and the reported numbers."""
import json
import math
import tomllib
from pathlib import Path

import numpy as np
import pytest

from ocframe import Solution, load_model, load_problem, solve

HERE = Path(__file__).resolve().parent.parent / "examples" / "handstand"
Q_T = np.radians([87.0, 0.0, 0.0, 0.0, 0.0, 30.0, 0.0, 0.0, 30.0])


@pytest.fixture(scope="module")
def free5(tmp_path_factory):
    sol = solve(HERE / "free.toml", overrides={"alpha": 1.0, "N": 5})
    out = tmp_path_factory.mktemp("free5")
    sol.save(out)
    return sol, out


def test_small_grid_point_meets_the_boundary_conditions(free5):
    sol, _ = free5
    assert sol.success, sol.status_msg
    model = load_model(HERE / "gymnast.toml")
    tr = sol.trajectory(np.array([0.0, 1.0]))
    pos, vel = model.point("A6", tr["q"][0], tr["qd"][0])
    assert abs(pos[1]) < 1e-6  # y_A6(0) = 0
    assert np.all(np.abs(vel) < 1e-6)  # v_A6(0) = 0
    assert np.all(np.abs(tr["q"][1] - Q_T) < 1e-6)  # q(T) = q_T
    assert np.all(np.abs(tr["qd"][1]) < 1e-6)  # q'(T) = 0
    assert np.all(np.abs(tr["qdd"][1]) < 1e-6)  # q''(T) = 0 (spec's static balance)
    # Safeguard: the whole-body centre of mass at or behind the wrist at t = 0.
    assert model.point("com", tr["q"][0])[0] <= 1e-6


def test_saved_files_follow_the_spec(free5):
    sol, out = free5
    d = json.loads((out / "solution.json").read_text())
    for key in ("status", "success", "iterations", "wall_time_s", "cpu_time_s", "parameters", "J", "J_s", "J_e",
                "foot_hand_distance", "initial_kinetic_energy"):
        assert key in d, key
    assert d["parameters"]["alpha"] == 1.0 and d["parameters"]["N"] == 5
    header = (out / "trajectory.csv").read_text().splitlines()[0].split(",")
    joints = load_model(HERE / "gymnast.toml").joint_names
    for prefix in ("q", "qd", "qdd", "tau"):
        assert all(f"{prefix}_{j}" in header for j in joints)
    assert {"N_O1", "N_A0", "T_x"} <= set(header)
    rows = (out / "trajectory.csv").read_text().splitlines()[1:]
    assert len(rows) >= 50 * 5
    # CPU time beside the wall time: the dense solve's total counts its knots-mode start's, and a
    # loaded solution reads it back.
    back = Solution.load(out)
    assert 0 < d["dense_start"]["cpu_time_s"] < d["cpu_time_s"]
    assert back.cpu_time_s == d["cpu_time_s"]
    # The reported initial kinetic energy is the model's, at the saved initial state.
    tr = back.trajectory()
    ke = load_model(HERE / "gymnast.toml").energy(tr["q"][0], tr["qd"][0])[0]
    assert math.isclose(ke, d["initial_kinetic_energy"], rel_tol=1e-6)
    assert math.isclose(d["foot_hand_distance"], abs(load_model(HERE / "gymnast.toml").point("A6", tr["q"][0])[0]),
                        rel_tol=1e-6)


def test_contact_forces_from_the_wrench_match_the_spec(free5):
    """N_O1 + N_A0 = sum m (a_y + g) and 0.093 N_A0 = moment about O1, at every saved sample."""
    sol, _ = free5
    tr = sol.trajectory()
    fx, fy, mz = np.asarray(tr["wrench"]).T
    assert np.allclose(tr["N_O1"] + tr["N_A0"], fy)
    assert np.allclose(0.093 * tr["N_A0"], mz)
    assert np.allclose(tr["T_x"], fx)


def test_constrained_variant_file_extends_the_free_one():
    p = load_problem(HERE / "constrained.toml")
    assert p.parameters["alpha"] == 0.01 and p.parameters["N"] == 20
    # Dense mode by default (the main command's answer holds between the knots); the paper's
    # tables keep its own knots-mode setting.
    assert p.parameters["mode"] == "dense" and p.parameterization.options["mode"] == "dense"
    for table in ("table2.toml", "table3.toml"):
        assert tomllib.loads((HERE / table).read_text())["set"]["mode"] == "knots"
    plugins = [c.plugin for c in p.constraints]
    assert plugins.count("joint-range") == 2 and "unilateral-contact" in plugins
    off = load_problem(HERE / "free.toml", {"safeguards": False})
    assert "ground-clearance" not in [c.plugin for c in off.constraints]
