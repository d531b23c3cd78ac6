// Unit tests of the dashboard's pure modules (parsers, grouping, comparison, checks), run with
// `node --test` (tests/dashboard/test_web_units.py runs them under pytest). No DOM needed.

import assert from 'node:assert/strict';
import { test } from 'node:test';

import { formatHeight } from '../src/dom.js';
import { compareRuns, difference } from '../src/trial/angles.js';
import { groupOf, plotLayout, splitSide, unitOf } from '../src/trial/dofs.js';
import { interpolate, nearestIndex, parseStorage, parseTrc } from '../src/trial/opensim-files.js';
import { humanKeypoint, versionsText, warnings } from '../src/trial/quality.js';
import { calibrationCameras, cutoffError, numberError, trialErrors, videoFileError } from '../src/upload/validate.js';

const TRC = [
  'PathFileType\t4\t(X/Y/Z)\tkeypoints.trc',
  'DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\tOrigDataStartFrame\tOrigNumFrames',
  '60\t60\t2\t2\tmm\t60\t1\t2',
  'Frame#\tTime\tNeck\t\t\tRHip\t\t',
  '\t\tX1\tY1\tZ1\tX2\tY2\tZ2',
  '',
  '1\t0.000000\t10\t1500\t-20\tNaN\tNaN\tNaN',
  '2\t0.016667\t11\t1501\t-21\t100\t900\t5',
  '',
].join('\n');

const MOT = [
  'kinematics',
  'version=1',
  'nRows=3',
  'nColumns=4',
  'inDegrees=yes',
  'endheader',
  'time\tpelvis_tx\tknee_angle_r\tknee_angle_l\tmtp_angle_r',
  '0.0\t0.1\t10\t12\t0',
  '0.1\t0.2\t20\t22\t0',
  '0.2\t0.3\t30\t32\t0',
].join('\n');

test('parseTrc reads names, times and positions in metres, NaN for missing', () => {
  const trc = parseTrc(TRC);
  assert.deepEqual(trc.names, ['Neck', 'RHip']);
  assert.equal(trc.rate, 60);
  assert.deepEqual([...trc.times], [0, 0.016667]);
  assert.ok(Math.abs(trc.positions[1] - 1.5) < 1e-6); // Neck y, frame 0, mm -> m
  assert.ok(Number.isNaN(trc.positions[3]));
  assert.ok(Math.abs(trc.positions[6 + 4] - 0.9) < 1e-6); // RHip y, frame 1
  assert.throws(() => parseTrc('hello'), /not a TRC file/);
});

test('parseStorage reads the header, columns and values', () => {
  const mot = parseStorage(MOT);
  assert.equal(mot.inDegrees, true);
  assert.deepEqual(mot.columns, ['pelvis_tx', 'knee_angle_r', 'knee_angle_l', 'mtp_angle_r']);
  assert.deepEqual([...mot.time], [0, 0.1, 0.2]);
  assert.deepEqual([...mot.data.knee_angle_l], [12, 22, 32]);
  assert.throws(() => parseStorage('no header here'), /endheader/);
});

test('nearestIndex and interpolate', () => {
  const t = Float64Array.from([0, 0.1, 0.2, 0.3]);
  assert.equal(nearestIndex(t, -1), 0);
  assert.equal(nearestIndex(t, 0.14), 1);
  assert.equal(nearestIndex(t, 0.16), 2);
  assert.equal(nearestIndex(t, 9), 3);
  assert.equal(nearestIndex(new Float64Array(), 1), -1);
  const y = Float64Array.from([0, 10, 20, 30]);
  assert.ok(Math.abs(interpolate(t, y, 0.15) - 15) < 1e-9);
  assert.ok(Number.isNaN(interpolate(t, y, 0.5)));
});

test('DOFs are grouped, paired by side, and given units; locked ones are left out', () => {
  assert.equal(groupOf('L5_S1_Flex_Ext'), 'lumbar');
  assert.equal(groupOf('subtalar_angle_r'), 'ankles');
  assert.equal(groupOf('elbow_flex_l'), 'arms');
  assert.equal(groupOf('neck_flexion'), 'other');
  assert.deepEqual(splitSide('hip_flexion_r'), { base: 'hip_flexion', side: 'r' });
  assert.equal(unitOf('pelvis_ty', true), 'm');
  assert.equal(unitOf('knee_angle_r', false), 'rad');
  const layout = plotLayout(parseStorage(MOT));
  assert.deepEqual(
    layout.map((g) => g.group.id),
    ['pelvis', 'knees'],
  );
  const knee = layout[1].plots[0];
  assert.equal(knee.title, 'knee angle');
  assert.equal(knee.unit, '°');
  assert.deepEqual(
    knee.columns.map((c) => c.side),
    ['r', 'l'],
  );
});

