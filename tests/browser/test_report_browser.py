"""The report in a real browser (headless Debian Chromium via selenium), opened from file://: no console
errors, no request that is not a local file, the tables hold the methods, sorting works, the figures and
the 3D viewer drew (non-blank pixels), links between pages work, hostile names never execute."""

from __future__ import annotations

import os
import time
from pathlib import Path

import pytest

from chrome import canvas_drawn, console_errors, driver, requested_urls
from tinyrun import EVIL_LABEL, tiny_run

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def report(tmp_path_factory) -> Path:
    from svrbench.reports.pages import build_site
    from svrbench.reports.run import load_run

    out = tmp_path_factory.mktemp("browser") / "report"
    build_site(load_run(tiny_run(tmp_path_factory.getbasetemp() / "tinyrun")), out, views=2, size=96,
               convergence_counts=(300, 3000))
    return out


@pytest.fixture(scope="module")
def browser():
    d = driver()
    yield d
    d.quit()


def _wait(d, script: str, timeout: float = 20.0):
    end = time.time() + timeout
    while time.time() < end:
        v = d.execute_script(script)
        if v:
            return v
        time.sleep(0.2)
    raise AssertionError(f"timed out waiting for: {script}")


def _shot(d, name: str) -> None:
    where = os.environ.get("SVRBENCH_SCREENSHOTS")
    if where:
        Path(where).mkdir(parents=True, exist_ok=True)
        d.save_screenshot(str(Path(where) / f"{name}.png"))


def test_index_tables_figures_sorting_offline(report, browser):
    from selenium.webdriver.common.by import By

    d = browser
    requested_urls(d), console_errors(d)  # drain the logs
    d.get((report / "index.html").as_uri())
    _wait(d, "return document.querySelectorAll('.plot .main-svg').length >= 3")
    assert d.execute_script("return typeof window.__pwned") == "undefined"
    assert console_errors(d) == []
    urls = requested_urls(d)
    assert urls and all(u.startswith("file://") for u in urls), [u for u in urls if not u.startswith("file://")]
    tables = d.find_elements(By.CSS_SELECTOR, "table.summary")
    assert len(tables) == 2
    for t in tables:
        names = [r.find_element(By.TAG_NAME, "td").text for r in t.find_elements(By.CSS_SELECTOR, "tbody tr")]
        assert sorted(names) == sorted([EVIL_LABEL, "oracle"])  # the label shown as text, not run
    # sort by the first metric column, twice: the order reverses
    t = tables[1]
    th = t.find_elements(By.CSS_SELECTOR, "thead th")[1]
    first = lambda: t.find_element(By.CSS_SELECTOR, "tbody tr td").text  # noqa: E731
    th.click()
    a = first()
    th.click()
    assert first() != a and th.get_attribute("data-dir") == "desc"
    plots = d.find_elements(By.CSS_SELECTOR, ".plot")
    assert len(plots) == 3
    for p in plots:
        d.execute_script("arguments[0].scrollIntoView()", p)
        assert canvas_drawn(d, p)
    _shot(d, "index")


def test_item_page_viewer_and_links(report, browser):
    from selenium.webdriver.common.by import By

    d = browser
    requested_urls(d), console_errors(d)
    d.get((report / "index.html").as_uri())
    d.find_element(By.LINK_TEXT, "brick").click()
    assert d.current_url.endswith(".html") and "/items/" in d.current_url
    _wait(d, "return document.querySelector('#viewer .gl-container canvas, #viewer canvas') !== null")
    time.sleep(1.0)
    viewer = d.find_element(By.ID, "viewer")
    d.execute_script("arguments[0].scrollIntoView()", viewer)
    assert canvas_drawn(d, viewer)
    legend = [e.text for e in d.find_elements(By.CSS_SELECTOR, "#viewer .legendtext")]
    assert EVIL_LABEL in legend  # plotly shows the label as plain text, markup and all
    imgs = d.execute_script("return Array.from(document.images).map(i => [i.naturalWidth, i.src])")
    assert imgs and all(w > 0 for w, _ in imgs)  # every thumbnail loaded
    assert console_errors(d) == [] and all(u.startswith("file://") for u in requested_urls(d))
    _shot(d, "item")
    d.find_element(By.LINK_TEXT, EVIL_LABEL).click()  # the method page, through the escaped label
    assert "/methods/" in d.current_url and d.find_element(By.TAG_NAME, "h1").text == f"Method {EVIL_LABEL}"
    d.find_element(By.ID, "home").click()
    assert d.current_url.endswith("/index.html")
    assert d.execute_script("return typeof window.__pwned") == "undefined"
