// The dynamics card of the trial page: the ground reaction forces (GRF) and joint moments the
// run's dynamics step estimated (dynamics.json), with the playback cursor, and a line with the
// solve. No card when the run's dynamics were off (settings dynamics.mode "off": the run has
// no such step) or the trial is static; when the step failed, its error (the kinematics above
// stay as for a done run).

import { card, formatNumber, h, replace } from '../dom.js';
import { dofTitle, splitSide } from './dofs.js';
import { linePlot } from './plots.js';

const SIDE_COLORS = { r: '#c0392b', l: '#1f5fbf', null: '#23395d' };
const SUM_COLOR = '#23395d';
const SIDES = { r: 'right', l: 'left' };
/** The GRF components in the lab's ground frame: y up, x forward, z right. */
const COMPONENTS = [
  { axis: 'y', id: 'grf_vertical', title: 'Vertical GRF' },
  { axis: 'x', id: 'grf_fore_aft', title: 'Fore-aft GRF (+ forward)' },
  { axis: 'z', id: 'grf_medio_lateral', title: 'Medio-lateral GRF (+ right)' },
];
/** The moments plotted at first; the others are one click away. */
export const DEFAULT_MOMENTS = ['hip_flexion', 'knee_angle', 'ankle_angle'];
const MOMENT_TITLES = { hip_flexion: 'Hip flexion', knee_angle: 'Knee', ankle_angle: 'Ankle' };

/** The run's dynamics step, or null when the run does none: no run, a static trial, or
 * dynamics off in the run's settings (read from the settings: a run queued before the step
 * existed lists none either way). */
export function dynamicsStep(run, trialKind) {
  const mode = run?.settings?.dynamics?.mode ?? 'off';
  if (trialKind === 'static' || mode === 'off') return null;
  return run.steps?.find((step) => step.name === 'dynamics') ?? null;
}

/** "%BW*ht" -> "%BW·ht", "N*m" -> "N·m". */
export function unitLabel(unit) {
  return typeof unit === 'string' ? unit.replace(/\*/g, '·') : '';
}

/** A JSON number as a number; null (NaN or Inf written out) as NaN. */
const num = (v) => (typeof v === 'number' ? v : NaN);

/** The two feet's sum per sample of one component (NaN where either foot is missing). */
export function footSum(grf, axis) {
  const r = grf?.r?.[axis] ?? [];
  const l = grf?.l?.[axis] ?? [];
  const n = Math.min(r.length, l.length);
  return Float64Array.from({ length: n }, (_, i) => num(r[i]) + num(l[i]));
}

/** The mean of the finite samples of `y` whose time lies in [start, end] (all samples when
 * `window` is missing); NaN when there are none. */
export function windowMean(t, y, window = null) {
  const [start, end] = window ?? [-Infinity, Infinity];
  let sum = 0;
  let n = 0;
  for (let i = 0; i < y.length; i += 1) {
    if (!Number.isFinite(y[i]) || t[i] < start - 1e-9 || t[i] > end + 1e-9) continue;
    sum += y[i];
    n += 1;
  }
  return n ? sum / n : NaN;
}

/**
 * The moment plots: [{base, title, columns: [{side, tracking, id}]}], the DEFAULT_MOMENTS
 * first, then every other joint in either series (pelvis residuals left out: forces and
 * moments of the free joint, not joint moments). `tracking`/`id`: the column names, or null.
 */
export function momentLayout(series) {
  const tracking = series?.moments ?? {};
  const id = series?.id_moments ?? {};
  const bases = new Map();
  for (const column of [...Object.keys(tracking), ...Object.keys(id)]) {
    if (column.startsWith('pelvis_')) continue;
    const { base, side } = splitSide(column);
    if (!bases.has(base)) bases.set(base, new Map());
    bases.get(base).set(side, {
      side,
      tracking: column in tracking ? column : null,
      id: column in id ? column : null,
    });
  }
  const order = (base) => {
    const i = DEFAULT_MOMENTS.indexOf(base);
    return i < 0 ? DEFAULT_MOMENTS.length : i;
  };
  const sideOrder = (side) => (side === 'r' ? 0 : side === 'l' ? 1 : 2);
  return [...bases.entries()]
    .map(([base, sides]) => ({
      base,
      title: MOMENT_TITLES[base] ?? dofTitle(base),
      columns: [...sides.values()].sort((a, b) => sideOrder(a.side) - sideOrder(b.side)),
    }))
    .sort((a, b) => order(a.base) - order(b.base));
}

