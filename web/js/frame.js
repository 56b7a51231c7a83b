// Decoding of the binary particle frames of the stream (proto/PROTOCOL.md, section 4).
//
// Pure functions of an ArrayBuffer, so the Node tests (tests/browser/frame.test.mjs) check them
// against the worked examples of the protocol byte for byte.

/** Bytes before the payload. */
export const HEADER_BYTES = 64;
/** Frame layout version this decoder knows. */
export const FRAME_VERSION = 1;
/** `encoding` byte values. */
export const ENCODING_F32 = 0;
export const ENCODING_Q16 = 1;

/** A frame the decoder refuses; `code` is the name of the Rust `FrameError` variant. */
export class FrameError extends Error {
  constructor(code, message) {
    super(message);
    this.name = 'FrameError';
    this.code = code;
  }
}

/**
 * Decodes one frame. The payload is not copied: `positions` and `values` are views into
 * `buffer`.
 *
 * @param {ArrayBuffer} buffer one binary WebSocket message
 * @returns {{step: number, time: number, count: number, encoding: 'f32'|'q16',
 *   min: number[], max: number[], channel: 'speed'|'stretch'|null, channelScale: number,
 *   positions: Float32Array|Uint16Array, values: Uint8Array|null}}
 *   `positions` holds 3 values per particle (x, y, z): metres for f32, quantised for q16
 *   (decode with `dequantize`); `values` one byte per particle of the channel (value = byte /
 *   255 * channelScale: m/s for speed, tr(c) - 3 for stretch) or null without a channel.
 */
export function decodeFrame(buffer) {
  if (buffer.byteLength < HEADER_BYTES) {
    throw new FrameError('Truncated', `frame of ${buffer.byteLength} bytes, expected at least ${HEADER_BYTES}`);
  }
  const view = new DataView(buffer);
  const bytes = new Uint8Array(buffer);
  if (bytes[0] !== 0x50 || bytes[1] !== 0x42 || bytes[2] !== 0x46 || bytes[3] !== 0x46) {
    throw new FrameError('BadMagic', 'not a PBFF frame');
  }
  const version = view.getUint16(4, true);
  if (version !== FRAME_VERSION) {
    throw new FrameError('UnsupportedVersion', `frame version ${version}, this viewer knows ${FRAME_VERSION}`);
  }
  const kind = bytes[6];
  if (kind !== 1) throw new FrameError('UnknownKind', `frame kind ${kind}`);
  const flags = bytes[7];
  if ((flags & 0xfc) !== 0) throw new FrameError('ReservedBitsSet', 'reserved flag bits set');
  if (flags === 3) throw new FrameError('TwoChannels', 'flag bits 0 and 1 are both set: a frame carries one channel');
  const encodingByte = bytes[28];
  if (encodingByte !== ENCODING_F32 && encodingByte !== ENCODING_Q16) {
    throw new FrameError('UnknownEncoding', `encoding ${encodingByte}`);
  }
  for (const offset of [29, 30, 31, 60, 61, 62, 63]) {
    if (bytes[offset] !== 0) throw new FrameError('ReservedBitsSet', `reserved byte ${offset} is not zero`);
  }
  const count = view.getUint32(24, true);
  const channel = flags === 1 ? 'speed' : flags === 2 ? 'stretch' : null;
  const perParticle = encodingByte === ENCODING_F32 ? 12 : 6;
  const expected = HEADER_BYTES + count * perParticle + (channel ? count : 0);
  if (buffer.byteLength < expected) {
    throw new FrameError('Truncated', `frame of ${buffer.byteLength} bytes, expected ${expected}`);
  }
  if (buffer.byteLength > expected) {
    throw new FrameError('TrailingBytes', `frame of ${buffer.byteLength} bytes, expected ${expected}`);
  }
  const min = [0, 1, 2].map((axis) => view.getFloat32(32 + 4 * axis, true));
  const max = [0, 1, 2].map((axis) => view.getFloat32(44 + 4 * axis, true));
  const positions = encodingByte === ENCODING_F32
    ? new Float32Array(buffer, HEADER_BYTES, 3 * count)
    : new Uint16Array(buffer, HEADER_BYTES, 3 * count);
  const values = channel
    ? new Uint8Array(buffer, HEADER_BYTES + count * perParticle, count)
    : null;
  return {
    // Steps fit a double exactly below 2^53, which no session reaches.
    step: Number(view.getBigUint64(8, true)),
    time: view.getFloat64(16, true),
    count,
    encoding: encodingByte === ENCODING_F32 ? 'f32' : 'q16',
    min,
    max,
    channel,
    channelScale: view.getFloat32(56, true),
    positions,
    values,
  };
}

/**
 * Decodes a q16 coordinate on `axis` (0, 1, 2) of a decoded frame: min + q (max - min) / 65535
 * (section 4.3). The viewer's shader does the same on the GPU; this is for tests and tools.
 */
export function dequantize(frame, q, axis) {
  return frame.min[axis] + (q * (frame.max[axis] - frame.min[axis])) / 65535;
}

/** The positions of a frame as metres, 3 per particle, whatever its encoding (a copy for q16). */
export function positionsInMetres(frame) {
  if (frame.encoding === 'f32') return frame.positions;
  const out = new Float32Array(frame.positions.length);
  for (let i = 0; i < out.length; i += 1) out[i] = dequantize(frame, frame.positions[i], i % 3);
  return out;
}
