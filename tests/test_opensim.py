"""OpenSim motion files (.mot, .sto): read_opensim and read_record's dispatch (ocframe/problem/records.py),
the tracking criterion on a .mot record mapped onto the model's joints, the trajectory.sto that
Solution.save writes, and the refusals of bad files.

The format, as OpenSim's documentation describes it ("Storage (.sto) Files" and "Motion (.mot)
Files", opensimconfluence.atlassian.net/wiki/spaces/OpenSim/pages/53089996 and .../53089415):

    "There is only one format for the header of a .sto file and it is very simple, as shown below:
     Coordinates / nRows=153 / nColumns=24 / endheader
     The first line contains the name with which the .sto file will be referred to when it is loaded
     into OpenSim. The second line is nRows= followed by the number of rows of data in the .sto file.
     The third line is nColumns= followed by the number of columns of data in the .sto file
     (including the time column). The last line is endheader."
    "The first column of a .sto file must contain time"; "the time column is allowed to have
     non-uniform spacing".
    "As of version 2.3.2, the sto files have a header that includes: Version number (version=1);
     Whether angular data specified in the file are in radians or degrees (inDegrees=yes/no)."
    (.mot) "Note that extra lines containing newline characters or comments can be included before
     the endheader line".
"""
import math
from pathlib import Path

import numpy as np
import pytest
from conftest import assert_build_refused

import ocframe
from ocframe import OcframeError
from ocframe.problem.records import read_opensim, read_record
from ocframe.results.solution import write_sto

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "tests" / "data"
T = 1.5


def _swing(t):
    return -math.pi / 2 + 1.2 * np.sin(math.pi * t / T) ** 2


def _mot(path, times, columns, in_degrees="yes", name="Coordinates", extra_header=(), sep="\t"):
    """A motion file as OpenSim 4 writes one (IK's output): name, version, counts, inDegrees, a blank
    line and comments before endheader, the labels (time first), then rows."""
    head = [name, "version=1", f"nRows={len(times)}", f"nColumns={len(columns) + 1}", f"inDegrees={in_degrees}",
            "", "Units are S.I. units (second, meters, Newtons, ...)",
            "If the header above contains a line with 'inDegrees', this indicates whether rotational values "
            "are in degrees (yes) or radians (no).", "", *extra_header, "endheader",
            sep.join(["time", *columns])]
    rows = [sep.join(f"{v:.10f}" for v in [t, *(c[k] for c in columns.values())]) for k, t in enumerate(times)]
    path.write_text("\n".join(head + rows) + "\n")
    return path


def test_round_trip_of_a_motion_in_degrees(tmp_path):
    """A motion written in degrees (uneven times, an angle and a translation) reads back as written,
    by read_opensim and by read_record's dispatch on the suffix; the header says inDegrees."""
    t = np.sort(np.concatenate([[0.0, T], np.random.default_rng(4).uniform(0, T, 40)]))
    cols = {"knee_angle_r": np.degrees(_swing(t)), "pelvis_tx": 0.3 * t, "ankle_angle_r": 5 * np.cos(t)}
    path = _mot(tmp_path / "walk.mot", t, cols)
    times, data, header = read_opensim(path)
    assert np.allclose(times, t, rtol=0, atol=1e-9)
    assert list(data) == list(cols)
    for c in cols:
        assert np.allclose(data[c], cols[c], rtol=0, atol=1e-9), c
    assert header["inDegrees"] is True and header["name"] == "Coordinates" and header["version"] == "1"
    assert header["nRows"] == str(len(t)) and header["nColumns"] == "4"
    info = {}
    times2, data2 = read_record(path, columns=["pelvis_tx"], header=info)
    assert np.array_equal(times2, times) and list(data2) == ["pelvis_tx"]
    assert np.array_equal(data2["pelvis_tx"], data["pelvis_tx"]) and info["inDegrees"] is True
    # whitespace-separated tables (older SIMM files) read the same
    _, data3, _ = read_opensim(_mot(tmp_path / "spaces.sto", t, cols, sep="   "))
    assert all(np.array_equal(data3[c], data[c]) for c in cols)
    # and a .sto written by write_sto reads back as its radians
    back_t, back, h = read_opensim(write_sto(tmp_path / "w.sto", t, {"swing": _swing(t)}))
    assert h["inDegrees"] is False
    assert np.allclose(back_t, t, rtol=0, atol=1e-11) and np.allclose(back["swing"], _swing(t), rtol=0, atol=1e-11)


