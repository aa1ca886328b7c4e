"""Shared fixtures. Keep small: one concern per fixture."""
import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
HANDSTAND_MODEL = ROOT / "examples" / "handstand" / "gymnast.toml"


@pytest.fixture(scope="session", autouse=True)
def _ocframe_cache_dir(tmp_path_factory):
    """Compiled families go to a per-session cache, never the user's ~/.cache/ocframe."""
    old = os.environ.get("OCFRAME_CACHE_DIR")
    os.environ["OCFRAME_CACHE_DIR"] = str(tmp_path_factory.mktemp("ocframe-cache"))
    yield
    if old is None:
        os.environ.pop("OCFRAME_CACHE_DIR", None)
    else:
        os.environ["OCFRAME_CACHE_DIR"] = old


@pytest.fixture(scope="session")
def handstand_model():
    from ocframe import load_model

    return load_model(HANDSTAND_MODEL)


def phase(sol, name):
    """The phase of a multi-phase Solution that has this name."""
    return next(p for p in sol.phases if p.extra["phase"]["name"] == name)


def collocation_times(sol):
    """A collocation solution's (or phase's) element ends and midpoints, in its own time order."""
    import numpy as np

    k = np.asarray(sol.knots, float)
    t = np.empty(2 * len(k) - 1)
    t[0::2], t[1::2] = k, (k[:-1] + k[1:]) / 2
    return t


def assert_build_refused(path, words):
    """Building the problem file ``path`` fails with an OcframeError of one line that says each of
    ``words`` (bad input: the field and the fix, never a traceback)."""
    import ocframe

    with pytest.raises(ocframe.OcframeError) as exc:
        ocframe.build(ocframe.load_problem(path))
    msg = str(exc.value)
    assert "\n" not in msg
    for w in words:
        assert w in msg, (w, msg)


def hermite_simpson(path, overrides=None):
    """The problem file ``path`` on collocation pinned to Hermite-Simpson without mesh rounds: the
    transcription a test measured before Radau and the rounds became collocation's defaults (a
    handstand file's parameter ``scheme`` names the plugin, not the collocation's scheme)."""
    from ocframe import load_problem

    p = load_problem(path, overrides)
    p.parameterization.options["scheme"] = "hermite-simpson"
    p.solver["residual_tol"] = "off"
    return p
