"""docs/notebook.md run as a notebook: its Python blocks, the cells, executed in order by a real
Jupyter kernel (nbclient, ipykernel), from a fresh directory that sees the repository's examples.
Every cell must run; the solutions it shows must carry the summary table and the report's iframe
(what ``Solution._repr_html_`` gives the notebook); and the outputs the page prints as text must be
the kernel's. Skipped, with the reason shown, where nbclient, nbformat or ipykernel is missing:
they are not among ocframe's dependencies."""
import ast
import html
import importlib.util
import re

import pytest
from conftest import ROOT
from test_docs import FENCE, NOTEBOOK

PAGE = ROOT / "docs" / "notebook.md"
NEEDED = ("nbclient", "nbformat", "ipykernel")


def page_cells():
    """[(the cell's code, the text block the page shows as its output or None)], in order."""
    blocks = FENCE.findall(PAGE.read_text())
    cells = []
    for i, (lang, body) in enumerate(blocks):
        if lang == "python":
            nxt = blocks[i + 1] if i + 1 < len(blocks) else None
            cells.append((body.rstrip("\n"), nxt[1].strip() if nxt and nxt[0] == "text" else None))
    return cells


def test_the_page_is_a_notebook():
    assert NOTEBOOK in PAGE.read_text() and len(page_cells()) >= 5


@pytest.mark.slow  # a solve of the free handstand (N = 10) and a kernel's start: ~30 s on 2 shared cores
def test_the_cells_run_in_a_jupyter_kernel(tmp_path):
    missing = [m for m in NEEDED if not _importable(m)]
    if missing:
        pytest.skip(f"{', '.join(missing)} not installed (pip install nbclient nbformat ipykernel): "
                    "docs/notebook.md is not run in a kernel")
    import nbformat
    from nbclient import NotebookClient

    (tmp_path / "examples").symlink_to(ROOT / "examples")  # the cells' relative paths; results/ lands here
    cells = page_cells()
    nb = nbformat.v4.new_notebook(cells=[nbformat.v4.new_code_cell(code) for code, _ in cells])
    NotebookClient(nb, timeout=600, kernel_name="python3", resources={"metadata": {"path": str(tmp_path)}}).execute()

    for (code, shown), cell in zip(cells, nb.cells):
        (out,) = [o for o in cell.outputs if o.output_type == "execute_result"]
        data = out["data"]
        if "text/html" in data:  # a Solution: the summary, then its report in an iframe
            page = data["text/html"]
            assert page.startswith("<table>") and "<iframe srcdoc=" in page, code
            report = html.unescape(re.search(r'srcdoc="([^"]*)"', page).group(1))
            assert report.startswith("<!DOCTYPE html>") and 'id="ocf-slider"' in report and 'id="ocf-stick"' in report
            assert "optimal: Algorithm terminated successfully" in page
        if shown is not None:  # the page's text is the kernel's output (numbers to rounding)
            assert _same(ast.literal_eval(_literal(data["text/plain"])), ast.literal_eval(_literal(shown))), \
                f"{code}\npage: {shown}\nkernel: {data['text/plain']}"
    assert (tmp_path / "results" / "free-notebook" / "report.html").is_file()


def _importable(name):
    return importlib.util.find_spec(name) is not None


def _literal(text):
    """A repr as a Python literal: PosixPath('x') -> 'x'."""
    return re.sub(r"\w*Path\(('[^']*')\)", r"\1", text)


def _same(a, b):
    if isinstance(a, dict):
        return isinstance(b, dict) and a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, (list, tuple)):
        return isinstance(b, type(a)) and len(a) == len(b) and all(map(_same, a, b))
    if isinstance(a, float):
        return b == pytest.approx(a, rel=1e-9)
    return a == b
