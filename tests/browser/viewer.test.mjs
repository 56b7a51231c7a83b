// The viewer in a real headless Chromium against the real server binary on 127.0.0.1 port 0
// (harness.mjs: what is needed and where it comes from; the tests fail, never skip, without
// it). A screenshot of the demo is saved under target/browser/demo.png for a person to look
// at. The liquid surface's own figures are surface.test.mjs.
import { after, before, test } from 'node:test';
import assert from 'node:assert/strict';
import { mkdirSync, mkdtempSync, rmSync } from 'node:fs';
import { tmpdir } from 'node:os';
import { join } from 'node:path';

import {
  afterTwoFrames, launchBrowser, openViewer as openViewerIn, screenshotDir, startServer as startServerWith,
  stopServer, waitInPage,
} from './harness.mjs';

const screenshotPath = join(screenshotDir, 'demo.png');

let server;
let base;
let browser;
/** Recordings go to a fresh directory, never to ./recordings. */
const dataDir = mkdtempSync(join(tmpdir(), 'pbf-viewer-test-'));

/** Starts the server on `bind` and resolves to the URL it prints. */
function startServer(bind = '127.0.0.1:0') {
  return startServerWith(['--bind', bind, '--max-sessions', '4', '--data-dir', dataDir]);
}

async function getJson(path, origin = base) {
  const response = await fetch(`${origin}${path}`);
  assert.equal(response.status, 200, `GET ${path}`);
  return response.json();
}

/** A fresh page on the viewer (harness.mjs) at `origin + path`. */
function openViewer(path = '/', origin = base) {
  return openViewerIn(browser, origin, path);
}

async function framesAfter(page, count) {
  await waitInPage(page, (n) => window.pbfViewer.framesReceived >= n, count);
}

before(async () => {
  browser = await launchBrowser();
  const started = await startServer();
  server = started.child;
  base = started.url;
});

after(async () => {
  await browser?.close();
  await stopServer(server);
  rmSync(dataDir, { recursive: true, force: true });
});

test('the demo loads without errors, streams and draws honey where the camera looks', { timeout: 90000 }, async () => {
  const { page, problems } = await openViewer();
  await framesAfter(page, 10);
  const viewer = await page.evaluate(() => ({
    session: window.pbfViewer.sessionId,
    connection: window.pbfViewer.connection,
    particles: window.pbfViewer.particles,
    drawMode: window.pbfViewer.drawMode,
    surfaceAvailable: window.pbfViewer.surfaceAvailable,
  }));
  const [demo] = await getJson('/api/v1/sessions');
  assert.equal(viewer.session, demo.id);
  assert.equal(viewer.connection, 'open');
  assert.equal(viewer.particles, demo.particles);
  // The demo is honey: it opens as a liquid surface (SwiftShader has float render targets).
  assert.equal(viewer.surfaceAvailable, true);
  assert.equal(viewer.drawMode, 'surface');
  assert.equal(await page.inputValue('#draw-mode'), 'surface');
  // Two animation frames after a stream frame, the canvas holds it. The census counts amber
  // pixels (red over green over blue), which the surface's honey is as the spheres were.
  await afterTwoFrames(page);
  const census = await page.evaluate(() => window.pbfViewer.census());
  const pixels = census.width * census.height;
  assert.ok(census.honey > pixels * 0.01, `honey pixels ${census.honey} of ${pixels}`);
  assert.ok(census.honeyInMiddle > 0, `no honey in the middle third: ${JSON.stringify(census)}`);
  // The overlay shows the stream's figures.
  await page.waitForFunction(() => document.querySelector('[data-stat=steps]')?.textContent.length > 0, null, { timeout: 10000 });
  const overlay = await page.locator('#stats').innerText();
  for (const label of ['steps/s', 'ms/step', 'density error', 'particles', 'viewers', 'frames', 'stream']) {
    assert.ok(overlay.includes(label), `overlay lacks ${label}: ${overlay}`);
  }
  mkdirSync(screenshotDir, { recursive: true });
  await page.screenshot({ path: screenshotPath });
  assert.deepEqual(problems, []);
  await page.close();
});

