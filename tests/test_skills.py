"""Floating roots, passive joints, contact forces and free durations, each against an independent truth:

* Newton's law for the whole body: the generalized forces of a floating root's root_x, root_y are
  total mass * (centre-of-mass acceleration + g), for any state (hypothesis);
* the handstand on a floating-base gymnast held by contacts equals the fixed-root handstand;
* minimum time for the double integrator rest to rest, |u| <= 1: T* = 2 sqrt(D), bang-bang with
  the switch at T*/2 (Pontryagin);
* a double pendulum with a passive upper joint, cost on the driven joint only: the optimum is the
  free swing, whose energy is conserved;
* the spline's refusal of what it cannot hold, and the bad inputs of the new fields.
"""
from pathlib import Path

import numpy as np
import pytest
from conftest import hermite_simpson
from hypothesis import given, settings
from hypothesis import strategies as st

from ocframe import OcframeError, load_model, load_problem, solve

ROOT = Path(__file__).resolve().parents[1]
DATA = Path(__file__).resolve().parent / "data"
HANDSTAND = ROOT / "examples" / "handstand"


@pytest.fixture(scope="module")
def floating_gymnast():
    return load_model(HANDSTAND / "gymnast-floating.toml")


def test_floating_coordinates_are_named_and_unactuated(floating_gymnast):
    m = floating_gymnast
    assert m.joint_names[:3] == ("root_x", "root_y", "root_angle")
    assert m.passive_names == ("root_x", "root_y", "root_angle")
    assert m.actuated_names == m.joint_names[3:] == load_model(HANDSTAND / "gymnast.toml").joint_names
    assert "root_x, root_y, root_angle" in m.summary()


@settings(max_examples=25, deadline=None)
@given(st.lists(st.floats(-3, 3), min_size=36, max_size=36))
def test_floating_root_rows_are_newtons_law(floating_gymnast, z):
    m = floating_gymnast
    q, qd, qdd = (np.asarray(z[k * 12:(k + 1) * 12]) for k in range(3))
    gen = m.inverse_dynamics(q, qd, qdd)
    _, _, acc = m.point("com", q, qd, qdd)
    newton = m.total_mass * (acc + np.array([0.0, m.gravity]))
    np.testing.assert_allclose(gen[:2], newton, rtol=1e-10, atol=1e-8)
    # and the same joint torques as the fixed root when the root is at rest at the origin
    fixed = load_model(HANDSTAND / "gymnast.toml")
    q0, qd0, qdd0 = (np.concatenate([[0.0, 0.0, 0.0], v[3:]]) for v in (q, qd, qdd))
    np.testing.assert_allclose(m.inverse_dynamics(q0, qd0, qdd0)[3:],
                               fixed.inverse_dynamics(q[3:], qd[3:], qdd[3:]), rtol=1e-10, atol=1e-8)


class _Mapped:
    """A solution of one formulation as a guess for the other: the fixed-root motion on the floating
    base with its hand at rest at O (``drop=False``), or a floating motion without its root
    coordinates (``drop=True``)."""

    def __init__(self, sol, drop=False):
        self.sol, self.duration, self.drop = sol, sol.duration, drop
        # what a guess matches coordinates by: the floating base's root coordinates, then the joints
        self.joint_names = list(sol.joint_names[3:]) if drop else ["root_x", "root_y", "root_angle",
                                                                      *sol.joint_names]

    def trajectory(self, t):
        tr = self.sol.trajectory(t)
        if self.drop:
            return {k: tr[k][:, 3:] for k in ("q", "qd", "qdd")}
        zero = np.zeros((len(tr["q"]), 3))
        return {k: np.hstack([zero, tr[k]]) for k in ("q", "qd", "qdd")}


