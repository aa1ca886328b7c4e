"""The marker-tracking criterion (plugins/ocframe_std/markers.py): its C3D reader (units, the
plane's axes and signs, the window, missing samples) against numbers written with ezc3d, its
recovery of a known movement of a two-link arm from markers the test writes, and its refusals."""
import math
from pathlib import Path

import ezc3d
import numpy as np
import pyomo.environ as pyo
import pytest
from conftest import assert_build_refused
from hypothesis import given, settings
from hypothesis import strategies as st
from ocframe_std.markers import plane_axes, read_c3d, to_plane, window_frames

import ocframe
from ocframe import OcframeError

ROOT = Path(__file__).resolve().parents[1]

ARM = """
# A two-link arm hanging from a fixed pivot (q = 0 along +x), both joints driven.
name = "arm"
gravity = 9.81
[root]
link = "base"
position = [0.0, 0.0]
angle = 0.0
[[links]]
name = "base"
length = 0.1
mass = 1.0
com = 0.05
inertia = 0.001
[[links]]
name = "upper"
parent = "base"
joint = "shoulder"
at = 0.0
length = 1.0
mass = 1.0
com = 0.5
inertia = 0.0833333333333333
[[links]]
name = "lower"
parent = "upper"
joint = "elbow"
length = 0.8
mass = 1.0
com = 0.4
inertia = 0.05
[points]
hand = { link = "lower", at = 0.8 }
"""

RATE = 100.0
T = 1.0
T0 = 0.5  # the window's start in the file's time: the file spans [0, 2] s


def write_c3d(path, labels, xyz, *, rate=RATE, unit="mm", residual_negative=None):
    """A C3D file of markers ``xyz`` (frames, markers, 3) in ``unit``, the samples of
    ``residual_negative`` (frames, markers) flagged lost by a residual of -1."""
    c3d = ezc3d.c3d()
    c3d["parameters"]["POINT"]["RATE"]["value"] = [rate]
    c3d["parameters"]["POINT"]["LABELS"]["value"] = tuple(labels)
    c3d.add_parameter("POINT", "UNITS", unit)
    pts = np.ones((4, len(labels), xyz.shape[0]))
    pts[:3] = np.transpose(xyz, (2, 1, 0))
    c3d["data"]["points"] = pts
    res = np.zeros((1, len(labels), xyz.shape[0]))
    if residual_negative is not None:
        res[0][np.asarray(residual_negative).T] = -1.0
    c3d["data"]["meta_points"]["residuals"] = res
    c3d.write(str(path))
    return path


def known_q(t):
    """The arm's known movement on the problem's horizon [0, T] (radians)."""
    s = np.sin(math.pi * np.asarray(t) / T) ** 2
    return np.stack([-math.pi / 2 + 0.8 * s, 0.3 + 0.9 * s - 0.4 * np.asarray(t)], axis=-1)


def arm_points(q):
    """Elbow and hand of the arm by its forward kinematics written out (relative joint angles)."""
    a, b = q[..., 0], q[..., 0] + q[..., 1]
    elbow = np.stack([np.cos(a), np.sin(a)], axis=-1)
    hand = elbow + 0.8 * np.stack([np.cos(b), np.sin(b)], axis=-1)
    return elbow, hand


def trial(missing=()):
    """Frames over [0, 2] s: the known movement inside the window [T0, T0 + T], in the lab's plane
    (y horizontal, z vertical, 1.2 m above the model's origin at lab y = -0.3) in mm, a third axis of
    noise; outside the window the markers are far off, so that a wrong window cannot be tracked.
    ``missing``: (frame, marker) samples written as NaN."""
    times = np.arange(0, 201) / RATE
    q = known_q(np.clip(times - T0, 0, T))
    elbow, hand = arm_points(q)
    plane = np.stack([elbow, hand], axis=1)  # (frames, markers, 2) in the model's x, y
    outside = (times < T0 - 1e-9) | (times > T0 + T + 1e-9)
    plane[outside] += 2.0
    xyz = np.empty(plane.shape[:2] + (3,))
    xyz[..., 0] = 0.25 + np.random.default_rng(0).normal(0, 0.05, plane.shape[:2])  # the dropped axis
    xyz[..., 1] = plane[..., 0] - 0.3
    xyz[..., 2] = plane[..., 1] + 1.2
    for frame, marker in missing:
        xyz[frame, marker] = np.nan
    return times, xyz * 1000.0


def arm_problem(tmp_path, c3d_name="trial.c3d", *, window="[0.5, 1.5]"):
    (tmp_path / "arm.toml").write_text(ARM)
    p = tmp_path / "markers.toml"
    p.write_text(f"""
model = "arm.toml"
duration = {T}
[parameterization]
plugin = "spline-c3"
N = 8
[cost]
plugin = "marker-tracking"
file = "{c3d_name}"
markers = {{ ELB = "distal:upper", WRI = "hand" }}
plane = ["y", "z"]
window = {window}
offset = [-0.3, 1.2]
[guess]
initial = [-1.5, 0.3]
final = [-1.5, 0.0]
""")
    return p


