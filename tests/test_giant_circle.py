"""The giant circle on the high bar (examples/giant-circle): a floating-root 3-link gymnast held on
the bar by the contact plugin, with a passive grip. A small version (N = 15 elements) of giant.toml."""
from pathlib import Path

import numpy as np
import pytest

from ocframe import load_model, solve

HERE = Path(__file__).resolve().parent.parent / "examples" / "giant-circle"
N = 15


@pytest.fixture(scope="module")
def model():
    return load_model(HERE / "gymnast3.toml")


@pytest.fixture(scope="module")
def sol():
    # Hermite-Simpson on a fixed mesh: the test below finds its collocation points on the grid.
    return solve(HERE / "giant.toml", overrides={"N": N, "scheme": "hermite-simpson", "residual_tol": "off"})


def test_lumped_model(model):
    assert list(model.joint_names) == ["root_x", "root_y", "root_angle", "shoulder", "hip"]
    # hand + forearm + arm (both arms) + trunk + both legs of the handstand gymnast
    assert model.total_mass == pytest.approx(0.408 + 3.808 + 2.176 + 39.30 + 2 * (6.800 + 3.162 + 0.986))


def test_solves_and_turns_once(sol):
    assert sol.status == 0, sol.message
    tr = sol.trajectory(np.array([0.0, sol.duration]))
    j = sol.joint_names.index("root_angle")
    assert tr["q"][0, j] == pytest.approx(np.pi / 2, abs=1e-7)
    assert tr["q"][1, j] - tr["q"][0, j] == pytest.approx(-2 * np.pi, abs=1e-7)  # one turn, clockwise
    for k in ("shoulder", "hip"):  # straight handstand at both ends
        assert abs(tr["q"][:, sol.joint_names.index(k)]).max() < 1e-7
    assert abs(tr["qd"]).max() < 1e-7  # rest at both ends
    # the hands stay on the bar
    full = sol.trajectory()
    assert abs(full["q"][:, :2]).max() < 1e-7


def test_grip_has_no_torque(sol):
    assert sol.actuated_names == ["shoulder", "hip"]
    assert np.asarray(sol.trajectory()["tau"]).shape[1] == 2


def test_bar_force_is_newtons_law(sol, model):
    """At the collocation points (element ends and midpoints: every 25th point of the saved grid of
    50 points per element) the bar force equals total mass * (CoM acceleration + g)."""
    tr = sol.trajectory()
    t = np.asarray(tr["t"])
    h = sol.duration / N
    at = np.isclose(np.mod(t + 1e-12, h / 2), 0.0, atol=1e-9) | np.isclose(t, sol.duration)
    assert at.sum() == 2 * N + 1
    q, qd, qdd = (np.asarray(tr[k])[at] for k in ("q", "qd", "qdd"))
    _, _, a_com = model.point("com", q, qd, qdd)
    newton = model.total_mass * (a_com + np.array([0.0, model.gravity]))
    F = np.stack([np.asarray(tr["F_x_hands"])[at], np.asarray(tr["F_y_hands"])[at]], axis=-1)
    weight = model.total_mass * model.gravity
    assert abs(F - newton).max() < 1e-5 * weight
    assert abs(F).max() > 1.5 * weight  # the swing through the bottom loads the bar


def test_physics_report(sol):
    r = sol.extra["physics"]["eom_residual"]
    assert np.isfinite(r["max"]) and np.isfinite(r["relative"])
    assert set(r["per_coordinate"]) == {"root_x", "root_y", "root_angle", "shoulder", "hip"}
