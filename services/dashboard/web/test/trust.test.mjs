// The trust panel's pure parts: the 1-sigma band on a plot's samples, the interval verdict of
// a run comparison and the band's SVG path. Run with `node --test`.

import assert from 'node:assert/strict';
import { test } from 'node:test';

import { bandPath } from '../src/trial/plots.js';
import { dofInterval, sigmaBand, withinIntervals } from '../src/trial/trust.js';

const UNC = {
  mode: 'auto',
  dofs: { knee_angle_r: { sigma_deg: 2, bound95_deg: 4, poorly_observed: false } },
  series: { times_s: [0.1, 0.3], sigma_deg: { knee_angle_r: [1, 3] } },
};

test('sigmaBand interpolates between the solved frames and holds beyond them', () => {
  const band = sigmaBand(UNC, 'knee_angle_r', [0, 0.1, 0.2, 0.3, 0.5]);
  assert.deepEqual(Array.from(band, (v) => Math.round(v * 1e9) / 1e9), [1, 1, 2, 3, 3]);
  assert.equal(sigmaBand(UNC, 'hip_flexion_r', [0]), null);
  assert.equal(sigmaBand(null, 'knee_angle_r', [0]), null);
});

test('a difference inside both intervals is no difference', () => {
  const a = dofInterval(UNC, 'knee_angle_r');
  assert.equal(withinIntervals(2.5, a, a), true); // hypot(2, 2) = 2.83
  assert.equal(withinIntervals(3, a, a), false);
  assert.equal(withinIntervals(1, a, null), null);
});

test('bandPath draws one closed shape per finite run', () => {
  const id = (v) => v;
  const path = bandPath([0, 1, 2, 3, 4], [0, 0, NaN, 0, 0], [1, 1, 1, 1, 1], id, id);
  assert.equal(path.split('Z').length - 1, 2);
  assert.ok(path.startsWith('M0.0,1.0L1.0,1.0L1.0,-1.0L0.0,-1.0Z'));
});
