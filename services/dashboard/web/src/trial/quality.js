// The quality panel, from a run's report.json and IK marker errors: sync offsets,
// reprojection error, keypoint gaps (as readable warnings), IK marker error over time.

import { card, formatNumber, formatSeconds, h, table } from '../dom.js';
import { linePlot } from './plots.js';

const LONG_GAP_S = 0.25;
const HIGH_REPROJECTION_PX = 10;
const HIGH_IK_RMS_MM = 40;

/** "LSmallToe" -> "left small toe", "midHip" -> "mid hip". */
export function humanKeypoint(name) {
  const side = /^([RL])(?=[A-Z])/.exec(name);
  const rest = side ? name.slice(1) : name;
  const words = rest.replace(/([a-z])([A-Z])/g, '$1 $2').toLowerCase();
  return side ? `${side[1] === 'L' ? 'left' : 'right'} ${words}` : words;
}

/** The warnings a report deserves, as sentences. */
export function warnings(report) {
  const out = [];
  const tri = report?.steps?.triangulation;
  for (const gap of tri?.gaps ?? []) {
    if (gap.duration_s < LONG_GAP_S && gap.filled) continue;
    const cams = gap.camera ?? (Array.isArray(gap.cameras) ? gap.cameras.join(', ') : null);
    const where = cams ? ` in ${cams}` : '';
    const how = gap.filled ? 'filled by interpolation' : 'left empty';
    out.push(
      `${humanKeypoint(gap.keypoint)} occluded${where} for ${gap.duration_s.toFixed(1)} s from ${gap.start_s.toFixed(2)} s (${how})`,
    );
  }
  for (const [camera, sync] of Object.entries(tri?.sync ?? {})) {
    if (sync.still) out.push(`${camera}: the subject barely moved, so its sync offset is uncertain`);
  }
  const p95 = tri?.reprojection_px?.p95;
  if (p95 > HIGH_REPROJECTION_PX)
    out.push(`reprojection error is high (95th percentile ${p95.toFixed(1)} px): check the calibration`);
  const ik = report?.steps?.ik;
  if (ik?.marker_rms_mm?.max > HIGH_IK_RMS_MM)
    out.push(`IK marker error reaches ${ik.marker_rms_mm.max.toFixed(0)} mm`);
  if (ik?.skipped_frames) out.push(`IK skipped ${ik.skipped_frames} frame(s)`);
  const invalid = report?.steps?.enhancement?.invalid_frames;
  if (invalid) out.push(`the marker enhancer had no input for ${invalid} frame(s)`);
  return out;
}

function syncTable(tri) {
  const fps = tri.fps || null;
  const rows = Object.entries(tri.sync ?? {}).map(([camera, s]) =>
    h(
      'tr',
      { dataset: { camera } },
      h('td', {}, camera),
      h('td', { class: 'num' }, `${s.offset_frames > 0 ? '+' : ''}${s.offset_frames}`),
      h('td', { class: 'num' }, fps ? `${((1000 * s.offset_frames) / fps).toFixed(0)} ms` : '–'),
      h('td', { class: 'num' }, formatNumber(s.reprojection_px, 2)),
      h('td', { class: 'num' }, String(tri.first_frame?.[camera] ?? '–')),
      h('td', {}, s.still ? 'still' : ''),
    ),
  );
  return table(['Camera', 'Offset (frames)', 'Offset (ms)', 'Sync reprojection (px)', 'First frame', ''], rows, {
    class: 'list compact',
    id: 'sync-table',
  });
}

function gapsTable(gaps) {
  if (!gaps.length) return h('p', { class: 'muted' }, 'No gaps: every keypoint was triangulated in every frame.');
  const rows = gaps.map((g) =>
    h(
      'tr',
      {},
      h('td', {}, humanKeypoint(g.keypoint)),
      h('td', {}, g.camera ?? (g.cameras ?? []).join(', ')),
      h('td', { class: 'num' }, `${g.start_s.toFixed(2)} s`),
      h('td', { class: 'num' }, `${g.duration_s.toFixed(2)} s`),
      h('td', {}, g.filled ? 'filled' : 'empty'),
    ),
  );
  return h(
    'details',
    {},
    h('summary', {}, `${gaps.length} gap(s) in the triangulated keypoints`),
    table(['Keypoint', 'Camera', 'Start', 'Duration', ''], rows, { class: 'list compact' }),
  );
}

