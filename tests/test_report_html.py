"""The HTML report's content (ocframe.reports.html), on a real tiny solve: a two-link rod that falls,
hits the floor and pivots on its tip (tests/data/rod_impact.toml, two phases, a unilateral contact,
torque bounds added). What a browser does with the page is tests/test_report_browser.py's."""
import json
import re
import shutil
import subprocess
import sys
import textwrap

import pytest
from conftest import ROOT

DATA = ROOT / "tests" / "data"


def rod_problem(directory):
    """rod_impact.toml with its model's path made absolute and torque bounds on every phase."""
    text = (DATA / "rod_impact.toml").read_text().replace(
        'model = "free_pendulum.toml"', f'model = "{DATA / "free_pendulum.toml"}"')
    text = text.replace("[[phases]]", '[[constraints]]\nplugin = "torque-bounds"\nlower = -40.0\nupper = 40.0\n\n'
                        "[[phases]]", 1)
    path = directory / "rod.toml"
    path.write_text(text)
    return path


@pytest.fixture(scope="module")
def solved(tmp_path_factory):
    """(results directory with report.html, the problem file): solved once for the module."""
    from ocframe import solve
    from ocframe.reports.html import write_report

    base = tmp_path_factory.mktemp("report")
    problem = rod_problem(base)
    sol = solve(problem)
    assert sol.success, sol.status_msg
    out = sol.save(base / "rod")
    write_report(out, problem_file=problem)
    return out, problem


def _data(page):
    return json.loads(re.search(r'<script type="application/json" id="ocf-data">(.*?)</script>', page, re.S).group(1))


def test_the_report_is_self_contained(solved):
    from plotly.offline import get_plotlyjs

    page = (solved[0] / "report.html").read_text()
    bundle = get_plotlyjs()
    assert page.count(bundle) == 1  # plotly.js inlined, once
    # Nothing else names anything on the network (the bundle's own links are its attributions'):
    # no script, style or image to fetch, so the page opens offline.
    ours = page.replace(bundle, "")
    assert not re.search(r"<script[^>]+src=", ours)
    assert "http" not in ours and "//cdn" not in ours
    assert "<link" not in ours
    assert page.count("Plotly.newPlot") >= 5  # stick figure, angles, root, torques, power, forces


def test_the_report_has_the_phases_tables_and_problem(solved):
    out, problem = solved
    page = (out / "report.html").read_text()
    sol = json.loads((out / "solution.json").read_text())
    for ph in sol["phases"]:
        assert f"<td>{ph['phase']['name']}</td>" in page  # the phases table
        assert f"phase {ph['phase']['name']}" in page      # costs and physics by phase
    for name in sol["violations"]:
        assert f"<td>{name}</td>" in page
    assert "equations of motion: largest residual" in page
    assert "smallest normal (N)" in page  # the contacts table of the stick phase
    assert "F_y at end" in page           # the contact force plotted
    assert "<h2>Problem file</h2>" in page and "plugin = &quot;torque-bounds&quot;" in page
    assert str(problem) in page


def test_the_frames_follow_the_model(solved):
    """The stick figure's frames are the model's link segments at the frames' times."""
    import numpy as np

    from ocframe import Solution, load_model

    out, _ = solved
    data = _data((out / "report.html").read_text())
    sol = Solution.load(out)
    model = load_model(DATA / "free_pendulum.toml")
    t = np.asarray(data["t"])
    assert len(t) > 50 and np.all(np.diff(t) >= 0) and t[0] == 0 and t[-1] == pytest.approx(sol.duration, rel=1e-6)
    assert [p["name"] for p in data["phases"]] == ["fall", "stick"]
    k = len(t) // 2
    q = sol.trajectory(t[k:k + 1])["q"]
    tip_end = model.point("distal:tip", q)[0]
    # trace 0 is the one group of links (neither name ends in _l or _u): rod then tip, None-separated
    xs, ys = data["x"][k][0], data["y"][k][0]
    assert xs[2] is None and xs[5] is None
    assert [xs[4], ys[4]] == pytest.approx(tip_end, abs=2e-3)  # the saved grid is interpolated near t
    assert data["moving"] == [0, 1, 2]
    assert data["timePlots"] == ["ocf-angles", "ocf-root", "ocf-torques", "ocf-power", "ocf-forces"]


