// The client module (/client/glovetrack.js) in a real headless Chromium,
// imported by pages of other origins, against `glovetrack serve` with an
// origin list and a token file.
//
//   GLOVETRACK_BINARY=target/release/glovetrack node --test
//
// Besides the service, this file runs three small servers of its own: the
// origin the service allows, one it does not, and a TCP relay in front of the
// service that can cut and refuse connections (a network that fails).
import { after, before, test } from 'node:test';
import assert from 'node:assert/strict';
import { spawn } from 'node:child_process';
import { randomBytes } from 'node:crypto';
import { mkdtempSync, rmSync, writeFileSync } from 'node:fs';
import { createServer as createHttpServer } from 'node:http';
import { connect, createServer as createTcpServer } from 'node:net';
import { tmpdir } from 'node:os';
import { join, resolve } from 'node:path';
import { chromium } from 'playwright-core';
import { BVHLoader } from 'three/examples/jsm/loaders/BVHLoader.js';
import { Vector3 } from 'three';

const binary = resolve(process.env.GLOVETRACK_BINARY || '../../target/release/glovetrack');
const scratch = mkdtempSync(join(tmpdir(), 'glovetrack-client-'));
// Letters, digits and `-._~+`: a token a browser may offer as a subprotocol.
const token = `t-${randomBytes(16).toString('hex')}`;

let server;
let serverLog = '';
let service;
let browser;
let allowed;
let unlisted;
let relay;
// The module as the service serves it, imported here too for the tests that
// need no browser.
let GlovetrackClient;

// Listens on a free loopback port; resolves to `http://127.0.0.1:PORT`.
function listen(node) {
  return new Promise((done, fail) => {
    node.once('error', fail);
    node.listen(0, '127.0.0.1', () => done(`http://127.0.0.1:${node.address().port}`));
  });
}

async function freePort() {
  const probe = createTcpServer();
  const url = await listen(probe);
  await new Promise((r) => probe.close(r));
  return Number(new URL(url).port);
}

// A page of another origin that imports the module from the service.
function pageServer() {
  const html = `<!doctype html><meta charset="utf-8"><link rel="icon" href="data:,"><title>client</title>
<script type="module">
  import * as glovetrack from '${service}/client/glovetrack.js';
  window.glovetrack = glovetrack;
</script>
<script>window.addEventListener('error', (e) => { window.loadError = String(e.message || e); }, true);</script>`;
  return createHttpServer((request, response) => {
    response.writeHead(request.url === '/' ? 200 : 404, { 'content-type': 'text/html; charset=utf-8' });
    response.end(request.url === '/' ? html : 'not here');
  });
}

// A TCP relay to the service: `cut()` breaks every connection it carries,
// `refuse` makes it drop new ones at once.
function relayServer(target) {
  const sockets = new Set();
  const node = createTcpServer((incoming) => {
    if (node.refuse) {
      incoming.destroy();
      return;
    }
    node.connections += 1;
    const outgoing = connect(Number(new URL(target).port), '127.0.0.1');
    for (const [a, b] of [[incoming, outgoing], [outgoing, incoming]]) {
      sockets.add(a);
      a.on('error', () => b.destroy());
      a.on('close', () => { sockets.delete(a); b.destroy(); });
      a.pipe(b);
    }
  });
  node.refuse = false;
  node.connections = 0;
  node.cut = () => { for (const s of sockets) s.destroy(); };
  return node;
}

before(async () => {
  const tokens = join(scratch, 'tokens.txt');
  writeFileSync(tokens, `# for the client tests\n${token}\n`);
  const port = await freePort();
  service = `http://127.0.0.1:${port}`;
  // The page servers listen first, so that the allowed origin is known to the service.
  allowed = { node: pageServer() };
  allowed.origin = await listen(allowed.node);
  unlisted = { node: pageServer() };
  unlisted.origin = await listen(unlisted.node);
  server = spawn(binary, ['serve', '--addr', `127.0.0.1:${port}`,
    '--allowed-origins', allowed.origin, '--token-file', tokens], { stdio: ['ignore', 'pipe', 'pipe'] });
  server.stdout.on('data', (chunk) => { serverLog += chunk; });
  server.stderr.on('data', (chunk) => { serverLog += chunk; });
  for (let attempt = 0; ; attempt++) {
    try {
      if ((await fetch(`${service}/healthz`)).ok) break;
    } catch (_) { /* not listening yet */ }
    assert.ok(attempt < 100, `the server did not start:\n${serverLog}`);
    await new Promise((r) => setTimeout(r, 100));
  }
  relay = relayServer(service);
  relay.origin = await listen(relay);
  const source = await (await fetch(`${service}/client/glovetrack.js`)).text();
  ({ GlovetrackClient } = await import(`data:text/javascript,${encodeURIComponent(source)}`));
  browser = await chromium.launchPersistentContext(join(scratch, 'profile'), {
    executablePath: process.env.CHROMIUM || '/usr/bin/chromium',
    headless: true,
    args: ['--headless', '--no-sandbox', '--disable-gpu', '--disable-quic', '--no-first-run',
      '--disable-background-networking', '--disable-component-update', '--disable-sync'],
  });
});