# -- the reader ---------------------------------------------------------------------------------

def test_reader_units_times_and_missing(tmp_path):
    xyz = np.arange(5 * 2 * 3, dtype=float).reshape(5, 2, 3) * 10.0 + 1.0  # mm
    lost = np.zeros((5, 2), bool)
    lost[3, 0] = True
    xyz_nan = xyz.copy()
    xyz_nan[1, 1, 2] = np.nan  # one coordinate NaN: the whole sample is missing
    times, labels, pos, unit = read_c3d(write_c3d(tmp_path / "a.c3d", ["A", "B"], xyz_nan, rate=50.0,
                                                  residual_negative=lost))
    assert labels == ["A", "B"] and unit == "mm"
    assert np.allclose(times, np.arange(5) / 50.0)
    seen = np.ones((5, 2), bool)
    seen[3, 0] = seen[1, 1] = False
    assert np.array_equal(~np.isnan(pos).any(axis=-1), seen)
    assert np.isnan(pos[~seen]).all()
    assert np.allclose(pos[seen], xyz[seen] / 1000.0, rtol=1e-6, atol=0)


@pytest.mark.parametrize("unit, factor", [("m", 1.0), ("cm", 0.01), ("mm", 0.001)])
def test_reader_unit_from_the_file_and_the_option(tmp_path, unit, factor):
    xyz = np.array([[[1.0, 2.0, 3.0]], [[4.0, 5.0, 6.0]]])
    path = write_c3d(tmp_path / "u.c3d", ["P"], xyz, unit=unit)
    assert np.allclose(read_c3d(path)[2], xyz * factor)
    # the option speaks for a file whose POINT:UNITS is wrong
    assert np.allclose(read_c3d(path, units="m")[2], xyz)


def test_reader_plane_mapping_of_a_file(tmp_path):
    xyz = np.array([[[1.0, 2.0, 3.0]], [[4.0, 5.0, 6.0]]])
    pos = read_c3d(write_c3d(tmp_path / "p.c3d", ["P"], xyz, unit="m"))[2]
    assert np.allclose(to_plane(pos, plane_axes(["-x", "z"])), [[[-1.0, 3.0]], [[-4.0, 6.0]]])
    assert np.allclose(to_plane(pos, plane_axes(["Y", "+x"])), [[[2.0, 1.0]], [[5.0, 4.0]]])


def test_reader_more_than_255_markers(tmp_path):
    """A file of 300 markers: ezc3d writes labels 256 on in POINT:LABELS2; all are read, in order."""
    labels = [f"M{k}" for k in range(300)]
    xyz = np.random.default_rng(1).normal(size=(3, 300, 3))
    _, read, pos, _ = read_c3d(write_c3d(tmp_path / "big.c3d", labels, xyz, unit="m"))
    assert read == labels and np.allclose(pos, xyz, rtol=0, atol=1e-6)


AXIS = st.sampled_from(["x", "y", "z"])
SIGN = st.sampled_from(["", "+", "-"])


@given(a=AXIS, b=AXIS, sa=SIGN, sb=SIGN,
       xy=st.tuples(st.floats(-1e3, 1e3), st.floats(-1e3, 1e3), st.floats(-1e3, 1e3)))
@settings(max_examples=200, deadline=None)
def test_plane_round_trip(a, b, sa, sb, xy):
    """A point of the model's plane put into the lab along any two signed axes (the third axis
    anything) comes back as it was; the same axis twice is refused."""
    axes = plane_axes([sa + a, sb + b])
    if a == b:
        assert axes is None
        return
    lab = np.full(3, xy[2])
    lab["xyz".index(a)] = -xy[0] if sa == "-" else xy[0]
    lab["xyz".index(b)] = -xy[1] if sb == "-" else xy[1]
    assert np.array_equal(to_plane(lab, axes), [xy[0], xy[1]])


@pytest.mark.parametrize("plane", [["x"], ["x", "y", "z"], ["x", "w"], ["z", "-z"], ["x", 1], "xz", ["--x", "y"]])
def test_plane_refused(plane):
    assert plane_axes(plane) is None


def test_window_frames():
    times = np.arange(0, 11) / 10.0  # 0, 0.1, ..., 1.0
    t0, frames = window_frames(times, [0.2, 0.5], 0.3)
    assert t0 == 0.2 and np.allclose(times[frames], [0.2, 0.3, 0.4, 0.5])
    # edges between frames: a frame either side, so the interpolation covers the window
    t0, frames = window_frames(times, [0.25, 0.55], 0.3)
    assert np.allclose(times[frames], [0.2, 0.3, 0.4, 0.5, 0.6])
    assert np.allclose(times[window_frames(times, None, 1.0)[1]], times)


