"""Where the shipped examples live: inside the installed package (``ocframe/examples``, the
repository's ``examples/`` folder mapped there by pyproject.toml), or, in a source checkout
installed with ``pip install -e .``, the repository's own ``examples/``."""
from __future__ import annotations

from pathlib import Path

from ocframe.core.errors import OcframeError

#: The main job: the constrained handstand at alpha = 0.01, N = 20 (its file's defaults).
MAIN_PROBLEM = ("handstand", "constrained.toml")


def examples_dir() -> Path:
    """The folder of the shipped examples (one subfolder per skill)."""
    here = Path(__file__).resolve().parent.parent
    for candidate in (here / "examples", here.parent / "examples"):
        if (candidate / MAIN_PROBLEM[0] / MAIN_PROBLEM[1]).is_file():
            return candidate
    raise OcframeError(f"the shipped examples are not installed next to {here}; reinstall ocframe "
                       "(pip install ocframe, or pip install -e . in a source checkout)")


def main_problem() -> Path:
    """The problem file `ocframe solve` solves without an argument."""
    return examples_dir().joinpath(*MAIN_PROBLEM)


def list_examples() -> list[Path]:
    """Every shipped problem file (a TOML file with a ``model`` or ``[[phases]]``), sorted."""
    out = []
    for path in sorted(examples_dir().glob("*/*.toml")):
        text = path.read_text()
        if "\nmodel =" in "\n" + text or "[[phases]]" in text or "\nextends =" in "\n" + text:
            out.append(path)
    return out
