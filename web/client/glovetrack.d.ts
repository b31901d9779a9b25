// Typings of the glovetrack client module (`/client/glovetrack.js`).
// Units: metres, radians, pixels, seconds.

/** Pinhole camera intrinsics, pixels. */
export interface Camera {
  fx: number;
  fy: number;
  cx: number;
  cy: number;
  width: number;
  height: number;
  /** OpenCV distortion `[k1, k2, p1, p2]`. */
  distortion?: [number, number, number, number];
}

/** The user's hand: one of `hand_length`, `dimensions` or `reference_joints`, or none (the default adult hand). */
export interface HandSpec {
  handedness?: 'right' | 'left';
  /** Wrist to middle fingertip, metres. */
  hand_length?: number;
  /** Bone lengths by name, metres. */
  dimensions?: Record<string, number>;
  /** 21 measured `[x, y, z]` points of this hand in any pose, metres. */
  reference_joints?: [number, number, number][];
}

/** `native` (default), `webxr`, `openxr` or `mediapipe`; a job's download also `bvh` or `csv`. */
export type FrameLayout = 'native' | 'webxr' | 'openxr' | 'mediapipe';
export type RecordingLayout = FrameLayout | 'bvh' | 'csv';

/** What a session is created from (`POST /v1/sessions`). */
export interface SessionSettings {
  camera: Camera;
  hand?: HandSpec;
  /** `unique` (default), `simple`, or an inline glove definition. */
  glove?: 'unique' | 'simple' | object;
  /** The layout of the session's descriptors unless a request asks otherwise. */
  layout?: FrameLayout;
  /** MediaPipe saw a selfie view flipped left–right: its labels are read as they are and x is mirrored back. */
  mediapipe_mirrored?: boolean;
}

/** A candidate marker in pixels: it names its `joint` (unique glove) or only its `finger` (simple glove). */
export interface Marker {
  joint?: string;
  finger?: 'thumb' | 'index' | 'middle' | 'ring' | 'little';
  x: number;
  y: number;
  /** Detector confidence in [0, 1]. */
  score?: number;
}

/** One MediaPipe landmark: x and y over the image's width and height. */
export interface NormalizedLandmark {
  x: number;
  y: number;
  z?: number;
  visibility?: number;
}

/** One MediaPipe category (`Left`, `Right`). */
export interface Category {
  categoryName: string;
  score: number;
  index?: number;
  displayName?: string;
}

/** What MediaPipe's `HandLandmarker.detect` / `detectForVideo` returns (the fields used). */
export interface HandLandmarkerResult {
  /** Per hand, 21 landmarks. */
  landmarks: NormalizedLandmark[][];
  worldLandmarks?: NormalizedLandmark[][];
  /** Per hand, its categories. */
  handedness?: Category[][];
  /** The older name of `handedness`. */
  handednesses?: Category[][];
}

/** One frame: markers, or a MediaPipe result, at `t` seconds (increasing within a session). */
export type Frame =
  | { t: number; markers: Marker[] }
  | { t: number; mediapipe: HandLandmarkerResult }
  | { t: number; image_base64: string };

/** The native descriptor (INTERFACES §2); the other layouts are the types below. */
export interface Descriptor {
  frame: number;
  t: number;
  status: 'tracking' | 'uncertain' | 'lost';
  handedness: 'right' | 'left';
  /** 21 points, camera frame (x right, y down, z forward), metres. */
  joints: [number, number, number][];
  /** 21 points, pixels. */
  projected: [number, number][];
  /** 21 unit quaternions `[w, x, y, z]`, camera frame. */
  orientations: [number, number, number, number][];
  params: { position: [number, number, number]; orientation: [number, number, number, number]; [angle: string]: number | number[] };
  used: string[];
  missing: string[];
  quality: { rms_px: number; iterations: number; cost: number; confidence: number[]; angle_sd?: Record<string, number> };
  velocities?: { linear: [number, number, number][]; angular: [number, number, number][] };
  [field: string]: unknown;
}

