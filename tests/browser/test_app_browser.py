"""``svrbench app`` in headless Chromium: the page loads from a free local port with no console errors
and no request leaving this server; one reconstruction (the oracle on a folder item) runs through the
page, the progress reaches 100 %, the 3D viewer draws and the metrics table fills."""

from __future__ import annotations

import threading
import time

import pytest
import trimesh

from chrome import canvas_drawn, console_errors, driver, requested_urls

pytestmark = pytest.mark.slow


def test_app_reconstructs_through_the_page(tmp_path):
    from selenium.webdriver.common.by import By
    from selenium.webdriver.support.ui import Select

    from svrbench.bench.cli.app.engine import Engine
    from svrbench.bench.cli.app.server import make_server

    (tmp_path / "meshes").mkdir()
    trimesh.creation.box((1.0, 0.6, 0.4)).export(tmp_path / "meshes" / "brick.obj")
    trimesh.creation.icosphere(2, 0.5).export(tmp_path / "meshes" / "ball.ply")
    srv = make_server(Engine(tmp_path / "work", "folder", str(tmp_path / "meshes")), port=0)
    port = srv.server_address[1]
    threading.Thread(target=srv.serve_forever, daemon=True).start()
    d = driver()
    try:
        d.get(srv.url)  # the address `svrbench app` prints, with its per-start token
        end = time.time() + 30
        while len(d.find_elements(By.CSS_SELECTOR, "#item option")) < 2 and time.time() < end:
            time.sleep(0.2)
        Select(d.find_element(By.ID, "item")).select_by_value("brick")
        Select(d.find_element(By.ID, "method")).select_by_value("oracle")
        Select(d.find_element(By.ID, "protocol")).select_by_value("onet")
        d.find_element(By.ID, "segment").click()
        d.find_element(By.ID, "run").click()
        end = time.time() + 120
        while not d.find_element(By.TAG_NAME, "body").get_attribute("data-done") and time.time() < end:
            time.sleep(0.3)
        assert d.find_element(By.TAG_NAME, "body").get_attribute("data-done"), d.find_element(By.ID, "status").text
        assert d.execute_script("return document.getElementById('bar').style.width") == "100%"
        time.sleep(1.0)
        assert canvas_drawn(d, d.find_element(By.ID, "viewer"))
        cells = [r.text for r in d.find_elements(By.CSS_SELECTOR, "#metrics tbody td")]
        assert "chamfer_l1" in cells and "onet" in cells
        assert d.execute_script("return document.getElementById('mask-img').naturalWidth") > 0  # the mask preview
        assert console_errors(d) == []
        urls = requested_urls(d)
        assert urls and all(u.startswith(f"http://127.0.0.1:{port}/") or u.startswith("blob:") for u in urls), urls
    finally:
        d.quit()
        srv.shutdown()
        srv.server_close()