after(async () => {
  if (browser) await browser.close();
  for (const node of [allowed?.node, unlisted?.node, relay]) if (node) node.close();
  if (relay) relay.cut();
  if (server) server.kill('SIGTERM');
  assert.doesNotMatch(serverLog, /panicked/i, 'the server panicked');
  rmSync(scratch, { recursive: true, force: true });
});

// A page of `origin` with the module loaded (as `window.glovetrack`); it
// records console errors and uncaught exceptions.
async function openPage(origin) {
  const page = await browser.newPage();
  const problems = [];
  page.on('console', (m) => { if (m.type() === 'error') problems.push(`console: ${m.text()}`); });
  page.on('pageerror', (e) => problems.push(`exception: ${e.message}`));
  await page.goto(`${origin}/`);
  await page.waitForFunction(() => window.glovetrack || window.loadError, null, { timeout: 10_000 });
  assert.equal(await page.evaluate(() => window.loadError || null), null, 'the module loads');
  return { page, problems };
}

async function sessionCount() {
  const metrics = await (await fetch(`${service}/metrics`)).text();
  return Number(/^glovetrack_sessions (\d+)/m.exec(metrics)[1]);
}

const nodeClient = () => new GlovetrackClient({ baseUrl: service, token });

test('a page of an allowed origin streams 30 frames with the token and gets 30 webxr descriptors', async () => {
  const { page, problems } = await openPage(allowed.origin);
  const result = await page.evaluate(async ({ service, token }) => {
    const { GlovetrackClient } = window.glovetrack;
    const client = new GlovetrackClient({ baseUrl: service, token });
    const demo = await client.demoSequence();
    const session = await client.createSession({ camera: demo.camera, hand: demo.hand, glove: demo.glove });
    const descriptors = [];
    const errors = [];
    const states = [];
    let answered;
    const stream = session.stream({
      layout: 'webxr',
      onDescriptor: (d, info) => { descriptors.push({ ...d, context: info.context, roundTripMs: info.roundTripMs }); answered(); },
      onError: (e) => { errors.push(e.message); answered(); },
      onStatus: (s) => states.push(`${s.change}:${s.state}`),
    });
    const hello = await stream.ready;
    // One frame at a time: the service drops the oldest waiting frames of a
    // client that sends faster than it is served, which is not tested here.
    for (let i = 0; i < 30; i++) {
      const reply = new Promise((r) => { answered = r; });
      stream.send({ t: demo.frames[i].t, markers: demo.frames[i].markers }, i);
      await Promise.race([reply, new Promise((r) => setTimeout(r, 10_000))]);
    }
    stream.close();
    await session.delete();
    return { hello, descriptors, errors, states };
  }, { service, token });
  assert.deepEqual(result.errors, []);
  assert.equal(result.hello.type, 'hello');
  assert.equal(result.hello.layout, 'webxr');
  assert.equal(result.descriptors.length, 30);
  result.descriptors.forEach((d, i) => {
    assert.equal(d.type, 'descriptor');
    assert.equal(d.layout, 'webxr');
    assert.equal(d.frame, i);
    assert.equal(d.seq, i);
    assert.equal(d.context, i, 'each descriptor comes back with its frame');
    assert.equal(d.dropped, 0);
    assert.equal(d.joints.length, 25);
    assert.ok(Number.isFinite(d.roundTripMs) && d.roundTripMs >= 0);
  });
  assert.equal(result.descriptors[29].status, 'tracking');
  assert.deepEqual(result.states, ['state:open', 'state:closed']);
  assert.deepEqual(problems, []);
  await page.close();
});

