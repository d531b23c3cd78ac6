// The upload form for a new session: subject, calibration (JSON), and per trial a name, a
// kind and one video per calibration camera. Everything is checked before anything is sent.

import { card, h, replace } from '../dom.js';
import { FieldErrors, field } from '../fields.js';
import { newSentState, submitSession } from '../upload/submit.js';
import {
  HEIGHT_RANGE_M,
  MASS_RANGE_KG,
  VIDEO_EXTENSIONS,
  calibrationCameras,
  cutoffError,
  nameError,
  numberError,
  trialErrors,
} from '../upload/validate.js';

function numberInput(id, [lo, hi], step) {
  return h('input', { id, type: 'number', min: lo, max: hi, step, inputmode: 'decimal', required: true });
}

function progressView() {
  const box = h('div', { class: 'progress-box', id: 'upload-progress', 'aria-live': 'polite' });
  const bars = new Map();
  return {
    box,
    reset() {
      replace(box);
      bars.clear();
    },
    step(text) {
      box.append(h('p', { class: 'step-line' }, text));
    },
    file(label, fraction) {
      if (!bars.has(label)) {
        const bar = h('progress', { max: 1, value: 0 });
        const line = h('div', { class: 'file-progress' }, h('span', {}, label), bar);
        box.append(line);
        bars.set(label, { bar, line });
      }
      const { bar, line } = bars.get(label);
      if (fraction === null) {
        line.classList.add('failed');
        line.firstChild.textContent = `${label}: refused`;
      } else {
        bar.value = fraction;
        line.classList.remove('failed');
        line.firstChild.textContent = label;
      }
    },
  };
}

