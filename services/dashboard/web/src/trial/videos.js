// The trial's camera videos, each with its 2D keypoints drawn over it on a canvas, on the
// playback clock the 3D view and the plots share. Paused, every video is seeked to the
// clock's frame; playing, the first video plays and drives the clock (so the 3D view waits
// when a video stalls) and the others are kept on it. The overlay draws the frame a video
// shows: the clock's when paused, the presented frame's (requestVideoFrameCallback) playing.
//
// Time: frame 0 of the 3D keypoints is frame `first_frame` of each camera's video (the sync
// step's trim, from GET /runs/{id}/keypoints-2d). Frame f is asked for at the middle of its
// display interval, (f + 0.5) / fps, so rounding of container timestamps cannot show f - 1.

import { h, replace } from '../dom.js';
import { SEGMENTS } from './segments.js';

/** Below this confidence a keypoint (and its edges) is not drawn; the pipeline's own default
 * for triangulation (RunConfig.triangulation.min_confidence). */
export const HIDE_BELOW = 0.2;
/** Between HIDE_BELOW and this, keypoints and edges are drawn faint. */
export const FAINT_BELOW = 0.5;
const RESYNC_S = 0.08; // a playing video further than this from the clock is seeked back
const COLORS = { R: '#ff8a1f', L: '#2fa8ff', C: '#f4f4f4' };

// --- time <-> frame (pure) ------------------------------------------------------------------

/** The camera frame shown at clock time `t` (s): `t0` is the 3D timeline's first time. */
export function cameraFrame(t, { t0 = 0, fps, firstFrame = 0 }) {
  return firstFrame + Math.round((t - t0) * fps);
}

/** The video time (s) that shows camera frame `frame`: the middle of its interval. */
export function videoTimeOf(frame, fps) {
  return (frame + 0.5) / fps;
}

/** The frame a video time from videoTimeOf() (or a playing video's currentTime) lies in. */
export function frameAtVideoTime(seconds, fps) {
  return Math.floor(seconds * fps + 1e-6);
}

/** The frame whose presentation timestamp is `pts` (requestVideoFrameCallback's mediaTime;
 * containers round timestamps, e.g. to 1 ms in WebM, so round rather than floor). */
export function frameAtPts(pts, fps) {
  return Math.round(pts * fps);
}

/** The clock time (s) at which a video shows `seconds`: the inverse of cameraFrame/videoTimeOf. */
export function clockTimeOf(seconds, { t0 = 0, fps, firstFrame = 0 }) {
  return t0 + (seconds * fps - 0.5 - firstFrame) / fps;
}

// --- overlay geometry (pure) ----------------------------------------------------------------

/** How a `srcW`x`srcH` video sits in a `boxW`x`boxH` element with object-fit: contain:
 * video pixel (u, v) is displayed at (dx + u * scale, dy + v * scale). */
export function containFit(srcW, srcH, boxW, boxH) {
  if (!(srcW > 0 && srcH > 0 && boxW > 0 && boxH > 0)) return { scale: 0, dx: 0, dy: 0 };
  const scale = Math.min(boxW / srcW, boxH / srcH);
  return { scale, dx: (boxW - srcW * scale) / 2, dy: (boxH - srcH * scale) / 2 };
}

/** The box around every keypoint drawn over the whole trial, in video pixels, or null. */
export function subjectBox(rows) {
  let u0 = Infinity;
  let v0 = Infinity;
  let u1 = -Infinity;
  let v1 = -Infinity;
  for (const frame of rows ?? []) {
    for (const [u, v, c] of frame) {
      if (u === null || v === null || !(c >= HIDE_BELOW)) continue;
      u0 = Math.min(u0, u);
      v0 = Math.min(v0, v);
      u1 = Math.max(u1, u);
      v1 = Math.max(v1, v);
    }
  }
  return u0 <= u1 ? { u0, v0, u1, v1 } : null;
}

/** A fit like containFit's that shows `box` (video pixels, padded by `pad` of its size on
 * each side) as large as the element allows, centred: never smaller than the whole video
 * contained, nor more than `maxZoom` times that. */