test('without the token the API answers 401, over fetch and in the page; the stream does not open', async () => {
  const r = await fetch(`${service}/v1/sessions`, {
    method: 'POST', headers: { 'content-type': 'application/json' }, body: '{"camera": {}}',
  });
  assert.equal(r.status, 401);
  assert.equal((await fetch(`${service}/v1/demo/sequence`)).status, 401);
  const session = await nodeClient().createSession({ camera: { fx: 525, fy: 525, cx: 319.5, cy: 239.5, width: 640, height: 480 } });
  const { page } = await openPage(allowed.origin);
  const seen = await page.evaluate(async ({ service, id }) => {
    const { GlovetrackClient, GlovetrackError } = window.glovetrack;
    const outcome = async (promise) => promise.then(() => 'resolved', (e) => ({
      isGlovetrackError: e instanceof GlovetrackError, status: e.status, detail: e.detail,
    }));
    const bare = new GlovetrackClient({ baseUrl: service });
    const wrong = new GlovetrackClient({ baseUrl: service, token: 'not-the-token' });
    return {
      create: await outcome(bare.createSession({ camera: { fx: 525, fy: 525, cx: 319.5, cy: 239.5, width: 640, height: 480 } })),
      wrongToken: await outcome(wrong.session(id).info()),
      stream: await outcome(bare.session(id).stream().ready),
      wrongStream: await outcome(wrong.session(id).stream().ready),
    };
  }, { service, id: session.id });
  for (const [what, got] of Object.entries(seen)) {
    assert.equal(got.isGlovetrackError, true, what);
    assert.equal(got.status, 401, `${what}: ${got.detail}`);
  }
  // Console errors are the refused requests themselves here.
  await page.close();
  await session.delete();
});

test('a page of an origin not on the list cannot create a session, even with the token', async () => {
  const before = await sessionCount();
  const { page } = await openPage(unlisted.origin);
  const got = await page.evaluate(async ({ service, token }) => {
    const { GlovetrackClient } = window.glovetrack;
    const client = new GlovetrackClient({ baseUrl: service, token });
    try {
      await client.createSession({ camera: { fx: 525, fy: 525, cx: 319.5, cy: 239.5, width: 640, height: 480 } });
      return { created: true };
    } catch (e) {
      return { created: false, name: e.name, status: e.status, detail: e.detail };
    }
  }, { service, token });
  assert.equal(got.created, false);
  assert.equal(got.name, 'GlovetrackError');
  // The preflight is refused (403), which the page sees as a CORS failure.
  assert.ok(got.status === 403 || got.status === 0, `status ${got.status}: ${got.detail}`);
  assert.equal(await sessionCount(), before, 'no session was made');
  // The same POST without a browser's Origin, to show it is the origin refused.
  const preflight = await fetch(`${service}/v1/sessions`, {
    method: 'OPTIONS',
    headers: { origin: unlisted.origin, 'access-control-request-method': 'POST', 'access-control-request-headers': 'authorization, content-type' },
  });
  assert.equal(preflight.status, 403);
  await page.close();
});