export async function uploadPage(ctx) {
  document.title = 'New session · markerflow';
  const formError = h('div', { class: 'form-error', id: 'form-error', role: 'alert' });
  const errors = new FieldErrors(formError);
  const sent = newSentState();
  let cameras = [];
  let calibrationDoc = null;
  let calibrationProblem = null;
  let nextKey = 0;
  const rows = [];

  // --- subject ---
  const name = field('Name or study code', h('input', { id: 'subject-name', maxlength: 200, required: true }));
  const height = field(
    'Height (m)',
    numberInput('subject-height', HEIGHT_RANGE_M, '0.01'),
    `${HEIGHT_RANGE_M[0]}–${HEIGHT_RANGE_M[1]} m`,
  );
  const mass = field(
    'Mass (kg)',
    numberInput('subject-mass', MASS_RANGE_KG, '0.1'),
    `${MASS_RANGE_KG[0]}–${MASS_RANGE_KG[1]} kg`,
  );
  const sexSelect = h(
    'select',
    { id: 'subject-sex' },
    ['', 'female', 'male', 'other'].map((v) => h('option', { value: v }, v || 'not given')),
  );
  const sex = field('Sex', sexSelect);
  errors.add('subject.name', name.input, name.error);
  errors.add('subject.height_m', height.input, height.error);
  errors.add('subject.mass_kg', mass.input, mass.error);
  errors.add('subject.sex', sex.input, sex.error);

  // --- calibration ---
  const calibration = field(
    'Calibration file (JSON)',
    h('input', { id: 'calibration', type: 'file', accept: '.json,application/json', required: true }),
    'markerflow calibration JSON: {"cameras": [{"name", "image_size", "K", "dist", "R", "t"}, …]}',
  );
  const cameraList = h('p', { class: 'muted', id: 'calibration-cameras' });
  errors.add('calibration', calibration.input, calibration.error);

  // --- trials ---
  const trialsBox = h('div', { class: 'trials', id: 'trial-rows' });
  const trialsError = h('p', { class: 'field-error', id: 'trials-error', role: 'alert' });
  errors.add('trials', null, trialsError);

  function drawFiles(row) {
    const keep = new Map(row.files);
    row.files.clear();
    for (const key of [...errors.fields.keys()]) if (key.startsWith(`trial.${row.key}.file.`)) errors.remove(key);
    const inputs = cameras.map((camera) => {
      const f =
        keep.get(camera) ??
        field(
          `Video · ${camera}`,
          h('input', { type: 'file', accept: VIDEO_EXTENSIONS.join(','), dataset: { camera } }),
        );
      row.files.set(camera, f);
      errors.add(`trial.${row.key}.file.${camera}`, f.input, f.error);
      return f.wrap;
    });
    replace(
      row.filesBox,
      inputs.length ? inputs : h('p', { class: 'muted' }, 'Choose the calibration first: it names the cameras.'),
    );
  }

  function addTrial(kind, trialName = '') {
    const key = String(++nextKey);
    const nameField = field('Trial name', h('input', { name: 'trial-name', value: trialName, maxlength: 200 }));
    const kindField = field(
      'Kind',
      h(
        'select',
        { name: 'trial-kind' },
        ['static', 'dynamic'].map((k) => h('option', { value: k }, k)),
      ),
    );
    kindField.input.value = kind;
    const removeButton = h('button', { type: 'button', class: 'link danger' }, 'Remove trial');
    const row = {
      key,
      nameField,
      kindField,
      files: new Map(),
      filesBox: h('div', { class: 'files' }),
      el: null,
    };
    row.el = h(
      'fieldset',
      { class: 'trial-row', dataset: { trialRow: key } },
      h('legend', {}, 'Trial'),
      h('div', { class: 'grid-2' }, nameField.wrap, kindField.wrap),
      row.filesBox,
      removeButton,
    );
    removeButton.addEventListener('click', () => {
      rows.splice(rows.indexOf(row), 1);
      row.el.remove();
      for (const k of [...errors.fields.keys()]) if (k.startsWith(`trial.${key}.`)) errors.remove(k);
    });
    errors.add(`trial.${key}.name`, nameField.input, nameField.error);
    errors.add(`trial.${key}.kind`, kindField.input, kindField.error);
    rows.push(row);
    drawFiles(row);
    trialsBox.append(row.el);
  }

  let calibrationParsed = Promise.resolve();
  async function readCalibration() {
    replace(calibration.error);
    calibration.input.removeAttribute('aria-invalid');
    cameras = [];
    calibrationDoc = null;
    calibrationProblem = null;
    const file = calibration.input.files[0];
    if (file) {
      try {
        ({ doc: calibrationDoc, cameras } = calibrationCameras(await file.text()));
      } catch (exc) {
        calibrationProblem = exc.message;
        errors.set('calibration', exc.message);
      }
    }
    replace(cameraList, cameras.length ? `Cameras: ${cameras.join(', ')}` : '');
    rows.forEach(drawFiles);
  }
  calibration.input.addEventListener('change', () => {
    calibrationParsed = readCalibration();
  });

  // --- processing ---
  const cutoff = field(
    'Filter cutoff (Hz, optional)',
    h('input', { id: 'filter-cutoff', type: 'number', min: 0, max: 500, step: 'any', inputmode: 'decimal' }),
    'Butterworth low-pass for the keypoints; empty: the pipeline default.',
  );
  errors.add('filter.cutoff_hz', cutoff.input, cutoff.error);

  const progress = progressView();
  const submit = h('button', { type: 'submit', class: 'primary', id: 'submit-session' }, 'Upload and process');

  function values() {
    return {
      subject: {
        name: name.input.value,
        height_m: Number(height.input.value),
        mass_kg: Number(mass.input.value),
        sex: sexSelect.value,
      },
      calibration: calibrationDoc,
      cameras,
      trials: rows.map((row) => ({
        key: row.key,
        name: row.nameField.input.value,
        kind: row.kindField.input.value,
        files: Object.fromEntries([...row.files].map(([camera, f]) => [camera, f.input.files[0]])),
      })),
      cutoff_hz: cutoff.input.value.trim() === '' ? null : Number(cutoff.input.value),
    };
  }

  function check(v) {
    const found = [
      ['subject.name', nameError(v.subject.name)],
      ['subject.height_m', numberError(height.input.value, HEIGHT_RANGE_M, 'm')],
      ['subject.mass_kg', numberError(mass.input.value, MASS_RANGE_KG, 'kg')],
      ['filter.cutoff_hz', cutoffError(cutoff.input.value)],
    ].filter(([, message]) => message);
    if (!calibration.input.files[0]) found.push(['calibration', 'Choose the calibration file.']);
    else if (!calibrationDoc) found.push(['calibration', calibrationProblem ?? 'The calibration could not be read.']);
    if (calibrationDoc) found.push(...trialErrors(v.trials, cameras));
    else if (!v.trials.length) found.push(['trials', 'Add at least one trial.']);
    return found;
  }

  const form = h(
    'form',
    { id: 'upload-form', novalidate: true },
    card('Subject', h('div', { class: 'grid-4' }, name.wrap, height.wrap, mass.wrap, sex.wrap)),
    card('Calibration', calibration.wrap, cameraList),
    card(
      'Trials',
      h(
        'p',
        { class: 'muted' },
        'One static trial (standing still, for scaling) and any number of dynamic ones; one video per camera each.',
      ),
      trialsBox,
      trialsError,
      h(
        'div',
        { class: 'actions' },
        h('button', { type: 'button', id: 'add-trial', onclick: () => addTrial('dynamic') }, 'Add trial'),
      ),
    ),
    card('Processing', cutoff.wrap),
    h('div', { class: 'card actions' }, submit, formError, progress.box),
  );

  form.addEventListener('submit', async (event) => {
    event.preventDefault();
    await calibrationParsed; // a file chosen just now may still be being read
    errors.clear();
    const v = values();
    const problems = check(v);
    if (problems.length) {
      for (const [key, message] of problems) errors.set(key, message);
      errors.set('form', 'Nothing was sent: fix the marked fields.');
      errors.focusFirst();
      return;
    }
    submit.disabled = true;
    progress.reset();
    try {
      const sessionId = await submitSession(v, sent, errors, progress);
      if (sessionId !== null) {
        ctx.navigate(`/sessions?new=${sessionId}`);
        return;
      }
      errors.set(
        'form',
        sent.session
          ? 'Fix the marked fields and submit again; what was accepted is kept.'
          : 'Fix the marked fields and submit again.',
      );
      errors.focusFirst();
    } finally {
      submit.disabled = false;
    }
  });

  replace(
    ctx.main,
    h('nav', { class: 'crumbs' }, h('a', { href: '/sessions' }, 'Sessions'), ' › New session'),
    h('h1', {}, 'New session'),
    form,
  );
  addTrial('static', 'static');
  addTrial('dynamic');
}
