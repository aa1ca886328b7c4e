"""Plugins from the outside: the tutorial's third-party distribution, registry errors, option errors.

(a) ``examples/plugin-minjerk`` (docs/plugins.md, "Tutorial") is pip-installed here, found through its
    entry point, named from a problem file, solved, and shown to change the optimum; it is uninstalled
    afterwards.
(b) The registry's errors: unknown names, a name provided twice, a plugin object that does not follow
    its protocol, a plugin whose import fails.
(c) Option errors name the plugin, the option and what was expected.
"""
from __future__ import annotations

import importlib
import importlib.metadata as md
import importlib.util
import math
import re
import subprocess
import sys
import textwrap
import tomllib
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

import ocframe.core.registry as _registry
from ocframe import OcframeError, PluginError, solve
from ocframe.plugin import REQUIRED, Option, Plugin, check_options

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "tests" / "data"
EXAMPLE = ROOT / "examples" / "plugin-minjerk"
DIST = "ocframe-minjerk"
MODULE = "ocframe_minjerk"


# ---- (a) the tutorial -----------------------------------------------------------------------------
def _offline_build_possible() -> bool:
    """setuptools can build an editable wheel by itself from 70.1 on; before, it needs `wheel`."""
    from packaging.version import Version

    try:
        import setuptools
    except ImportError:
        return False
    return Version(setuptools.__version__) >= Version("70.1") or importlib.util.find_spec("wheel") is not None


def _pip(*args):
    return subprocess.run([sys.executable, "-m", "pip", "--disable-pip-version-check", *args],
                          capture_output=True, text=True, timeout=300)


def _installed() -> bool:
    try:
        md.distribution(DIST)
        return True
    except md.PackageNotFoundError:
        return False


def _activate_pth_files():
    """What the interpreter does at start-up for the .pth files the install added (an editable
    install is a .pth file), so the module imports in this process too."""
    importlib.invalidate_caches()
    for f in md.distribution(DIST).files or ():
        if f.name.endswith(".pth"):
            path = Path(f.locate())
            for line in path.read_text().splitlines():
                if line.startswith(("import ", "import\t")):
                    exec(line)
                elif line.strip() and not line.startswith("#") and line not in sys.path:
                    sys.path.append(line)
    importlib.invalidate_caches()


def _forget():
    """Drop every in-process trace of the distribution (modules, finders, registry cache)."""
    for name in [m for m in sys.modules if m == MODULE or "ocframe_minjerk" in m]:
        del sys.modules[name]
    sys.meta_path[:] = [f for f in sys.meta_path if "ocframe_minjerk" not in type(f).__module__]
    sys.path[:] = [p for p in sys.path if Path(p) != EXAMPLE]
    for key in [k for k in _registry._loaded if k[1] == "min-jerk"]:
        del _registry._loaded[key]
    importlib.invalidate_caches()


@pytest.fixture(scope="module")
def minjerk_installed():
    """``pip install -e examples/plugin-minjerk`` for this module's tests, uninstalled afterwards.

    Offline (--no-build-isolation) when the venv's setuptools can build the editable wheel alone;
    a venv made by ``python3 -m venv`` on Python 3.11 has setuptools 65 without ``wheel``, and then pip
    builds in isolation, fetching setuptools from the package index.
    """
    if _installed():
        pytest.skip(f"{DIST} is already installed here; this test installs and uninstalls it itself")
    egg_info = EXAMPLE / "ocframe_minjerk.egg-info"
    had_egg_info = egg_info.exists()
    offline = _offline_build_possible()
    res = _pip("install", "--no-deps", *(["--no-build-isolation"] if offline else []), "-e", str(EXAMPLE))
    if res.returncode != 0 and not offline:
        pytest.skip("cannot build examples/plugin-minjerk: this venv's setuptools needs `wheel` to build "
                    "offline, and pip could not fetch a build backend:\n" + res.stderr[-2000:])
    assert res.returncode == 0, res.stdout + res.stderr
    try:
        _activate_pth_files()
        yield
    finally:
        _forget()
        res = _pip("uninstall", "-y", DIST)
        importlib.invalidate_caches()
        if not had_egg_info and egg_info.exists():
            import shutil

            shutil.rmtree(egg_info)
        assert res.returncode == 0, res.stdout + res.stderr
        assert not _installed()


