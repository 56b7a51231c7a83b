// The Foxglove endpoint (`GET /api/v1/foxglove`) against an independent client: the npm
// package @foxglove/ws-protocol's FoxgloveClient over the `ws` package, and protobufjs
// decoding the point clouds through the FileDescriptorSet the server advertises. A real
// server (the release binary) on 127.0.0.1 port 0, with a token.
import { test, before, after } from 'node:test';
import assert from 'node:assert/strict';

import wsProtocol from '@foxglove/ws-protocol';
import protobuf from 'protobufjs';
import descriptor from 'protobufjs/ext/descriptor/index.js';
import WebSocket from 'ws';

import { startServer, stopServer } from './harness.mjs';

// A CommonJS package: its exports come as one object.
const { FoxgloveClient } = wsProtocol;

const TOKEN = 'fox-secret';
let server = null;
let base = '';

before(async () => {
  server = await startServer(['--bind', '127.0.0.1:0', '--no-demo', '--token', TOKEN, '--max-sessions', '4']);
  base = server.url;
});

after(async () => {
  await stopServer(server?.child);
});

async function api(method, path, body) {
  const response = await fetch(`${base}/api/v1${path}`, {
    method,
    headers: { authorization: `Bearer ${TOKEN}`, ...(body ? { 'content-type': 'application/json' } : {}) },
    body: body ? JSON.stringify(body) : undefined,
  });
  const text = await response.text();
  return { status: response.status, body: text ? JSON.parse(text) : null };
}

function wsUrl(query = `?token=${TOKEN}`) {
  return `${base.replace('http:', 'ws:')}/api/v1/foxglove${query}`;
}

/** A FoxgloveClient that records everything it is told. */
function connect(subprotocol = FoxgloveClient.SUPPORTED_SUBPROTOCOL) {
  const ws = new WebSocket(wsUrl(), [subprotocol]);
  const client = new FoxgloveClient({ ws });
  const seen = { serverInfo: null, channels: new Map(), unadvertised: [], statuses: [], values: [], messages: [] };
  client.on('serverInfo', (info) => { seen.serverInfo = info; });
  client.on('advertise', (channels) => channels.forEach((c) => seen.channels.set(c.id, c)));
  client.on('unadvertise', (ids) => { seen.unadvertised.push(...ids); ids.forEach((id) => seen.channels.delete(id)); });
  client.on('status', (status) => seen.statuses.push(status));
  client.on('parameterValues', (values) => seen.values.push(values));
  client.on('message', (message) => seen.messages.push(message));
  return { ws, client, seen };
}

/** Waits until `predicate()` is true, at most `ms`. */
async function until(predicate, what, ms = 15000) {
  const deadline = Date.now() + ms;
  while (!predicate()) {
    if (Date.now() > deadline) throw new Error(`timed out waiting for ${what}`);
    await new Promise((resolve) => setTimeout(resolve, 20));
  }
}

function channelOf(seen, topic) {
  return [...seen.channels.values()].find((c) => c.topic === topic);
}

/** The PointCloud type from the advertised schema (a base64 FileDescriptorSet). */
function pointCloudType(channel) {
  const set = descriptor.FileDescriptorSet.decode(Buffer.from(channel.schema, 'base64'));
  return protobuf.Root.fromDescriptor(set).lookupType(channel.schemaName);
}

test('without the token the endpoint refuses the connection', async () => {
  const ws = new WebSocket(wsUrl(''), [FoxgloveClient.SUPPORTED_SUBPROTOCOL]);
  const status = await new Promise((resolve) => {
    ws.on('unexpected-response', (_request, response) => resolve(response.statusCode));
    ws.on('open', () => resolve('open'));
    ws.on('error', () => {});
  });
  assert.equal(status, 401);
  // Without a Foxglove subprotocol: 422, naming the header.
  const bare = new WebSocket(wsUrl());
  const [code, body] = await new Promise((resolve) => {
    bare.on('unexpected-response', (_request, response) => {
      let text = '';
      response.on('data', (chunk) => { text += chunk; });
      response.on('end', () => resolve([response.statusCode, JSON.parse(text)]));
    });
    bare.on('open', () => resolve(['open', null]));
    bare.on('error', () => {});
  });
  assert.equal(code, 422);
  assert.equal(body.error.field, 'Sec-WebSocket-Protocol');
});

