// Downloads of a run's files (TRC, C3D, MOT, scaled OSIM, report, IK errors, and the dynamics
// step's GRF, joint moments and inverse dynamics) and the session zip.

import { download } from '../api.js';
import { card, h, replace } from '../dom.js';

const LABELS = [
  ['markers_trc', 'Markers (TRC)'],
  ['markers_c3d', 'Markers (C3D)'],
  ['keypoints_trc', 'Keypoints (TRC)'],
  ['kinematics_mot', 'Kinematics (MOT)'],
  ['scaled_osim', 'Scaled model (OSIM)'],
  ['report_json', 'Report (JSON)'],
  ['ik_errors', 'IK marker errors (STO)'],
  ['grf_mot', 'GRF (MOT)'],
  ['grf_xml', 'GRF external loads (XML)'],
  ['joint_moments_sto', 'Joint moments (STO)'],
  ['inverse_dynamics_sto', 'Inverse dynamics (STO)'],
];

/**
 * `artifacts`: the run's, by kind. `scaledModel`: the scaled_osim artifact to offer when
 * the run has none (a dynamic trial's model comes from the session's static trial).
 */
export function downloadsPanel({ artifacts, scaledModel, sessionId, runId }) {
  const message = h('p', { class: 'field-error', role: 'alert' });
  const button = (label, path, name, id) => {
    const b = h('button', { type: 'button', class: 'download', id, dataset: { download: id } }, label);
    b.addEventListener('click', async () => {
      replace(message);
      b.disabled = true;
      try {
        await download(path, name);
      } catch (exc) {
        replace(message, exc.message);
      } finally {
        b.disabled = false;
      }
    });
    return b;
  };
  const buttons = LABELS.map(([kind, label]) => {
    const artifact = artifacts.get(kind) ?? (kind === 'scaled_osim' ? scaledModel : null);
    if (!artifact) return null;
    const note = artifact.run_id !== runId ? ' (static trial)' : '';
    return button(`${label}${note}`, `/artifacts/${artifact.id}/download`, `run${artifact.run_id}_${kind}`, kind);
  });
  return card(
    'Downloads',
    h(
      'div',
      { class: 'downloads' },
      buttons,
      button(
        'Session zip (OpenCap layout)',
        `/sessions/${sessionId}/download`,
        `session_${sessionId}.zip`,
        'session-zip',
      ),
    ),
    buttons.some(Boolean) ? null : h('p', { class: 'muted' }, 'This run has no files yet.'),
    message,
  );
}
