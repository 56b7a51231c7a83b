// The liquid surface (web/js/surface.js) in a real headless Chromium against the real server
// binary (harness.mjs; the tests fail, never skip, without them): on a settled block of honey,
// no holes, honey's colour and a smooth surface, measured from the surface's own buffers read
// back in the page; every draw mode in turn; and what it costs to draw against the spheres, on
// the 32,000-particle dam break. Screenshots of each mode go to target/browser/.
//
// The figures are printed (console.log) so that the test run shows them.
import { after, before, test } from 'node:test';
import assert from 'node:assert/strict';
import { mkdirSync, mkdtempSync, rmSync } from 'node:fs';
import { tmpdir } from 'node:os';
import { join } from 'node:path';

import { afterTwoFrames, launchBrowser, openViewer, screenshotDir, startServer, stopServer, waitInPage } from './harness.mjs';

/**
 * The settled block: honey at 20 °C at 2.5 mm spacing (the scale at which the viewer colours
 * honey as it is, surface.js OPTICAL_SPACING), a 6 x 1.5 x 6 cm slab (24 x 6 x 24 = 3,456
 * particles) on the floor of a 10 cm box, stepped 60 steps (1 s) from rest. The parameters are
 * honey_pour's scaled to 2.5 mm (relaxation and s_corr k scale with the spacing squared).
 */
const SPACING = 0.0025;
const SETTLED_BLOCK = {
  scene: {
    name: 'settled_block',
    container: { min: [0, 0, 0], max: [0.1, 0.05, 0.1], open_top: true, friction: 0.2 },
    blocks: [{ min: [0.02, 0, 0.02], max: [0.08, 0.015, 0.08] }],
  },
  params: {
    material: 'honey_20c',
    particle_spacing: SPACING,
    smoothing_radius: 2 * SPACING,
    time_step: 1 / 60,
    substeps: 4,
    iterations: 4,
    relaxation: 10 * (0.05 / SPACING) ** 2,
    s_corr_k: 1e-5 * (SPACING / 0.05) ** 2,
    vorticity: 0,
    xsph: 0.01,
  },
  pace: 'max',
};
const SETTLE_STEPS = 60;

/**
 * Honey's hues, HSV degrees: from 15 (the red-orange of honey several centimetres thick, where
 * Beer-Lambert absorption has taken nearly all the green) to 45 (amber, #FFBF00, and the gold
 * of a thin film). The median must be amber proper, 20 to 40, and at least 75 % of the fluid's
 * pixels within the range: the rest are the silhouette's rim, which fades into the grey floor,
 * white highlights and the softbox reflections, which have little or no hue.
 */
const HONEY_HUES = [15, 45];
const HONEY_MEDIAN = [20, 40];
const HONEY_SHARE = 0.75;

/**
 * The mean angle between neighbouring pixels' normals, degrees, inside the fluid away from its
 * silhouette (EDGE_MARGIN pixels): the smoothed surface must stay under SMOOTH_BOUND and under
 * a quarter of what the same normals measure on the unsmoothed depth (the sphere impostors).
 * Measured: 2.8 smoothed against 15.7 raw (the figures are printed).
 */
const SMOOTH_BOUND = 4;
const SMOOTHING_GAIN = 4;
const EDGE_MARGIN = 3;

/** Background pixels inside the fluid's filled silhouette, at most (a fraction). */
const HOLES_BOUND = 0.01;

/** Draws per mode for the cost comparison, and the largest ratio of the medians allowed. */
const TIMED_DRAWS = 7;
const COST_RATIO_BOUND = 3;

let server;
let base;
let browser;
const dataDir = mkdtempSync(join(tmpdir(), 'pbf-surface-test-'));

before(async () => {
  browser = await launchBrowser();
  // No demo sessions: nothing else steps while a test measures.
  const started = await startServer(['--bind', '127.0.0.1:0', '--no-demo', '--data-dir', dataDir]);
  server = started.child;
  base = started.url;
  mkdirSync(screenshotDir, { recursive: true });
});

after(async () => {
  await browser?.close();
  await stopServer(server);
  rmSync(dataDir, { recursive: true, force: true });
});

