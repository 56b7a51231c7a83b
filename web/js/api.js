// The REST API under /api/v1 (README's table; proto/openapi.json is the full document).
//
// Every failure becomes an ApiError carrying the server's JSON error body
// {"error": {"code", "message", "field"}}, so the page can show the message next to the field.

/** An error answer of the API, or a network failure (status 0). */
export class ApiError extends Error {
  constructor(status, code, message, field) {
    super(message);
    this.name = 'ApiError';
    /** HTTP status, 0 when the server could not be reached. */
    this.status = status;
    /** The server's stable snake_case code (`invalid_parameter`, ...). */
    this.code = code;
    /** The request field the error is about (`xsph`, `gravity[1]`), or null. */
    this.field = field ?? null;
  }
}

/** A client of one server (the page's own origin by default). */
export class Api {
  /**
   * @param {string} base origin and prefix, default the page's origin + "/api/v1"
   * @param {string|null} token the server's `--token`, when it has one
   */
  constructor(base = `${location.origin}/api/v1`, token = null) {
    this.base = base;
    this.token = token;
  }

  /** Sends one request; resolves to the parsed JSON body (null for 204). */
  async request(method, path, body) {
    const headers = {};
    if (body !== undefined) headers['Content-Type'] = 'application/json';
    if (this.token) headers.Authorization = `Bearer ${this.token}`;
    let response;
    try {
      response = await fetch(`${this.base}${path}`, {
        method,
        headers,
        body: body === undefined ? undefined : JSON.stringify(body),
      });
    } catch (error) {
      throw new ApiError(0, 'unreachable', `the server cannot be reached (${error.message})`);
    }
    if (response.status === 204) return null;
    const text = await response.text();
    let json = null;
    try {
      json = text ? JSON.parse(text) : null;
    } catch {
      // Not JSON: only a proxy or a very old server answers like that; keep its text.
    }
    if (!response.ok) {
      const detail = json?.error ?? {};
      throw new ApiError(
        response.status,
        detail.code ?? 'http_error',
        detail.message ?? `HTTP ${response.status}: ${text.slice(0, 200)}`,
        detail.field,
      );
    }
    return json;
  }

  listSessions() { return this.request('GET', '/sessions'); }
  getSession(id) { return this.request('GET', `/sessions/${encodeURIComponent(id)}`); }
  createSession(spec) { return this.request('POST', '/sessions', spec); }
  deleteSession(id) { return this.request('DELETE', `/sessions/${encodeURIComponent(id)}`); }
  patchParams(id, params) { return this.request('PATCH', `/sessions/${encodeURIComponent(id)}/params`, params); }
  setOptions(id, options) { return this.request('PATCH', `/sessions/${encodeURIComponent(id)}/options`, options); }
  pause(id) { return this.request('POST', `/sessions/${encodeURIComponent(id)}/pause`); }
  resume(id) { return this.request('POST', `/sessions/${encodeURIComponent(id)}/resume`); }
  step(id, count = 1) { return this.request('POST', `/sessions/${encodeURIComponent(id)}/step`, { count }); }
  reset(id, spec = {}) { return this.request('POST', `/sessions/${encodeURIComponent(id)}/reset`, spec); }
  startRecording(id, options = {}) { return this.request('POST', `/sessions/${encodeURIComponent(id)}/recording`, options); }
  stopRecording(id) { return this.request('DELETE', `/sessions/${encodeURIComponent(id)}/recording`); }
  listRecordings() { return this.request('GET', '/recordings'); }
  deleteRecording(name) { return this.request('DELETE', `/recordings/${encodeURIComponent(name)}`); }
  /** The download URL of a recording: a link cannot send a header, so the token (when the
   * server has one) goes in the query. */
  recordingUrl(name) {
    const url = new URL(`${this.base}/recordings/${encodeURIComponent(name)}`);
    if (this.token) url.searchParams.set('token', this.token);
    return url.toString();
  }
  createReplay(spec) { return this.request('POST', '/replays', spec); }
  seekReplay(id, target) { return this.request('POST', `/replays/${encodeURIComponent(id)}/seek`, target); }
  patchReplay(id, changes) { return this.request('PATCH', `/replays/${encodeURIComponent(id)}`, changes); }
  presets() { return this.request('GET', '/presets'); }
  materials() { return this.request('GET', '/materials'); }
  openapi() { return this.request('GET', '/openapi.json'); }

  /** The WebSocket URL of a session's stream (the token goes in the query: browsers cannot
   * set headers on a WebSocket). */
  streamUrl(id, { encoding = 'f32', channel = null } = {}) {
    const url = new URL(`${this.base}/sessions/${encodeURIComponent(id)}/stream`);
    url.protocol = url.protocol === 'https:' ? 'wss:' : 'ws:';
    url.searchParams.set('encoding', encoding);
    if (channel) url.searchParams.set('channel', channel);
    if (this.token) url.searchParams.set('token', this.token);
    return url.toString();
  }
}
