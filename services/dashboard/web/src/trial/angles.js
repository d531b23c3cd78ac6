// Joint angles: one plot per DOF (right and left together), grouped, with the playback
// cursor; and comparing two runs: both overlaid, with the RMS difference per DOF.

import { formatNumber, h, table } from '../dom.js';
import { GROUPS, groupOf, movingColumns, plotLayout, unitOf } from './dofs.js';
import { interpolate } from './opensim-files.js';
import { linePlot } from './plots.js';
import { dofBadge, dofInterval, sigmaBand, withinIntervals } from './trust.js';

const SIDE_COLORS = { r: '#c0392b', l: '#1f5fbf', null: '#23395d' };
const RUN_B_COLORS = { r: '#e59a8f', l: '#86a8e0', null: '#8a94a6' };

/** RMS and largest absolute difference of column `c` of `b` minus `a`, over `a`'s samples
 * inside `b`'s time range ({rms, max, n}; n = 0 when they do not overlap). */
export function difference(a, b, c) {
  let sum = 0;
  let max = 0;
  let n = 0;
  const ya = a.data[c];
  const yb = b.data[c];
  for (let i = 0; i < a.time.length; i += 1) {
    const d = interpolate(b.time, yb, a.time[i]) - ya[i];
    if (!Number.isFinite(d)) continue;
    sum += d * d;
    max = Math.max(max, Math.abs(d));
    n += 1;
  }
  return { rms: n ? Math.sqrt(sum / n) : NaN, max: n ? max : NaN, n };
}

/** Per-DOF differences of the columns both storages have, in group order. */
export function compareRuns(a, b) {
  const shared = a.columns.filter((c) => c in b.data);
  const order = (c) => GROUPS.findIndex((g) => g.id === groupOf(c));
  return shared
    .map((column) => ({
      column,
      group: groupOf(column),
      unit: unitOf(column, a.inDegrees),
      ...difference(a, b, column),
    }))
    .sort((x, y) => order(x.column) - order(y.column));
}

function series(storage, columns, colors, run, dashed, unc = null) {
  return columns
    .filter(({ column }) => column in storage.data)
    .map(({ column, side }) => ({
      label: [side, run].filter(Boolean).join(' · ') || 'value',
      t: storage.time,
      y: storage.data[column],
      color: colors[side],
      dashed,
      band: sigmaBand(unc, column, storage.time),
    }));
}

/**
 * The joint-angles panel for `mot` (parsed .mot); with `other` ({mot, label}) both runs are
 * overlaid. Returns {el, setCursor(t)}. `onSeek(t)` moves the playback. Clicking a plot
 * selects it (its title again: none): `onSelect(columns, base)` gets its DOF columns and
 * base name, or ([], null); `selected`: the base to select at first.
 */
export function anglesPanel(
  mot,
  { label = '', other = null, onSeek = null, uncertainty = null, onSelect = null, selected = null } = {},
) {
  const plots = [];
  const cards = new Map(); // plot base -> {el, columns}
  let chosen = null;
  const select = (base) => {
    chosen = cards.has(base) ? base : null;
    for (const [b, c] of cards) {
      c.el.classList.toggle('selected', b === chosen);
      c.el.dataset.selected = String(b === chosen);
    }
    onSelect?.(chosen ? cards.get(chosen).columns : [], chosen);
  };
  const layout = plotLayout(mot, { alsoShow: other ? movingColumns(other.mot) : null });
  const hidden = mot.columns.length - layout.reduce((n, g) => n + g.plots.reduce((m, p) => m + p.columns.length, 0), 0);
  const diffs = other ? new Map(compareRuns(mot, other.mot).map((d) => [d.column, d])) : null;
  const sections = layout.map(({ group, plots: groupPlots }) =>
    h(
      'section',
      { class: 'angle-group', dataset: { group: group.id } },
      h('h3', {}, group.title),
      h(
        'div',
        { class: 'plot-grid' },
        groupPlots.map((p) => {
          const traces = series(mot, p.columns, SIDE_COLORS, other ? label : null, false, uncertainty);
          if (other) {
            traces.push(...series(other.mot, p.columns, RUN_B_COLORS, other.label, true, other.uncertainty));
          }
          let title = p.title;
          if (diffs) {
            const rms = p.columns.map(({ column, side }) =>
              `${side ?? ''} ${formatNumber(diffs.get(column)?.rms, 2)}`.trim(),
            );
            title = `${p.title} — RMS Δ ${rms.join(', ')}`;
          }
          const plot = linePlot({ title, unit: p.unit, series: traces, onSeek, testId: p.base });
          const badges = p.columns.map(({ column, side }) => dofBadge(uncertainty, column, side)).filter(Boolean);
          if (badges.length) plot.el.querySelector('figcaption').append(' ', ...badges);
          plots.push(plot);
          cards.set(p.base, { el: plot.el, columns: p.columns.map((c) => c.column) });
          plot.el.addEventListener('pointerdown', (event) => {
            const onTitle = event.target.closest?.('figcaption');
            select(onTitle && chosen === p.base ? null : p.base);
          });
          return plot.el;
        }),
      ),
    ),
  );
  const note =
    hidden > 0
      ? h('p', { class: 'muted small' }, `${hidden} coordinate(s) constant over the trial (locked) are not plotted.`)
      : null;
  // The table lists the plotted DOFs: locked ones differ by 0 and would only bury the rest.
  const plotted = new Set(layout.flatMap((g) => g.plots.flatMap((p) => p.columns.map((c) => c.column))));
  const compareTable = diffs
    ? rmsTable(
        [...diffs.values()].filter((d) => plotted.has(d.column)),
        label,
        other.label,
        [uncertainty, other.uncertainty],
      )
    : null;
  if (selected && cards.has(selected)) select(selected);
  return {
    el: h('div', { class: 'angles' }, compareTable, sections, note),
    setCursor(t) {
      for (const p of plots) p.setCursor(t);
    },
    /** The selected plot's base name (e.g. "hip_flexion"), or null. */
    selected: () => chosen,
  };
}

/** Whether a difference lies inside both runs' intervals: then the runs do not differ. */
function verdict(d, [a, b]) {
  const inside = withinIntervals(d.rms, dofInterval(a, d.column), dofInterval(b, d.column));
  if (inside === null) return h('td', { class: 'muted', dataset: { role: 'verdict' } }, '—');
  return h(
    'td',
    { dataset: { role: 'verdict', within: String(inside) } },
    inside ? 'within intervals: not different' : 'beyond intervals',
  );
}

function rmsTable(diffs, labelA, labelB, uncertainties = [null, null]) {
  const rows = diffs
    .filter((d) => d.n > 0)
    .map((d) =>
      h(
        'tr',
        { dataset: { dof: d.column } },
        h('td', {}, d.column),
        h('td', {}, GROUPS.find((g) => g.id === d.group).title),
        h('td', { class: 'num', dataset: { role: 'rms' } }, `${formatNumber(d.rms, 2)} ${d.unit}`),
        h('td', { class: 'num' }, `${formatNumber(d.max, 2)} ${d.unit}`),
        verdict(d, uncertainties),
      ),
    );
  return h(
    'details',
    { class: 'rms', open: true, id: 'rms-table' },
    h('summary', {}, `RMS difference per DOF: ${labelB} − ${labelA} (over the frames both cover)`),
    table(['DOF', 'Group', 'RMS Δ', 'Max |Δ|', 'Stated intervals'], rows, { class: 'list compact' }),
  );
}
