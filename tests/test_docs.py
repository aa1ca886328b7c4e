"""Docs that cannot go stale: the commands and Python snippets of README.md and docs/*.md.

Every `ocframe ...` command of a ```bash/```sh/```console block, and every inline `ocframe ...`
code span, is parsed by the real command-line parser. The cheap ones (--help, --version, plugins,
model) are run; for the ones that solve, every file they name must exist and every --set must be a
parameter the problem accepts (the problem file is loaded with the overrides, as ocframe solve
does before building); `plot` and `check` must name a directory that a command of the same page
writes. Python snippets are run when they do not solve; a snippet that solves is compiled, its
`ocframe.` names looked up, and the problem files it names loaded with its overrides.
"""
import argparse
import ast
import builtins
import contextlib
import importlib.util
import io
import re
import shlex
from pathlib import Path

import pytest

import ocframe
from ocframe import load_problem
from ocframe.cli import build_parser, main
from ocframe.core.examples import main_problem
from ocframe.problem.problem import parse_overrides

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md"] + sorted((ROOT / "docs").glob("*.md"))
FENCE = re.compile(r"^```(\w*)[^\n]*\n(.*?)^```", re.S | re.M)
SHELL = {"bash", "sh", "console", "shell"}


def _blocks(page):
    return [(lang, body) for lang, body in FENCE.findall(page.read_text())]


def _commands(page):
    """Every `ocframe ...` command of the page: shell blocks (also after && or $) and inline code."""
    text = page.read_text()
    out = []
    for lang, body in _blocks(page):
        if lang not in SHELL:
            continue
        for line in body.splitlines():
            for part in line.split("&&"):
                part = part.strip().removeprefix("$ ").strip()
                if part.startswith("ocframe ") or part == "ocframe":
                    out.append(part.split(" #")[0].strip())
    prose = FENCE.sub("", text)
    out += [m.strip() for m in re.findall(r"`(ocframe(?: [^`]*)?)`", prose)
            if not re.search(r"[<>…]|\.\.\.|DIR\b|FILE\b|SWEEP\b|COMMAND|NAME=", m)]
    return out


def _all_commands():
    return [(p, c) for p in PAGES for c in _commands(p)]


def _id(item):
    page, text = item
    return f"{page.name}:{text}"


def test_the_pages_have_commands_to_check():
    cmds = _all_commands()
    assert len(cmds) > 30
    kinds = {shlex.split(c)[1] for _, c in cmds if len(shlex.split(c)) > 1}
    assert {"solve", "sweep", "plugins", "model", "plot", "check"} <= kinds


def _run(argv):
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = main(argv)
        except SystemExit as exc:
            code = exc.code
    return code, out.getvalue(), err.getvalue()


def _outputs(page):
    """Directories the page's solve and sweep commands write (given --out or the default)."""
    outs = []
    for c in _commands(page):
        argv = shlex.split(c)[1:]
        if argv[:1] in (["solve"], ["sweep"]):
            args = build_parser().parse_args(argv)
            if args.out:
                outs.append(Path(args.out))
            elif args.cmd == "solve":
                outs.append(Path("results") / load_problem(Path(args.problem or main_problem())).name)
    return outs


def _is_mention(argv):
    """An inline `ocframe check` or `ocframe solve --set` names a command or option in prose."""
    if not argv:
        return True
    if argv[0] in ("plugins", "solve") or argv[0].startswith("-"):
        return argv[0] == "solve" and len(argv) > 1 and not any(not a.startswith("-") for a in argv[1:])
    return not any(not a.startswith("-") for a in argv[1:])


def _check_mention(page, text, argv):
    subs = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction)).choices
    if not argv:
        return
    assert argv[0] in subs, f"{page.name}: `{text}`: no command {argv[0]!r}"
    flags = {f for a in subs[argv[0]]._actions for f in a.option_strings}
    for a in argv[1:]:
        assert a in flags, f"{page.name}: `{text}`: ocframe {argv[0]} has no option {a}"


