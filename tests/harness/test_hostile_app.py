"""The hostile-input corpus for ``svrbench app`` over HTTP on 127.0.0.1 (issue 25): the four injection
routes (an external command, a precomputed root, an ONNX segmenter path, a protocol path) refused, the
per-start token required, the job timeout killing a hung method with its processes, idle sockets closed,
uploads removed, and run folders confined after resolving links. Each case asserts its HTTP status and
message; the corpus fixture checks that no process is left and nothing is written outside tmp_path."""

from __future__ import annotations

import http.client
import io
import json
import os
import socket
import threading
import time

import numpy as np
import pytest
import trimesh

from svrbench.bench.cli.app import server as app_server
from svrbench.bench.cli.app.engine import Engine, allowed_from_args
from svrbench.bench.core.errors import InputError
from hostile_kit import PY, TINY_PROTOCOL, one_error, png_header
from hostile_kit import corpus_hygiene  # noqa: F401  (autouse: leftover processes, outside writes)

TOKEN = "corpus-token-abcdef0123456789"


@pytest.fixture(autouse=True)
def _no_variant_probe(monkeypatch):
    monkeypatch.setenv("SVRBENCH_MITSUBA_VARIANT", "scalar_rgb")


class App:
    """A served engine on a free port of 127.0.0.1; ``req`` sends one request (the token unless ``token=None``)."""

    def __init__(self, engine):
        self.engine = engine
        self.srv = app_server.make_server(engine, port=0, token=TOKEN)
        self.port = self.srv.server_address[1]
        threading.Thread(target=self.srv.serve_forever, daemon=True).start()

    def req(self, method, path, body=None, headers=None, token=TOKEN):
        c = http.client.HTTPConnection("127.0.0.1", self.port, timeout=60)
        h = dict(headers or {})
        if method == "POST" and not path.startswith("/api/upload"):
            h.setdefault("Content-Type", "application/json")
        if token is not None:
            h.setdefault("X-Svrbench-Token", token)
        c.request(method, path, body=json.dumps(body) if isinstance(body, dict) else body, headers=h)
        r = c.getresponse()
        data = r.read()
        c.close()
        return r.status, data, dict(r.getheaders())

    def error(self, method, path, body=None, **kw) -> tuple[int, str]:
        code, data, _ = self.req(method, path, body, **kw)
        return code, json.loads(data)["error"]

    def wait(self, job_id, seconds=120):
        end = time.time() + seconds
        while time.time() < end:
            job = json.loads(self.req("GET", f"/api/job?id={job_id}")[1])
            if job["state"] in ("done", "failed"):
                return job
            time.sleep(0.1)
        raise AssertionError("job did not finish")

    def close(self):
        self.srv.shutdown()
        self.srv.server_close()


def _meshes(tmp_path):
    (tmp_path / "meshes").mkdir(exist_ok=True)
    trimesh.creation.box((1.0, 0.6, 0.4)).export(tmp_path / "meshes" / "brick.obj")
    return tmp_path / "meshes"


@pytest.fixture
def app(tmp_path):
    a = App(Engine(tmp_path / "work", "folder", str(_meshes(tmp_path))))
    yield a
    a.close()


ITEM = {"kind": "item", "id": "brick", "segmenter": "alpha"}


# ---- the four injection routes of issue 25, item 1 ---------------------------------------------------
def test_external_command_in_the_request_is_refused(app, tmp_path):
    marker = tmp_path / "pwned"
    cmd = [PY, "-c", f"open({str(marker)!r}, 'w').write('x')"]
    for body in ({**ITEM, "method": "external", "method_options": {"command": cmd}},
                 {**ITEM, "method": "external"}, {**ITEM, "method": "oracle", "method_options": {"command": cmd}}):
        code, msg = app.error("POST", "/api/run", body)
        assert code == 400 and ("not offered" in msg or "method_options" in msg), msg
    time.sleep(0.3)
    assert not marker.exists() and not app.engine._busy


def test_precomputed_root_in_the_request_is_refused(app):
    code, msg = app.error("POST", "/api/run", {**ITEM, "method": "precomputed", "method_options": {"root": "/"}})
    assert code == 400 and "method_options" in msg
    code, msg = app.error("POST", "/api/run", {**ITEM, "method": "precomputed"})
    assert code == 400 and "'precomputed' is not offered" in msg


