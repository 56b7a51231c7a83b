// One session's WebSocket stream (proto/PROTOCOL.md): hello, binary frames, text messages.
// Reconnects by itself with exponential backoff until it is closed or the session is gone.

import { decodeFrame } from './frame.js';

/** Backoff between reconnection attempts, ms: doubles from the first to the last. */
const BACKOFF_FIRST_MS = 250;
const BACKOFF_LAST_MS = 8000;
/**
 * A connection without its hello this long after it was opened is dropped and tried again,
 * and a check that the session still exists without an answer this long counts as "it may":
 * a request that never completes (a connection the browser or the network holds) must not
 * leave the viewer waiting for good. The server sends hello as soon as it upgrades.
 */
const HELLO_WITHIN_MS = 10000;
const EXISTS_WITHIN_MS = 5000;

/**
 * A stream that keeps itself connected.
 *
 * Callbacks (all optional): onHello(hello), onFrame(frame), onMessage(message) for every text
 * message after hello, onStatus({state, detail}) where state is 'connecting', 'open',
 * 'retrying' or 'closed', and onGone(reason) when the session no longer exists (no retry).
 */
export class SessionStream {
  /**
   * @param {() => string} urlFor builds the WebSocket URL (called at every attempt, so a
   *   changed encoding or token applies at the next connect)
   * @param {() => Promise<boolean>} exists whether the session still exists (asked after a
   *   failed connection, to stop retrying a deleted session)
   */
  constructor(urlFor, exists, callbacks = {}) {
    this.urlFor = urlFor;
    this.exists = exists;
    this.callbacks = callbacks;
    this.socket = null;
    this.closed = false;
    this.attempt = 0;
    this.timer = null;
    this.helloTimer = null;
    /** Frames received on this stream (all connections), and decode failures. */
    this.framesReceived = 0;
    this.badFrames = 0;
    /** Binary frames received on the current connection, and the count last acknowledged. */
    this.connectionFrames = 0;
    this.ackedFrames = 0;
    /** Acknowledgements sent (all connections). */
    this.acksSent = 0;
    this.connect();
  }

  status(state, detail = '') {
    this.callbacks.onStatus?.({ state, detail });
  }

  connect() {
    if (this.closed) return;
    this.status(this.attempt === 0 ? 'connecting' : 'retrying', `attempt ${this.attempt + 1}`);
    const socket = new WebSocket(this.urlFor(), 'pbf.v1');
    socket.binaryType = 'arraybuffer';
    this.socket = socket;
    this.connectionFrames = 0;
    this.ackedFrames = 0;
    let helloSeen = false;
    clearTimeout(this.helloTimer);
    this.helloTimer = setTimeout(() => {
      if (helloSeen || this.socket !== socket || this.closed) return;
      this.socket = null;
      socket.close();
      this.retry(`no hello within ${HELLO_WITHIN_MS / 1000} s`);
    }, HELLO_WITHIN_MS);
    socket.onmessage = (event) => {
      // A connection this stream has let go of (a reconnect, a close) has nothing to say.
      if (this.socket !== socket || this.closed) return;
      if (typeof event.data === 'string') {
        let message;
        try {
          message = JSON.parse(event.data);
        } catch {
          return; // Not JSON: nothing a v1 server sends; ignore it.
        }
        if (message.type === 'hello') {
          helloSeen = true;
          clearTimeout(this.helloTimer);
          this.attempt = 0;
          this.status('open');
          this.callbacks.onHello?.(message);
        } else {
          this.callbacks.onMessage?.(message);
        }
        return;
      }
      if (!helloSeen) return;
      // Taken, whether it decodes or not: the server counts what it sent.
      this.connectionFrames += 1;
      let frame;
      try {
        frame = decodeFrame(event.data);
      } catch (error) {
        this.badFrames += 1;
        console.warn(`frame refused: ${error.message}`);
        return;
      }
      this.framesReceived += 1;
      this.callbacks.onFrame?.(frame);
    };
    socket.onclose = (event) => {
      if (this.socket !== socket || this.closed) return;
      this.socket = null;
      this.retry(event.reason || `closed (${event.code})`);
    };
    // An error is always followed by a close; the close handler decides.
    socket.onerror = () => {};
  }

  async retry(reason) {
    let exists = true;
    // A server going away (close code 1001, "server shutting down") may already have dropped
    // its sessions while it still answers HTTP: that is no reason to give up on the session,
    // which a restarted server may have again (the demo does).
    if (!/shutting down/.test(reason)) {
      try {
        const unanswered = new Promise((resolve) => { setTimeout(() => resolve(true), EXISTS_WITHIN_MS); });
        exists = await Promise.race([this.exists(), unanswered]);
      } catch {
        // The server is unreachable: keep trying, it may be restarting.
      }
    }
    if (this.closed) return;
    if (!exists) {
      this.closed = true;
      this.status('closed', reason);
      this.callbacks.onGone?.(reason);
      return;
    }
    const delay = Math.min(BACKOFF_FIRST_MS * 2 ** this.attempt, BACKOFF_LAST_MS);
    this.attempt += 1;
    this.status('retrying', `${reason}; again in ${(delay / 1000).toFixed(1)} s`);
    this.timer = setTimeout(() => this.connect(), delay);
  }

  /**
   * Says that the frames received on this connection are taken (the last drawn), so that
   * the server, which then paces this viewer, sends the next one (PROTOCOL.md, section 2).
   * Nothing is sent when no frame came since the last acknowledgement.
   */
  ack() {
    const socket = this.socket;
    if (!socket || socket.readyState !== WebSocket.OPEN) return;
    if (this.connectionFrames === this.ackedFrames) return;
    this.ackedFrames = this.connectionFrames;
    this.acksSent += 1;
    socket.send(JSON.stringify({ type: 'ack', frames: this.connectionFrames }));
  }

  /** Drops this connection and opens a new one now (a changed encoding, say). */
  reconnect() {
    if (this.closed) return;
    clearTimeout(this.timer);
    const old = this.socket;
    this.socket = null;
    old?.close(1000, 'reconnecting');
    this.attempt = 0;
    this.connect();
  }

  /** Closes for good. */
  close() {
    this.closed = true;
    clearTimeout(this.timer);
    clearTimeout(this.helloTimer);
    this.socket?.close(1000, 'viewer closed');
    this.socket = null;
    this.status('closed');
  }
}