def test_written_sto_has_the_documented_header(tmp_path):
    """write_sto's header is the Storage format's: the name first, version=1, nRows= (the data
    rows), nColumns= (with the time column), inDegrees=no, endheader, then a labels line starting
    with time and tab-separated rows, times increasing (a repeated time, a phase boundary, once)."""
    t = np.array([0.0, 0.25, 0.5, 0.5, 1.0])
    q = np.array([[0.0, 1.0], [0.1, 1.1], [0.2, 1.2], [0.2, 1.2], [0.4, 1.4]])
    path = write_sto(tmp_path / "m.sto", t, {"root_x": q[:, 0], "knee": q[:, 1]}, name="jump")
    lines = path.read_text().splitlines()
    end = lines.index("endheader")
    assert lines[0] == "jump"
    assert set(lines[1:end]) == {"version=1", "nRows=4", "nColumns=3", "inDegrees=no"}
    assert lines[end + 1].split("\t") == ["time", "root_x", "knee"]
    rows = [[float(v) for v in line.split("\t")] for line in lines[end + 2:]]
    assert len(rows) == 4 and all(len(r) == 3 for r in rows)
    assert [r[0] for r in rows] == [0.0, 0.25, 0.5, 1.0]


def _problem(tmp_path, record, cost_extra=""):
    p = tmp_path / "track.toml"
    p.write_text(f"""
model = "{(DATA / 'pendulum.toml').as_posix()}"
duration = {T}
[parameterization]
plugin = "spline-c3"
N = 8
[cost]
plugin = "tracking"
file = "{record}"
{cost_extra}
[guess]
initial = [-1.5]
final = [-1.5]
""")
    return p


@pytest.fixture(scope="module")
def tracked(tmp_path_factory):
    """The pendulum tracking a .mot in degrees whose coordinate, pendulum_angle, is mapped onto its
    joint swing (another column of the file, not mapped, is not tracked)."""
    d = tmp_path_factory.mktemp("mot")
    t = np.linspace(0, T, 151)
    _mot(d / "rec.mot", t, {"pendulum_angle": np.degrees(_swing(t)), "hip_flexion_r": 40 + 0 * t})
    sol = ocframe.solve(_problem(d, "rec.mot", 'columns = { pendulum_angle = "swing" }'))
    return d, sol


def test_tracking_a_mot_recovers_the_motion(tracked):
    _, sol = tracked
    assert sol.success
    grid = np.linspace(0, T, 301)
    err = np.asarray(sol.trajectory(grid)["q"])[:, 0] - _swing(grid)
    assert np.max(np.abs(err)) < 5e-3  # radians: the degrees were converted
    assert sol.costs["rms_pendulum_angle"] < 2e-3


def test_save_writes_trajectory_sto(tracked, tmp_path):
    """Solution.save writes trajectory.sto beside trajectory.csv: its coordinates, in radians, on the
    same grid; and a saved trajectory.sto is a record that tracking takes as it is (its columns are
    the model's joints)."""
    d, sol = tracked
    out = sol.save(tmp_path / "out")
    csv = np.genfromtxt(out / "trajectory.csv", delimiter=",", names=True)
    t, data, header = read_opensim(out / "trajectory.sto")
    assert header["inDegrees"] is False and header["version"] == "1"
    assert list(data) == ["swing"]
    assert np.allclose(t, csv["t"], rtol=0, atol=1e-11)
    assert np.allclose(data["swing"], csv["q_swing"], rtol=0, atol=1e-11)
    built = ocframe.build(ocframe.load_problem(_problem(tmp_path, (out / "trajectory.sto").as_posix())))
    assert built is not None


HEADER = "Coordinates\nversion=1\nnRows=3\nnColumns=2\ninDegrees=no\nendheader\n"


