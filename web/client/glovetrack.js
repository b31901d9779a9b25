// glovetrack client: sessions, streams and jobs of a glovetrack service.
//
//   import { GlovetrackClient } from 'https://HOST/client/glovetrack.js';
//
// One dependency-free ES module for browsers (and any runtime with fetch and
// WebSocket); its typings are glovetrack.d.ts beside it.

const JSON_TYPE = 'application/json';
// Layouts that describe a whole recording in text rather than JSON Lines.
const TEXT_LAYOUTS = new Set(['bvh', 'csv']);
// The stream's WebSocket subprotocol; `bearer.TOKEN` beside it carries a
// token, as browsers cannot set headers on a WebSocket.
const SUBPROTOCOL = 'glovetrack';
const TOKEN_SUBPROTOCOL = 'bearer.';
// Close code of a stream whose session was deleted.
const SESSION_DELETED = 4404;
const RECONNECT_DEFAULTS = { initialDelayMs: 250, maxDelayMs: 5000, maxAttempts: Infinity };

const now = () => (globalThis.performance ? performance.now() : Date.now());

// The origin this module was loaded from: the service itself, when it serves it.
function moduleOrigin() {
  try {
    const origin = new URL(import.meta.url).origin;
    return origin && origin !== 'null' ? origin : undefined;
  } catch (_) {
    return undefined;
  }
}

/** A failed request or stream, with the fields of the service's problem document. */
export class GlovetrackError extends Error {
  constructor({ status = 0, title = '', detail = '', kind, type, instance, seq, problem, cause } = {}) {
    super(detail || title || `request failed (${status})`, cause === undefined ? undefined : { cause });
    this.name = 'GlovetrackError';
    this.status = status;
    this.title = title;
    this.detail = detail;
    if (kind !== undefined) this.kind = kind;
    if (type !== undefined) this.type = type;
    if (instance !== undefined) this.instance = instance;
    if (seq !== undefined) this.seq = seq;
    this.problem = problem || null;
  }

  // The error of a non-2xx response: its problem document when it has one.
  static async fromResponse(response) {
    let text = '';
    try {
      text = await response.text();
    } catch (_) { /* the body is gone: the status line will do */ }
    let problem = null;
    if (text && /json/i.test(response.headers.get('content-type') || '')) {
      try {
        problem = JSON.parse(text);
      } catch (_) { /* not JSON after all */ }
    }
    if (problem && typeof problem === 'object') {
      return new GlovetrackError({
        ...problem, status: Number(problem.status) || response.status, problem,
      });
    }
    return new GlovetrackError({
      status: response.status,
      title: response.statusText || `HTTP ${response.status}`,
      detail: text.slice(0, 200),
    });
  }
}

// A request that got no answer at all (unreachable, refused by CORS).
function networkError(method, url, cause) {
  return new GlovetrackError({
    status: 0,
    title: 'Network error',
    detail: `${method} ${url} got no answer (${cause && cause.message ? cause.message : cause})`,
    cause,
  });
}

const isBinary = (value) => (typeof Blob !== 'undefined' && value instanceof Blob)
  || value instanceof ArrayBuffer || ArrayBuffer.isView(value);

// The media type of image bytes from their signature (PNG, JPEG).
async function imageType(image) {
  if (typeof Blob !== 'undefined' && image instanceof Blob) {
    if (image.type) return image.type;
    image = await image.slice(0, 4).arrayBuffer();
  }
  const bytes = image instanceof ArrayBuffer
    ? new Uint8Array(image, 0, Math.min(4, image.byteLength))
    : new Uint8Array(image.buffer, image.byteOffset, Math.min(4, image.byteLength));
  if (bytes[0] === 0x89 && bytes[1] === 0x50 && bytes[2] === 0x4e && bytes[3] === 0x47) return 'image/png';
  if (bytes[0] === 0xff && bytes[1] === 0xd8) return 'image/jpeg';
  // The raw RGBA frame of the service (`GTRGBA01` header) or something it will refuse.
  return 'application/octet-stream';
}

