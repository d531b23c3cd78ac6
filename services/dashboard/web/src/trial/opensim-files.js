// Parsers for the text artifacts the pipeline writes: TRC marker trajectories and OpenSim
// storage files (.mot kinematics, .sto IK marker errors).

export class FileFormatError extends Error {}

const UNIT_TO_M = { m: 1, mm: 0.001, cm: 0.01 };

/**
 * A TRC file -> {names, times (T), positions (T*M*3, metres, NaN where missing), rate}.
 * Layout: 3 header lines, the name line ("Frame#\tTime\tName\t\t\t..."), the X1/Y1/Z1 line,
 * then one row per frame.
 */
export function parseTrc(text) {
  const lines = text.split(/\r?\n/);
  if (lines.length < 5 || !lines[0].startsWith('PathFileType')) throw new FileFormatError('not a TRC file');
  const keys = lines[1].split('\t');
  const values = lines[2].split('\t');
  const header = Object.fromEntries(keys.map((k, i) => [k.trim(), values[i]?.trim()]));
  const scale = UNIT_TO_M[header.Units] ?? 1;
  const names = lines[3]
    .split('\t')
    .slice(2)
    .map((n) => n.trim())
    .filter(Boolean);
  const rows = [];
  for (const line of lines.slice(5)) {
    if (!line.trim()) continue;
    const cells = line.split('\t');
    if (cells.length < 2) continue;
    rows.push(cells);
  }
  const frames = rows.length;
  const m = names.length;
  const times = new Float64Array(frames);
  const positions = new Float32Array(frames * m * 3);
  rows.forEach((cells, f) => {
    times[f] = Number(cells[1]);
    for (let j = 0; j < m * 3; j += 1) {
      const cell = cells[2 + j];
      const v = cell === undefined || cell.trim() === '' ? NaN : Number(cell);
      positions[f * m * 3 + j] = v * scale;
    }
  });
  return { names, times, positions, rate: Number(header.DataRate) || null };
}

/**
 * An OpenSim storage file (.mot/.sto) -> {name, header, columns, time, data: {column:
 * Float64Array}, inDegrees}. The header ends at "endheader"; then a column-name line.
 */
export function parseStorage(text) {
  const lines = text.split(/\r?\n/);
  const end = lines.findIndex((line) => line.trim().toLowerCase() === 'endheader');
  if (end < 0) throw new FileFormatError('not an OpenSim storage file (no endheader)');
  const header = {};
  for (const line of lines.slice(1, end)) {
    const eq = line.indexOf('=');
    if (eq > 0) header[line.slice(0, eq).trim()] = line.slice(eq + 1).trim();
  }
  let at = end + 1;
  while (at < lines.length && !lines[at].trim()) at += 1;
  const columns = (lines[at] ?? '').split('\t').map((c) => c.trim());
  const rows = lines
    .slice(at + 1)
    .filter((line) => line.trim())
    .map((line) => line.split('\t').map(Number));
  const data = {};
  columns.forEach((column, j) => {
    data[column] = Float64Array.from(rows, (row) => (j < row.length ? row[j] : NaN));
  });
  const timeColumn = columns[0];
  return {
    name: lines[0].trim(),
    header,
    columns: columns.slice(1),
    time: data[timeColumn] ?? new Float64Array(),
    data,
    inDegrees: (header.inDegrees ?? 'no').toLowerCase() === 'yes',
  };
}

/** Index of the sample of `times` (ascending) nearest to `t`. */
export function nearestIndex(times, t) {
  let lo = 0;
  let hi = times.length - 1;
  if (hi < 0) return -1;
  if (t <= times[0]) return 0;
  if (t >= times[hi]) return hi;
  while (hi - lo > 1) {
    const mid = (lo + hi) >> 1;
    if (times[mid] <= t) lo = mid;
    else hi = mid;
  }
  return t - times[lo] <= times[hi] - t ? lo : hi;
}

/** `y` (sampled at ascending `times`) linearly interpolated at `t`; NaN outside. */
export function interpolate(times, y, t) {
  const n = times.length;
  if (!n || t < times[0] || t > times[n - 1]) return NaN;
  let lo = 0;
  let hi = n - 1;
  while (hi - lo > 1) {
    const mid = (lo + hi) >> 1;
    if (times[mid] <= t) lo = mid;
    else hi = mid;
  }
  const span = times[hi] - times[lo];
  if (span <= 0) return y[lo];
  const w = (t - times[lo]) / span;
  return y[lo] * (1 - w) + y[hi] * w;
}