def test_torque_bounds_and_power_are_plotted(solved):
    page = (solved[0] / "report.html").read_text()
    torques = _plotly_data(page, "ocf-torques")
    bounds = [tr for tr in torques if tr["name"] == "bend bound"]  # torque-bounds' lower and upper
    assert sorted(tr["y"][0] for tr in bounds) == [-40.0, 40.0]
    assert {tr["line"]["color"] for tr in torques} == {torques[0]["line"]["color"]}  # the joint's colour
    assert {tr["line"].get("dash") for tr in bounds} == {"dash"}
    assert '"text":"Joint power (q\'\\u00b7\\u03c4)"' in page


def test_report_command_and_bad_directories(solved, tmp_path, capsys):
    from ocframe.cli import main

    out, problem = solved
    copy = tmp_path / "copy"
    shutil.copytree(out, copy)
    (copy / "report.html").unlink()
    shutil.copy(problem, copy / "rod.toml")  # a problem file in the directory is shown by default
    assert main(["report", str(copy)]) == 0
    assert capsys.readouterr().out.strip() == str(copy / "report.html")
    assert "plugin = &quot;torque-bounds&quot;" in (copy / "report.html").read_text()

    assert main(["report", str(tmp_path / "nothing")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "nothing: no such directory; give a directory written by ocframe solve" in err
    (tmp_path / "empty").mkdir()
    assert main(["report", str(tmp_path / "empty")]) == 2
    err = capsys.readouterr().err.strip()
    assert "empty: not a results directory (solution.json missing)" in err and "Traceback" not in err
    assert main(["report", str(copy), "--problem", str(tmp_path / "no.toml")]) == 2
    assert "--problem" in capsys.readouterr().err


def test_sweep_index_links_the_points_and_maps_the_optima(solved, tmp_path):
    """A sweep directory (points as subdirectories with the sweep's record of their starts, and
    table.csv): index.html links every point's report, which it writes, and plots each start's J."""
    from ocframe.reports.html import report

    out, _ = solved
    sweep = tmp_path / "sweep"
    names = ["N=6_a=1", "N=6_a=2"]
    for k, name in enumerate(names):
        shutil.copytree(out, sweep / name)
        (sweep / name / "report.html").unlink()
        d = json.loads((sweep / name / "solution.json").read_text())
        d["sweep"] = {"point": name, "best_start": 0,
                      "starts": [{"start": 0, "J": d["J"]}, {"start": 1, "J": d["J"] + 1.0}, {"start": 2, "J": None}],
                      "optima": [{"J": d["J"], "count": 1, "starts": [0], "best_start": 0},
                                 {"J": d["J"] + 1.0, "count": 1, "starts": [1], "best_start": 1}]}
        (sweep / name / "solution.json").write_text(json.dumps(d))
    (sweep / "table.csv").write_text("N,a,J,status\n6,1,1.5,Solve_Succeeded\n6,2,2.5,Solve_Succeeded\n")
    index = report(sweep)
    assert index == sweep / "index.html"
    page = index.read_text()
    for name in names:
        assert f"href='{name}/report.html'" in page and (sweep / name / "report.html").is_file()
    assert "(1 start: 0)" in page and "(1 start: 1); 1 not converged" in page  # analysis.optima.describe's line
    assert "<td>Solve_Succeeded</td>" in page and "<th>status</th>" in page
    traces = _plotly_data(page, "ocf-optima")
    J = [json.loads((sweep / n / "solution.json").read_text())["J"] for n in names]
    assert [(tr["name"], tr["x"]) for tr in traces] == [("optimum 1", names), ("optimum 2", names)]
    # J relative to the point's best: 0 for optimum 1
    assert traces[0]["y"] == [0, 0] and traces[1]["y"] == pytest.approx([1.0 / j for j in J])
    assert traces[1]["text"] == [f"start 1: J = {j + 1.0:.6g}" for j in J]  # start 2 has no J: no mark


def _plotly_data(page, div_id):
    """The traces a page's Plotly.newPlot gives the div ``div_id``."""
    at = re.search(r'Plotly\.newPlot\(\s*"' + re.escape(div_id) + r'",\s*', page).end()
    return json.JSONDecoder().raw_decode(page, at)[0]


def test_solution_shows_its_report_in_a_notebook(solved):
    import html

    from ocframe import Solution

    sol = Solution.load(solved[0])
    shown = sol._repr_html_()
    assert shown.startswith("<table>") and "<iframe srcdoc=" in shown
    srcdoc = html.unescape(re.search(r'srcdoc="([^"]*)"', shown).group(1))
    assert srcdoc.startswith("<!DOCTYPE html>") and 'id="ocf-slider"' in srcdoc


def test_a_plain_import_ocframe_shows_the_report_in_a_notebook(solved, tmp_path):
    """After ``import ocframe`` alone, in a fresh process, a Solution's repr holds the report drawn
    from it (not a saved report.html: the copy has none); ocframe.reports.html and Plotly are
    imported by that first repr, not by ``import ocframe``."""
    copy = tmp_path / "no-report"
    shutil.copytree(solved[0], copy, ignore=shutil.ignore_patterns("report.html"))
    script = textwrap.dedent(f"""
        import html, re, sys
        import ocframe
        loaded = sorted(m for m in sys.modules if m == "plotly" or m.startswith("ocframe.reports"))
        assert not loaded, loaded
        shown = ocframe.Solution.load({str(copy)!r})._repr_html_()
        assert shown.startswith("<table>") and "<iframe srcdoc=" in shown, shown[:2000]
        page = html.unescape(re.search(r'srcdoc="([^"]*)"', shown).group(1))
        assert page.startswith("<!DOCTYPE html>") and 'id="ocf-slider"' in page and 'id="ocf-stick"' in page
        assert "ocframe.reports.html" in sys.modules
        print("shown", len(shown))
    """)
    run = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, cwd=tmp_path)
    assert run.returncode == 0 and "shown" in run.stdout, run.stderr[-3000:]


def test_solve_with_report_writes_it_with_the_problem_file(tmp_path, capsys):
    from ocframe.cli import main

    problem = rod_problem(tmp_path)
    assert main(["solve", str(problem), "--out", str(tmp_path / "out"), "--no-plots", "--report"]) == 0
    assert f"report: {tmp_path / 'out' / 'report.html'}" in capsys.readouterr().err
    page = (tmp_path / "out" / "report.html").read_text()
    assert "<h2>Problem file</h2>" in page and str(problem) in page and 'id="ocf-stick"' in page


def test_without_its_model_the_report_keeps_the_plots(solved, tmp_path):
    """A model file moved since the solve costs the stick figure, never the plots and tables."""
    from ocframe.reports.html import write_report

    copy = tmp_path / "moved"
    shutil.copytree(solved[0], copy)
    d = json.loads((copy / "solution.json").read_text())
    d["model_path"] = str(tmp_path / "gone.toml")
    (copy / "solution.json").write_text(json.dumps(d))
    page = write_report(copy).read_text()
    assert 'id="ocf-stick"' not in page and "No stick figure" in page
    assert _data(page)["x"] == [] and len(_data(page)["t"]) > 50  # the slider still moves the cursors
    assert "Plotly.newPlot" in page and "<h2>Physics report</h2>" in page
    assert "<h2>Problem file</h2>" not in page  # none given, none in the directory
