// web/js/frame.js against the worked examples of proto/PROTOCOL.md (section 6), read from the
// document itself so the viewer's decoder and the normative text cannot drift apart, and
// against each refusal of section 4.5.
import { test } from 'node:test';
import assert from 'node:assert/strict';
import { readFileSync } from 'node:fs';
import { fileURLToPath } from 'node:url';

import { decodeFrame, dequantize, positionsInMetres } from '../../web/js/frame.js';

const protocol = readFileSync(fileURLToPath(new URL('../../proto/PROTOCOL.md', import.meta.url)), 'utf8');

/** The bytes of the `<!-- example: name -->` hex dump. */
function example(name) {
  const start = protocol.indexOf(`<!-- example: ${name} -->`);
  assert.notEqual(start, -1, `PROTOCOL.md has no example ${name}`);
  const block = protocol.slice(start).split('```')[1];
  const hex = block.split('\n').filter((line) => /^[0-9a-f]{4}:/.test(line))
    .flatMap((line) => line.slice(5).trim().split(/\s+/));
  return new Uint8Array(hex.map((byte) => parseInt(byte, 16))).buffer;
}

test('the f32 example decodes to its particles', () => {
  const frame = decodeFrame(example('f32'));
  assert.equal(frame.step, 42);
  assert.equal(frame.time, 0.672);
  assert.equal(frame.count, 2);
  assert.equal(frame.encoding, 'f32');
  assert.deepEqual(frame.min, [0.25, 0.125, -0.5]);
  assert.deepEqual(frame.max, [1.0, 1.5, 2.0]);
  assert.equal(frame.channel, null);
  assert.equal(frame.values, null);
  assert.deepEqual([...frame.positions], [0.25, 1.5, -0.5, 1.0, 0.125, 2.0]);
});

test('the q16 example decodes within the quantisation bound', () => {
  const frame = decodeFrame(example('q16'));
  assert.equal(frame.step, 7);
  assert.equal(frame.count, 2);
  assert.equal(frame.encoding, 'q16');
  assert.equal(frame.channel, 'speed');
  assert.equal(frame.channelScale, 3);
  assert.deepEqual([...frame.values], [0x40, 0xff]);
  const metres = positionsInMetres(frame);
  const expected = [0, 0.5, 1, 2, 1.5, 1];
  expected.forEach((value, i) => {
    const bound = (frame.max[i % 3] - frame.min[i % 3]) / 65535 + 1e-6;
    assert.ok(Math.abs(metres[i] - value) <= bound, `coordinate ${i}: ${metres[i]} vs ${value}`);
  });
  assert.equal(dequantize(frame, 65535, 0), 2);
  assert.ok(Math.abs((frame.values[0] / 255) * frame.channelScale - 0.75) <= 3 / 510 + 1e-6);
});

test('flag bit 1 reads the same bytes as a stretch channel', () => {
  const bytes = new Uint8Array(example('q16').slice(0));
  bytes[7] = 2;
  const frame = decodeFrame(bytes.buffer);
  assert.equal(frame.channel, 'stretch');
  assert.deepEqual([...frame.values], [0x40, 0xff]);
});

function refusedWith(code, change) {
  const bytes = new Uint8Array(example('f32').slice(0));
  const buffer = change(bytes) ?? bytes.buffer;
  assert.throws(() => decodeFrame(buffer), (error) => error.code === code);
}

test('each malformed frame is refused with its reason', () => {
  refusedWith('Truncated', (b) => b.buffer.slice(0, 63));
  refusedWith('BadMagic', (b) => { b[0] = 0x51; });
  refusedWith('UnsupportedVersion', (b) => { b[4] = 2; });
  refusedWith('UnknownKind', (b) => { b[6] = 2; });
  refusedWith('ReservedBitsSet', (b) => { b[7] = 4; });
  refusedWith('ReservedBitsSet', (b) => { b[7] = 0x81; });
  refusedWith('TwoChannels', (b) => { b[7] = 3; });
  refusedWith('UnknownEncoding', (b) => { b[28] = 2; });
  refusedWith('ReservedBitsSet', (b) => { b[30] = 1; });
  refusedWith('ReservedBitsSet', (b) => { b[63] = 1; });
  refusedWith('Truncated', (b) => b.buffer.slice(0, 87));
  refusedWith('TrailingBytes', (b) => {
    const longer = new Uint8Array(b.length + 1);
    longer.set(b);
    return longer.buffer;
  });
});