@pytest.mark.parametrize("route", ["/api/segment", "/api/run"])
def test_onnx_segmenter_path_from_the_request_is_refused(app, tmp_path, route):
    secret = tmp_path / "secret.onnx"
    secret.write_bytes(b"\x08\x01")
    body = {**ITEM, "segmenter": "onnx", "options": {"path": str(secret)}, "method": "oracle"}
    code, data, _ = app.req("POST", route, body)
    if route == "/api/run":  # the job starts (the method is offered) and fails at its segment stage
        job = app.wait(json.loads(data)["id"])
        code, msg = 400 if job["state"] == "failed" else 200, job["error"]
    else:
        msg = json.loads(data)["error"]
    assert code == 400 and "not a segmenter model given at start" in msg, msg


def test_protocol_path_from_the_request_is_refused(app, tmp_path):
    p = tmp_path / "mine.toml"
    p.write_text(TINY_PROTOCOL.format(name="mine"))
    for name in (str(p), "../../etc/x.toml", "mine"):
        code, msg = app.error("POST", "/api/run", {**ITEM, "method": "oracle", "protocol": name})
        assert code == 400 and "is not offered by this app" in msg, msg


def test_protocol_and_model_given_at_start_are_offered(tmp_path):
    p = tmp_path / "mine.toml"
    p.write_text(TINY_PROTOCOL.format(name="mine"))
    model = tmp_path / "seg.onnx"
    model.write_bytes(b"x")
    allowed = allowed_from_args(protocols=[str(p)], segmenter_models=[str(model)])
    assert allowed.protocol("mine") == str(p.resolve()) and allowed.protocol("onet") == "onet"
    assert allowed.segmenter_model("seg.onnx") == model.resolve() == allowed.segmenter_model(str(model))
    with pytest.raises(InputError, match="not a segmenter model"):
        allowed.segmenter_model("/etc/passwd")
    a = App(Engine(tmp_path / "work", "folder", str(_meshes(tmp_path)), allowed=allowed))
    try:
        job = a.wait(json.loads(a.req("POST", "/api/run", {**ITEM, "method": "oracle", "protocol": "mine"})[1])["id"])
        assert job["state"] == "done" and job["result"]["protocol"] == "mine", job["error"]
        info = json.loads(a.req("GET", "/api/info")[1])
        assert "mine" in info["protocols"] and info["segmenter_models"] == ["seg.onnx"]
        assert {m["id"] for m in info["methods"]} >= {"oracle", "hull1v"}
        assert not {"external", "precomputed", "onnx", "imported", "metta-official"} & {m["id"] for m in info["methods"]}
    finally:
        a.close()


def test_protocol_file_with_a_preset_name_is_refused_at_start(tmp_path):
    p = tmp_path / "onet.toml"
    p.write_text(TINY_PROTOCOL.format(name="onet"))
    with pytest.raises(InputError, match="'onet' is already taken"):
        allowed_from_args(protocols=[str(p)])


def test_default_methods_take_no_command_or_path():
    from svrbench.bench.cli.app.engine import DEFAULT_METHODS
    from svrbench.methods.registry import SPECS

    risky = {"command", "root", "path", "index", "repo", "python", "ckpt_dir", "cwd", "base_dir"}
    assert all(m in SPECS and not risky & set(SPECS[m].options) for m in DEFAULT_METHODS)


# ---- the token -----------------------------------------------------------------------------------------
@pytest.mark.parametrize("method,path", [("GET", "/"), ("GET", "/api/info"), ("GET", "/api/item.png?id=brick"),
                                         ("GET", "/api/job?id=x"), ("POST", "/api/run"), ("POST", "/api/segment"),
                                         ("POST", "/api/upload"), ("GET", "/runs/x/report/index.html")])
@pytest.mark.parametrize("token", [None, "wrong"])
def test_every_route_needs_the_token(app, method, path, token):
    body = {**ITEM, "method": "oracle"} if method == "POST" else None
    headers = {"Content-Type": "image/png"} if path == "/api/upload" else None
    code, data, _ = app.req(method, path, body, headers, token=token)
    assert code == 401 and b"token" in data
    assert not app.engine.jobs


