"""``facebones view``: the local server (always) and the three.js page in headless Chromium.

The browser tests rig the ICT-FaceKit head through the CLI (with two extra clips named like
action units, ``AU12`` and ``AU26``), serve it with :func:`facebones.view.serve`, and run
``tools/viewer_check.mjs`` (playwright-core driving Debian's Chromium with SwiftShader WebGL).
Without Chromium they skip locally and fail under ``CI=true`` (``scripts/setup_browser.sh`` installs it).
"""

import json
import os
import re
import shutil
import subprocess
import sys
import threading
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


# ----------------------------------------------------------------------------- browser
def _require_browser() -> None:
    """Chromium, node and playwright-core, or stop the test (``require``)."""
    require(Path(CHROMIUM).exists(), f"{CHROMIUM} missing: run scripts/setup_browser.sh (as root)")
    require(
        shutil.which("node") is not None and (REPO / "tools" / "node_modules" / "playwright-core").is_dir(),
        "node or tools/node_modules/playwright-core missing: run scripts/setup.sh",
    )


def _run_page_script(script: Path, source: str, glbs: list, timeout: int = 600):
    """Write the page script ``source`` to ``script``, serve each GLB on loopback, run the script
    under node with their URLs, and return its last line of output as JSON."""
    script.write_text(source)
    servers = [view.serve(p, open_browser=False) for p in glbs]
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
