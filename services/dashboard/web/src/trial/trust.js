// How far to trust a run: its uncertainty step's flags, shown at the top of the trial page,
// and per DOF the stated 1-sigma, drawn as a band around the joint angle and as a badge.
// `unc` is the run's uncertainty.json (or null when the step has not run or was off).

import { h } from '../dom.js';
import { interpolate } from './opensim-files.js';

/** The DOF's stated interval ({sigma_deg, bound95_deg, poorly_observed}) or null. */
export function dofInterval(unc, column) {
  return unc?.dofs?.[column] ?? null;
}

/** The stated 1-sigma of `column` on each of `times` (s), from the step's per-frame series
 * (linear between its frames, held flat beyond them), or null. */
export function sigmaBand(unc, column, times) {
  const series = unc?.series;
  const sigma = series?.sigma_deg?.[column];
  if (!sigma || !series.times_s?.length) return null;
  const t = series.times_s;
  const out = new Float64Array(times.length);
  for (let i = 0; i < times.length; i += 1) {
    const at = Math.min(t[t.length - 1], Math.max(t[0], times[i]));
    out[i] = t.length === 1 ? sigma[0] : interpolate(t, sigma, at);
  }
  return out;
}

/** Whether two runs' RMS difference on a DOF lies inside their combined 1-sigma: then the
 * runs are not different on it (null when either interval is unknown). */
export function withinIntervals(rms, a, b) {
  if (!a || !b || !Number.isFinite(rms)) return null;
  return rms <= Math.hypot(a.sigma_deg, b.sigma_deg);
}

/** A short badge for a DOF, e.g. "r ±2.1°" ("⚠" and amber when poorly observed), its
 * interval in full in the tooltip. */
export function dofBadge(unc, column, side = null) {
  const v = dofInterval(unc, column);
  if (!v) return null;
  const poor = v.poorly_observed ? ' (poorly observed)' : '';
  return h(
    'span',
    {
      class: `dof-badge${v.poorly_observed ? ' poor' : ''}`,
      title: `${column}: stated 1-sigma ${v.sigma_deg.toFixed(2)}°, 95% bound ${v.bound95_deg.toFixed(2)}°${poor}`,
      dataset: { dof: column, sigma: v.sigma_deg.toFixed(3) },
    },
    `${v.poorly_observed ? '⚠ ' : ''}${side ? `${side} ` : ''}±${v.sigma_deg.toFixed(1)}°`,
  );
}

/** The trust card: a verdict and each flag with what to do about it. */
export function trustPanel(unc) {
  if (!unc || unc.mode === 'off') {
    const why = unc ? 'The uncertainty step was off for this run.' : 'No uncertainty yet for this run.';
    return h('div', { class: 'trust', id: 'trust', dataset: { flagged: 'unknown' } }, h('p', { class: 'muted small' }, why));
  }
  const poor = unc.poorly_observed?.length
    ? h('p', { class: 'small', id: 'poorly-observed' }, unc.poorly_observed_note)
    : null;
  const widest = Object.entries(unc.dofs)
    .sort((a, b) => b[1].sigma_deg - a[1].sigma_deg)
    .slice(0, 3)
    .map(([dof, v]) => `${dof} ±${v.sigma_deg.toFixed(1)}°`);
  const verdict = unc.flagged
    ? h('p', { class: 'trust-verdict flagged' }, `⚠ ${unc.flags.length} flag(s): check before using these angles`)
    : h('p', { class: 'trust-verdict ok' }, 'No flags: every camera agrees with the others');
  return h(
    'div',
    { class: 'trust', id: 'trust', dataset: { flagged: String(unc.flagged) } },
    verdict,
    unc.flags.length
      ? h(
          'ul',
          { class: 'trust-flags' },
          unc.flags.map((f) => h('li', { dataset: { reason: f.reason, camera: f.camera ?? '' } }, f.message)),
        )
      : null,
    poor,
    h(
      'p',
      { class: 'muted small' },
      `Widest intervals (1-sigma of the trial's error): ${widest.join(', ')}. `,
      `From ${unc.variants.length} re-solves (${unc.variants.filter((v) => v.startsWith('without:')).length} `,
      `with a camera left out) on ${unc.frames_solved} frames; calibration ${unc.calibration}.`,
    ),
  );
}