/** A joint of the `webxr` layout (camera XR frame: x right, y up, z toward the viewer). */
export interface WebXRJoint {
  /** `wrist`, `thumb-metacarpal`, …, `pinky-finger-tip`, in WebXR Hand Input's order. */
  name: string;
  position: [number, number, number];
  /** Unit quaternion `[x, y, z, w]`. */
  orientation: [number, number, number, number];
  /** The joint's pose, 4×4 column-major: −Z along the bone toward the tip, +Y out of the back of the hand. */
  matrix: number[];
  /** Distance from the joint to the skin, metres. */
  radius: number;
}

/** The `webxr` layout: 25 joints. */
export interface WebXRDescriptor {
  layout: 'webxr';
  frame: number;
  t: number;
  status: 'tracking' | 'uncertain' | 'lost';
  handedness: 'right' | 'left';
  joints: WebXRJoint[];
}

/** A descriptor in any per-frame layout. */
export type AnyDescriptor = Descriptor | WebXRDescriptor | { layout: 'openxr' | 'mediapipe'; [field: string]: unknown };

/** A stream's descriptor message: the descriptor with the stream's fields. */
export type DescriptorMessage<D = AnyDescriptor> = D & {
  type: 'descriptor';
  /** The frame's sequence number on its connection (from 0 on each connection). */
  seq: number;
  /** Frames the service dropped since the previous descriptor (it drops the oldest waiting). */
  dropped: number;
  /** Unix seconds. */
  received_at: number;
  sent_at: number;
};

/** Where a session taken over from another replica's snapshot was left. */
export interface Resumed {
  /** The replica that wrote the snapshot. */
  replica: string;
  /** When it was written, Unix seconds. */
  saved_at: number;
  /** How old it was when taken over, ms. */
  age_ms: number;
  /** Frames it includes; frames sent after them were lost. */
  frames: number;
  /** Timestamp of its last frame. */
  last_t: number | null;
}

/** The first message of every connection of a stream. */
export interface Hello {
  type: 'hello';
  protocol: 'glovetrack.stream';
  version: number;
  session: string;
  /** Frames the session has tracked so far: where a resumed stream goes on from. */
  frames: number;
  /** Frame index of the session's last descriptor, if any. */
  last_frame?: number;
  /** The `seq` of this connection's first message: a reconnected stream goes on counting. */
  first_seq: number;
  /** The replica serving the stream, when the service runs as several. */
  replica?: string;
  /** Set when this replica carried the session on from another's snapshot (that replica stopped). */
  resumed?: Resumed;
  layout: FrameLayout;
  limits: { max_message_bytes: number; queue_depth: number; outbox_depth: number; ping_interval_ms: number };
}

/** A job's state (`GET /v1/jobs/{id}`). */
export interface JobState {
  id: string;
  state: 'queued' | 'running' | 'done' | 'failed';
  /** Share of the work done, 0 to 1. */
  progress: number;
  frames: number;
  frames_done: number;
  /** Why the job failed. */
  error?: string | null;
}

/**
 * A failed request or stream. `status` is the HTTP status (0: no answer at
 * all, e.g. unreachable or refused by CORS); `title`, `detail` and `kind`
 * are the service's problem document's.
 */
export class GlovetrackError extends Error {
  name: 'GlovetrackError';
  status: number;
  title: string;
  detail: string;
  /** The error's name as counted in the service's `/metrics`. */
  kind?: string;
  type?: string;
  instance?: string;
  /** For a stream's error message: the frame's sequence number. */
  seq?: number;
  /** The whole problem document, when there was one. */
  problem: Record<string, unknown> | null;
}

/** Options of a client. */
export interface ClientOptions {
  /** `http(s)://host:port` of the service; default: the origin this module was loaded from. */
  baseUrl?: string;
  /** A bearer token of the service's `--token-file`: sent as `Authorization: Bearer`, and on streams as the subprotocol `bearer.TOKEN`. */
  token?: string;
  /** A fetch to use in place of the global one. */
  fetch?: typeof fetch;
  /** A WebSocket constructor to use in place of the global one (runtimes without one). */
  WebSocket?: typeof WebSocket;
}

