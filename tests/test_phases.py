"""Multi-phase problems (ocframe.solver.phases): cutting a problem into phases changes nothing, an impact
obeys the impulse-momentum balance, results save and load per phase, bad input is refused."""
from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ocframe import OcframeError, Solution, load_model, load_problem, solve

DATA = Path(__file__).resolve().parent / "data"
DI = DATA / "double_integrator_phases.toml"
ROD = DATA / "rod_impact.toml"


@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(t1=st.floats(0.05, 0.95), n1=st.integers(1, 4), n2=st.integers(1, 4))
def test_cutting_the_double_integrator_anywhere_keeps_its_optimum(t1, n1, n2):
    """J = 6 (u = 6 - 12 t) whatever the cut and the elements of each phase; the second phase's free
    duration makes up the fixed total of 1 s."""
    sol = solve(DI, overrides={"t1": t1, "N1": n1, "N2": n2})
    assert sol.success
    assert sol.objective == pytest.approx(6.0, rel=1e-6)
    assert [p.duration for p in sol.phases] == pytest.approx([t1, 1.0 - t1], rel=1e-7)
    tr = sol.trajectory(np.linspace(0.0, 1.0, 41))
    assert np.asarray(tr["tau"])[:, 0] == pytest.approx(6.0 - 12.0 * tr["t"], abs=1e-5)


PENDULUM_PHASES = """
model = "{model}"
[parameters]
t1 = 0.5
[parameterization]
plugin = "collocation"
N = 4
[cost]
plugin = "sthenic"
weights = 1.0
[[phases]]
name = "down"
duration = "$t1"
guess = {{ initial = [-1.5707963267948966], final = [{mid}] }}
[[phases.constraints]]
plugin = "initial-state"
q = -1.5707963267948966
qd = 0.0
[[phases]]
name = "up"
duration = {rest}
guess = {{ initial = [{mid}], final = [1.5707963267948966] }}
[[phases.constraints]]
plugin = "final-state"
q = 1.5707963267948966
qd = 0.0
"""


@settings(max_examples=5, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                  HealthCheck.function_scoped_fixture])
@given(t1=st.floats(0.15, 1.35))
def test_cutting_the_pendulum_swing_up_keeps_its_optimum(tmp_path, t1):
    """The pendulum swing-up (T = 1.5 s) cut at t1 into 4 + 4 elements against the same problem in
    one phase on the same 8 elements (the cut a node of its mesh): the same optimum."""
    T = 1.5
    mid = -np.pi / 2 + np.pi * t1 / T
    phased = tmp_path / "phased.toml"
    phased.write_text(PENDULUM_PHASES.format(model=DATA / "pendulum.toml", mid=mid, rest=T - t1))
    one = tmp_path / "one.toml"
    mesh = np.concatenate([np.linspace(0, t1, 5), np.linspace(t1, T, 5)[1:]]) / T
    one.write_text(f'extends = "{DATA / "pendulum_swingup.toml"}"\nmodel = "{DATA / "pendulum.toml"}"\n'
                   f'[parameterization]\nplugin = "collocation"\nN = 8\nmesh = {mesh.tolist()}\n')
    a = solve(phased, overrides={"t1": float(t1)})
    b = solve(one)
    assert a.success and b.success
    assert a.objective == pytest.approx(b.objective, rel=1e-6)
    t = np.linspace(0, T, 31)
    assert np.asarray(a.trajectory(t)["q"]) == pytest.approx(np.asarray(b.trajectory(t)["q"]), abs=1e-5)


@pytest.fixture(scope="module")
def rod():
    return solve(ROD)


