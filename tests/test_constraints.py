"""Every standard constraint plugin, active at an optimum: its multipliers are nonzero and the
constraint holds there (to 1e-6 at the points where it is imposed).

Problems (tests/data/plugins/, each solved in well under a second at small N):

* torque-bounds: the double integrator with |tau| <= 5 (unbounded: tau = 6 - 12 t);
* joint-range: the pendulum swing-up in 2 s, whose optimum swings back to -140.7 deg, with q >= -120 deg;
* unilateral-contact: a leg on a foot (foot_leg.toml) swayed 80 -> 100 deg in 1 s, which unconstrained
  would pull up on the heel and then on the toe;
* point: the pendulum brought to rest with its tip at y >= 0.5 at t = T;
* ground-clearance: the pendulum thrown downwards whose tip dips to y = -0.31, with a floor at -0.2;
* initial-state, final-state: equalities, active by nature (the double integrator).

Multipliers are ``sol.multipliers[family]`` with family = "<block>.<constraint name>", the block being
"c<k>_<plugin>" as in ``sol.violations`` (see :func:`family`).
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from ocframe import solve

DATA = Path(__file__).resolve().parent / "data"
PLUGINS = DATA / "plugins"
TOL = 1e-6
ACTIVE = 1e-4  # a multiplier this large is not round-off (inactive ones come out ~1e-10)

def family(sol, block, name):
    """The multipliers {"t", "labels", "values"} of constraint ``name`` of block ``block``."""
    key = f"{block}.{name}"
    assert key in sol.multipliers, f"no multipliers {key!r}; the families are {sorted(sol.multipliers)}"
    return sol.multipliers[key]


def values(fam):
    return np.asarray(fam["values"], float)


def solved(path, **overrides):
    sol = solve(path, overrides=overrides)
    assert sol.success, sol
    return sol


# ---- torque-bounds --------------------------------------------------------------------------------
def test_torque_bounds_active():
    sol = solved(PLUGINS / "rotor_torque_bounds.toml")
    fam = family(sol, "c3_torque_bounds", "tau")
    assert fam["labels"] == ["x"]
    mult = values(fam)[:, 0]
    tau = sol.trajectory(np.asarray(fam["t"]))["tau"][:, 0]
    assert np.all(np.abs(tau) <= 5.0 + TOL)
    hit = np.abs(mult) > ACTIVE
    assert hit.any(), mult
    np.testing.assert_allclose(np.abs(tau[hit]), 5.0, atol=TOL)  # active where the multiplier is not 0
    assert sol.objective > 6.0  # the bound costs effort: the unbounded optimum has J = 6
    # held as the bounds of tau, a variable at each point (no rows): the multipliers are z_U - z_L
    m = sol.built.transcription.model.c3_torque_bounds
    assert len(m.tau) == 0 and all((v.lb, v.ub) == (-5.0, 5.0) for _, _, v in m.tau._ocframe_family.as_bounds)


# ---- joint-range ----------------------------------------------------------------------------------
def test_joint_range_cuts_the_counter_swing():
    free = solved(PLUGINS / "pendulum_swingup_range.toml", range=False)
    assert np.degrees(free.trajectory()["q"].min()) < -140.0  # what the range forbids

    sol = solved(PLUGINS / "pendulum_swingup_range.toml")
    fam = family(sol, "c3_joint_range", "q")
    assert fam["labels"] == ["swing"]
    np.testing.assert_allclose(fam["t"], sol.knots)  # spline-c3, mode "knots": at the knots
    mult = values(fam)[:, 0]
    q = sol.trajectory(np.asarray(fam["t"]))["q"][:, 0]  # radians, as the constraint rows
    lo, hi = math.radians(-120.0), math.radians(100.0)
    assert q.min() >= lo - TOL and q.max() <= hi + TOL
    hit = np.abs(mult) > ACTIVE
    assert hit.any(), mult
    np.testing.assert_allclose(q[hit], lo, atol=TOL)
    assert sol.objective > free.objective


# ---- unilateral-contact ---------------------------------------------------------------------------
def test_unilateral_contact_active():
    from ocframe_std.contact import forces

    free = solved(PLUGINS / "foot_leg_sway.toml", contact=False)
    w = free.trajectory()["wrench"]
    n_heel, n_toe, _ = forces(w[:, 0], w[:, 1], w[:, 2], [0.0, 0.3])
    assert n_heel.min() < -1.0 and n_toe.min() < -1.0  # the free sway pulls on the ground

    sol = solved(PLUGINS / "foot_leg_sway.toml")
    fam = family(sol, "c3_unilateral_contact", "contact")
    assert fam["labels"] == ["N_heel", "N_toe", "friction+", "friction-"]
    mult = values(fam)
    tr = sol.trajectory(np.asarray(fam["t"]))
    rows = np.column_stack([tr["N_heel"], tr["N_toe"],
                            0.6 * (tr["N_heel"] + tr["N_toe"]) - tr["T_x"],
                            0.6 * (tr["N_heel"] + tr["N_toe"]) + tr["T_x"]])
    assert rows.min() >= -TOL
    hit = np.abs(mult) > ACTIVE
    assert hit[:, 0].any() and hit[:, 1].any(), mult  # both normal forces reach zero somewhere
    np.testing.assert_allclose(rows[hit], 0.0, atol=TOL)
    # the weight is still carried: N_heel + N_toe = (1 + 5) g on average
    assert np.mean(tr["N_heel"] + tr["N_toe"]) == pytest.approx(6 * 9.81, rel=0.05)


# ---- point ----------------------------------------------------------------------------------------
def test_point_within_at_final_time():
    sol = solved(PLUGINS / "pendulum_point.toml")
    fam = family(sol, "c3_point", "point")
    assert fam["labels"] == ["tip.py"] and fam["t"] == [1.5]
    mult = values(fam)
    tr = sol.trajectory(np.array([1.5]))
    model = sol.built.ctx.model
    pos, _ = model.point("tip", tr["q"][0], tr["qd"][0])
    assert float(pos[1]) == pytest.approx(0.5, abs=TOL)  # the lower bound of within = [0.5, 1]
    assert abs(mult[0, 0]) > ACTIVE
    assert math.degrees(tr["q"][0, 0]) == pytest.approx(30.0, abs=1e-4)  # the nearer of the two


# ---- ground-clearance -----------------------------------------------------------------------------
def test_ground_clearance_cuts_the_dip():
    free = solved(PLUGINS / "pendulum_thrown.toml", floor=False)
    assert np.sin(free.trajectory()["q"]).min() < -0.3

    sol = solved(PLUGINS / "pendulum_thrown.toml")
    fam = family(sol, "c3_ground_clearance", "y")
    assert fam["labels"] == ["tip"]
    mult = values(fam)[:, 0]
    t = np.asarray(fam["t"])
    tip_y = np.sin(sol.trajectory(t)["q"][:, 0])  # rod of length 1 from the pivot at the origin
    assert tip_y.min() >= -0.2 - TOL
    hit = np.abs(mult) > ACTIVE
    assert hit.any(), mult
    np.testing.assert_allclose(tip_y[hit], -0.2, atol=TOL)
    assert sol.objective > free.objective


# ---- initial-state, final-state -------------------------------------------------------------------
@pytest.mark.parametrize("block, at, q_end", [("c1_initial_state", 0.0, 0.0), ("c2_final_state", 1.0, 1.0)])
def test_state_constraint_active(block, at, q_end):
    """Equalities at t = 0 or T (the double integrator): they hold, and their multipliers (the
    costate) are nonzero. Both blocks have families q and qd, kept apart by their block names."""
    sol = solved(DATA / "double_integrator.toml")
    assert sol.objective == pytest.approx(6.0, rel=1e-8)
    tr = sol.trajectory(np.array([at]))
    for name, target in (("q", q_end), ("qd", 0.0)):
        fam = family(sol, block, name)
        assert fam["t"] == [at] and fam["labels"] == ["x"]
        assert tr[name][0, 0] == pytest.approx(target, abs=TOL)
        assert abs(values(fam)[0, 0]) > ACTIVE


@pytest.mark.parametrize("scheme", ["spline-c3", "collocation"])
def test_a_row_held_twice_is_held_once_by_its_tighter_bounds(scheme):
    """The Bryson-Denham problem (x <= 1/9) with a second, looser joint range on the same joint
    (x in [-20, 0.2]) and a third one (x in [-5, 0.5]): a row whose bounds contain another's at the
    same point is left out there (the range's own rows too at t = 0 and T, where x = 0 is held);
    the third contains neither and stays. So the first range holds x <= 1/9 once, its multipliers carry the whole bound (the others' are 0 where left out), and J is
    that of the problem with the first range alone (4, Bryson and Ho)."""
    from ocframe import load_problem
    from ocframe.problem.problem import PluginSpec

    def problem(extra):
        p = load_problem(DATA / "state_constrained.toml", {"scheme": scheme, "N": 10})
        p.parameterization.options["mode"] = "knots"
        for k, (lo, hi) in enumerate(extra):
            p.constraints.append(PluginSpec("joint-range", {"unit": "rad", "ranges": {"x": [lo, hi]}},
                                            f"test: [[constraints]] #{4 + k} (joint-range)"))
        return p

    alone, twice = solve(problem([])), solve(problem([(-20.0, 0.2), (-5.0, 0.5)]))
    assert alone.success and twice.success
    m = twice.built.transcription.model
    first, looser, third = (m.component(f"c{k}_joint_range").q for k in (3, 4, 5))
    inner = len(first._ocframe_family.points) - 2  # every point but the two ends, where x = 0 is held
    if scheme == "spline-c3":  # x an Expression of the spline's coefficients: rows
        # Held where it was alone (the ends' x = 0 is tighter still).
        assert len(first) == len(alone.built.transcription.model.c3_joint_range.q) == inner
        # The looser range contains the first one's bounds at every point: left out. The third is
        # tighter below (-5 > -10): both its rows and the first's stay, each bounding one side.
        assert len(looser) == 0 and len(third) == len(first)
    else:  # x a variable of each point: the rows left are its bounds, the tightest of each side
        assert len(first) == len(looser) == len(third) == 0
        fd = first._ocframe_family
        assert len(fd.as_bounds) == inner and len(third._ocframe_family.as_bounds) == inner
        assert all((v.lb, v.ub) == (-5.0, 1 / 9) for _, _, v in fd.as_bounds)
    assert twice.objective == pytest.approx(alone.objective, rel=1e-9)
    assert values(family(twice, "c3_joint_range", "q")) == pytest.approx(
        values(family(alone, "c3_joint_range", "q")), abs=1e-7)
    assert not values(family(twice, "c4_joint_range", "q")).any()