test('q16 streams and draws in every draw mode', { timeout: 90000 }, async () => {
  const { page, problems } = await openViewer();
  await framesAfter(page, 3);
  await page.selectOption('#encoding', 'q16');
  await page.waitForFunction(() => window.pbfViewer.encoding === 'q16' && window.pbfViewer.connection === 'open', null, { timeout: 10000 });
  let received = await page.evaluate(() => window.pbfViewer.framesReceived);
  await framesAfter(page, received + 5);
  for (const mode of ['surface', 'speed', 'stretch', 'spheres']) {
    await page.selectOption('#draw-mode', mode);
    await page.waitForFunction((m) => window.pbfViewer.drawMode === m && window.pbfViewer.connection === 'open', mode, { timeout: 10000 });
    received = await page.evaluate(() => window.pbfViewer.framesReceived);
    await framesAfter(page, received + 3);
    await afterTwoFrames(page);
    const census = await page.evaluate(() => window.pbfViewer.census());
    assert.ok(census.drawn > census.width * census.height * 0.01, `${mode}: drawn pixels ${census.drawn}`);
    // The channel asked for arrives; the demo's honey is Newtonian, so unstretched.
    const channel = await page.evaluate(() => [window.pbfViewer.lastFrameChannel, window.pbfViewer.lastFrameChannelScale]);
    assert.deepEqual(channel, mode === 'speed' || mode === 'stretch' ? [mode, channel[1]] : [null, 0]);
    if (mode === 'stretch') assert.equal(channel[1], 0);
    if (mode !== 'speed' && mode !== 'stretch') assert.ok(census.honey > census.width * census.height * 0.01, `${mode}: honey pixels ${census.honey}`);
  }
  assert.deepEqual(problems, []);
  await page.close();
});

test('a slider PATCHes the session and a refused value shows the server message', { timeout: 150000 }, async () => {
  const { page, problems } = await openViewer();
  await framesAfter(page, 2);
  const id = await page.evaluate(() => window.pbfViewer.sessionId);
  const start = (await getJson(`/api/v1/sessions/${id}`)).params.xsph;
  const slider = page.locator('#tuning [data-field=xsph] input[type=range]');
  const patched = page.waitForResponse((r) => r.url().endsWith(`/sessions/${id}/params`) && r.request().method() === 'PATCH');
  await slider.focus();
  for (let i = 0; i < 5; i += 1) await page.keyboard.press('ArrowRight');
  const response = await patched;
  assert.equal(response.status(), 200);
  // Under load the presses may come further apart than the debounce: then more than one PATCH
  // goes out, and the last one carries the final value.
  const expected = Number((start + 0.005).toFixed(3));
  let after;
  for (let tries = 0; tries < 50; tries += 1) {
    after = (await getJson(`/api/v1/sessions/${id}`)).params.xsph;
    if (Math.abs(after - expected) < 1e-6) break;
    await new Promise((r) => setTimeout(r, 100));
  }
  assert.ok(Math.abs(after - expected) < 1e-6, `xsph ${after}, expected ${expected}`);

  const number = page.locator('#tuning [data-field=xsph] input[type=number]');
  const refused = page.waitForResponse((r) => r.url().endsWith(`/sessions/${id}/params`) && r.status() === 422, { timeout: 60000 });
  await number.fill('5');
  // Another client changes a parameter while the value is typed: its `params` message must
  // not replace the typed text (it did, and the change then committed the value in force: a
  // 200 instead of the 422, in a CI run under load).
  const vorticity = (await getJson(`/api/v1/sessions/${id}`)).params.vorticity;
  const setVorticity = async (value) => {
    const answer = await fetch(`${base}/api/v1/sessions/${id}/params`, {
      method: 'PATCH',
      headers: { 'content-type': 'application/json' },
      body: JSON.stringify({ vorticity: value }),
    });
    assert.equal(answer.status, 200);
    await page.waitForFunction((v) => window.pbfViewer.tuningParams?.vorticity === v, value);
  };
  await setVorticity(vorticity / 2);
  assert.equal(await number.inputValue(), '5');
  // What Enter or leaving the field does: commit the typed value (a `change` event). Sent
  // directly, so a busy page cannot lose the key press.
  await number.dispatchEvent('change');
  const body = await (await refused).json();
  assert.equal(body.error.field, 'xsph');
  const message = page.locator('#tuning [data-field=xsph] .message');
  await message.waitFor({ state: 'visible' });
  assert.equal(await message.innerText(), body.error.message);
  assert.match(body.error.message, /\[0, 1\]/);
  // The control goes back to the value in force, which did not change.
  await page.waitForFunction((v) => Number(document.querySelector('#tuning [data-field=xsph] input[type=number]').value) === v, expected);
  assert.ok(Math.abs((await getJson(`/api/v1/sessions/${id}`)).params.xsph - expected) < 1e-6);
  // The browser logs a failed fetch as a console error; that one is expected.
  assert.deepEqual(problems.filter((p) => !p.includes('422')), []);
  await setVorticity(vorticity);
  await page.close();
});

