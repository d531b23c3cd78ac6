// Checks the upload form makes before sending anything. The API checks again (and more:
// the calibration's matrices, each video's decoding); these catch the common mistakes early.

// Same bounds as services/db/subjects.py.
export const HEIGHT_RANGE_M = [0.5, 2.5];
export const MASS_RANGE_KG = [10, 300];
/** Run-config limits by key path: the names and bounds of the API's RunOverrides schema
 * (generated from pipeline/config_limits.py LIMITS; tests/dashboard/test_web_units.py holds them
 * to the OpenAPI document). */
export const RUN_LIMITS = {
  'filter.cutoff_hz': { gt: 0, le: 500, unit: 'Hz' },
};
export const VIDEO_EXTENSIONS = ['.mp4', '.mov', '.avi'];
const MAX_NAME = 200;
const MAX_CAMERA_NAME = 64;
const MIN_CAMERAS = 2;

/** An error message for a number typed into a field, or null when it is in [lo, hi]. */
export function numberError(text, [lo, hi], unit) {
  const trimmed = String(text ?? '').trim();
  if (!trimmed) return `Enter a number of ${unit}.`;
  const value = Number(trimmed);
  if (!Number.isFinite(value)) return `Not a number: ${trimmed}.`;
  if (value < lo || value > hi) return `Must be between ${lo} and ${hi} ${unit}.`;
  return null;
}

export function cutoffError(text) {
  const trimmed = String(text ?? '').trim();
  if (!trimmed) return null; // optional: the pipeline's default
  const value = Number(trimmed);
  const { gt: lo, le: hi, unit } = RUN_LIMITS['filter.cutoff_hz'];
  if (!Number.isFinite(value) || value <= lo || value > hi) return `Must be above ${lo} and at most ${hi} ${unit}.`;
  return null;
}

export function nameError(text, what = 'name') {
  const trimmed = String(text ?? '').trim();
  if (!trimmed) return `Enter a ${what}.`;
  if (trimmed.length > MAX_NAME) return `At most ${MAX_NAME} characters.`;
  return null;
}

/** The camera names of a calibration JSON text; throws Error with a message for the field. */
export function calibrationCameras(text) {
  let doc;
  try {
    doc = JSON.parse(text);
  } catch (exc) {
    throw new Error(`Not valid JSON: ${exc.message}`);
  }
  if (!doc || typeof doc !== 'object' || Array.isArray(doc))
    throw new Error('Expected a JSON object with a "cameras" list.');
  if (!Array.isArray(doc.cameras) || !doc.cameras.length) throw new Error('The calibration has no "cameras" list.');
  const names = doc.cameras.map((camera, i) => {
    const name = camera?.name;
    if (typeof name !== 'string' || !name.trim()) throw new Error(`Camera ${i + 1} has no "name".`);
    if (name.length > MAX_CAMERA_NAME)
      throw new Error(`Camera name "${name.slice(0, 20)}…" is longer than ${MAX_CAMERA_NAME} characters.`);
    return name;
  });
  const dupes = names.filter((n, i) => names.indexOf(n) !== i);
  if (dupes.length) throw new Error(`Camera "${dupes[0]}" is listed twice.`);
  if (names.length < MIN_CAMERAS)
    throw new Error(`At least ${MIN_CAMERAS} cameras are needed to triangulate; this calibration has ${names.length}.`);
  return { doc, cameras: names };
}

export function videoFileError(file) {
  if (!file) return 'Choose a video for this camera.';
  const dot = file.name.lastIndexOf('.');
  const ext = dot >= 0 ? file.name.slice(dot).toLowerCase() : '';
  if (!VIDEO_EXTENSIONS.includes(ext)) return `${file.name}: expected ${VIDEO_EXTENSIONS.join(', ')}.`;
  if (file.size === 0) return `${file.name} is empty.`;
  return null;
}

/**
 * Errors of the trials part as [fieldKey, message] pairs, where fieldKey is
 * `trial.<key>.name`, `trial.<key>.file.<camera>` or `trials` for the list as a whole.
 * `trials`: [{key, name, kind, files: {camera: File | undefined}}].
 */
export function trialErrors(trials, cameras) {
  const errors = [];
  if (!trials.length) {
    errors.push(['trials', 'Add at least one trial.']);
    return errors;
  }
  const statics = trials.filter((t) => t.kind === 'static');
  if (statics.length !== 1) {
    errors.push(['trials', `A session needs exactly one static trial (for scaling); this one has ${statics.length}.`]);
  }
  const seen = new Set();
  for (const trial of trials) {
    const name = trial.name.trim();
    const bad = nameError(name, 'trial name');
    if (bad) errors.push([`trial.${trial.key}.name`, bad]);
    else if (seen.has(name)) errors.push([`trial.${trial.key}.name`, `Another trial is already named "${name}".`]);
    seen.add(name);
    for (const camera of cameras) {
      const fileBad = videoFileError(trial.files[camera]);
      if (fileBad) errors.push([`trial.${trial.key}.file.${camera}`, fileBad]);
    }
  }
  return errors;
}
