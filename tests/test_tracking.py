"""The tracking criterion (plugins/ocframe_std/tracking.py): its interpolant, its recovery of a
known movement from a noisy record, and its refusals of bad records."""
import importlib.util
import io
import math
import re
from pathlib import Path

import numpy as np
import pyomo.environ as pyo
import pytest
import sympy as sp
from conftest import assert_build_refused

import ocframe
from ocframe import OcframeError
from ocframe.plugin import hinge_interpolant

ROOT = Path(__file__).resolve().parents[1]
HANDSTAND = ROOT / "examples" / "handstand"
DATA = ROOT / "tests" / "data"


def _record_module():
    spec = importlib.util.spec_from_file_location("tracking_record", HANDSTAND / "tracking_record.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_interpolant_is_linear_interpolation():
    rng = np.random.default_rng(3)
    times = np.concatenate([[0.0], np.sort(rng.uniform(0, 2, 30)), [2.0]])
    values = rng.normal(size=times.size)
    t = sp.Symbol("t")
    f = sp.lambdify(t, hinge_interpolant(t, times, values), "numpy")
    grid = np.linspace(0, 2, 1001)
    assert np.max(np.abs(f(grid) - np.interp(grid, times, values))) < 1e-10


def _pendulum_problem(tmp_path, csv_text, cost_extra=""):
    (tmp_path / "rec.csv").write_text(csv_text)
    p = tmp_path / "track.toml"
    p.write_text(f"""
model = "{(DATA / 'pendulum.toml').as_posix()}"
duration = 1.5
[parameterization]
plugin = "spline-c3"
N = 8
[cost]
plugin = "tracking"
file = "rec.csv"
{cost_extra}
[guess]
initial = [-1.5]
final = [-1.5]
""")
    return p


def _swing(t):
    return -math.pi / 2 + 1.2 * np.sin(math.pi * t / 1.5) ** 2


def test_tracks_a_point_position(tmp_path):
    """The pendulum's tip, recorded as x_tip, y_tip at an uneven sampling, gives back its angle."""
    t = np.sort(np.concatenate([[0.0, 1.5], np.random.default_rng(1).uniform(0, 1.5, 200)]))
    q = _swing(t)
    rows = "\n".join(f"{a:.9f},{math.cos(b):.9f},{math.sin(b):.9f}" for a, b in zip(t, q))
    sol = ocframe.solve(_pendulum_problem(tmp_path, "t,x_tip,y_tip\n" + rows + "\n"))
    assert sol.success
    grid = np.linspace(0, 1.5, 301)
    err = np.asarray(sol.trajectory(grid)["q"])[:, 0] - _swing(grid)
    assert np.sqrt(np.mean(err ** 2)) < 2e-3
    assert sol.costs["rms_x_tip"] < 2e-3 and sol.costs["rms_y_tip"] < 2e-3


def test_degrees_and_weights(tmp_path):
    t = np.linspace(0, 1.5, 151)
    rows = "\n".join(f"{a:.9f},{math.degrees(b):.9f}" for a, b in zip(t, _swing(t)))
    sol = ocframe.solve(_pendulum_problem(tmp_path, "t,q_swing\n" + rows + "\n",
                                          'unit = "deg"\nweights = { q_swing = 10.0 }'))
    assert sol.success
    grid = np.linspace(0, 1.5, 301)
    assert np.max(np.abs(np.asarray(sol.trajectory(grid)["q"])[:, 0] - _swing(grid))) < 5e-3


@pytest.mark.parametrize("csv_text, extra, words", [
    (None, 'file = "nowhere.csv"', ["nowhere.csv", "does not exist", "file ="]),
    ("t,q_elbow\n0,1\n1.5,1\n", "", ["rec.csv", "'q_elbow'", "names no joint", "q_<joint>", "swing"]),
    ("t,q_swing\n0,1\n1.0,1\n", "", ["rec.csv", "column 't'", "[0, 1] s", "horizon is [0, 1.5] s", "shift"]),
    ("t,q_swing\n-0.5,1\n1.5,1\n", "", ["rec.csv", "column 't'", "horizon", "shift"]),
    ("t,q_swing\n0,1\n0.7,abc\n1.5,1\n", "", ["rec.csv", "line 3", "column 'q_swing'", "'abc'", "number"]),
    ("t,q_swing\n0,1\n0.7,\n1.5,1\n", "", ["rec.csv", "line 3", "column 'q_swing'", "number"]),
    ("time,q_swing\n0,1\n1.5,1\n", "", ["rec.csv", "no time column 't'", 'time = "<column>"']),
    ("t,q_swing\n0,1\n1.5,1\n", 'columns = ["q_knee"]', ["rec.csv", "no column 'q_knee'", "columns"]),
    ("t,q_swing\n0,1\n1.5,1\n", "weights = { q_knee = 1.0 }", ["weights", "'q_knee'", "tracked column"]),
    ("t,q_swing\n0,1\n1.5,1\n", 'with = { alpha = 0.1 }', ["with", "plugin ="]),
])
def test_bad_records(tmp_path, csv_text, extra, words):
    p = _pendulum_problem(tmp_path, csv_text or "t,q_swing\n0,1\n1.5,1\n", extra)
    if extra.startswith("file"):
        p.write_text(p.read_text().replace('file = "rec.csv"\n', ""))
    assert_build_refused(p, words)


def test_record_file_is_what_its_script_makes():
    """The committed record is the script's: its committed truth sampled and noised as it says
    (the noise is NumPy's seeded generator, the same on every machine)."""
    mod = _record_module()
    truth = mod.truth()
    data = np.genfromtxt(HANDSTAND / "tracking-record.csv", delimiter=",", names=True)
    header, table = mod.record(truth)
    assert list(data.dtype.names) == header
    assert np.allclose(np.column_stack([data[n] for n in header]), table, rtol=0, atol=1e-6)
    # and the truth is a movement, smooth: per joint, the rms of its second differences is a
    # fraction of the noise's own (sqrt(6) sd, 0.021 rad), and the record departs from it by the noise
    rec = np.column_stack([data[f"q_{j}"] for j in truth.joint_names])
    rms = lambda a: np.sqrt(np.mean(a ** 2, axis=0))  # noqa: E731
    sd = math.radians(mod.NOISE_DEG)
    assert np.all(rms(np.diff(truth.q, 2, axis=0)) < 0.5 * math.sqrt(6) * sd)
    assert np.all(np.abs(rms(rec - truth.q) / sd - 1) < 0.1)


@pytest.fixture(scope="module")
def truth_and_tracked():
    mod = _record_module()
    tracked = ocframe.solve(HANDSTAND / "tracking.toml")
    return mod, mod.truth(), tracked


def test_tracking_recovers_the_movement_within_the_noise(truth_and_tracked):
    """Tracking the noisy record alone (weight = 0) gives back the optimum the record was made from:
    its joint angles within a fraction of the noise, not merely within the noise."""
    mod, truth, tracked = truth_and_tracked
    assert tracked.success
    grid = truth.t  # the truth's own samples: no interpolation error
    err = np.asarray(tracked.trajectory(grid)["q"]) - np.asarray(truth.trajectory(grid)["q"])
    rms = np.sqrt(np.mean(err ** 2, axis=0))
    sd = math.radians(mod.NOISE_DEG)
    assert np.all(rms < 0.5 * sd), np.degrees(rms)
    # and it fits the record to about the noise: neither overfitting it nor missing it
    assert 0.5 * sd < tracked.costs["track_rms"] < 1.2 * sd


def _alpha_module():
    spec = importlib.util.spec_from_file_location("tracking_alpha", HANDSTAND / "tracking_alpha.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _sweep(tmp_path, grid, continuation):
    from ocframe.sweep.runner import run_sweep

    text = (HANDSTAND / "tracking-sweep.toml").read_text()
    text = text.replace('problem = "tracking.toml"', f'problem = "{(HANDSTAND / "tracking.toml").as_posix()}"')
    text = re.sub(r"alpha = \[[^\]]*\]", "alpha = " + repr(grid), text)
    if not continuation:
        text = text.replace('[continuation]\nparameter = "alpha"\n', "")
    (tmp_path / "sweep.toml").write_text(text)
    out = tmp_path / "out"
    run_sweep(tmp_path / "sweep.toml", out, workers=1, stream=io.StringIO())
    return out


def test_alpha_of_the_record_is_recovered_among_its_neighbours(tmp_path):
    """The recipe of docs/tracking.md on the record made at alpha = 0.05: of 0.1, 0.05 and 0.02,
    0.05's optimum of J_track + weight J_mixed is the closest to the record."""
    rec = _record_module()
    rows = _alpha_module().distances(_sweep(tmp_path, [0.1, rec.ALPHA, 0.02], False),
                                     HANDSTAND / "tracking-record.csv")
    assert [r[0] for r in rows] == [0.02, rec.ALPHA, 0.1] and all(r[2] for r in rows)
    best = _alpha_module().closest(rows)
    assert best[0] == rec.ALPHA, rows


@pytest.mark.slow
def test_alpha_of_the_record_is_recovered_on_the_documented_grid(tmp_path):
    """The whole documented sweep (tracking-sweep.toml, 7 values of alpha from 1 to 0)."""
    import tomllib

    rec = _record_module()
    grid = tomllib.loads((HANDSTAND / "tracking-sweep.toml").read_text())["grid"]["alpha"]
    rows = _alpha_module().distances(_sweep(tmp_path, grid, True), HANDSTAND / "tracking-record.csv")
    assert len(rows) == len(grid) and all(r[2] for r in rows)
    assert _alpha_module().closest(rows)[0] == rec.ALPHA, rows


def _pendulum_guess_problem(tmp_path, csv_text):
    p = _pendulum_problem(tmp_path, "t,q_swing\n0,-1.5\n1.5,-1.5\n")
    (tmp_path / "start.csv").write_text(csv_text)
    p.write_text(p.read_text().replace("[guess]\ninitial = [-1.5]\nfinal = [-1.5]", '[guess]\nfrom = "start.csv"'))
    return p


def test_guess_from_a_recorded_movement(tmp_path):
    """[guess] from = a CSV (t, q_<joint>): the parameterization starts on that movement, its
    times scaled onto the horizon (here recorded over 3 s for a 1.5 s problem)."""
    t = np.linspace(0, 3.0, 121)
    rows = "\n".join(f"{a:.9f},{b:.9f}" for a, b in zip(t, _swing(t / 2)))
    built = ocframe.build(ocframe.load_problem(_pendulum_guess_problem(tmp_path, "t,q_swing\n" + rows + "\n")))
    tr = built.transcription
    q0 = np.array([pyo.value(tr.model.q[p, 0]) for p in range(len(tr.times))])
    assert np.max(np.abs(q0 - _swing(np.asarray(tr.times)))) < 1e-2


@pytest.mark.parametrize("csv_text, words", [
    ("t,q_elbow\n0,1\n1,1\n", ["start.csv", "no column 'q_swing'", "q_<joint>"]),
    ("t,q_swing\n0,1\n0,1\n", ["start.csv", "times must increase", "line 3"]),
    ("t,q_swing\n0,1\n1,nan\n", ["start.csv", "line 3", "column 'q_swing'", "finite"]),
    ("t,q_swing\n0,1\n", ["[guess] from", "start.csv", "1 data rows"]),
])
def test_guess_from_a_bad_csv(tmp_path, csv_text, words):
    with pytest.raises(OcframeError) as exc:
        ocframe.build(ocframe.load_problem(_pendulum_guess_problem(tmp_path, csv_text)))
    for w in words:
        assert w in str(exc.value), (w, str(exc.value))