export function zoomFit(box, srcW, srcH, boxW, boxH, { pad = 0.12, maxZoom = 4 } = {}) {
  const whole = containFit(srcW, srcH, boxW, boxH);
  if (!box || whole.scale === 0) return whole;
  const w = Math.max(box.u1 - box.u0, 1) * (1 + 2 * pad);
  const h = Math.max(box.v1 - box.v0, 1) * (1 + 2 * pad);
  const scale = Math.min(Math.max(Math.min(boxW / w, boxH / h), whole.scale), whole.scale * maxZoom);
  const cu = (box.u0 + box.u1) / 2;
  const cv = (box.v0 + box.v1) / 2;
  return { scale, dx: boxW / 2 - cu * scale, dy: boxH / 2 - cv * scale };
}

/** The CSS transform (origin top-left) that moves a video laid out at fit `from` to `to`. */
export function transformBetween(from, to) {
  if (!(from.scale > 0)) return { zoom: 1, tx: 0, ty: 0 };
  const zoom = to.scale / from.scale;
  return { zoom, tx: to.dx - zoom * from.dx, ty: to.dy - zoom * from.dy };
}

function side(name) {
  if (name.startsWith('R')) return 'R';
  if (name.startsWith('L')) return 'L';
  return 'C';
}

function alphaOf(confidence) {
  if (!(confidence >= HIDE_BELOW)) return 0;
  return confidence < FAINT_BELOW ? 0.35 : 1;
}

/**
 * What to draw for one frame. `frame`: [[u, v, confidence], ...] in `names` order (u, v null
 * when not found). Returns display-space points {name, x, y, alpha, side} and edges
 * {x1, y1, x2, y2, alpha, side} (the fainter end's alpha), hidden ones left out.
 */
export function overlayShapes(frame, names, fit) {
  const points = new Map();
  (frame ?? []).forEach(([u, v, c], i) => {
    const alpha = u === null || v === null ? 0 : alphaOf(c);
    if (alpha === 0) return;
    const name = names[i];
    points.set(name, { name, x: fit.dx + u * fit.scale, y: fit.dy + v * fit.scale, alpha, side: side(name) });
  });
  const edges = [];
  for (const [a, b] of SEGMENTS) {
    const p = points.get(a);
    const q = points.get(b);
    if (!p || !q) continue;
    const edgeSide = p.side === q.side ? p.side : 'C';
    edges.push({ x1: p.x, y1: p.y, x2: q.x, y2: q.y, alpha: Math.min(p.alpha, q.alpha), side: edgeSide });
  }
  return { points: [...points.values()], edges };
}

// --- drawing ----------------------------------------------------------------------------------

function draw(canvas, shapes) {
  const dpr = window.devicePixelRatio || 1;
  const g = canvas.getContext('2d');
  g.setTransform(1, 0, 0, 1, 0, 0);
  g.clearRect(0, 0, canvas.width, canvas.height);
  g.setTransform(dpr, 0, 0, dpr, 0, 0);
  g.lineCap = 'round';
  for (const e of shapes.edges) {
    g.globalAlpha = e.alpha * 0.9;
    g.strokeStyle = 'rgba(0, 0, 0, 0.55)';
    g.lineWidth = 3.5;
    g.beginPath();
    g.moveTo(e.x1, e.y1);
    g.lineTo(e.x2, e.y2);
    g.stroke();
    g.strokeStyle = COLORS[e.side];
    g.lineWidth = 1.6;
    g.stroke();
  }
  // Rings, not dots, so the detected spot stays visible inside them.
  for (const p of shapes.points) {
    g.globalAlpha = p.alpha;
    g.beginPath();
    g.arc(p.x, p.y, 4.5, 0, 2 * Math.PI);
    g.strokeStyle = 'rgba(0, 0, 0, 0.6)';
    g.lineWidth = 3;
    g.stroke();
    g.strokeStyle = COLORS[p.side];
    g.lineWidth = 1.5;
    g.stroke();
  }
  g.globalAlpha = 1;
}

// --- one camera -------------------------------------------------------------------------------

/** Signed video links expire within minutes; one that has (or nearly has) is renewed. */
const RENEW_MARGIN_MS = 60_000;