async function post(path, body = {}) {
  const response = await fetch(`${base}${path}`, {
    method: 'POST',
    headers: { 'Content-Type': 'application/json' },
    body: JSON.stringify(body),
  });
  const text = await response.text();
  assert.ok(response.ok, `POST ${path}: ${response.status} ${text}`);
  return JSON.parse(text);
}

async function deleteSession(id) {
  const response = await fetch(`${base}/api/v1/sessions/${id}`, { method: 'DELETE' });
  assert.equal(response.status, 204, `DELETE ${id}`);
}

/**
 * Runs in the page: the surface's figures from the buffers of the last draw
 * (Renderer.surfaceBuffers). The fluid is where the smoothed depth is set; the filled
 * silhouette is every pixel not reachable from the image's border through non-fluid pixels;
 * holes are filled pixels that are not fluid. Hues are of the composited canvas over the
 * fluid. Normals are recomputed here from each depth buffer (view-space positions through the
 * projection, the smaller-difference neighbour on each axis), and the angle is measured between
 * each pixel and its right and upper neighbours where all of them are at least `edgeMargin`
 * pixels inside the fluid.
 */
function measureSurface({ hueRange, edgeMargin }) {
  const b = window.pbfViewer.surfaceBuffers();
  if (!b) return null;
  const { width: w, height: h, smoothDepth, rawDepth, colour, projection } = b;
  const n = w * h;
  const fluid = new Uint8Array(n);
  let fluidPixels = 0;
  for (let i = 0; i < n; i += 1) {
    if (smoothDepth[i] > 0) {
      fluid[i] = 1;
      fluidPixels += 1;
    }
  }

  const outside = new Uint8Array(n);
  const stack = [];
  const reach = (x, y) => {
    const i = y * w + x;
    if (!fluid[i] && !outside[i]) {
      outside[i] = 1;
      stack.push(i);
    }
  };
  for (let x = 0; x < w; x += 1) { reach(x, 0); reach(x, h - 1); }
  for (let y = 0; y < h; y += 1) { reach(0, y); reach(w - 1, y); }
  while (stack.length) {
    const i = stack.pop();
    const x = i % w;
    const y = (i - x) / w;
    if (x > 0) reach(x - 1, y);
    if (x < w - 1) reach(x + 1, y);
    if (y > 0) reach(x, y - 1);
    if (y < h - 1) reach(x, y + 1);
  }
  let filled = 0;
  let holes = 0;
  for (let i = 0; i < n; i += 1) {
    if (outside[i]) continue;
    filled += 1;
    if (!fluid[i]) holes += 1;
  }

  const hues = [];
  let inRange = 0;
  for (let i = 0; i < n; i += 1) {
    if (!fluid[i]) continue;
    const [r, g, bl] = [colour[4 * i] / 255, colour[4 * i + 1] / 255, colour[4 * i + 2] / 255];
    const max = Math.max(r, g, bl);
    const chroma = max - Math.min(r, g, bl);
    let hue = NaN;
    if (chroma > 0) {
      if (max === r) hue = 60 * (((g - bl) / chroma + 6) % 6);
      else if (max === g) hue = 60 * ((bl - r) / chroma + 2);
      else hue = 60 * ((r - g) / chroma + 4);
      hues.push(hue);
    }
    if (hue >= hueRange[0] && hue <= hueRange[1]) inRange += 1;
  }
  hues.sort((a, c) => a - c);
  const quantile = (q) => hues[Math.min(hues.length - 1, Math.floor(hues.length * q))];

  const normalsOf = (depth) => {
    const normals = new Float32Array(3 * n);
    const position = (x, y) => {
      const d = depth[y * w + x];
      return [(((x + 0.5) / w) * 2 - 1) / projection[0] * d, (((y + 0.5) / h) * 2 - 1) / projection[1] * d, -d];
    };
    const smaller = (x, y, p, ax, ay) => {
      const forward = position(x + ax, y + ay).map((v, k) => v - p[k]);
      const backward = position(x - ax, y - ay).map((v, k) => p[k] - v);
      return Math.abs(forward[2]) < Math.abs(backward[2]) ? forward : backward;
    };
    for (let y = 1; y < h - 1; y += 1) {
      for (let x = 1; x < w - 1; x += 1) {
        const i = y * w + x;
        if (!fluid[i] || !fluid[i - 1] || !fluid[i + 1] || !fluid[i - w] || !fluid[i + w]) continue;
        const p = position(x, y);
        const dx = smaller(x, y, p, 1, 0);
        const dy = smaller(x, y, p, 0, 1);
        const normal = [dx[1] * dy[2] - dx[2] * dy[1], dx[2] * dy[0] - dx[0] * dy[2], dx[0] * dy[1] - dx[1] * dy[0]];
        const length = Math.hypot(...normal) || 1;
        normals.set(normal.map((v) => v / length), 3 * i);
      }
    }
    return normals;
  };
  // Inside the fluid by edgeMargin pixels: a running count of fluid pixels over the square.
  const inside = new Uint8Array(n);
  for (let y = edgeMargin; y < h - edgeMargin; y += 1) {
    for (let x = edgeMargin; x < w - edgeMargin; x += 1) {
      let all = true;
      for (let dy = -edgeMargin; dy <= edgeMargin && all; dy += 1) {
        for (let dx = -edgeMargin; dx <= edgeMargin; dx += 1) {
          if (!fluid[(y + dy) * w + x + dx]) { all = false; break; }
        }
      }
      inside[y * w + x] = all ? 1 : 0;
    }
  }
  const meanAngle = (normals) => {
    const angle = (i, j) => Math.acos(Math.min(1, normals[3 * i] * normals[3 * j]
      + normals[3 * i + 1] * normals[3 * j + 1] + normals[3 * i + 2] * normals[3 * j + 2]));
    let sum = 0;
    let pairs = 0;
    for (let i = 0; i < n - w - 1; i += 1) {
      if (!inside[i] || !inside[i + 1] || !inside[i + w]) continue;
      sum += angle(i, i + 1) + angle(i, i + w);
      pairs += 2;
    }
    return { degrees: pairs ? (sum / pairs) * (180 / Math.PI) : NaN, pairs };
  };
  const smoothed = meanAngle(normalsOf(smoothDepth));
  const raw = meanAngle(normalsOf(rawDepth));
  return {
    width: w,
    height: h,
    fluidPixels,
    filled,
    holes,
    holeFraction: holes / Math.max(filled, 1),
    hue: { median: quantile(0.5), p10: quantile(0.1), p90: quantile(0.9), shareInRange: inRange / Math.max(fluidPixels, 1) },
    normalAngle: { smoothed: smoothed.degrees, raw: raw.degrees, pairs: smoothed.pairs },
  };
}

