"""Collocation's defaults (issue 31, items 1 and 3): a collocation problem that sets neither its
scheme nor [solver] residual_tol is solved in Radau d = 3 with the mesh rounds to "auto" (1 % of
the body weight), and solution.json says what was reached; a model without weight gives "auto" no
scale, so the rounds are off and solution.json and the summary say why; a spline problem has no
mesh rounds at all (docs/collocation.md, The defaults)."""
import json
from pathlib import Path

import pytest

from ocframe import load_model, load_problem, solve
from ocframe.cli import main
from ocframe.solver.refine import NO_WEIGHT

DATA = Path(__file__).parent / "data"
CORPUS = Path(__file__).parents[1] / "corpus"


def test_a_collocation_problem_is_radau_d3_with_mesh_rounds_by_default(tmp_path):
    """The double pendulum's swing-up of corpus/swing-up-partial-torque-bounds.toml without the
    file's pins (it keeps Hermite-Simpson for its recorded J): 10 Radau elements of degree 3 leave a
    residual above 1 % of m g, which the rounds split until it is below (measured: 4 rounds)."""
    p = load_problem(CORPUS / "swing-up-partial-torque-bounds.toml")
    p.parameterization.options.pop("scheme")
    p.solver.pop("residual_tol")
    model = load_model(p.model_path)
    target = 0.01 * model.total_mass * model.gravity
    sol = solve(p)
    assert sol.success
    assert sol.parameterization["scheme"] == "radau" and sol.parameterization["degree"] == 3
    rounds = sol.extra["mesh_refinement"]
    assert rounds[0]["elements"] == 10 and rounds[0]["max_residual"] > target
    assert len(rounds) > 1 and rounds[-1]["elements"] > 10
    reached = sol.extra["mesh_target"]
    assert reached["residual_tol"] == pytest.approx(target) and reached["reached"]
    assert sol.extra["physics"]["eom_residual"]["max"] <= target
    saved = json.loads((sol.save(tmp_path / "out") / "solution.json").read_text())
    assert saved["mesh_target"]["reached"] is True and saved["parameterization"]["scheme"] == "radau"


def test_a_passive_swing_on_the_defaults_reaches_the_target_at_once():
    """tests/data/passive_swing.toml sets neither either: Radau d = 3 on N = 2 is within 1 % of m g
    already (measured 0.011 against 0.294 N m), so round 0 checks it and splits nothing."""
    sol = solve(DATA / "passive_swing.toml", overrides={"N": 2})
    assert sol.success and sol.parameterization["scheme"] == "radau"
    assert [r["split"] for r in sol.extra["mesh_refinement"]] == [0]
    assert sol.extra["mesh_target"]["reached"] and sol.extra["mesh_target"]["rounds"] == 0


@pytest.mark.parametrize("given", [None, "auto"])
def test_a_weightless_model_has_no_auto_tolerance_and_says_so(given, capsys, tmp_path):
    """The double integrator (rotor.toml: gravity 0) on collocation: "auto" would refine to a zero
    residual, so the rounds are off and mesh_target gives the reason; J = 6 exactly (u = 6 - 12 t
    is in Radau d = 3's polynomials)."""
    p = load_problem(DATA / "double_integrator.toml", {"scheme": "collocation"})
    if given:  # a file's own "auto" gives the same
        p.solver["residual_tol"] = given
    sol = solve(p)
    assert sol.success and sol.objective == pytest.approx(6.0, rel=1e-9)
    assert sol.parameterization["scheme"] == "radau"
    assert "mesh_refinement" not in sol.extra
    assert sol.extra["mesh_target"] == {"residual_tol": "off", "reason": NO_WEIGHT}
    if given:
        return
    main(["solve", str(DATA / "double_integrator.toml"), "--set", "scheme=collocation", "--out",
          str(tmp_path / "di"), "--no-plots"])
    out = capsys.readouterr().out
    assert "mesh refinement: off" in out and "gravity 0 or no mass" in out
    saved = json.loads((tmp_path / "di" / "solution.json").read_text())
    assert saved["mesh_target"]["reason"] == NO_WEIGHT


def test_a_spline_problem_has_no_mesh_rounds():
    """spline-c3 has no mesh: residual_tol's default is off there, and nothing is recorded."""
    sol = solve(DATA / "double_integrator.toml")
    assert sol.success and sol.objective == pytest.approx(6.0, rel=1e-9)
    assert "mesh_refinement" not in sol.extra and "mesh_target" not in sol.extra


def test_a_degree_given_to_hermite_simpson_is_said_to_have_no_effect(tmp_path):
    """A file that names its Radau degree stays usable with scheme = "hermite-simpson" (the shipped
    somersault's `--set scheme=hermite-simpson` keeps its degree = 5), and the solution says the
    degree did nothing, where it was taken silently before; degree 3 says nothing."""
    said = []
    for degree in (5, 3):
        p = load_problem(DATA / "pendulum_swingup.toml", {"scheme": "collocation", "N": 6})
        p.parameterization.options.update(scheme="hermite-simpson", degree=degree)
        sol = solve(p)
        assert sol.success
        said.append([w for w in sol.extra.get("warnings", []) if "degree" in w])
    assert said[0] == ["option 'degree' = 5 has no effect with scheme = \"hermite-simpson\" (q cubic, q' "
                       "quadratic on each element); scheme = \"radau\" takes a degree"]
    assert said[1] == []
    assert "warnings" not in sol.parameterization  # the warning is the solution's, not a parameter
