"""The pictures of docs/report.md and docs/notebook.md, taken in headless Chromium by the browser
test's own code (tests/test_report_browser.py), from the repository's root:

    ocframe solve examples/flyaway/flyaway.toml --report
    ocframe sweep examples/handstand/table3.toml --out results/table3
    ocframe report results/table3
    (the cells of docs/notebook.md, which write results/free-notebook)
    python docs/figures/report/screenshots.py results/flyaway results/table3 results/free-notebook
"""
import sys
from pathlib import Path

from playwright.sync_api import sync_playwright

ROOT = Path(__file__).resolve().parents[3]
sys.path.insert(0, str(ROOT / "tests"))
from test_report_browser import load_report, move_slider, open_browser, watch  # noqa: E402

import ocframe.reports.html  # noqa: E402,F401  (registers the report a Solution shows in a notebook)
from ocframe import Solution  # noqa: E402

OUT = Path(__file__).resolve().parent


def main(flyaway, sweep, notebook):
    with sync_playwright() as pw:
        browser = open_browser(pw)
        page = browser.new_page(viewport={"width": 1280, "height": 1180})
        problems = watch(page)
        load_report(page, Path(flyaway) / "report.html")
        move_slider(page, 0.45)  # in the flight
        page.screenshot(path=str(OUT / "flyaway.png"))
        top = page.evaluate("() => [...document.querySelectorAll('h2')].find(h => h.textContent === 'Costs')"
                            ".getBoundingClientRect().top + window.scrollY")
        page.screenshot(path=str(OUT / "flyaway-tables.png"), full_page=True,
                        clip={"x": 0, "y": top - 10, "width": 1280, "height": 1100})

        page = browser.new_page(viewport={"width": 1280, "height": 900})
        problems += watch(page)
        page.goto((Path(sweep) / "index.html").resolve().as_uri())
        page.wait_for_function("() => document.getElementById('ocf-optima').data")
        page.screenshot(path=str(OUT / "table3-index.png"))

        # What a notebook shows for the solution: its _repr_html_ in a page, the report in its iframe.
        shown = ROOT / "results" / "notebook-cell.html"
        shown.write_text("<!DOCTYPE html><html><head><meta charset='utf-8'><style>body{font-family:sans-serif;"
                         "font-size:13px;margin:12px}</style></head><body>"
                         + Solution.load(notebook)._repr_html_() + "</body></html>", encoding="utf-8")
        page = browser.new_page(viewport={"width": 1100, "height": 1250})
        problems += watch(page)
        page.goto(shown.resolve().as_uri())
        frame = page.frames[1]
        frame.wait_for_function("() => document.getElementById('ocf-stick') && document.getElementById('ocf-stick').data",
                                timeout=60_000)
        move_slider(frame, 0.5)
        page.screenshot(path=str(OUT / "notebook.png"))
        browser.close()
    if problems:
        sys.exit(f"the pages reported errors: {problems}")


if __name__ == "__main__":
    main(*sys.argv[1:4])