const round = (x, digits = 2) => Number(x.toFixed(digits));

test('a settled honey block as a liquid surface: no holes, amber, smooth; every draw mode', { timeout: 180000 }, async () => {
  const session = await post('/api/v1/sessions', SETTLED_BLOCK);
  await post(`/api/v1/sessions/${session.id}/pause`);
  const { page, problems } = await openViewer(browser, base, `/#${session.id}`);
  try {
    // A paused session sends no frame until it steps: step it once the stream is open.
    await waitInPage(page, (id) => window.pbfViewer.sessionId === id && window.pbfViewer.connection === 'open', session.id);
    const stepped = await post(`/api/v1/sessions/${session.id}/step`, { count: SETTLE_STEPS });
    // A batch longer than the server waits for answers 202 with its progress and goes on.
    const lastStep = stepped.step + (stepped.batch?.steps_left ?? 0);
    await waitInPage(page, (step) => window.pbfViewer.lastFrameStep === step, lastStep, 90000);
    // Honey, and no mode chosen by hand: the surface.
    assert.equal(await page.evaluate(() => window.pbfViewer.drawMode), 'surface');
    await afterTwoFrames(page);

    const figures = await page.evaluate(measureSurface, { hueRange: HONEY_HUES, edgeMargin: EDGE_MARGIN });
    assert.ok(figures, 'the surface buffers could not be read back');
    console.log(`settled block (${session.particles} particles, ${figures.width}x${figures.height} px): `
      + `fluid ${figures.fluidPixels} px, holes ${figures.holes} of ${figures.filled} filled (${round(100 * figures.holeFraction, 3)} %); `
      + `hue median ${round(figures.hue.median, 1)}°, 10-90 % ${round(figures.hue.p10, 1)}°-${round(figures.hue.p90, 1)}°, `
      + `${round(100 * figures.hue.shareInRange, 1)} % in [${HONEY_HUES}]°; `
      + `normal angle to neighbours ${round(figures.normalAngle.smoothed)}° smoothed, ${round(figures.normalAngle.raw)}° raw `
      + `(${figures.normalAngle.pairs} pairs)`);
    // Not vacuous: the block covers a good part of the view, and the interior has pixels.
    assert.ok(figures.fluidPixels > figures.width * figures.height * 0.03, `fluid pixels ${figures.fluidPixels}`);
    assert.ok(figures.normalAngle.pairs > figures.fluidPixels / 2, `interior pairs ${figures.normalAngle.pairs}`);
    assert.ok(figures.holeFraction < HOLES_BOUND, `holes: ${figures.holes} of ${figures.filled}`);
    assert.ok(figures.hue.median >= HONEY_MEDIAN[0] && figures.hue.median <= HONEY_MEDIAN[1], `median hue ${figures.hue.median}`);
    assert.ok(figures.hue.shareInRange >= HONEY_SHARE, `hue share in range ${figures.hue.shareInRange}`);
    assert.ok(figures.normalAngle.smoothed < SMOOTH_BOUND, `smoothed normal angle ${figures.normalAngle.smoothed}°`);
    assert.ok(figures.normalAngle.smoothed * SMOOTHING_GAIN < figures.normalAngle.raw,
      `smoothing: ${figures.normalAngle.smoothed}° against ${figures.normalAngle.raw}° raw`);
    await page.screenshot({ path: join(screenshotDir, 'surface.png') });

    // Every mode in turn, and back. Speed needs the stream's speed channel: the viewer
    // reconnects for it, and a paused session sends its next frame when it steps.
    let step = lastStep;
    for (const mode of ['spheres', 'speed', 'surface']) {
      await page.selectOption('#draw-mode', mode);
      await waitInPage(page, (m) => window.pbfViewer.drawMode === m && window.pbfViewer.connection === 'open', mode);
      step = (await post(`/api/v1/sessions/${session.id}/step`, { count: 1 })).step;
      await waitInPage(page, (s) => window.pbfViewer.lastFrameStep === s, step, 30000);
      await afterTwoFrames(page);
      const census = await page.evaluate(() => window.pbfViewer.census());
      const pixels = census.width * census.height;
      assert.ok(census.drawn > pixels * 0.03, `${mode}: drawn pixels ${census.drawn}`);
      if (mode === 'speed') {
        // Violet to yellow, not amber: the block is at rest, so nearly all of it is violet.
        assert.ok(census.honey < census.drawn * 0.05, `speed: ${census.honey} amber pixels of ${census.drawn} drawn`);
      } else {
        assert.ok(census.honey > pixels * 0.03, `${mode}: honey pixels ${census.honey}`);
      }
      const buffers = await page.evaluate(() => window.pbfViewer.surfaceBuffers() !== null);
      assert.equal(buffers, mode === 'surface', `${mode}: surface buffers`);
      if (mode !== 'surface') await page.screenshot({ path: join(screenshotDir, `${mode}.png`) });
    }
    const again = await page.evaluate(measureSurface, { hueRange: HONEY_HUES, edgeMargin: EDGE_MARGIN });
    assert.ok(again.holeFraction < HOLES_BOUND, `after switching back, holes: ${again.holes} of ${again.filled}`);
    assert.ok(again.normalAngle.smoothed < SMOOTH_BOUND, `after switching back, normal angle ${again.normalAngle.smoothed}°`);
    assert.deepEqual(problems, []);
  } finally {
    await page.close();
    await deleteSession(session.id);
  }
});

