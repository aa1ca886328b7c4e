"""ocframe sweep: grids of the double integrator (J = 6 at every point), resume, continuation,
failed points as data, bad sweep files."""
from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from ocframe import OcframeError, Solution, load_problem
from ocframe.sweep.runner import run_sweep
from ocframe.sweep.spec import load_sweep, sweep_points
from ocframe.sweep.starts import perturbed_guess

DATA = Path(__file__).resolve().parent / "data"
DOUBLE_INTEGRATOR = DATA / "double_integrator.toml"


def _sweep_file(tmp_path, extra="", problem=DOUBLE_INTEGRATOR, name="di"):
    path = tmp_path / f"{name}.toml"
    path.write_text(f'problem = "{problem}"\nname = "{name}"\n'
                    '[grid]\nN = [2, 4]\nscheme = ["spline-c3", "collocation"]\n' + extra)
    return path


def _table(out):
    with open(out / "table.csv") as f:
        return list(csv.DictReader(f))


def test_grid_table_and_resume(tmp_path, capsys):
    sweep = _sweep_file(tmp_path)
    out = tmp_path / "out"
    assert run_sweep(sweep, out, workers=2) == 0
    rows = _table(out)
    assert [(r["N"], r["scheme"]) for r in rows] == [("2", "spline-c3"), ("2", "collocation"),
                                                     ("4", "spline-c3"), ("4", "collocation")]
    for r in rows:
        assert float(r["J"]) == pytest.approx(6.0, abs=1e-6)
        assert float(r["J_s"]) == pytest.approx(6.0, abs=1e-6)
        assert r["status"] == "Solve_Succeeded" and r["starts"] == "1" and r["best"] == "0 (own)"
        assert r["optima"] == "1" and r["at_best"] == "1/1"
    assert "| N | scheme | J |" in (out / "table.md").read_text()
    point = out / "N=4_scheme=collocation"
    sol = Solution.load(point)
    assert sol.success and sol.costs["J"] == pytest.approx(6.0, rel=1e-8)
    assert sol.extra["guess"] == "problem guess"
    assert sol.extra["sweep"]["best_start"] == 0
    assert (point / "start-0" / "solution.json").exists()
    first = capsys.readouterr().out
    assert first.count("start-0 (own): Solve_Succeeded") == 4

    # again: nothing is solved, the table is unchanged
    mtime = (point / "solution.json").stat().st_mtime_ns
    assert run_sweep(sweep, out, workers=2) == 0
    again = capsys.readouterr().out
    assert "4 already solved (skipped)" in again and "start-0 (own)" not in again
    assert _table(out) == rows
    assert (point / "solution.json").stat().st_mtime_ns == mtime

    # an interrupted point: one start lost, the other point's file gone -> only what is missing runs
    (point / "solution.json").unlink()
    (out / "N=2_scheme=spline-c3" / "solution.json").unlink()
    import shutil

    shutil.rmtree(out / "N=2_scheme=spline-c3" / "start-0")
    assert run_sweep(sweep, out, workers=2) == 0
    partial = capsys.readouterr().out
    assert partial.count("start-0 (own)") == 1 and "N=2_scheme=spline-c3 start-0" in partial
    assert "2 already solved" in partial
    assert [r["J"] for r in _table(out)] == [r["J"] for r in rows]


def test_continuation_passes_previous_solution(tmp_path):
    sweep = _sweep_file(tmp_path, '[continuation]\nparameter = "N"\n')
    out = tmp_path / "out"
    assert run_sweep(sweep, out, workers=2) == 0
    rows = _table(out)
    assert len(rows) == 4 and all(float(r["J"]) == pytest.approx(6.0, abs=1e-6) for r in rows)
    assert {r["N"]: r["starts"] for r in rows} == {"2": "1", "4": "2"}
    for scheme in ("spline-c3", "collocation"):
        cold = json.loads((out / f"N=4_scheme={scheme}" / "start-0" / "solution.json").read_text())
        cont = json.loads((out / f"N=4_scheme={scheme}" / "start-1" / "solution.json").read_text())
        assert cont["guess"] == f"continuation from {out / f'N=2_scheme={scheme}'}"
        assert cont["success"] and cont["J"] == pytest.approx(6.0, rel=1e-8)
        assert cont["iterations"] <= cold["iterations"]
        first = json.loads((out / f"N=2_scheme={scheme}" / "solution.json").read_text())
        assert first["guess"] == "problem guess"