test('the create form refuses a bad value at its field and creates a session', { timeout: 60000 }, async () => {
  const { page, problems } = await openViewer();
  await framesAfter(page, 1);
  const before = await getJson('/api/v1/sessions');
  await page.click('#new-session');
  await page.selectOption('#create-scene', 'report2018');
  assert.equal(await page.inputValue('#create-particles'), '512');
  assert.equal(Number(await page.inputValue('#create-iterations')), 10);

  await page.fill('#create-xsph', '5');
  await page.click('#create [type=submit]');
  const message = page.locator('#create [data-field=xsph] .message');
  await message.waitFor({ state: 'visible' });
  assert.match(await message.innerText(), /xsph/);
  assert.equal((await getJson('/api/v1/sessions')).length, before.length);

  // This server was started without --gpu: the GPU backend is refused at its own field.
  await page.fill('#create-xsph', '0.001');
  await page.selectOption('#create-backend', 'gpu');
  await page.click('#create [type=submit]');
  const backend = page.locator('#create [data-field=backend] .message');
  await backend.waitFor({ state: 'visible' });
  assert.match(await backend.innerText(), /--gpu/);
  assert.equal((await getJson('/api/v1/sessions')).length, before.length);

  await page.selectOption('#create-backend', 'cpu');
  await page.click('#create [type=submit]');
  await page.waitForFunction((n) => document.querySelectorAll('#sessions li').length === n, before.length + 1, { timeout: 10000 });
  const sessions = await getJson('/api/v1/sessions');
  assert.equal(sessions.length, before.length + 1);
  const created = sessions.find((s) => !before.some((b) => b.id === s.id));
  assert.equal(created.scene, 'report2018');
  assert.equal(created.particles, 512);
  assert.equal(created.backend, 'cpu');
  assert.ok(Math.abs(created.params.xsph - 0.001) < 1e-9);
  // The viewer switches to it and streams its 512 particles.
  await page.waitForFunction((id) => window.pbfViewer.sessionId === id && window.pbfViewer.particles === 512, created.id, { timeout: 15000 });
  assert.ok(await page.locator(`#sessions li[data-session="${created.id}"]`).isVisible());
  assert.deepEqual(problems.filter((p) => !p.includes('422')), []);
  await page.close();
});

/** Polls `GET /api/v1/sessions/{id}` until `predicate(params)` holds; the last params. */
async function paramsUntil(id, predicate, tries = 50) {
  let params;
  for (let i = 0; i < tries; i += 1) {
    params = (await getJson(`/api/v1/sessions/${id}`)).params;
    if (predicate(params)) break;
    await new Promise((r) => setTimeout(r, 100));
  }
  return params;
}

async function deleteSession(id) {
  const response = await fetch(`${base}/api/v1/sessions/${id}`, { method: 'DELETE' });
  assert.equal(response.status, 204, `DELETE ${id}`);
}

test('the tuning material dropdown and the viscosity control PATCH the session', { timeout: 150000 }, async () => {
  // A session of its own, so the demo keeps its parameters for the other tests.
  const created = await fetch(`${base}/api/v1/sessions`, {
    method: 'POST',
    headers: { 'Content-Type': 'application/json' },
    body: JSON.stringify({ scene: 'report2018' }),
  });
  assert.equal(created.status, 201);
  const { id } = await created.json();
  const { page, problems } = await openViewer(`/#${id}`);
  try {
    await waitInPage(page, (wanted) => window.pbfViewer.sessionId === wanted && window.pbfViewer.framesReceived > 0, id);
    const material = page.locator('#tune-material');
    const viscosity = page.locator('#tuning [data-field=viscosity] input[type=number]');
    const viscositySlider = page.locator('#tuning [data-field=viscosity] input[type=range]');
    const unit = page.locator('#tuning [data-field=viscosity] .unit');
    assert.equal(await material.inputValue(), '', 'report2018 is no named material');
    assert.match(await unit.innerText(), /Pa·s/);

    const patched = page.waitForResponse((r) => r.url().endsWith(`/sessions/${id}/params`) && r.request().method() === 'PATCH', { timeout: 60000 });
    await material.selectOption('honey_30c');
    const answer = await patched;
    assert.equal(answer.status(), 200);
    assert.deepEqual(answer.request().postDataJSON(), { material: 'honey_30c' });
    const honey = await paramsUntil(id, (p) => p.viscosity === 6.5);
    assert.equal(honey.viscosity, 6.5);
    assert.equal(honey.rest_density, 1415);
    // The control shows what the server answered.
    await page.waitForFunction(() => document.querySelector('#tuning [data-field=viscosity] input[type=number]').value === '6.5', null, { timeout: 20000 });
    assert.equal(await material.inputValue(), 'honey_30c');

    // A typed viscosity goes out as a PATCH of that field; the material shows custom.
    await viscosity.fill('40');
    await viscosity.dispatchEvent('change');
    const forty = await paramsUntil(id, (p) => p.viscosity === 40, 150);
    assert.equal(forty.viscosity, 40);
    assert.equal(forty.rest_density, 1415);
    await page.waitForFunction(() => document.querySelector('#tune-material').value === '', null, { timeout: 20000 });

    // 0 switches it off: accepted by the number field, leftmost on the slider.
    await viscosity.fill('0');
    await viscosity.dispatchEvent('change');
    assert.equal((await paramsUntil(id, (p) => p.viscosity === 0, 150)).viscosity, 0);
    await page.waitForFunction(() => document.querySelector('#tuning [data-field=viscosity] .unit').textContent.includes('off'), null, { timeout: 20000 });
    assert.equal(await viscositySlider.inputValue(), '0');
    // One step right of off is the log scale's bottom, 0.001 Pa·s.
    await viscositySlider.focus();
    await page.keyboard.press('ArrowRight');
    assert.equal((await paramsUntil(id, (p) => p.viscosity > 0, 150)).viscosity, 0.001);
    assert.deepEqual(problems, []);
  } finally {
    await page.close();
    await deleteSession(id);
  }
});

