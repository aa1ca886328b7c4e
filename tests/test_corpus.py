"""The quick part of the regression corpus (corpus/, benchmarks/corpus.py): each quick problem file
reaches the J of corpus/expected.toml within its tolerance and in at most twice its iteration
budget, and every bad file is refused by the CLI in one line naming the file (exit status 2, no
traceback). Run in this process through ocframe.cli.main, as `ocframe solve FILE` would.

Also the fixes the corpus found, each on its own: equal torque bounds make the joint passive (and
the summary says so), fixed phases that add up to the total duration, a guess from a solution of
another model of the same body, and no traceback for an input ocframe did not foresee."""
from __future__ import annotations

import importlib.util
import json
import re
import sys
from pathlib import Path

import pytest

from ocframe import load_problem, solve
from ocframe.cli import main

ROOT = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location("corpus_runner", ROOT / "benchmarks" / "corpus.py")
corpus = importlib.util.module_from_spec(_spec)
sys.modules[_spec.name] = corpus  # its dataclasses look their module up
_spec.loader.exec_module(corpus)
CASES = corpus.load_cases()
QUICK = [c for c in CASES if c.kind == "solve" and c.quick and not c.needs]
BAD = [c for c in CASES if c.kind == "bad"]


def _solve_cli(path, out, capsys, *extra):
    rc = main(["solve", str(path), "--no-plots", "--out", str(out), *extra])
    return rc, capsys.readouterr()


@pytest.mark.parametrize("case", QUICK, ids=lambda c: c.file)
def test_quick_case(case, tmp_path, capsys):
    rc, _ = _solve_cli(corpus.CORPUS / case.file, tmp_path, capsys)
    d = json.loads((tmp_path / "solution.json").read_text())
    res = corpus._judge_solve(corpus.Result(case, "optimal" if d["success"] else f"ipopt {d['status']}",
                                            J=float(d["objective"]), iterations=int(d["iterations"])))
    assert rc == 0
    assert res.verdict in ("ok", "slow"), f"{case.file}: {res.detail} (J = {res.J}, {res.iterations} iterations)"


@pytest.mark.parametrize("case", BAD, ids=lambda c: c.file)
def test_bad_file_one_line(case, tmp_path, capsys):
    class Proc:  # what _judge_bad reads of a finished process
        pass

    proc = Proc()
    proc.returncode, captured = _solve_cli(corpus.CORPUS / case.file, tmp_path, capsys)
    proc.stdout, proc.stderr = captured.out, captured.err
    res = corpus._judge_bad(case, proc, 0.0)
    assert res.verdict == "ok", res.detail


def test_every_file_has_an_entry():
    assert {c.file for c in CASES} == {p.name for p in corpus.CORPUS.glob("*.toml")} - {"expected.toml"}


# ---- equal torque bounds: a passive joint ---------------------------------------------------------------
def test_equal_torque_bounds_make_the_joint_passive():
    """Dense mode holds the torque rows between the knots as well, where the torque is an
    interpolant: held as rows tau = 0 they outnumbered its variables ("too few degrees of
    freedom"). Fixed, the problem is the passive-grip giant circle's, to the iteration."""
    sol = solve(corpus.CORPUS / "giant-grip-bounds.toml", overrides={"mode": "dense", "N": 12})
    ref = solve(ROOT / "examples" / "giant-circle" / "giant.toml",
                overrides={"mode": "dense", "N": 12, "scheme": "hermite-simpson", "residual_tol": "off"})
    assert sol.success and ref.success
    assert sol.objective == pytest.approx(ref.objective, rel=1e-6)
    assert any("grip" in w and "passive" in w for w in sol.extra["warnings"])
    tau = sol.trajectory(sol.grid())["tau"][:, 0]
    assert abs(tau).max() < 1e-9


def test_equal_torque_bounds_say_so_in_the_summary(tmp_path, capsys):
    rc, out = _solve_cli(corpus.CORPUS / "swing-equal-torque-bounds.toml", tmp_path, capsys)
    assert rc == 0
    assert "WARNING: torque bounds lower = upper on shoulder (torque 0 N m)" in out.out


# ---- fixed phases and a total duration ------------------------------------------------------------------
def test_total_duration_equal_to_fixed_phases():
    sol = solve(corpus.CORPUS / "total-duration-sum.toml")
    assert sol.success and sol.objective == pytest.approx(6.0, rel=1e-8)