def test_token_in_the_address_sets_a_cookie_the_page_uses(app):
    code, _, hdr = app.req("GET", f"/?token={TOKEN}", token=None)
    assert code == 303 and hdr["Location"] == "/"
    cookie = hdr["Set-Cookie"].split(";")[0]
    assert "HttpOnly" in hdr["Set-Cookie"] and "SameSite=Strict" in hdr["Set-Cookie"] and TOKEN in cookie
    code, body, _ = app.req("GET", "/", headers={"Cookie": cookie}, token=None)
    assert code == 200 and b"svrbench app" in body
    assert app.req("GET", "/api/info", headers={"Cookie": cookie}, token=None)[0] == 200
    assert app.req("GET", "/?token=nope", token=None)[0] == 401
    assert app.req("GET", "/static/app.js", token=None)[0] == 200  # the page's own script needs none
    assert app.srv.url.endswith(f"/?token={TOKEN}")


def test_foreign_origin_with_the_token_is_still_refused(app):
    code, msg = app.error("POST", "/api/run", {**ITEM, "method": "oracle"}, headers={"Origin": "http://evil.example"})
    assert code == 403 and "cross-origin" in msg


def test_tokens_differ_per_start(tmp_path):
    e = Engine(tmp_path / "work", None)
    a, b = app_server.make_server(e, port=0), app_server.make_server(e, port=0)
    try:
        assert a.token != b.token and len(a.token) >= 24
    finally:
        a.server_close()
        b.server_close()


# ---- the command line -----------------------------------------------------------------------------------
@pytest.mark.parametrize("argv,flag", [(["--host", "0.0.0.0"], "--host"), (["--host", "192.168.1.5"], "--host"),
                                      (["--job-timeout", "0"], "--job-timeout"),
                                      (["--method", "nope"], "nope"), (["--protocol", "/nonexistent.toml"], "nonexistent"),
                                      (["--segmenter-model", "/nonexistent.onnx"], "nonexistent")])
def test_app_command_line_is_refused_with_one_line(capsys, argv, flag):
    line = one_error(capsys, "app", "--port", "0", "--dataset", "none", *argv)
    assert flag in line


def test_fifo_segmenter_model_is_refused_at_start(tmp_path, capsys):
    os.mkfifo(tmp_path / "seg.onnx")
    line = one_error(capsys, "app", "--port", "0", "--dataset", "none", "--segmenter-model", tmp_path / "seg.onnx")
    assert "seg.onnx" in line and "FIFO" in line


# ---- jobs: timeout, uploads, sockets --------------------------------------------------------------------
def test_a_hung_method_is_killed_at_the_job_timeout(tmp_path):
    cfg = tmp_path / "methods.toml"
    cfg.write_text(f"""[[methods]]
id = "hang"
command = [{json.dumps(PY)}, "-c", "import subprocess, sys, time; subprocess.Popen([sys.executable, '-c', 'import time; time.sleep(120)'], start_new_session=True); time.sleep(120)"]
""")
    allowed = allowed_from_args(method_configs=[str(cfg)])
    a = App(Engine(tmp_path / "work", "folder", str(_meshes(tmp_path)), allowed=allowed, job_timeout_s=3))
    try:
        t0 = time.time()
        job = a.wait(json.loads(a.req("POST", "/api/run", {**ITEM, "method": "hang"})[1])["id"], seconds=60)
        assert job["state"] == "failed" and "timed out after 3 s" in job["error"] and time.time() - t0 < 30
        assert not a.engine._busy  # the next job is accepted
        nxt = a.wait(json.loads(a.req("POST", "/api/run", {**ITEM, "method": "oracle"})[1])["id"])
        assert nxt["state"] == "done", nxt["error"]
    finally:
        a.close()


def test_idle_connections_are_closed(tmp_path, monkeypatch):
    monkeypatch.setattr(app_server, "SOCKET_TIMEOUT_S", 1.0)
    a = App(Engine(tmp_path / "work", None))
    try:
        s = socket.create_connection(("127.0.0.1", a.port), timeout=10)
        s.sendall(b"POST /api/run HTTP/1.1\r\nHost: 127.0.0.1\r\n")  # never finishes its headers
        t0 = time.time()
        assert s.recv(1024) == b"" and time.time() - t0 < 8  # closed by the server
        s.close()
    finally:
        a.close()