test('a stream whose connection breaks reconnects with backoff and resumes; a deleted session ends it', async () => {
  const { page, problems } = await openPage(allowed.origin);
  // Through the relay, so the test can break the network under the stream.
  await page.evaluate(async ({ base, token }) => {
    const { GlovetrackClient } = window.glovetrack;
    const client = new GlovetrackClient({ baseUrl: base, token });
    const demo = await client.demoSequence();
    const session = await client.createSession({ camera: demo.camera, hand: demo.hand, glove: demo.glove });
    const log = { descriptors: [], statuses: [], errors: [] };
    const stream = session.stream({
      reconnect: { initialDelayMs: 100, maxDelayMs: 800 },
      onDescriptor: (d, info) => log.descriptors.push({ frame: d.frame, seq: d.seq, context: info.context }),
      onError: (e) => log.errors.push({ status: e.status, message: e.message }),
      onStatus: (s) => log.statuses.push({
        change: s.change, state: s.state, attempt: s.attempt, delayMs: s.delayMs, code: s.code, resumed: s.resumed,
        dropped: s.dropped, frames: s.hello && s.hello.frames, error: s.error && s.error.status,
      }),
    });
    await stream.ready;
    let next = 0;
    // Sends frame `next` and waits until its descriptor is in.
    const step = async () => {
      const want = log.descriptors.length + 1;
      const frame = demo.frames[next];
      stream.send({ t: frame.t, markers: frame.markers }, next);
      next += 1;
      for (let k = 0; k < 500 && log.descriptors.length < want; k++) await new Promise((r) => setTimeout(r, 10));
    };
    Object.assign(window, { demo, session, stream, log, step, sendHeld: () => { const frame = demo.frames[next]; stream.send({ t: frame.t, markers: frame.markers }, next); next += 1; } });
    for (let i = 0; i < 10; i++) await step();
  }, { base: relay.origin, token });
  assert.equal(await page.evaluate(() => log.descriptors.length), 10);

  // The network fails: the connection breaks and new ones are refused.
  relay.refuse = true;
  relay.cut();
  await page.waitForFunction(() => log.statuses.filter((s) => s.delayMs !== undefined).length >= 3, null, { timeout: 10_000 });
  // Frames sent meanwhile: the newest is kept for the next connection, the others dropped.
  await page.evaluate(() => { for (let i = 0; i < 5; i++) sendHeld(); });
  const waiting = await page.evaluate(() => ({ state: stream.state, dropped: stream.dropped }));
  assert.deepEqual(waiting, { state: 'reconnecting', dropped: 4 });
  const reports = await page.evaluate(() => log.statuses.filter((s) => s.change === 'dropped').map((s) => s.dropped));
  assert.deepEqual(reports, [0, 1, 2, 3, 4], 'each frame sent while disconnected is reported');
  await page.waitForFunction(() => log.statuses.filter((s) => s.delayMs !== undefined).length >= 5, null, { timeout: 10_000 });
  const connectionsBefore = relay.connections;
  relay.refuse = false;
  await page.waitForFunction(() => log.statuses.some((s) => s.state === 'open' && s.resumed), null, { timeout: 10_000 });
  await page.waitForFunction(() => log.descriptors.length === 11, null, { timeout: 10_000 });
  await page.evaluate(async () => { for (let i = 0; i < 5; i++) await step(); });
  const log = await page.evaluate(() => window.log);
  assert.deepEqual(log.errors, []);
  const waits = log.statuses.filter((s) => s.delayMs !== undefined);
  assert.ok(waits.every((s) => s.state === 'reconnecting' && s.change === 'state'));
  assert.equal(waits.length, log.statuses.filter((s) => s.change === 'state' && s.state === 'reconnecting').length);
  assert.equal(waits[0].code, 1006, 'a broken connection, not a close');
  const delays = waits.map((s) => s.delayMs);
  assert.deepEqual(delays.slice(0, 5), [100, 200, 400, 800, 800], 'the waits double up to the cap');
  assert.ok(delays.every((d) => d <= 800), `capped: ${delays}`);
  assert.deepEqual(waits.map((s) => s.attempt), [...Array(waits.length).keys()].map((k) => k + 1));
  const resumed = log.statuses.find((s) => s.state === 'open' && s.resumed);
  assert.equal(resumed.frames, 10, 'the tracker kept its place: hello says 10 frames tracked');
  // Frames 0-9 before, the held frame (context 14) and 5 more after: one
  // tracker, counting on.
  assert.deepEqual(log.descriptors.map((d) => d.frame), [...Array(16).keys()]);
  assert.deepEqual(log.descriptors.map((d) => d.context), [...Array(10).keys(), 14, 15, 16, 17, 18, 19]);
  assert.deepEqual(log.descriptors.slice(10).map((d) => d.seq), [10, 11, 12, 13, 14, 15],
    'seq goes on counting on the new connection (?seq=)');
  assert.ok(relay.connections > connectionsBefore);

  // Deleting the session closes the stream with 4404, and it stays closed.
  await nodeClient().session(await page.evaluate(() => session.id)).delete();
  await page.waitForFunction(() => stream.state === 'closed', null, { timeout: 5000 });
  const connectionsAtClose = relay.connections;
  await new Promise((r) => setTimeout(r, 1500));
  const end = await page.evaluate(() => ({ last: log.statuses[log.statuses.length - 1], errors: log.errors, state: stream.state }));
  assert.deepEqual({ state: end.last.state, code: end.last.code, error: end.last.error }, { state: 'closed', code: 4404, error: 404 });
  assert.equal(end.errors.length, 1);
  assert.equal(end.errors[0].status, 404);
  assert.equal(relay.connections, connectionsAtClose, 'no reconnect after the session is deleted');
  assert.equal(await page.evaluate(() => stream.send({ t: 99, markers: [] })), null, 'a closed stream sends nothing');
  assert.deepEqual(problems.filter((p) => !/WebSocket|ERR_|net::/.test(p)), []);
  await page.close();
});

