"""The pmp-bang-off-bang checker on the rotor (q'' = tau) with a known bang-off-bang optimum.

tests/data/bang_rotor.toml: from rest at q = 0 to rest at q = D = 1 in T = 1 s, |tau| <= b = 8,
minimizing J_e = int |q' tau| dt (mixed with alpha = 0, E_ref = 1). The optimum accelerates at +b,
coasts at v_c = b t1, decelerates at -b, with t1 = (T - sqrt(T^2 - 4 D / b)) / 2; J_e = v_c^2.
Its costate (H = y1 v + y2 u - |v||u|): y1 = 2 v_c / (T - 2 t1) constant, y2 linear on each arc,
y2(t1) = v_c, y2(T - t1) = -v_c.
"""
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import ocframe.core.registry as _registry
from ocframe import Solution, load_problem, solve
from ocframe.analysis.checks import run_checks
from ocframe.plugin import check_options, elementary_max

DATA = Path(__file__).resolve().parent / "data"
PROBLEM = DATA / "bang_rotor.toml"
#: The costate is read from the dynamics multipliers over the points' quadrature weights: Simpson's
#: on Hermite-Simpson's 2N + 1 points (most tests here), Radau's on collocation's default scheme.
HS = "hermite-simpson"
T, D, B, N = 1.0, 1.0, 8.0, 40
T1 = (T - math.sqrt(T**2 - 4 * D / B)) / 2
VC = B * T1


def _checker():
    plugin = _registry.load("checkers", "pmp-bang-off-bang")
    return plugin, check_options(plugin, {}, "test")


def analytic_costate(t):
    y1 = 2 * VC / (T - 2 * T1)
    t = np.asarray(t, float)
    y2 = VC - y1 * (t - T1)  # coast
    y2 = np.where(t < T1, VC + (B - y1) * (t - T1), y2)
    y2 = np.where(t > T - T1, -VC + (B - y1) * (t - (T - T1)), y2)
    return y2


@pytest.fixture(scope="module")
def bang():
    # The bounds held at the collocation points only (dense mode, not refined): refined, they hold
    # along the elements' quadratic interpolant of tau too, which cannot jump, and each switch
    # becomes a short interior arc (measured: 0.031 s, about one element) that the checker counts.
    p = load_problem(PROBLEM, {"alpha": 0.0, "N": N, "scheme": "collocation"})
    p.parameterization.options["scheme"] = HS  # its points h/2 apart (the switch times' tolerance below)
    p.solver["refine"] = 0
    sol = solve(p)
    assert sol.success, sol
    plugin, opts = _checker()
    return sol, plugin.check(sol, opts)


def test_bang_off_bang_structure(bang):
    sol, r = bang
    x = r["joints"]["x"]
    assert x["bang_off_bang_fraction"] >= 0.9
    assert x["fractions"]["upper"] == pytest.approx(T1, abs=0.02)
    assert x["fractions"]["lower"] == pytest.approx(T1, abs=0.02)
    assert x["fractions"]["off"] == pytest.approx(T - 2 * T1, abs=0.04)
    assert x["switches"] == 2
    step = T / N / 2  # collocation points are h/2 apart
    assert x["switch_times"] == pytest.approx([T1, T - T1], abs=2 * step)
    big = [a[0] for a in x["arcs"] if a[2] - a[1] > T / N]
    assert big == ["upper", "off", "lower"]
    assert r["overall"]["bang_off_bang_fraction"] == x["bang_off_bang_fraction"]
    assert sol.costs["J_e"] == pytest.approx(VC**2, rel=5e-3)
    json.dumps(r)  # JSON-serializable


def test_pmp_agreement_and_costate(bang):
    sol, r = bang
    assert r["pmp"]["available"]
    assert r["pmp"]["formula"].startswith("(18)")
    assert r["joints"]["x"]["pmp_agreement"] >= 0.9
    # the reconstructed costate y = +lambda/w is the analytic one
    t = np.asarray(r["pmp"]["costate_points"]["t"])
    y = np.asarray(r["pmp"]["costate_points"]["y"])[:, 0]
    assert np.max(np.abs(y - analytic_costate(t))) < 0.03 * VC
    # the opposite sign (-lambda/w) would contradict (18) almost everywhere: tau = +b where y < 0
    acc = (t > 0.02) & (t < T1 - 0.02)
    lo, hi = elementary_max(-y[acc], np.abs(sol.trajectory(t[acc])["qd"][:, 0]), -B, B)
    assert np.all(hi < B / 2)


