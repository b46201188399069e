"""The HTML reports in a real browser: headless Chromium (Debian's ``chromium``) driven by
Playwright opens the campaign report and the comparison report at a laptop's width and
checks what a reader would see: nothing wider than the window (no table or figure runs
off the page), every figure loaded, every table with a header row; and it takes a
full-page screenshot (kept in ``$UAVCOSIM_SCREENSHOT_DIR`` when set, to look at).

Skipped, with the reason, when Playwright or Chromium is not installed (``.ci/run``
installs both when it can).
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import pytest
from test_campaign_publish import _campaign  # the synthetic campaign

WIDTH, HEIGHT = 1280, 900  # [px] a laptop's browser window


def _chromium() -> str:
    for name in ("chromium", "chromium-browser", "google-chrome"):
        path = shutil.which(name)
        if path:
            return path
    pytest.skip("no Chromium on this machine (Debian: apt-get install chromium)")


@pytest.fixture(scope="module")
def browser():
    sync_api = pytest.importorskip("playwright.sync_api", reason="Playwright is not installed")
    exe = _chromium()
    with sync_api.sync_playwright() as p:
        b = p.chromium.launch(executable_path=exe, args=["--no-sandbox"])
        try:
            yield b
        finally:
            b.close()


_LAYOUT = """() => {
  const w = window.innerWidth;
  const wide = [...document.querySelectorAll('table, img, pre, figure')]
    .map(e => [e.tagName, Math.round(e.getBoundingClientRect().right)])
    .filter(([, right]) => right > w + 1);
  return {
    scroll: document.documentElement.scrollWidth,
    width: w,
    wide: wide,
    images: [...document.images].map(i => [i.getAttribute('src').slice(0, 60), i.naturalWidth]),
    tables: [...document.querySelectorAll('table')].map(t => t.querySelectorAll('th').length),
    title: document.title,
  };
}"""


def check_page(browser, html: Path, shot_name: str) -> dict:
    """Open ``html`` at WIDTH x HEIGHT; assert the reader's view; return the layout."""
    page = browser.new_page(viewport={"width": WIDTH, "height": HEIGHT})
    try:
        page.goto(html.resolve().as_uri())
        page.wait_for_load_state("load")
        layout = page.evaluate(_LAYOUT)
        keep = os.environ.get("UAVCOSIM_SCREENSHOT_DIR")
        shot = (Path(keep) if keep else html.parent) / shot_name
        shot.parent.mkdir(parents=True, exist_ok=True)
        page.screenshot(path=str(shot), full_page=True)
    finally:
        page.close()
    assert layout["scroll"] <= layout["width"], f"the page scrolls sideways: {layout}"
    assert layout["wide"] == [], f"elements run off the page: {layout['wide']}"
    assert layout["images"] and all(w > 0 for _, w in layout["images"]), layout["images"]
    assert layout["tables"] and all(n > 0 for n in layout["tables"]), layout["tables"]
    assert shot.stat().st_size > 10_000  # a rendered page, not a blank one
    return layout


def test_the_campaign_report_reads_in_a_browser(browser, tmp_path):
    from orchestration.campaign.publish import publish

    spec, src = _campaign(tmp_path, n=30)
    done = publish(spec, src, tmp_path / "published")
    layout = check_page(browser, done["report"], "campaign-report.png")
    assert "Campaign report" in layout["title"]


def test_the_comparison_report_reads_in_a_browser(browser, fmu_dir, tmp_path):
    from orchestration.cli import main

    out = tmp_path / "cmp"
    code = main(
        ["compare", "--scenario", "rotor-loss", "--controllers", "pid,sosmc", "--step", "0.01"]
        + ["--stop-time", "30", "--fmu-dir", str(fmu_dir), "--out", str(out)]
    )
    assert code in (0, 1)
    layout = check_page(browser, out / "report.html", "comparison-report.png")
    assert len(layout["images"]) >= 4  # positions, controls, thrusts, 3D at least