/** The session's container, from the hello of its pbf.v1 stream. */
async function containerOf(id) {
  const ws = new WebSocket(`${base.replace('http:', 'ws:')}/api/v1/sessions/${id}/stream?token=${TOKEN}`, ['pbf.v1']);
  const hello = await new Promise((resolve, reject) => {
    ws.on('message', (data, binary) => { if (!binary) resolve(JSON.parse(data.toString())); });
    ws.on('error', reject);
  });
  ws.close();
  return hello.container;
}

test('channels, point clouds, stats, parameters and sessions that come and go', { timeout: 90000 }, async () => {
  const created = await api('POST', '/sessions', { scene: 'report2018', pace: 'realtime' });
  assert.equal(created.status, 201, JSON.stringify(created.body));
  const id = created.body.id;
  const { ws, client, seen } = connect();
  try {
    // serverInfo, then the session's two channels.
    await until(() => seen.serverInfo && channelOf(seen, `/sessions/${id}/stats`), 'serverInfo and the channels');
    assert.equal(ws.protocol, 'foxglove.websocket.v1');
    assert.match(seen.serverInfo.name, /^pbf-server /);
    assert.deepEqual([...seen.serverInfo.capabilities].sort(), ['parameters', 'parametersSubscribe']);
    const particles = channelOf(seen, `/sessions/${id}/particles`);
    assert.equal(particles.encoding, 'protobuf');
    assert.equal(particles.schemaName, 'foxglove.PointCloud');
    const stats = channelOf(seen, `/sessions/${id}/stats`);
    assert.equal(stats.encoding, 'json');

    // Point clouds decoded against the advertised schema: 512 points of x, y, z, speed.
    const PointCloud = pointCloudType(particles);
    const cloudSub = client.subscribe(particles.id);
    const statsSub = client.subscribe(stats.id);
    await until(() => seen.messages.filter((m) => m.subscriptionId === cloudSub).length >= 3, 'three clouds');
    const clouds = seen.messages.filter((m) => m.subscriptionId === cloudSub);
    const message = clouds.at(-1);
    const cloud = PointCloud.decode(new Uint8Array(message.data.buffer, message.data.byteOffset, message.data.byteLength));
    // protobufjs names fields as the descriptor does (snake_case) or in camelCase, by version.
    const field = (snake, camel) => cloud[snake] ?? cloud[camel];
    assert.equal(field('frame_id', 'frameId'), 'world');
    assert.deepEqual(cloud.fields.map((f) => f.name), ['x', 'y', 'z', 'speed']);
    assert.equal(field('point_stride', 'pointStride'), 16);
    assert.equal(cloud.data.length, 512 * 16);
    const view = new DataView(cloud.data.buffer, cloud.data.byteOffset, cloud.data.byteLength);
    const session = (await api('GET', `/sessions/${id}`)).body;
    const container = await containerOf(id);
    const [lo, hi] = [container.min, container.max];
    for (let i = 0; i < 512; i += 1) {
      for (let axis = 0; axis < 3; axis += 1) {
        const v = view.getFloat32(16 * i + 4 * axis, true);
        // Inside the walls and above the floor (report2018's block starts above the open top).
        const below = axis === 1 ? Infinity : hi[axis] + 1e-3;
        assert.ok(v >= lo[axis] - 1e-3 && v <= below, `point ${i} axis ${axis}: ${v}`);
      }
    }
    // The message's timestamp is the cloud's own, the simulated time.
    const stamp = BigInt(String(cloud.timestamp.seconds)) * 1000000000n + BigInt(String(cloud.timestamp.nanos));
    assert.equal(message.timestamp, stamp);
    await until(() => seen.messages.some((m) => m.subscriptionId === statsSub), 'stats');
    const statsMessage = seen.messages.find((m) => m.subscriptionId === statsSub);
    const step = JSON.parse(Buffer.from(statsMessage.data.buffer, statsMessage.data.byteOffset, statsMessage.data.byteLength).toString());
    assert.equal(step.particles, 512);
    assert.ok(Number.isInteger(step.step));

    // Unsubscribed: no more clouds.
    client.unsubscribe(cloudSub);
    client.unsubscribe(statsSub);
    await new Promise((resolve) => setTimeout(resolve, 300));
    const count = seen.messages.length;
    await new Promise((resolve) => setTimeout(resolve, 500));
    assert.equal(seen.messages.length, count, 'messages after unsubscribing');

    // getParameters: the session's parameters by name, with the request's id.
    client.getParameters([`${id}.viscosity`, `${id}.iterations`, `${id}.gravity`], 'get-1');
    await until(() => seen.values.some((v) => v.id === 'get-1'), 'parameterValues get-1');
    const got = seen.values.find((v) => v.id === 'get-1').parameters;
    const byName = Object.fromEntries(got.map((p) => [p.name, p]));
    assert.equal(byName[`${id}.iterations`].value, session.params.iterations);
    assert.equal(byName[`${id}.gravity`].type, 'float64_array');

    // setParameters: applied (GET shows it) and answered; subscribers hear of it.
    client.subscribeParameterUpdates([]);
    client.setParameters([{ name: `${id}.viscosity`, value: 2.5 }], 'set-1');
    await until(() => seen.values.some((v) => v.id === 'set-1'), 'parameterValues set-1');
    assert.deepEqual(seen.values.find((v) => v.id === 'set-1').parameters.map((p) => [p.name, p.value]), [[`${id}.viscosity`, 2.5]]);
    assert.equal((await api('GET', `/sessions/${id}`)).body.params.viscosity, 2.5);
    // A change made elsewhere (REST) reaches the subscriber.
    const patched = await api('PATCH', `/sessions/${id}/params`, { iterations: 7 });
    assert.equal(patched.status, 200);
    await until(() => seen.values.some((v) => !v.id && v.parameters.some((p) => p.name === `${id}.iterations` && p.value === 7)), 'the REST change as an update');

    // A refused value: an error status that names the field and its range; nothing changes.
    client.setParameters([{ name: `${id}.iterations`, value: 0 }], 'set-2');
    await until(() => seen.statuses.some((s) => s.level === 2 && s.message.includes('iterations')), 'the refusal');
    const refusal = seen.statuses.find((s) => s.level === 2 && s.message.includes('iterations'));
    assert.match(refusal.message, /\[1, 100\]/);
    assert.equal((await api('GET', `/sessions/${id}`)).body.params.iterations, 7);
    client.setParameters([{ name: 'nodot', value: 1 }]);
    await until(() => seen.statuses.some((s) => s.level === 2 && s.message.includes('{session}.{field}')), 'a name without a session');

    // A new session's channels are advertised; deleted, unadvertised.
    const second = await api('POST', '/sessions', { scene: 'report2018', pace: 'realtime' });
    assert.equal(second.status, 201);
    const sid = second.body.id;
    await until(() => channelOf(seen, `/sessions/${sid}/particles`), 'the new session advertised');
    const secondIds = [`/sessions/${sid}/particles`, `/sessions/${sid}/stats`].map((t) => channelOf(seen, t).id);
    const deleted = await api('DELETE', `/sessions/${sid}`);
    assert.equal(deleted.status, 204);
    await until(() => secondIds.every((c) => seen.unadvertised.includes(c)), 'the deleted session unadvertised');
    assert.ok(channelOf(seen, `/sessions/${id}/particles`), 'the first session stays');
  } finally {
    client.close();
    await api('DELETE', `/sessions/${id}`);
  }
});

test('today\'s subprotocol, foxglove.sdk.v1, is answered too', async () => {
  const created = await api('POST', '/sessions', { scene: 'report2018', pace: 'realtime' });
  const { ws, client, seen } = connect('foxglove.sdk.v1');
  try {
    await until(() => seen.serverInfo && seen.channels.size >= 2, 'serverInfo and channels');
    assert.equal(ws.protocol, 'foxglove.sdk.v1');
  } finally {
    client.close();
    await api('DELETE', `/sessions/${created.body.id}`);
  }
});
