#!/usr/bin/env node
// Headless check of the facebones viewer (facebones view / facebones.view.serve).
//
//   node tools/viewer_check.mjs URL [--out DIR] [--clip happiness] [--timeout 60000]
//
// Opens URL in Debian's Chromium (/usr/bin/chromium, or $CHROMIUM) through playwright-core,
// waits for window.facebonesViewer.ready, records console errors, page errors and failed
// requests, lists the clips, captures the rest pose, poses CLIP at its apex (setPose(CLIP, 1)),
// captures again, also plays CLIP once, and prints one JSON object on stdout:
//   {clips, consoleErrors, diffMouth, diffTop, diffNoise, diffLowerThird, regions, screenshots, ...}
// diff* = share of the pixels of a region whose largest channel difference exceeds 16/255:
//   mouth: the viewer's projected lower-face region (rest positions of the jaw's child bones
//          plus a margin; the lower-centre third of the canvas when the rig has no jaw children);
//   top: the upper-centre third of the canvas; lowerThird: the lower-centre third;
//   noise: two rest captures compared over the whole canvas (should be 0);
//   playing: mouth region while CLIP plays (play(CLIP) once, captured past 0.2 s of clip time).
// Exit status 0 when the page became ready, 1 otherwise (the JSON is printed either way).
import { createRequire } from 'node:module';
import { mkdirSync } from 'node:fs';
import { join, dirname, resolve } from 'node:path';
import { fileURLToPath } from 'node:url';
import { tmpdir } from 'node:os';

const require = createRequire(import.meta.url);
const here = dirname(fileURLToPath(import.meta.url));
const { chromium } = require(join(here, 'node_modules', 'playwright-core'));

function parseArgs(argv) {
  const o = { url: null, out: null, clip: 'happiness', timeout: 60000, width: 640, height: 640 };
  for (let i = 0; i < argv.length; i++) {
    const a = argv[i];
    if (a === '--out') o.out = argv[++i];
    else if (a === '--clip') o.clip = argv[++i];
    else if (a === '--timeout') o.timeout = Number(argv[++i]);
    else if (a === '--size') [o.width, o.height] = argv[++i].split('x').map(Number);
    else if (!o.url) o.url = a;
    else throw new Error(`unexpected argument ${a}`);
  }
  if (!o.url) throw new Error('usage: node tools/viewer_check.mjs URL [--out DIR] [--clip NAME]');
  o.out = resolve(o.out || join(tmpdir(), `facebones-viewer-${process.pid}`));
  return o;
}

const FLAGS = [
  '--headless',
  '--no-sandbox',
  '--disable-gpu',
  '--disable-quic',
  '--no-first-run',
  '--disable-background-networking',
  '--disable-component-update',
  '--disable-sync',
  '--enable-unsafe-swiftshader',
  '--use-angle=swiftshader',
];

// Runs in the page: compare two captures stored on window.__fbCaptures over a rectangle.
function diffInPage([a, b, rect, threshold]) {
  const A = window.__fbCaptures[a];
  const B = window.__fbCaptures[b];
  if (A.width !== B.width || A.height !== B.height) throw new Error('captures differ in size');
  const r = rect || { x: 0, y: 0, w: A.width, h: A.height };
  let changed = 0;
  let sum = 0;
  let n = 0;
  for (let y = r.y; y < r.y + r.h; y++) {
    for (let x = r.x; x < r.x + r.w; x++) {
      const i = (y * A.width + x) * 4;
      let m = 0;
      for (let c = 0; c < 3; c++) {
        const d = Math.abs(A.data[i + c] - B.data[i + c]);
        sum += d;
        if (d > m) m = d;
      }
      if (m > threshold) changed++;
      n++;
    }
  }
  return { changed: n ? changed / n : 0, meanAbs: n ? sum / (3 * n) : 0, pixels: n };
}

const result = {
  url: null,
  ready: false,
  clips: [],
  sliders: [],
  consoleErrors: [],
  consoleWarnings: [],
  pageErrors: [],
  viewerErrors: [],
  diffMouth: null,
  diffTop: null,
  diffNoise: null,
  diffLowerThird: null,
  regions: null,
  screenshots: [],
  timings_s: {},
};

