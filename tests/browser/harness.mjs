// What the browser tests share: the real server binary on 127.0.0.1 port 0, headless Chromium
// on SwiftShader, and a viewer page that records console errors, page errors and requests to
// anywhere but the server.
//
// Needs the release binary (scripts/test.sh builds it; PBF_SERVER_BIN overrides the path) and
// Chromium (/usr/bin/chromium; CHROMIUM overrides). When either is missing the tests FAIL with
// what is missing: they never skip.
import assert from 'node:assert/strict';
import { spawn } from 'node:child_process';
import { existsSync } from 'node:fs';
import { fileURLToPath } from 'node:url';
import { join } from 'node:path';

import { chromium } from 'playwright-core';

/** The repository's root. */
export const root = fileURLToPath(new URL('../../', import.meta.url));
/** The server binary under test. */
export const binary = process.env.PBF_SERVER_BIN ?? join(root, 'target/release/pbf-server');
/** The browser that runs the viewer. */
export const browserPath = process.env.CHROMIUM ?? '/usr/bin/chromium';
/** Where screenshots go, for a person to look at. */
export const screenshotDir = join(root, 'target/browser');

/** The flags that work on these machines (docs/facts.md, section 5): no sandbox as
 * root, no network beyond loopback, WebGL2 on SwiftShader without a GPU. */
export const CHROMIUM_ARGS = [
  '--headless', '--no-sandbox', '--disable-gpu', '--disable-quic', '--no-first-run',
  '--disable-background-networking', '--disable-component-update', '--disable-sync',
  '--use-angle=swiftshader', '--enable-unsafe-swiftshader',
];

/**
 * Starts the server and resolves to `{child, url}` once it prints the URL it listens on.
 * @param {string[]} args the server's arguments after the binary (`--bind` and so on)
 */
export function startServer(args) {
  assert.ok(existsSync(binary), `the server binary ${binary} is missing: run cargo build --release (scripts/test.sh does)`);
  const child = spawn(binary, args, {
    env: { ...process.env, RUST_LOG: 'warn' },
    stdio: ['ignore', 'pipe', 'inherit'],
  });
  return new Promise((resolve, reject) => {
    let output = '';
    const timer = setTimeout(() => reject(new Error(`no URL from the server within 20 s: ${output}`)), 20000);
    child.on('exit', (code) => reject(new Error(`the server exited (${code}) before listening: ${output}`)));
    child.stdout.on('data', (chunk) => {
      output += chunk;
      const match = output.match(/open (http:\/\/127\.0\.0\.1:\d+)\//);
      if (match) {
        clearTimeout(timer);
        resolve({ child, url: match[1] });
      }
    });
  });
}

/** Stops a server started by `startServer` (SIGTERM) and waits for it to exit. */
export async function stopServer(child) {
  if (!child || child.exitCode !== null) return;
  const exited = new Promise((resolve) => child.on('exit', resolve));
  child.kill('SIGTERM');
  await exited;
}

/** Launches headless Chromium; fails with a message when it is missing. */
export async function launchBrowser() {
  assert.ok(existsSync(browserPath), `Chromium is missing at ${browserPath}: apt-get install chromium (scripts/test.sh does)`);
  return chromium.launch({ executablePath: browserPath, args: CHROMIUM_ARGS });
}

/** A fresh page on the viewer at `origin + path` that records console errors, page errors and
 * requests outside the server in `problems`; resolves once the viewer is ready. `init`, if
 * given, runs in the page before any of its scripts (page.addInitScript). */
export async function openViewer(browser, origin, path = '/', { viewport = { width: 1280, height: 800 }, init } = {}) {
  const page = await browser.newPage({ viewport });
  if (init) await page.addInitScript(init);
  const problems = [];
  page.on('console', (message) => {
    if (message.type() === 'error') problems.push(`console: ${message.text()}`);
  });
  page.on('pageerror', (error) => problems.push(`page error: ${error.message}`));
  page.on('request', (request) => {
    const url = request.url();
    if (!url.startsWith(origin) && !url.startsWith(origin.replace('http', 'ws')) && !url.startsWith('data:')) {
      problems.push(`request outside the server: ${url}`);
    }
  });
  await page.goto(`${origin}${path}`);
  await page.waitForFunction(() => window.pbfViewer?.ready === true, null, { timeout: 20000 });
  return { page, problems };
}

/** Waits for `predicate(arg)` in the page; a timeout says what the viewer was doing. */
export async function waitInPage(page, predicate, arg, timeout = 20000) {
  try {
    await page.waitForFunction(predicate, arg, { timeout });
  } catch (error) {
    const viewer = await page.evaluate(() => ({
      session: window.pbfViewer.sessionId,
      connection: window.pbfViewer.connection,
      detail: window.pbfViewer.connectionDetail,
      frames: window.pbfViewer.framesReceived,
      lastFrameStep: window.pbfViewer.lastFrameStep,
      recentSteps: window.pbfViewer.recentSteps,
      drawMode: window.pbfViewer.drawMode,
    }));
    throw new Error(`${error.message}\nwaiting for ${predicate} (${JSON.stringify(arg)}); the viewer: ${JSON.stringify(viewer)}`);
  }
}

/** Resolves after two animation frames: the canvas then holds what the page last received. */
export function afterTwoFrames(page) {
  return page.evaluate(() => new Promise((r) => requestAnimationFrame(() => requestAnimationFrame(r))));
}
