// Recording from the viewer: the record button of a live session (start, stop, what is being
// written, a download link when it is finished) and the list of the data directory's
// recordings, each to replay, download or delete.

/** Human-readable bytes. */
export function formatBytes(bytes) {
  if (bytes < 1024) return `${bytes} B`;
  const units = ['KiB', 'MiB', 'GiB', 'TiB'];
  let value = bytes / 1024;
  let unit = 0;
  while (value >= 1024 && unit < units.length - 1) {
    value /= 1024;
    unit += 1;
  }
  return `${value.toFixed(value < 10 ? 1 : 0)} ${units[unit]}`;
}

/** The record button, its status line and download link, for the selected live session. */
export class RecordControl {
  /**
   * @param {{button: HTMLButtonElement, status: HTMLElement, download: HTMLAnchorElement}} elements
   * @param {import('./api.js').Api} api
   * @param {(text: string) => void} report shows an error message
   */
  constructor(elements, api, report) {
    Object.assign(this, elements);
    this.api = api;
    this.report = report;
    this.snapshot = null;
    this.button.disabled = true;
    this.button.addEventListener('click', () => this.toggle());
  }

  recording() {
    return this.snapshot?.recording?.state === 'recording';
  }

  async toggle() {
    const id = this.snapshot?.id;
    if (!id) return;
    this.button.disabled = true;
    try {
      const answer = this.recording() ? await this.api.stopRecording(id) : await this.api.startRecording(id, {});
      // Both answer with the session (its `recording` field); fall back to a fresh GET.
      this.update(answer?.id ? answer : await this.api.getSession(id));
    } catch (error) {
      this.report(error.message);
      this.button.disabled = false;
    }
  }

  /** Shows the session's recording state (from its snapshot). */
  update(snapshot) {
    this.snapshot = snapshot;
    const live = snapshot && snapshot.kind !== 'replay';
    this.button.hidden = !live;
    this.button.disabled = !live || !['running', 'paused'].includes(snapshot.state) && !this.recording();
    const recording = snapshot?.recording;
    this.button.textContent = this.recording() ? 'Stop recording' : 'Record';
    this.button.classList.toggle('recording', this.recording());
    this.button.title = this.recording() ? 'finish the file' : 'record every step to MCAP';
    if (!live || !recording) {
      this.status.textContent = '';
      this.download.hidden = true;
      return;
    }
    const what = `${recording.name}: ${recording.frames.toLocaleString('en')} frames, ${formatBytes(recording.bytes)}, ${recording.duration_s.toFixed(2)} s`;
    if (recording.state === 'recording') this.status.textContent = `recording ${what}`;
    else if (recording.state === 'failed') this.status.textContent = `recording failed (${recording.error}); ${what}`;
    else this.status.textContent = `finished ${what}`;
    this.status.classList.toggle('error', recording.state === 'failed');
    // A finished or failed file is complete on disk (a failed one is finished too).
    this.download.hidden = recording.state === 'recording';
    this.download.href = this.api.recordingUrl(recording.name);
    this.download.download = recording.name;
    this.download.textContent = `download ${recording.name}`;
  }
}

/** The recordings of the data directory. */
export class RecordingList {
  /**
   * @param {HTMLElement} element the <ul>
   * @param {import('./api.js').Api} api
   * @param {{replay: (name: string) => Promise<void>, report: (text: string) => void}} actions
   */
  constructor(element, api, actions) {
    this.element = element;
    this.api = api;
    this.actions = actions;
    this.signature = '';
  }

  async refresh() {
    let recordings;
    try {
      recordings = await this.api.listRecordings();
    } catch {
      return; // The session list reports an unreachable server already.
    }
    // Redraw only on a change, so a click is never lost to a redraw under the pointer.
    const signature = JSON.stringify(recordings);
    if (signature === this.signature) return;
    this.signature = signature;
    if (recordings.length === 0) {
      const empty = document.createElement('li');
      empty.className = 'empty';
      empty.textContent = 'none yet: press Record on a live session';
      this.element.replaceChildren(empty);
      return;
    }
    this.element.replaceChildren(...recordings.map((r) => this.item(r)));
  }

  item(recording) {
    const item = document.createElement('li');
    item.dataset.recording = recording.name;
    const name = document.createElement('strong');
    name.textContent = recording.name;
    const detail = document.createElement('span');
    const state = recording.in_progress ? 'recording' : recording.finished ? 'finished' : 'unfinished';
    detail.textContent = `${recording.frames.toLocaleString('en')} frames · ${recording.duration_s.toFixed(2)} s · ${formatBytes(recording.size)} · ${state}`
      + (recording.error ? ` · ${recording.error}` : '');
    const buttons = document.createElement('span');
    buttons.className = 'buttons';
    const replay = document.createElement('button');
    replay.type = 'button';
    replay.textContent = 'Replay';
    replay.disabled = recording.in_progress || recording.frames === 0 || Boolean(recording.error);
    replay.addEventListener('click', () => this.actions.replay(recording.name));
    const download = document.createElement('a');
    download.href = this.api.recordingUrl(recording.name);
    download.download = recording.name;
    download.textContent = 'download';
    const remove = document.createElement('button');
    remove.type = 'button';
    remove.textContent = 'Delete';
    remove.disabled = recording.in_progress;
    remove.addEventListener('click', async () => {
      try {
        await this.api.deleteRecording(recording.name);
      } catch (error) {
        this.actions.report(error.message);
      }
      await this.refresh();
    });
    buttons.append(replay, download, remove);
    item.append(name, detail, buttons);
    return item;
  }
}