test('the create form fills density and viscosity from a material and sends it by name', { timeout: 90000 }, async () => {
  const { page, problems } = await openViewer();
  await framesAfter(page, 1);
  await page.click('#new-session');
  await page.selectOption('#create-scene', 'report2018');
  assert.equal(await page.inputValue('#create-material'), '');
  assert.equal(Number(await page.inputValue('#create-rest_density')), 1000);
  assert.equal(Number(await page.inputValue('#create-viscosity')), 0);
  await page.selectOption('#create-material', 'honey_20c');
  assert.equal(Number(await page.inputValue('#create-rest_density')), 1420);
  assert.equal(Number(await page.inputValue('#create-viscosity')), 19);
  // Back to the preset's own, then honey again: the fields follow.
  await page.selectOption('#create-material', '');
  assert.equal(Number(await page.inputValue('#create-viscosity')), 0);
  await page.selectOption('#create-material', 'honey_20c');
  await page.fill('#create-iterations', '4');
  const posted = page.waitForRequest((r) => r.url().endsWith('/api/v1/sessions') && r.method() === 'POST');
  await page.click('#create [type=submit]');
  const body = (await posted).postDataJSON();
  // The material by name and only what the user changed.
  assert.deepEqual(body.params, { material: 'honey_20c', iterations: 4 });
  await page.waitForFunction(() => !document.querySelector('#create').open, null, { timeout: 15000 });
  const id = await page.evaluate(() => window.pbfViewer.sessionId);
  const session = await getJson(`/api/v1/sessions/${id}`);
  assert.equal(session.scene, 'report2018');
  assert.equal(session.params.rest_density, 1420);
  assert.equal(session.params.viscosity, 19);
  assert.equal(session.params.iterations, 4);
  assert.deepEqual(problems, []);
  await page.close();
  await deleteSession(id);
});