def _swingup(tmp_path, cost: str) -> Path:
    """The pendulum swing-up (tests/data/pendulum_swingup.toml) with another [cost] table."""
    text = (DATA / "pendulum_swingup.toml").read_text()
    text = text.replace('model = "pendulum.toml"', f'model = "{(DATA / "pendulum.toml").as_posix()}"')
    text = text.replace('[cost]\nplugin = "sthenic"\nweights = 1.0', cost)
    assert cost in text
    path = tmp_path / "swingup.toml"
    path.write_text(text)
    return path


def test_tutorial_plugin_is_discovered(minjerk_installed):
    entries = _registry.available("costs")
    assert "min-jerk" in entries
    entry = entries["min-jerk"]
    assert entry.distribution == DIST and entry.value == "ocframe_minjerk:plugin"
    plugin = _registry.load("costs", "min-jerk")
    assert plugin.name == "min-jerk" and set(plugin.options) == {"weights"}
    # ... and by a fresh interpreter, the way `ocframe plugins` runs
    res = subprocess.run([sys.executable, "-m", "ocframe.cli", "plugins"], capture_output=True, text=True,
                         timeout=120)
    assert res.returncode == 0, res.stderr
    assert "min-jerk" in res.stdout and f"ocframe_minjerk:plugin [{DIST}]" in res.stdout


def test_tutorial_plugin_changes_the_optimum(minjerk_installed, tmp_path):
    jerk = solve(_swingup(tmp_path, '[cost]\nplugin = "min-jerk"'), overrides={"N": 16})
    effort = solve(DATA / "pendulum_swingup.toml", overrides={"N": 16})
    assert jerk.success and effort.success
    # min 1/2 int (d3q/dt3)^2 with q, q' fixed at both ends (q'' free, so the jerk is 0 there) is
    # the quintic q = q0 + D (5/2 s^2 - 5/2 s^4 + s^5), s = t/T, with J_j = 60 D^2 / T^5; D = pi,
    # T = 1.5. Quartic spline pieces approach it as N grows (N = 16: 1e-3 relative).
    D, T = math.pi, 1.5
    assert jerk.costs["J_j"] == pytest.approx(60 * D**2 / T**5, rel=2e-3)
    t = np.linspace(0.0, T, 301)
    j, e = jerk.trajectory(t), effort.trajectory(t)
    s = t / T
    np.testing.assert_allclose(j["q"][:, 0], -math.pi / 2 + D * (2.5 * s**2 - 2.5 * s**4 + s**5), atol=2e-3)
    assert jerk.costs["peak_jerk"] == pytest.approx(np.abs(jerk.trajectory()["qddd"]).max(), rel=1e-6)
    assert np.abs(j["q"] - e["q"]).max() > 0.1  # the criterion moves the optimum ...
    assert np.abs(j["tau"] - e["tau"]).max() > 1.0
    # ... and each optimum is the better one for its own criterion
    effort_of_jerk = 0.5 * np.trapezoid(j["tau"][:, 0] ** 2, t)
    assert effort_of_jerk > effort.costs["J_s"] * 1.01


def test_tutorial_plugin_option_errors(minjerk_installed, tmp_path):
    with pytest.raises(OcframeError, match=r"plugin 'min-jerk', option 'weights': expected a number or 1 numbers"):
        solve(_swingup(tmp_path, '[cost]\nplugin = "min-jerk"\nweights = [1.0, 2.0]'))
    with pytest.raises(OcframeError, match=r"plugin 'min-jerk' has no option 'weight'; its options are weights"):
        solve(_swingup(tmp_path, '[cost]\nplugin = "min-jerk"\nweight = 1.0'))