def test_failed_point_is_recorded(tmp_path):
    problem = tmp_path / "di_maxit.toml"
    problem.write_text(f'extends = "{DOUBLE_INTEGRATOR}"\nmodel = "{DATA / "rotor.toml"}"\n'
                       '[parameters]\nmaxit = 0\n'
                       '[solver]\nipopt = { max_iter = "$maxit" }\n')
    sweep = tmp_path / "fail.toml"
    sweep.write_text(f'problem = "{problem}"\n[grid]\nmaxit = [0, 100]\n[starts]\ncount = 2\n')
    out = tmp_path / "out"
    assert run_sweep(sweep, out, workers=2) == 1
    rows = _table(out)
    assert [r["status"] for r in rows] == ["Maximum_Iterations_Exceeded", "Solve_Succeeded"]
    assert rows[0]["starts"] == "2"
    assert float(rows[1]["J"]) == pytest.approx(6.0, abs=1e-6)
    assert not Solution.load(out / "maxit=0").success  # saved like any other point


def test_sweep_file_errors(tmp_path):
    with pytest.raises(OcframeError, match="not a \\[grid\\] parameter"):
        load_sweep(_sweep_file(tmp_path, '[continuation]\nparameter = "alpha"\n'))
    bad = tmp_path / "bad.toml"
    bad.write_text(f'problem = "{DOUBLE_INTEGRATOR}"\n[grid]\nalpha = [1.0]\n')
    with pytest.raises(OcframeError, match="no such parameter"):
        run_sweep(bad, tmp_path / "out", workers=1)
    bad.write_text(f'problem = "{DOUBLE_INTEGRATOR}"\n[grid]\nN = []\n')
    with pytest.raises(OcframeError, match="non-empty list"):
        load_sweep(bad)
    bad.write_text(f'problem = "{DOUBLE_INTEGRATOR}"\n[grid]\nN = [2]\n[set]\nN = 3\n')
    with pytest.raises(OcframeError, match="both"):
        load_sweep(bad)
    for table, message in (("[starts]\ntime_limit = -5", r"\[starts\] time_limit: expected seconds > 0 per start, given -5"),
                           ("[starts]\ntimeout = 5", r"\[starts\]: unknown key 'timeout'; the keys are count, sd_deg, time_limit"),
                           ("[optima]\nJ_rtol = 0", r"\[optima\] J_rtol: expected a number > 0, given 0"),
                           ("[optima]\nq_tol = 1", r"\[optima\]: unknown key 'q_tol'; the keys are J_rtol, q_tol_deg")):
        bad.write_text(f'problem = "{DOUBLE_INTEGRATOR}"\n[grid]\nN = [2]\n{table}\n')
        with pytest.raises(OcframeError, match=message):
            load_sweep(bad)
    bad.write_text(f'problem = "{DOUBLE_INTEGRATOR}"\n[grid]\nN = [2]\n[starts]\ntime_limit = 30\n'
                   '[optima]\nJ_rtol = 1e-3\nq_tol_deg = 2\n')
    sweep = load_sweep(bad)
    assert (sweep.time_limit, sweep.optima.J_rtol, sweep.optima.q_tol_deg) == (30.0, 1e-3, 2.0)


def test_chains_and_perturbed_guess(tmp_path):
    sweep = load_sweep(_sweep_file(tmp_path, '[continuation]\nparameter = "N"\n'))
    points, chains = sweep_points(sweep, tmp_path)
    assert [[points[i].name for i in c] for c in chains] == [
        ["N=2_scheme=spline-c3", "N=4_scheme=spline-c3"], ["N=2_scheme=collocation", "N=4_scheme=collocation"]]
    handstand = load_problem(Path(__file__).resolve().parents[1] / "examples" / "handstand" / "free.toml")
    g1, g1b, g2 = (perturbed_guess(handstand, k, 10.0) for k in (1, 1, 2))
    assert g1 == g1b and g1 != g2 and g1["final"] == handstand.guess["final"]
    base = np.radians(handstand.guess["initial"]["deg"])
    assert 0 < np.abs(np.asarray(g1["initial"]) - base).max() < np.radians(50)