test('the create form and the tuning panel offer and PATCH the viscoelastic rheology', { timeout: 150000 }, async () => {
  const { page, problems } = await openViewer();
  let id = null;
  try {
    await framesAfter(page, 1);
    // (a) rheology is a string enum in the schema: a dropdown of its two options, not a number
    // field, showing report2018's newtonian.
    await page.click('#new-session');
    await page.selectOption('#create-scene', 'report2018');
    const rheology = page.locator('#create-rheology');
    assert.equal(await rheology.evaluate((element) => element.tagName), 'SELECT');
    assert.deepEqual(await rheology.locator('option').evaluateAll((options) => options.map((o) => o.value)), ['newtonian', 'conformation']);
    assert.equal(await rheology.inputValue(), 'newtonian');

    // (b) viscoelastic_drop's own params are the bouncy gel's: the form shows conformation and
    // its three values; the session starts with them.
    await page.selectOption('#create-scene', 'viscoelastic_drop');
    assert.equal(await rheology.inputValue(), 'conformation');
    assert.equal(Number(await page.inputValue('#create-elastic_modulus')), 4000);
    assert.equal(Number(await page.inputValue('#create-relaxation_time')), 20);
    // Few particles: the test is about parameters, not the drop.
    await page.fill('#create-particles', '375');
    const posted = page.waitForRequest((r) => r.url().endsWith('/api/v1/sessions') && r.method() === 'POST');
    await page.click('#create [type=submit]');
    const body = (await posted).postDataJSON();
    assert.equal(body.scene, 'viscoelastic_drop');
    // Nothing changed from the preset's own: the server resolves it all.
    assert.deepEqual(body.params, {});
    await page.waitForFunction(() => !document.querySelector('#create').open, null, { timeout: 15000 });
    id = await page.evaluate(() => window.pbfViewer.sessionId);
    const session = await getJson(`/api/v1/sessions/${id}`);
    assert.equal(session.scene, 'viscoelastic_drop');
    assert.equal(session.params.rheology, 'conformation');
    assert.equal(session.params.elastic_modulus, 4000);
    await waitInPage(page, (wanted) => window.pbfViewer.sessionId === wanted && window.pbfViewer.framesReceived > 0, id);

    // Drawn by stretch: the stream's stretch channel arrives, and the drop's impact strains
    // the materials (a stretch above 0 somewhere), which the legend names.
    await page.selectOption('#draw-mode', 'stretch');
    await waitInPage(page, () => window.pbfViewer.lastFrameChannel === 'stretch' && window.pbfViewer.lastFrameChannelScale > 0.01);
    assert.match(await page.locator('#colour-legend').innerText(), /stretch/);
    await afterTwoFrames(page);
    const census = await page.evaluate(() => window.pbfViewer.census());
    assert.ok(census.drawn > census.width * census.height * 0.005, `stretch: drawn pixels ${census.drawn}`);
    mkdirSync(screenshotDir, { recursive: true });
    await page.screenshot({ path: join(screenshotDir, 'viscoelastic_stretch.png') });

    // (c) The tuning panel: conformation in force, the viscoelastic controls enabled, the
    // material recognised as the bouncy gel (its rheology and three values match).
    const tuneRheology = page.locator('#tune-rheology');
    const modulus = page.locator('#tuning [data-field=elastic_modulus] input[type=range]');
    const modulusNumber = page.locator('#tuning [data-field=elastic_modulus] input[type=number]');
    await page.waitForFunction(() => document.querySelector('#tuning [data-field=elastic_modulus] input[type=number]').value === '4000', null, { timeout: 20000 });
    assert.equal(await tuneRheology.inputValue(), 'conformation');
    assert.ok(await modulus.isEnabled());
    assert.equal(await page.inputValue('#tune-material'), 'bouncy_gel');
    assert.match(await page.locator('#tune-material option[value=bouncy_gel]').innerText(), /viscoelastic/);

    // One step right on the log slider: the number field shows the value it stands for and a
    // PATCH of that one field carries it to the server.
    const patched = page.waitForResponse((r) => r.url().endsWith(`/sessions/${id}/params`) && r.request().method() === 'PATCH', { timeout: 60000 });
    await modulus.focus();
    await page.keyboard.press('ArrowRight');
    const moved = Number(await modulusNumber.inputValue());
    assert.ok(moved > 4000 && moved < 4200, `one step right of 4000 Pa is ${moved}`);
    const answer = await patched;
    assert.equal(answer.status(), 200);
    assert.deepEqual(answer.request().postDataJSON(), { elastic_modulus: moved });
    const tuned = await paramsUntil(id, (p) => p.elastic_modulus === moved, 150);
    assert.equal(tuned.elastic_modulus, moved);
    assert.equal(tuned.rheology, 'conformation');
    // No longer the gel's modulus: no named material.
    await page.waitForFunction(() => document.querySelector('#tune-material').value === '', null, { timeout: 20000 });

    // Newtonian from the dropdown: PATCHed, and the conformation controls are disabled.
    const switched = page.waitForResponse((r) => r.url().endsWith(`/sessions/${id}/params`) && r.request().method() === 'PATCH', { timeout: 60000 });
    await tuneRheology.selectOption('newtonian');
    assert.deepEqual((await switched).request().postDataJSON(), { rheology: 'newtonian' });
    assert.equal((await paramsUntil(id, (p) => p.rheology === 'newtonian', 150)).rheology, 'newtonian');
    await page.waitForFunction(() => document.querySelector('#tuning [data-field=elastic_modulus] input[type=range]').disabled, null, { timeout: 20000 });
    assert.deepEqual(problems, []);
  } finally {
    await page.close();
    if (id) await deleteSession(id);
  }
});