# ---- (b) registry errors --------------------------------------------------------------------------
def test_unknown_name_lists_the_available_ones():
    with pytest.raises(PluginError, match=r"no ocframe\.costs plugin named 'min-snap'; available: "
                                          r"energetic, marker-tracking, (min-jerk, )?minimum-time, mixed, sthenic"):
        _registry.load("costs", "min-snap")
    with pytest.raises(PluginError, match=r"unknown plugin group 'cost'; the groups are costs, constraints"):
        _registry.available("cost")


def test_unknown_name_from_a_problem_file(tmp_path):
    with pytest.raises(PluginError, match=r"no ocframe\.costs plugin named 'min-snap'; available: .*sthenic"):
        solve(_swingup(tmp_path, '[cost]\nplugin = "min-snap"'))


def _fake_entry_points(monkeypatch, *eps):
    """Make importlib.metadata report exactly these (name, value, distribution) in every group."""
    fakes = [SimpleNamespace(name=n, value=v, dist=SimpleNamespace(name=d)) for n, v, d in eps]
    monkeypatch.setattr(md, "entry_points", lambda group=None: list(fakes))
    monkeypatch.setattr(_registry, "_loaded", {})


def test_two_providers_of_one_name(monkeypatch):
    _fake_entry_points(monkeypatch, ("effort", "pkg_a.costs:plugin", "pkg-a"),
                       ("effort", "pkg_b.effort:plugin", "pkg-b"))
    with pytest.raises(PluginError, match=r"ocframe\.costs plugin 'effort' is provided twice: by "
                                          r"pkg_a\.costs:plugin \(distribution pkg-a\) and "
                                          r"pkg_b\.effort:plugin \(distribution pkg-b\)"):
        _registry.load("costs", "effort")


def test_one_distribution_seen_twice_is_one_provider(monkeypatch):
    """An editable install can put a distribution twice on sys.path: not a conflict."""
    _fake_entry_points(monkeypatch, ("sthenic", "ocframe_std.sthenic:plugin", "ocframe"),
                       ("sthenic", "ocframe_std.sthenic:plugin", "ocframe"))
    assert _registry.load("costs", "sthenic").name == "sthenic"


@pytest.fixture
def fake_module(tmp_path, monkeypatch):
    """A module ``fake_ocframe_plugins`` on sys.path with a plugin lacking ``build``."""
    (tmp_path / "fake_ocframe_plugins.py").write_text(textwrap.dedent("""
        from ocframe.plugin import Plugin
        no_build = Plugin("no-build", "a cost that forgot build", {})
        class NoOptions:
            name, description = "no-options", "an object, not a Plugin"
            def build(self, ctx, opts): ...
        no_options = NoOptions()
    """))
    monkeypatch.syspath_prepend(str(tmp_path))
    yield "fake_ocframe_plugins"
    sys.modules.pop("fake_ocframe_plugins", None)


def test_plugin_missing_build_names_the_protocol(monkeypatch, fake_module):
    _fake_entry_points(monkeypatch, ("no-build", f"{fake_module}:no_build", "fake-dist"))
    with pytest.raises(PluginError, match=r"ocframe\.costs plugin 'no-build' \(fake_ocframe_plugins:no_build, "
                                          r"distribution fake-dist\) does not follow the protocol: missing build; "
                                          r"a cost plugin provides name, description, options, build"):
        _registry.load("costs", "no-build")


def test_plugin_object_missing_options(monkeypatch, fake_module):
    _fake_entry_points(monkeypatch, ("no-options", f"{fake_module}:no_options", "fake-dist"))
    with pytest.raises(PluginError, match=r"does not follow the protocol: missing options; a constraint plugin"):
        _registry.load("constraints", "no-options")