test('the liquid surface costs at most 3 times the spheres to draw (32,000-particle dam break)', { timeout: 180000 }, async () => {
  const session = await post('/api/v1/sessions', { scene: 'dam_break', particles: 32000, pace: 'max' });
  const { page, problems } = await openViewer(browser, base, `/#${session.id}`);
  try {
    await waitInPage(page, (id) => window.pbfViewer.sessionId === id && window.pbfViewer.framesReceived > 0, session.id, 60000);
    await post(`/api/v1/sessions/${session.id}/pause`);
    // Water: the dam break opens as spheres; each mode is timed by hand below.
    assert.equal(await page.evaluate(() => window.pbfViewer.drawMode), 'spheres');
    const timing = await page.evaluate((draws) => {
      // A fixed canvas, 1280 x 800 pixels at a device pixel ratio of 1.
      const canvas = document.querySelector('#view');
      Object.assign(canvas.style, { position: 'fixed', left: '0', top: '0', width: '1280px', height: '800px' });
      const median = (values) => [...values].sort((a, b) => a - b)[Math.floor(values.length / 2)];
      const times = window.pbfViewer.timeDraws(['spheres', 'surface'], draws);
      return { size: [canvas.width, canvas.height], spheres: median(times.spheres), surface: median(times.surface), particles: window.pbfViewer.particles };
    }, TIMED_DRAWS);
    const ratio = timing.surface / timing.spheres;
    console.log(`dam break, ${timing.particles} particles, ${timing.size.join('x')} px, median of ${TIMED_DRAWS} draws each, `
      + `interleaved, each followed by a 1-pixel read: spheres ${round(timing.spheres, 1)} ms, surface ${round(timing.surface, 1)} ms, `
      + `ratio ${round(ratio)} (SwiftShader)`);
    assert.equal(timing.particles, 32000);
    assert.deepEqual(timing.size, [1280, 800]);
    assert.ok(ratio <= COST_RATIO_BOUND, `surface ${timing.surface} ms against spheres ${timing.spheres} ms: ratio ${ratio}`);
    await page.selectOption('#draw-mode', 'surface');
    await afterTwoFrames(page);
    await page.screenshot({ path: join(screenshotDir, 'dam_break_surface.png') });
    assert.deepEqual(problems, []);
  } finally {
    await page.close();
    await deleteSession(session.id);
  }
});

