// Joint angles grouped for plotting: pelvis, lumbar, hips, knees, ankles, arms (then any
// other coordinate), with the right and left side of a DOF on one plot, and units.

export const GROUPS = [
  { id: 'pelvis', title: 'Pelvis', test: /^pelvis_/ },
  { id: 'lumbar', title: 'Lumbar', test: /^(L5_S1|lumbar|back|L\d)/i },
  { id: 'hips', title: 'Hips', test: /^hip_/ },
  { id: 'knees', title: 'Knees', test: /^knee_/ },
  { id: 'ankles', title: 'Ankles & feet', test: /^(ankle|subtalar|mtp)_/ },
  { id: 'arms', title: 'Arms', test: /^(arm|shoulder|elbow|pro_sup|wrist|radius|radioulnar)/ },
  { id: 'other', title: 'Other', test: /./ },
];

const SIDE = /_(r|l)$/;

/** Translational coordinates are in metres; rotations in degrees (or radians). */
export function unitOf(column, inDegrees) {
  if (/_t[xyz]$/.test(column)) return 'm';
  return inDegrees ? '°' : 'rad';
}

export function groupOf(column) {
  return GROUPS.find((g) => g.test.test(column)).id;
}

/** "hip_flexion_r" -> {base: "hip_flexion", side: "r"}. */
export function splitSide(column) {
  const match = SIDE.exec(column);
  return match ? { base: column.slice(0, -2), side: match[1] } : { base: column, side: null };
}

export function dofTitle(base) {
  return base.replace(/_/g, ' ');
}

/**
 * The plots for a storage's columns: [{group, plots: [{base, title, unit, columns: [{column,
 * side}]}]}] in GROUPS order; columns that are constant everywhere (locked DOFs) are left
 * out when `skipFlat`, unless named in `alsoShow` (a Set).
 */
export function plotLayout(storage, { skipFlat = true, alsoShow = null } = {}) {
  const byGroup = new Map(GROUPS.map((g) => [g.id, new Map()]));
  for (const column of storage.columns) {
    if (skipFlat && isFlat(storage.data[column]) && !alsoShow?.has(column)) continue;
    const { base, side } = splitSide(column);
    const plots = byGroup.get(groupOf(column));
    if (!plots.has(base)) {
      plots.set(base, { base, title: dofTitle(base), unit: unitOf(column, storage.inDegrees), columns: [] });
    }
    plots.get(base).columns.push({ column, side });
  }
  return GROUPS.map((g) => ({ group: g, plots: [...byGroup.get(g.id).values()] })).filter((g) => g.plots.length);
}

/** The columns of `storage` that vary over the trial. */
export function movingColumns(storage) {
  return new Set(storage.columns.filter((c) => !isFlat(storage.data[c])));
}

function isFlat(values) {
  let lo = Infinity;
  let hi = -Infinity;
  for (const v of values) {
    if (!Number.isFinite(v)) continue;
    if (v < lo) lo = v;
    if (v > hi) hi = v;
  }
  return !(hi - lo > 1e-6);
}
