// The dynamics card's pure parts: which run has the step, the feet's GRF sum and its mean over
// the window, the moment plots' layout and the solve line. Run with `node --test`.

import assert from 'node:assert/strict';
import { test } from 'node:test';

import {
  dynamicsStep,
  footSum,
  momentLayout,
  solveSummary,
  unitLabel,
  windowMean,
} from '../src/trial/dynamics.js';

const step = (name, status = 'done') => ({ name, status, progress_pct: 100, error_message: null });

test('a run has dynamics only when its settings turn them on, on a dynamic trial', () => {
  const steps = [step('ik'), step('dynamics', 'failed')];
  const on = { settings: { dynamics: { mode: 'torque' } }, steps };
  assert.equal(dynamicsStep(on, 'dynamic').status, 'failed');
  // The API lists every step of every run; mode off marks it done in 0 s.
  assert.equal(dynamicsStep({ settings: { dynamics: { mode: 'off' } }, steps }, 'dynamic'), null);
  assert.equal(dynamicsStep({ settings: {}, steps }, 'dynamic'), null); // a run from before
  assert.equal(dynamicsStep(on, 'static'), null); // a static trial has no dynamics
  assert.equal(dynamicsStep(null, 'dynamic'), null);
});

test('the feet sum per sample, NaN where either foot is missing', () => {
  const grf = { r: { y: [60, 40, null] }, l: { y: [40, 61, 50] } };
  const sum = Array.from(footSum(grf, 'y'));
  assert.deepEqual(sum.slice(0, 2), [100, 101]);
  assert.ok(Number.isNaN(sum[2])); // null (a NaN written out) must not count as 0
  assert.equal(footSum(grf, 'x').length, 0);
});

test('the window mean keeps the finite samples inside the window', () => {
  const t = [0.9, 1.0, 1.1, 1.2, 1.3];
  const y = [500, 98, NaN, 102, 500];
  assert.equal(windowMean(t, y, [1.0, 1.2]), 100);
  assert.equal(windowMean(t, y), (500 + 98 + 102 + 500) / 4);
  assert.ok(Number.isNaN(windowMean(t, y, [2, 3])));
});

test('moment plots: hip flexion, knee, ankle first, both sides, tracking and ID paired', () => {
  const series = {
    moments: { ankle_angle_l: [], knee_angle_r: [], knee_angle_l: [], L5_S1_Flex_Ext: [], hip_flexion_r: [] },
    id_moments: { pelvis_tx: [], knee_angle_r: [], subtalar_angle_r: [], hip_flexion_l: [] },
  };
  const layout = momentLayout(series);
  assert.deepEqual(
    layout.map((p) => p.base),
    ['hip_flexion', 'knee_angle', 'ankle_angle', 'L5_S1_Flex_Ext', 'subtalar_angle'],
  );
  const knee = layout[1];
  assert.equal(knee.title, 'Knee');
  assert.deepEqual(knee.columns, [
    { side: 'r', tracking: 'knee_angle_r', id: 'knee_angle_r' },
    { side: 'l', tracking: 'knee_angle_l', id: null },
  ]);
  assert.deepEqual(layout[0].columns.map((c) => [c.side, c.tracking, c.id]), [
    ['r', 'hip_flexion_r', null],
    ['l', null, 'hip_flexion_l'],
  ]);
  assert.equal(layout[3].columns[0].side, null);
});

test('the units and the solve line read as a person writes them', () => {
  assert.equal(unitLabel('%BW*ht'), '%BW·ht');
  assert.equal(unitLabel('N*m'), 'N·m');
  const doc = {
    status: 'Solve_Succeeded',
    success: true,
    iterations: 12,
    solve_s: 5.04,
    window_s: [0.5, 0.8],
    solved_window_s: [0.4, 0.9],
    mesh_intervals: 10,
    floor_height_m: -0.0256,
    body_weight_n: 580.5,
  };
  const line = solveSummary(doc).join(' · ');
  assert.equal(
    line,
    'Solve_Succeeded · 12 iterations · 5.0 s solve · window 0.50–0.80 s (solved 0.40–0.90 s, ' +
      '10 mesh intervals) · floor -0.026 m · body weight 581 N',
  );
});
