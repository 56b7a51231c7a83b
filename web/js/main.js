// The viewer: wires the session bar, the stream, the 3D view, the controls and the overlay.
//
// State lives here; the other modules are views of it. `window.pbfViewer` exposes a read-only
// summary for the browser tests (tests/browser/viewer.test.mjs) and for people at the console.

import { Api, ApiError } from './api.js';
import { OrbitCamera } from './camera.js';
import { RecordControl, RecordingList } from './recording.js';
import { DRAW_MODES, Renderer, STRETCH_RANGE, channelOf } from './renderer.js';
import { CreateForm, SessionBar } from './sessions.js';
import { FrameCounter, StatsOverlay } from './stats.js';
import { SessionStream } from './stream.js';
import { Timeline } from './timeline.js';
import { TuningPanel, materialOf } from './tuning.js';

/** How often the session list (and the selected session's snapshot) is refreshed, ms. */
const POLL_MS = 1000;
/** How often the overlay is redrawn, ms (the stream's stats come at most 10 per second). */
const OVERLAY_MS = 250;
/** How often the list of recordings is refreshed, ms. */
const RECORDINGS_MS = 3000;

const $ = (selector) => document.querySelector(selector);

const token = tokenFromPage();
const api = new Api(`${location.origin}/api/v1`, token);
const camera = new OrbitCamera();
const frames = new FrameCounter();
const overlay = new StatsOverlay($('#stats'));

const state = {
  sessionId: null,
  snapshot: null,
  hello: null,
  stats: null,
  connection: { state: 'idle', detail: '' },
  stream: null,
  encoding: 'f32',
  /** One of DRAW_MODES; see `defaultDrawMode`. */
  drawMode: 'spheres',
  /** Set once the user picks a draw mode: then a new session keeps it. */
  drawModeChosen: false,
  /** From `GET /api/v1/materials`, to tell honey from other fluids. */
  materials: [],
  frameCount: 0,
  lastFrameStep: null,
  /** The channel of the last frame ('speed', 'stretch' or null) and its largest value. */
  lastFrameChannel: null,
  lastFrameChannelScale: 0,
  recentSteps: [],
  draws: [],
  errors: [],
  /** Why the last REST poll failed, or null. */
  serverError: null,
};

let renderer = null;
let tuning = null;
let bar = null;
let recordControl = null;
let recordings = null;
let timeline = null;

window.pbfViewer = {
  get sessionId() { return state.sessionId; },
  get connection() { return state.connection.state; },
  get connectionDetail() { return state.connection.detail; },
  get framesReceived() { return state.stream?.framesReceived ?? 0; },
  /** The parameters the tuning panel shows as in force (the last hello, params message or
   * PATCH answer), or null. */
  get tuningParams() { return tuning?.params ?? null; },
  /** Frame acknowledgements sent: the server paces a viewer that sends them. */
  get acksSent() { return state.stream?.acksSent ?? 0; },
  get lastFrameStep() { return state.lastFrameStep; },
  /** Step of the frame the last draw showed, or null (frames wait for the next draw). */
  get drawnFrameStep() { return renderer?.drawnStep ?? null; },
  /** Steps of the last 16 frames received, oldest first. */
  get recentSteps() { return [...state.recentSteps]; },
  get particles() { return state.frameCount; },
  get encoding() { return state.encoding; },
  /** 'surface', 'spheres', 'speed' or 'stretch'. */
  get drawMode() { return state.drawMode; },
  /** The channel of the last frame received: 'speed', 'stretch' or null. */
  get lastFrameChannel() { return state.lastFrameChannel; },
  /** The largest channel value of the last frame received (m/s, or tr(c) - 3), 0 without one. */
  get lastFrameChannelScale() { return state.lastFrameChannelScale; },
  /** Whether this browser can draw the liquid surface (float render targets). */
  get surfaceAvailable() { return renderer?.surface != null; },
  get errors() { return [...state.errors]; },
  /** Where the camera is: yaw and pitch (radians), distance (m) and target (m). */
  get camera() { return { yaw: camera.yaw, pitch: camera.pitch, distance: camera.distance, target: [...camera.target] }; },
  /** Counts drawn, honey-coloured and central honey pixels of the canvas (see renderer.js). */
  census: () => renderer?.pixelCensus() ?? null,
  /** The liquid surface's buffers of the last draw (see Renderer.surfaceBuffers), or null. */
  surfaceBuffers: () => renderer?.surfaceBuffers() ?? null,
  /**
   * Times drawing in each of `modes`: `count` rounds, each drawing once in every mode in turn
   * (so that both see the same load on the machine), each draw followed by a one-pixel read so
   * that the GPU has finished; after one untimed round to warm up. Returns the milliseconds of
   * each draw, by mode. The mode in force is restored after.
   */
  timeDraws(modes, count) {
    const before = renderer.drawMode;
    const times = Object.fromEntries(modes.map((mode) => [mode, []]));
    for (let round = -1; round < count; round += 1) {
      for (const mode of modes) {
        renderer.drawMode = mode;
        const start = performance.now();
        renderer.draw(camera);
        renderer.finish();
        if (round >= 0) times[mode].push(performance.now() - start);
      }
    }
    renderer.drawMode = before;
    return times;
  },
  ready: false,
};

