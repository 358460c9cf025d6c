"""Headless Debian Chromium through selenium for the browser tests: a driver with the browser's console
and performance (network) logs, and helpers to read them. ``driver()`` skips the test with a reason when
chromium, chromedriver or selenium is absent."""

from __future__ import annotations

import json
import shutil

import pytest

CHROMIUM = ("chromium", "chromium-browser", "google-chrome")


def driver(width: int = 1300, height: int = 1000):
    try:
        from selenium import webdriver
        from selenium.webdriver.chrome.service import Service
    except ImportError:
        pytest.skip("selenium is not installed (.venv/bin/pip install selenium)")
    binary = next((shutil.which(b) for b in CHROMIUM if shutil.which(b)), None)
    chromedriver = shutil.which("chromedriver")
    if binary is None or chromedriver is None:
        pytest.skip("Debian chromium / chromium-driver are not installed (apt-get install chromium chromium-driver)")
    opts = webdriver.ChromeOptions()
    opts.binary_location = binary
    for a in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage", f"--window-size={width},{height}",
              "--use-gl=swiftshader", "--enable-unsafe-swiftshader", "--no-first-run", "--disable-extensions",
              "--disable-background-networking", "--disable-component-update", "--disable-sync"):
        opts.add_argument(a)
    opts.set_capability("goog:loggingPrefs", {"browser": "ALL", "performance": "ALL"})
    return webdriver.Chrome(service=Service(chromedriver), options=opts)


def console_errors(d) -> list[str]:
    return [e["message"] for e in d.get_log("browser") if e.get("level") == "SEVERE"]


def requested_urls(d) -> list[str]:
    """Every URL the page asked for since the last call (DevTools Network.requestWillBeSent events)."""
    out = []
    for entry in d.get_log("performance"):
        msg = json.loads(entry["message"])["message"]
        if msg.get("method") == "Network.requestWillBeSent":
            out.append(msg["params"]["request"]["url"])
    return out


def canvas_drawn(d, element) -> bool:
    """True when a screenshot of ``element`` has more than one colour in a good share of its pixels."""
    import io

    import numpy as np
    from PIL import Image

    a = np.asarray(Image.open(io.BytesIO(element.screenshot_as_png)).convert("RGB")).astype(int)
    bg = np.median(a.reshape(-1, 3), axis=0)
    return float((np.abs(a - bg).sum(-1) > 30).mean()) > 0.02