# -- the recovery -------------------------------------------------------------------------------

MISSING = [(60, 0), (61, 0), (62, 0), (75, 1), (90, 0), (90, 1), (120, 1), (121, 1)]


def test_recovers_the_movement_with_missing_samples(tmp_path):
    """The markers of a known movement, some samples NaN and some flagged lost by their residual,
    give the movement back; nothing missing reaches the NLP (its objective is finite), and the
    report's distances are those of the recovered movement."""
    times, xyz = trial(MISSING)
    lost = np.zeros(xyz.shape[:2], bool)
    lost[100, 0] = lost[140, 1] = True  # residual < 0, coordinates left as they were
    write_c3d(tmp_path / "trial.c3d", ["ELB", "WRI"], xyz, residual_negative=lost)
    problem = ocframe.load_problem(arm_problem(tmp_path))
    built = ocframe.build(problem)
    objective = next(built.transcription.model.component_objects(pyo.Objective, active=True))
    assert math.isfinite(pyo.value(objective))
    sol = ocframe.solve(arm_problem(tmp_path))
    assert sol.success
    grid = np.linspace(0, T, 201)
    err = np.asarray(sol.trajectory(grid)["q"]) - known_q(grid)
    assert np.sqrt(np.mean(err ** 2)) < 3e-3 and np.max(np.abs(err)) < 1e-2, np.abs(err).max(axis=0)
    assert sol.costs["marker_rms"] < 2e-3 and sol.costs["rms_WRI"] < 2e-3
    # J_markers is the mean squared distance: its root is the rms the report measures apart, by
    # numpy on the saved grid
    assert math.sqrt(sol.costs["J_markers"]) == pytest.approx(sol.costs["marker_rms"], rel=0.2)


def test_a_missing_sample_carries_no_cost(tmp_path):
    """Markers wrong by 0.5 m in a run of samples: tracked, the wrong samples pull the arm away;
    the same samples missing, the arm follows the right ones as if they had never been recorded."""
    wrong = range(80, 100)
    times, xyz = trial()
    bad = xyz.copy()
    bad[list(wrong), 1, 2] += 500.0
    write_c3d(tmp_path / "bad.c3d", ["ELB", "WRI"], bad)
    write_c3d(tmp_path / "lost.c3d", ["ELB", "WRI"], bad,
              residual_negative=np.isin(np.arange(len(times)), list(wrong))[:, None] & np.array([False, True]))
    grid = np.linspace(0, T, 201)

    def err(name):
        sol = ocframe.solve(arm_problem(tmp_path, name))
        assert sol.success
        return np.max(np.abs(np.asarray(sol.trajectory(grid)["q"]) - known_q(grid)))

    assert err("bad.c3d") > 0.05
    assert err("lost.c3d") < 2e-2


# -- the refusals -------------------------------------------------------------------------------

@pytest.mark.parametrize("extra, window, words", [
    ('file = "nowhere.c3d"', "[0.5, 1.5]", ["nowhere.c3d", "does not exist", "file ="]),
    ('markers = { ELB = "distal:upper", RTOE = "hand" }', "[0.5, 1.5]",
     ["'markers'", "no marker 'RTOE'", "ELB, WRI"]),
    ('markers = { ELB = "toe" }', "[0.5, 1.5]", ["'markers.ELB'", "unknown point 'toe'", "hand", "com"]),
    ('plane = ["y", "y"]', "[0.5, 1.5]", ["'plane'", "two different C3D axes", '"-x"']),
    ('plane = ["y", "up"]', "[0.5, 1.5]", ["'plane'", "['y', 'up']"]),
    ("", "[1.5, 2.5]", ["'window'", "[1.5, 2.5] s", "time range [0, 2] s"]),
    ("", "[0.5, 1.0]", ["'window'", "lasts 0.5 s", "duration is 1 s", "window = [0.5, 1.5]"]),
    ("weights = { HEAD = 1.0 }", "[0.5, 1.5]", ["'weights'", "'HEAD'", "tracked marker"]),
    ("offset = [1.0, 2.0, 3.0]", "[0.5, 1.5]", ["'offset'", "[x, y]"]),
    ('with = { plugin = "marker-tracking" }', "[0.5, 1.5]", ["'with'", "composed with itself"]),
])
def test_refusals(tmp_path, extra, window, words):
    write_c3d(tmp_path / "trial.c3d", ["ELB", "WRI"], trial()[1])
    p = arm_problem(tmp_path, window=window)
    text = p.read_text()
    for line in extra.splitlines():  # an option given replaces the problem's own
        key = line.split(" =")[0]
        text = "\n".join(x for x in text.splitlines() if not x.startswith(key + " =")) + "\n"
        text = text.replace("[guess]", line + "\n[guess]")
    p.write_text(text)
    assert_build_refused(p, words)


