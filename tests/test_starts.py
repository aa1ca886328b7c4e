"""Parallel starts of one solve (ocframe.sweep.multistart): `ocframe solve --starts K`, [starts]."""
import json
import math
from pathlib import Path

import pytest

from ocframe.cli import main
from ocframe.core.errors import OcframeError
from ocframe.problem.files import load_problem
from ocframe.sweep import multistart
from ocframe.sweep.multistart import best_start, solve_starts, summary_line

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "tests" / "data"
DI = DATA / "double_integrator.toml"  # J = 6 from every start
HANDSTAND = ROOT / "examples" / "handstand" / "free.toml"


def _solve(args, capsys):
    code = main(["solve", *map(str, args), "--no-plots"])
    out = capsys.readouterr()
    return code, out.out, out.err


def test_k_starts_are_k_solves_and_the_best_is_kept(tmp_path):
    sol = solve_starts(DI, {}, 3, 20.0, workers=2, starts_dir=tmp_path)
    rec = sol.extra["starts"]
    assert rec["count"] == 3 and len(rec["runs"]) == 3
    assert [r["start"] for r in rec["runs"]] == [0, 1, 2]
    assert [r["kind"] for r in rec["runs"]] == ["own", "perturbed", "perturbed"]
    assert all(r["success"] and r["iterations"] >= 1 for r in rec["runs"])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["start-0", "start-1", "start-2"]
    # the double integrator has one optimum: every start reaches it, the lowest start is kept
    assert [g["count"] for g in rec["optima"]] == [3]
    assert rec["best_start"] == 0 and sol.success
    assert sol.costs["J"] == pytest.approx(6.0, rel=1e-6)
    assert sol.costs["J"] == pytest.approx(min(r["J"] for r in rec["runs"]), rel=1e-9)
    assert summary_line(rec).startswith("3 starts reached one optimum, J = 6")


def test_cli_starts_write_the_optima_in_solution_json(tmp_path, capsys):
    code, out, err = _solve([DI, "--starts", "2", "--out", tmp_path], capsys)
    assert code == 0
    d = json.loads((tmp_path / "solution.json").read_text())
    assert d["starts"]["count"] == 2
    assert [(g["count"], g["starts"]) for g in d["starts"]["optima"]] == [(2, [0, 1])]
    assert d["J"] == pytest.approx(d["starts"]["optima"][0]["J"])
    assert (tmp_path / "starts" / "start-1" / "solution.json").exists()
    assert "2 starts reached one optimum" in out.splitlines()[-1]
    assert "start 1 (perturbed)" in err


def test_starts_from_the_problem_file(tmp_path, capsys):
    f = tmp_path / "di.toml"
    f.write_text(f'extends = "{DI}"\n[starts]\ncount = 2\nsd_deg = 5.0\n')
    assert load_problem(f).starts == {"count": 2, "sd_deg": 5.0}
    code, out, _ = _solve([f, "--out", tmp_path / "out"], capsys)
    d = json.loads((tmp_path / "out" / "solution.json").read_text())
    assert code == 0 and d["starts"]["count"] == 2 and d["starts"]["sd_deg"] == 5.0
    # --starts overrides the file: one start is a plain solve
    code, out, _ = _solve([f, "--out", tmp_path / "one", "--starts", "1"], capsys)
    assert code == 0 and "starts" not in json.loads((tmp_path / "one" / "solution.json").read_text())


@pytest.mark.parametrize("table, fragment", [
    ("[starts]\ncount = 0\n", "[starts] count: expected an integer >= 1"),
    ("[starts]\nseeds = 2\n", "[starts]: unknown key 'seeds'; the keys are count, sd_deg, time_limit"),
    ("[starts]\nsd_deg = -1\n", "[starts] sd_deg"),
    ("[starts]\ntime_limit = 0\n", "[starts] time_limit"),
])
def test_bad_starts_tables_are_refused(tmp_path, table, fragment):
    f = tmp_path / "di.toml"
    f.write_text(f'extends = "{DI}"\n{table}')
    with pytest.raises(OcframeError, match=r"di\.toml") as exc:
        load_problem(f)
    assert fragment in str(exc.value)


def test_one_start_is_a_plain_solve(tmp_path, capsys, monkeypatch):
    def no_pool(*a, **k):
        raise AssertionError("one start must not start a pool")

    monkeypatch.setattr(multistart, "solve_starts", no_pool)
    code_a, out_a, _ = _solve([DI, "--out", tmp_path / "a"], capsys)
    code_b, out_b, _ = _solve([DI, "--out", tmp_path / "b", "--starts", "1"], capsys)
    assert code_a == code_b == 0
    a, b = (json.loads((tmp_path / x / "solution.json").read_text()) for x in "ab")
    for d in (a, b):
        for key in ("wall_time_s", "cpu_time_s", "eval_time_s", "build_time_s"):
            d.pop(key)
    assert a == b and "starts" not in a
    assert "starts:" not in out_b
    assert (tmp_path / "a" / "trajectory.csv").read_text() == (tmp_path / "b" / "trajectory.csv").read_text()


def test_scheduler_needs_several_starts(capsys):
    code, _, err = _solve([DI, "--scheduler", "local"], capsys)
    assert code == 2 and "--starts K >= 2" in err


def test_the_disagreement_line():
    rec = {"count": 4, "best_start": 2, "optima": [
        {"J": 0.1763, "count": 2, "starts": [2, 3], "best_start": 2},
        {"J": 0.2280, "count": 1, "starts": [0], "best_start": 0}]}
    assert summary_line(rec) == ("3 of 4 starts reached 2 distinct optima: J = 0.1763 (2 starts), 0.228 (1); "
                                 "1 did not converge; kept the best (start 2)")
    assert summary_line({"count": 2, "best_start": 1, "optima": []}) == "2 starts: none converged; kept the lowest J (start 1)"


def test_success_comes_before_a_lower_J():
    starts = [{"start": 0, "dir": "a", "success": False, "J": 0.1},
              {"start": 1, "dir": "b", "success": True, "J": 0.3},
              {"start": 2, "dir": "c", "success": True, "J": 0.3 * (1 + 1e-12)},
              {"start": 3, "dir": None, "success": False, "J": None}]
    assert best_start(starts)["start"] == 1
    assert best_start([{"start": 0, "dir": None, "success": False, "J": None}]) is None


def test_handstand_starts_that_disagree_say_so(tmp_path, capsys):
    """The free handstand at N = 5 has several local optima (docs/handstand.md): the best start is
    kept and, when the starts reach more than one, the summary's last line says how many."""
    code, out, err = _solve([HANDSTAND, "--set", "N=5", "--set", "alpha=0.01", "--set", "mode=knots",
                             "--starts", "3", "--out", tmp_path], capsys)
    assert code == 0
    d = json.loads((tmp_path / "solution.json").read_text())
    rec = d["starts"]
    assert len(rec["runs"]) == 3
    done = [r["J"] for r in rec["runs"] if r["success"]]
    assert d["J"] == pytest.approx(min(done), rel=1e-9)
    assert sum(g["count"] for g in rec["optima"]) == len(done)
    assert [g["J"] for g in rec["optima"]] == sorted(g["J"] for g in rec["optima"])
    line = out.splitlines()[-1]
    assert line.startswith("starts: 3 starts reached")
    assert ("distinct optima" in line) == (len(rec["optima"]) > 1)
    assert all(math.isfinite(g["distance_to_best_deg"]) for g in rec["optima"])