// WebXR Hand Input's joints, in its order (https://www.w3.org/TR/webxr-hand-input-1/#skeleton-joints-section).
const WEBXR_JOINTS = [
  'wrist',
  'thumb-metacarpal', 'thumb-phalanx-proximal', 'thumb-phalanx-distal', 'thumb-tip',
  'index-finger-metacarpal', 'index-finger-phalanx-proximal', 'index-finger-phalanx-intermediate',
  'index-finger-phalanx-distal', 'index-finger-tip',
  'middle-finger-metacarpal', 'middle-finger-phalanx-proximal', 'middle-finger-phalanx-intermediate',
  'middle-finger-phalanx-distal', 'middle-finger-tip',
  'ring-finger-metacarpal', 'ring-finger-phalanx-proximal', 'ring-finger-phalanx-intermediate',
  'ring-finger-phalanx-distal', 'ring-finger-tip',
  'pinky-finger-metacarpal', 'pinky-finger-phalanx-proximal', 'pinky-finger-phalanx-intermediate',
  'pinky-finger-phalanx-distal', 'pinky-finger-tip',
];

const sub = (a, b) => a.map((v, i) => v - b[i]);
const dot = (a, b) => a.reduce((s, v, i) => s + v * b[i], 0);
const cross = (a, b) => [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]];
const norm = (a) => Math.hypot(...a);
const unit = (a) => a.map((v) => v / norm(a));
const xr = (p) => [p[0], -p[1], -p[2]];