test('the RMS difference of two runs, over the time both cover', () => {
  const a = parseStorage(MOT);
  const b = parseStorage(MOT.replace('0.2\t0.3\t30\t32\t0', '0.2\t0.3\t33\t32\t0'));
  const knee = difference(a, b, 'knee_angle_r');
  assert.equal(knee.n, 3);
  assert.ok(Math.abs(knee.rms - Math.sqrt(9 / 3)) < 1e-9);
  assert.equal(knee.max, 3);
  assert.equal(difference(a, a, 'knee_angle_l').rms, 0);
  const rows = compareRuns(a, b);
  assert.deepEqual(
    rows.map((r) => r.group),
    ['pelvis', 'knees', 'knees', 'ankles'],
  );
});

test('warnings read like sentences', () => {
  assert.equal(humanKeypoint('LSmallToe'), 'left small toe');
  assert.equal(humanKeypoint('midHip'), 'mid hip');
  const report = {
    steps: {
      triangulation: {
        gaps: [
          { keypoint: 'LAnkle', start_s: 0.5, duration_s: 1.2, filled: false, camera: 'cam2' },
          { keypoint: 'RHip', start_s: 0.3, duration_s: 0.05, filled: true },
        ],
        sync: { cam1: { still: true } },
        reprojection_px: { p95: 3 },
      },
    },
  };
  const list = warnings(report);
  assert.equal(list[0], 'left ankle occluded in cam2 for 1.2 s from 0.50 s (left empty)');
  assert.equal(list.length, 2); // the short, filled gap is not worth a warning
  assert.match(list[1], /cam1: the subject barely moved/);
});

test('form checks: ranges, calibration, trials', () => {
  assert.equal(numberError('1.8', [0.5, 2.5], 'm'), null);
  assert.match(numberError('3', [0.5, 2.5], 'm'), /between 0.5 and 2.5 m/);
  assert.match(numberError('', [0.5, 2.5], 'm'), /Enter a number/);
  assert.equal(cutoffError(''), null);
  assert.match(cutoffError('0'), /above 0/);
  assert.deepEqual(calibrationCameras('{"cameras": [{"name": "a"}, {"name": "b"}]}').cameras, ['a', 'b']);
  assert.throws(() => calibrationCameras('{'), /Not valid JSON/);
  assert.throws(() => calibrationCameras('{"cameras": [{"name": "a"}]}'), /At least 2 cameras/);
  assert.throws(() => calibrationCameras('{"cameras": [{"name": "a"}, {"name": "a"}]}'), /listed twice/);
  const video = { name: 'cam0.mp4', size: 10 };
  assert.equal(videoFileError(video), null);
  assert.match(videoFileError({ name: 'cam0.txt', size: 10 }), /expected .mp4/);
  const errors = trialErrors(
    [
      { key: '1', name: 'walk', kind: 'dynamic', files: { a: video } },
      { key: '2', name: 'walk', kind: 'dynamic', files: { a: video, b: video } },
    ],
    ['a', 'b'],
  );
  assert.deepEqual(
    errors.map(([key]) => key),
    ['trials', 'trial.1.file.b', 'trial.2.name'],
  );
});

test('a subject with no height says it is estimated', () => {
  assert.equal(formatHeight(1.754), '1.75 m');
  assert.equal(formatHeight(null), 'height estimated');
});

test('versions are shown from the report schema: the models that ran, then the algorithms', () => {
  const text = versionsText({
    markerflow: '0.1.0',
    opensim: '4.6',
    algorithms: { ik: 'opensim-ik-2' },
    models: { enhancer: { name: 'opencap-v0.3', version: '0.3' }, pose: { name: 'auto', version: null } },
  });
  assert.equal(text, 'markerflow 0.1.0 · OpenSim 4.6 · enhancer opencap-v0.3 0.3 · pose auto · ik opensim-ik-2');
  assert.equal(versionsText(undefined), '');
});
