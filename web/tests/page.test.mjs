// The page at / in a real headless Chromium, against `glovetrack serve`.
//
//   GLOVETRACK_BINARY=target/release/glovetrack npm test
//
// Chromium is Debian's (/usr/bin/chromium, or $CHROMIUM), driven by
// playwright-core; nothing is downloaded. Screenshots go to
// $SCREENSHOT_DIR (default: a temporary folder, printed).
import { after, before, test } from 'node:test';
import assert from 'node:assert/strict';
import { execFileSync, spawn } from 'node:child_process';
import { mkdirSync, mkdtempSync, readFileSync, readdirSync, rmSync, writeFileSync } from 'node:fs';
import { createServer } from 'node:net';
import { tmpdir } from 'node:os';
import { join, resolve } from 'node:path';
import { chromium } from 'playwright-core';

const binary = resolve(process.env.GLOVETRACK_BINARY || '../../target/release/glovetrack');
const scratch = mkdtempSync(join(tmpdir(), 'glovetrack-browser-'));
const shots = process.env.SCREENSHOT_DIR || join(scratch, 'screenshots');
mkdirSync(shots, { recursive: true });

let server;
let serverLog = '';
let base;
let browser;

function freePort() {
  return new Promise((done, fail) => {
    const probe = createServer();
    probe.once('error', fail);
    probe.listen(0, '127.0.0.1', () => {
      const { port } = probe.address();
      probe.close(() => done(port));
    });
  });
}

before(async () => {
  const port = await freePort();
  base = `http://127.0.0.1:${port}`;
  server = spawn(binary, ['serve', '--addr', `127.0.0.1:${port}`], { stdio: ['ignore', 'pipe', 'pipe'] });
  server.stdout.on('data', (chunk) => { serverLog += chunk; });
  server.stderr.on('data', (chunk) => { serverLog += chunk; });
  for (let attempt = 0; ; attempt++) {
    try {
      if ((await fetch(`${base}/healthz`)).ok) break;
    } catch (_) { /* not listening yet */ }
    assert.ok(attempt < 100, `the server did not start:\n${serverLog}`);
    await new Promise((r) => setTimeout(r, 100));
  }
  browser = await chromium.launchPersistentContext(join(scratch, 'profile'), {
    executablePath: process.env.CHROMIUM || '/usr/bin/chromium',
    headless: true,
    viewport: { width: 1280, height: 800 },
    args: ['--headless', '--no-sandbox', '--disable-gpu', '--disable-quic', '--no-first-run',
      '--disable-background-networking', '--disable-component-update', '--disable-sync',
      // A synthetic camera that needs no permission prompt, for the webcam test.
      '--use-fake-device-for-media-stream', '--use-fake-ui-for-media-stream'],
  });
});

after(async () => {
  if (browser) await browser.close();
  if (server) server.kill('SIGTERM');
  assert.doesNotMatch(serverLog, /panicked/i, 'the server panicked');
  if (!process.env.SCREENSHOT_DIR) console.log(`screenshots: ${shots}`);
  rmSync(join(scratch, 'profile'), { recursive: true, force: true });
});

// A page that records console errors, failed requests and uncaught exceptions.
async function openPage(path) {
  const page = await browser.newPage();
  const problems = [];
  page.on('console', (m) => { if (m.type() === 'error') problems.push(`console: ${m.text()}`); });
  page.on('pageerror', (e) => problems.push(`exception: ${e.message}`));
  page.on('requestfailed', (r) => problems.push(`request failed: ${r.url()} ${r.failure()?.errorText}`));
  page.on('request', (r) => {
    if (!r.url().startsWith(base) && !/^(data|blob):/.test(r.url())) problems.push(`foreign request: ${r.url()}`);
  });
  await page.goto(`${base}${path}`);
  return { page, problems };
}

const text = (page, selector) => page.locator(selector).textContent();

