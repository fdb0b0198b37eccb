"""``facebones view``: the local server (always) and the three.js page in headless Chromium.

The browser tests rig the ICT-FaceKit head through the CLI (with two extra clips named like
action units, ``AU12`` and ``AU26``), serve it with :func:`facebones.view.serve`, and run
``tools/viewer_check.mjs`` (playwright-core driving Debian's Chromium with SwiftShader WebGL).
Without Chromium they skip locally and fail under ``CI=true`` (``scripts/setup_browser.sh`` installs it).
"""

import http.client
import json
import os
import re
import selectors
import shutil
import socket
import subprocess
import sys
import threading
import time
import urllib.error
import urllib.request
from pathlib import Path
from types import SimpleNamespace

import pytest
from conftest import REPO, corpus_file, require

from facebones import view
from facebones.errors import FacebonesError
from facebones.gltf_read import read_glb

CHROMIUM = os.environ.get("CHROMIUM", "/usr/bin/chromium")
CHECK = REPO / "tools" / "viewer_check.mjs"

# Share of mouth-region pixels that must change (by > 16/255 in some channel) when happiness is
# posed at its apex. Measured: ICT head 0.11, Suzanne 0.17; two renders of the same pose differ by 0.
MOUTH_MIN = 0.02

# Hardening tests (server only): a burst of BURST concurrent requests must each be answered within
# ANSWER_S; a half-open connection must be closed within SHORT_TIMEOUT + CLOSE_SLACK_S.
BURST = 200
ANSWER_S = 5.0
SHORT_TIMEOUT = 0.5
CLOSE_SLACK_S = 2.5
HALF_OPEN = 150


def _get(url):
    try:
        with urllib.request.urlopen(url, timeout=30) as r:
            return r.status, r.headers.get("Content-Type"), r.read()
    except urllib.error.HTTPError as e:
        return e.code, e.headers.get("Content-Type"), e.read()