/** The solve line's parts, for the card and its tests. */
export function solveSummary(doc) {
  const [start, end] = doc.window_s ?? [];
  const solved = doc.solved_window_s ?? [];
  return [
    doc.status ?? (doc.success ? 'solved' : 'not solved'),
    `${doc.iterations} iterations`,
    `${formatNumber(doc.solve_s, 1)} s solve`,
    `window ${formatNumber(start, 2)}–${formatNumber(end, 2)} s` +
      (solved.length ? ` (solved ${formatNumber(solved[0], 2)}–${formatNumber(solved[1], 2)} s, ` : ' (') +
      `${doc.mesh_intervals} mesh intervals)`,
    `floor ${formatNumber(doc.floor_height_m, 3)} m`,
    `body weight ${formatNumber(doc.body_weight_n, 0)} N`,
  ];
}

function grfPlots(doc, onSeek) {
  const series = doc.series ?? {};
  const t = series.times_s ?? [];
  const grf = series.grf_pct_bw ?? {};
  return COMPONENTS.map(({ axis, id, title }) => {
    const traces = Object.entries(SIDES)
      .filter(([side]) => grf[side]?.[axis])
      .map(([side, label]) => ({ label, t, y: grf[side][axis].map(num), color: SIDE_COLORS[side] }));
    const sum = footSum(grf, axis);
    traces.push({ label: 'sum', t, y: sum, color: SUM_COLOR, dashed: true });
    const plot = linePlot({ title, unit: '%BW', series: traces, onSeek, testId: id });
    const mean = windowMean(t, sum, doc.window_s);
    // The plotted sum's mean over the window, for the reader (and the browser test).
    plot.el.dataset.meanSumPctBw = Number.isFinite(mean) ? mean.toFixed(3) : 'NaN';
    return plot;
  });
}

function momentPlot(doc, { base, title, columns }, onSeek) {
  const series = doc.series ?? {};
  const traces = [];
  for (const { side, tracking, id } of columns) {
    const name = side ?? '';
    const color = SIDE_COLORS[side];
    if (tracking) {
      const y = series.moments[tracking].map(num);
      traces.push({ label: `${name} · tracking`.trim(), t: series.moments_times_s ?? [], y, color });
    }
    if (id) {
      const y = series.id_moments[id].map(num);
      traces.push({ label: `${name} · ID`.trim(), t: series.id_times_s ?? [], y, color, dashed: true });
    }
  }
  const unit = unitLabel(doc.moment_unit);
  return linePlot({ title, unit, series: traces, onSeek, testId: `moment_${base}` });
}

function solveLine(doc) {
  const peaks = doc.peak_vertical_grf_pct_bw ?? {};
  const vertical = footSum(doc.series?.grf_pct_bw, 'y');
  const mean = windowMean(doc.series?.times_s ?? [], vertical, doc.window_s);
  return [
    h(
      'p',
      {
        class: `small dynamics-solve${doc.success ? '' : ' form-error'}`,
        id: 'dynamics-solve',
        dataset: { success: String(Boolean(doc.success)) },
      },
      solveSummary(doc).join(' · '),
    ),
    h(
      'p',
      { class: 'small', id: 'dynamics-peaks' },
      `Peak vertical GRF: right ${formatNumber(peaks.r, 0)} %BW, left ${formatNumber(peaks.l, 0)} %BW; `,
      `mean of both feet over the window ${formatNumber(mean, 1)} %BW (standing: about 100).`,
    ),
  ];
}

/** The card's contents for a finished step: {el, plots}; `cursorAt()`: the playback's last
 * time (or null), for the plots drawn later. */