def test_refuses_a_file_that_is_not_c3d(tmp_path):
    (tmp_path / "trial.c3d").write_text("not a c3d\n")
    with pytest.raises(OcframeError, match=r"trial\.c3d is not a C3D file"):
        ocframe.build(ocframe.load_problem(arm_problem(tmp_path)))


# -- the handstand example (examples/handstand/markers.toml, docs/tracking.md) --------------------

HANDSTAND = ROOT / "examples" / "handstand"


@pytest.fixture
def markers_c3d(monkeypatch):
    monkeypatch.syspath_prepend(str(HANDSTAND))  # the script imports tracking_record beside it
    import markers_c3d

    return markers_c3d


def test_example_trial_is_what_its_script_makes(markers_c3d):
    """The committed markers.c3d is the script's trial of the committed truth; its markers lie on the
    model's points of that truth (within the noise), mapped by markers.toml's plane and offset."""
    import tomllib

    times, labels, lab, lost = markers_c3d.trial(markers_c3d.truth())
    t, file_labels, pos, unit = read_c3d(HANDSTAND / "markers.c3d")
    assert file_labels == labels and unit == "mm" and np.allclose(t, times)
    missing = lost | np.isnan(lab).any(axis=-1)
    assert np.array_equal(np.isnan(pos).any(axis=-1), missing) and missing.sum() == 11 + 6
    assert np.allclose(pos[~missing], lab[~missing] / 1000.0, rtol=0, atol=1e-6)
    cost = tomllib.loads((HANDSTAND / "markers.toml").read_text())["cost"]
    assert cost["markers"] == markers_c3d.MARKERS
    xy = to_plane(pos, plane_axes(cost["plane"])) - np.asarray(cost["offset"])
    truth = markers_c3d.truth()
    k = np.flatnonzero(np.isclose(times, cost["window"][0]))[0] + np.arange(len(truth.t))
    model = ocframe.load_model(HANDSTAND / "gymnast.toml")
    for m, point in cost["markers"].items():
        d = xy[k, labels.index(m)] - model.point(point, truth.q)
        seen = ~np.isnan(d[:, 0])
        assert np.sqrt(np.mean(d[seen] ** 2)) < 2e-3 and np.max(np.abs(d[seen])) < 5e-3  # noise sd 1 mm


@pytest.mark.slow
def test_example_recovers_the_handstand(markers_c3d):
    """markers.toml (nine markers, 1 mm noise, gaps) gives back the optimum the trial was made from:
    every joint within 0.5 deg rms (the documented figures), the markers fitted to about the noise."""
    sol = ocframe.solve(HANDSTAND / "markers.toml")
    assert sol.success
    truth = markers_c3d.truth()
    err = np.asarray(sol.trajectory(truth.t)["q"]) - truth.q
    assert np.all(np.degrees(np.sqrt(np.mean(err ** 2, axis=0))) < 0.5), np.degrees(err).std(axis=0)
    assert 0.5e-3 < sol.costs["marker_rms"] < 1.5e-3


def test_refuses_an_unknown_unit(tmp_path):
    write_c3d(tmp_path / "trial.c3d", ["ELB", "WRI"], trial()[1], unit="in")
    with pytest.raises(OcframeError) as exc:
        ocframe.build(ocframe.load_problem(arm_problem(tmp_path)))
    for w in ["trial.c3d", "POINT:UNITS is 'in'", 'units = "mm"']:
        assert w in str(exc.value), (w, str(exc.value))
    # the option speaks for the file
    p = arm_problem(tmp_path)
    p.write_text(p.read_text().replace("[guess]", 'units = "mm"\n[guess]'))
    ocframe.build(ocframe.load_problem(p))


def test_with_another_cost(tmp_path):
    """with = another cost: J = J_markers + with_weight * J_other, both reported."""
    write_c3d(tmp_path / "trial.c3d", ["ELB", "WRI"], trial()[1])
    p = arm_problem(tmp_path)
    p.write_text(p.read_text().replace("[guess]", 'with = { plugin = "sthenic", weights = [1.0, 1.0] }\n'
                                                  "with_weight = 1e-6\n[guess]"))
    sol = ocframe.solve(p)
    assert sol.success
    assert sol.costs["J"] == pytest.approx(sol.costs["J_markers"] + 1e-6 * sol.costs["J_s"], rel=1e-9)
    assert sol.costs["J_s"] > 0 and sol.costs["marker_rms"] < 1e-2