def _png(n=48):
    from PIL import Image

    buf = io.BytesIO()
    yy, xx = np.mgrid[:n, :n]
    img = np.where(((xx - n / 2) ** 2 + (yy - n / 2) ** 2 < (n / 4) ** 2)[..., None], 50, 255).astype(np.uint8)
    Image.fromarray(np.repeat(img, 3, -1)).save(buf, format="PNG")
    return buf.getvalue()


def test_upload_over_the_side_bound_is_refused_from_its_header(app, tmp_path):
    body = png_header(tmp_path / "h.png", 8192, 8192).read_bytes()
    code, msg = app.error("POST", "/api/upload", body, headers={"Content-Type": "image/png"})
    assert code == 400 and "8192x8192, over 4096 px a side" in msg
    assert not list((app.engine.work / "uploads").iterdir())


def test_uploads_are_removed_when_their_job_ends(app):
    code, data, _ = app.req("POST", "/api/upload", _png(), {"Content-Type": "image/png"})
    uid = json.loads(data)["id"]
    assert code == 200 and len(list((app.engine.work / "uploads").iterdir())) == 1
    job = app.wait(json.loads(app.req("POST", "/api/run", {"kind": "upload", "id": uid, "segmenter": "background",
                                                           "method": "hull1v"})[1])["id"])
    assert job["state"] == "done", job["error"]
    assert not list((app.engine.work / "uploads").iterdir()) and not list((app.engine.work / "jobs").iterdir())


def test_uploads_beyond_the_cap_are_swept(app, monkeypatch):
    from svrbench.bench.cli.app import engine as eng

    monkeypatch.setattr(eng, "MAX_UPLOADS", 3)
    ids = [json.loads(app.req("POST", "/api/upload", _png(), {"Content-Type": "image/png"})[1])["id"] for _ in range(5)]
    left = sorted(p.stem for p in (app.engine.work / "uploads").iterdir())
    assert len(left) == 3 and left == sorted(ids[-3:])


# ---- run folders ----------------------------------------------------------------------------------------
def test_symlinked_run_folder_outside_runs_is_not_served(tmp_path):
    from svrbench.bench.harness.records import Record

    outside_run = tmp_path / "elsewhere"
    Record(key="k", status="ok", method={"id": "oracle", "label": "oracle"}, item={"id": "i"},
           protocol={"name": "onet", "version": 1}, metrics={}).save(outside_run)
    (outside_run / "secret.txt").write_text("secret")
    (tmp_path / "runs").mkdir()
    os.symlink(outside_run, tmp_path / "runs" / "linked")
    inside = tmp_path / "runs" / "real"
    Record(key="k", status="ok", method={"id": "oracle", "label": "oracle"}, item={"id": "i"},
           protocol={"name": "onet", "version": 1}, metrics={}).save(inside)
    os.symlink(tmp_path / "elsewhere" / "secret.txt", inside / "leak.txt")
    a = App(Engine(tmp_path / "work", None, runs=tmp_path / "runs"))
    try:
        assert json.loads(a.req("GET", "/api/info")[1])["runs"] == ["real"]
        assert a.req("GET", "/runs/linked/secret.txt")[0] == 400
        assert a.req("GET", "/runs/real/leak.txt")[0] == 404  # a link inside a run folder pointing out
        assert a.req("GET", "/api/run-dir?name=linked")[0] == 400
    finally:
        a.close()


def test_fifo_texture_of_a_dataset_item_fails_the_request_not_the_app(tmp_path):
    meshes = _meshes(tmp_path)
    (meshes / "tex.obj").write_text("mtllib tex.mtl\nusemtl m\nv 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nvt 0 0\nvt 1 0\n"
                                    "vt 0 1\nf 1/1 2/2 3/3\nf 1/1 2/2 4/3\nf 1/1 3/2 4/3\nf 2/1 3/2 4/3\n")
    (meshes / "tex.mtl").write_text("newmtl m\nmap_Kd tex.png\n")
    os.mkfifo(meshes / "tex.png")
    a = App(Engine(tmp_path / "work", "folder", str(meshes)))
    try:
        t0 = time.time()
        code, msg = a.error("GET", "/api/item.png?id=tex")
        assert code == 400 and "tex.png" in msg and "FIFO" in msg and time.time() - t0 < 60
        assert a.req("GET", "/api/item.png?id=brick")[0] == 200  # the app still answers
    finally:
        a.close()