@pytest.mark.parametrize("value, error", [
    ("no_such_module_ocframe:plugin", "ModuleNotFoundError"),
    ("ocframe_std.sthenic:no_such_attribute", "AttributeError"),
])
def test_plugin_whose_import_fails(monkeypatch, value, error):
    _fake_entry_points(monkeypatch, ("broken", value, "broken-dist"))
    with pytest.raises(PluginError, match=rf"error loading ocframe\.costs plugin 'broken' from {value} "
                                          rf"\(distribution broken-dist\): {error}"):
        _registry.load("costs", "broken")


def test_a_broken_plugin_does_not_hide_the_others(monkeypatch):
    _fake_entry_points(monkeypatch, ("broken", "no_such_module_ocframe:plugin", "broken-dist"),
                       ("sthenic", "ocframe_std.sthenic:plugin", "ocframe"))
    rows = {(g, n): d for g, n, _, d in _registry.describe()}
    assert rows[("ocframe.costs", "broken")].startswith("BROKEN: error loading")
    assert rows[("ocframe.costs", "sthenic")].startswith("Effort")


# ---- (c) option errors ----------------------------------------------------------------------------
PENDULUM = DATA / "pendulum_swingup.toml"


def _with_constraint(tmp_path, table: str) -> Path:
    text = PENDULUM.read_text().replace('model = "pendulum.toml"', f'model = "{(DATA / "pendulum.toml").as_posix()}"')
    path = tmp_path / "p.toml"
    path.write_text(text + "\n[[constraints]]\n" + textwrap.dedent(table))
    return path


@pytest.mark.parametrize("table, message", [
    # a misnamed option: the valid ones are listed
    ('plugin = "joint-range"\nrange = { swing = [0.0, 90.0] }',
     r"p\.toml: \[\[constraints\]\] #3 \(joint-range\): plugin 'joint-range' has no option 'range'; "
     r"its options are ranges, unit, at"),
    # a number where a pair is expected
    ('plugin = "joint-range"\nranges = { swing = 5.0 }',
     r"plugin 'joint-range', option 'ranges\.swing': expected a pair \[lower, upper\].*given 5\.0"),
    ('plugin = "joint-range"\nranges = { swing = [90.0, 0.0] }',
     r"option 'ranges\.swing': expected a pair \[lower, upper\] with lower <= upper"),
    ('plugin = "torque-bounds"\nlower = [-1.0, -2.0]\nupper = 1.0',
     r"plugin 'torque-bounds', option 'lower': expected a number or 1 numbers, one per actuated joint \(swing\); given 2"),
    ('plugin = "torque-bounds"\nlower = 2.0\nupper = 1.0',
     r"plugin 'torque-bounds', option 'lower': joint swing: lower bound 2\.0 above upper bound 1\.0"),
    ('plugin = "ground-clearance"\nat = "middle"',
     r"plugin 'ground-clearance', option 'at': expected one of 'path', 'all', 'knots', given 'middle'"),
    ('plugin = "energetic"',
     r"no ocframe\.constraints plugin named 'energetic'; available: contact, final-state, ground-clearance"),
    # unknown joints and points: the known ones are listed
    ('plugin = "joint-range"\nranges = { knee = [0.0, 90.0] }',
     r"plugin 'joint-range', option 'ranges': unknown joint 'knee'; the joints are swing"),
    ('plugin = "final-state"\nq_range = { knee = [0.0, 1.0] }',
     r"plugin 'final-state', option 'q_range': unknown joint 'knee'; the joints are swing"),
    ('plugin = "point"\npoint = "knee"\nequal = 0.0\nat = "final"',
     r"plugin 'point', option 'point': unknown point 'knee'; the points are tip, com"),
    ('plugin = "ground-clearance"\npoints = ["tip", "toe"]',
     r"plugin 'ground-clearance', option 'points': unknown point 'toe'; the points are tip, com"),
    ('plugin = "unilateral-contact"\nsupports = ["tip"]',
     r"plugin 'unilateral-contact', option 'supports': expected two point names on the root link"),
    ('plugin = "unilateral-contact"\nsupports = ["tip", "com"]',
     r"plugin 'unilateral-contact', option 'supports': point 'tip' moves: the supports must lie on the root link"),
    ('plugin = "point"\npoint = "tip"\nequal = 0.0\nwithin = [0.0, 1.0]',
     r"plugin 'point', option 'equal': give exactly one of 'equal'.*and 'within'"),
    ('plugin = "point"\npoint = "tip"\nwithin = 0.5',
     r"plugin 'point', option 'within': expected a pair \[lower, upper\]"),
])
def test_constraint_option_errors(tmp_path, table, message):
    with pytest.raises(OcframeError, match=message):
        solve(_with_constraint(tmp_path, table))