// Sessions the service holds now, from /metrics.
async function sessionCount() {
  const metrics = await (await fetch(`${base}/metrics`)).text();
  return Number(/^glovetrack_sessions (\d+)/m.exec(metrics)[1]);
}

// Spread of an image's pixels, computed by the browser's own PNG decoder on a
// blank page: `deviation` of luminance, and the share of strongly coloured
// pixels (bones and joints; the empty page is greys and one blue).
async function pixelSpread(png) {
  const probe = await browser.newPage();
  try {
    return await probe.evaluate(async (encoded) => {
      const picture = new Image();
      picture.src = `data:image/png;base64,${encoded}`;
      await picture.decode();
      const canvas = new OffscreenCanvas(picture.width, picture.height);
      const context = canvas.getContext('2d');
      context.drawImage(picture, 0, 0);
      const { data } = context.getImageData(0, 0, picture.width, picture.height);
      let sum = 0, squares = 0, coloured = 0;
      const n = data.length / 4;
      for (let i = 0; i < data.length; i += 4) {
        const [r, g, b] = [data[i], data[i + 1], data[i + 2]];
        const y = 0.299 * r + 0.587 * g + 0.114 * b;
        sum += y;
        squares += y * y;
        if (Math.max(r, g, b) - Math.min(r, g, b) > 90 && Math.max(r, g, b) > 150) coloured += 1;
      }
      const mean = sum / n;
      return { deviation: Math.sqrt(squares / n - mean * mean), coloured: coloured / n };
    }, png.toString('base64'));
  } finally {
    await probe.close();
  }
}

test('the demo streams through a session until the hand is tracked and drawn', async (t) => {
  const { page, problems } = await openPage('/');
  const empty = await pixelSpread(await page.locator('#view3d').screenshot());
  await page.goto(`${base}/?demo=1`);
  await page.waitForFunction(
    () => Number(document.querySelector('#frames').textContent) >= 60
      && document.querySelector('#status').textContent === 'tracking',
    null, { timeout: 30_000 });
  // Read the panel before screenshots stall the page.
  const panel = await page.evaluate(() => Object.fromEntries(['frames', 'fps', 'latency', 'rms', 'truth-error']
    .map((id) => [id, document.getElementById(id).textContent])));
  const rms = Number(panel.rms);
  assert.ok(rms >= 0 && rms < 3, `RMS ${panel.rms} px`);
  assert.match(panel.latency, /^\d+(\.\d)?$/, 'a round trip is shown');
  assert.match(panel['truth-error'], /^\d+\.\d$/, 'the demo has truth to compare with');
  // Figures for the record, not targets.
  t.diagnostic(`demo: ${panel.frames} descriptors, ${panel.fps} frames/s, round trip ${panel.latency} ms, `
    + `RMS ${panel.rms} px, ${panel['truth-error']} mm off truth`);
  const screenshot = await page.screenshot({ path: join(shots, 'demo.png') });
  const whole = await pixelSpread(screenshot);
  const hand = await pixelSpread(await page.locator('#view3d').screenshot({ path: join(shots, 'demo-3d.png') }));
  assert.ok(whole.deviation > 12, `the page looks blank: luminance deviation ${whole.deviation.toFixed(1)}`);
  assert.ok(hand.coloured > 5 * empty.coloured && hand.coloured > 0.002,
    `no hand in the 3D view: ${(hand.coloured * 100).toFixed(2)} % coloured pixels, ${(empty.coloured * 100).toFixed(2)} % before`);
  assert.deepEqual(problems, []);
  assert.equal(await sessionCount(), 1);
  await page.close({ runBeforeUnload: true });
  for (let attempt = 0; (await sessionCount()) !== 0; attempt++) {
    assert.ok(attempt < 50, 'leaving the page deletes its session');
    await new Promise((r) => setTimeout(r, 100));
  }
});