function createTile(video, keypoints, names, t0, renew) {
  const fps = keypoints?.fps ?? video.fps ?? 30;
  const timing = { t0, fps, firstFrame: keypoints?.first_frame ?? 0 };
  const el = h('video', {
    class: 'camera-video',
    muted: true,
    playsinline: true,
    preload: 'auto',
    'aria-label': `camera ${video.camera}`,
  });
  el.muted = true; // the attribute alone is not the property
  el.src = video.url;
  const canvas = h('canvas', { class: 'video-overlay', 'aria-hidden': 'true' });
  const box = h('div', { class: 'video-box' }, el, canvas);
  if (video.width && video.height) box.style.setProperty('aspect-ratio', `${video.width} / ${video.height}`);
  const caption = h('span', { class: 'video-frame muted small' });
  const error = h('p', { class: 'form-error small', role: 'alert' });
  const tile = h(
    'figure',
    { class: 'video-tile', dataset: { camera: video.camera } },
    box,
    h('figcaption', {}, h('strong', {}, video.camera), ' ', caption),
    error,
  );
  let overlay = true;
  let drawnFrame = null;
  let playbackRate = 1;
  const start = () => {
    el.playbackRate = playbackRate;
    el.play().catch(() => {}); // a refused play() leaves the clock free-running
  };

  const subject = subjectBox(keypoints?.keypoints);
  let zoomed = false;

  /** Where video pixels are shown; zoomed, the <video> is moved there with a transform. */
  const layoutFit = () => {
    const size = [el.videoWidth || video.width, el.videoHeight || video.height, box.clientWidth, box.clientHeight];
    const whole = containFit(...size);
    const fit = zoomed ? zoomFit(subject, ...size) : whole;
    const { zoom, tx, ty } = transformBetween(whole, fit);
    if (zoom === 1 && tx === 0 && ty === 0) el.style.removeProperty('transform');
    else el.style.setProperty('transform', `translate(${tx}px, ${ty}px) scale(${zoom})`);
    return fit;
  };

  const render = (frame) => {
    drawnFrame = frame;
    const rows = keypoints?.keypoints;
    const inRange = rows && frame >= 0 && frame < rows.length;
    const fit = layoutFit();
    const shapes = overlay && inRange ? overlayShapes(rows[frame], names, fit) : { points: [], edges: [] };
    draw(canvas, shapes);
    canvas.dataset.frame = String(frame);
    canvas.dataset.drawn = String(shapes.points.length);
    replace(caption, `frame ${frame + 1}${video.frame_count ? ` / ${video.frame_count}` : ''}`, keypoints ? '' : ' · no 2D keypoints');
  };

  const resize = () => {
    const dpr = window.devicePixelRatio || 1;
    canvas.width = Math.round(box.clientWidth * dpr);
    canvas.height = Math.round(box.clientHeight * dpr);
    if (drawnFrame !== null) render(drawnFrame);
  };
  const observer = new ResizeObserver(resize);
  observer.observe(box);
  el.addEventListener('loadedmetadata', resize);
  let renewing = false;
  el.addEventListener('error', async () => {
    // A link that lapsed while the page stayed open answers 403: fetch a fresh one and carry
    // on (the clock's next follow() seeks the new source back to its frame).
    const lapsed = Date.now() >= Date.parse(video.url_expires_at) - RENEW_MARGIN_MS;
    if (renew && lapsed && !renewing) {
      renewing = true;
      const fresh = await renew(video.camera).catch(() => null);
      renewing = false;
      if (fresh?.url) {
        video = fresh;
        el.src = fresh.url;
        replace(error);
        return;
      }
    }
    replace(error, `cannot play this video (${el.error?.message || `media error ${el.error?.code}`})`);
  });

  // While playing, draw the frame actually presented.
  let frameCallback = 0;
  const onPresented = (_now, meta) => {
    if (!el.paused) render(frameAtPts(meta.mediaTime, fps));
    frameCallback = el.requestVideoFrameCallback(onPresented);
  };
  if (el.requestVideoFrameCallback) frameCallback = el.requestVideoFrameCallback(onPresented);

  return {
    tile,
    video: el,
    timing,
    /** Follow the clock: seek when paused (or drifted), draw the clock's frame when paused. */
    follow(t, playing) {
      const frame = cameraFrame(t, timing);
      const target = videoTimeOf(frame, fps);
      if (!playing) {
        if (!el.paused) el.pause();
        if (Math.abs(el.currentTime - target) > 0.25 / fps) el.currentTime = target;
        render(frame);
      } else {
        if (Math.abs(el.currentTime - target) > RESYNC_S) el.currentTime = target;
        if (el.paused) start(); // e.g. it ended and the clock looped
      }
    },
    play(speed) {
      playbackRate = speed;
      start();
    },
    /** The clock time this video is at, or null when it cannot drive the clock. */
    clockTime() {
      if (el.paused || el.ended || el.seeking || el.readyState < 3) return null;
      return clockTimeOf(el.currentTime, timing);
    },
    setOverlay(on) {
      overlay = on;
      if (drawnFrame !== null) render(drawnFrame);
    },
    setZoom(on) {
      zoomed = on && subject !== null;
      if (drawnFrame !== null) render(drawnFrame);
    },
    dispose() {
      observer.disconnect();
      if (frameCallback && el.cancelVideoFrameCallback) el.cancelVideoFrameCallback(frameCallback);
      el.pause();
      el.removeAttribute('src');
      el.load();
    },
  };
}