def test_total_duration_not_the_fixed_phases_sum(tmp_path):
    bad = tmp_path / "p.toml"
    bad.write_text(f'extends = "{corpus.CORPUS / "total-duration-sum.toml"}"\nduration = 1.0001\n')
    with pytest.raises(Exception, match=r"p.toml: duration: the phases' fixed durations add up to 1 s"):
        load_problem(bad)


# ---- a guess from another model of the same body ---------------------------------------------------------
def test_guess_across_fixed_and_floating_roots(tmp_path):
    fixed = solve(corpus.CORPUS / "handstand-collocation.toml")
    floating = solve(corpus.CORPUS / "handstand-floating.toml")
    fixed.save(tmp_path / "fixed")
    floating.save(tmp_path / "floating")
    one = solve(corpus.CORPUS / "handstand-floating-from-fixed.toml", overrides={"start": str(tmp_path / "fixed")})
    other = solve(corpus.CORPUS / "handstand-fixed-from-floating.toml", overrides={"start": str(tmp_path / "floating")})
    # The fixed-root optimum is a point of the floating problem (its root held where the fixed one is)...
    assert one.success and one.objective == pytest.approx(fixed.objective, rel=1e-6)
    assert one.iterations < 30
    # ...and the floating one's joints a start of the fixed problem that reaches it.
    assert other.success and other.objective == pytest.approx(floating.objective, rel=1e-6)


def test_guess_from_other_model_lacking_coordinates(tmp_path):
    """A coordinate the solution lacks and cannot be placed by kinematics needs the file's postures."""
    sol = solve(ROOT / "tests" / "data" / "double_integrator.toml")
    sol.save(tmp_path / "rotor")
    p = tmp_path / "p.toml"
    p.write_text(f'extends = "{corpus.CORPUS / "swing-up-equal-range.toml"}"\n[guess]\nfrom = "rotor"\n')
    with pytest.raises(Exception, match=r"\[guess\] from rotor: .* shoulder, elbow are not in it.*give \[guess\] initial"):
        solve(p)


# ---- no traceback ------------------------------------------------------------------------------------------
def test_unexpected_failure_is_one_line(tmp_path, capsys, monkeypatch):
    import ocframe.solver.driver as driver

    def boom(*a, **k):
        raise IndexError("index 3 is out of bounds for axis 1 with size 2")

    monkeypatch.setattr(driver, "solve", boom)
    monkeypatch.delenv("OCFRAME_DEBUG", raising=False)
    rc, out = _solve_cli(corpus.CORPUS / "double-integrator.toml", tmp_path, capsys)
    lines = [ln for ln in out.err.splitlines() if not ln.startswith("solving ")]
    assert rc == 2 and len(lines) == 1 and "Traceback" not in out.err
    assert lines[0].startswith("ocframe: error: double-integrator.toml: solve failed in ")
    assert "IndexError: index 3" in lines[0] and "OCFRAME_DEBUG=1" in lines[0]
    monkeypatch.setenv("OCFRAME_DEBUG", "1")
    with pytest.raises(IndexError):
        main(["solve", str(corpus.CORPUS / "double-integrator.toml"), "--no-plots", "--out", str(tmp_path)])


# ---- a model with no actuated coordinate --------------------------------------------------------------------
def test_model_with_nothing_actuated_solves_saves_and_loads(tmp_path, capsys):
    """A model whose coordinates are all passive (a floating rod) has tau with no column: collocation
    places no torque, the CSV has no tau_ column, the loaded solution reads tau as (points, 0), the
    figures skip the torque plot and the report has none. Its fall takes sqrt(2 h / g)."""
    from ocframe import Solution

    rc, out = _solve_cli(corpus.CORPUS / "one-link.toml", tmp_path, capsys)
    assert rc == 0 and "Traceback" not in out.err
    header = (tmp_path / "trajectory.csv").read_text().splitlines()[0].split(",")
    assert "q_root_y" in header and not any(h.startswith("tau_") for h in header)
    sol = Solution.load(tmp_path)
    assert sol.success and sol.actuated_names == []
    assert sol.objective == pytest.approx((2 * 1.0 / 9.81) ** 0.5, rel=1e-5)
    traj = sol.trajectory()
    assert traj["tau"].shape == (len(traj["t"]), 0)
    assert main(["plot", str(tmp_path), "--no-gif"]) == 0
    assert not (tmp_path / "torques.png").exists() and (tmp_path / "stick.png").exists()