async function main() {
  const opt = parseArgs(process.argv.slice(2));
  mkdirSync(opt.out, { recursive: true });
  const t0 = Date.now();
  result.url = opt.url;
  const browser = await chromium.launch({
    executablePath: process.env.CHROMIUM || '/usr/bin/chromium',
    headless: true,
    args: FLAGS,
  });
  try {
    const page = await browser.newPage({ viewport: { width: opt.width + 280, height: opt.height }, deviceScaleFactor: 1 });
    page.on('console', (msg) => {
      if (msg.type() === 'error') result.consoleErrors.push(msg.text());
      else if (msg.type() === 'warning') result.consoleWarnings.push(msg.text());
    });
    page.on('pageerror', (err) => result.pageErrors.push(String(err && err.message ? err.message : err)));
    page.on('requestfailed', (req) => {
      const why = req.failure()?.errorText || '';
      // net::ERR_ABORTED is the browser cancelling a request itself (seen once for a duplicate
      // /rig.glb fetch while the rig loaded fine); kept apart so real failures still count
      if (why.includes('ERR_ABORTED')) (result.abortedRequests = result.abortedRequests || []).push(req.url());
      else result.consoleErrors.push(`request failed: ${req.url()} ${why}`);
    });
    page.on('response', (res) => {
      if (res.status() >= 400) result.consoleErrors.push(`HTTP ${res.status()} ${res.url()}`);
    });
    await page.goto(opt.url, { waitUntil: 'load', timeout: opt.timeout });
    // Ready (or failed) — or a script error before the viewer set itself up (fail fast).
    await Promise.race([
      page.waitForFunction(
        () => window.facebonesViewer && (window.facebonesViewer.ready || window.facebonesViewer.failed),
        null,
        { timeout: opt.timeout, polling: 100 },
      ),
      new Promise((res, rej) => {
        const check = setInterval(async () => {
          if (!result.pageErrors.length) return;
          clearInterval(check);
          const has = await page.evaluate(() => !!window.facebonesViewer).catch(() => false);
          if (!has) rej(new Error(`page script failed: ${result.pageErrors[0]}`));
        }, 200);
        check.unref();
      }),
    ]);
    result.timings_s.ready = (Date.now() - t0) / 1000;
    const state = await page.evaluate(() => {
      const v = window.facebonesViewer;
      return { ready: v.ready, clips: v.clips, sliders: v.sliders, apex: v.apex, errors: v.errors };
    });
    Object.assign(result, { ready: state.ready, clips: state.clips, sliders: state.sliders, apex: state.apex });
    result.viewerErrors = state.errors;
    if (!state.ready) return result;

    const canvas = page.locator('#stage canvas');
    let tMark = Date.now();
    const mark = (name) => {
      const now = Date.now();
      result.timings_s[name] = (now - tMark) / 1000;
      tMark = now;
    };
    const shot = async (name) => {
      const p = join(opt.out, name);
      await canvas.screenshot({ path: p });
      result.screenshots.push(p);
      mark(`screenshot ${name}`);
    };
    const capture = (name) =>
      page.evaluate((n) => {
        window.__fbCaptures = window.__fbCaptures || {};
        window.__fbCaptures[n] = window.facebonesViewer.capture();
        return [window.__fbCaptures[n].width, window.__fbCaptures[n].height];
      }, name);

    await page.evaluate(() => window.facebonesViewer.resetPose());
    await capture('rest');
    mark('capture rest');
    await capture('rest2');
    mark('capture rest2');
    await shot('rest.png');
    result.regions = await page.evaluate(() => window.facebonesViewer.regions());
    const hasClip = state.clips.includes(opt.clip);
    result.posedClip = hasClip ? opt.clip : null;
    if (hasClip) {
      await page.evaluate((c) => window.facebonesViewer.setPose(c, 1), opt.clip);
      mark('setPose');
      await capture('apex');
      mark('capture apex');
      await shot(`${opt.clip}_apex.png`);
      const pagePng = join(opt.out, 'page.png'); // the whole page: canvas and panel
      await page.screenshot({ path: pagePng });
      result.screenshots.push(pagePng);
      mark('screenshot page.png');
      const R = result.regions;
      const th = 16;
      const d = async (rect) => page.evaluate(diffInPage, ['rest', 'apex', rect, th]);
      const mouth = await d(R.mouth);
      const top = await d(R.top);
      const lower = await d({ x: R.top.x, y: Math.round((2 * R.height) / 3), w: R.top.w, h: R.height - Math.round((2 * R.height) / 3) });
      const whole = await d(null);
      const noise = await page.evaluate(diffInPage, ['rest', 'rest2', null, th]);
      mark('diffs');
      result.diffMouth = mouth.changed;
      result.diffTop = top.changed;
      result.diffLowerThird = lower.changed;
      result.diffWhole = whole.changed;
      result.diffNoise = noise.changed;
      result.diffDetails = { threshold: th, mouth, top, lowerThird: lower, whole, noise };
      // Playing the clip once: the pose leaves rest while it runs, then returns.
      await page.evaluate((c) => {
        window.facebonesViewer.resetPose();
        window.facebonesViewer.play(c, false);
      }, opt.clip);
      result.playing = await page.evaluate(() => window.facebonesViewer.playing);
      await page.waitForFunction(() => window.facebonesViewer.playTime() > 0.2, null, { timeout: opt.timeout });
      result.playTime = await page.evaluate(() => window.facebonesViewer.playTime());
      await capture('playing');
      result.diffPlaying = (await page.evaluate(diffInPage, ['rest', 'playing', R.mouth, th])).changed;
      await page.evaluate(() => window.facebonesViewer.resetPose());
      await capture('after');
      mark('play + reset');
      result.diffAfterReset = (await page.evaluate(diffInPage, ['rest', 'after', null, th])).changed;
      await page.evaluate(() => window.facebonesViewer.showBones(true));
      await shot('bones.png');
      await page.evaluate(() => window.facebonesViewer.showBones(false));
    }
    result.viewerErrors = await page.evaluate(() => window.facebonesViewer.errors);
    return result;
  } finally {
    await browser.close();
    result.timings_s.total = (Date.now() - t0) / 1000;
  }
}

main().then(
  (result) => {
    process.stdout.write(JSON.stringify(result, null, 2) + '\n');
    process.exit(result.ready ? 0 : 1);
  },
  (err) => {
    result.ready = false;
    result.fatal = String(err && err.stack ? err.stack : err);
    process.stdout.write(JSON.stringify(result, null, 2) + '\n');
    process.exit(1);
  },
);
