// The client module's typings (web/client/glovetrack.d.ts): TypeScript
// compiles code that uses the module as the docs show it, refuses wrong
// uses, and every member the typings declare exists in the module.
import { test } from 'node:test';
import assert from 'node:assert/strict';
import { mkdtempSync, readFileSync, rmSync, writeFileSync } from 'node:fs';
import { tmpdir } from 'node:os';
import { join, resolve } from 'node:path';
import ts from 'typescript';

const clientDir = resolve('../client');
const typingsPath = join(clientDir, 'glovetrack.d.ts');

// Compiles `source` (a .ts file importing the module) strictly; the diagnostics as text.
function compile(source) {
  const folder = mkdtempSync(join(tmpdir(), 'glovetrack-typings-'));
  try {
    const file = join(folder, 'use.ts');
    writeFileSync(file, source.replaceAll('MODULE', JSON.stringify(join(clientDir, 'glovetrack.js'))));
    const program = ts.createProgram([file], {
      strict: true, noEmit: true, target: ts.ScriptTarget.ES2022, module: ts.ModuleKind.ESNext,
      moduleResolution: ts.ModuleResolutionKind.Bundler, lib: ['lib.es2022.d.ts', 'lib.dom.d.ts'], types: [],
    });
    return ts.getPreEmitDiagnostics(program)
      .map((d) => `${d.file ? d.file.fileName.replace(folder, '') : ''}: ${ts.flattenDiagnosticMessageText(d.messageText, '\n')}`);
  } finally {
    rmSync(folder, { recursive: true, force: true });
  }
}

test('code using the module as documented type-checks, and wrong uses do not', () => {
  const diagnostics = compile(`
    import { GlovetrackClient, GlovetrackError, landmarkFrame, type HandLandmarkerResult, type WebXRDescriptor } from MODULE;
    declare const landmarker: { detectForVideo(video: HTMLVideoElement, at: number): HandLandmarkerResult };
    declare const video: HTMLVideoElement;
    async function main(): Promise<void> {
      const client = new GlovetrackClient({ baseUrl: 'http://127.0.0.1:8080', token: 'secret' });
      const camera = { fx: 525, fy: 525, cx: 319.5, cy: 239.5, width: 640, height: 480 };
      const session = await client.createSession({ camera, hand: { hand_length: 0.185 }, layout: 'webxr' });
      const stream = session.stream({
        layout: 'webxr',
        onDescriptor: (hand, { context, roundTripMs }) => console.log(hand.seq, hand.dropped, context, roundTripMs),
        onError: (error) => console.warn(error.status, error.title, error.detail, error.seq),
        onStatus: (status) => console.log(status.change, status.state, status.attempt, status.dropped, status.hello?.frames),
        reconnect: { initialDelayMs: 100, maxDelayMs: 2000 },
      });
      const hello = await stream.ready;
      const frames: number = hello.frames;
      const seq: number | null = stream.sendLandmarks(video.currentTime, landmarker.detectForVideo(video, performance.now()));
      stream.send({ t: 0.1, markers: [{ joint: 'wrist', x: 300, y: 380 }] }, { sentBy: 'me' });
      stream.sendImage(new Blob([]));
      stream.close();
      const one = await session.postFrame(landmarkFrame(0.2, { landmarks: [] }), { layout: 'webxr' });
      const xr = one as WebXRDescriptor;
      const m: number[] = xr.joints[0].matrix;
      await session.postImage(new Blob([]), 0.3);
      await session.delete({ keepalive: true });
      const job: string = await client.uploadSequence({ camera, frames: [] }, { smooth: true });
      const state = await client.waitForJob(job, { onProgress: (s) => console.log(s.progress) });
      const bvh: string = await client.jobDescriptors(job, { layout: 'bvh' });
      const rows = await client.jobDescriptors(job);
      console.log(frames, seq, m, state.state, bvh.length, rows.length, client.session('id').id);
      try {
        await client.job('x');
      } catch (e) {
        if (e instanceof GlovetrackError) console.log(e.status, e.kind, e.problem);
      }
    }
    async function wrong(client: GlovetrackClient): Promise<void> {
      // @ts-expect-error a session needs a camera
      client.createSession({ hand: { hand_length: 0.18 } });
      // @ts-expect-error no such layout
      client.session('x').stream({ layout: 'fbx' });
      // @ts-expect-error bvh is for recordings, not one frame
      client.session('x').postFrame({ t: 0, markers: [] }, { layout: 'bvh' });
      // @ts-expect-error a BVH download is text
      const rows: object[] = await client.jobDescriptors('j', { layout: 'bvh' });
      console.log(rows);
    }
    main().then(() => wrong(new GlovetrackClient()));
  `);
  assert.deepEqual(diagnostics, []);
  // And the check has teeth: a use the typings forbid fails to compile.
  const refused = compile(`
    import { GlovetrackClient } from MODULE;
    new GlovetrackClient({ baseUrl: 8080 });
  `);
  assert.equal(refused.length, 1, refused.join('\n'));
});

test('every class member and function the typings declare is in the module', async () => {
  const source = ts.createSourceFile(typingsPath, readFileSync(typingsPath, 'utf8'), ts.ScriptTarget.ES2022, true);
  const declared = new Map();
  for (const statement of source.statements) {
    if (ts.isClassDeclaration(statement)) {
      declared.set(statement.name.text, statement.members
        // Optional fields (`kind?`) are there only when the service sent them.
        .filter((m) => m.name && !ts.isConstructorDeclaration(m) && !m.questionToken)
        .map((m) => m.name.getText(source)));
    } else if (ts.isFunctionDeclaration(statement)) {
      declared.set(statement.name.text, null);
    }
  }
  assert.deepEqual([...declared.keys()].sort(), ['GlovetrackClient', 'GlovetrackError', 'Session', 'Stream', 'landmarkFrame']);
  const module = await import(`data:text/javascript,${encodeURIComponent(readFileSync(join(clientDir, 'glovetrack.js'), 'utf8'))}`);
  // Instances to look for fields on: a stream whose WebSocket cannot be made closes at once.
  class NoWebSocket { constructor() { throw new Error('no network in this test'); } }
  const client = new module.GlovetrackClient({ baseUrl: 'http://127.0.0.1:1', fetch: async () => { throw new Error('unused'); }, WebSocket: NoWebSocket });
  const session = client.session('id');
  const stream = session.stream();
  await assert.rejects(stream.ready, /no network in this test/);
  const instances = { GlovetrackClient: client, Session: session, Stream: stream, GlovetrackError: new module.GlovetrackError({ status: 404 }) };
  for (const [name, members] of declared) {
    assert.equal(typeof module[name], 'function', `${name} is exported`);
    for (const member of members || []) assert.ok(member in instances[name], `${name}.${member} exists`);
  }
});