test('a small scene is framed on its focus, not its container, and honey_coil is listed', { timeout: 60000 }, async () => {
  const response = await fetch(`${base}/api/v1/sessions`, {
    method: 'POST',
    headers: { 'content-type': 'application/json' },
    body: JSON.stringify({ scene: 'honey_coil', particles: 2000, max_steps: 5 }),
  });
  assert.equal(response.status, 201);
  const created = await response.json();
  const { page, problems } = await openViewer(`/#${created.id}`);
  await page.waitForFunction((id) => window.pbfViewer.sessionId === id && window.pbfViewer.camera.distance < 1, created.id, { timeout: 15000 });
  const camera = await page.evaluate(() => window.pbfViewer.camera);
  // honey_coil's focus: 3 cm either side of the nozzle's axis (x = z = 3 cm), floor to the
  // nozzle (3.5 cm); its container is a 6 cm plate with walls 4.1 cm high.
  const focusDiagonal = Math.hypot(0.03, 0.035, 0.03);
  const containerDiagonal = Math.hypot(0.06, 0.041, 0.06);
  assert.ok(Math.abs(camera.target[0] - 0.03) < 1e-6 && Math.abs(camera.target[2] - 0.03) < 1e-6, `target ${camera.target}`);
  assert.ok(Math.abs(camera.target[1] - 0.0175) < 1e-6, `target ${camera.target}`);
  const expected = (focusDiagonal / (2 * Math.tan(Math.PI / 8))) * 1.15;
  assert.ok(Math.abs(camera.distance - expected) < 1e-6, `distance ${camera.distance}, focus framed at ${expected}`);
  assert.ok(camera.distance < 0.6 * (containerDiagonal / (2 * Math.tan(Math.PI / 8))) * 1.15);
  // A scaled model of honey (its density, 200 Pa·s) is drawn as honey.
  assert.equal(await page.evaluate(() => window.pbfViewer.drawMode), 'surface');
  await page.click('#new-session');
  const options = await page.locator('#create-scene option').allInnerTexts();
  assert.ok(options.includes('honey_coil'), `presets ${options}`);
  assert.deepEqual(problems, []);
  await page.close();
  await deleteSession(created.id);
});

test('the camera orbits with a drag and zooms with the wheel', { timeout: 60000 }, async () => {
  const { page, problems } = await openViewer();
  await framesAfter(page, 1);
  const start = await page.evaluate(() => window.pbfViewer.camera);
  const box = await page.locator('#view').boundingBox();
  const [x, y] = [box.x + box.width / 2, box.y + box.height / 2];
  await page.mouse.move(x, y);
  await page.mouse.down();
  await page.mouse.move(x + 120, y + 40, { steps: 6 });
  await page.mouse.up();
  const orbited = await page.evaluate(() => window.pbfViewer.camera);
  assert.ok(Math.abs(orbited.yaw - start.yaw) > 0.5, `yaw ${start.yaw} -> ${orbited.yaw}`);
  assert.ok(orbited.pitch > start.pitch, `pitch ${start.pitch} -> ${orbited.pitch}`);
  assert.equal(orbited.distance, start.distance);
  await page.mouse.wheel(0, -400);
  await page.waitForFunction((d) => window.pbfViewer.camera.distance < d * 0.9, start.distance);
  // A right drag pans: the target moves, the angles stay.
  await page.mouse.move(x, y);
  await page.mouse.down({ button: 'right' });
  await page.mouse.move(x - 80, y, { steps: 4 });
  await page.mouse.up({ button: 'right' });
  const panned = await page.evaluate(() => window.pbfViewer.camera);
  assert.notDeepEqual(panned.target, orbited.target);
  assert.equal(panned.yaw, orbited.yaw);
  assert.deepEqual(problems, []);
  await page.close();
});

