// The glovetrack page: a 3D view of the fitted hand, the image overlay, the
// quality panel and three sources (the built-in demo, a webcam, an uploaded
// sequence). No libraries: the views are small canvas drawings, written by
// hand so the page works offline from the binary alone. Sessions, streams
// and jobs go through the service's client module, as any other page's would.
import { GlovetrackClient } from '/client/glovetrack.js';

(() => {
  // Point order and names of SPEC §2 and the 20 angles of INTERFACES §2.
  const JOINTS = ['wrist',
    'thumb_cmc', 'thumb_mcp', 'thumb_ip', 'thumb_tip',
    'index_mcp', 'index_pip', 'index_dip', 'index_tip',
    'middle_mcp', 'middle_pip', 'middle_dip', 'middle_tip',
    'ring_mcp', 'ring_pip', 'ring_dip', 'ring_tip',
    'little_mcp', 'little_pip', 'little_dip', 'little_tip'];
  const FINGERS = ['thumb', 'index', 'middle', 'ring', 'little'];
  const FINGER_COLOURS = ['#ff9f43', '#ffd43b', '#3ecf8e', '#4fb3ff', '#c58cff'];
  const ANGLES = [];
  for (const finger of FINGERS) {
    const joints = finger === 'thumb' ? ['cmc', 'mcp', 'ip'] : ['mcp', 'pip', 'dip'];
    ANGLES.push(`${finger}_${joints[0]}_abduction`);
    for (const joint of joints) ANGLES.push(`${finger}_${joint}_flexion`);
  }
  const DEFAULT_PLOTTED = ['index_mcp_flexion', 'middle_pip_flexion', 'thumb_cmc_abduction'];
  const PLOT_COLOURS = ['#ff9f43', '#4fb3ff', '#c58cff'];
  // Each finger's first point hangs on the wrist, the others on the previous point.
  const PARENT = JOINTS.map((_, i) => (i === 0 ? -1 : (i - 1) % 4 === 0 ? 0 : i - 1));
  const PALM = [0, 1, 5, 9, 13, 17];
  const fingerOf = (i) => (i === 0 ? -1 : Math.floor((i - 1) / 4));
  const JOINT_INDEX = new Map(JOINTS.map((name, i) => [name, i]));
  const PLOT_SECONDS = 5;
  const WEBCAM_PRESETS = [
    { name: 'Webcam 640×480, 60° wide', width: 640, height: 480, fx: 554.3, fy: 554.3 },
    { name: 'VGA 640×480, f = 525 px', width: 640, height: 480, fx: 525, fy: 525 },
    { name: 'HD 1280×720, 70° wide', width: 1280, height: 720, fx: 914, fy: 914 },
    { name: 'HD 1280×720, f = 1050 px', width: 1280, height: 720, fx: 1050, fy: 1050 },
  ];

  const $ = (id) => document.getElementById(id);
  const ui = {
    status: $('status'), frames: $('frames'), rms: $('rms'), iterations: $('iterations'),
    fps: $('fps'), latency: $('latency'), used: $('used'), dropped: $('dropped'),
    confidence: $('confidence'), truthError: $('truth-error'), frame: $('frame'),
    view3d: $('view3d'), overlay: $('overlay'), plot: $('plot'),
    demo: $('demo-button'), webcam: $('webcam-button'), open: $('open-button'), fileInput: $('file-input'), stop: $('stop-button'),
    settings: $('webcam-settings'), preset: $('camera-preset'),
    playback: $('playback'), job: $('job'), jobLabel: $('job-label'), jobProgress: $('job-progress'),
    player: $('player'), play: $('play-button'), scrubber: $('scrubber'), position: $('position'),
    message: $('message'), dropZone: $('drop-zone'), truthLegend: $('truth-legend'),
    anglePickers: [$('angle-0'), $('angle-1'), $('angle-2')],
  };

  // What the views show: the current source's camera, the descriptor on
  // screen and the frame it came from.
  const view = {
    camera: null,
    descriptor: null,
    markers: null,
    truth: null,
    image: null,
    // Descriptors for the plot, and the index of the one on screen.
    series: [],
    seriesEnd: -1,
  };
  const live = { received: 0, dropped: 0, arrivals: [], latencies: [] };
  let source = null;
  // A service started with --token-file: open the page as /#token=TOKEN
  // (a fragment never reaches the server or its logs).
  const token = new URLSearchParams(location.hash.slice(1)).get('token') || undefined;
  const client = new GlovetrackClient({ token });

  // ---- small helpers -------------------------------------------------------

  function showMessage(text, kind = 'error') {
    ui.message.textContent = text;
    ui.message.className = `message ${kind}`;
    ui.message.hidden = false;
    clearTimeout(showMessage.timer);
    showMessage.timer = setTimeout(() => { ui.message.hidden = true; }, kind === 'error' ? 8000 : 4000);
  }

  const finite = (p) => Array.isArray(p) && p.every((v) => typeof v === 'number' && Number.isFinite(v));
  const median = (values) => {
    if (values.length === 0) return NaN;
    const sorted = [...values].sort((a, b) => a - b);
    return sorted[Math.floor(sorted.length / 2)];
  };

  // Red (0) through amber to green (1).
  function confidenceColour(c) {
    const x = Math.min(1, Math.max(0, Number.isFinite(c) ? c : 0));
    const [a, b, u] = x < 0.5 ? [[255, 93, 93], [245, 185, 69], x / 0.5] : [[245, 185, 69], [62, 207, 142], (x - 0.5) / 0.5];
    const mix = (i) => Math.round(a[i] + (b[i] - a[i]) * u);
    return `rgb(${mix(0)}, ${mix(1)}, ${mix(2)})`;
  }

  // A canvas's drawing buffer at the device's pixel ratio; returns its context in CSS pixels.
  function fitCanvas(canvas) {
    const ratio = window.devicePixelRatio || 1;
    const width = Math.max(1, Math.round(canvas.clientWidth * ratio));
    const height = Math.max(1, Math.round(canvas.clientHeight * ratio));
    if (canvas.width !== width || canvas.height !== height) {
      canvas.width = width;
      canvas.height = height;
    }
    const context = canvas.getContext('2d');
    context.setTransform(ratio, 0, 0, ratio, 0, 0);
    return { context, width: canvas.clientWidth, height: canvas.clientHeight };
  }

  let drawPending = false;
  function requestDraw() {
    if (drawPending) return;
    drawPending = true;
    requestAnimationFrame(() => {
      drawPending = false;
      draw3d();
      drawOverlay();
      drawPlot();
    });
  }

  // ---- 3D view ---------------------------------------------------------------

  // The orbit camera looks at `target` (camera frame, metres: x right, y down,
  // z forward) from `distance`, turned by `yaw` about the vertical and `pitch`.
  const ORBIT_HOME = { yaw: -0.5, pitch: 0.36, distance: 0.52 };
  const orbit = { ...ORBIT_HOME, target: [0, 0, 0.5] };

  function project(p, focal, width, height) {
    const x = p[0] - orbit.target[0];
    const y = p[1] - orbit.target[1];
    const z = p[2] - orbit.target[2];
    const cy = Math.cos(orbit.yaw), sy = Math.sin(orbit.yaw);
    const cp = Math.cos(orbit.pitch), sp = Math.sin(orbit.pitch);
    const x1 = cy * x - sy * z;
    const z1 = sy * x + cy * z;
    const y2 = cp * y - sp * z1;
    const depth = sp * y + cp * z1 + orbit.distance;
    if (depth < 0.02) return null;
    return [width / 2 + (focal * x1) / depth, height / 2 + (focal * y2) / depth, depth];
  }

  // Drawing primitives shared by the views (points are [x, y, ...] or null).
  function segment(context, a, b) {
    if (!a || !b) return;
    context.beginPath();
    context.moveTo(a[0], a[1]);
    context.lineTo(b[0], b[1]);
    context.stroke();
  }

  function polygonPath(context, points) {
    context.beginPath();
    points.forEach((p, k) => (k ? context.lineTo(p[0], p[1]) : context.moveTo(p[0], p[1])));
    context.closePath();
  }

  function disc(context, p, radius) {
    context.beginPath();
    context.arc(p[0], p[1], radius, 0, 2 * Math.PI);
    context.fill();
  }

  function placeholder(context, text, width, height, size) {
    context.fillStyle = '#8a96a3';
    context.font = `${size}px system-ui, sans-serif`;
    context.textAlign = 'center';
    context.fillText(text, width / 2, height / 2);
    context.textAlign = 'start';
  }

  function draw3d() {
    const { context, width, height } = fitCanvas(ui.view3d);
    context.clearRect(0, 0, width, height);
    const focal = 0.7 * Math.min(width, height);
    const at = (p) => project(p, focal, width, height);
    const d = view.descriptor;
    const joints = d && d.joints.every(finite) ? d.joints : null;
    if (joints) {
      // Follow the hand smoothly; the pivot sits a little towards the camera
      // so both stay in view.
      const centre = [0, 1, 2].map((k) => (0.85 * joints.reduce((s, p) => s + p[k], 0)) / joints.length);
      let gap = 0;
      for (let k = 0; k < 3; k++) {
        orbit.target[k] += (centre[k] - orbit.target[k]) * 0.15;
        gap = Math.max(gap, Math.abs(centre[k] - orbit.target[k]));
      }
      // Still gliding (a paused playback gets no new frames to redraw on);
      // close enough snaps, so the same frame always draws the same.
      if (gap > 0.0005) requestDraw();
      else orbit.target = centre;
    }

    // Floor grid below the hand, for depth.
    const floor = orbit.target[1] + 0.14;
    context.strokeStyle = 'rgba(138, 150, 163, 0.16)';
    context.lineWidth = 1;
    const step = 0.05, reach = 0.35;
    const gx = Math.round(orbit.target[0] / step) * step, gz = Math.round(orbit.target[2] / step) * step;
    for (let k = -reach; k <= reach + 1e-9; k += step) {
      segment(context, at([gx + k, floor, gz - reach]), at([gx + k, floor, gz + reach]));
      segment(context, at([gx - reach, floor, gz + k]), at([gx + reach, floor, gz + k]));
    }

    // The tracking camera: its centre and frustum up to beyond the hand.
    const camera = view.camera;
    if (camera) {
      const depth = Math.max(0.15, orbit.target[2]);
      const corner = (u, v, z) => [((u - camera.cx) / camera.fx) * z, ((v - camera.cy) / camera.fy) * z, z];
      const corners = [[0, 0], [camera.width, 0], [camera.width, camera.height], [0, camera.height]];
      const far = corners.map(([u, v]) => at(corner(u, v, depth)));
      const near = corners.map(([u, v]) => at(corner(u, v, 0.05)));
      const centre = at([0, 0, 0]);
      context.strokeStyle = 'rgba(79, 179, 255, 0.45)';
      context.lineWidth = 1;
      for (let k = 0; k < 4; k++) {
        segment(context, centre, far[k]);
        segment(context, far[k], far[(k + 1) % 4]);
        segment(context, near[k], near[(k + 1) % 4]);
      }
      if (near.every(Boolean)) {
        context.fillStyle = 'rgba(79, 179, 255, 0.25)';
        polygonPath(context, near);
        context.fill();
        // The image's top edge, so "up" in the picture is readable.
        context.strokeStyle = 'rgba(79, 179, 255, 0.95)';
        context.lineWidth = 2;
        segment(context, near[0], near[1]);
      }
      if (centre) {
        context.fillStyle = '#8fd0ff';
        context.font = '12px system-ui, sans-serif';
        context.fillText('camera', centre[0] + 6, centre[1] - 6);
      }
    }

    const truth = view.truth && view.truth.every(finite) ? view.truth : null;
    ui.truthLegend.hidden = !truth;
    if (truth) drawSkeleton(context, truth.map(at), null, true);
    if (!joints) {
      placeholder(context, 'Start the demo, a webcam or drop a sequence file', width, height, 15);
      return;
    }
    context.globalAlpha = d.status === 'lost' ? 0.4 : 1;
    drawSkeleton(context, joints.map(at), d.quality && d.quality.confidence, false, focal);
    context.globalAlpha = 1;
  }

  // Palm, bones (far to near) and joints coloured by confidence; a truth
  // skeleton is a thin dashed outline.
  function drawSkeleton(context, points, confidence, isTruth, focal) {
    const palm = PALM.map((i) => points[i]);
    if (!isTruth && palm.every(Boolean)) {
      context.fillStyle = 'rgba(230, 235, 240, 0.12)';
      context.strokeStyle = 'rgba(230, 235, 240, 0.35)';
      context.lineWidth = 1;
      polygonPath(context, palm);
      context.fill();
      context.stroke();
    }
    const bones = [];
    for (let i = 1; i < points.length; i++) {
      const a = points[PARENT[i]], b = points[i];
      if (a && b) bones.push([a, b, fingerOf(i), (a[2] + b[2]) / 2]);
    }
    bones.sort((u, v) => v[3] - u[3]);
    context.lineCap = 'round';
    if (isTruth) {
      context.setLineDash([4, 4]);
      context.strokeStyle = 'rgba(230, 235, 240, 0.55)';
      context.lineWidth = 1.2;
      for (const [a, b] of bones) segment(context, a, b);
      context.setLineDash([]);
      return;
    }
    for (const [a, b, finger, depth] of bones) {
      context.strokeStyle = FINGER_COLOURS[finger];
      context.lineWidth = Math.min(12, Math.max(2, (focal * 0.007) / depth));
      segment(context, a, b);
    }
    const order = points.map((_, i) => i).filter((i) => points[i]).sort((i, j) => points[j][2] - points[i][2]);
    for (const i of order) {
      const p = points[i];
      const radius = Math.min(10, Math.max(2.5, (focal * 0.0065) / p[2]));
      context.fillStyle = confidenceColour(confidence ? confidence[i] : 0);
      context.strokeStyle = '#0f1317';
      context.lineWidth = 1.5;
      disc(context, p, radius);
      context.stroke();
    }
  }

  // Orbit with one pointer (mouse or finger), zoom with the wheel or two fingers.
  const pointers = new Map();
  let pinch = 0;
  ui.view3d.addEventListener('pointerdown', (e) => {
    ui.view3d.setPointerCapture(e.pointerId);
    pointers.set(e.pointerId, [e.clientX, e.clientY]);
    if (pointers.size === 2) pinch = pointerSpread();
  });
  ui.view3d.addEventListener('pointermove', (e) => {
    const last = pointers.get(e.pointerId);
    if (!last) return;
    if (pointers.size === 1) {
      orbit.yaw -= (e.clientX - last[0]) * 0.008;
      orbit.pitch = Math.min(1.45, Math.max(-1.45, orbit.pitch + (e.clientY - last[1]) * 0.008));
    }
    pointers.set(e.pointerId, [e.clientX, e.clientY]);
    if (pointers.size === 2) {
      const spread = pointerSpread();
      if (pinch > 0 && spread > 0) zoom(pinch / spread);
      pinch = spread;
    }
    requestDraw();
  });
  const release = (e) => { pointers.delete(e.pointerId); pinch = 0; };
  ui.view3d.addEventListener('pointerup', release);
  ui.view3d.addEventListener('pointercancel', release);
  ui.view3d.addEventListener('wheel', (e) => {
    e.preventDefault();
    zoom(Math.exp(e.deltaY * 0.0015));
    requestDraw();
  }, { passive: false });
  ui.view3d.addEventListener('dblclick', () => {
    Object.assign(orbit, ORBIT_HOME);
    requestDraw();
  });
  function pointerSpread() {
    const [a, b] = [...pointers.values()];
    return Math.hypot(a[0] - b[0], a[1] - b[1]);
  }
  function zoom(factor) {
    orbit.distance = Math.min(3, Math.max(0.12, orbit.distance * factor));
  }

  // ---- 2D overlay --------------------------------------------------------------

  function drawOverlay() {
    const { context, width, height } = fitCanvas(ui.overlay);
    context.fillStyle = '#0b0e11';
    context.fillRect(0, 0, width, height);
    const camera = view.camera;
    if (!camera) {
      placeholder(context, 'camera image and markers', width, height, 13);
      return;
    }
    const scale = Math.min(width / camera.width, height / camera.height);
    context.save();
    context.translate((width - camera.width * scale) / 2, (height - camera.height * scale) / 2);
    context.scale(scale, scale);
    context.fillStyle = '#14191f';
    context.fillRect(0, 0, camera.width, camera.height);
    if (view.image) {
      try {
        context.drawImage(view.image, 0, 0, camera.width, camera.height);
      } catch (_) { /* an image still loading draws nothing */ }
    }
    context.strokeStyle = '#33404c';
    context.lineWidth = 1 / scale;
    context.strokeRect(0, 0, camera.width, camera.height);
    const px = 1 / scale;
    const d = view.descriptor;
    const projected = d ? d.projected : null;
    if (projected) {
      context.globalAlpha = d.status === 'lost' ? 0.45 : 0.95;
      context.lineCap = 'round';
      context.lineWidth = 2.5 * px;
      for (let i = 1; i < projected.length; i++) {
        const a = projected[PARENT[i]], b = projected[i];
        if (!finite(a) || !finite(b)) continue;
        context.strokeStyle = FINGER_COLOURS[fingerOf(i)];
        segment(context, a, b);
      }
      context.fillStyle = '#4fb3ff';
      for (const p of projected) if (finite(p)) disc(context, p, 3 * px);
      context.globalAlpha = 1;
    }
    if (d && projected) {
      context.strokeStyle = 'rgba(255, 93, 93, 0.9)';
      context.lineWidth = 1.8 * px;
      const r = 4 * px;
      for (const name of d.missing || []) {
        const p = projected[JOINT_INDEX.get(name)];
        if (!finite(p)) continue;
        context.beginPath();
        context.moveTo(p[0] - r, p[1] - r);
        context.lineTo(p[0] + r, p[1] + r);
        context.moveTo(p[0] + r, p[1] - r);
        context.lineTo(p[0] - r, p[1] + r);
        context.stroke();
      }
    }
    if (view.markers) {
      context.lineWidth = 1.5 * px;
      for (const m of view.markers) {
        if (!Number.isFinite(m.x) || !Number.isFinite(m.y)) continue;
        const joint = JOINT_INDEX.get(m.joint);
        const finger = joint !== undefined ? fingerOf(joint) : FINGERS.indexOf(m.finger);
        context.strokeStyle = '#ffffff';
        context.fillStyle = finger >= 0 ? FINGER_COLOURS[finger] : '#e6ebf0';
        disc(context, [m.x, m.y], 4 * px);
        context.stroke();
      }
    }
    context.restore();
  }

  // ---- panel -----------------------------------------------------------------

  for (const [k, picker] of ui.anglePickers.entries()) {
    for (const name of ANGLES) picker.add(new Option(angleLabel(name), name, false, name === DEFAULT_PLOTTED[k]));
    picker.addEventListener('change', requestDraw);
  }

  // `thumb_cmc_abduction` → `thumb CMC abd.`
  function angleLabel(name) {
    const [finger, joint, kind] = name.split('_');
    return `${finger} ${joint.toUpperCase()} ${kind === 'flexion' ? 'flex.' : 'abd.'}`;
  }

  function drawPlot() {
    const { context, width, height } = fitCanvas(ui.plot);
    context.clearRect(0, 0, width, height);
    const left = 30, right = width - 4, top = 6, bottom = height - 16;
    const series = view.series;
    const end = view.seriesEnd;
    const tEnd = end >= 0 ? series[end].t : 0;
    const window = [];
    for (let i = end; i >= 0 && series[i].t >= tEnd - PLOT_SECONDS; i--) window.push(series[i]);
    window.reverse();
    const names = ui.anglePickers.map((p) => p.value);
    let low = -30, high = 120;
    for (const d of window) {
      for (const name of names) {
        const v = (d.params[name] * 180) / Math.PI;
        if (Number.isFinite(v)) { low = Math.min(low, v); high = Math.max(high, v); }
      }
    }
    const x = (t) => left + ((t - (tEnd - PLOT_SECONDS)) / PLOT_SECONDS) * (right - left);
    const y = (v) => bottom - ((v - low) / (high - low)) * (bottom - top);
    context.font = '11px system-ui, sans-serif';
    context.lineWidth = 1;
    for (let v = Math.ceil(low / 45) * 45; v <= high; v += 45) {
      context.strokeStyle = v === 0 ? 'rgba(138, 150, 163, 0.45)' : 'rgba(138, 150, 163, 0.15)';
      context.beginPath();
      context.moveTo(left, y(v));
      context.lineTo(right, y(v));
      context.stroke();
      context.fillStyle = '#8a96a3';
      context.fillText(`${v}`, 4, y(v) + 4);
    }
    for (let s = 0; s <= PLOT_SECONDS; s++) {
      context.fillStyle = '#8a96a3';
      context.textAlign = s === PLOT_SECONDS ? 'right' : 'center';
      context.fillText(s === PLOT_SECONDS ? 'now' : `−${PLOT_SECONDS - s} s`, x(tEnd - PLOT_SECONDS + s), height - 3);
    }
    context.textAlign = 'start';
    context.lineWidth = 2;
    names.forEach((name, k) => {
      context.strokeStyle = PLOT_COLOURS[k];
      context.beginPath();
      let started = false;
      for (const d of window) {
        const v = (d.params[name] * 180) / Math.PI;
        if (!Number.isFinite(v)) continue;
        if (started) context.lineTo(x(d.t), y(v));
        else context.moveTo(x(d.t), y(v));
        started = true;
      }
      context.stroke();
    });
  }

  function setStatus(text) {
    ui.status.textContent = text;
    ui.status.dataset.status = text;
  }

  // Shows one descriptor in the panel; `fps` and `latency` are the source's.
  function showQuality(d, fps, latency) {
    setStatus(d.status);
    const q = d.quality || {};
    ui.rms.textContent = Number.isFinite(q.rms_px) ? q.rms_px.toFixed(2) : '–';
    ui.iterations.textContent = Number.isFinite(q.iterations) ? String(q.iterations) : '–';
    const used = (d.used || []).length, missing = (d.missing || []).length;
    ui.used.textContent = `${used} / ${used + missing}`;
    ui.fps.textContent = Number.isFinite(fps) ? fps.toFixed(0) : '–';
    ui.latency.textContent = Number.isFinite(latency) ? latency.toFixed(1) : '–';
    const confidence = Array.isArray(q.confidence) ? q.confidence.filter(Number.isFinite) : [];
    ui.confidence.textContent = confidence.length
      ? `${Math.round((100 * confidence.reduce((a, b) => a + b, 0)) / confidence.length)} %` : '–';
    ui.frame.textContent = Number.isFinite(d.frame) ? String(d.frame) : '–';
    const truth = view.truth;
    const paired = truth && d.joints.every(finite) && truth.every(finite) && truth.length === d.joints.length;
    ui.truthError.textContent = paired
      ? ((1000 * d.joints.reduce((sum, p, i) => sum + Math.hypot(p[0] - truth[i][0], p[1] - truth[i][1], p[2] - truth[i][2]), 0))
        / d.joints.length).toFixed(1)
      : '–';
  }

  function resetViews(camera) {
    Object.assign(view, { camera, descriptor: null, markers: null, truth: null, image: null, series: [], seriesEnd: -1 });
    Object.assign(live, { received: 0, dropped: 0, arrivals: [], latencies: [] });
    ui.frames.textContent = '0';
    ui.dropped.textContent = '0';
    for (const element of [ui.rms, ui.iterations, ui.fps, ui.latency, ui.used, ui.confidence, ui.truthError, ui.frame]) {
      element.textContent = '–';
    }
    requestDraw();
  }

  // ---- live sessions -----------------------------------------------------------

  // A live source's session and stream. The client module matches each
  // descriptor to the frame it answers (the `context` a frame was sent
  // with) and reconnects a broken stream by itself; the page shows the state.
  async function openLive(settings) {
    const session = await client.createSession(settings);
    let opened = false;
    const stream = session.stream({
      onDescriptor: (d, info) => onLiveDescriptor(d, info.context || null, info.roundTripMs),
      onError: (error) => { if (opened) showMessage(error.seq !== undefined ? `Frame ${error.seq}: ${error.detail}` : error.message); },
      onStatus: (status) => {
        if (!opened || source !== link.owner || status.change !== 'state') return;
        if (status.state === 'reconnecting') {
          setStatus('reconnecting');
          showMessage(`The stream closed (${status.code}${status.reason ? `: ${status.reason}` : ''}); reconnecting…`, 'info');
        } else if (status.state === 'open' && status.resumed) {
          showMessage(`Reconnected at frame ${status.hello.frames}.`, 'info');
        } else if (status.state === 'closed' && status.error) {
          stopSource();
          showMessage(`The stream closed: ${status.error.message}`);
        }
      },
    });
    const link = {
      owner: source,
      stream,
      close() {
        stream.close();
        session.delete({ keepalive: true }).catch(() => {});
      },
    };
    try {
      await stream.ready;
    } catch (error) {
      link.close();
      throw error;
    }
    opened = true;
    return link;
  }

  // A descriptor from a live stream, with the frame it answers.
  function onLiveDescriptor(d, frame, roundTrip) {
    const now = performance.now();
    live.received += 1;
    live.dropped += d.dropped || 0;
    live.arrivals.push(now);
    while (live.arrivals.length && live.arrivals[0] < now - 1000) live.arrivals.shift();
    if (Number.isFinite(roundTrip)) {
      live.latencies.push(roundTrip);
      if (live.latencies.length > 30) live.latencies.shift();
    }
    view.descriptor = d;
    if (frame) {
      view.markers = frame.markers || null;
      view.truth = frame.truth || null;
    }
    view.series.push(d);
    // Keep a little more than the plot shows.
    while (view.series.length > 1 && view.series[0].t < d.t - 2 * PLOT_SECONDS) view.series.shift();
    view.seriesEnd = view.series.length - 1;
    ui.frames.textContent = String(live.received);
    ui.dropped.textContent = String(live.dropped);
    showQuality(d, live.arrivals.length, median(live.latencies));
    requestDraw();
  }

  function setActive(button) {
    for (const b of [ui.demo, ui.webcam]) b.classList.toggle('active', b === button);
  }

  function stopSource() {
    if (source) {
      const stopping = source;
      source = null;
      stopping.stop();
    }
    setActive(null);
    ui.stop.disabled = true;
    setStatus('idle');
  }

  // Runs a source's start, turning any failure into a message.
  async function start(button, begin) {
    stopSource();
    ui.settings.hidden = true;
    ui.playback.hidden = true;
    setActive(button);
    ui.stop.disabled = false;
    setStatus('starting');
    try {
      await begin();
    } catch (error) {
      stopSource();
      setStatus('idle');
      showMessage(error.message || String(error));
    }
  }

  // The demo: the server's synthetic sequence streamed at its timestamps,
  // looped with timestamps that keep increasing.
  function startDemo() {
    return start(ui.demo, async () => {
      const sequence = await client.demoSequence();
      const frames = sequence.frames;
      const run = { stop: () => { clearTimeout(run.timer); if (run.link) run.link.close(); } };
      source = run;
      const link = await openLive({ camera: sequence.camera, hand: sequence.hand, glove: sequence.glove });
      if (source !== run) { link.close(); return; }
      run.link = link;
      const { stream } = link;
      resetViews(sequence.camera);
      const first = frames[0].t;
      const interval = frames.length > 1 ? (frames[frames.length - 1].t - first) / (frames.length - 1) : 1 / 30;
      const period = frames[frames.length - 1].t - first + interval;
      let index = 0, loop = 0, clock = performance.now();
      const due = () => clock + (loop * period + frames[index].t - first) * 1000;
      const tick = () => {
        if (source !== run) return;
        let sent = 0;
        while (due() <= performance.now() && sent < 3) {
          const frame = frames[index];
          const t = loop * period + frame.t - first;
          stream.send({ t, markers: frame.markers || [] },
            { markers: frame.markers, truth: frame.truth && frame.truth.joints });
          sent += 1;
          index += 1;
          if (index === frames.length) { index = 0; loop += 1; }
        }
        // Far behind (a hidden tab): carry on from now rather than rush.
        if (due() < performance.now() - 500) clock += performance.now() - due();
        run.timer = setTimeout(tick, Math.max(0, due() - performance.now()));
      };
      tick();
    });
  }

  // ---- webcam ----------------------------------------------------------------

  for (const [k, preset] of WEBCAM_PRESETS.entries()) ui.preset.add(new Option(preset.name, String(k)));
  ui.preset.add(new Option('Custom', 'custom'));
  const intrinsicFields = ['width', 'height', 'fx', 'fy', 'cx', 'cy'].map((name) => [name, $(`camera-${name}`)]);
  function applyPreset() {
    const preset = WEBCAM_PRESETS[Number(ui.preset.value)];
    if (!preset) return;
    const values = { ...preset, cx: (preset.width - 1) / 2, cy: (preset.height - 1) / 2 };
    for (const [name, field] of intrinsicFields) field.value = String(values[name]);
  }
  ui.preset.addEventListener('change', applyPreset);
  for (const [, field] of intrinsicFields) field.addEventListener('input', () => { ui.preset.value = 'custom'; });
  applyPreset();

  ui.webcam.addEventListener('click', () => {
    stopSource();
    ui.playback.hidden = true;
    ui.settings.hidden = false;
  });
  $('webcam-cancel').addEventListener('click', () => { ui.settings.hidden = true; });
  ui.settings.addEventListener('submit', (e) => {
    e.preventDefault();
    const camera = Object.fromEntries(intrinsicFields.map(([name, field]) => [name, Number(field.value)]));
    camera.width = Math.round(camera.width);
    camera.height = Math.round(camera.height);
    startWebcam(camera, $('glove').value, $('handedness').value, $('encoding').value);
  });

  // The webcam's frames, cropped to the camera's aspect and scaled to its
  // size (the service checks image size against the intrinsics), sent as
  // JPEG or raw RGBA while at most two frames are on their way.
  function startWebcam(camera, glove, handedness, encoding) {
    return start(ui.webcam, async () => {
      if (!navigator.mediaDevices || !navigator.mediaDevices.getUserMedia) {
        throw new Error('This browser offers no camera here (a camera needs https or localhost).');
      }
      const media = await navigator.mediaDevices.getUserMedia({
        audio: false,
        video: { width: { ideal: camera.width }, height: { ideal: camera.height } },
      });
      const video = document.createElement('video');
      video.muted = true;
      video.playsInline = true;
      video.srcObject = media;
      const run = {
        stop: () => {
          clearInterval(run.timer);
          for (const track of media.getTracks()) track.stop();
          if (run.link) run.link.close();
        },
      };
      source = run;
      await video.play();
      const link = await openLive({ camera, hand: { handedness }, glove });
      if (source !== run) { link.close(); return; }
      run.link = link;
      const { stream } = link;
      resetViews(camera);
      const canvas = document.createElement('canvas');
      canvas.width = camera.width;
      canvas.height = camera.height;
      const context = canvas.getContext('2d', { willReadFrequently: encoding === 'rgba' });
      view.image = canvas;
      // One reusable raw frame: the 24-byte GTRGBA01 header, then the pixels.
      const raw = encoding === 'rgba' ? new ArrayBuffer(24 + camera.width * camera.height * 4) : null;
      if (raw) {
        const header = new DataView(raw);
        [...'GTRGBA01'].forEach((c, k) => header.setUint8(k, c.charCodeAt(0)));
        header.setUint32(8, camera.width, true);
        header.setUint32(12, camera.height, true);
      }
      const started = performance.now();
      let encodingBusy = false;
      run.timer = setInterval(() => {
        if (source !== run || !video.videoWidth) return;
        const aspect = camera.width / camera.height;
        let sw = video.videoWidth, sh = video.videoHeight;
        if (sw / sh > aspect) sw = sh * aspect; else sh = sw / aspect;
        context.drawImage(video, (video.videoWidth - sw) / 2, (video.videoHeight - sh) / 2, sw, sh, 0, 0, camera.width, camera.height);
        requestDraw();
        if (encodingBusy || stream.inFlight >= 2 || stream.buffered > 4 * camera.width * camera.height) return;
        if (raw) {
          new DataView(raw).setFloat64(16, (performance.now() - started) / 1000, true);
          new Uint8Array(raw, 24).set(context.getImageData(0, 0, camera.width, camera.height).data);
          stream.sendImage(raw);
        } else {
          encodingBusy = true;
          canvas.toBlob((blob) => {
            encodingBusy = false;
            if (blob && source === run) stream.sendImage(blob);
          }, 'image/jpeg', 0.85);
        }
      }, 1000 / 30);
    });
  }

  // ---- uploaded sequences ---------------------------------------------------------

  ui.open.addEventListener('click', () => ui.fileInput.click());
  ui.fileInput.addEventListener('change', () => {
    if (ui.fileInput.files.length) openFiles([...ui.fileInput.files]);
    ui.fileInput.value = '';
  });
  let dragDepth = 0;
  window.addEventListener('dragenter', (e) => { e.preventDefault(); dragDepth += 1; ui.dropZone.hidden = false; });
  window.addEventListener('dragleave', () => { dragDepth = Math.max(0, dragDepth - 1); if (!dragDepth) ui.dropZone.hidden = true; });
  window.addEventListener('dragover', (e) => e.preventDefault());
  window.addEventListener('drop', (e) => {
    e.preventDefault();
    dragDepth = 0;
    ui.dropZone.hidden = true;
    if (e.dataTransfer && e.dataTransfer.files.length) openFiles([...e.dataTransfer.files]);
  });

  const baseName = (path) => path.split(/[\\/]/).pop();

  const sleep = (ms) => new Promise((resolve) => setTimeout(resolve, ms));

  // A sequence file (and the images it names) uploaded as a job, its
  // progress shown, then its descriptors played back with a scrubber.
  function openFiles(files) {
    return start(null, async () => {
      const file = files.find((f) => /\.json$/i.test(f.name) || f.type === 'application/json');
      if (!file) throw new Error('Drop a sequence file (.json), with the images it names if it has any.');
      const text = await file.text();
      let sequence;
      try {
        sequence = JSON.parse(text);
      } catch (error) {
        throw new Error(`${file.name} is not JSON: ${error.message}`);
      }
      if (!sequence || typeof sequence !== 'object' || !sequence.camera || !Array.isArray(sequence.frames) || !sequence.frames.length) {
        throw new Error(`${file.name} is not a sequence file: it needs a camera and frames`);
      }
      const images = new Map(files.filter((f) => f !== file).map((f) => [f.name, f]));
      const imageFor = (path) => images.get(path) || images.get(baseName(path));
      let body = text;
      const named = [...new Set(sequence.frames.filter((f) => f.image && !f.image_base64).map((f) => f.image))];
      if (named.length) {
        const absent = named.filter((path) => !imageFor(path));
        if (absent.length) throw new Error(`Drop the images with the sequence: ${absent.slice(0, 3).join(', ')}${absent.length > 3 ? '…' : ''} missing`);
        body = new FormData();
        body.append('sequence', new Blob([text], { type: 'application/json' }), file.name);
        for (const path of named) body.append(path, imageFor(path), baseName(path));
      }
      const run = {
        urls: [],
        stop: () => {
          run.stopped = true;
          cancelAnimationFrame(run.frame);
          if (run.keys) window.removeEventListener('keydown', run.keys);
          for (const url of run.urls) URL.revokeObjectURL(url);
        },
      };
      source = run;
      resetViews(sequence.camera);
      ui.playback.hidden = false;
      ui.job.hidden = false;
      ui.player.hidden = true;
      const progress = (label, share) => {
        ui.jobLabel.textContent = `${label} ${Math.round(share * 100)}%`;
        ui.jobProgress.value = share;
      };
      progress(`Uploading ${file.name}`, 0);
      setStatus('uploading');
      const job = await client.uploadSequence(body, { onProgress: (share) => progress(`Uploading ${file.name}`, share) });
      setStatus('fitting');
      let state;
      for (;;) {
        state = await client.job(job);
        progress(`Fitting ${state.frames_done} / ${state.frames} frames`, state.progress);
        if (state.state === 'done' || state.state === 'failed' || run.stopped) break;
        await sleep(150);
      }
      if (run.stopped) return;
      if (state.state === 'failed') throw new Error(`The job failed: ${state.error || 'no reason given'}`);
      const descriptors = await client.jobDescriptors(job);
      if (run.stopped) return;
      ui.frames.textContent = String(descriptors.length);
      ui.job.hidden = true;
      play(run, sequence, descriptors, imageFor);
    });
  }

  // Playback: the scrubber picks a frame; playing follows the timestamps.
  function play(run, sequence, descriptors, imageFor) {
    const frames = sequence.frames;
    const loaded = new Map();
    const imageOf = (i) => {
      const frame = frames[i];
      if (!frame || (!frame.image && !frame.image_base64)) return null;
      if (!loaded.has(i)) {
        const picture = new Image();
        if (frame.image_base64) {
          const type = frame.image_base64.startsWith('/9j/') ? 'image/jpeg' : 'image/png';
          picture.src = `data:${type};base64,${frame.image_base64}`;
        } else {
          const url = URL.createObjectURL(imageFor(frame.image));
          run.urls.push(url);
          picture.src = url;
        }
        picture.onload = requestDraw;
        loaded.set(i, picture);
      }
      return loaded.get(i);
    };
    const last = descriptors.length - 1;
    ui.player.hidden = false;
    ui.scrubber.max = String(last);
    view.series = descriptors;
    let index = 0, playing = true, playedFrom = performance.now(), startT = descriptors[0].t;
    const rate = last > 0 ? last / Math.max(1e-6, descriptors[last].t - descriptors[0].t) : NaN;
    const show = (i) => {
      index = i;
      const d = descriptors[i];
      view.descriptor = d;
      view.seriesEnd = i;
      view.markers = frames[i] ? frames[i].markers || null : null;
      view.truth = frames[i] && frames[i].truth ? frames[i].truth.joints : null;
      view.image = imageOf(i);
      // Load a few frames ahead so playing does not flash empty frames.
      for (let k = i + 1; k <= Math.min(last, i + 3); k++) imageOf(k);
      ui.scrubber.value = String(i);
      ui.position.textContent = `${i + 1} / ${descriptors.length} · ${d.t.toFixed(2)} s`;
      showQuality(d, playing ? rate : NaN, NaN);
      requestDraw();
    };
    const step = () => {
      if (run.stopped || !playing) return;
      const t = startT + (performance.now() - playedFrom) / 1000;
      let i = index;
      while (i < last && descriptors[i + 1].t <= t) i += 1;
      if (i !== index) show(i);
      if (index === last) {
        setPlaying(false);
        return;
      }
      run.frame = requestAnimationFrame(step);
    };
    const setPlaying = (on) => {
      playing = on;
      ui.play.textContent = on ? 'Pause' : 'Play';
      if (on) {
        if (index === last) show(0);
        playedFrom = performance.now();
        startT = descriptors[index].t;
        run.frame = requestAnimationFrame(step);
      } else {
        cancelAnimationFrame(run.frame);
      }
    };
    ui.play.onclick = () => { if (!run.stopped) setPlaying(!playing); };
    // Space plays or pauses, the arrow keys step one frame.
    run.keys = (e) => {
      if (run.stopped || e.target.closest('input, select, textarea, button')) return;
      if (e.key === ' ') setPlaying(!playing);
      else if (e.key === 'ArrowLeft' || e.key === 'ArrowRight') {
        setPlaying(false);
        show(Math.min(last, Math.max(0, index + (e.key === 'ArrowLeft' ? -1 : 1))));
      } else return;
      e.preventDefault();
    };
    window.addEventListener('keydown', run.keys);
    ui.scrubber.oninput = () => {
      if (run.stopped) return;
      setPlaying(false);
      show(Number(ui.scrubber.value));
    };
    show(0);
    setPlaying(true);
  }

  ui.demo.addEventListener('click', startDemo);
  ui.stop.addEventListener('click', () => {
    stopSource();
    ui.settings.hidden = true;
    ui.playback.hidden = true;
  });
  window.addEventListener('resize', requestDraw);
  // Leaving the page ends its session rather than leaving it to expire.
  window.addEventListener('pagehide', stopSource);
  requestDraw();
  if (new URLSearchParams(location.search).get('demo') === '1') startDemo();
})();