// A HandLandmarker result as the service reads it: only the fields it uses,
// so a result object from any MediaPipe version (which may carry both
// `handedness` and the older `handednesses`, and more) is taken as it is.
export function landmarkFrame(t, result) {
  if (!result || !Array.isArray(result.landmarks)) {
    throw new TypeError('a HandLandmarker result needs `landmarks` (per hand, 21 {x, y, z})');
  }
  const hands = result.handedness || result.handednesses || [];
  return {
    t,
    mediapipe: {
      landmarks: result.landmarks.map((hand) => hand.map((p) => ({ x: p.x, y: p.y, z: p.z || 0 }))),
      handedness: hands.map((categories) => categories.map((c) => ({
        categoryName: c.categoryName ?? c.category_name,
        score: c.score ?? 0,
      }))),
    },
  };
}

/** A client of one glovetrack service. */
export class GlovetrackClient {
  constructor({ baseUrl = moduleOrigin(), token, fetch: fetchImpl, WebSocket: WebSocketImpl } = {}) {
    if (!baseUrl) throw new TypeError('GlovetrackClient needs a baseUrl (http://host:port of the service)');
    this.baseUrl = String(baseUrl).replace(/\/+$/, '');
    this.token = token || undefined;
    // Bound: a browser's fetch refuses to be called on another object.
    this._fetch = fetchImpl || (globalThis.fetch && globalThis.fetch.bind(globalThis));
    if (!this._fetch) throw new TypeError('GlovetrackClient needs fetch: this runtime has none, pass one');
    this._WebSocket = WebSocketImpl || globalThis.WebSocket;
  }

  // The URL of an API path, with the query's defined entries.
  url(path, query = {}) {
    const url = new URL(this.baseUrl + path);
    for (const [name, value] of Object.entries(query)) {
      if (value !== undefined && value !== null && value !== false) url.searchParams.set(name, String(value));
    }
    return url.toString();
  }

  // Sends a request; resolves to the Response when it is 2xx, else rejects
  // with a GlovetrackError.
  async request(method, path, { query, json, body, contentType, keepalive, signal } = {}) {
    const url = this.url(path, query);
    const headers = {};
    if (this.token) headers.authorization = `Bearer ${this.token}`;
    if (json !== undefined) {
      body = JSON.stringify(json);
      headers['content-type'] = JSON_TYPE;
    } else if (contentType) {
      headers['content-type'] = contentType;
    }
    let response;
    try {
      response = await this._fetch(url, { method, headers, body, keepalive, signal });
    } catch (cause) {
      if (cause && cause.name === 'AbortError') throw cause;
      throw networkError(method, url, cause);
    }
    if (!response.ok) throw await GlovetrackError.fromResponse(response);
    return response;
  }

  async requestJson(method, path, options) {
    const response = await this.request(method, path, options);
    return response.status === 204 ? null : response.json();
  }

  /** Creates a session (`POST /v1/sessions`). */
  async createSession(settings) {
    const { id } = await this.requestJson('POST', '/v1/sessions', { json: settings });
    return new Session(this, id);
  }

  /** A session that exists already, by its id (no request is made). */
  session(id) {
    return new Session(this, id);
  }

  /** The built-in synthetic demo sequence (`GET /v1/demo/sequence`). */
  demoSequence() {
    return this.requestJson('GET', '/v1/demo/sequence');
  }

  /**
   * Uploads a sequence as a job (`POST /v1/sequences`); resolves to the job id.
   * `sequence`: an object, JSON text, a Blob, or FormData (multipart, with images).
   */
  async uploadSequence(sequence, { smooth, causal, onProgress, signal } = {}) {
    let body = sequence, contentType = null;
    if (typeof FormData !== 'undefined' && sequence instanceof FormData) {
      contentType = null; // the runtime writes the multipart boundary
    } else if (typeof Blob !== 'undefined' && sequence instanceof Blob) {
      contentType = sequence.type || JSON_TYPE;
    } else if (typeof sequence === 'string') {
      contentType = JSON_TYPE;
    } else {
      body = JSON.stringify(sequence);
      contentType = JSON_TYPE;
    }
    const query = { smooth: smooth || undefined, causal: causal || undefined };
    if (onProgress && typeof XMLHttpRequest !== 'undefined') {
      return (await this._uploadWithProgress(this.url('/v1/sequences', query), body, contentType, onProgress, signal)).job;
    }
    const options = { query, body, signal };
    if (contentType) options.contentType = contentType;
    return (await this.requestJson('POST', '/v1/sequences', options)).job;
  }