/** A client of one glovetrack service. */
export class GlovetrackClient {
  /** `new GlovetrackClient({baseUrl, token})`. */
  constructor(options?: ClientOptions);
  readonly baseUrl: string;
  readonly token?: string;
  /** Creates a session (`POST /v1/sessions`). */
  createSession(settings: SessionSettings): Promise<Session>;
  /** A session that exists already, by its id (no request is made). */
  session(id: string): Session;
  /** The built-in synthetic demo sequence (`GET /v1/demo/sequence`): 300 frames with truth. */
  demoSequence(): Promise<object>;
  /**
   * Uploads a sequence file as a job (`POST /v1/sequences`) and resolves to
   * the job's id. `sequence`: an object, JSON text, a Blob, or FormData with
   * a `sequence` part and its images. `smooth` and `causal` choose how the
   * recording is tracked; `onProgress` (in browsers) sees the upload's share sent.
   */
  uploadSequence(
    sequence: object | string | Blob | FormData,
    options?: { smooth?: boolean; causal?: boolean; onProgress?: (share: number) => void; signal?: AbortSignal },
  ): Promise<string>;
  /** A job's state (`GET /v1/jobs/{id}`). */
  job(id: string): Promise<JobState>;
  /** Polls a job until it is done (resolves to its state) or failed (rejects with a GlovetrackError). */
  waitForJob(id: string, options?: { intervalMs?: number; onProgress?: (state: JobState) => void; signal?: AbortSignal }): Promise<JobState>;
  /**
   * A finished job's descriptors (`GET /v1/jobs/{id}/descriptors`): an
   * array for the per-frame layouts, the file's text for `bvh` and `csv`.
   */
  jobDescriptors(id: string, options?: { layout?: FrameLayout }): Promise<AnyDescriptor[]>;
  jobDescriptors(id: string, options: { layout: 'bvh' | 'csv' }): Promise<string>;
  /** Cancels and forgets a job (`DELETE /v1/jobs/{id}`). */
  deleteJob(id: string): Promise<void>;
  /** The URL of an API path with a query (entries that are undefined, null or false left out). */
  url(path: string, query?: Record<string, unknown>): string;
  /** Sends a request with the token; resolves to the response when it is 2xx, else rejects with a GlovetrackError. */
  request(
    method: string,
    path: string,
    options?: { query?: Record<string, unknown>; json?: unknown; body?: BodyInit; contentType?: string; keepalive?: boolean; signal?: AbortSignal },
  ): Promise<Response>;
}

/** One tracking session. */
export class Session {
  readonly client: GlovetrackClient;
  readonly id: string;
  /** `/v1/sessions/{id}`. */
  readonly path: string;
  /** The session's settings, last descriptor and hand as tracked (`GET /v1/sessions/{id}`). */
  info(): Promise<object>;
  /** Fits one frame over REST (`POST /v1/sessions/{id}/frames?layout=`) and resolves to its descriptor. */
  postFrame(frame: Frame, options?: { layout?: FrameLayout }): Promise<AnyDescriptor>;
  /** Fits one PNG or JPEG image (`?t=` its timestamp, seconds) and resolves to its descriptor. */
  postImage(image: Blob | ArrayBuffer | ArrayBufferView, t: number, options?: { layout?: FrameLayout }): Promise<AnyDescriptor>;
  /** Opens the session's stream (`ws(s)://…/v1/sessions/{id}/stream?layout=`). */
  stream(options?: StreamOptions): Stream;
  /** Deletes the session; its streams close with 4404 and do not reconnect. `keepalive` lets it outlive a closing page. */
  delete(options?: { keepalive?: boolean }): Promise<void>;
}

/** What `onDescriptor` and `onError` learn about the frame answered. */
export interface FrameInfo {
  seq?: number;
  /** The `context` the frame was sent with. */
  context?: unknown;
  /** Frame sent → its answer received, milliseconds (NaN when unknown). */
  roundTripMs?: number;
}

