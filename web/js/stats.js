// The stats overlay: what the stream and the session say about the simulation, and what this
// viewer sees of the stream (frames per second, frames skipped, connection).

/** Counts frames as they arrive and the ones this viewer never got. */
export class FrameCounter {
  constructor() {
    this.reset();
  }

  reset() {
    this.lastStep = null;
    this.received = 0;
    this.skipped = 0;
    this.arrivals = [];
  }

  /**
   * Records a frame of step `step` for a session that publishes every `publishEvery` steps.
   * A gap larger than that is frames the server published while this viewer was busy (the
   * stream sends the latest frame, never a queue); a step that goes back is a reset.
   */
  add(step, publishEvery, now = performance.now()) {
    if (this.lastStep !== null && step > this.lastStep) {
      const published = Math.floor(step / publishEvery) - Math.floor(this.lastStep / publishEvery);
      this.skipped += Math.max(0, published - 1);
    }
    this.lastStep = step;
    this.received += 1;
    this.arrivals.push(now);
    while (this.arrivals.length > 0 && now - this.arrivals[0] > 2000) this.arrivals.shift();
  }

  /** Frames per second over the last two seconds. */
  rate(now = performance.now()) {
    const recent = this.arrivals.filter((t) => now - t <= 2000);
    if (recent.length < 2) return 0;
    return ((recent.length - 1) * 1000) / Math.max(recent[recent.length - 1] - recent[0], 1);
  }
}

const STAGES = [
  ['prediction', 'predict'],
  ['neighbour_search', 'neighbours'],
  ['constraint_solve', 'solve'],
  ['viscosity', 'viscosity'],
  ['velocity_and_post', 'post'],
];

/** Fills the overlay's rows. */
export class StatsOverlay {
  constructor(element) {
    this.element = element;
    this.rows = new Map();
  }

  row(key, label) {
    let value = this.rows.get(key);
    if (!value) {
      const dt = document.createElement('dt');
      dt.textContent = label;
      value = document.createElement('dd');
      value.dataset.stat = key;
      this.element.append(dt, value);
      this.rows.set(key, value);
    }
    return value;
  }

  set(key, label, text, warn = false) {
    const cell = this.row(key, label);
    if (cell.textContent !== text) cell.textContent = text;
    cell.classList.toggle('warn', warn);
  }

  /** Shows the latest `stats` message, session snapshot and frame counts. */
  update({ connection, serverError, stats, snapshot, frames, frameCount, drawRate }) {
    this.set('connection', 'stream', connection.state + (connection.detail ? ` (${connection.detail})` : ''), connection.state !== 'open');
    this.set('server', 'server', serverError ? `unreachable (${serverError})` : 'ok', Boolean(serverError));
    if (snapshot) {
      this.set('state', 'state', snapshot.state + (snapshot.reason ? `: ${snapshot.reason}` : ''), snapshot.state === 'failed');
      this.set('viewers', 'viewers', String(snapshot.viewers));
    }
    this.set('particles', 'particles', frameCount.toLocaleString('en'));
    if (stats) {
      this.set('step', 'step / time', `${stats.step.toLocaleString('en')} / ${fixed(stats.time, 2)} s`);
      this.set('steps', 'steps/s', fixed(stats.steps_per_s, 1) + (stats.lag_s > 0.05 ? ` (${fixed(stats.lag_s, 1)} s behind)` : ''), stats.lag_s > 0.05);
      const stages = stats.stage_ms ?? {};
      const total = STAGES.reduce((sum, [key]) => sum + (stages[key] ?? 0), 0);
      this.set('ms', 'ms/step', `${fixed(total, 1)} = ${STAGES.map(([key, label]) => `${label} ${fixed(stages[key], 1)}`).join(' + ')}`);
      this.set('density', 'density error', `${percent(stats.mean_density_error)} mean, ${percent(stats.mean_compression)} compression (max ${percent(stats.max_compression)})`, stats.mean_compression > 0.01);
      this.set('speed', 'max speed', `${fixed(stats.max_speed, 2)} m/s`);
    }
    this.set('frames', 'frames', `${fixed(frames.rate(), 1)}/s received, ${frames.skipped.toLocaleString('en')} skipped`);
    this.set('draw', 'drawing', `${fixed(drawRate, 0)} fps`);
  }
}

function fixed(value, digits) {
  return Number.isFinite(value) ? value.toFixed(digits) : '—';
}

function percent(fraction) {
  return Number.isFinite(fraction) ? `${(fraction * 100).toFixed(2)} %` : '—';
}