def test_cost_option_errors(tmp_path):
    with pytest.raises(OcframeError, match=r"plugin 'sthenic', option 'weights': expected \"normalized\", "
                                           r"a number, or 1 numbers"):
        solve(_swingup(tmp_path, '[cost]\nplugin = "sthenic"\nweights = [1.0, 1.0]'))
    with pytest.raises(OcframeError, match=r"plugin 'sthenic', option 'weights': 'normalized' needs torque limits"):
        solve(_swingup(tmp_path, '[cost]\nplugin = "sthenic"'))
    with pytest.raises(OcframeError, match=r"plugin 'energetic', option 'method': expected one of 'split', "
                                           r"'smooth', given 'exact'"):
        solve(_swingup(tmp_path, '[cost]\nplugin = "energetic"\nmethod = "exact"'))
    with pytest.raises(OcframeError, match=r"plugin 'mixed', option 'alpha': expected a weight in \[0, 1\]"):
        solve(_swingup(tmp_path, '[cost]\nplugin = "mixed"\nalpha = 1.5\nweights = 1.0'))


def test_torque_bounds_string_value(tmp_path):
    path = _with_constraint(tmp_path, 'plugin = "torque-bounds"\nlower = "low"\nupper = 1.0')
    with pytest.raises(OcframeError, match=r"plugin 'torque-bounds', option 'lower': expected a number"):
        solve(path)


def test_build_errors_name_the_problem_file(tmp_path):
    with pytest.raises(OcframeError, match=r"p\.toml: \[\[constraints\]\] #3 \(joint-range\): "
                                           r"plugin 'joint-range', option 'ranges': unknown joint 'knee'"):
        solve(_with_constraint(tmp_path, 'plugin = "joint-range"\nranges = { knee = [0.0, 90.0] }'))


def test_check_options_directly():
    plugin = Plugin("demo", "a demo", {
        "gain": Option(REQUIRED, "the gain", unit="N m", kind="float"),
        "mode": Option("a", "mode", kind="str", choices=("a", "b")),
        "span": Option([0.0, 1.0], "span", unit="rad", kind="pair"),
        "angles": Option(0.0, "angles", kind="floats"),
    })
    assert check_options(plugin, {"gain": 2}, "here") == {"gain": 2.0, "mode": "a", "span": [0.0, 1.0],
                                                         "angles": 0.0}
    out = check_options(plugin, {"gain": 1.0, "span": {"deg": [0, 90]}, "angles": {"deg": [180, 90]}}, "here")
    assert out["span"] == pytest.approx([0.0, math.pi / 2]) and out["angles"] == pytest.approx([math.pi, math.pi / 2])
    with pytest.raises(OcframeError, match=r"here: plugin 'demo' needs option 'gain' \(the gain\)"):
        check_options(plugin, {}, "here")
    with pytest.raises(OcframeError, match=r"here: plugin 'demo' has no option 'gian'; its options are "
                                           r"gain, mode, span, angles"):
        check_options(plugin, {"gian": 1.0}, "here")
    with pytest.raises(OcframeError, match=r"here: plugin 'demo', option 'gain': expected a number in N m, given 'x'"):
        check_options(plugin, {"gain": "x"}, "here")
    with pytest.raises(OcframeError, match=r"option 'gain': expected a number in N m, given True"):
        check_options(plugin, {"gain": True}, "here")
    with pytest.raises(OcframeError, match=r"option 'span': expected a pair \[lower, upper\].* in rad, given \[1\.0\]"):
        check_options(plugin, {"gain": 1.0, "span": [1.0]}, "here")