  // fetch reports no upload progress; XMLHttpRequest does.
  _uploadWithProgress(url, body, contentType, onProgress, signal) {
    return new Promise((resolve, reject) => {
      const request = new XMLHttpRequest();
      request.open('POST', url);
      if (contentType) request.setRequestHeader('content-type', contentType);
      if (this.token) request.setRequestHeader('authorization', `Bearer ${this.token}`);
      request.upload.onprogress = (e) => { if (e.lengthComputable) onProgress(e.loaded / e.total); };
      request.onerror = () => reject(networkError('POST', url, new Error('the upload failed')));
      request.onabort = () => reject(new DOMException('the upload was aborted', 'AbortError'));
      request.onload = () => {
        let answer = null;
        try {
          answer = JSON.parse(request.responseText);
        } catch (_) { /* not JSON */ }
        if (request.status >= 200 && request.status < 300 && answer) {
          resolve(answer);
        } else if (answer && typeof answer === 'object') {
          reject(new GlovetrackError({ ...answer, status: Number(answer.status) || request.status, problem: answer }));
        } else {
          reject(new GlovetrackError({ status: request.status, title: request.statusText, detail: request.responseText.slice(0, 200) }));
        }
      };
      if (signal) signal.addEventListener('abort', () => request.abort(), { once: true });
      request.send(body);
    });
  }

  /** A job's state (`GET /v1/jobs/{id}`). */
  job(id) {
    return this.requestJson('GET', `/v1/jobs/${encodeURIComponent(id)}`);
  }

  /**
   * Polls a job until it is done (resolves to its state) or failed (rejects).
   * `onProgress(state)` sees every state read.
   */
  async waitForJob(id, { intervalMs = 200, onProgress, signal } = {}) {
    for (;;) {
      if (signal && signal.aborted) throw new DOMException('stopped waiting for the job', 'AbortError');
      const state = await this.job(id);
      if (onProgress) onProgress(state);
      if (state.state === 'done') return state;
      if (state.state === 'failed') {
        throw new GlovetrackError({ status: 422, title: 'Job failed', detail: state.error || 'the job failed', problem: state });
      }
      await new Promise((resolve) => setTimeout(resolve, intervalMs));
    }
  }

  /**
   * A finished job's descriptors (`GET /v1/jobs/{id}/descriptors`): an array
   * of objects for the per-frame layouts, the text of the file for `bvh` and `csv`.
   */
  async jobDescriptors(id, { layout } = {}) {
    const response = await this.request('GET', `/v1/jobs/${encodeURIComponent(id)}/descriptors`, { query: { layout } });
    const text = await response.text();
    if (TEXT_LAYOUTS.has(layout)) return text;
    return text.split('\n').filter((line) => line.trim()).map((line) => JSON.parse(line));
  }

  /** Cancels and forgets a job (`DELETE /v1/jobs/{id}`). */
  async deleteJob(id) {
    await this.request('DELETE', `/v1/jobs/${encodeURIComponent(id)}`);
  }

  // The subprotocols a stream offers: the stream's own, and the token beside
  // it when there is one (the service selects `glovetrack`).
  _subprotocols() {
    return this.token ? [SUBPROTOCOL, TOKEN_SUBPROTOCOL + this.token] : [SUBPROTOCOL];
  }
}

/** One tracking session of a service. */
export class Session {
  constructor(client, id) {
    this.client = client;
    this.id = id;
    this.path = `/v1/sessions/${encodeURIComponent(id)}`;
  }

  /** The session's settings, last descriptor and hand (`GET /v1/sessions/{id}`). */
  info() {
    return this.client.requestJson('GET', this.path);
  }

  /** Fits one frame (`{t, markers}` or `{t, mediapipe}`) and resolves to its descriptor. */
  postFrame(frame, { layout } = {}) {
    return this.client.requestJson('POST', `${this.path}/frames`, { json: frame, query: { layout } });
  }

  /** Fits one PNG or JPEG image (a Blob or bytes) taken at `t` seconds. */
  async postImage(image, t, { layout } = {}) {
    return this.client.requestJson('POST', `${this.path}/frames`, {
      body: image, contentType: await imageType(image), query: { t, layout },
    });
  }

  /** Opens the session's WebSocket stream; it reconnects by itself until closed. */
  stream(options = {}) {
    return new Stream(this, options);
  }

  /** Deletes the session and its pending frames; its streams close with 4404. */
  async delete({ keepalive } = {}) {
    await this.client.request('DELETE', this.path, { keepalive });
  }
}