test('without float render targets the viewer draws spheres and says why', { timeout: 120000 }, async () => {
  const session = await post('/api/v1/sessions', SETTLED_BLOCK);
  await post(`/api/v1/sessions/${session.id}/pause`);
  // A browser without EXT_color_buffer_float (SwiftShader has it, some mobile GPUs do not).
  const withoutFloatTargets = () => {
    const original = WebGL2RenderingContext.prototype.getExtension;
    WebGL2RenderingContext.prototype.getExtension = function getExtension(name) {
      return name === 'EXT_color_buffer_float' ? null : original.call(this, name);
    };
  };
  const { page, problems } = await openViewer(browser, base, `/#${session.id}`, { init: withoutFloatTargets });
  try {
    await waitInPage(page, (id) => window.pbfViewer.sessionId === id && window.pbfViewer.connection === 'open', session.id);
    const stepped = await post(`/api/v1/sessions/${session.id}/step`, { count: 1 });
    await waitInPage(page, (step) => window.pbfViewer.lastFrameStep === step, stepped.step, 30000);
    await afterTwoFrames(page);
    const viewer = await page.evaluate(() => ({ available: window.pbfViewer.surfaceAvailable, mode: window.pbfViewer.drawMode }));
    assert.deepEqual(viewer, { available: false, mode: 'spheres' });
    assert.equal(await page.locator('#draw-mode option[value=surface]').isDisabled(), true);
    const notice = page.locator('#draw-mode-notice');
    assert.ok(await notice.isVisible(), 'the fallback is not said');
    assert.match(await notice.innerText(), /EXT_color_buffer_float/);
    const census = await page.evaluate(() => window.pbfViewer.census());
    assert.ok(census.honey > census.width * census.height * 0.03, `honey pixels ${census.honey}`);
    assert.deepEqual(problems, []);
  } finally {
    await page.close();
    await deleteSession(session.id);
  }
});