ROOT = Path(__file__).resolve().parents[1]
PLUGIN_FILES = sorted((ROOT / "plugins" / "ocframe_std").glob("*.py")) + [
    ROOT / "examples" / "plugin-minjerk" / "ocframe_minjerk.py"]


def _ocframe_imports(path):
    """Every ocframe module a file imports, as written ("ocframe", "ocframe.plugin", ...)."""
    import ast

    mods = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            mods.append(node.module)
        elif isinstance(node, ast.Import):
            mods += [a.name for a in node.names]
    return [m for m in mods if m == "ocframe" or m.startswith("ocframe.")]


@pytest.mark.parametrize("path", PLUGIN_FILES, ids=[p.name for p in PLUGIN_FILES])
def test_standard_plugins_use_public_names_only(path):
    """A third party writes any plugin -- a parameterization too -- against the public API, and the
    standard plugins and the tutorial's show it: they import from ``ocframe.plugin`` (or ``ocframe``)
    and nothing else of ocframe, so the layers below may move."""
    bad = [m for m in _ocframe_imports(path) if m not in ("ocframe", "ocframe.plugin")]
    assert not bad, f"{path.name} imports {', '.join(bad)}: import these names from ocframe.plugin"


def test_ocframe_does_not_import_its_plugin_api():
    """ocframe.plugin only re-exports, for plugins: an internal module that imported it would tie
    the layers to the plugin authors' names (import-linter checks only the layers below it)."""
    users = [f"{p.relative_to(ROOT)}" for p in sorted((ROOT / "ocframe").rglob("*.py"))
             if p.name != "plugin.py" and "ocframe.plugin" in _ocframe_imports(p)]
    assert not users, users


def test_plugin_api_names_exist():
    import ocframe.plugin as api

    missing = [n for n in api.__all__ if not hasattr(api, n)]
    assert not missing, missing

def test_mixed_composes_the_installed_sthenic_and_energetic():
    """mixed declares and passes on exactly the options of the plugins the registry provides."""
    mixed, sthenic, energetic = (_registry.load("costs", n) for n in ("mixed", "sthenic", "energetic"))
    assert set(mixed.options) == {"alpha", "E_ref"} | set(sthenic.options) | set(energetic.options)
    for name, opt in {**sthenic.options, **energetic.options}.items():
        assert mixed.options[name] is opt


def test_every_standard_plugin_has_a_row_in_the_docs():
    """docs/plugins.md's table of the standard plugins names every entry point of ocframe's own
    pyproject.toml, in its group and with its module (a plugin added without a row would be found
    by ``ocframe plugins`` but described nowhere)."""
    groups = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["entry-points"]
    page = (ROOT / "docs" / "plugins.md").read_text()
    rows = {}
    for line in page.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) >= 3 and cells[0] in ("costs", "constraints", "parameterizations", "checkers"):
            modules = re.findall(r"`([\w.]+)`", cells[2])
            # "`ocframe_std.spline_c3`, `.collocation`": a leading dot continues the first module's package.
            modules = [m if not m.startswith(".") else modules[0].rsplit(".", 1)[0] + m for m in modules]
            for name in re.findall(r"`([\w-]+)`", cells[1]):
                rows[(cells[0], name)] = modules
    missing = [f"{group} {name} ({target})" for group, eps in groups.items() if group.startswith("ocframe.")
               for name, target in eps.items()
               if target.split(":")[0] not in rows.get((group.removeprefix("ocframe."), name), ())]
    assert not missing, f"docs/plugins.md has no row for: {', '.join(missing)}"