def test_impact_obeys_the_impulse_momentum_balance(rod, tmp_path):
    """At the impact, q is continuous, M(q) (q'+ - q'-) = J_end(q)^T Lambda and the point that hits
    the floor is at rest just after (plastic); the impulse pushes (Lambda_y >= 0) within the
    friction cone (f = 1). Checked on the live solution and on the saved files."""
    assert rod.success
    model = load_model(DATA / "free_pendulum.toml")
    rod.save(tmp_path / "rod")
    for sol in (rod, Solution.load(tmp_path / "rod")):
        fall, stick = sol.phases
        before = fall.trajectory(np.array([fall.duration]))
        after = stick.trajectory(np.array([0.0]))
        q = np.asarray(before["q"])[0]
        assert np.asarray(after["q"])[0] == pytest.approx(q, abs=1e-9)
        jump = np.asarray(after["qd"])[0] - np.asarray(before["qd"])[0]
        impulse = stick.extra["phase"]["impulse"]
        lam = np.array([impulse["x_end"], impulse["y_end"]])
        J = model.point_jacobian("end", q)
        lhs, rhs = model.mass_matrix(q) @ jump, J.T @ lam
        assert np.abs(jump).max() > 0.5  # a real impact, not a continuous touch-down
        assert lhs == pytest.approx(rhs, abs=1e-6 * max(1.0, np.abs(lhs).max()))
        assert J @ np.asarray(after["qd"])[0] == pytest.approx(np.zeros(2), abs=1e-7)
        assert model.point("end", q)[1] == pytest.approx(0.0, abs=1e-8)  # on the floor
        assert lam[1] > 0 and abs(lam[0]) <= lam[1] * (1 + 1e-6)


def test_results_per_phase_and_whole(rod, tmp_path):
    out = rod.save(tmp_path / "rod")
    d = json.loads((out / "solution.json").read_text())
    names = [p["phase"]["name"] for p in d["phases"]]
    assert names == ["fall", "stick"]
    assert d["duration"] == pytest.approx(sum(p["duration"] for p in d["phases"]))
    assert d["J"] == pytest.approx(sum(p["J"] for p in d["phases"]), rel=1e-9)
    assert d["phases"][0]["duration_bounds"] == [0.1, 1.0]
    assert all("physics" in p and "violations" in p for p in d["phases"])
    assert d["status_code"] == 0 and "stick.c1_contact.friction" in d["violations"]
    with open(out / "trajectory.csv") as f:
        rows = list(csv.DictReader(f))
    phase = np.array([float(r["phase"]) for r in rows])
    t = np.array([float(r["t"]) for r in rows])
    assert set(phase) == {0.0, 1.0} and np.all(np.diff(t) >= 0) and np.all(np.diff(phase) >= 0)
    fy = np.array([float(r["F_y_end"]) for r in rows])
    assert np.all(fy[phase == 0] == 0) and np.all(fy[phase == 1] >= -1e-6)  # no contact in the fall
    loaded = Solution.load(out)
    assert [p.duration for p in loaded.phases] == pytest.approx([p.duration for p in rod.phases])
    assert loaded.trajectory(np.array([0.1, 0.45]))["q"] == pytest.approx(
        rod.trajectory(np.array([0.1, 0.45]))["q"], abs=1e-4)


def test_continuation_from_a_saved_multi_phase_solution(rod, tmp_path):
    again = solve(ROD, guess=Solution.load(rod.save(tmp_path / "rod")))
    assert again.success and again.objective == pytest.approx(rod.objective, rel=1e-5)
    assert [p.duration for p in again.phases] == pytest.approx([p.duration for p in rod.phases], rel=1e-5)


def test_sweep_and_check_on_a_multi_phase_problem(tmp_path, capsys):
    from ocframe.analysis.checks import run_checks
    from ocframe.sweep.runner import run_sweep

    sweep = tmp_path / "cut.toml"
    sweep.write_text(f'problem = "{DI}"\nname = "cut"\n[grid]\nt1 = [0.3, 0.6]\n'
                     '[continuation]\nparameter = "t1"\n')
    assert run_sweep(sweep, tmp_path / "out", workers=1) == 0
    with open(tmp_path / "out" / "table.csv") as f:
        rows = list(csv.DictReader(f))
    assert [float(r["J"]) for r in rows] == pytest.approx([6.0, 6.0], rel=1e-6)
    point = next(p for p in (tmp_path / "out").rglob("solution.json"))
    run_checks(point.parent)
    checks = json.loads((point.parent / "checks.json").read_text())
    assert set(checks["physics"]["phases"]) == {"first", "second"}
    assert checks["physics"]["phases"]["first"]["eom_residual"]["max"] < 1e-6