@pytest.mark.parametrize("item", _all_commands(), ids=_id)
def test_command(item):
    page, text = item
    argv = shlex.split(text)[1:]
    p = build_parser()
    if _is_mention(argv):
        _check_mention(page, text, argv)
        return
    if any(a in ("--help", "-h", "--version") for a in argv):
        code, out, _ = _run(argv)
        assert code == 0 and out.strip()
        return
    try:
        args = p.parse_args(argv)
    except SystemExit:
        pytest.fail(f"{page.name}: `{text}` does not parse against the CLI")
    if args.cmd == "plugins":
        code, out, _ = _run(argv)
        assert code == 0 and "tracking" in out and "mixed" in out
    elif args.cmd == "model":
        code, out, err = _run(argv)
        assert code == 0, err
    elif args.cmd == "solve":
        path = ROOT / args.problem if args.problem else main_problem()
        assert path.is_file(), f"{page.name}: `{text}`: no file {path}"
        load_problem(path, parse_overrides(args.set))  # an unknown --set name raises here
    elif args.cmd == "sweep":
        from ocframe.sweep.runner import load_sweep

        path = ROOT / args.sweep
        assert path.is_file(), f"{page.name}: `{text}`: no file {path}"
        sweep = load_sweep(path)
        first = {k: v[0] for k, v in sweep.grid.items()}
        load_problem(sweep.problem, {**sweep.fixed, **first})
    elif args.cmd in ("plot", "check", "report"):
        d = Path(args.dir)
        made = _outputs(page)
        assert any(d == o or o in d.parents for o in made), \
            f"{page.name}: `{text}` reads {d}, which no solve or sweep of the page writes ({made})"
    elif args.cmd == "examples":
        code, out, err = _run(argv[:1])  # listing only: a page's --copy DIR would write into the checkout
        assert code == 0 and "handstand/constrained.toml" in out, err
    else:  # a new command: document how to check it here
        pytest.fail(f"no check for `ocframe {args.cmd}`")


def test_every_subcommand_appears_in_some_page():
    kinds = {shlex.split(c)[1] for _, c in _all_commands() if len(shlex.split(c)) > 1}
    action = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    assert set(action.choices) <= kinds


def test_files_named_in_shell_blocks_exist():
    """`python examples/...py`, `pip install -e examples/...`: the scripts and folders are there."""
    for page in PAGES:
        for lang, body in _blocks(page):
            if lang not in SHELL:
                continue
            for word in re.findall(r"(?<![\w/.-])((?:examples|tests|benchmarks)/[\w./-]+)", body):
                assert (ROOT / word).exists(), f"{page.name}: {word} does not exist"


#: A page with this line is a notebook: its Python blocks are cells, one program run in order.
NOTEBOOK = "<!-- notebook: the python blocks are the cells of one program -->"


def _snippets():
    out = []
    for p in PAGES:
        cells = [(i, body) for i, (lang, body) in enumerate(_blocks(p)) if lang == "python"]
        if NOTEBOOK in p.read_text() and cells:  # a later cell uses the names an earlier one made
            cells = [(0, "".join(body for _, body in cells))]
        out += [(p, i, body) for i, body in cells]
    return out


class _Placeholders(dict):
    """Names a signature-style snippet leaves to the reader (``name``, ``integrand``) stand for
    anything; the names it takes from ocframe must still exist and accept its keywords."""

    def __missing__(self, key):
        if hasattr(builtins, key):
            raise KeyError(key)
        return object()


@pytest.mark.parametrize("item", _snippets(), ids=lambda it: f"{it[0].name}#{it[1]}")
def test_python_snippet(item, monkeypatch):
    page, _, body = item
    code = compile(body, f"{page.name} snippet", "exec")
    tree = ast.parse(body)
    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id == "ocframe":
            assert hasattr(ocframe, node.attr), f"{page.name}: ocframe.{node.attr} does not exist"
    solves = [n for n in ast.walk(tree) if isinstance(n, ast.Call) and isinstance(n.func, ast.Attribute)
              and n.func.attr in ("solve", "build")]
    monkeypatch.chdir(ROOT)
    # A snippet for another machine (a dask-jobqueue cluster) is compiled and its ocframe names
    # checked, but not run where its modules are not installed.
    imported = {alias.name.split(".")[0] for n in ast.walk(tree) if isinstance(n, (ast.Import, ast.ImportFrom))
                for alias in (n.names if isinstance(n, ast.Import) else [ast.alias(n.module or "")])}
    if any(name and importlib.util.find_spec(name) is None for name in imported):
        return
    if not solves:
        namespace = {"__name__": "snippet"}
        try:
            exec(code, namespace)
        except NameError:
            # a signature, not a program: from ocframe.core.protocols, with the reader's names open
            exec(compile("from ocframe.core.protocols import *\n" + body, page.name, "exec"),
                 {"__builtins__": __builtins__}, _Placeholders())
        return
    for call in solves:
        path = ast.literal_eval(call.args[0]) if call.args and isinstance(call.args[0], ast.Constant) else None
        overrides = next((ast.literal_eval(k.value) for k in call.keywords if k.arg == "overrides"), {})
        assert set(k.arg for k in call.keywords) <= {"overrides", "guess", "progress"}, \
            f"{page.name}: ocframe.solve has no keyword among {[k.arg for k in call.keywords]}"
        if path is None:
            continue
        if (ROOT / path).exists():
            load_problem(ROOT / path, overrides)
        else:  # a file the page has the reader write (the plugin tutorial's swingup.toml)
            assert page.read_text().count(Path(path).name) > 1, f"{page.name}: {path} does not exist"