@pytest.fixture(scope="module")
def small_glb(tmp_path_factory):
    out = tmp_path_factory.mktemp("view") / "suz.glb"
    src = corpus_file("suzanne/suzanne.obj")
    res = subprocess.run(
        [sys.executable, "-m", "facebones.cli", "rig", str(src), "-o", str(out), "--quiet"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert res.returncode == 0, res.stderr
    return out


@pytest.fixture()
def served(small_glb):
    server, url = view.serve(small_glb, open_browser=False)
    yield url
    server.shutdown()
    server.server_close()


# ----------------------------------------------------------------------------- server only


def test_serves_page_rig_and_three_with_mime_types(served, small_glb):
    status, ctype, body = _get(served)
    assert status == 200 and ctype.startswith("text/html")
    html = body.decode()
    imap = re.search(r'<script type="importmap">(.*?)</script>', html, re.S).group(1)
    imports = json.loads(imap)["imports"]
    assert imports == {"three": "/three/build/three.module.js", "three/addons/": "/three/examples/jsm/"}
    status, ctype, body = _get(served + "rig.glb")
    assert (status, ctype) == (200, "model/gltf-binary") and body == small_glb.read_bytes()
    for path in (
        "viewer.js",
        "three/build/three.module.js",
        "three/build/three.core.js",
        "three/examples/jsm/loaders/GLTFLoader.js",
        "three/examples/jsm/controls/OrbitControls.js",
    ):
        status, ctype, _ = _get(served + path)
        assert (status, ctype.split(";")[0]) == (200, "text/javascript"), path
    assert _get(served + "viewer.css")[1].startswith("text/css")
    assert _get(served + "favicon.ico")[0] == 204


@pytest.mark.parametrize(
    "path",
    ["nope.js", "three/../../package.json", "three/%2e%2e/%2e%2e/package.json", "../view.py", "a/b.js"],
)
def test_refuses_paths_outside_the_served_folders(served, path):
    assert _get(served + path)[0] == 404


def test_viewer_files_need_no_network():
    for f in (view.VIEWER_DIR).iterdir():
        text = f.read_text()
        assert not re.search(r"https?://", text), f"{f.name} references a remote URL"


def test_loopback_only_and_bad_inputs(tmp_path, small_glb):
    with pytest.raises(FacebonesError, match="loopback"):
        view.serve(small_glb, host="0.0.0.0", open_browser=False)
    with pytest.raises(FacebonesError, match="no such file"):
        view.serve(tmp_path / "missing.glb", open_browser=False)
    bad = tmp_path / "bad.glb"
    bad.write_text("solid x\n")
    with pytest.raises(FacebonesError, match="not a GLB"):
        view.serve(bad, open_browser=False)


def test_missing_three_names_setup_script(monkeypatch, tmp_path, small_glb):
    monkeypatch.setenv("FACEBONES_THREE", str(tmp_path))
    with pytest.raises(FacebonesError, match=r"scripts/setup\.sh"):
        view.serve(small_glb, open_browser=False)


def test_three_from_env(monkeypatch, tmp_path):
    copy = tmp_path / "three"
    for rel in ("build/three.module.js", "examples/jsm/loaders/GLTFLoader.js"):
        (copy / rel).parent.mkdir(parents=True, exist_ok=True)
        (copy / rel).write_text("// stub\n")
    monkeypatch.setenv("FACEBONES_THREE", str(copy))
    assert view.find_three() == copy.resolve()


def test_port_in_use_is_a_one_line_error(served, small_glb):
    port = int(served.rsplit(":", 1)[1].strip("/"))
    with pytest.raises(FacebonesError, match="another --port"):
        view.serve(small_glb, port=port, open_browser=False)


def test_main_view_prints_url_and_stops(small_glb, capsys):
    stop = threading.Event()
    args = SimpleNamespace(input=str(small_glb), port=0, no_open=True)
    t = threading.Timer(0.5, stop.set)
    t.start()
    assert view.main_view(args, stop=stop) == 0
    out = capsys.readouterr().out
    assert re.search(r"http://127\.0\.0\.1:\d+/", out)


def test_cli_view_serves_until_interrupted(small_glb):
    import signal

    p = subprocess.Popen(
        [sys.executable, "-m", "facebones.cli", "view", str(small_glb), "--no-open"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    watchdog = threading.Timer(120, p.kill)  # a server that never prints its URL must not hang the suite
    watchdog.start()
    try:
        line = p.stdout.readline()
        found = re.search(r"http://127\.0\.0\.1:\d+/", line)
        assert found, f"no URL printed: {line!r} {p.stderr.read() if p.poll() is not None else ''}"
        url = found.group(0)
        status, ctype, _ = _get(url)
        assert status == 200 and ctype.startswith("text/html")
        assert _get(url + "rig.glb")[2] == small_glb.read_bytes()
        p.send_signal(signal.SIGINT)
        out, err = p.communicate(timeout=30)
    finally:
        watchdog.cancel()
        if p.poll() is None:
            p.kill()
            p.communicate()
    assert p.returncode == 0, err
    assert "stopped" in out and "Traceback" not in err


# ----------------------------------------------------------------------------- hardening (server only)


@pytest.fixture()
def fake_glb(tmp_path):
    """A file with the GLB magic: enough for the server, which never parses the rig."""
    p = tmp_path / "fake.glb"
    p.write_bytes(b"glTF" + bytes(range(256)) * 64)
    return p


@pytest.fixture()
def start(fake_glb):
    """``start(**serve_kwargs) -> (server, port)``; every server is stopped after the test."""
    servers = []

    def _start(**kw):
        server, _ = view.serve(fake_glb, open_browser=False, **kw)
        servers.append(server)
        return server, server.server_address[1]

    yield _start
    for server in servers:
        server.shutdown()
        server.server_close()


def _raw(port: int, data: bytes, timeout: float = ANSWER_S) -> bytes:
    """Send ``data`` to 127.0.0.1:port and read until the server closes (or ``timeout`` passes)."""
    with socket.create_connection(("127.0.0.1", port), timeout=timeout) as s:
        s.sendall(data)
        chunks = []
        while chunk := s.recv(65536):
            chunks.append(chunk)
    return b"".join(chunks)


def _status(response: bytes) -> int:
    return int(response.split(b" ", 2)[1])


def _get_with_host(port: int, host: str | None, method: str = "GET") -> bytes:
    head = f"{method} /rig.glb HTTP/1.1\r\n" + (f"Host: {host}\r\n" if host is not None else "")
    return _raw(port, (head + "Connection: close\r\n\r\n").encode())


def _closed_after(sock: socket.socket, limit: float) -> float:
    """Seconds until the server closes ``sock`` (recv returns b""); fails if it stays open ``limit`` s."""
    t0 = time.monotonic()
    sock.settimeout(limit)
    try:
        data = sock.recv(65536)
    except TimeoutError:
        pytest.fail(f"the server kept an idle connection open for over {limit} s")
    assert data == b"", data[:200]
    return time.monotonic() - t0


def test_good_host_headers_are_answered(start, fake_glb):
    _, port = start()
    for host in (f"127.0.0.1:{port}", f"localhost:{port}", f"[::1]:{port}", f"LocalHost:{port}"):
        res = _get_with_host(port, host)
        assert _status(res) == 200, host
        assert res.endswith(fake_glb.read_bytes()), host


def test_foreign_host_headers_are_refused(start):
    """DNS rebinding: a page on another name pointed at 127.0.0.1 must not read the rig."""
    _, port = start()
    other = port + 1 if port < 65535 else port - 1
    bad = [
        "evil.example",
        f"evil.example:{port}",
        f"127.0.0.1.evil.example:{port}",
        f"localhost.evil.example:{port}",
        f"127.0.0.1:{other}",
        f"localhost:{other}",
        "127.0.0.1",  # browsers always send a non-80 port
        "localhost",
        f"127.0.0.2:{port}",  # not the address we listen on
        "",
        None,  # no Host header at all
    ]
    for host in bad:
        res = _get_with_host(port, host)
        assert _status(res) == 403, (host, res[:200])
        head, _, body = res.partition(b"\r\n\r\n")
        assert b"glTF" not in body and 0 < len(body) < 200, (host, body)
    # a second Host header and an absolute-form target naming another host are refused too
    twice = (
        f"GET /rig.glb HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nHost: evil.example\r\nConnection: close\r\n\r\n"
    )
    assert _status(_raw(port, twice.encode())) == 403
    absolute = (
        f"GET http://evil.example/rig.glb HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nConnection: close\r\n\r\n"
    )
    assert _status(_raw(port, absolute.encode())) == 403
    assert _status(_get_with_host(port, "evil.example", method="POST")) == 403  # the Host check comes first


def test_ipv6_server_takes_its_own_bracketed_host(start):
    require(socket.has_ipv6, "this Python has no IPv6")
    try:
        server, port = start(host="::1")
    except FacebonesError as exc:
        require(False, f"no IPv6 loopback here: {exc}")
    with socket.create_connection(("::1", port), timeout=ANSWER_S) as s:
        s.sendall(f"GET / HTTP/1.1\r\nHost: [::1]:{port}\r\nConnection: close\r\n\r\n".encode())
        assert s.recv(64).startswith(b"HTTP/1.1 200 ")
    assert view.allowed_hosts("::1", port) >= {f"[::1]:{port}", f"localhost:{port}"}


def _burst(port: int, n: int, request: bytes, limit: float) -> list:
    """Open ``n`` non-blocking connections to 127.0.0.1:port at once (one tight loop of connects,
    so the SYNs reach the listen queue together), send ``request`` on each as it connects and read
    each answer to EOF. Returns per connection ``(response bytes or None, seconds or error)``."""
    sel = selectors.DefaultSelector()
    out: list = [None] * n
    t0 = time.monotonic()
    socks = []
    try:
        for k in range(n):
            s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
            s.setblocking(False)
            socks.append(s)
            s.connect_ex(("127.0.0.1", port))
            sel.register(s, selectors.EVENT_WRITE, [k, b""])
        pending = n
        while pending and time.monotonic() - t0 < limit:
            for key, ev in sel.select(timeout=0.2):
                s, (k, buf) = key.fileobj, key.data
                if ev & selectors.EVENT_WRITE:
                    err = s.getsockopt(socket.SOL_SOCKET, socket.SO_ERROR)
                    if err:
                        out[k], pending = (None, os.strerror(err)), pending - 1
                        sel.unregister(s)
                        continue
                    s.send(request)
                    sel.modify(s, selectors.EVENT_READ, key.data)
                    continue
                try:
                    chunk = s.recv(65536)
                except OSError as exc:
                    out[k], pending = (None, repr(exc)), pending - 1
                    sel.unregister(s)
                    continue
                if chunk:
                    key.data[1] = buf + chunk
                else:
                    out[k], pending = (buf, time.monotonic() - t0), pending - 1
                    sel.unregister(s)
    finally:
        sel.close()
        for s in socks:
            s.close()
    return [r if r is not None else (None, f"no answer within {limit} s") for r in out]


def test_burst_of_concurrent_requests_is_answered(start, fake_glb):
    """BURST clients connect at the same moment; each gets 200 and the whole rig within ANSWER_S
    (a listen queue of 5 drops most of the SYNs, and the kernel retries them after 1, 3, 7 s)."""
    _, port = start()
    want = fake_glb.read_bytes()
    request = f"GET /rig.glb HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nConnection: close\r\n\r\n".encode()
    results = _burst(port, BURST, request, limit=ANSWER_S + 2)
    bad = [
        (k, (res or b"")[:40], t)
        for k, (res, t) in enumerate(results)
        if res is None or not res.startswith(b"HTTP/1.1 200 ") or not res.endswith(want) or t > ANSWER_S
    ]
    assert not bad, f"{len(bad)} of {BURST} requests failed or were slow: {bad[:5]}"


@pytest.mark.parametrize("method", ["POST", "PUT", "DELETE", "PATCH", "OPTIONS", "TRACE", "FROB"])
def test_other_methods_get_405_with_allow(start, method):
    _, port = start()
    conn = http.client.HTTPConnection("127.0.0.1", port, timeout=ANSWER_S)
    try:
        conn.request(method, "/rig.glb", body=b"x" * 10 if method in ("POST", "PUT", "PATCH") else None)
        r = conn.getresponse()
        body = r.read()
        assert r.status == 405, (r.status, body)
        assert r.getheader("Allow") == "GET, HEAD"
        assert r.getheader("Connection") == "close" and b"glTF" not in body
    finally:
        conn.close()


def test_head_answers_headers_only(start, fake_glb):
    _, port = start()
    conn = http.client.HTTPConnection("127.0.0.1", port, timeout=ANSWER_S)
    try:
        conn.request("HEAD", "/rig.glb")
        r = conn.getresponse()
        assert r.status == 200 and r.read() == b""
        assert int(r.getheader("Content-Length")) == fake_glb.stat().st_size
        conn.request("GET", "/rig.glb")  # the keep-alive connection is still usable after HEAD
        assert conn.getresponse().read() == fake_glb.read_bytes()
    finally:
        conn.close()


@pytest.mark.parametrize(
    "sent",
    [b"", b"GET /rig", b"GET /rig.glb HTTP/1.1\r\nHost: 127.0.0.1"],
    ids=["nothing", "partial-request-line", "partial-headers"],
)
def test_half_open_connection_is_closed_after_the_timeout(start, sent):
    _, port = start(timeout=SHORT_TIMEOUT)
    with socket.create_connection(("127.0.0.1", port), timeout=ANSWER_S) as s:
        s.sendall(sent)
        waited = _closed_after(s, SHORT_TIMEOUT + CLOSE_SLACK_S)
    assert waited >= SHORT_TIMEOUT * 0.8  # closed by the timeout, not at once


def test_idle_keep_alive_connection_is_closed_after_the_timeout(start, fake_glb):
    _, port = start(timeout=SHORT_TIMEOUT)
    with socket.create_connection(("127.0.0.1", port), timeout=ANSWER_S) as s:
        s.sendall(f"GET /rig.glb HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\n\r\n".encode())
        want = len(fake_glb.read_bytes())
        got = b""
        while b"\r\n\r\n" not in got or len(got.partition(b"\r\n\r\n")[2]) < want:
            chunk = s.recv(65536)
            assert chunk, "closed before the whole response"
            got += chunk
        assert _status(got) == 200
        _closed_after(s, SHORT_TIMEOUT + CLOSE_SLACK_S)


def test_many_half_open_connections_do_not_block_a_request(start):
    """HALF_OPEN idle or stalled connections (the timeout far away) and a normal request still gets 200."""
    _, port = start(timeout=60)
    idle = []
    try:
        for k in range(HALF_OPEN):
            s = socket.create_connection(("127.0.0.1", port), timeout=ANSWER_S)
            if k % 2:
                s.sendall(b"GET /ri")
            idle.append(s)
        t0 = time.monotonic()
        res = _get_with_host(port, f"127.0.0.1:{port}")
        assert _status(res) == 200 and time.monotonic() - t0 < ANSWER_S
    finally:
        for s in idle:
            s.close()


def test_connections_over_the_cap_get_503_at_once(start):
    cap = 4
    _, port = start(timeout=60, max_connections=cap)
    idle = [socket.create_connection(("127.0.0.1", port), timeout=ANSWER_S) for _ in range(cap)]
    try:
        t0 = time.monotonic()
        res = _get_with_host(port, f"127.0.0.1:{port}")
        assert _status(res) == 503 and time.monotonic() - t0 < ANSWER_S, res[:200]
        assert res.endswith(b"\r\n\r\ntoo many connections; retry\n")
    finally:
        for s in idle:
            s.close()
    deadline = time.monotonic() + ANSWER_S  # the closed connections free their slots
    while True:
        res = _get_with_host(port, f"127.0.0.1:{port}")
        if _status(res) == 200 or time.monotonic() > deadline:
            break
        time.sleep(0.05)
    assert _status(res) == 200


def test_serve_rejects_bad_limits(fake_glb):
    with pytest.raises(FacebonesError, match="timeout"):
        view.serve(fake_glb, open_browser=False, timeout=0)
    with pytest.raises(FacebonesError, match="max_connections"):
        view.serve(fake_glb, open_browser=False, max_connections=0)
    assert view.CONNECTION_TIMEOUT > 0 and view.REQUEST_QUEUE_SIZE >= 128


# ----------------------------------------------------------------------------- browser
def _require_browser() -> None:
    """Chromium, node and playwright-core, or stop the test (``require``)."""
    require(Path(CHROMIUM).exists(), f"{CHROMIUM} missing: run scripts/setup_browser.sh (as root)")
    require(
        shutil.which("node") is not None and (REPO / "tools" / "node_modules" / "playwright-core").is_dir(),
        "node or tools/node_modules/playwright-core missing: run scripts/setup.sh",
    )


def _run_page_script(script: Path, source: str, glbs: list, timeout: int = 600, **serve_kw):
    """Write the page script ``source`` to ``script``, serve each GLB on loopback (``serve_kw``: more
    arguments of :func:`facebones.view.serve`), run the script under node with their URLs, and
    return its last line of output as JSON."""
    script.write_text(source)
    servers = [view.serve(p, open_browser=False, **serve_kw) for p in glbs]
    try:
        run = subprocess.run(
            ["node", str(script), *(url for _, url in servers)],
            capture_output=True,
            text=True,
            timeout=timeout,
            env={**os.environ, "CHROMIUM": CHROMIUM, "FB_TOOLS": str(REPO / "tools")},
        )
    finally:
        for server, _ in servers:
            server.shutdown()
            server.server_close()
    assert run.returncode == 0, run.stderr[-3000:]
    return json.loads(run.stdout.strip().splitlines()[-1])


@pytest.fixture(scope="module")
def page_check(tmp_path_factory):
    _require_browser()
    tmp = tmp_path_factory.mktemp("viewer")
    extra = tmp / "aus.json"
    extra.write_text(json.dumps({"clips": {"AU12": {"aus": {"12": 1.0}}, "AU26": {"aus": {"26": 1.0}}}}))
    glb = tmp / "ict.glb"
    src = corpus_file("ict-facekit/generic_neutral_mesh.obj")
    res = subprocess.run(
        [sys.executable, "-m", "facebones.cli", "rig", str(src), "-o", str(glb), "--quiet"]
        + ["--expressions", str(extra)],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert res.returncode == 0, res.stderr
    server, url = view.serve(glb, open_browser=False)
    try:
        run = subprocess.run(
            ["node", str(CHECK), url, "--out", str(tmp / "shots")],
            capture_output=True,
            text=True,
            timeout=600,
            env={**os.environ, "CHROMIUM": CHROMIUM},
        )
    finally:
        server.shutdown()
        server.server_close()
    try:
        result = json.loads(run.stdout)
    except json.JSONDecodeError:
        pytest.fail(f"viewer_check.mjs printed no JSON (status {run.returncode}): {run.stdout} {run.stderr}")
    assert run.returncode == 0 and result["ready"], json.dumps(result, indent=1)[:4000]
    return result, read_glb(glb.read_bytes())


def test_page_lists_every_clip(page_check):
    result, g = page_check
    assert result["clips"] == list(g["clips"])
    assert {"happiness", "showcase", "AU12", "AU26"} <= set(result["clips"])


def test_sliders_for_emotions_and_action_units(page_check):
    result, g = page_check
    emotions = ["happiness", "anger", "sadness", "fear", "disgust", "surprise"]
    assert result["sliders"][:6] == emotions
    assert {"AU12", "AU26"} <= set(result["sliders"])
    assert "showcase" not in result["sliders"]  # several apexes: buttons only
    assert result["apex"]["happiness"] == pytest.approx(float(g["clips"]["happiness"]["times"][1]))


def test_happiness_changes_the_mouth(page_check):
    result, _ = page_check
    assert result["diffNoise"] == 0  # rendering the same pose twice gives the same pixels
    assert result["regions"]["mouth"]["source"].startswith("projected")
    assert result["diffMouth"] > MOUTH_MIN, result["diffDetails"]
    assert result["diffMouth"] > 10 * result["diffTop"], result["diffDetails"]  # the brow stays put
    assert result["playing"] == "happiness" and result["diffPlaying"] > MOUTH_MIN / 2
    assert result["diffAfterReset"] == 0  # reset returns exactly to the rest pose
    assert all(Path(p).stat().st_size > 1000 for p in result["screenshots"])


def test_no_console_errors(page_check):
    result, _ = page_check
    assert result["consoleErrors"] == []
    assert result["pageErrors"] == []
    assert result["viewerErrors"] == []
    # a request the browser cancelled itself is tolerated only if the rig still loaded
    assert result["ready"] is True


# ----------------------------------------------------------------------------- clip names are readable

# Opens each URL and reports every clip-row name and slider label: its text, whether its content is
# wider or taller than its box (cut, e.g. by an ellipsis), whether it leaves the panel, the width of
# the slider beside it, and whether the panel scrolls sideways.
LABEL_CHECK = """
import { createRequire } from 'node:module';
const require = createRequire(process.env.FB_TOOLS + '/');
const { chromium } = require('playwright-core');
const FLAGS = ['--headless', '--no-sandbox', '--disable-gpu', '--enable-unsafe-swiftshader',
               '--use-angle=swiftshader', '--no-first-run', '--disable-background-networking'];
const browser = await chromium.launch({ executablePath: process.env.CHROMIUM, headless: true, args: FLAGS });
const out = [];
try {
  for (const url of process.argv.slice(2)) {
    const page = await browser.newPage({ viewport: { width: 760, height: 480 }, deviceScaleFactor: 1 });
    const errors = [];
    page.on('console', (m) => { if (m.type() === 'error') errors.push(m.text()); });
    page.on('pageerror', (e) => errors.push(String(e)));
    await page.goto(url, { waitUntil: 'load', timeout: 60000 });
    const done = () => { const v = window.facebonesViewer; return v && (v.ready || v.failed); };
    await page.waitForFunction(done, null, { timeout: 60000, polling: 100 });
    const res = await page.evaluate(() => {
      const panel = document.getElementById('panel').getBoundingClientRect();
      const pane = document.getElementById('panel');
      const spans = [...document.querySelectorAll('#clips li .name, .sliders label span')];
      const labels = spans.map((el) => {
        const r = el.getBoundingClientRect();
        const row = el.closest('label');
        const slider = row ? row.querySelector('input[type=range]') : null;
        return { text: el.textContent, kind: row ? 'slider' : 'clip',
                 cutX: el.scrollWidth > el.clientWidth, cutY: el.scrollHeight > el.clientHeight,
                 width: r.width, inside: r.left >= panel.left - 0.5 && r.right <= panel.right + 0.5,
                 sliderWidth: slider ? slider.getBoundingClientRect().width : null };
      });
      return { ready: window.facebonesViewer.ready, clips: window.facebonesViewer.clips, labels,
               panelScrollsX: pane.scrollWidth > pane.clientWidth };
    });
    out.push({ url, consoleErrors: errors, ...res });
    await page.close();
  }
} finally {
  await browser.close();
}
process.stdout.write(JSON.stringify(out) + '\\n');
"""

# Clip names longer than the old fixed label column (88 px) and the clip row; without spaces too.
LONG_CLIPS = {
    "AU12_lip_corner_puller_with_a_long_name": {"aus": {"12": 1.0}},
    "a_rather_long_custom_expression_name_without_spaces": {"aus": {"26": 1.0}},
    "smile with the mouth corners raised": {"aus": {"12": 0.6, "6": 0.6}},
}
# A slider beside a long name keeps at least this width (px) to stay usable.
SLIDER_MIN_PX = 72


@pytest.fixture(scope="module")
def label_check(tmp_path_factory):
    """Suzanne rigged with LONG_CLIPS, and the morph-target rig (ARKit-named shapes)."""
    _require_browser()
    from test_morphs import morph_rig_glb

    tmp = tmp_path_factory.mktemp("viewer_labels")
    extra = tmp / "long.json"
    extra.write_text(json.dumps({"clips": LONG_CLIPS}))
    glb = tmp / "suz_long.glb"
    res = subprocess.run(
        [
            sys.executable,
            "-m",
            "facebones.cli",
            "rig",
            str(corpus_file("suzanne/suzanne.obj")),
            "-o",
            str(glb),
        ]
        + ["--quiet", "--expressions", str(extra)],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert res.returncode == 0, res.stderr
    morph_glb, _ = morph_rig_glb(tmp / "suz_morphs.glb")
    return _run_page_script(tmp / "label_check.mjs", LABEL_CHECK, [glb, morph_glb])


def test_clip_names_are_not_cut(label_check):
    long_page, morph_page = label_check
    for page in label_check:
        assert page["ready"] and page["consoleErrors"] == [], page
        assert page["panelScrollsX"] is False, page["url"]
    assert set(LONG_CLIPS) <= set(long_page["clips"])
    shown = [d["text"] for d in long_page["labels"]]
    for name in LONG_CLIPS:  # a play row and a slider row each
        assert shown.count(name) == 2, (name, shown)
    assert {"happiness", "showcase"} <= set(shown)
    for page in label_check:
        for d in page["labels"]:
            assert not d["cutX"] and not d["cutY"] and d["inside"] and d["width"] > 0, d
            if d["kind"] == "slider":
                assert d["sliderWidth"] >= SLIDER_MIN_PX, d
    assert any(d["kind"] == "slider" for d in morph_page["labels"])  # the Shapes rows were checked too


# ----------------------------------------------------------------------------- textures in the page

# Opens each URL, waits for the viewer, renders the rest pose and summarises the pixels that are not
# background (scene.background 0x2a2d33): count, mean RGB, share whose red beats both other channels
# by 2x (and the same for green). One JSON line: a list, one entry per URL.
COLOUR_CHECK = """
import { createRequire } from 'node:module';
const require = createRequire(process.env.FB_TOOLS + '/');
const { chromium } = require('playwright-core');
const FLAGS = ['--headless', '--no-sandbox', '--disable-gpu', '--enable-unsafe-swiftshader',
               '--use-angle=swiftshader', '--no-first-run', '--disable-background-networking'];
const browser = await chromium.launch({ executablePath: process.env.CHROMIUM, headless: true, args: FLAGS });
const out = [];
try {
  for (const url of process.argv.slice(2)) {
    const page = await browser.newPage({ viewport: { width: 760, height: 480 }, deviceScaleFactor: 1 });
    const errors = [];
    page.on('console', (m) => { if (m.type() === 'error') errors.push(m.text()); });
    page.on('pageerror', (e) => errors.push(String(e)));
    await page.goto(url, { waitUntil: 'load', timeout: 60000 });
    const done = () => { const v = window.facebonesViewer; return v && (v.ready || v.failed); };
    await page.waitForFunction(done, null, { timeout: 60000, polling: 100 });
    const stats = await page.evaluate(() => {
      const v = window.facebonesViewer;
      v.resetPose();
      const { width, height, data } = v.capture();
      const bg = [0x2a, 0x2d, 0x33];
      let n = 0, red = 0, green = 0;
      const sum = [0, 0, 0];
      for (let i = 0; i < width * height * 4; i += 4) {
        const r = data[i], g = data[i + 1], b = data[i + 2];
        if (Math.max(Math.abs(r - bg[0]), Math.abs(g - bg[1]), Math.abs(b - bg[2])) <= 24) continue;
        n++; sum[0] += r; sum[1] += g; sum[2] += b;
        if (r > 2 * g && r > 2 * b) red++;
        if (g > 2 * r && g > 2 * b) green++;
      }
      const k = Math.max(n, 1);
      return { ready: v.ready, pixels: n, share: n / (width * height), mean: sum.map((s) => s / k),
               red: red / k, green: green / k, errors: v.errors };
    });
    out.push({ url, consoleErrors: errors, ...stats });
    await page.close();
  }
} finally {
  await browser.close();
}
process.stdout.write(JSON.stringify(out) + '\\n');
"""


@pytest.fixture(scope="module")
def colour_check(tmp_path_factory):
    """LeePerrySmith rigged three ways: with a pure red texture, a pure green one, and untextured."""
    _require_browser()
    from textured import solid_png, textured_lee

    import facebones

    tmp = tmp_path_factory.mktemp("viewer_tex")
    glbs = {}
    for name, rgb in (("red", (255, 0, 0)), ("green", (0, 255, 0))):
        (tmp / name).mkdir()
        r = facebones.rig(textured_lee(tmp / name, solid_png(rgb)))
        glbs[name] = r.save(tmp / f"{name}.glb")
    glbs["plain"] = facebones.rig(corpus_file("lee-perry-smith/LeePerrySmith.obj")).save(tmp / "plain.glb")
    res = _run_page_script(tmp / "colour_check.mjs", COLOUR_CHECK, list(glbs.values()))
    return {name: d for name, d in zip(glbs, res, strict=True)}, glbs


def test_texture_pixels_show_in_the_page(colour_check):
    res, glbs = colour_check
    for name, d in res.items():
        assert d["ready"] and d["consoleErrors"] == [] and d["errors"] == [], (name, d)
        assert d["share"] > 0.05, (name, d)  # the head fills a good part of the canvas
    g = read_glb(glbs["red"].read_bytes())
    assert g["materials"][0]["image"] is not None and g["texcoord_0"] is not None  # the GLB has the texture
    red, green, plain = res["red"], res["green"], res["plain"]
    # the red texture makes the face red, the green one green: the colour comes from the texture
    assert red["red"] > 0.9 and red["green"] == 0, red
    assert green["green"] > 0.9 and green["red"] == 0, green
    r, gg, b = red["mean"]
    assert r > 3 * max(gg, b), red
    r, gg, b = green["mean"]
    assert gg > 3 * max(r, b), green
    # untextured: the skin colour (warm, r >= g >= b, not saturated red or green)
    r, gg, b = plain["mean"]
    assert plain["red"] < 0.05 and plain["green"] == 0, plain
    assert r >= gg >= b and r < 2 * b, plain


# ----------------------------------------------------------------------------- morph targets in the page

# Opens the URL, waits for the viewer and reports: the slider labels of the Shapes section, the names
# in each mesh's morphTargetDictionary, and the share of canvas pixels (by > 16/255 in a channel) that
# change when each morph slider is dragged to 1 (through the <input> element and its input event),
# that stay changed after it goes back to 0 (must be none), and what a clip still does with a shape on.
MORPH_CHECK = """
import { createRequire } from 'node:module';
const require = createRequire(process.env.FB_TOOLS + '/');
const { chromium } = require('playwright-core');
const FLAGS = ['--headless', '--no-sandbox', '--disable-gpu', '--enable-unsafe-swiftshader',
               '--use-angle=swiftshader', '--no-first-run', '--disable-background-networking'];
const browser = await chromium.launch({ executablePath: process.env.CHROMIUM, headless: true, args: FLAGS });
let out;
try {
  const page = await browser.newPage({ viewport: { width: 760, height: 480 }, deviceScaleFactor: 1 });
  const errors = [];
  page.on('console', (m) => { if (m.type() === 'error') errors.push(m.text()); });
  page.on('pageerror', (e) => errors.push(String(e)));
  await page.goto(process.argv[2], { waitUntil: 'load', timeout: 60000 });
  const done = () => { const v = window.facebonesViewer; return v && (v.ready || v.failed); };
  await page.waitForFunction(done, null, { timeout: 60000, polling: 100 });
  const res = await page.evaluate(() => {
    const v = window.facebonesViewer;
    const diff = (a, b) => {
      let n = 0;
      for (let i = 0; i < a.data.length; i += 4) {
        if (Math.max(Math.abs(a.data[i] - b.data[i]), Math.abs(a.data[i + 1] - b.data[i + 1]),
                     Math.abs(a.data[i + 2] - b.data[i + 2])) > 16) n++;
      }
      return n / (a.width * a.height);
    };
    const drag = (input, value) => { input.value = String(value); input.dispatchEvent(new Event('input')); };
    v.resetPose();
    const rest = v.capture();
    const section = document.getElementById('morphs-section');
    const rows = [...document.querySelectorAll('#morphs label')];
    const labels = rows.map((r) => r.querySelector('span').textContent);
    const moved = {}, back = {}, weights = {};
    for (const row of rows) {
      const name = row.querySelector('span').textContent;
      const input = row.querySelector('input[type=range]');
      drag(input, 1);
      weights[name] = v.morphWeights[name];
      moved[name] = diff(rest, v.capture());
      drag(input, 0);
      back[name] = diff(rest, v.capture());
    }
    v.setMorph('jawOpen', 1);
    const jaw = v.capture();
    v.setPose('happiness', 1);
    const both = v.capture();
    v.play('happiness', false);
    const playing = v.playing;
    v.stop();
    document.getElementById('reset').click();
    const reset = v.capture();
    return { ready: v.ready, errors: v.errors, clips: v.clips, sliders: v.sliders, morphs: v.morphs,
             dictionaries: v.morphDictionaries(), labels, sectionHidden: section.hidden, moved, back, weights,
             poseOnShape: diff(jaw, both), playing, afterReset: diff(rest, reset),
             weightsAfterReset: { ...v.morphWeights },
             status: document.getElementById('status').textContent };
  });
  out = { consoleErrors: errors, ...res };
} finally {
  await browser.close();
}
process.stdout.write(JSON.stringify(out) + '\\n');
"""

# Share of canvas pixels a synthetic shape at weight 1 must change (the jaw drop moves most of
# Suzanne's head by up to 8 % of her size; the brow and cheek shapes a fifth of it by up to 3-4 %).
# Measured: jawOpen 0.118, browInnerUp 0.011, cheekPuff 0.0088; the same pose rendered twice: 0.
MORPH_MIN = 0.002


@pytest.fixture(scope="module")
def morph_check(tmp_path_factory):
    """Suzanne rigged with clips and four synthetic ARKit-named morph targets on two primitives."""
    _require_browser()
    from test_morphs import morph_rig_glb

    tmp = tmp_path_factory.mktemp("viewer_morphs")
    glb, morphs = morph_rig_glb(tmp / "suz_morphs.glb")
    res = _run_page_script(tmp / "morph_check.mjs", MORPH_CHECK, [glb])
    return res, read_glb(glb.read_bytes()), morphs


def test_one_slider_per_morph_target(morph_check):
    res, g, morphs = morph_check
    names = [n for n, _ in morphs]
    assert res["ready"] and res["consoleErrors"] == [] and res["errors"] == [], res
    assert [n for n, _ in g["morphs"]] == names
    assert res["dictionaries"] == [names, names]  # three.js read targetNames on both primitives
    assert res["morphs"] == names and res["labels"] == names and res["sectionHidden"] is False
    assert "4 shapes" in res["status"]


def test_morph_sliders_change_the_pixels(morph_check):
    res, _, _ = morph_check
    for name in ("jawOpen", "browInnerUp", "cheekPuff"):  # dense and sparse accessors
        assert res["weights"][name] == 1, name
        assert res["moved"][name] > MORPH_MIN, (name, res["moved"])
    assert res["moved"]["jawOpen"] > res["moved"]["browInnerUp"]  # the big shape moves more
    assert res["moved"]["tongueOut"] == 0  # an empty target changes nothing
    assert all(v == 0 for v in res["back"].values()), res["back"]  # back to 0: exactly the rest pose


def test_clip_controls_still_work_with_morphs(morph_check):
    res, g, _ = morph_check
    assert res["clips"] == list(g["clips"]) and "happiness" in res["clips"]
    assert res["sliders"][:6] == ["happiness", "anger", "sadness", "fear", "disgust", "surprise"]
    assert res["poseOnShape"] > MORPH_MIN  # a pose still moves the face with a shape applied
    assert res["playing"] == "happiness"
    assert res["afterReset"] == 0 and set(res["weightsAfterReset"].values()) == {0}  # reset clears shapes too


# ----------------------------------------------------------------------------- controls and limits (issue 13)

# Opens the page, and reports: the limited bones, the sliders, pixel changes for a smile, a blink and
# both, and the bones' local states (boneStates) for mixes of sliders with the limits on and off.
LIMITS_CHECK = """
import { createRequire } from 'node:module';
const require = createRequire(process.env.FB_TOOLS + '/');
const { chromium } = require('playwright-core');
const FLAGS = ['--headless', '--no-sandbox', '--disable-gpu', '--enable-unsafe-swiftshader',
               '--use-angle=swiftshader', '--no-first-run', '--disable-background-networking'];
const browser = await chromium.launch({ executablePath: process.env.CHROMIUM, headless: true, args: FLAGS });
let out = {};
try {
  const page = await browser.newPage({ viewport: { width: 640, height: 640 }, deviceScaleFactor: 1 });
  const errors = [];
  page.on('console', (m) => { if (m.type() === 'error') errors.push(m.text()); });
  page.on('pageerror', (e) => errors.push(String(e)));
  await page.goto(process.argv[2], { waitUntil: 'load', timeout: 120000 });
  const done = () => { const v = window.facebonesViewer; return v && (v.ready || v.failed); };
  await page.waitForFunction(done, null, { timeout: 120000, polling: 100 });
  out = await page.evaluate(() => {
    const v = window.facebonesViewer;
    const diff = (a, b) => {
      let n = 0;
      for (let i = 0; i < a.data.length; i += 4) {
        const d = Math.max(Math.abs(a.data[i] - b.data[i]), Math.abs(a.data[i + 1] - b.data[i + 1]),
                           Math.abs(a.data[i + 2] - b.data[i + 2]));
        if (d > 16) n++;
      }
      return n / (a.width * a.height);
    };
    const set = (w) => {
      v.resetPose();
      for (const [k, x] of Object.entries(w)) v.setPose(k, x, false);
      v.renderNow();
    };
    v.resetPose();
    const rest = v.capture();
    set({ happiness: 1 });
    const smile = v.capture();
    set({ blink: 1 });
    const blink = v.capture();
    set({ happiness: 1, blink: 1 });
    const both = v.capture();
    const r = { ready: v.ready, errors: v.errors, limited: v.limited, sliders: v.sliders,
                poseSliders: v.poseSliders, status: document.getElementById('status').textContent,
                smileMoves: diff(rest, smile), blinkMoves: diff(rest, blink),
                bothVsSmile: diff(smile, both), bothVsBlink: diff(blink, both), states: {} };
    const all = Object.fromEntries(v.sliders.map((n) => [n, 1]));
    const lids = { blink: 1, AU07: 1, AU06: 1 };
    const rng = (() => { let s = 7; return () => (s = (s * 16807) % 2147483647) / 2147483647; })();
    const mixes = { all, lids, jaw: { jaw_open: 1 } };
    for (let k = 0; k < 3; k++) mixes[`random${k}`] = Object.fromEntries(v.sliders.map((n) => [n, rng()]));
    for (const on of [true, false]) {
      v.setLimits(on);
      for (const [name, w] of Object.entries(mixes)) {
        set(w);
        r.states[`${name}_${on ? 'on' : 'off'}`] = v.boneStates();
      }
    }
    v.setLimits(true);
    set(all);
    r.allMoves = diff(rest, v.capture());
    v.resetPose();
    r.afterReset = diff(rest, v.capture());
    return r;
  });
  out.consoleErrors = errors;
} finally {
  await browser.close();
}
process.stdout.write(JSON.stringify(out) + '\\n');
"""


@pytest.fixture(scope="module")
def limits_check(tmp_path_factory):
    _require_browser()
    tmp = tmp_path_factory.mktemp("viewer_limits")
    glb = tmp / "ict_arkit.glb"
    src = corpus_file("ict-facekit/generic_neutral_mesh.obj")
    res = subprocess.run(
        [sys.executable, "-m", "facebones.cli", "rig", str(src), "-o", str(glb), "--quiet", "--arkit"],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert res.returncode == 0, res.stderr
    res = _run_page_script(tmp / "limits_check.mjs", LIMITS_CHECK, [glb], timeout=900)
    return res, read_glb(glb.read_bytes())


def _outside(state, lim, tol_rad=1e-5, tol=1e-5):
    """How far a bone's local state lies outside its limits (0 inside)."""
    import numpy as np

    worst = 0.0
    if lim["rotation"]:
        e = np.asarray(state["euler"])
        lo, hi = np.asarray(lim["rotation"]["min"]), np.asarray(lim["rotation"]["max"])
        worst = max(worst, float(np.max(np.maximum(lo - e, e - hi))) - tol_rad)
        if lim["rotation"].get("cone") is not None:
            from scipy.spatial.transform import Rotation

            ang = np.linalg.norm(Rotation.from_euler("xyz", e).as_rotvec())
            worst = max(worst, ang - lim["rotation"]["cone"] - tol_rad)
    if lim["translation"]:
        p = np.asarray(state["position"])
        lo, hi = np.asarray(lim["translation"]["min"]), np.asarray(lim["translation"]["max"])
        worst = max(worst, float(np.max(np.maximum(lo - p, p - hi))) - tol)
    return max(worst, 0.0)


def test_viewer_sliders_move_the_mesh_and_the_limits_hold(limits_check):
    """The page reads every joint's extras.limits and clamps after each update: with every slider at 1
    (emotions, AUs, AU halves, ARKit bone poses) and random mixes no bone leaves its limits, while the
    same mixes without the clamp do; a smile plus a blink combine (the pair differs from each); the
    lids stop at the closed margin; jaw_open at 1 is the clip's apex; reset is the rest pose."""
    import numpy as np

    res, g = limits_check
    assert res["ready"] and res["errors"] == [] and res["consoleErrors"] == [], res.get("errors")
    limits = g["limits"]
    assert sorted(res["limited"]) == sorted(n for n, e in limits.items() if e["rotation"] or e["translation"])
    assert "limited bones" in res["status"]
    assert {"AU12_L", "AU12_R", "jawOpen", "eyeBlinkLeft"} <= set(res["poseSliders"])
    assert {"happiness", "blink", "jaw_open", "AU12", "AU12_L", "eyeBlinkLeft"} <= set(res["sliders"])
    assert res["smileMoves"] > 0.005 and res["blinkMoves"] > 0.0005
    assert res["bothVsSmile"] > 0.0005 and res["bothVsBlink"] > 0.005  # combined, not one or the other
    scale = float(np.linalg.norm(np.ptp(g["V"], 0)))
    outside_off = 0.0
    for key, states in res["states"].items():
        for name, st in states.items():
            out = _outside(st, limits[name], tol=1e-6 * scale)
            if key.endswith("_on"):
                assert out == 0, (key, name, st, limits[name])
            else:
                outside_off = max(outside_off, out)
    assert outside_off > 1e-3  # without the clamp the same sliders leave the limits
    lid = res["states"]["lids_on"]["lid_upper_L"]["euler"][0]
    assert lid == pytest.approx(limits["lid_upper_L"]["rotation"]["max"][0], abs=1e-5)
    assert res["states"]["lids_off"]["lid_upper_L"]["euler"][0] > lid + 1e-3  # blink + AU7 past the margin
    # jaw_open at 1 is the jaw_open clip's apex key
    jaw = g["joint_names"].index("jaw")
    clip = g["clips"]["jaw_open"]
    from scipy.spatial.transform import Rotation

    apex = Rotation.from_quat(clip["rotations"][1, list(clip["joints"]).index(jaw)]).as_euler("xyz")
    np.testing.assert_allclose(res["states"]["jaw_on"]["jaw"]["euler"], apex, atol=1e-5)
    assert res["allMoves"] > 0.01 and res["afterReset"] == 0


# ------------------------------------------------------------------ a character: body + face clips (issue 20)

# Opens the page of the rigged robot and reports: the clip groups and sections; then, with the body
# clip and the face clip started by their loop buttons and both put at time T (setTime), the local
# transforms of the body bone and of every node the face clip animates; the same with the face clip
# stopped, with the body clip alone and with the face clip alone; pixels at rest and with both.
CHAR_PLAY_CHECK = """
import { createRequire } from 'node:module';
const require = createRequire(process.env.FB_TOOLS + '/');
const { chromium } = require('playwright-core');
const FLAGS = ['--headless', '--no-sandbox', '--disable-gpu', '--enable-unsafe-swiftshader',
               '--use-angle=swiftshader', '--no-first-run', '--disable-background-networking'];
const P = __PARAMS__;
const browser = await chromium.launch({ executablePath: process.env.CHROMIUM, headless: true, args: FLAGS });
let out = {};
try {
  const page = await browser.newPage({ viewport: { width: 640, height: 640 }, deviceScaleFactor: 1 });
  const errors = [];
  page.on('console', (m) => { if (m.type() === 'error') errors.push(m.text()); });
  page.on('pageerror', (e) => errors.push(String(e)));
  await page.goto(process.argv[2], { waitUntil: 'load', timeout: 120000 });
  const done = () => { const v = window.facebonesViewer; return v && (v.ready || v.failed); };
  await page.waitForFunction(done, null, { timeout: 120000, polling: 100 });
  out = await page.evaluate((P) => {
    const v = window.facebonesViewer;
    const diff = (a, b) => {
      let n = 0;
      for (let i = 0; i < a.data.length; i += 4) {
        const d = Math.max(Math.abs(a.data[i] - b.data[i]), Math.abs(a.data[i + 1] - b.data[i + 1]),
                           Math.abs(a.data[i + 2] - b.data[i + 2]));
        if (d > 16) n++;
      }
      return n / (a.width * a.height);
    };
    const faceNodes = v.clipNodes(P.face);
    const states = () => Object.fromEntries([P.bodyBone, ...faceNodes].map((n) => [n, v.nodeState(n)]));
    const loopButton = (list, clip) =>
      [...document.querySelectorAll(`#${list} li`)].find((li) => li.dataset.clip === clip)
        .querySelectorAll('button')[1];
    v.resetPose();
    v.frameFace();
    const rest = v.capture();
    const r = { ready: v.ready, errors: v.errors, groups: v.groups, clips: v.clips, sliders: v.sliders,
                status: document.getElementById('status').textContent,
                bodyHidden: document.getElementById('body-section').hidden,
                bodyRows: [...document.querySelectorAll('#body-clips li')].map((li) => li.dataset.clip),
                faceRows: [...document.querySelectorAll('#clips li')].map((li) => li.dataset.clip),
                rest: Object.fromEntries([P.bodyBone, ...faceNodes].map((n) => [n, v.restState(n)])) };
    loopButton('body-clips', P.body).click();
    loopButton('clips', P.face).click();
    r.playingGroups = { ...v.playingGroups };
    v.setTime(P.time);
    r.times = { body: v.playTime(P.body), face: v.playTime(P.face) };
    r.both = states();
    r.bothPixels = diff(rest, v.capture());
    v.stop('face');
    v.setTime(P.time);
    r.faceStopped = states();
    r.playingAfterFaceStop = { ...v.playingGroups };
    v.resetPose();
    v.play(P.body, true);
    v.setTime(P.time);
    r.bodyOnly = states();
    v.resetPose();
    v.play(P.face, true);
    v.setTime(P.time);
    r.faceOnly = states();
    v.resetPose();
    r.afterReset = diff(rest, v.capture());
    return r;
  }, P);
  out.consoleErrors = errors;
} finally {
  await browser.close();
}
process.stdout.write(JSON.stringify(out) + '\\n');
"""

# Local transforms read from the page match the GLB's own interpolation to this (float32 keys and
# three.js's slerp vs ours); a bone "moved" when it is turned more than MOVED_RAD from rest or
# shifted more than MOVED_SHARE of its rest offset; "at rest" within REST_TOL.
PAGE_TOL = 1e-4
MOVED_RAD = 0.02
REST_TOL = 1e-6


@pytest.fixture(scope="module")
def char_play(tmp_path_factory):
    """The corpus robot rigged by facebones.rig, its page driven with Dance and surprise together."""
    _require_browser()
    import test_char_play_support as cp

    tmp = tmp_path_factory.mktemp("viewer_character")
    glb = cp.rig_robot(tmp)
    doc, binary = cp.read_glb(glb)
    t, face_bone = cp.together_time(doc, binary)
    params = {"body": cp.BODY_CLIP, "face": cp.FACE_CLIP, "bodyBone": cp.BODY_BONE, "time": t}
    source = CHAR_PLAY_CHECK.replace("__PARAMS__", json.dumps(params))
    res = _run_page_script(tmp / "char_play.mjs", source, [glb], timeout=900)
    return res, doc, binary, t, face_bone


def _turn(state, rest) -> float:
    import test_char_play_support as cp

    return cp.rotation_angle(state["quaternion"], rest["quaternion"])


def _shift(state, rest) -> float:
    import numpy as np

    return float(np.linalg.norm(np.subtract(state["position"], rest["position"])))


def test_character_clips_fall_in_body_and_face_groups(char_play):
    """The robot's own 14 animations are the body group, facebones' clips the face group, each listed
    in its own section; no body clip gets a pose slider."""
    import test_char_play_support as cp

    res, doc, _, _, _ = char_play
    assert res["ready"] and res["errors"] == [] and res["consoleErrors"] == [], res.get("errors")
    source_doc, _ = cp.read_glb(corpus_file(cp.ROBOT))
    body = [a["name"] for a in source_doc["animations"]]
    face = [a["name"] for a in doc["animations"] if a["name"] not in body]
    assert len(body) == 14 and {"Dance", "Walking", "Idle"} <= set(body)
    assert {"happiness", "surprise", "blink", "jaw_open", "showcase", "AU01"} <= set(face)
    assert res["groups"] == {"body": body, "face": face}
    assert res["clips"] == body + face
    assert res["bodyHidden"] is False and res["bodyRows"] == body and res["faceRows"] == face
    assert "surprise" in res["sliders"]
    assert not set(res["sliders"]) & set(body)  # body clips are played, not posed
    assert "14 body" in res["status"]


def test_body_clip_and_face_clip_play_together(char_play):
    """Dance and surprise started by their buttons both play; at one time T the arm is where Dance
    puts it and the face bones where surprise puts them (both far from rest), read from the page
    and compared with the GLB's own keys. Stopping the face clip, or playing Dance alone, leaves every
    face node at rest; surprise alone leaves the arm at rest."""
    import numpy as np
    import test_char_play_support as cp

    res, doc, binary, t, face_bone = char_play
    assert res["playingGroups"] == {"body": cp.BODY_CLIP, "face": cp.FACE_CLIP}
    assert res["times"]["body"] == pytest.approx(t, abs=1e-6)
    assert res["times"]["face"] == pytest.approx(t, abs=1e-6)
    rest = res["rest"]
    for name, r in rest.items():  # the page's rest pose is the file's
        want = cp.rest(doc, name)
        assert cp.rotation_angle(r["quaternion"], want["rotation"]) < REST_TOL, name
        np.testing.assert_allclose(r["position"], want["translation"], atol=REST_TOL, err_msg=name)

    def as_clip_says(states, clip, name):
        q = cp.sample(doc, binary, clip, name, "rotation", t)
        p = cp.sample(doc, binary, clip, name, "translation", t)
        if q is not None:
            assert cp.rotation_angle(states[name]["quaternion"], q) < PAGE_TOL, (clip, name)
        if p is not None:
            np.testing.assert_allclose(states[name]["position"], p, atol=PAGE_TOL, err_msg=f"{clip} {name}")

    both = res["both"]
    body, face = cp.BODY_BONE, face_bone
    assert _turn(both[body], rest[body]) > MOVED_RAD  # Dance moves the arm ...
    assert _turn(both[face], rest[face]) > MOVED_RAD  # ... and surprise the brow, at the same time
    as_clip_says(both, cp.BODY_CLIP, body)
    for name in both:
        if name != body:
            as_clip_says(both, cp.FACE_CLIP, name)
    assert res["bothPixels"] > 0.001  # the page shows it
    # face clip stopped: the arm still dances, the face is at rest
    assert res["playingAfterFaceStop"] == {"body": cp.BODY_CLIP, "face": None}
    as_clip_says(res["faceStopped"], cp.BODY_CLIP, body)
    for key in ("faceStopped", "bodyOnly"):
        states = res[key]
        assert _turn(states[body], rest[body]) > MOVED_RAD, key
        for name in states:
            if name != body:
                assert _turn(states[name], rest[name]) < REST_TOL, (key, name)
                assert _shift(states[name], rest[name]) < REST_TOL, (key, name)
    # surprise alone: the face moves as before, the arm stays at rest
    only = res["faceOnly"]
    assert _turn(only[body], rest[body]) < REST_TOL and _shift(only[body], rest[body]) < REST_TOL
    for name in only:
        if name != body:
            as_clip_says(only, cp.FACE_CLIP, name)
    assert res["afterReset"] == 0


# ------------------------------------------------------------------ audio: the clip follows the recording

SPEECH_AUDIO = REPO / "tests" / "data" / "speech" / "goforward.wav"
SPEECH_TEXT = "go forward ten meters"
#: Audio times the page is sought to (paused), inside the recording (2.79 s) and its speech.
SEEK_TIMES = (0.45, 1.2, 0.8)
#: Chromium plays media without a user gesture only with this flag (the tests have no gesture).
AUTOPLAY_FLAG = "--autoplay-policy=no-user-gesture-required"


@pytest.fixture(scope="module")
def speech_glb(tmp_path_factory):
    """The MediaPipe canonical mask rigged with visemes, lip-synced to goforward.wav (clip ``speech``)."""
    import facebones

    d = tmp_path_factory.mktemp("view_audio")
    src = corpus_file("mediapipe-canonical/canonical_face_model.obj")
    rig = facebones.rig(src, visemes=True, clips=False)
    path = rig.save(d / "rig.glb")
    facebones.speak(path, SPEECH_AUDIO, SPEECH_TEXT, out=path)
    return Path(path)


@pytest.fixture()
def served_audio(speech_glb):
    server, url = view.serve(speech_glb, open_browser=False, audio=SPEECH_AUDIO)
    yield url
    server.shutdown()
    server.server_close()


def test_audio_is_served_read_only_at_its_path(served_audio, served):
    """The recording at /audio (whole, and one byte range as 206 for seeking), the page's settings at
    /view.json; its own name, other paths under it and other methods are refused; a viewer without
    --audio has no /audio."""
    wav = SPEECH_AUDIO.read_bytes()
    status, ctype, body = _get(served_audio + "audio")
    assert (status, ctype, body) == (200, "audio/wav", wav)
    req = urllib.request.Request(served_audio + "audio", headers={"Range": "bytes=100-199"})
    with urllib.request.urlopen(req, timeout=30) as r:
        assert r.status == 206 and r.headers["Content-Range"] == f"bytes 100-199/{len(wav)}"
        assert r.read() == wav[100:200]
    req = urllib.request.Request(served_audio + "audio", headers={"Range": f"bytes={len(wav)}-"})
    with pytest.raises(urllib.error.HTTPError) as e:
        urllib.request.urlopen(req, timeout=30)
    assert e.value.code == 416
    status, ctype, body = _get(served_audio + "view.json")
    assert status == 200 and json.loads(body) == {"audio": "/audio", "clip": "speech"}
    for path in ("goforward.wav", "audio/x", "audio.wav", "tests/data/speech/goforward.wav"):
        assert _get(served_audio + path)[0] == 404, path
    port = int(served_audio.rsplit(":", 1)[1].strip("/"))
    assert _status(_raw(port, f"PUT /audio HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\n\r\n".encode())) == 405
    assert _status(_get_with_host(port, "evil.example")) == 403
    assert _get(served + "audio")[0] == 404
    assert json.loads(_get(served + "view.json")[2]) == {"audio": None, "clip": None}


def test_bad_audio_is_one_error_line_exit_2(speech_glb, tmp_path):
    cases = [
        (["--audio", str(tmp_path / "missing.wav")], "missing.wav: no such file"),
        (["--audio", str(speech_glb)], "not a recording the browser plays"),
        (["--clip", "speech"], "--clip names the clip the recording drives"),
    ]
    for extra, message in cases:
        res = subprocess.run(
            [sys.executable, "-m", "facebones.cli", "view", str(speech_glb), "--no-open", *extra],
            capture_output=True,
            text=True,
            timeout=120,
        )
        assert res.returncode == 2, (extra, res.stdout, res.stderr)
        assert res.stderr.count("\n") == 1 and res.stderr.startswith("facebones: error:"), res.stderr
        assert message in res.stderr and not res.stdout


# Opens the page of a lip-synced rig served with --audio and reports: the audio element; for each
# seek time (audio paused) the audio's time, the clip's action time and the clip's nodes after two
# animation frames; the same while the audio plays (read in one frame) and after pausing it; and the
# nodes of the clip played and put at each time by setTime (the mixer's own pose at that time).
AUDIO_CHECK = """
import { createRequire } from 'node:module';
const require = createRequire(process.env.FB_TOOLS + '/');
const { chromium } = require('playwright-core');
const FLAGS = ['--headless', '--no-sandbox', '--disable-gpu', '--enable-unsafe-swiftshader',
               '--use-angle=swiftshader', '--no-first-run', '--disable-background-networking',
               '__AUTOPLAY__'];
const P = __PARAMS__;
const browser = await chromium.launch({ executablePath: process.env.CHROMIUM, headless: true, args: FLAGS });
let out = {};
try {
  const page = await browser.newPage({ viewport: { width: 480, height: 480 }, deviceScaleFactor: 1 });
  const errors = [];
  page.on('console', (m) => { if (m.type() === 'error') errors.push(m.text()); });
  page.on('pageerror', (e) => errors.push(String(e)));
  await page.goto(process.argv[2], { waitUntil: 'load', timeout: 120000 });
  const done = () => { const v = window.facebonesViewer; return v && (v.ready || v.failed); };
  await page.waitForFunction(done, null, { timeout: 120000, polling: 100 });
  const meta = () => document.getElementById('audio').readyState >= 1;
  await page.waitForFunction(meta, null, { timeout: 60000, polling: 100 });
  out = await page.evaluate(async (P) => {
    const v = window.facebonesViewer;
    const a = document.getElementById('audio');
    const frames = (n) => new Promise((res) => {
      const step = (k) => (k ? requestAnimationFrame(() => step(k - 1)) : res());
      step(n);
    });
    const nodes = v.clipNodes(P.clip);
    const states = () => Object.fromEntries(nodes.map((n) => [n, v.nodeState(n)]));
    const r = { ready: v.ready, errors: v.errors, audio: v.audio && { src: v.audio.src, clip: v.audio.clip,
                following: v.audio.following }, element: a.tagName, controls: a.controls,
                sectionHidden: document.getElementById('audio-section').hidden, duration: a.duration,
                seeks: [], setTime: [] };
    const before = v.playTime(P.clip);
    r.startTime = before;
    for (const t of P.times) {
      a.currentTime = t;
      await frames(2);
      r.seeks.push({ t, audio: a.currentTime, action: v.playTime(P.clip), paused: a.paused,
                     states: states() });
    }
    // playing: the clip's time read in one animation frame with the audio's
    let played = null;
    try {
      await a.play();
      await new Promise((res) => setTimeout(res, 700));
      played = await new Promise((res) => requestAnimationFrame(() => requestAnimationFrame(() =>
        res({ audio: a.currentTime, action: v.playTime(P.clip), paused: a.paused }))));
      a.pause();
      await frames(2);
      played.afterPause = { audio: a.currentTime, action: v.playTime(P.clip) };
    } catch (err) {
      played = { error: String(err) };
    }
    r.played = played;
    r.followingBeforeStop = v.audio.following;
    for (const t of P.times) {
      v.play(P.clip, false);
      v.setTime(t);
      r.setTime.push({ t, states: states() });
    }
    r.followingAfterPlay = v.audio.following;
    a.currentTime = 0.3;
    await frames(2);
    r.reengaged = { following: v.audio.following, action: v.playTime(P.clip), audio: a.currentTime };
    return r;
  }, P);
  out.consoleErrors = errors;
} finally {
  await browser.close();
}
process.stdout.write(JSON.stringify(out) + '\\n');
"""


@pytest.fixture(scope="module")
def audio_check(tmp_path_factory, speech_glb):
    _require_browser()
    tmp = tmp_path_factory.mktemp("viewer_audio")
    params = {"clip": "speech", "times": list(SEEK_TIMES)}
    source = AUDIO_CHECK.replace("__PARAMS__", json.dumps(params)).replace("__AUTOPLAY__", AUTOPLAY_FLAG)
    return _run_page_script(tmp / "audio.mjs", source, [speech_glb], timeout=600, audio=SPEECH_AUDIO)


def test_page_shows_the_audio_and_the_clip_follows_seeks(audio_check, speech_glb):
    """The page has an <audio controls> element for /audio driving ``speech``; each time the paused
    audio is sought to t, the clip's action time is t two frames later, and the clip's bones are where
    the mixer puts them with the clip played at t (setTime)."""
    import numpy as np

    res = audio_check
    assert res["ready"] and res["errors"] == [] and res["consoleErrors"] == [], res
    assert res["element"] == "AUDIO" and res["controls"] is True and res["sectionHidden"] is False
    assert res["audio"] == {"src": "/audio", "clip": "speech", "following": True}
    import soundfile as sf

    assert res["duration"] == pytest.approx(sf.info(str(SPEECH_AUDIO)).duration, abs=1e-3)
    assert res["startTime"] == 0
    moved = 0
    for seek, ref in zip(res["seeks"], res["setTime"], strict=True):
        assert seek["paused"] is True
        assert seek["audio"] == pytest.approx(seek["t"], abs=1e-6)
        assert seek["action"] == pytest.approx(seek["audio"], abs=1e-9), seek
        for name, st in seek["states"].items():
            np.testing.assert_allclose(st["quaternion"], ref["states"][name]["quaternion"], atol=PAGE_TOL)
            np.testing.assert_allclose(st["position"], ref["states"][name]["position"], atol=PAGE_TOL)
        first = res["seeks"][0]["states"]
        moved += any(
            not np.allclose(st["quaternion"], first[n]["quaternion"], atol=1e-4)
            for n, st in seek["states"].items()
        )
    assert moved >= 1  # the seeks land on different mouth poses: the nodes follow, not only the time


def test_the_clip_follows_the_playing_audio(audio_check):
    """Playing (autoplay allowed by the flag): the audio advances and the clip's time read in the same
    frame is within one clip frame of it; paused, the clip holds the audio's time exactly. Playing
    another clip releases it; a seek takes it back."""
    from facebones.constants import DEFAULT_SPEECH_FPS

    res = audio_check
    played = res["played"]
    assert "error" not in played, played
    assert played["paused"] is False and played["audio"] > max(SEEK_TIMES)  # it played on from the last seek
    assert abs(played["action"] - played["audio"]) <= 1.0 / DEFAULT_SPEECH_FPS, played
    assert played["afterPause"]["action"] == pytest.approx(played["afterPause"]["audio"], abs=1e-9)
    assert res["followingBeforeStop"] is True and res["followingAfterPlay"] is False
    assert res["reengaged"]["following"] is True
    assert res["reengaged"]["action"] == pytest.approx(0.3, abs=1e-6)


# Opens a page served with --audio and a --clip the rig lacks: the errors, the audio element's state.
AUDIO_NO_CLIP_CHECK = """
import { createRequire } from 'node:module';
const require = createRequire(process.env.FB_TOOLS + '/');
const { chromium } = require('playwright-core');
const FLAGS = ['--headless', '--no-sandbox', '--disable-gpu', '--enable-unsafe-swiftshader',
               '--use-angle=swiftshader', '--no-first-run', '--disable-background-networking'];
const browser = await chromium.launch({ executablePath: process.env.CHROMIUM, headless: true, args: FLAGS });
let out = {};
try {
  const page = await browser.newPage({ viewport: { width: 320, height: 320 }, deviceScaleFactor: 1 });
  await page.goto(process.argv[2], { waitUntil: 'load', timeout: 120000 });
  const done = () => { const v = window.facebonesViewer; return v && (v.ready || v.failed); };
  await page.waitForFunction(done, null, { timeout: 120000, polling: 100 });
  out = await page.evaluate(() => {
    const v = window.facebonesViewer;
    return { ready: v.ready, errors: v.errors, following: v.audio.following, playing: v.playing,
             sectionHidden: document.getElementById('audio-section').hidden,
             hint: document.getElementById('audio-hint').textContent };
  });
} finally {
  await browser.close();
}
process.stdout.write(JSON.stringify(out) + '\\n');
"""


def test_a_clip_the_rig_lacks_is_reported_in_the_page(tmp_path, speech_glb):
    """``--clip`` names the clip the audio drives; one the rig lacks is an error line in the page (the
    audio still plays, nothing follows it)."""
    _require_browser()
    res = _run_page_script(
        tmp_path / "no_clip.mjs", AUDIO_NO_CLIP_CHECK, [speech_glb], audio=SPEECH_AUDIO, clip="sing"
    )
    assert res["ready"] and res["following"] is False and res["playing"] is None
    assert res["sectionHidden"] is False and res["hint"] == "no clip sing"
    assert res["errors"] == [
        'the rig has no clip named "sing" for the audio to drive; give --clip NAME (clips: speech)'
    ]