test('a page slow to draw shows the latest step, not a backlog of frames', { timeout: 90000 }, async () => {
  // A small session steps fast; a page whose every texture upload costs 150 ms (as on a busy
  // GPU or SwiftShader) draws a few frames a second. The viewer must keep reading its socket
  // and draw the newest frame: uploading each frame as it arrived let the socket buffers fill
  // with hundreds of old frames, and the view fell further behind the longer it ran. And it
  // acknowledges what it drew, so the server paces it (PROTOCOL.md, section 2): a page whose
  // draws are slow handles about one message per draw, and without the acks the frames sent
  // meanwhile queued up ahead of the newest (the replay test's seek waited behind 133).
  const created = await fetch(`${base}/api/v1/sessions`, {
    method: 'POST',
    headers: { 'content-type': 'application/json' },
    body: JSON.stringify({ scene: 'report2018', particles: 1000 }),
  });
  assert.equal(created.status, 201);
  const { id } = await created.json();
  const slowUploads = () => {
    const slow = (name) => {
      const original = WebGL2RenderingContext.prototype[name];
      WebGL2RenderingContext.prototype[name] = function (...args) {
        const until = performance.now() + 150;
        while (performance.now() < until);
        return original.apply(this, args);
      };
    };
    slow('texSubImage2D');
  };
  const { page, problems } = await openViewerIn(browser, base, `/#${id}`, { init: slowUploads });
  try {
    await waitInPage(page, (wanted) => window.pbfViewer.sessionId === wanted && window.pbfViewer.framesReceived >= 5, id);
    const watched = performance.now();
    const { step: firstStep } = await getJson(`/api/v1/sessions/${id}`);
    // Long enough for a page that reads a frame per upload to fall far behind; its last
    // second counts the page's draws.
    await new Promise((r) => setTimeout(r, 8000));
    const drawsPerSecond = await page.evaluate(() => new Promise((resolve) => {
      let draws = 0;
      const started = performance.now();
      const count = () => {
        draws += 1;
        if (performance.now() - started < 1000) requestAnimationFrame(count);
        else resolve(draws / ((performance.now() - started) / 1000));
      };
      requestAnimationFrame(count);
    }));
    const paused = await fetch(`${base}/api/v1/sessions/${id}/pause`, { method: 'POST' });
    assert.equal(paused.status, 200);
    const { step } = await getJson(`/api/v1/sessions/${id}`);
    const shown = await page.evaluate(() => window.pbfViewer.lastFrameStep);
    assert.ok(step > 60, `the session stepped ${step} times`);
    const acks = await page.evaluate(() => window.pbfViewer.acksSent);
    assert.ok(acks >= 5, `the viewer acknowledged ${acks} times`);
    // Paced, the frame it had is a draw or two old: allowed, the steps of four of this
    // page's draws and 15 more, so that a loaded machine's slower draws are allowed for. Here
    // 4 to 16 steps behind at 7 to 8 draws a second (allowed about 45); without the acks 76
    // after 5 s, and the backlog grows by the steps the page does not draw, about 15 a second
    // here: after these 9 s, well past what is allowed.
    const stepsPerSecond = (step - firstStep) / ((performance.now() - watched) / 1000);
    const allowed = Math.round(stepsPerSecond * (4 / Math.max(drawsPerSecond, 0.1)) + 15);
    assert.ok(
      step - shown <= allowed,
      `at the pause the viewer had step ${shown}, the session ${step}: ${step - shown} behind, ` +
        `allowed ${allowed} (${stepsPerSecond.toFixed(0)} steps/s, ${drawsPerSecond.toFixed(1)} draws/s)`,
    );
    // The last published frame is the paused step; a viewer that keeps up draws it in a few
    // draws.
    await waitInPage(page, (last) => window.pbfViewer.drawnFrameStep === last, step, 10000);
    console.log(`# at the pause: session step ${step}, the viewer had shown step ${shown} (allowed ${allowed} behind; ${drawsPerSecond.toFixed(1)} draws/s)`);
    assert.deepEqual(problems, []);
  } finally {
    await page.close();
    await deleteSession(id);
  }
});

test('the stream reconnects by itself when the server comes back', { timeout: 150000 }, async () => {
  const first = await startServer();
  const port = new URL(first.url).port;
  const { page, problems } = await openViewer('/', first.url);
  await framesAfter(page, 3);
  const exited = new Promise((resolve) => first.child.on('exit', resolve));
  first.child.kill('SIGTERM');
  await exited;
  // A page busy drawing in software (SwiftShader) on a loaded machine may take a while to
  // see the socket close.
  await waitInPage(page, () => window.pbfViewer.connection === 'retrying', null, 45000);
  const before = await page.evaluate(() => window.pbfViewer.framesReceived);
  const second = await startServer(`127.0.0.1:${port}`);
  try {
    await page.waitForFunction((n) => window.pbfViewer.connection === 'open' && window.pbfViewer.framesReceived > n + 2, before, { timeout: 30000 });
  } finally {
    second.child.kill('SIGTERM');
  }
  // While the server was away the browser logged failed connections; nothing else.
  assert.deepEqual(problems.filter((p) => !/ERR_CONNECTION_REFUSED|WebSocket connection|Failed to load resource/.test(p)), []);
  await page.close();
});