/**
 * `report`: parsed report.json (or null); `ikErrors`: parsed .sto (or null). Returns
 * {el, setCursor(t)}.
 */
export function qualityPanel(report, ikErrors, { onSeek = null } = {}) {
  if (!report)
    return {
      el: card('Quality', h('p', { class: 'muted' }, 'The report is written when the run is done.')),
      setCursor() {},
    };
  const tri = report.steps?.triangulation ?? {};
  const list = warnings(report);
  let plot = null;
  if (ikErrors && 'marker_error_RMS' in ikErrors.data) {
    const mm = (col) => Float64Array.from(ikErrors.data[col] ?? [], (v) => v * 1000);
    plot = linePlot({
      title: 'IK marker error',
      unit: 'mm',
      series: [
        { label: 'RMS', t: ikErrors.time, y: mm('marker_error_RMS'), color: '#1f5fbf' },
        { label: 'max', t: ikErrors.time, y: mm('marker_error_max'), color: '#c0392b' },
      ],
      onSeek,
      testId: 'ik-errors',
    });
  }
  const ik = report.steps?.ik;
  const facts = h(
    'dl',
    { class: 'facts' },
    h('dt', {}, 'Reprojection error'),
    h(
      'dd',
      {},
      `mean ${formatNumber(tri.reprojection_px?.mean, 2)} px · 95th pct ${formatNumber(tri.reprojection_px?.p95, 2)} px`,
    ),
    h('dt', {}, 'Views per point'),
    h('dd', {}, formatNumber(tri.views_per_point_mean, 2)),
    h('dt', {}, 'Sync method'),
    h('dd', {}, tri.sync_method ?? '–'),
    h('dt', {}, 'Filter cutoff'),
    h('dd', {}, tri.applied_cutoff_hz ? `${tri.applied_cutoff_hz} Hz` : '–'),
    ik
      ? [
          h('dt', {}, 'IK marker RMS'),
          h(
            'dd',
            {},
            `mean ${formatNumber(ik.marker_rms_mm?.mean)} mm · max ${formatNumber(ik.marker_rms_mm?.max)} mm`,
          ),
        ]
      : null,
    h('dt', {}, 'Step times'),
    h(
      'dd',
      {},
      Object.entries(report.seconds ?? {})
        .map(([step, sec]) => `${step} ${formatSeconds(sec)}`)
        .join(' · '),
    ),
    h('dt', {}, 'Versions'),
    h(
      'dd',
      { class: 'small' },
      versionsText(report.versions),
    ),
  );
  const el = card(
    'Quality',
    list.length
      ? h(
          'ul',
          { class: 'warnings', id: 'warnings' },
          list.map((w) => h('li', {}, w)),
        )
      : h('p', { class: 'ok', id: 'warnings' }, 'No warnings.'),
    h(
      'div',
      { class: 'grid-2' },
      h('div', {}, h('h3', {}, 'Sync offsets & reprojection per camera'), syncTable(tri)),
      h('div', {}, facts),
    ),
    gapsTable(tri.gaps ?? []),
    plot ? h('div', { class: 'plot-grid wide' }, plot.el) : null,
  );
  return { el, setCursor: (t) => plot?.setCursor(t) };
}

/** The report's versions (pipeline/report.py `Versions`): markerflow, OpenSim, the models that
 * ran, then each algorithm's version. */
export function versionsText(versions) {
  if (!versions) return '';
  const models = Object.entries(versions.models ?? {}).map(
    ([role, m]) => `${role} ${m.name}${m.version ? ` ${m.version}` : ''}`,
  );
  const algorithms = Object.entries(versions.algorithms ?? {}).map(([k, v]) => `${k} ${v}`);
  return [
    `markerflow ${versions.markerflow}`,
    `OpenSim ${versions.opensim}`,
    ...models,
    ...algorithms,
  ].join(' · ');
}