/**
 * A session's WebSocket stream. Reconnects after an unexpected close, with
 * exponential backoff, and resumes: the service keeps the session's tracker.
 */
export class Stream {
  constructor(session, { layout, onDescriptor, onError, onStatus, reconnect } = {}) {
    this.session = session;
    this.layout = layout;
    this.state = 'connecting';
    /** The last `hello` message. */
    this.hello = null;
    /** Frames the client dropped because no connection was open. */
    this.dropped = 0;
    /** Frames sent on connections that closed before answering them. */
    this.unanswered = 0;
    this._on = { descriptor: onDescriptor, error: onError, status: onStatus };
    this._reconnect = reconnect === false ? { ...RECONNECT_DEFAULTS, maxAttempts: 0 } : { ...RECONNECT_DEFAULTS, ...reconnect };
    this._attempt = 0;
    this._opened = false;
    this._socket = null;
    this._pending = new Map();
    this._nextSeq = 0;
    this._held = null;
    this._timer = null;
    this.ready = new Promise((resolve, reject) => { this._ready = { resolve, reject }; });
    // A caller that never awaits `ready` learns of a failure through onStatus/onError.
    this.ready.catch(() => {});
    this._connect();
  }

  /** Frames sent on the open connection whose answer has not come yet. */
  get inFlight() { return this._pending.size; }

  /** Bytes the open connection has not sent yet. */
  get buffered() { return this._socket ? this._socket.bufferedAmount : 0; }

  _url() {
    const client = this.session.client;
    // The service numbers this connection's messages on from where the last one stopped.
    const url = new URL(client.url(`${this.session.path}/stream`, { layout: this.layout, seq: this._nextSeq || undefined }));
    url.protocol = url.protocol === 'https:' ? 'wss:' : 'ws:';
    return url.toString();
  }

  _connect() {
    this._timer = null;
    if (this.state === 'closed') return;
    const WebSocketImpl = this.session.client._WebSocket;
    if (!WebSocketImpl) {
      this._fail(new GlovetrackError({ title: 'No WebSocket', detail: 'this runtime has no WebSocket: pass one to GlovetrackClient' }));
      return;
    }
    let socket;
    try {
      socket = new WebSocketImpl(this._url(), this.session.client._subprotocols());
    } catch (cause) {
      // A token with characters a subprotocol may not hold, a bad URL.
      this._fail(new GlovetrackError({ title: 'Cannot open the stream', detail: cause.message, cause }));
      return;
    }
    socket.binaryType = 'arraybuffer';
    this._socket = socket;
    let greeted = false;
    socket.onmessage = (event) => {
      if (socket !== this._socket || typeof event.data !== 'string') return;
      let message;
      try {
        message = JSON.parse(event.data);
      } catch (_) {
        return;
      }
      if (!greeted) {
        if (message.type !== 'hello') return;
        greeted = true;
        this._greet(message);
      } else {
        this._receive(message);
      }
    };
    socket.onerror = () => { /* a close event follows */ };
    socket.onclose = (event) => {
      if (socket !== this._socket) return;
      this._socket = null;
      this._closed(event, greeted);
    };
  }

  _greet(hello) {
    const resumed = this._opened;
    this._opened = true;
    this._attempt = 0;
    this.hello = hello;
    this._pending.clear();
    this._nextSeq = hello.first_seq || 0;
    this.state = 'open';
    this._status({ resumed });
    this._ready.resolve(hello);
    const held = this._held;
    this._held = null;
    if (held) this._transmit(held.payload, held.context);
  }

  _receive(message) {
    if (message.type !== 'descriptor' && message.type !== 'error') return;
    // Frames before this one that got no answer were dropped by the service.
    for (const seq of this._pending.keys()) {
      if (seq >= message.seq) break;
      this._pending.delete(seq);
    }
    const sent = this._pending.get(message.seq);
    this._pending.delete(message.seq);
    const info = { seq: message.seq, context: sent ? sent.context : undefined, roundTripMs: sent ? now() - sent.sentAt : NaN };
    if (message.type === 'descriptor') {
      if (this._on.descriptor) this._on.descriptor(message, info);
    } else if (this._on.error) {
      // `type` of a stream message is the message's kind, not a problem type.
      this._on.error(new GlovetrackError({ ...message, type: undefined, problem: message }), info);
    }
  }

