"""Figures of a saved solution: a real tiny handstand solve (N = 3), plotted, and degraded inputs."""
import json
import shutil

import pytest
from conftest import HANDSTAND_MODEL, ROOT

PNG_MIN_BYTES = 10_000


@pytest.fixture(scope="module")
def saved(tmp_path_factory):
    from ocframe import solve

    sol = solve(ROOT / "examples" / "handstand" / "free.toml", overrides={"N": 3})
    out = tmp_path_factory.mktemp("hs3")
    sol.save(out)
    # The solver may or may not record these yet: make sure the full set of figures is exercised.
    path = out / "solution.json"
    d = json.loads(path.read_text())
    d.setdefault("model_path", str(HANDSTAND_MODEL))
    d.setdefault("torque_limits", {j: [-100.0, 100.0] for j in d["joint_names"]})
    path.write_text(json.dumps(d))
    return out


def test_plot_solution_writes_all_figures(saved):
    from PIL import Image

    from ocframe.reports.plots import plot_solution

    paths = plot_solution(saved)
    names = sorted(p.name for p in paths)
    assert names == ["contact.png", "stick.gif", "stick.png", "torques.png"]
    for p in paths:
        assert p.parent == saved and p.exists()
        if p.suffix == ".png":
            assert p.stat().st_size > PNG_MIN_BYTES, p
            with Image.open(p) as im:
                assert im.format == "PNG" and min(im.size) > 300
    with Image.open(saved / "stick.gif") as im:
        assert im.n_frames > 1


def test_figure_workers_draw_the_same_figures(saved, tmp_path):
    """`ocframe solve` draws its figures in two worker processes, each a share of them: the shares
    cover every figure, and together they write what plot_solution writes by itself, byte for byte
    for the PNGs (the same code on the same data)."""
    from ocframe.cli import FIGURE_SHARES, draw_figures, figure_workers
    from ocframe.reports.plots import FIGURES, plot_solution

    assert sorted(sum(FIGURE_SHARES, ())) == sorted(FIGURES)
    d = tmp_path / "workers"
    shutil.copytree(saved, d)
    for f in list(d.glob("*.png")) + list(d.glob("*.gif")):
        f.unlink()
    workers = figure_workers(HANDSTAND_MODEL)
    try:
        drawn = draw_figures(d, workers)
    finally:
        if workers is not None:
            workers.shutdown()
    alone = plot_solution(saved)
    assert sorted(p.name for p in drawn) == sorted(p.name for p in alone)
    for p in alone:
        if p.suffix == ".png":
            assert (d / p.name).read_bytes() == p.read_bytes(), p.name


def test_plot_solution_rejects_an_unknown_figure(saved):
    from ocframe.reports.plots import plot_solution

    with pytest.raises(ValueError, match="unknown figures.*torque"):
        plot_solution(saved, figures=("torque",))


def test_no_pyplot_figures_leak(saved):
    import matplotlib.pyplot as plt

    from ocframe.reports.plots import plot_solution

    before = len(plt.get_fignums())
    plot_solution(saved, gif=False)
    assert len(plt.get_fignums()) == before


def test_degrades_without_model_and_bounds(saved, tmp_path):
    from ocframe.reports.plots import plot_solution

    d = tmp_path / "bare"
    shutil.copytree(saved, d)
    for f in d.glob("*.png"):
        f.unlink()
    (d / "stick.gif").unlink(missing_ok=True)  # written only if test_plot_solution_writes_all_figures ran first
    data = json.loads((d / "solution.json").read_text())
    data.pop("model_path", None)
    data.pop("torque_limits", None)
    (d / "solution.json").write_text(json.dumps(data))
    names = sorted(p.name for p in plot_solution(d))
    assert names == ["contact.png", "torques.png"]


def test_plot_comparison(saved, tmp_path):
    from ocframe.reports.compare import plot_comparison

    other = tmp_path / "other"
    shutil.copytree(saved, other)
    t = plot_comparison([saved, other], tmp_path / "cmp_torques.png")
    s = plot_comparison([saved, other], tmp_path / "cmp_stick.png", kind="stick")
    for p in (t, s):
        assert p.exists() and p.stat().st_size > PNG_MIN_BYTES
    with pytest.raises(ValueError):
        plot_comparison([saved], tmp_path / "x.png", kind="nope")