main().catch((error) => {
  notice(`The viewer could not start: ${error.message}`, true);
  state.errors.push(error.message);
  console.error(error);
});

async function main() {
  try {
    renderer = new Renderer($('#view'));
  } catch (error) {
    notice(`${error.message}: the 3D view needs a browser with WebGL2 (current Chromium, Firefox or Safari).`, true);
    throw error;
  }
  camera.attach($('#view'));
  setupDrawModes();
  requestAnimationFrame(draw);

  const [openapi, presets, materials] = await Promise.all([api.openapi(), api.presets(), api.materials()]);
  state.materials = materials;
  const schema = openapi.components.schemas.SimParams;
  tuning = new TuningPanel($('#tuning'), schema, (patch) => api.patchParams(state.sessionId, patch), materials);
  bar = new SessionBar($('#sessions'), { select, remove });
  const form = new CreateForm($('#create'), presets, schema, async (body) => {
    const session = await api.createSession(body);
    await refreshSessions();
    select(session.id);
    return session;
  }, materials);
  $('#new-session').addEventListener('click', () => form.open());
  recordControl = new RecordControl({ button: $('#record'), status: $('#recording-status'), download: $('#download') }, api, sessionMessage);
  timeline = new Timeline({
    section: $('#replay'), slider: $('#timeline'), position: $('#timeline-position'),
    speed: $('#replay-speed'), loop: $('#replay-loop'), name: $('#replay-name'),
  }, api, sessionMessage);
  recordings = new RecordingList($('#recordings'), api, {
    async replay(name) {
      try {
        const session = await api.createReplay({ recording: name });
        await refreshSessions();
        select(session.id);
      } catch (error) {
        sessionMessage(error.message);
      }
    },
    report: sessionMessage,
  });
  wireControls();

  await refreshSessions();
  const wanted = decodeURIComponent(location.hash.slice(1));
  const sessions = state.sessions ?? [];
  const first = sessions.find((s) => s.id === wanted) ?? sessions[0];
  if (first) select(first.id);
  else notice('No session yet: create one with "New session".');
  setInterval(() => refreshSessions().catch(() => {}), POLL_MS);
  setInterval(updateOverlay, OVERLAY_MS);
  await recordings.refresh();
  setInterval(() => recordings.refresh(), RECORDINGS_MS);
  window.pbfViewer.ready = true;
}

/** Reads `?token=` (then keeps it for this tab, off the address bar). */
function tokenFromPage() {
  const url = new URL(location.href);
  const fromUrl = url.searchParams.get('token');
  if (fromUrl) {
    sessionStorage.setItem('pbf-token', fromUrl);
    url.searchParams.delete('token');
    history.replaceState(null, '', url);
    return fromUrl;
  }
  return sessionStorage.getItem('pbf-token');
}

async function refreshSessions() {
  let sessions;
  try {
    sessions = await api.listSessions();
  } catch (error) {
    // The stream reports its own state (it retries by itself); this is the REST side.
    state.serverError = error.message;
    return;
  }
  state.serverError = null;
  state.sessions = sessions;
  bar.selected = state.sessionId;
  bar.update(sessions);
  const current = sessions.find((s) => s.id === state.sessionId);
  if (current) {
    state.snapshot = current;
    showSessionState();
  }
}

function select(id) {
  if (state.sessionId === id && state.stream) return;
  state.stream?.close();
  state.sessionId = id;
  state.snapshot = state.sessions?.find((s) => s.id === id) ?? null;
  state.hello = null;
  state.stats = null;
  state.lastFrameStep = null;
  frames.reset();
  camera.userMoved = false;
  history.replaceState(null, '', `#${encodeURIComponent(id)}`);
  $('#session-name').textContent = id;
  bar.selected = id;
  if (state.sessions) bar.update(state.sessions);
  showSessionState();
  openStream();
}

