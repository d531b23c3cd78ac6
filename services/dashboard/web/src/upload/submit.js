// Sending a new session through the public API, step by step: subject, session (with its
// calibration), trials, one upload per camera per trial, then processing. What was created
// is remembered in `sent`, so after an error the user fixes the field and submits again:
// nothing is created twice and accepted uploads are not sent again.

import { ApiError, sendJson, uploadFile } from '../api.js';

/** What one submission has created so far (kept across submits of the same form). */
export function newSentState() {
  return { subject: null, session: null, trials: new Map(), uploads: new Map() };
}

function same(a, b) {
  return JSON.stringify(a) === JSON.stringify(b);
}

function fileSignature(file) {
  return `${file.name}|${file.size}|${file.lastModified}`;
}

/** Record an API error at `prefix + field`, else at `fallbackKey` (or the form). */
function report(errors, exc, { prefix = '', fallbackKey = null, known = [] } = {}) {
  const message = exc instanceof ApiError ? exc.message : String(exc);
  const field = exc instanceof ApiError ? exc.field : null;
  if (field && known.includes(field)) errors.set(`${prefix}${field}`, message);
  else if (fallbackKey) errors.set(fallbackKey, message);
  else errors.set('form', message);
}

async function sendSubject(values, sent, errors) {
  const body = {
    name: values.name.trim(),
    height_m: values.height_m,
    mass_kg: values.mass_kg,
    sex: values.sex || null,
  };
  try {
    if (!sent.subject) sent.subject = { id: (await sendJson('POST', '/subjects', body)).id, body };
    else if (!same(sent.subject.body, body)) {
      await sendJson('PATCH', `/subjects/${sent.subject.id}`, body);
      sent.subject.body = body;
    }
    return true;
  } catch (exc) {
    report(errors, exc, {
      prefix: 'subject.',
      known: ['name', 'height_m', 'mass_kg', 'sex'],
      fallbackKey: 'subject.name',
    });
    return false;
  }
}

async function sendSession(calibration, sent, errors) {
  try {
    if (!sent.session) {
      const body = { subject_id: sent.subject.id, calibration };
      sent.session = { id: (await sendJson('POST', '/sessions', body)).id, calibration };
    } else if (!same(sent.session.calibration, calibration)) {
      await sendJson('PATCH', `/sessions/${sent.session.id}`, { calibration });
      sent.session.calibration = calibration;
    }
    return true;
  } catch (exc) {
    report(errors, exc, { fallbackKey: 'calibration' });
    return false;
  }
}

async function sendTrial(trial, sent, errors) {
  const prefix = `trial.${trial.key}.`;
  const name = trial.name.trim();
  const known = sent.trials.get(trial.key);
  try {
    if (known && known.kind !== trial.kind) {
      // The kind of a trial cannot change: replace it (it has no run yet).
      await sendJson('DELETE', `/trials/${known.id}`);
      sent.trials.delete(trial.key);
      for (const k of sent.uploads.keys()) if (k.startsWith(`${trial.key}/`)) sent.uploads.delete(k);
    }
    const current = sent.trials.get(trial.key);
    if (!current) {
      const created = await sendJson('POST', '/trials', { session_id: sent.session.id, name, kind: trial.kind });
      sent.trials.set(trial.key, { id: created.id, name, kind: trial.kind });
    } else if (current.name !== name) {
      await sendJson('PATCH', `/trials/${current.id}`, { name });
      current.name = name;
    }
    return true;
  } catch (exc) {
    report(errors, exc, { prefix, known: ['name', 'kind'], fallbackKey: `${prefix}name` });
    return false;
  }
}

/** Trials created by an earlier submit whose rows were removed since. */
async function dropRemovedTrials(trials, sent, errors) {
  const keys = new Set(trials.map((t) => t.key));
  for (const [key, known] of [...sent.trials]) {
    if (keys.has(key)) continue;
    try {
      await sendJson('DELETE', `/trials/${known.id}`);
      sent.trials.delete(key);
    } catch (exc) {
      report(errors, exc, { fallbackKey: 'trials' });
    }
  }
}

async function sendUploads(trial, cameras, sent, errors, progress) {
  const trialId = sent.trials.get(trial.key).id;
  let ok = true;
  for (const camera of cameras) {
    const file = trial.files[camera];
    const uploadKey = `${trial.key}/${camera}`;
    if (sent.uploads.get(uploadKey) === fileSignature(file)) continue;
    const label = `${trial.name.trim()} · ${camera}`;
    try {
      await uploadFile(`/trials/${trialId}/uploads/${encodeURIComponent(camera)}`, file, (f) =>
        progress.file(label, f),
      );
      sent.uploads.set(uploadKey, fileSignature(file));
    } catch (exc) {
      ok = false;
      progress.file(label, null);
      // Whatever the API blamed (file, kind, camera, status), it concerns this input.
      report(errors, exc, { fallbackKey: `trial.${trial.key}.file.${camera}` });
    }
  }
  return ok;
}

/**
 * Send the form's `values` ({subject, calibration, cameras, trials, cutoff_hz}); returns the
 * session id once it is queued for processing, or null after recording errors in `errors`.
 * `progress` has step(text) and file(label, fraction | null).
 */
export async function submitSession(values, sent, errors, progress) {
  progress.step('Creating the subject…');
  if (!(await sendSubject(values.subject, sent, errors))) return null;
  progress.step('Creating the session…');
  if (!(await sendSession(values.calibration, sent, errors))) return null;
  progress.step('Creating the trials…');
  await dropRemovedTrials(values.trials, sent, errors);
  let ok = true;
  for (const trial of values.trials) ok = (await sendTrial(trial, sent, errors)) && ok;
  if (!ok) return null;
  progress.step('Uploading videos…');
  for (const trial of values.trials) {
    ok = (await sendUploads(trial, values.cameras, sent, errors, progress)) && ok;
  }
  if (!ok) return null;
  progress.step('Queueing the session for processing…');
  const overrides = values.cutoff_hz === null ? {} : { filter: { cutoff_hz: values.cutoff_hz } };
  try {
    await sendJson('POST', `/sessions/${sent.session.id}/process`, overrides);
  } catch (exc) {
    report(errors, exc, { known: ['filter.cutoff_hz'], fallbackKey: 'form' });
    return null;
  }
  return sent.session.id;
}