function resultPanel(doc, onSeek, cursorAt) {
  const grf = grfPlots(doc, onSeek);
  const layout = momentLayout(doc.series);
  const first = layout.filter((p) => DEFAULT_MOMENTS.includes(p.base));
  const rest = layout.filter((p) => !DEFAULT_MOMENTS.includes(p.base));
  const moments = first.map((p) => momentPlot(doc, p, onSeek));
  const plots = [...grf, ...moments];
  // The other joints' plots are drawn when first opened (there are up to 30).
  const more = rest.length ? h('details', { class: 'dynamics-more', id: 'dynamics-more' }) : null;
  if (more) {
    const grid = h('div', { class: 'plot-grid' });
    more.append(h('summary', {}, `Other joints (${rest.length})`), grid);
    more.addEventListener('toggle', () => {
      if (!more.open || grid.childElementCount) return;
      for (const p of rest) {
        const plot = momentPlot(doc, p, onSeek);
        if (cursorAt() !== null) plot.setCursor(cursorAt());
        plots.push(plot);
        grid.append(plot.el);
      }
    });
  }
  const unit = unitLabel(doc.moment_unit);
  const el = h(
    'div',
    { class: 'dynamics' },
    solveLine(doc),
    h('h3', {}, 'Ground reaction forces (% body weight, on each foot)'),
    h('div', { class: 'plot-grid' }, grf.map((p) => p.el)),
    h('h3', {}, `Joint moments (${unit})`),
    h(
      'p',
      { class: 'muted small' },
      'Solid: the tracking solve’s joint torques; dashed: inverse dynamics with the estimated ' +
        'ground reaction forces.',
    ),
    h('div', { class: 'plot-grid' }, moments.map((p) => p.el)),
    more,
  );
  return { el, plots };
}

/**
 * The dynamics card of a trial of `trialKind`, redrawn by show(run, doc) only when the run's
 * step or its file changes.
 * `el`: the card's box (empty while the run has no dynamics). setCursor(t): the playback's time.
 */
export function dynamicsCard({ trialKind, onSeek = null } = {}) {
  const el = h('div', { id: 'dynamics-card' });
  let plots = [];
  let signature = null;
  let shownDoc = null;
  let cursor = null;
  const setCursor = (t) => {
    cursor = t;
    for (const p of plots) p.setCursor(t);
  };
  const show = (run, doc = null) => {
    const step = dynamicsStep(run, trialKind);
    const progress = Math.round(step?.progress_pct ?? 0);
    const next = JSON.stringify([run?.id, run?.status, step?.status, step?.error_message, progress]);
    if (next === signature && doc === shownDoc) return;
    signature = next;
    shownDoc = doc;
    plots = [];
    if (!step) {
      replace(el);
      return;
    }
    const body = stepBody(run, step, doc, onSeek, () => cursor);
    plots = body.plots;
    replace(el, card('Dynamics', body.el));
    el.firstChild.dataset.status = step.status;
    if (cursor !== null) setCursor(cursor);
  };
  return { el, show, setCursor };
}

const message = (id, cls, text) => ({ plots: [], el: h('p', { class: cls, id }, text) });

function stepBody(run, step, doc, onSeek, cursorAt) {
  if (step.status === 'failed') {
    const error = `The dynamics step failed: ${step.error_message ?? 'no message was recorded'}`;
    const next = 'The kinematics are kept; retry the run from its dynamics step, or process ' +
      'again with other dynamics settings.';
    return {
      plots: [],
      el: h('div', {}, h('p', { class: 'form-error', id: 'dynamics-error' }, error), h('p', { class: 'muted small' }, next)),
    };
  }
  if (step.status !== 'done' && run.status === 'failed') {
    return message('dynamics-pending', 'muted', 'Not estimated: the run failed before its dynamics step.');
  }
  if (step.status === 'running') {
    const note = `Estimating ground reaction forces and joint moments (${Math.round(step.progress_pct)}%)…`;
    return message('dynamics-pending', 'muted', note);
  }
  if (step.status !== 'done') {
    return message('dynamics-pending', 'muted', 'Ground reaction forces and joint moments are estimated after the kinematics.');
  }
  if (!doc) {
    return message('dynamics-error', 'form-error', 'The step is done but its dynamics.json could not be read.');
  }
  return resultPanel(doc, onSeek, cursorAt);
}