function openStream() {
  const id = state.sessionId;
  state.stream = new SessionStream(
    () => api.streamUrl(id, { encoding: state.encoding, channel: channelOf(state.drawMode) }),
    async () => {
      try {
        await api.getSession(id);
        return true;
      } catch (error) {
        if (error instanceof ApiError && error.status === 404) return false;
        throw error;
      }
    },
    {
      onHello(hello) {
        state.hello = hello;
        renderer.setContainer(hello.container);
        renderer.spacing = hello.params.particle_spacing;
        if (!state.drawModeChosen) setDrawMode(defaultDrawMode(hello.params));
        const [min, max] = [hello.container.min, hello.container.max];
        // Top of the speed colours: the speed of a fall from the top of the walls, sqrt(2 g H).
        const g = Math.hypot(...hello.params.gravity);
        renderer.speedRange = Math.max(Math.sqrt(2 * g * (max[1] - min[1])), 0.1);
        renderer.stretchRange = STRETCH_RANGE;
        showLegend();
        // A small scene in a big container (a thin stream, a coil) names the region worth
        // seeing: frame that, not the container.
        const focus = hello.focus ?? hello.container;
        if (!camera.userMoved) camera.frame(focus.min, focus.max);
        tuning.setParams(hello.params);
        notice('');
      },
      onFrame(frame) {
        renderer.setFrame(frame);
        state.lastFrameChannel = frame.channel;
        state.lastFrameChannelScale = frame.channelScale;
        // Stretch colours keep their meaning: the top only rises, to the largest stretch seen.
        if (frame.channel === 'stretch' && frame.channelScale > renderer.stretchRange) {
          renderer.stretchRange = frame.channelScale;
          showLegend();
        }
        state.frameCount = frame.count;
        state.lastFrameStep = frame.step;
        state.recentSteps.push(frame.step);
        if (state.recentSteps.length > 16) state.recentSteps.shift();
        timeline.setStep(frame.step);
        frames.add(frame.step, state.snapshot?.options?.publish_every ?? 1);
      },
      onMessage(message) {
        if (message.type === 'stats') state.stats = message;
        else if (message.type === 'params') tuning.setParams(message.params);
        else if (message.type === 'state') {
          if (state.snapshot) {
            state.snapshot.state = message.state;
            state.snapshot.reason = message.reason ?? null;
          }
          if (message.state === 'running') frames.lastStep = null; // A reset restarts the steps.
          showSessionState();
        } else if (message.type === 'error') {
          sessionMessage(`${message.code}: ${message.message}`);
        }
      },
      onStatus(status) {
        state.connection = status;
      },
      onGone(reason) {
        notice(`Session ${id} is gone (${reason}).`);
        state.stream = null;
        refreshSessions();
      },
    },
  );
}

async function remove(id) {
  try {
    await api.deleteSession(id);
  } catch (error) {
    sessionMessage(error.message);
    return;
  }
  if (state.sessionId === id) {
    state.stream?.close();
    state.stream = null;
    state.sessionId = null;
    renderer.clearParticles();
  }
  await refreshSessions();
  if (!state.sessionId && state.sessions?.length) select(state.sessions[0].id);
}

function wireControls() {
  const act = async (call) => {
    sessionMessage('');
    if (!state.sessionId) return;
    try {
      state.snapshot = await call(state.sessionId);
      showSessionState();
    } catch (error) {
      sessionMessage(error.message);
    }
  };
  $('#play').addEventListener('click', () => act((id) => (state.snapshot?.state === 'running' ? api.pause(id) : api.resume(id))));
  $('#step').addEventListener('click', () => act((id) => api.step(id, 1)));
  $('#reset').addEventListener('click', () => act((id) => api.reset(id)));
  $('#pace').addEventListener('change', (event) => act((id) => api.setOptions(id, { pace: event.target.value })));
  $('#encoding').addEventListener('change', (event) => {
    state.encoding = event.target.value;
    state.stream?.reconnect();
  });
  $('#draw-mode').addEventListener('change', (event) => {
    state.drawModeChosen = true;
    const channelBefore = channelOf(state.drawMode);
    setDrawMode(event.target.value);
    // A channel is only sent to viewers that ask for it.
    if (channelOf(state.drawMode) !== channelBefore) state.stream?.reconnect();
  });
  window.addEventListener('keydown', (event) => {
    if (event.target.closest('input, select, textarea, dialog')) return;
    if (event.key === ' ') {
      event.preventDefault();
      $('#play').click();
    } else if (event.key === '.') {
      $('#step').click();
    }
  });
}