def test_loaded_solution_same_report(bang, tmp_path):
    sol, r = bang
    loaded = Solution.load(sol.save(tmp_path / "bang"))
    plugin, opts = _checker()
    r2 = plugin.check(loaded, opts)
    assert r2["joints"]["x"]["switch_times"] == pytest.approx(r["joints"]["x"]["switch_times"], abs=1e-3)
    assert r2["joints"]["x"]["bang_off_bang_fraction"] == pytest.approx(
        r["joints"]["x"]["bang_off_bang_fraction"], abs=0.01)
    assert r2["pmp"]["weights_source"] == "cost plugin 'mixed'"  # solution.json keeps the cost
    assert r2["pmp"]["xi_effective"][0] == pytest.approx(1.0, rel=1e-3)
    assert r2["joints"]["x"]["pmp_agreement"] >= 0.9


def test_weights_inferred_without_the_cost_options(tmp_path):
    """An older solution.json without the cost: the weights come from the split multipliers. Done
    with Simpson quadrature, where the point relation lambda_p = w_p l'(tau_p) is exact (with Gauss
    points along the interpolants it holds only on average over the element)."""
    path = tmp_path / "bang.toml"
    path.write_text(PROBLEM.read_text().replace('model = "rotor.toml"', f'model = "{DATA / "rotor.toml"}"')
                    .replace('N = "$N"', f'N = "$N"\nquadrature = "simpson"\nscheme = "{HS}"'))
    sol = solve(path, overrides={"alpha": 0.0, "N": N})
    d = sol.save(tmp_path / "bang")
    saved = json.loads((d / "solution.json").read_text())
    saved.pop("cost")
    (d / "solution.json").write_text(json.dumps(saved))
    plugin, opts = _checker()
    r2 = plugin.check(Solution.load(d), opts)
    assert r2["pmp"]["weights_source"].startswith("inferred")
    assert r2["pmp"]["xi_effective"][0] == pytest.approx(1.0, rel=1e-3)
    assert r2["joints"]["x"]["pmp_agreement"] >= 0.9


def test_sthenic_is_interior():
    p = load_problem(PROBLEM, {"alpha": 1.0, "N": 20, "scheme": "collocation"})
    p.parameterization.options["scheme"] = HS
    sol = solve(p)
    assert sol.success
    plugin, opts = _checker()
    r = plugin.check(sol, opts)
    x = r["joints"]["x"]
    traj = sol.trajectory()
    assert np.max(np.abs(traj["tau"][:, 0] - (6 - 12 * traj["t"]))) < 1e-6
    assert x["fractions"]["interior"] >= 0.9
    assert x["fractions"]["upper"] == x["fractions"]["lower"] == 0.0
    assert x["bang_off_bang_fraction"] < 0.1  # only the zero crossing at t = 0.5 is "off"
    assert r["pmp"]["formula"].startswith("saturated")
    assert x["pmp_agreement"] >= 0.9


def test_spline_c3_pmp_unavailable():
    sol = solve(PROBLEM, overrides={"alpha": 1.0, "N": 6, "scheme": "spline-c3"})
    plugin, opts = _checker()
    r = plugin.check(sol, opts)
    assert r["pmp"]["available"] is False and "spline-c3" in r["pmp"]["reason"]
    assert r["joints"]["x"]["pmp_agreement"] is None
    assert r["joints"]["x"]["fractions"]["interior"] >= 0.9


def test_radau_costate_is_the_analytic_one():
    """Collocation's default scheme, Radau d = 3: y = +lambda_p / w_p with w_p the points' Radau
    weights (none at t = 0, whose weight is zero) is the analytic costate, and the torque obeys (18)
    as with Hermite-Simpson. Measured (N = 40): largest error 2.9 % of v_c, at the second switch
    (the costate's kink), median 1.6 %; agreement 0.96."""
    p = load_problem(PROBLEM, {"alpha": 0.0, "N": N, "scheme": "collocation"})
    p.solver.update(refine=0, residual_tol="off")  # the bounds at the points only, as in `bang`
    sol = solve(p)
    assert sol.success and sol.parameterization["scheme"] == "radau" and sol.parameterization["degree"] == 3
    plugin, opts = _checker()
    r = plugin.check(sol, opts)
    assert r["pmp"]["available"], r["pmp"]
    t = np.asarray(r["pmp"]["costate_points"]["t"])
    y = np.asarray(r["pmp"]["costate_points"]["y"])[:, 0]
    assert len(t) == 3 * N and t[0] > 0  # every point but t = 0
    err = np.abs(y - analytic_costate(t))
    assert err.max() < 0.04 * VC and np.median(err) < 0.02 * VC
    assert r["joints"]["x"]["pmp_agreement"] >= 0.9 and r["joints"]["x"]["switches"] == 2
    assert sol.costs["J_e"] == pytest.approx(VC**2, rel=5e-3)