def _at_guess(problem, guess):
    """(J, largest row violation, largest bound violation) of the problem's NLP at the point that
    building it from ``guess`` lays out (the torques and contact forces from the motion)."""
    from ocframe import build
    from ocframe.solver.nlp import OcframeNLP

    nlp = OcframeNLP(build(problem, guess).transcription.model)
    x = nlp.init_primals()
    nlp.set_primals(x)
    c = nlp.evaluate_constraints()
    rows = np.maximum(nlp.constraints_lb() - c, 0) + np.maximum(c - nlp.constraints_ub(), 0)
    bounds = np.maximum(nlp.primals_lb() - x, 0) + np.maximum(x - nlp.primals_ub(), 0)
    return nlp.evaluate_objective(), rows.max(), bounds.max(initial=0.0)


@pytest.mark.parametrize("N", [10, 20])
def test_floating_handstand_equals_the_fixed_root_one(N):
    """The same problem both ways (the same --set values): free.toml on collocation, and
    floating.toml whose hand the contact plugin holds at O1 and A0. Each optimum, carried over to
    the other formulation (torques and contact forces laid out from the motion), is a point of the
    other as feasible as it was and of the same J, with the floating forces equal to the fixed root's
    reactions. Checked point for point rather than by re-solving both from one start: which local
    optimum of this non-convex problem Ipopt's path reaches follows the BLAS rounding (measured
    with OpenBLAS's Sandybridge kernels, N = 10: the fixed-root re-solve went from J = 0.8066 to
    0.7929 while the floating one stayed)."""
    over = {"N": N, "alpha": 1.0, "mode": "knots"}

    def fixed_problem():  # on floating.toml's transcription: Hermite-Simpson, no mesh rounds (it pins them)
        return hermite_simpson(HANDSTAND / "free.toml", {**over, "scheme": "collocation"})

    floating_problem = lambda: load_problem(HANDSTAND / "floating.toml", over)  # noqa: E731
    fixed = solve(fixed_problem())
    assert fixed.success
    J, rows, bounds = _at_guess(floating_problem(), _Mapped(fixed))
    J0, rows0, bounds0 = _at_guess(fixed_problem(), fixed)
    assert abs(J - fixed.objective) <= 1e-9 * abs(fixed.objective) and abs(J0 - fixed.objective) <= 1e-9 * J0
    # the torque bounds are tau's variable bounds: violated as much as at the fixed root's optimum
    # (within Ipopt's bound relaxation, 1e-8 max(1, |bound|)), the torques being the same
    assert rows <= max(rows0, 1e-8) * 1.01 and bounds <= bounds0

    pb = floating_problem()
    pb.solver["ipopt"] = {"mu_init": 1e-6, "bound_push": 1e-6, "bound_frac": 1e-6}
    floating = solve(pb, guess=_Mapped(fixed))
    assert floating.success  # an optimum of its own (from the other's, Ipopt may still move to another)
    b = floating.trajectory()
    assert np.abs(b["q"][:, :3]).max() < 1e-8  # the hand never leaves the floor
    J, rows, bounds = _at_guess(fixed_problem(), _Mapped(floating, drop=True))
    assert abs(J - floating.objective) <= 1e-9 * abs(floating.objective)
    assert rows < 1e-6 and bounds < 1e-6
    # the fixed root's reactions (unilateral-contact's N_O1, N_A0, T_x) of the floating motion,
    # read off a solve that stops at its start (Ipopt's push of a start off its bounds made tiny:
    # the torques at their bounds are variable bounds, and the default push moved them)
    pa = fixed_problem()
    pa.solver["ipopt"] = {"max_iter": 0, "bound_push": 1e-10, "bound_frac": 1e-10}
    a = solve(pa, guess=_Mapped(floating, drop=True)).trajectory()
    np.testing.assert_allclose(b["F_y_O1"], a["N_O1"], atol=1e-2)
    np.testing.assert_allclose(b["F_y_A0"], a["N_A0"], atol=1e-2)
    np.testing.assert_allclose(b["F_x_O1"], a["T_x"], atol=1e-2)
    np.testing.assert_allclose(b["tau"], a["tau"], atol=1e-2)
    assert floating.actuated_names == fixed.joint_names