function showSessionState() {
  const s = state.snapshot;
  const running = s?.state === 'running';
  $('#play').textContent = running ? 'Pause' : 'Play';
  // A finished replay plays again from its first frame, like a player; a finished live
  // session needs a reset.
  const playable = ['running', 'paused'].includes(s?.state) || (s?.kind === 'replay' && s?.state === 'finished');
  $('#play').disabled = !playable;
  $('#step').disabled = s?.state !== 'paused';
  $('#reset').disabled = !s;
  if (s?.options) $('#pace').value = s.options.pace;
  // A replay plays what was recorded: nothing to tune, no pace of its own.
  const replay = s?.kind === 'replay';
  $('#tuning-section').hidden = replay;
  $('#pace').disabled = replay;
  recordControl.update(s);
  timeline.update(s);
}

/** Offers the liquid surface only where the browser can draw it, and says so where not. */
function setupDrawModes() {
  const surface = $('#draw-mode option[value=surface]');
  surface.disabled = !renderer.surface;
  const note = $('#draw-mode-notice');
  note.hidden = Boolean(renderer.surface);
  note.textContent = renderer.surface ? ''
    : 'This browser cannot render to float textures (EXT_color_buffer_float), so the liquid surface is not available: the fluid is drawn as spheres.';
  setDrawMode(renderer.drawMode);
}

/**
 * The draw mode a session opens in, unless the user picked one: the liquid surface for honey
 * (the parameters have the density and viscosity of one of the server's materials named
 * honey_*), spheres for anything else. The surface's colour and absorption are honey's.
 */
function defaultDrawMode(params) {
  const material = materialOf(params, state.materials);
  // Honey, or a scaled model of it: honey's density with a viscosity of 1 Pa·s or more
  // (honey_coil runs 200 Pa·s so that its thread behaves like honey's at a smaller scale).
  const honeyDensity = state.materials.some((m) => m.name.startsWith('honey') && Math.abs(m.rest_density - params?.rest_density) < 1);
  const honeyLike = material?.name.startsWith('honey') || (honeyDensity && params?.viscosity >= 1);
  return honeyLike && renderer.surface ? 'surface' : 'spheres';
}

/** Draws in `mode` from the next frame on (spheres when the surface is not available) and
 * shows it in the control and the legend. */
function setDrawMode(mode) {
  const wanted = DRAW_MODES.includes(mode) ? mode : 'spheres';
  state.drawMode = wanted === 'surface' && !renderer.surface ? 'spheres' : wanted;
  renderer.drawMode = state.drawMode;
  $('#draw-mode').value = state.drawMode;
  showLegend();
}

function showLegend() {
  const legend = $('#colour-legend');
  legend.hidden = channelOf(state.drawMode) === null;
  legend.textContent = state.drawMode === 'stretch'
    ? `stretch tr(c) − 3: 0, at rest (violet) to ${renderer.stretchRange.toFixed(2)} (yellow), the most seen; 0 for a Newtonian fluid`
    : `0 m/s (violet) to ${renderer.speedRange.toFixed(1)} m/s (yellow), the speed of a fall from the top of the walls`;
}

function updateOverlay() {
  const now = performance.now();
  while (state.draws.length && now - state.draws[0] > 1000) state.draws.shift();
  overlay.update({
    connection: state.connection,
    serverError: state.serverError,
    stats: state.stats,
    snapshot: state.snapshot,
    frames,
    frameCount: state.frameCount,
    drawRate: state.draws.length,
  });
}

function draw() {
  renderer.draw(camera);
  state.draws.push(performance.now());
  // The frames received so far are drawn (the last) or dropped for it: the server sends the
  // next (PROTOCOL.md, section 2), so a page that draws slowly is never sent a backlog.
  state.stream?.ack();
  requestAnimationFrame(draw);
}

function notice(text, isError = false) {
  const element = $('#notice');
  element.textContent = text;
  element.hidden = !text;
  element.classList.toggle('error', isError);
}

function sessionMessage(text) {
  $('#session-message').textContent = text;
}
