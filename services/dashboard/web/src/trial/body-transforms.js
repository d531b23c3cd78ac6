// The run's body transforms (artifact kind `body_transforms`, kinematics_bodies.json): each
// OpenSim body's pose per IK frame, with the bone meshes attached to it. Pure: parsing, the
// frame shown at a clock time, and which body a DOF's plot highlights. No three.js here.
//
// The file's times are the IK's, which are the keypoints TRC's (pipeline/opensim/ik.py solves
// the TRC's own frames), so the page's clock time is looked up in them directly.

import { FileFormatError, nearestIndex } from './opensim-files.js';

export const SCHEMA = 1;
/** Where our own origin serves the bone meshes: public, and outside /api so they may be cached. */
export const GEOMETRY_PATH = '/geometry';

function isNum(v) {
  return typeof v === 'number' && Number.isFinite(v);
}

function vector(value, width, what) {
  if (!Array.isArray(value) || value.length !== width || !value.every(isNum)) {
    throw new FileFormatError(`${what} must be ${width} numbers`);
  }
  return value.slice();
}

function unit(q) {
  const n = Math.hypot(q[0], q[1], q[2], q[3]);
  return n > 0 ? q.map((v) => v / n) : null;
}

/**
 * Per-frame values -> Float64Array(T * width), NaN for a frame IK skipped. Accepts the
 * contract's flat list (nulls in place of a frame's numbers) and, as well, one list or null
 * per frame.
 */
export function perFrame(values, width, frames, what) {
  if (!Array.isArray(values)) throw new FileFormatError(`${what} must be a list`);
  const out = new Float64Array(frames * width).fill(NaN);
  const nested = values.length === frames && values.every((v) => v === null || Array.isArray(v));
  if (nested && frames > 0) {
    values.forEach((row, f) => {
      if (row === null) return;
      if (row.length !== width) throw new FileFormatError(`${what}: frame ${f} has ${row.length} values, not ${width}`);
      row.forEach((v, k) => {
        out[f * width + k] = isNum(v) ? v : NaN;
      });
    });
    return out;
  }
  if (values.length !== frames * width) {
    throw new FileFormatError(`${what}: ${values.length} values for ${frames} frames of ${width}`);
  }
  values.forEach((v, i) => {
    if (v !== null && !isNum(v)) throw new FileFormatError(`${what}: value ${i} is not a number`);
    out[i] = v === null ? NaN : v;
  });
  return out;
}

function geometry(entry, body) {
  const what = `body ${body}'s geometry`;
  if (typeof entry?.asset !== 'string' || !entry.asset) throw new FileFormatError(`${what} has no asset`);
  const offset = entry.offset ?? {};
  const quaternion = unit(vector(offset.quaternion ?? [0, 0, 0, 1], 4, `${what} offset quaternion`));
  if (!quaternion) throw new FileFormatError(`${what} offset quaternion is zero`);
  return {
    mesh: entry.mesh ?? entry.asset,
    asset: entry.asset,
    scale: vector(entry.scale ?? [1, 1, 1], 3, `${what} scale`),
    offset: { translation: vector(offset.translation ?? [0, 0, 0], 3, `${what} offset translation`), quaternion },
  };
}

/** The typical sampling rate of ascending `times` (Hz), or null. */
function rateOf(times) {
  const steps = [];
  for (let i = 1; i < times.length; i += 1) steps.push(times[i] - times[i - 1]);
  steps.sort((a, b) => a - b);
  const mid = steps[steps.length >> 1];
  return mid > 0 ? 1 / mid : null;
}

/**
 * kinematics_bodies.json (text or parsed) -> {model, rateHz, times: Float64Array(T), bodies:
 * [{name, geometry: [{mesh, asset, scale, offset: {translation, quaternion}}], translation:
 * Float64Array(T*3), quaternion: Float64Array(T*4) (unit, xyzw)}]}; NaN marks a frame IK
 * skipped. Throws FileFormatError for anything else.
 */