@pytest.mark.parametrize("D", [0.5, 1.0, 2.0])
def test_minimum_time_double_integrator(D):
    """T* = 2 sqrt(D) exactly with |u| <= 1 held at the collocation points only (dense mode without
    refinement). Refined, as by default, the bound holds along the collocation's interpolant of u
    too, which cannot jump: the switching element takes a little longer (measured 7.2e-4 T* at
    every D). On Hermite-Simpson, whose torque at t = 0 is a collocation value: Radau's (the
    default) first point is not one, its torque there is free and the first element's interpolant
    rises from it (measured 0 -> 1.37); Radau's T* is tests/test_radau.py's."""
    T = 2 * np.sqrt(D)

    def problem():  # weightless: its mesh rounds are off on the defaults too
        return hermite_simpson(DATA / "mintime.toml", {"D": D})

    p = problem()
    p.solver["refine"] = 0
    points = solve(p)
    assert points.success
    assert abs(points.duration - T) < 1e-6 * T
    assert abs(points.costs["J_T"] - T) < 1e-6 * T
    tr = points.trajectory()
    t, u = tr["t"], tr["tau"][:, 0]
    h = T / 20
    np.testing.assert_allclose(u[t < T / 2 - h], 1.0, atol=1e-6)
    np.testing.assert_allclose(u[t > T / 2 + h], -1.0, atol=1e-6)
    assert points.knots[-1] == pytest.approx(T)
    assert tr["q"][-1, 0] == pytest.approx(D, abs=1e-8)
    sol = solve(problem())
    assert sol.success and sol.parameterization["mode"] == "dense"
    assert T < sol.duration < (1 + 2e-3) * T
    assert max(v["relative"] for v in sol.violations.values()) <= 1e-6
    tr = sol.trajectory()
    assert np.abs(tr["tau"]).max() <= 1 + 1e-6 and tr["q"][-1, 0] == pytest.approx(D, abs=1e-8)


def test_passive_joint_free_swing_conserves_energy():
    sol = solve(DATA / "passive_swing.toml")
    assert sol.success
    assert sol.actuated_names == ["elbow"]
    model = load_model(DATA / "double_pendulum_passive.toml")
    tr = sol.trajectory()
    assert np.abs(tr["tau"]).max() < 1e-4  # nothing to drive: the free swing
    kin, pot = model.energy(tr["q"], tr["qd"])
    E = kin + pot
    assert np.ptp(E) < 1e-3 * np.ptp(pot)  # collocation, N = 20: 4e-5 measured
    phys = sol.extra["physics"]["eom_residual"]
    assert phys["unit"] == "N m" and 0 <= phys["max"] < 1e-2  # 1.6e-4 N m measured


def test_spline_refuses_underactuated_and_free_duration(tmp_path):
    with pytest.raises(OcframeError, match=r"passive_swing\.toml: \[parameterization\] plugin = 'spline-c3'.*"
                                           r"\(shoulder\).*use plugin = \"collocation\""):
        solve(DATA / "passive_swing.toml", overrides={"scheme": "spline-c3"})
    with pytest.raises(OcframeError, match=r"floating\.toml.*root_x, root_y, root_angle.*collocation"):
        solve(HANDSTAND / "floating.toml", overrides={"scheme": "spline-c3"})
    text = (DATA / "mintime.toml").read_text().replace('plugin = "collocation"', 'plugin = "spline-c3"')
    path = tmp_path / "mt.toml"
    path.write_text(text.replace('model = "rotor.toml"', f'model = "{DATA / "rotor.toml"}"'))
    with pytest.raises(OcframeError, match=r"mt\.toml.*cannot make the duration free; use plugin = \"collocation\""):
        solve(path)