def _phased(tmp_path, text, name="bad.toml"):
    path = tmp_path / name
    path.write_text(text.replace("MODEL", str(DATA / "free_pendulum.toml")))
    return path


BASE = """
model = "MODEL"
[parameterization]
plugin = "collocation"
N = 3
[cost]
plugin = "sthenic"
weights = 1.0
"""


def test_bad_input_names_the_file_the_phase_and_the_fix(tmp_path):
    bad = _phased(tmp_path, BASE + '[[phases]]\nname = "a"\nduration = 0.2\n[[phases]]\nname = "b"\n'
                  'duration = 0.2\ntransition = "impact"\n[[phases.constraints]]\nplugin = "contact"\n'
                  'points = { tow = "ground" }\n')
    with pytest.raises(OcframeError, match=r"bad\.toml: phase 'b': \[\[constraints\]\] #1 \(contact\): .*"
                                           r"unknown point 'tow'; the points are end"):
        solve(bad)
    other = tmp_path / "other.toml"
    other.write_text((DATA / "free_pendulum.toml").read_text().replace(
        'name = "tip"', 'name = "tip2"').replace('joint = "bend"', 'joint = "knee"').replace(
        'link = "tip"', 'link = "tip2"'))
    bad = _phased(tmp_path, BASE + f'[[phases]]\nname = "a"\nduration = 0.2\n[[phases]]\nname = "b"\n'
                  f'duration = 0.2\nmodel = "{other}"\n')
    with pytest.raises(OcframeError, match=r"bad\.toml: phase 'b': its model other\.toml has the coordinates "
                                           r"\(root_x, root_y, root_angle, knee\), phase 'a' has .*bend.*give both "
                                           r"phases one model"):
        solve(bad)
    bad = _phased(tmp_path, 'duration = 1.0\n' + BASE + '[[phases]]\nname = "a"\nduration = { guess = 0.2, '
                  'lower = 0.1, upper = 0.3 }\n[[phases]]\nname = "b"\nduration = 0.4\n')
    with pytest.raises(OcframeError, match=r"bad\.toml: duration: the phases' durations add up to between 0\.5 "
                                           r"and 0\.7 s, which cannot make the total of 1 s; widen"):
        load_problem(bad)
    bad = _phased(tmp_path, BASE + '[[phases]]\nname = "a"\nduration = 0.2\ntransition = "impact"\n')
    with pytest.raises(OcframeError, match=r"bad\.toml: phase 'a': transition: the first phase has none"):
        load_problem(bad)
    bad = _phased(tmp_path, BASE + '[[phases]]\nname = "a"\nduration = 0.2\n[[phases]]\nname = "b"\n'
                  'duration = 0.2\ntransition = "bounce"\n')
    with pytest.raises(OcframeError, match=r"phase 'b': transition: expected one of continuous, impact"):
        load_problem(bad)
    bad = _phased(tmp_path, BASE + '[[phases]]\nname = "a"\nduration = 0.2\n[[phases]]\nname = "b"\n'
                  'duration = 0.2\ntransition = "impact"\n')
    with pytest.raises(OcframeError, match=r"phase 'b': transition = \"impact\" needs a contact that starts"):
        solve(bad)
    bad = _phased(tmp_path, BASE + '[[phases]]\nname = "a"\n')
    with pytest.raises(OcframeError, match=r"bad\.toml: phase 'a': missing duration"):
        load_problem(bad)
    bad = _phased(tmp_path, BASE + '[[phases]]\nname = "a"\nduration = 0.2\ncontacts = 1\n')
    with pytest.raises(OcframeError, match=r"phase 'a': unknown key 'contacts'; a phase's keys are"):
        load_problem(bad)