test('a dropped sequence file is uploaded as a job and played back with the scrubber', async () => {
  const sequencePath = join(scratch, 'drop.json');
  execFileSync(binary, ['synth', '--frames', '90', '--seed', '3', '--noise', '0.3', '-o', sequencePath]);
  const { page, problems } = await openPage('/');
  await page.evaluate((file) => {
    const transfer = new DataTransfer();
    transfer.items.add(new File([file.text], file.name, { type: 'application/json' }));
    for (const type of ['dragenter', 'dragover', 'drop']) {
      document.body.dispatchEvent(new DragEvent(type, { bubbles: true, cancelable: true, dataTransfer: transfer }));
    }
  }, { text: readFileSync(sequencePath, 'utf8'), name: 'drop.json' });
  await page.locator('#player').waitFor({ state: 'visible', timeout: 30_000 });
  assert.equal(await text(page, '#frames'), '90');
  assert.equal(await page.locator('#scrubber').getAttribute('max'), '89');
  // It plays: the scrubber moves on by itself.
  await page.waitForFunction(() => Number(document.querySelector('#scrubber').value) >= 15, null, { timeout: 10_000 });
  assert.equal(await text(page, '#status'), 'tracking');
  // Scrubbing pauses and shows the chosen frame.
  await page.locator('#scrubber').evaluate((range) => {
    range.value = '44';
    range.dispatchEvent(new Event('input', { bubbles: true }));
  });
  assert.match(await text(page, '#position'), /^45 \/ 90 · 1\.4\d s$/);
  assert.equal(await text(page, '#play-button'), 'Play');
  await page.locator('body').click({ position: { x: 5, y: 790 } });
  await page.keyboard.press('ArrowRight');
  assert.match(await text(page, '#position'), /^46 \/ 90 /, 'the arrow keys step frames');
  // Orbit by dragging; a double-click returns to the same picture.
  const view3d = page.locator('#view3d');
  await page.waitForTimeout(800);
  const home = await view3d.screenshot();
  const box = await view3d.boundingBox();
  await page.mouse.move(box.x + box.width / 2, box.y + box.height / 2);
  await page.mouse.down();
  await page.mouse.move(box.x + box.width / 2 + 120, box.y + box.height / 2 + 40, { steps: 5 });
  await page.mouse.up();
  await page.mouse.wheel(0, -300);
  const turned = await view3d.screenshot();
  assert.ok(!turned.equals(home), 'dragging and the wheel move the view');
  await view3d.dblclick();
  await page.waitForTimeout(200);
  assert.ok((await view3d.screenshot()).equals(home), 'a double-click resets the view');
  // Two fingers spreading zoom in (real touch events through the DevTools protocol).
  const touch = await page.context().newCDPSession(page);
  await touch.send('Emulation.setTouchEmulationEnabled', { enabled: true, maxTouchPoints: 2 });
  const [cx, cy] = [box.x + box.width / 2, box.y + box.height / 2];
  const fingers = (spread) => [{ x: cx - spread, y: cy, id: 1 }, { x: cx + spread, y: cy, id: 2 }];
  await touch.send('Input.dispatchTouchEvent', { type: 'touchStart', touchPoints: fingers(40) });
  for (const spread of [60, 90, 130]) {
    await touch.send('Input.dispatchTouchEvent', { type: 'touchMove', touchPoints: fingers(spread) });
  }
  await touch.send('Input.dispatchTouchEvent', { type: 'touchEnd', touchPoints: [] });
  await page.waitForTimeout(200);
  const pinched = await view3d.screenshot({ path: join(shots, 'pinched.png') });
  assert.ok(!pinched.equals(home), 'a pinch zooms the view');
  await page.screenshot({ path: join(shots, 'playback.png') });
  assert.deepEqual(problems, []);
  await page.close();
});

// Drops files given as {name, text} on the page.
async function dropFiles(page, files) {
  await page.evaluate((list) => {
    const transfer = new DataTransfer();
    for (const file of list) transfer.items.add(new File([file.text], file.name, { type: 'application/json' }));
    document.body.dispatchEvent(new DragEvent('drop', { bubbles: true, cancelable: true, dataTransfer: transfer }));
  }, files);
}