def _write(tmp_path, name, text):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_bad_input_of_the_new_fields(tmp_path):
    # a passive joint given a torque bound
    prob = _write(tmp_path, "pb.toml", (DATA / "passive_swing.toml").read_text().replace(
        'model = "double_pendulum_passive.toml"', f'model = "{DATA / "double_pendulum_passive.toml"}"')
        + '[[constraints]]\nplugin = "torque-bounds"\nlower = { shoulder = -1.0 }\n')
    with pytest.raises(OcframeError, match=r"pb\.toml: \[\[constraints\]\] #2 \(torque-bounds\): plugin "
                                           r"'torque-bounds', option 'lower': joint 'shoulder' is passive "
                                           r"\(no torque\); the actuated joints are elbow"):
        solve(prob)
    prob.write_text(prob.read_text().replace("lower = { shoulder = -1.0 }", "lower = [-1.0, -1.0]"))
    with pytest.raises(OcframeError, match=r"one per actuated joint \(elbow\); shoulder is passive \(no torque\)"):
        solve(prob)
    # a floating root with a fixed position
    bad = (DATA / "free_pendulum.toml").read_text().replace("floating = true", "floating = true\nposition = [0.0, 1.0]")
    with pytest.raises(OcframeError, match=r"bad\.toml: \[root\]: field 'position' is given for a floating root.*"
                                           r"fix: remove position"):
        load_model(_write(tmp_path, "bad.toml", bad))
    # passive on the root
    bad = (DATA / "free_pendulum.toml").read_text().replace('name = "rod"\n', 'name = "rod"\npassive = true\n')
    with pytest.raises(OcframeError, match=r"link 'rod': field 'passive' is given on a link without parent"):
        load_model(_write(tmp_path, "bad2.toml", bad))
    # a contact on an unknown point
    prob = _write(tmp_path, "contact.toml", f'model = "{DATA / "free_pendulum.toml"}"\nduration = 1.0\n'
                  '[parameterization]\nplugin = "collocation"\nN = 4\n[cost]\nplugin = "sthenic"\nweights = 1.0\n'
                  '[[constraints]]\nplugin = "contact"\npoints = { hand = { hold = "fixed" } }\n')
    with pytest.raises(OcframeError, match=r"contact\.toml: \[\[constraints\]\] #1 \(contact\): plugin 'contact', "
                                           r"option 'points': unknown point 'hand'; the points are end, com"):
        solve(prob)
    prob.write_text(prob.read_text().replace('{ hold = "fixed" }', '{ hold = "glued" }').replace("hand", "end"))
    with pytest.raises(OcframeError, match=r"option 'points.end.hold': expected one of fixed, ground, normal"):
        solve(prob)
    # negative duration bounds, a guess outside them
    base = (DATA / "mintime.toml").read_text().replace('model = "rotor.toml"', f'model = "{DATA / "rotor.toml"}"')
    prob = _write(tmp_path, "dur.toml", base.replace("lower = 0.2", "lower = -1.0"))
    with pytest.raises(OcframeError, match=r"dur\.toml: duration\.lower: expected a positive number of seconds, "
                                           r"given -1\.0; give lower > 0"):
        solve(prob)
    prob.write_text(base.replace("guess = 1.5", "guess = 20.0"))
    with pytest.raises(OcframeError, match=r"dur\.toml: duration: expected lower <= guess <= upper"):
        solve(prob)
    prob.write_text(base.replace('duration = { guess = 1.5, lower = 0.2, upper = 10.0 }', "duration = 2.0"))
    with pytest.raises(OcframeError, match=r"plugin 'minimum-time', option 'weight': the duration is fixed"):
        solve(prob)


def test_check_recomputes_the_physics_from_the_saved_files(tmp_path):
    import io
    import json

    from ocframe.analysis.checks import run_checks

    sol = solve(DATA / "passive_swing.toml")
    sol.save(tmp_path)
    out = io.StringIO()
    run_checks(tmp_path, out=out)
    text = out.getvalue()
    assert "physics:\n  equations of motion: largest residual" in text
    checks = json.loads((tmp_path / "checks.json").read_text())
    saved = json.loads((tmp_path / "solution.json").read_text())["physics"]
    # the same figure from the saved files (12 significant digits) as from the solve
    assert checks["physics"]["eom_residual"]["max"] == pytest.approx(saved["eom_residual"]["max"], rel=1e-6, abs=1e-9)