def test_contact_rest_at_both_ends_and_release():
    """Collocation holds a held height at its points only, so without more the stuck tip still moves
    at the phase's end; rest = "both" holds it at rest there, release = true makes the forces zero."""
    model = load_model(DATA / "free_pendulum.toml")
    moving = None
    for rest, release in (("start", False), ("both", False), ("both", True)):
        pp = load_problem(ROD)
        pp.phases[1].problem.constraints[0].options.update(rest=rest, release=release)
        sol = solve(pp)
        assert sol.success
        stick = sol.phases[1]
        end = stick.trajectory(np.array([stick.duration]))
        v = model.point_jacobian("end", np.asarray(end["q"])[0]) @ np.asarray(end["qd"])[0]
        if rest == "start":
            moving = np.abs(v).max()
        else:
            assert v == pytest.approx(np.zeros(2), abs=1e-8)
        if release:
            assert [end["F_x_end"][0], end["F_y_end"][0]] == pytest.approx([0.0, 0.0], abs=1e-6)
    assert moving > 1e-4  # what rest = "both" is for


def test_a_contact_held_across_a_continuous_transition(tmp_path):
    """The stick phase of rod_impact.toml cut in two (a continuous transition, the tip held on both
    sides): the later phase's rows that repeat the earlier's at the boundary are left free, so Ipopt
    solves it (it failed with status -3 before), the tip stays on the floor, and with the force and
    q'' free to jump at the cut the optimum is no worse than the one-phase stick's on the same mesh."""
    text = ROD.read_text().replace('model = "free_pendulum.toml"', f'model = "{DATA / "free_pendulum.toml"}"')
    one = tmp_path / "one.toml"
    one.write_text(text.replace('name = "stick"\nduration = 0.3', 'name = "stick"\nduration = 0.6\n'
                                                                 'parameterization = { N = 12 }'))
    i = text.index("[[phases]]\nname = \"stick\"")
    second = text[i:].replace('name = "stick"', 'name = "stick2"').replace('transition = "impact"\n', "")
    two = tmp_path / "two.toml"
    two.write_text(text + "\n" + second)
    a, b = solve(two), solve(one)
    assert a.success and b.success and [p.extra["phase"]["name"] for p in a.phases] == ["fall", "stick", "stick2"]
    assert a.objective <= b.objective * (1 + 1e-6)
    model = load_model(DATA / "free_pendulum.toml")
    tr = a.trajectory(np.linspace(a.phases[1].extra["phase"]["start"], a.duration, 40))
    assert model.point("end", np.asarray(tr["q"]))[:, 1] == pytest.approx(0.0, abs=1e-3)


@settings(max_examples=25, deadline=None)
@given(a=st.floats(-200.0, 200.0), b=st.floats(1.0, 300.0), f=st.floats(0.1, 1.5))
def test_physics_report_checks_contact_forces_against_their_cone(a, b, f):
    """Synthetic forces with a known minimum: F_y = a + b sin(2 pi t) at two points, F_x = 40 N at
    one of them. The report's smallest normal force is a - b (at t = 3/4), its friction margin
    min(2 f F_y) - 40, and ``ok`` says whether both are >= 0 (to 1e-6 of the weight)."""
    from ocframe.model.physics import physics_report

    model = load_model(DATA / "free_pendulum.toml")
    t = np.linspace(0.0, 1.0, 201)
    z = np.zeros((len(t), len(model.joint_names)))
    fy = a + b * np.sin(2 * np.pi * t)
    traj = {"t": t, "q": z, "qd": z, "qdd": z, "tau": np.zeros((len(t), 1)),
            "F_x_p": np.full(len(t), 40.0), "F_y_p": fy, "F_y_r": fy}
    cone = {"points": ["p", "r"], "unilateral": True, "friction": f}
    forces = [{"point": "end", "columns": ["F_x_p", "F_y_p"], "cone": cone},
              {"point": "end", "columns": [None, "F_y_r"], "cone": cone}]
    (c,) = physics_report(model, traj, ["bend"], forces)["contacts"]
    assert c["min_normal"]["value"] == pytest.approx(a - b, abs=1e-9)
    assert c["min_normal"]["t"] == pytest.approx(0.75)
    assert c["friction_margin"]["min"] == pytest.approx(2 * f * (a - b) - 40.0, abs=1e-9)
    tol = 1e-6 * 1.5 * 9.81
    assert c["ok"] == (a - b >= -tol and 2 * f * (a - b) - 40.0 >= -tol)