// --- the panel --------------------------------------------------------------------------------

/**
 * `videos`: GET /trials/{id}/videos' data; `keypoints`: GET /runs/{id}/keypoints-2d (or null);
 * `playback`: the page's clock (createPlayback); `t0`: its first time.
 */
export function videosPanel({ videos, keypoints, playback, t0, renew = null }) {
  const names = keypoints?.keypoint_names ?? [];
  const byCamera = new Map((keypoints?.cameras ?? []).map((c) => [c.camera, c]));
  const tiles = videos.map((v) => createTile(v, byCamera.get(v.camera) ?? null, names, t0, renew));
  const grid = h('div', { class: 'video-grid', id: 'video-grid' }, tiles.map((t) => t.tile));

  const picker = h(
    'select',
    { id: 'video-camera', 'aria-label': 'Cameras shown' },
    h('option', { value: '' }, 'All cameras'),
    videos.map((v) => h('option', { value: v.camera }, v.camera)),
  );
  const layout = () => {
    const chosen = picker.value;
    for (const t of tiles) t.tile.hidden = Boolean(chosen) && t.tile.dataset.camera !== chosen;
    grid.classList.toggle('single', Boolean(chosen) || tiles.length === 1);
  };
  picker.addEventListener('change', layout);
  layout();

  const overlayBox = h('input', { type: 'checkbox', id: 'video-overlay-toggle' });
  overlayBox.checked = true;
  overlayBox.addEventListener('change', () => tiles.forEach((t) => t.setOverlay(overlayBox.checked)));
  // Zoomed to the subject by default: in a wide shot the skeleton is a few dozen pixels tall.
  const zoomBox = h('input', { type: 'checkbox', id: 'video-zoom-toggle' });
  zoomBox.checked = true;
  zoomBox.addEventListener('change', () => tiles.forEach((t) => t.setZoom(zoomBox.checked)));
  tiles.forEach((t) => t.setZoom(true));

  let playing = false;
  const unsubscribe = playback.subscribe((t) => tiles.forEach((tile) => tile.follow(t, playing)));
  const unwatch = playback.onState(({ playing: on, speed }) => {
    playing = on;
    if (on) tiles.forEach((tile) => tile.play(speed));
    playback.setDriver(on && tiles.length ? () => tiles[0].clockTime() : null);
    if (!on) tiles.forEach((tile) => tile.follow(playback.time(), false));
  });

  const trimNote =
    keypoints && keypoints.cameras.some((c) => c.first_frame === null)
      ? h('p', { class: 'muted small' }, 'The sync trim is known once the run has finished; until then frame 0 is assumed.')
      : null;
  const el = h(
    'div',
    { class: 'videos', id: 'videos' },
    h(
      'div',
      { class: 'video-controls' },
      picker,
      keypoints ? h('label', { class: 'inline' }, overlayBox, ' 2D keypoints') : null,
      keypoints ? h('label', { class: 'inline' }, zoomBox, ' zoom to the subject') : null,
      !keypoints ? h('span', { class: 'muted small' }, 'The 2D keypoints appear here once the pose step has run.') : h(
        'span',
        { class: 'muted small legend' },
        h('span', { class: 'swatch right' }),
        'right ',
        h('span', { class: 'swatch left' }),
        'left · faint: confidence under ',
        String(FAINT_BELOW),
        ', hidden under ',
        String(HIDE_BELOW),
      ),
    ),
    grid,
    trimNote,
  );
  return {
    el,
    dispose() {
      unsubscribe();
      unwatch();
      playback.setDriver(null);
      tiles.forEach((t) => t.dispose());
    },
  };
}
