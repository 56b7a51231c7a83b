// The timeline of a replay session: scrub to a step (seeks through the recording's index),
// playback speed and loop. Its position follows the frames as they arrive.

/** Playback speeds offered, x simulated time (the server takes any value in [0.1, 10]). */
export const SPEEDS = [0.1, 0.25, 0.5, 1, 2, 4, 10];

export class Timeline {
  /**
   * @param {{section: HTMLElement, slider: HTMLInputElement, position: HTMLElement,
   *   speed: HTMLSelectElement, loop: HTMLInputElement, name: HTMLElement}} elements
   * @param {import('./api.js').Api} api
   * @param {(text: string) => void} report shows an error message
   */
  constructor(elements, api, report) {
    Object.assign(this, elements);
    this.api = api;
    this.report = report;
    this.snapshot = null;
    this.scrubbing = false;
    /** PATCHes in flight: until they answer, a polled snapshot must not undo what the user
     * just set. */
    this.pending = 0;
    this.speed.replaceChildren(...SPEEDS.map((s) => new Option(`${s}×`, String(s))));
    this.slider.addEventListener('input', () => {
      this.scrubbing = true;
      this.showPosition(Number(this.slider.value));
    });
    this.slider.addEventListener('change', () => this.seek(Number(this.slider.value)));
    this.speed.addEventListener('change', () => this.patch({ speed: Number(this.speed.value) }));
    this.loop.addEventListener('change', () => this.patch({ loop: this.loop.checked }));
  }

  /** Shows or hides the timeline for the selected session. */
  update(snapshot) {
    this.snapshot = snapshot;
    const replay = snapshot?.kind === 'replay' ? snapshot.replay : null;
    this.section.hidden = !replay;
    if (!replay) return;
    this.name.textContent = replay.recording;
    this.slider.min = String(replay.first_step);
    this.slider.max = String(replay.last_step);
    this.slider.step = String(Math.max(replay.every, 1));
    if (this.pending === 0) {
      if (document.activeElement !== this.speed) this.speed.value = String(SPEEDS.includes(replay.speed) ? replay.speed : 1);
      this.loop.checked = replay.loop;
    }
    if (!this.scrubbing) this.setStep(snapshot.step);
  }

  /** The replay's position, from a frame's step. */
  setStep(step) {
    if (this.scrubbing || this.section.hidden) return;
    this.slider.value = String(step);
    this.showPosition(step);
  }

  showPosition(step) {
    const replay = this.snapshot?.replay;
    if (!replay) return;
    const span = Math.max(replay.last_step - replay.first_step, 1);
    const time = replay.start_time + ((step - replay.first_step) / span) * replay.duration_s;
    this.position.textContent = `step ${step.toLocaleString('en')} of ${replay.last_step.toLocaleString('en')} · ${time.toFixed(2)} s of ${replay.end_time.toFixed(2)} s`;
  }

  async seek(step) {
    try {
      const snapshot = await this.api.seekReplay(this.snapshot.id, { step });
      this.scrubbing = false;
      this.update(snapshot);
    } catch (error) {
      this.scrubbing = false;
      this.report(error.message);
    }
  }

  async patch(changes) {
    this.pending += 1;
    let answer = this.snapshot;
    try {
      answer = await this.api.patchReplay(this.snapshot.id, changes);
    } catch (error) {
      this.report(error.message);
    } finally {
      this.pending -= 1;
    }
    this.update(answer);
  }
}
