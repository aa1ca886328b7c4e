"""The HTML report in a real browser: Debian's Chromium (/usr/bin/chromium), headless, driven by
Playwright's sync API; nothing downloads a browser. The page must load without a console error,
the slider must move the stick figure and every cursor, and the screenshot must not be blank.
Skipped, with the reason shown, where Chromium or Playwright is missing (.ci/run installs
Chromium where apt can)."""
import io
from pathlib import Path

import pytest
from test_report_html import solved  # noqa: F401  (the module's solve, shared)

CHROMIUM = Path("/usr/bin/chromium")
# No sandbox (CI runs as root), no GPU, and nothing a fresh profile would fetch on its own.
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                 "--disable-background-networking", "--disable-component-update", "--disable-sync"]


def open_browser(playwright):
    return playwright.chromium.launch(executable_path=str(CHROMIUM), args=CHROMIUM_ARGS)


def watch(page) -> list[str]:
    """The page's console errors and uncaught exceptions, as they come."""
    problems = []
    page.on("console", lambda m: problems.append(f"console {m.type}: {m.text}") if m.type == "error" else None)
    page.on("pageerror", lambda e: problems.append(f"page error: {e}"))
    return problems


def load_report(page, path):
    page.goto(Path(path).resolve().as_uri())
    page.wait_for_function("() => document.getElementById('ocf-stick') && document.getElementById('ocf-stick').data"
                           " && document.getElementById('ocf-torques').layout", timeout=60_000)


def move_slider(page, fraction):
    page.eval_on_selector("#ocf-slider", "(el, f) => { el.value = Math.round(el.max * f);"
                          " el.dispatchEvent(new Event('input', {bubbles: true})); }", fraction)


READ_STATE = """() => ({
  stick: document.getElementById('ocf-stick').data.slice(0, 3).map(d => [Array.from(d.x), Array.from(d.y)]),
  cursors: JSON.parse(document.getElementById('ocf-data').textContent).timePlots
             .map(id => document.getElementById(id).layout.shapes[0].x0),
  label: document.getElementById('ocf-time').textContent,
})"""


@pytest.fixture(scope="module")
def playwright_or_skip():
    if not CHROMIUM.exists():
        pytest.skip(f"{CHROMIUM} is missing: apt-get install chromium (Debian's package) to run the browser test")
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        pytest.skip("playwright is not installed: pip install -e '.[test]' to run the browser test")
    with sync_playwright() as pw:
        yield pw


@pytest.mark.slow  # ~20 s on 2 shared cores: the solve, Chromium's start and 5 MB of plotly.js to parse
def test_report_in_chromium(solved, playwright_or_skip, tmp_path):  # noqa: F811
    from PIL import Image

    out, _ = solved
    browser = open_browser(playwright_or_skip)
    try:
        page = browser.new_page(viewport={"width": 1200, "height": 900})
        problems = watch(page)
        load_report(page, out / "report.html")
        before = page.evaluate(READ_STATE)
        assert before["label"].startswith("t = 0.000 s") and before["label"].endswith("(fall)")
        assert set(before["cursors"]) == {0}

        move_slider(page, 0.75)
        after = page.evaluate(READ_STATE)
        t = float(after["label"].split()[2])
        assert t > 0 and after["label"].endswith("(stick)")
        assert after["cursors"] == pytest.approx([t] * len(after["cursors"]), abs=1e-3)  # every cursor at t
        assert after["stick"] != before["stick"]  # the figure moved
        assert after["stick"][2] != before["stick"][2]  # its centre of mass too

        page.click("#ocf-play")  # plays from 0.75 on, to the end, in real time
        page.wait_for_function("() => document.getElementById('ocf-play').textContent === 'play'", timeout=30_000)
        end = page.evaluate(READ_STATE)
        assert float(end["label"].split()[2]) > t

        png = page.screenshot(full_page=False)
        (tmp_path / "report.png").write_bytes(png)
        image = Image.open(io.BytesIO(png)).convert("RGB")
        colours = image.getcolors(maxcolors=1 << 20)
        assert image.size == (1200, 900)
        assert colours is not None and len(colours) > 50  # lines, text, fills: not a blank page
        grey = image.convert("L")
        assert max(grey.getextrema()) - min(grey.getextrema()) > 150
        assert problems == []
    finally:
        browser.close()