test('record, download, replay, then scrub, speed and loop from the timeline', { timeout: 240000 }, async () => {
  const { page, problems } = await openViewer();
  // Drawn as spheres: this test is about the timeline, and SwiftShader's liquid surface took
  // 350 to 380 ms a frame here beside the running demo (spheres 133 ms), on a loaded CI
  // machine more. A page that slow handles about one frame message per draw, so the frames
  // the socket buffers held when the replay reached its end kept the seek's frame from it for
  // over 45 s (two fresh-clone CI runs failed so: lastFrameStep reached the target only as
  // the wait timed out, after 133 frames).
  await page.selectOption('#draw-mode', 'spheres');
  await waitInPage(page, () => window.pbfViewer.drawMode === 'spheres' && window.pbfViewer.connection === 'open');
  await framesAfter(page, 2);
  const live = await page.evaluate(() => window.pbfViewer.sessionId);
  await page.click('#record');
  await page.waitForFunction(() => document.querySelector('#record').textContent === 'Stop recording', null, { timeout: 10000 });
  const recording = (await getJson(`/api/v1/sessions/${live}`)).recording;
  assert.equal(recording.state, 'recording');
  // About a second of realtime steps.
  await page.waitForFunction((id) => fetch(`/api/v1/sessions/${id}`).then((r) => r.json()).then((s) => s.recording.frames >= 30), live, { timeout: 20000, polling: 250 });
  await page.click('#record');
  await page.waitForFunction(() => document.querySelector('#recording-status').textContent.startsWith('finished'), null, { timeout: 10000 });
  const download = page.locator('#download');
  assert.ok(await download.isVisible());
  const href = await download.getAttribute('href');
  assert.equal(href, `${base}/api/v1/recordings/${encodeURIComponent(recording.name)}`);
  const file = new Uint8Array(await (await fetch(href)).arrayBuffer());
  // The MCAP magic, at both ends of a finished file.
  const magic = [0x89, 0x4d, 0x43, 0x41, 0x50, 0x30, 0x0d, 0x0a];
  assert.deepEqual([...file.slice(0, 8)], magic);
  assert.deepEqual([...file.slice(-8)], magic);

  // The recordings list offers it; Replay makes a replay session and shows it.
  const item = page.locator(`#recordings li[data-recording="${recording.name}"]`);
  await item.waitFor({ timeout: 10000 });
  await item.locator('button', { hasText: 'Replay' }).click();
  await page.waitForFunction((id) => window.pbfViewer.sessionId && window.pbfViewer.sessionId !== id, live, { timeout: 10000 });
  const replayId = await page.evaluate(() => window.pbfViewer.sessionId);
  const replay = await getJson(`/api/v1/sessions/${replayId}`);
  assert.equal(replay.kind, 'replay');
  assert.equal(replay.replay.recording, recording.name);
  // A frame of the replay's own stream (a short replay may end before a slow page sees more:
  // a viewer gets the latest frame, not every one).
  await framesAfter(page, 1);
  assert.ok(await page.locator('#replay').isVisible());
  assert.ok(await page.locator('#tuning-section').isHidden());
  assert.ok(await page.locator('#record').isHidden());

  // The recording is about a second long: the replay reaches its end and finishes. Seeking
  // from the timeline lands on the step asked for and leaves it paused there.
  const ended = async () => (await getJson(`/api/v1/sessions/${replayId}`)).state === 'finished';
  for (let tries = 0; tries < 100 && !(await ended()); tries += 1) await new Promise((r) => setTimeout(r, 200));
  assert.ok(await ended(), 'the replay finishes at the end of its recording');
  await page.waitForFunction(() => document.querySelector('#play').textContent === 'Play' && !document.querySelector('#play').disabled, null, { timeout: 10000 });
  const { first_step: first, last_step: last, every } = replay.replay;
  const target = first + every * Math.floor((last - first) / every / 2);
  const sought = page.waitForResponse((r) => r.url().endsWith(`/replays/${replayId}/seek`));
  await page.evaluate((value) => {
    const slider = document.querySelector('#timeline');
    slider.value = String(value);
    slider.dispatchEvent(new Event('input'));
    slider.dispatchEvent(new Event('change'));
  }, target);
  const seekAnswer = await sought;
  assert.equal(seekAnswer.status(), 200);
  const atTarget = await seekAnswer.json();
  assert.equal(atTarget.step, target);
  assert.equal(atTarget.state, 'paused');
  // A page slow to draw (software WebGL on a loaded machine) may still be working through
  // frames the kernel's socket buffers held before the seek's frame: give it time.
  await waitInPage(page, (step) => window.pbfViewer.lastFrameStep === step, target, 45000);
  await page.waitForFunction((text) => document.querySelector('#timeline-position').textContent.startsWith(text), `step ${target.toLocaleString('en')} of`, { timeout: 45000 });
  // Play goes on from there.
  await page.click('#play');
  await page.waitForFunction((step) => window.pbfViewer.lastFrameStep > step, target, { timeout: 10000 });

  // Speed and loop.
  const patched = page.waitForResponse((r) => r.url().endsWith(`/replays/${replayId}`) && r.request().method() === 'PATCH');
  await page.selectOption('#replay-speed', '2');
  assert.equal((await patched).status(), 200);
  const looped = page.waitForResponse((r) => r.url().endsWith(`/replays/${replayId}`) && r.request().method() === 'PATCH');
  await page.check('#replay-loop');
  await looped;
  const after = (await getJson(`/api/v1/sessions/${replayId}`)).replay;
  assert.equal(after.speed, 2);
  assert.equal(after.loop, true);
  assert.deepEqual(problems, []);
  await page.close();
});