@pytest.mark.parametrize("text, extra, words", [
    ("Coordinates\nversion=1\ninDegrees=no\ntime\tswing\n0\t1\n1.5\t1\n", "",
     ["rec.mot", "no 'endheader'", "inDegrees=yes|no"]),
    ("Coordinates\nversion=1\nnRows=2\nendheader\ntime\tswing\n0\t1\n1.5\t1\n", "",
     ["rec.mot", "no inDegrees= line", "inDegrees=yes or inDegrees=no"]),
    ("Coordinates\ninDegrees=maybe\nendheader\ntime\tswing\n0\t1\n1.5\t1\n", "", ["rec.mot", "inDegrees=maybe"]),
    (HEADER + "time\tswing\n0\t1\n0.7\tabc\n1.5\t1\n", "",
     ["rec.mot", "line 9", "column 'swing'", "'abc'", "number"]),
    (HEADER + "time\tswing\n0\t1\n0.7\t\n1.5\t1\n", "", ["rec.mot", "line 9", "column 'swing'", "number"]),
    (HEADER + "time\tswing\n0\t1\n0.7\n1.5\t1\n", "", ["rec.mot", "line 9", "1 values for 2 columns"]),
    (HEADER + "time\tknee_angle_r\n0\t1\n0.7\t1\n1.5\t1\n", 'columns = { hip_flexion_r = "swing" }',
     ["rec.mot", "no column 'hip_flexion_r'", "knee_angle_r", "columns"]),
    (HEADER + "time\tknee_angle_r\n0\t1\n0.7\t1\n1.5\t1\n", "",
     ["rec.mot", "'knee_angle_r' names no joint", "columns = { knee_angle_r = \"<joint>\" }"]),
    (HEADER + "time\tknee_angle_r\n0\t1\n0.7\t1\n1.5\t1\n", 'columns = { knee_angle_r = "knee" }',
     ["rec.mot", "'knee_angle_r' (mapped to 'knee') names no joint", "swing"]),
    (HEADER + "time\tswing\n0\t1\n0.7\t1\n1.5\t1\n", 'columns = { swing = 3 }', ["columns", "a table mapping"]),
    (HEADER + "time\tswing\n0\t1\n0.7\t1\n1.5\t1\n", 'unit = "deg"', ["unit", "rec.mot", "inDegrees=no"]),
    (HEADER.replace("nRows=3", "nRows=5") + "time\tswing\n0\t1\n0.7\t1\n1.5\t1\n", "",
     ["rec.mot", "nRows=5", "3 rows"]),
    (HEADER.replace("nColumns=2", "nColumns=3") + "time\tswing\n0\t1\n0.7\t1\n1.5\t1\n", "",
     ["rec.mot", "nColumns=3", "2 columns"]),
    (HEADER + "frame\tswing\n0\t1\n0.7\t1\n1.5\t1\n", "", ["rec.mot", "line 7", "'frame', not 'time'"]),
    (HEADER + "time\tswing\tswing\n0\t1\t1\n0.7\t1\t1\n1.5\t1\t1\n", "",
     ["rec.mot", "'swing' appears twice"]),
    (HEADER + "time\tswing\n0\t1\n0.7\t1\n0.7\t1\n", "", ["rec.mot", "times must increase", "line 10"]),
    (HEADER + "time\tswing\n0\t1\n0.7\t1\n1.0\t1\n", "", ["rec.mot", "column 'time'", "horizon is [0, 1.5] s"]),
    ("Coordinates\ninDegrees=no\nendheader\ntime\tswing\n0\t1\n", "", ["rec.mot", "1 data rows"]),
])
def test_bad_motion_files(tmp_path, text, extra, words):
    (tmp_path / "rec.mot").write_text(text)
    assert_build_refused(_problem(tmp_path, "rec.mot", extra), words)


def test_missing_motion_file(tmp_path):
    with pytest.raises(OcframeError) as exc:
        read_opensim(tmp_path / "nowhere.sto", who="tracking")
    assert str(exc.value).startswith("tracking: file ") and "nowhere.sto does not exist" in str(exc.value)