export function parseBodyTransforms(input) {
  const doc = typeof input === 'string' ? JSON.parse(input) : input;
  if (!doc || typeof doc !== 'object') throw new FileFormatError('not a body transforms file');
  if (doc.schema !== SCHEMA) throw new FileFormatError(`body transforms schema ${doc.schema}, expected ${SCHEMA}`);
  if (!Array.isArray(doc.times) || !doc.times.every(isNum)) throw new FileFormatError('times must be numbers');
  const times = Float64Array.from(doc.times);
  for (let i = 1; i < times.length; i += 1) {
    if (!(times[i] > times[i - 1])) throw new FileFormatError(`times must ascend (at frame ${i})`);
  }
  if (!Array.isArray(doc.bodies)) throw new FileFormatError('bodies must be a list');
  const frames = times.length;
  const bodies = doc.bodies.map((b, i) => {
    if (typeof b?.name !== 'string' || !b.name) throw new FileFormatError(`body ${i} has no name`);
    const quaternion = perFrame(b.quaternion, 4, frames, `${b.name} quaternion`);
    for (let f = 0; f < frames; f += 1) {
      const q = quaternion.subarray(f * 4, f * 4 + 4);
      const n = Math.hypot(q[0], q[1], q[2], q[3]);
      if (n > 0) for (let k = 0; k < 4; k += 1) q[k] /= n;
      else q.fill(NaN); // NaN or zero: no orientation this frame
    }
    return {
      name: b.name,
      geometry: (b.geometry ?? []).map((g) => geometry(g, b.name)),
      translation: perFrame(b.translation, 3, frames, `${b.name} translation`),
      quaternion,
    };
  });
  const rateHz = isNum(doc.rate_hz) && doc.rate_hz > 0 ? doc.rate_hz : rateOf(times);
  return { model: doc.model ?? null, rateHz, times, bodies };
}

/**
 * The frame of `transforms` drawn at clock time `t` (s): the nearest one, or -1 when none
 * lies within half a sample (before or after the IK's frames, or in a gap of skipped ones).
 */
export function frameAt(transforms, t) {
  const { times, rateHz } = transforms;
  const i = nearestIndex(times, t);
  if (i < 0) return -1;
  const half = rateHz ? 0.5 / rateHz + 1e-6 : Infinity;
  return Math.abs(times[i] - t) <= half ? i : -1;
}

/** {translation: [x, y, z], quaternion: [x, y, z, w]} of `body` at `frame`, or null. */
export function bodyPose(body, frame) {
  if (!(frame >= 0) || frame * 3 >= body.translation.length) return null;
  const translation = Array.from(body.translation.subarray(frame * 3, frame * 3 + 3));
  const quaternion = Array.from(body.quaternion.subarray(frame * 4, frame * 4 + 4));
  if (!translation.every(Number.isFinite) || !quaternion.every(Number.isFinite)) return null;
  return { translation, quaternion };
}

/** The assets every body needs, each once. */
export function assetsOf(transforms) {
  return [...new Set(transforms.bodies.flatMap((b) => b.geometry.map((g) => g.asset)))];
}

/** GET /geometry/{asset}: the GLB of one bone mesh. */
export function geometryUrl(asset) {
  return `${GEOMETRY_PATH}/${encodeURIComponent(asset)}`;
}

// A DOF moves the child body of its joint. Sided DOFs end in _r/_l, and so do their bodies.
const DOF_BODIES = [
  [/^pelvis_/, 'pelvis', false],
  [/^(lumbar_|L5_S1_|back_)/i, 'torso', false],
  [/^neck_/, 'head', false],
  [/^hip_/, 'femur', true],
  [/^knee_/, 'tibia', true],
  [/^ankle_/, 'talus', true],
  [/^subtalar_/, 'calcn', true],
  [/^mtp_/, 'toes', true],
  [/^(arm_|shoulder_)/, 'humerus', true],
  [/^elbow_/, 'ulna', true],
  [/^(pro_sup|radioulnar)/, 'radius', true],
  [/^wrist_/, 'hand', true],
];

/** The body a DOF's plot highlights: "hip_flexion_r" -> "femur_r"; null when unknown. */
export function dofBody(column) {
  const side = /_(r|l)$/.exec(column)?.[1] ?? null;
  for (const [test, body, sided] of DOF_BODIES) {
    if (!test.test(column)) continue;
    if (!sided) return body;
    return side ? `${body}_${side}` : null;
  }
  return null;
}
