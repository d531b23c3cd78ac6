// Line plots drawn as SVG: one or more traces over time, axis labels with units, and a
// cursor line the playback moves. Clicking or dragging on a plot seeks the playback.

import { add, h, s } from '../dom.js';

const W = 360;
const H = 150;
const PAD = { left: 46, right: 8, top: 8, bottom: 22 };

function extent(series) {
  let lo = Infinity;
  let hi = -Infinity;
  let t0 = Infinity;
  let t1 = -Infinity;
  for (const { t, y, band } of series) {
    for (let i = 0; i < y.length; i += 1) {
      if (!Number.isFinite(y[i])) continue;
      const b = band && Number.isFinite(band[i]) ? band[i] : 0;
      lo = Math.min(lo, y[i] - b);
      hi = Math.max(hi, y[i] + b);
      t0 = Math.min(t0, t[i]);
      t1 = Math.max(t1, t[i]);
    }
  }
  if (!Number.isFinite(lo)) return null;
  if (hi - lo < 1e-9) {
    lo -= 1;
    hi += 1;
  }
  const margin = (hi - lo) * 0.06;
  return { lo: lo - margin, hi: hi + margin, t0, t1: t1 > t0 ? t1 : t0 + 1 };
}

/** An SVG path for one trace; NaN samples break the line. */
function tracePath(t, y, x, yOf) {
  let d = '';
  let pen = false;
  for (let i = 0; i < y.length; i += 1) {
    if (!Number.isFinite(y[i])) {
      pen = false;
      continue;
    }
    d += `${pen ? 'L' : 'M'}${x(t[i]).toFixed(1)},${yOf(y[i]).toFixed(1)}`;
    pen = true;
  }
  return d;
}

/** An SVG path of the band y ± band around one trace: one closed shape per finite run. */
export function bandPath(t, y, band, x, yOf) {
  let d = '';
  let i = 0;
  while (i < y.length) {
    while (i < y.length && !(Number.isFinite(y[i]) && Number.isFinite(band[i]))) i += 1;
    const start = i;
    while (i < y.length && Number.isFinite(y[i]) && Number.isFinite(band[i])) i += 1;
    if (i - start < 2) continue;
    for (let j = start; j < i; j += 1) {
      d += `${j === start ? 'M' : 'L'}${x(t[j]).toFixed(1)},${yOf(y[j] + band[j]).toFixed(1)}`;
    }
    for (let j = i - 1; j >= start; j -= 1) d += `L${x(t[j]).toFixed(1)},${yOf(y[j] - band[j]).toFixed(1)}`;
    d += 'Z';
  }
  return d;
}

function tick(value) {
  const a = Math.abs(value);
  return a >= 100 ? value.toFixed(0) : a >= 1 ? value.toFixed(1) : value.toFixed(2);
}

/**
 * series: [{label, t: Float64Array, y: Float64Array, color, dashed, band}], `band` (optional):
 * the stated 1-sigma per sample, drawn shaded around the trace. Returns {el, setCursor(t)}.
 * `onSeek(t)` is called with the time under the pointer.
 */
export function linePlot({ title, unit, series, onSeek = null, testId = null }) {
  const box = extent(series);
  const innerW = W - PAD.left - PAD.right;
  const innerH = H - PAD.top - PAD.bottom;
  const svg = s('svg', { class: 'plot', viewBox: `0 0 ${W} ${H}`, role: 'img', 'aria-label': `${title} (${unit})` });
  const figure = h(
    'figure',
    { class: 'plot-card', dataset: testId ? { plot: testId } : {} },
    h('figcaption', {}, h('span', { class: 'plot-title' }, title), ` (${unit})`, legend(series)),
    svg,
  );
  if (!box) {
    svg.append(s('text', { x: W / 2, y: H / 2, 'text-anchor': 'middle', class: 'axis-label' }, 'no data'));
    return { el: figure, setCursor() {} };
  }
  const x = (t) => PAD.left + ((t - box.t0) / (box.t1 - box.t0)) * innerW;
  const yOf = (v) => PAD.top + (1 - (v - box.lo) / (box.hi - box.lo)) * innerH;
  const mid = (box.lo + box.hi) / 2;
  add(
    svg,
    s('rect', { x: PAD.left, y: PAD.top, width: innerW, height: innerH, class: 'plot-bg' }),
    box.lo < 0 && box.hi > 0
      ? s('line', { x1: PAD.left, x2: W - PAD.right, y1: yOf(0), y2: yOf(0), class: 'zero' })
      : null,
    [box.hi, mid, box.lo].map((v) =>
      s('text', { x: PAD.left - 4, y: yOf(v) + 3, 'text-anchor': 'end', class: 'axis-label' }, tick(v)),
    ),
    s('text', { x: PAD.left, y: H - 6, class: 'axis-label' }, `${box.t0.toFixed(2)} s`),
    s('text', { x: W - PAD.right, y: H - 6, 'text-anchor': 'end', class: 'axis-label' }, `${box.t1.toFixed(2)} s`),
    s('text', { x: PAD.left + innerW / 2, y: H - 6, 'text-anchor': 'middle', class: 'axis-label' }, 'time (s)'),
    series
      .filter((ser) => ser.band)
      .map((ser) =>
        s('path', { d: bandPath(ser.t, ser.y, ser.band, x, yOf), class: 'band', fill: ser.color, dataset: { label: ser.label } }),
      ),
    series.map((ser) =>
      s('path', {
        d: tracePath(ser.t, ser.y, x, yOf),
        class: `trace${ser.dashed ? ' dashed' : ''}`,
        stroke: ser.color,
        dataset: { label: ser.label },
      }),
    ),
  );
  const cursor = s('line', { y1: PAD.top, y2: H - PAD.bottom, x1: -10, x2: -10, class: 'cursor' });
  svg.append(cursor);
  if (onSeek) {
    const seek = (event) => {
      const rect = svg.getBoundingClientRect();
      const px = ((event.clientX - rect.left) / rect.width) * W;
      const t = box.t0 + ((px - PAD.left) / innerW) * (box.t1 - box.t0);
      onSeek(Math.min(box.t1, Math.max(box.t0, t)));
    };
    svg.addEventListener('pointerdown', (event) => {
      svg.setPointerCapture(event.pointerId);
      seek(event);
    });
    svg.addEventListener('pointermove', (event) => {
      if (svg.hasPointerCapture(event.pointerId)) seek(event);
    });
  }
  return {
    el: figure,
    setCursor(t) {
      const px = t >= box.t0 && t <= box.t1 ? x(t) : -10;
      cursor.setAttribute('x1', px);
      cursor.setAttribute('x2', px);
      cursor.dataset.t = String(t); // the time it marks, for the browser tests
    },
  };
}

function legend(series) {
  if (series.length < 2) return null;
  return h(
    'span',
    { class: 'legend' },
    series.map((ser) =>
      h('span', { class: `key${ser.dashed ? ' dashed' : ''}`, style: { '--key': ser.color } }, ser.label),
    ),
  );
}