def test_check_reports_the_stance_cone_per_phase(rod, tmp_path):
    """ocframe check on the saved rod: its stance forces push and stay in the cone (f = 1); the
    fall has no contact to report."""
    from ocframe.analysis.checks import run_checks

    out = rod.save(tmp_path / "rod")
    run_checks(out)
    phys = json.loads((out / "checks.json").read_text())["physics"]["phases"]
    (c,) = phys["stick"]["contacts"]
    assert c["points"] == ["end"] and c["ok"] and c["friction"] == 1.0
    saved = [r for r in csv.DictReader(open(out / "trajectory.csv")) if float(r["phase"]) == 1]
    fy = np.array([float(r["F_y_end"]) for r in saved])
    fx = np.array([float(r["F_x_end"]) for r in saved])
    assert c["min_normal"]["value"] == pytest.approx(fy.min(), abs=1e-6)
    assert c["friction_margin"]["min"] == pytest.approx((fy - np.abs(fx)).min(), abs=1e-6)
    assert phys["fall"]["contacts"] == []


def test_mesh_refinement_over_phases():
    """[solver] residual_tol on a multi-phase problem halves the elements of the phases whose
    equations-of-motion residual exceeds it, and only theirs (measured on the rod: the stick from
    6 to 9 elements in three rounds, 3.6e-2 -> 1.7e-2 N; the fall, 1.3e-3 N, keeps its 6), solving
    all phases again each round; the report of the final solution agrees."""
    pp = load_problem(ROD)
    pp.solver["residual_tol"] = 2e-2
    sol = solve(pp)
    assert sol.success
    rounds = sol.extra["mesh_refinement"]
    assert rounds[0]["per_phase"]["stick"]["max_residual"] > 2e-2 and rounds[0]["per_phase"]["stick"]["split"] > 0
    assert rounds[-1]["max_residual"] <= 2e-2
    fall, stick = sol.phases
    assert len(fall.knots) == 7 and len(stick.knots) > 7
    assert all(p.extra["physics"]["eom_residual"]["max"] <= 2e-2 for p in sol.phases)
    assert sol.objective == pytest.approx(sum(p.costs["J"] for p in sol.phases), rel=1e-9)


def test_a_sweep_names_each_phases_own_model(tmp_path):
    """A phase may name its own model file (same coordinates): it travels with the sweep's task,
    and the saved solution.json names, per phase, the model file the client has."""
    import shutil

    from ocframe.sweep.runner import run_sweep

    shutil.copy(DATA / "rotor.toml", tmp_path / "rotor.toml")
    shutil.copy(DATA / "rotor.toml", tmp_path / "rotor-second.toml")
    text = DI.read_text().replace('name = "second"\n', 'name = "second"\nmodel = "rotor-second.toml"\n')
    (tmp_path / "di.toml").write_text(text)
    (tmp_path / "cut.toml").write_text('problem = "di.toml"\nname = "cut"\n[grid]\nt1 = [0.5]\n')
    assert run_sweep(tmp_path / "cut.toml", tmp_path / "out", workers=1) == 0
    d = json.loads(next((tmp_path / "out").rglob("solution.json")).read_text())
    assert d["J"] == pytest.approx(6.0, rel=1e-6)
    assert [Path(p["model_path"]) for p in d["phases"]] == [tmp_path / "rotor.toml", tmp_path / "rotor-second.toml"]
    assert Path(d["model_path"]) == tmp_path / "rotor.toml"