test('a dropped file that is not a valid sequence gets a clear message', async () => {
  const { page, problems } = await openPage('/');
  const message = page.locator('#message');
  await dropFiles(page, [{ name: 'broken.json', text: '{"camera": ' }]);
  await message.waitFor({ state: 'visible' });
  assert.match(await message.textContent(), /^broken\.json is not JSON: /);
  await dropFiles(page, [{ name: 'notes.json', text: '{"title": "no frames"}' }]);
  await page.waitForFunction(() => document.querySelector('#message').textContent.includes('notes.json'));
  assert.match(await message.textContent(), /not a sequence file/);
  // Well-formed but invalid: the service's problem detail is shown.
  const camera = { fx: -525, fy: 525, cx: 319.5, cy: 239.5, width: 640, height: 480 };
  await dropFiles(page, [{ name: 'bad-camera.json', text: JSON.stringify({ camera, frames: [{ t: 0, markers: [] }] }) }]);
  await page.waitForFunction(() => /camera: fx must be/.test(document.querySelector('#message').textContent));
  assert.equal(await text(page, '#status'), 'idle');
  assert.deepEqual(problems.filter((p) => !p.includes('422')), [], 'only the refused upload is reported');
  await page.close();
});

test('a dropped sequence of image frames is uploaded with its images and shows them', async () => {
  const folder = join(scratch, 'images');
  const sequencePath = join(folder, 'images.json');
  execFileSync(binary, ['synth', '--frames', '12', '--seed', '5', '--images', folder, '-o', sequencePath]);
  const sequence = JSON.parse(readFileSync(sequencePath, 'utf8'));
  const files = sequence.frames.map((f) => ({ name: f.image, base64: readFileSync(join(folder, f.image)).toString('base64') }));
  const { page, problems } = await openPage('/');
  await page.evaluate(({ sequenceText, images }) => {
    const transfer = new DataTransfer();
    transfer.items.add(new File([sequenceText], 'images.json', { type: 'application/json' }));
    for (const image of images) {
      const bytes = Uint8Array.from(atob(image.base64), (c) => c.charCodeAt(0));
      transfer.items.add(new File([bytes], image.name.split('/').pop(), { type: 'image/png' }));
    }
    document.body.dispatchEvent(new DragEvent('drop', { bubbles: true, cancelable: true, dataTransfer: transfer }));
  }, { sequenceText: JSON.stringify(sequence), images: files });
  await page.locator('#player').waitFor({ state: 'visible', timeout: 60_000 });
  assert.equal(await text(page, '#frames'), '12');
  await page.waitForFunction(() => document.querySelector('#play-button').textContent === 'Play', null, { timeout: 10_000 });
  const overlay = await pixelSpread(await page.locator('#overlay').screenshot({ path: join(shots, 'images-overlay.png') }));
  assert.ok(overlay.deviation > 20, `the frame is not drawn: deviation ${overlay.deviation.toFixed(1)}`);
  assert.deepEqual(problems, []);
  await page.close();
});

test('a webcam streams its frames as images and gets descriptors back', async () => {
  for (const encoding of ['jpeg', 'rgba']) {
    const { page, problems } = await openPage('/');
    await page.click('#webcam-button');
    await page.selectOption('#encoding', encoding);
    await page.click('#webcam-start');
    await page.waitForFunction(() => Number(document.querySelector('#frames').textContent) >= 10, null, { timeout: 30_000 });
    assert.match(await text(page, '#status'), /^(tracking|uncertain|lost)$/);
    await page.screenshot({ path: join(shots, `webcam-${encoding}.png`) });
    await page.click('#stop-button');
    assert.equal(await text(page, '#status'), 'idle');
    assert.deepEqual(problems, []);
    await page.close();
  }
});