  async _closed(event, greeted) {
    this.unanswered += this._pending.size;
    this._pending.clear();
    if (this.state === 'closed') return;
    const close = { code: event.code, reason: event.reason || '' };
    if (event.code === SESSION_DELETED) {
      this._fail(new GlovetrackError({ status: 404, title: 'Session deleted', detail: `session ${this.session.id} was deleted`, kind: 'not_found' }), close);
      return;
    }
    if (!greeted) {
      // A browser shows no reason for a refused upgrade: ask the REST API.
      const refusal = await this._refusal();
      if (this.state === 'closed') return;
      if (refusal || !this._opened) {
        this._fail(refusal || new GlovetrackError({
          title: 'The stream did not open',
          detail: `the stream closed (${event.code}) before it began: check the service's address, `
            + '--allowed-origins and the token',
        }), close);
        return;
      }
    }
    this._attempt += 1;
    if (this._attempt > this._reconnect.maxAttempts) {
      this._fail(new GlovetrackError({ title: 'The stream closed', detail: `the stream closed (${event.code}) and did not reconnect` }), close);
      return;
    }
    const delayMs = Math.min(this._reconnect.maxDelayMs, this._reconnect.initialDelayMs * 2 ** (this._attempt - 1));
    this.state = 'reconnecting';
    this._status({ ...close, attempt: this._attempt, delayMs });
    this._timer = setTimeout(() => this._connect(), delayMs);
  }

  // Why the session cannot be streamed, when the service says so: no such
  // session (404), no or a wrong token (401), an origin not allowed (403).
  async _refusal() {
    try {
      await this.session.info();
      return null;
    } catch (error) {
      return [401, 403, 404].includes(error.status) ? error : null;
    }
  }

  _fail(error, close = {}) {
    if (this.state === 'closed') return;
    this.state = 'closed';
    clearTimeout(this._timer);
    if (this._socket) {
      const socket = this._socket;
      this._socket = null;
      socket.close(1000);
    }
    this._held = null;
    this._status({ ...close, error });
    if (this._opened) {
      if (this._on.error) this._on.error(error, {});
    } else {
      this._ready.reject(error);
    }
  }

  // `change`: `state` for a new state, `dropped` for a frame dropped (or
  // held) while no connection is open.
  _status(extra, change = 'state') {
    if (!this._on.status) return;
    this._on.status({
      change, state: this.state, attempt: this._attempt, dropped: this.dropped, unanswered: this.unanswered, hello: this.hello, ...extra,
    });
  }

  // Sends now, or holds the newest frame for the next connection.
  _transmit(payload, context) {
    if (this.state === 'closed') return null;
    if (this.state !== 'open') {
      if (this._held) this.dropped += 1;
      this._held = { payload, context };
      this._status({}, 'dropped');
      return null;
    }
    const seq = this._nextSeq++;
    this._pending.set(seq, { sentAt: now(), context });
    this._socket.send(payload);
    return seq;
  }

  /**
   * Sends one frame (`{t, markers}`, `{t, mediapipe}`, JSON text, or image
   * bytes); `context` comes back with its descriptor. Returns its `seq`, or
   * null when no connection is open (the newest such frame is sent on reconnecting).
   */
  send(frame, context) {
    const payload = typeof frame === 'string' || isBinary(frame) ? frame : JSON.stringify(frame);
    return this._transmit(payload, context);
  }

  /** Sends a MediaPipe HandLandmarker result (as `detectForVideo` returns it) taken at `t` seconds. */
  sendLandmarks(t, result, context) {
    return this._transmit(JSON.stringify(landmarkFrame(t, result)), context);
  }

  /** Sends one image: PNG or JPEG (stamped on arrival), or a raw `GTRGBA01` frame. */
  sendImage(image, context) {
    if (!isBinary(image)) throw new TypeError('sendImage takes a Blob, an ArrayBuffer or a typed array');
    return this._transmit(image, context);
  }

  /** Closes the stream for good (the session stays; see Session.delete). */
  close() {
    if (this.state === 'closed') return;
    this.state = 'closed';
    clearTimeout(this._timer);
    this._held = null;
    const socket = this._socket;
    this._socket = null;
    if (socket) socket.close(1000);
    this.unanswered += this._pending.size;
    this._pending.clear();
    this._status({ code: 1000, reason: 'closed by the client' });
    if (!this._opened) this._ready.reject(new GlovetrackError({ title: 'Stream closed', detail: 'the stream was closed before it opened' }));
  }
}