/** A change of a stream's state, or a frame the client dropped. */
export interface StreamStatus {
  /** `state`: the stream entered `state`; `dropped`: a frame was sent while no connection was open (held, and `dropped` counts the ones it replaced). */
  change: 'state' | 'dropped';
  /** `connecting` (the first connection), `open`, `reconnecting` (waiting `delayMs` before attempt `attempt`), `closed`. */
  state: 'connecting' | 'open' | 'reconnecting' | 'closed';
  /** Reconnect attempts since the stream was last open. */
  attempt: number;
  delayMs?: number;
  /** Close code and reason of the connection that ended. */
  code?: number;
  reason?: string;
  /** When `open`: whether this connection resumed an earlier one (`hello.frames` says where the tracker is). */
  resumed?: boolean;
  hello: Hello | null;
  /** Frames the client dropped so far because no connection was open (it keeps the newest and sends it on reconnecting). */
  dropped: number;
  /** Frames sent on connections that closed before answering them. */
  unanswered: number;
  /** When `closed` by a failure: why. */
  error?: GlovetrackError;
}

/** Options of a stream. */
export interface StreamOptions {
  /** The layout of the descriptor messages (default: the session's). */
  layout?: FrameLayout;
  /** Each frame's descriptor, in order. */
  onDescriptor?: (descriptor: DescriptorMessage, info: FrameInfo) => void;
  /** A frame the service refused (the stream goes on; `error.seq` says which), or the failure that closed an open stream (a first connection's failure rejects `ready` instead). */
  onError?: (error: GlovetrackError, info: FrameInfo) => void;
  /** Connection changes and frames dropped while disconnected. */
  onStatus?: (status: StreamStatus) => void;
  /**
   * Reconnecting after an unexpected close: the first wait `initialDelayMs`
   * (250), doubled each attempt up to `maxDelayMs` (5000), at most
   * `maxAttempts` attempts in a row (unlimited); `false`: never reconnect.
   */
  reconnect?: false | { initialDelayMs?: number; maxDelayMs?: number; maxAttempts?: number };
}

/**
 * A session's WebSocket stream. After an unexpected close it reconnects
 * with exponential backoff and resumes where the session's tracker is; it
 * stays closed after `close()`, after the session is deleted (close code
 * 4404) and when its first connection fails.
 */
export class Stream {
  readonly session: Session;
  readonly state: StreamStatus['state'];
  /** Resolves with the first `hello`; rejects when the first connection fails (wrong token, origin not allowed, no such session, unreachable). */
  readonly ready: Promise<Hello>;
  /** The last `hello`. */
  readonly hello: Hello | null;
  readonly dropped: number;
  readonly unanswered: number;
  /** Frames sent on the open connection whose answer has not come yet. */
  readonly inFlight: number;
  /** Bytes the open connection has not sent yet. */
  readonly buffered: number;
  /**
   * Sends one frame (an object, JSON text, or image bytes); `context` comes
   * back with its descriptor. Returns its `seq`, or null when no connection
   * is open (the newest such frame is sent on reconnecting, the others dropped).
   */
  send(frame: Frame | string | Blob | ArrayBuffer | ArrayBufferView, context?: unknown): number | null;
  /** Sends a MediaPipe HandLandmarker result (as `detectForVideo` returns it) as the frame `{t, mediapipe}`. */
  sendLandmarks(t: number, result: HandLandmarkerResult, context?: unknown): number | null;
  /** Sends one image: PNG or JPEG (stamped on arrival), or a raw RGBA frame with the `GTRGBA01` header. */
  sendImage(image: Blob | ArrayBuffer | ArrayBufferView, context?: unknown): number | null;
  /** Closes the stream for good; the session stays (see `Session.delete`). */
  close(): void;
}

/** The frame `{t, mediapipe}` the service reads from a HandLandmarker result (only the fields it uses). */
export function landmarkFrame(t: number, result: HandLandmarkerResult): { t: number; mediapipe: HandLandmarkerResult };