# ---- bounds for some joints only --------------------------------------------------------------------------
@pytest.mark.parametrize("mode", ["knots", "dense"])
def test_torque_bounds_table_naming_some_joints(mode, tmp_path):
    """A table lower/upper = { joint = value } that leaves a joint out gives that joint no bound:
    its rows (-inf, tau, inf) are no constraint (they reached Pyomo as (None, body, None), which it
    refuses), and the named joint's bound holds."""
    p = tmp_path / "p.toml"
    p.write_text(f'extends = "{corpus.CORPUS / "swing-up-partial-torque-bounds.toml"}"\n'
                 f'[parameterization]\nplugin = "collocation"\nN = 10\nmode = "{mode}"\n'
                 'scheme = "hermite-simpson"\n')  # the base file's scheme: its J (extends replaces the table)
    sol = solve(p)
    assert sol.success and sol.objective == pytest.approx(23.7758, rel=1e-5)
    tau = sol.trajectory(sol.grid())["tau"]
    assert tau[:, 1].max() == pytest.approx(12.0, abs=1e-4) and tau[:, 1].min() >= -12.0 - 1e-4
    assert tau[:, 0].max() > 8.0  # the shoulder is free (7.4 N m at most without the elbow's bound)
    # Each bound on a torque variable became the variable's bounds (docs/problems.md): the elbow's only.
    tau_var = sol.built.transcription.model.tau
    assert {tau_var[p, 0].bounds for p, j in tau_var if j == 0} == {(None, None)}
    assert (-12.0, 12.0) in {tau_var[p, 1].bounds for p, j in tau_var if j == 1}


def test_torque_bounds_table_naming_no_joint(tmp_path):
    """A table that names no joint bounds nothing: the constraint has no row, the optimum is the
    base file's."""
    p = tmp_path / "p.toml"
    p.write_text(f'extends = "{corpus.CORPUS / "swing-up-partial-torque-bounds.toml"}"\n'
                 '[[constraints]]\nplugin = "torque-bounds"\nlower = {}\n')
    sol = solve(p)
    assert sol.success and sol.objective == pytest.approx(23.7758, rel=1e-5)


# ---- more input users write wrong: one line naming the key --------------------------------------------------
@pytest.mark.parametrize("text, words", [
    ("constraints = 3", "constraints: expected [[constraints]] tables"),
    ("parameters = 3", "parameters: expected a table"),
    ("guess = 3", "guess: expected a table"),
    ("model = 3", "model: expected a file name"),
    ("report = 3", "report: expected a table"),
    ("constraints = [3]", "constraints #1: expected a [[constraints]] table"),
    ("[solver]\nrefine = 2.5", "[solver] refine: expected an integer >= 0"),
    ("[solver]\nmesh_rounds = -1", "[solver] mesh_rounds: expected an integer >= 0"),
    ("[solver]\nresidual_tol = \"autp\"", "[solver] residual_tol: expected a positive residual in N m, \"auto\" or \"off\""),
    ("[solver]\nringing_tol = 0", "[solver] ringing_tol: expected a positive force in N"),
    ("[solver]\nhold_margin = -0.1", "[solver] hold_margin: expected a fraction >= 0"),
    ("[solver]\nhessian = \"bfgs\"", "[solver] hessian: expected \"exact\" or \"limited-memory\""),
    ("[solver]\nipopt = 3", "[solver] ipopt: expected a table of Ipopt's options"),
    ("[solver]\nrefin = 3", "[solver]: unknown key 'refin'; the keys are hessian, ipopt, refine"),
    # the guess is read when the problem is built
    ("[guess]\npostures = { t = 0.5, q = [0.5] }", "[guess] postures: expected a list of tables"),
    ("[guess]\npostures = [{ t = -0.1, q = [0.5] }]", "[guess] postures[0].t: expected a time >= 0 in seconds, given -0.1"),
    ("[guess]\npostures = [{ t = \"half\", q = [0.5] }]", "[guess] postures[0].t: expected a time >= 0"),
    ("[guess]\npostures = [{ t = 0.5, q = [0.5], qd = [0.0] }]", "[guess] postures[0]: expected a table { t = <s>, q"),
    ("[guess]\ninitial = [0.0]\npostures = [{ t = 0.0, q = [0.5] }]", "[guess]: two postures at t = 0 s"),
])
def test_bad_tables_are_refused_in_one_line(tmp_path, text, words):
    """Refused naming the file and the key: the tables by load_problem, before any solve (a [solver]
    value was read only after the first one, by float()), the guess's postures when it is built."""
    p = tmp_path / "p.toml"
    p.write_text(f'extends = "{corpus.CORPUS / "double-integrator.toml"}"\n{text}\n')
    with pytest.raises(Exception, match="^p.toml: " + re.escape(words)):
        solve(p)