def test_maximizer():
    from ocframe_std.pmp_checker import maximizer

    y = np.array([-3.0, -1.0, 0.5, 1.0, 3.0])
    lo, hi = maximizer(y, 1.0, 0.0, -2.0, 4.0)
    elo, ehi = elementary_max(y, 1.0, -2.0, 4.0)
    assert np.array_equal(lo, elo) and np.array_equal(hi, ehi)
    lo, hi = maximizer(y, 1.0, 0.5, -2.0, 4.0)  # clip(soft(y, 1) / 0.5)
    assert np.allclose(lo, [-2.0, 0.0, 0.0, 0.0, 4.0]) and np.array_equal(lo, hi)


def test_structure_blips_and_transitions():
    from ocframe_std.pmp_checker import _structure

    t = np.linspace(0, 1, 101)
    tau = np.where(t < 0.3, 8.0, 0.0)
    tau[50] = 3.0                                     # one-sample blip: ignored
    tau[(t >= 0.3) & (t < 0.32)] = 4.0                # short transition: not a switch
    opts = {"tol_bound": 0.02, "tol_off": 0.02}
    s = _structure(t, tau, -8.0, 8.0, opts, min_arc=0.05)
    assert s["switches"] == 1
    assert s["switch_times"] == pytest.approx([0.31], abs=0.011)
    assert s["fractions"]["interior"] == pytest.approx(0.02, abs=0.011)
    assert sum(s["fractions"].values()) == pytest.approx(1.0)


def test_ocframe_check_writes_checks_json(bang, tmp_path, capsys):
    sol, _ = bang
    d = sol.save(tmp_path / "sol")
    assert run_checks(d) == 0
    text = capsys.readouterr().out
    assert "pmp-bang-off-bang" in text and "PMP (18)" in text
    data = json.loads((d / "checks.json").read_text())
    r = data["pmp-bang-off-bang"]
    assert set(r) >= {"joints", "overall", "options", "pmp"}
    assert set(r["joints"]["x"]) >= {"fractions", "bang_off_bang_fraction", "switches", "arcs", "pmp_agreement"}
    # and through the command line
    (d / "checks.json").unlink()
    p = subprocess.run([sys.executable, "-m", "ocframe.cli", "check", str(d)], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    assert (d / "checks.json").exists()


def test_cost_without_pmp_hook_is_not_applicable(bang, tmp_path):
    """A cost that does not describe its Lagrangian (no ``pmp`` hook) gets no PMP verdict, while
    the torque structure is still reported."""
    sol, r = bang
    d = sol.save(tmp_path / "bang")
    saved = json.loads((d / "solution.json").read_text())
    saved["cost"] = {"plugin": "minimum-time", "options": {}}
    (d / "solution.json").write_text(json.dumps(saved))
    plugin, opts = _checker()
    r2 = plugin.check(Solution.load(d), opts)
    assert r2["pmp"]["available"] is False
    assert r2["pmp"]["reason"].startswith("not applicable: cost plugin 'minimum-time'")
    assert r2["joints"]["x"]["pmp_agreement"] is None
    assert r2["joints"]["x"]["switches"] == r["joints"]["x"]["switches"]


def test_mixed_pmp_hook_mixes_its_parts():
    mixed = _registry.load("costs", "mixed")
    opts = check_options(mixed, {"alpha": 0.25, "E_ref": 2.0, "weights": [4.0, 8.0], "xi": [1.0, 3.0]}, "test")
    xi, c = mixed.pmp(opts, ("a", "b"), {})
    assert np.allclose(xi, [0.375, 1.125]) and np.allclose(c, [1.0, 2.0])