// Rotation matrix (rows) of a unit quaternion [x, y, z, w].
function quaternionMatrix([x, y, z, w]) {
  return [
    [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
    [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
    [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
  ];
}

// Checks one webxr hand joint by joint; `native` is the same frame's native descriptor.
function checkWebxrHand(d, native) {
  assert.deepEqual(d.joints.map((j) => j.name), WEBXR_JOINTS);
  const at = Object.fromEntries(d.joints.map((j) => [j.name, j]));
  for (const joint of d.joints) {
    const m = joint.matrix;
    const what = `${d.frame} ${joint.name}`;
    assert.equal(m.length, 16);
    const columns = [0, 1, 2].map((c) => m.slice(4 * c, 4 * c + 3));
    // Column-major: the bottom row is 0 0 0 1, the last column the translation.
    assert.deepEqual([m[3], m[7], m[11], m[15]], [0, 0, 0, 1], what);
    for (let a = 0; a < 3; a++) {
      for (let b = 0; b < 3; b++) {
        assert.ok(Math.abs(dot(columns[a], columns[b]) - (a === b ? 1 : 0)) < 1e-9, `${what}: orthonormal`);
      }
    }
    assert.ok(Math.abs(dot(cross(columns[0], columns[1]), columns[2]) - 1) < 1e-9, `${what}: determinant 1`);
    assert.ok(norm(sub(m.slice(12, 15), joint.position)) < 1e-12, `${what}: translation = position`);
    const q = quaternionMatrix(joint.orientation);
    assert.ok(Math.abs(norm(joint.orientation) - 1) < 1e-9, `${what}: unit quaternion`);
    for (let r = 0; r < 3; r++) {
      for (let c = 0; c < 3; c++) assert.ok(Math.abs(q[r][c] - columns[c][r]) < 1e-6, `${what}: orientation = matrix`);
    }
    assert.ok(joint.radius > 0.002 && joint.radius < 0.03, `${what}: radius ${joint.radius}`);
  }
  // −Z runs along each bone toward the tip; at a tip, along the last bone.
  const fingers = [['thumb', ['metacarpal', 'phalanx-proximal', 'phalanx-distal', 'tip']]]
    .concat(['index', 'middle', 'ring', 'pinky'].map((f) => [`${f}-finger`,
      ['metacarpal', 'phalanx-proximal', 'phalanx-intermediate', 'phalanx-distal', 'tip']]));
  for (const [finger, parts] of fingers) {
    const chain = parts.map((p) => at[`${finger}-${p}`]);
    chain.forEach((joint, k) => {
      const [from, to] = k + 1 < chain.length ? [joint, chain[k + 1]] : [chain[k - 1], joint];
      const minusZ = joint.matrix.slice(8, 11).map((v) => -v);
      const along = unit(sub(to.position, from.position));
      assert.ok(norm(sub(minusZ, along)) < 1e-6, `${d.frame} ${joint.name}: −Z along the bone (off by ${norm(sub(minusZ, along))})`);
    });
  }
  // +Y out of the back of the hand: the palm's normal away from the palm.
  const wrist = at.wrist.position;
  const normal = unit(cross(sub(at['index-finger-phalanx-proximal'].position, wrist),
    sub(at['pinky-finger-phalanx-proximal'].position, wrist)));
  const back = d.handedness === 'right' ? normal.map((v) => -v) : normal;
  const up = (name) => dot(at[name].matrix.slice(4, 7), back);
  // The wrist and the metacarpals move with the palm: their +Y is close to its normal.
  for (const name of ['wrist', ...WEBXR_JOINTS.filter((n) => n.endsWith('-metacarpal') && n !== 'thumb-metacarpal')]) {
    assert.ok(up(name) > 0.9, `${d.frame} ${name}: +Y·back ${up(name)}`);
  }
  // A finger's bone turns from the palm by the flexion of the joints before
  // it, so its +Y·back is the cosine of their sum (the palm is not flat, so
  // roughly): positive while the bone is bent less than 90° from the palm,
  // negative past it (a fist), and of the wrong sign everywhere if +Y were flipped.
  const bends = [];
  for (const [finger, ours] of [['index', 'index'], ['middle', 'middle'], ['ring', 'ring'], ['pinky', 'little']]) {
    let bent = 0;
    for (const [part, joint] of [['phalanx-proximal', 'mcp'], ['phalanx-intermediate', 'pip'], ['phalanx-distal', 'dip'], ['tip', null]]) {
      if (joint) bent += native.params[`${ours}_${joint}_flexion`];
      const name = `${finger}-finger-${part}`;
      assert.ok(Math.abs(up(name) - Math.cos(bent)) < 0.1, `${d.frame} ${name}: +Y·back ${up(name)}, bent ${bent} rad`);
      if (bent < 1.4) assert.ok(up(name) > 0, `${d.frame} ${name}: +Y·back ${up(name)}`);
      bends.push(up(name));
    }
  }
  // At a hinge the next bone leaves toward −Y (the palm side) by exactly the
  // joint's flexion: the thumb's too, whose nail faces sideways from the palm.
  const hinges = [['thumb-metacarpal', 'thumb-phalanx-proximal', 'thumb-phalanx-distal', 'thumb_mcp'],
    ['thumb-phalanx-proximal', 'thumb-phalanx-distal', 'thumb-tip', 'thumb_ip']];
  for (const [finger, ours] of [['index', 'index'], ['middle', 'middle'], ['ring', 'ring'], ['pinky', 'little']]) {
    const f = (part) => `${finger}-finger-${part}`;
    hinges.push([f('phalanx-proximal'), f('phalanx-intermediate'), f('phalanx-distal'), `${ours}_pip`]);
    hinges.push([f('phalanx-intermediate'), f('phalanx-distal'), f('tip'), `${ours}_dip`]);
  }
  for (const [bone, joint, next, angle] of hinges) {
    const leaving = dot(unit(sub(at[next].position, at[joint].position)), at[bone].matrix.slice(4, 7));
    const expected = -Math.sin(native.params[`${angle}_flexion`]);
    assert.ok(Math.abs(leaving - expected) < 1e-6, `${d.frame} ${joint}: the next bone leaves at ${leaving} along +Y, not ${expected}`);
  }
  // The same joints as the native descriptor, in the camera's XR frame; the
  // finger metacarpals 0.3 of the way from the wrist to the MCP.
  const nativeOf = ['wrist', 'thumb_cmc', 'thumb_mcp', 'thumb_ip', 'thumb_tip'];
  for (const f of ['index', 'middle', 'ring', 'little']) nativeOf.push(null, `${f}_mcp`, `${f}_pip`, `${f}_dip`, `${f}_tip`);
  const NATIVE = ['wrist', 'thumb_cmc', 'thumb_mcp', 'thumb_ip', 'thumb_tip',
    ...['index', 'middle', 'ring', 'little'].flatMap((f) => ['mcp', 'pip', 'dip', 'tip'].map((j) => `${f}_${j}`))];
  nativeOf.forEach((name, i) => {
    const joint = d.joints[i];
    const expected = name
      ? xr(native.joints[NATIVE.indexOf(name)])
      : (() => {
        const mcp = xr(native.joints[NATIVE.indexOf(nativeOf[i + 1])]);
        const w = xr(native.joints[0]);
        return w.map((v, k) => v + 0.3 * (mcp[k] - v));
      })();
    assert.ok(norm(sub(joint.position, expected)) < 1e-9, `${d.frame} ${joint.name} at the native joint`);
  });
  return { bends };
}

test('webxr joints, joint by joint: WebXR order, proper matrices, −Z along the bones, +Y out of the back', async () => {
  const { page, problems } = await openPage(allowed.origin);
  const hands = await page.evaluate(async ({ service, token }) => {
    const { GlovetrackClient } = window.glovetrack;
    const client = new GlovetrackClient({ baseUrl: service, token });
    const demo = await client.demoSequence();
    const out = [];
    // The demo's right hand, and its mirror image as a left hand seen by the
    // same camera (markers flipped about the image centre).
    for (const handedness of ['right', 'left']) {
      const session = await client.createSession({
        camera: demo.camera, hand: { ...demo.hand, handedness }, glove: demo.glove, layout: 'webxr',
      });
      const flip = (m) => (handedness === 'left' ? { ...m, x: 2 * demo.camera.cx - m.x } : m);
      for (let i = 0; i < 90; i++) {
        const frame = demo.frames[i];
        const d = await session.postFrame({ t: frame.t, markers: frame.markers.map(flip) });
        // Every 15th frame once tracked, with the native descriptor of the same frame.
        if (d.status === 'tracking' && i % 15 === 0) out.push({ d, native: (await session.info()).last_descriptor });
      }
      await session.delete();
    }
    return out;
  }, { service, token });
  assert.ok(hands.filter((h) => h.d.handedness === 'right').length >= 4, 'right hands tracked');
  assert.ok(hands.filter((h) => h.d.handedness === 'left').length >= 4, 'left hands tracked');
  const bends = [];
  for (const { d, native } of hands) {
    assert.equal(d.layout, 'webxr');
    assert.equal(native.frame, d.frame);
    bends.push(...checkWebxrHand(d, native).bends);
  }
  // Open hands and fists among them, so both signs are checked.
  assert.ok(Math.max(...bends) > 0.9 && Math.min(...bends) < -0.5, `+Y·back from ${Math.min(...bends)} to ${Math.max(...bends)}`);
  assert.deepEqual(problems, []);
  await page.close();
});

test('a job\'s BVH, read by three.js\'s BVHLoader and posed by its bones, gives the native joints back to 1 mm', async (t) => {
  const client = nodeClient();
  const demo = await client.demoSequence();
  const job = await client.uploadSequence({ ...demo, frames: demo.frames.slice(0, 120) });
  await client.waitForJob(job, { intervalMs: 100 });
  const native = await client.jobDescriptors(job);
  const text = await client.jobDescriptors(job, { layout: 'bvh' });
  assert.equal(typeof text, 'string');
  assert.equal(native.length, 120);

  const { skeleton, clip } = new BVHLoader().parse(text);
  const root = skeleton.bones[0];
  assert.equal(root.name, 'wrist');
  const byName = new Map(skeleton.bones.filter((b) => b.name !== 'ENDSITE').map((b) => [b.name, b]));
  // A tip is the End Site under the finger's last joint.
  const endSite = (name) => byName.get(name).children.find((c) => c.name === 'ENDSITE');
  const NATIVE = ['wrist', 'thumb_cmc', 'thumb_mcp', 'thumb_ip', 'thumb_tip',
    ...['index', 'middle', 'ring', 'little'].flatMap((f) => ['mcp', 'pip', 'dip', 'tip'].map((j) => `${f}_${j}`))];
  const points = NATIVE.map((name) => (name.endsWith('_tip') ? endSite(name.replace('tip', name.startsWith('thumb') ? 'ip' : 'dip')) : byName.get(name)));
  assert.ok(points.every(Boolean), 'every joint is in the hierarchy');
  assert.equal(byName.size, 16);

  const tracks = clip.tracks.map((track) => {
    const [name, property] = track.name.split('.');
    return { bone: byName.get(name), property, values: track.values, times: track.times };
  });
  assert.ok(tracks.every((t) => t.times.length === native.length), 'one key per frame');
  const frameTime = tracks[0].times[1];
  assert.ok(Math.abs(frameTime - (demo.frames[1].t - demo.frames[0].t)) < 1e-4, `frame time ${frameTime}`);
  let worst = 0;
  const p = new Vector3();
  native.forEach((d, i) => {
    for (const { bone, property, values } of tracks) {
      if (property === 'position') bone.position.fromArray(values, 3 * i);
      else bone.quaternion.fromArray(values, 4 * i);
    }
    root.updateMatrixWorld(true);
    points.forEach((bone, j) => {
      bone.getWorldPosition(p);
      const off = norm(sub(p.toArray(), xr(d.joints[j])));
      assert.ok(off < 1e-3, `frame ${i} ${NATIVE[j]}: ${(off * 1000).toFixed(3)} mm off`);
      worst = Math.max(worst, off);
    });
  });
  // The motion is not trivial: the hand moves and the fingers bend.
  const spread = norm(sub(native[0].joints[8], native[119].joints[8]));
  assert.ok(spread > 0.01, `the index tip moved ${spread} m`);
  t.diagnostic(`BVH forward kinematics: worst joint ${(worst * 1000).toFixed(4)} mm off over ${native.length} frames`);
});

test('sendLandmarks takes a HandLandmarker result object as MediaPipe returns it', async () => {
  const { page, problems } = await openPage(allowed.origin);
  const got = await page.evaluate(async ({ service, token }) => {
    const { GlovetrackClient } = window.glovetrack;
    const client = new GlovetrackClient({ baseUrl: service, token });
    const demo = await client.demoSequence();
    const { camera } = demo;
    const session = await client.createSession({ camera, hand: demo.hand });
    const answers = [];
    let answered;
    const stream = session.stream({
      layout: 'mediapipe',
      onDescriptor: (d) => { answers.push({ status: d.status, wrist: d.landmarks[0] }); answered(); },
      onError: (e) => { answers.push({ error: e.detail }); answered(); },
    });
    await stream.ready;
    const NATIVE = ['wrist', 'thumb_cmc', 'thumb_mcp', 'thumb_ip', 'thumb_tip',
      ...['index', 'middle', 'ring', 'little'].flatMap((f) => ['mcp', 'pip', 'dip', 'tip'].map((j) => `${f}_${j}`))];
    for (let i = 0; i < 30; i++) {
      // The demo's truth projected, shaped as tasks-vision's result: both
      // `handedness` and its old name, visibility, world landmarks.
      const frame = demo.frames[i];
      const hand = frame.truth.joints.map(([x, y, z]) => ({
        x: (camera.fx * x / z + camera.cx) / camera.width, y: (camera.fy * y / z + camera.cy) / camera.height, z: 0, visibility: 0,
      }));
      const categories = [[{ score: 0.98, index: 0, categoryName: 'Left', displayName: '' }]];
      const result = { landmarks: [hand], worldLandmarks: [hand.map(() => ({ x: 0, y: 0, z: 0, visibility: 0 }))], handedness: categories, handednesses: categories };
      const reply = new Promise((r) => { answered = r; });
      stream.sendLandmarks(frame.t, result);
      await reply;
      answers[answers.length - 1].expected = hand[NATIVE.indexOf('wrist')];
    }
    stream.close();
    await session.delete();
    return answers;
  }, { service, token });
  assert.deepEqual(got.filter((a) => a.error), []);
  assert.equal(got.length, 30);
  assert.equal(got[29].status, 'tracking');
  const last = got[29];
  assert.ok(Math.hypot(last.wrist.x - last.expected.x, last.wrist.y - last.expected.y) < 0.01, 'the wrist lands where its landmark was');
  assert.deepEqual(problems, []);
  await page.close();
});

test('the service\'s own page takes the token from its fragment and plays the demo', async () => {
  const page = await browser.newPage();
  const problems = [];
  page.on('pageerror', (e) => problems.push(`exception: ${e.message}`));
  await page.goto(`${service}/?demo=1#token=${token}`);
  await page.waitForFunction(
    () => Number(document.querySelector('#frames').textContent) >= 30,
    null,
    { timeout: 30_000 },
  );
  assert.deepEqual(problems, []);
  await page.close();
  // Without it the page says why instead of tracking.
  const bare = await browser.newPage();
  await bare.goto(`${service}/?demo=1`);
  await bare.waitForFunction(() => /token|401/i.test(document.body.innerText), null, { timeout: 15_000 });
  assert.equal(await bare.evaluate(() => Number(document.querySelector('#frames').textContent)), 0);
  await bare.close();
});
