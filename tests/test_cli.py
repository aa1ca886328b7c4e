"""The command line a user reads: --version, help for every argument, docs/cli.md matches the parser."""
import argparse
import re
import subprocess
import sys
from pathlib import Path

import pytest

import ocframe
from ocframe.cli import build_parser, main

ROOT = Path(__file__).resolve().parents[1]


def _subparsers(p):
    action = next(a for a in p._actions if isinstance(a, argparse._SubParsersAction))
    return action.choices


def _arguments(p):
    """The arguments a user types: positionals by name, options by their long flag."""
    out = set()
    for a in p._actions:
        if isinstance(a, (argparse._HelpAction, argparse._SubParsersAction)):
            continue
        out.add(a.option_strings[-1] if a.option_strings else a.dest)
    return out


def _documented():
    """{command: set of arguments} from docs/cli.md's '## ocframe X' sections and their tables."""
    out, cmd = {}, None
    for line in (ROOT / "docs" / "cli.md").read_text().splitlines():
        m = re.match(r"^## ocframe(?: (\S+))?\s*$", line)
        if m:
            cmd = m.group(1) or ""
            out[cmd] = set()
            continue
        m = re.match(r"^\| `([^`]+)` \|", line)
        if m and cmd is not None:
            out[cmd].add(m.group(1).split()[0])
    return out


def test_docs_cli_page_matches_the_parser():
    p = build_parser()
    parsed = {"": _arguments(p)} | {name: _arguments(s) for name, s in _subparsers(p).items()}
    assert _documented() == parsed


def test_every_argument_has_a_help_line():
    p = build_parser()
    for name, s in [("ocframe", p)] + list(_subparsers(p).items()):
        for a in s._actions:
            assert a.help and a.help != argparse.SUPPRESS, (name, a.dest)
        assert s.description, name


def test_version(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0
    assert capsys.readouterr().out.strip() == f"ocframe {ocframe.__version__}"
    # the installed distribution says the same version
    from importlib.metadata import version
    assert version("ocframe") == ocframe.__version__


def test_help_is_plain_words():
    r = subprocess.run([sys.executable, "-m", "ocframe.cli", "--help"], capture_output=True, text=True)
    assert r.returncode == 0
    assert "``" not in r.stdout and ":mod:" not in r.stdout and ":class:" not in r.stdout
    for cmd, sub in _subparsers(build_parser()).items():
        assert cmd in r.stdout
        assert "``" not in sub.format_help()


def test_bad_input_is_one_line_and_status_2(capsys, tmp_path):
    assert main(["model", str(tmp_path / "missing.toml")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("ocframe: error: ") and "\n" not in err and "missing.toml" in err


def test_help_examples_parse_and_name_real_files():
    from ocframe.cli import EPILOG

    p = build_parser()
    lines = [ln.strip() for ln in EPILOG.splitlines() if ln.strip().startswith("ocframe ")]
    assert len(lines) >= 3
    for line in lines:
        argv = line.split("  ")[0].split()[1:]  # the text after two spaces is the comment
        args = p.parse_args(argv)
        for name in ("problem", "sweep"):
            value = getattr(args, name, None)
            if value:
                assert (ROOT / value).is_file(), line
