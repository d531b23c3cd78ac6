// The runs of a trial: which one is shown, picking two to compare, failed runs with their
// failed step and a "retry from this step" button, and processing the trial again.

import { ApiError, sendJson } from '../api.js';
import { badge, formatDate, formatNumber, h, replace, table } from '../dom.js';
import { FieldErrors, field } from '../fields.js';
import { cutoffError } from '../upload/validate.js';
import { currentStep, failedStep } from '../status.js';

function stepNote(run) {
  if (run.status === 'failed') {
    const step = failedStep(run);
    return step ? `failed at ${step.name}` : 'failed before its steps ran';
  }
  if (run.status === 'running' || run.status === 'queued') {
    const step = currentStep(run);
    return step ? `${step.name} ${Math.round(step.progress_pct)}%` : '';
  }
  const total = run.steps.reduce((sum, step) => sum + (step.seconds ?? 0), 0);
  return total ? `${total.toFixed(1)} s` : '';
}

function shortDate(iso) {
  const date = new Date(iso);
  const today = new Date().toDateString() === date.toDateString();
  return today ? date.toLocaleTimeString([], { hour: '2-digit', minute: '2-digit' }) : date.toLocaleDateString();
}

function failureRow(run, trial, onChanged) {
  const step = failedStep(run);
  const message = h('p', { class: 'field-error', role: 'alert' });
  const canRetry = trial.current_run_id === run.id && !['queued', 'processing'].includes(trial.status);
  const retry = h(
    'button',
    { type: 'button', class: 'retry', dataset: { runId: String(run.id) } },
    step ? `Retry from ${step.name}` : 'Retry',
  );
  retry.addEventListener('click', async () => {
    retry.disabled = true;
    replace(message);
    try {
      await sendJson('POST', `/runs/${run.id}/retry`);
      await onChanged();
    } catch (exc) {
      replace(message, exc instanceof ApiError ? exc.message : String(exc));
      retry.disabled = false;
    }
  });
  return h(
    'tr',
    { class: 'failure', dataset: { failedRun: String(run.id) } },
    h(
      'td',
      { colspan: 7 },
      h(
        'div',
        { class: 'failure-box' },
        h('strong', {}, step ? `Step “${step.name}” failed` : 'The run failed'),
        step?.error_type || run.error_type
          ? h('span', { class: 'muted' }, ` (${step?.error_type ?? run.error_type})`)
          : null,
        h('p', { class: 'failure-message' }, step?.error_message ?? run.error_message ?? 'no message was recorded'),
        canRetry
          ? retry
          : h(
              'p',
              { class: 'muted small' },
              'Only the trial’s current run can be retried; process the trial again instead.',
            ),
        message,
      ),
    ),
  );
}

/**
 * The runs table. `runs`: the trial's runs, newest first; `picked`: a Set of run ids ticked
 * for comparing, kept by the caller across redraws. Callbacks: onCompare(runA, runB),
 * onStopCompare(), onChanged() after a retry.
 */
export function runsPanel(trial, runs, { selectedId, picked, comparing, onCompare, onStopCompare, onChanged }) {
  const compareButton = h('button', { type: 'button', id: 'compare-runs' }, 'Compare selected runs');
  const compareNote = h('span', { class: 'muted small' });
  const refresh = () => {
    compareButton.disabled = picked.size !== 2;
    replace(compareNote, picked.size === 2 ? '' : 'pick two finished runs');
  };
  const rows = [];
  for (const run of runs) {
    const box = h('input', {
      type: 'checkbox',
      'aria-label': `compare run ${run.id}`,
      dataset: { compareRun: String(run.id) },
    });
    box.checked = picked.has(run.id);
    box.disabled = run.status !== 'done';
    box.addEventListener('change', () => {
      if (box.checked) picked.add(run.id);
      else picked.delete(run.id);
      refresh();
    });
    const viewing = run.id === selectedId;
    rows.push(
      h(
        'tr',
        { dataset: { runId: String(run.id), status: run.status }, class: viewing ? 'selected' : null },
        h('td', {}, box),
        h(
          'td',
          {},
          viewing ? h('strong', {}, `#${run.id}`) : h('a', { href: `/trials/${trial.id}?run=${run.id}` }, `#${run.id}`),
          run.id === trial.current_run_id ? h('span', { class: 'muted small' }, ' current') : null,
        ),
        h('td', {}, badge(run.status)),
        h('td', { class: 'num' }, `${formatNumber(run.settings?.filter?.cutoff_hz, 1)} Hz`),
        // The enhancer that ran ('auto' resolves when the run's enhancement step runs).
        h('td', { dataset: { role: 'enhancer' } }, run.model_versions?.enhancer?.name ?? run.settings?.enhancer?.model ?? ''),
        h('td', { class: 'small' }, stepNote(run)),
        h('td', { class: 'small', title: formatDate(run.created_at) }, shortDate(run.created_at)),
      ),
    );
    if (run.status === 'failed') rows.push(failureRow(run, trial, onChanged));
  }
  compareButton.addEventListener('click', () => {
    const [a, b] = [...picked].sort((x, y) => x - y);
    onCompare(a, b);
  });
  refresh();
  const stop = comparing
    ? h('button', { type: 'button', class: 'link', id: 'stop-compare', onclick: onStopCompare }, 'Stop comparing')
    : null;
  return h(
    'div',
    {},
    runs.length
      ? table(['', 'Run', 'Status', 'Cutoff', 'Enhancer', 'Time', 'Created'], rows, {
          class: 'list compact',
          id: 'runs',
        })
      : h('p', { class: 'muted' }, 'No runs yet.'),
    h('div', { class: 'actions' }, compareButton, compareNote, stop),
  );
}

/** "Process again" with another filter cutoff or enhancer: a new run of the trial. */
export function processForm(trial, onChanged) {
  const formError = h('p', { class: 'form-error', role: 'alert' });
  const errors = new FieldErrors(formError);
  const cutoff = field(
    'Filter cutoff (Hz)',
    h('input', { id: 'rerun-cutoff', type: 'number', step: 'any', min: 0, max: 500 }),
  );
  const enhancer = field('Enhancer', h('input', { id: 'rerun-enhancer', placeholder: 'default' }));
  errors.add('filter.cutoff_hz', cutoff.input, cutoff.error);
  errors.add('enhancer.model', enhancer.input, enhancer.error);
  const submit = h('button', { type: 'submit', id: 'process-again' }, 'Process again');
  const form = h(
    'form',
    { class: 'process-form', novalidate: true },
    h('h3', {}, 'Process again'),
    h('div', { class: 'grid-2' }, cutoff.wrap, enhancer.wrap),
    h('div', { class: 'actions' }, submit),
    formError,
  );
  form.addEventListener('submit', async (event) => {
    event.preventDefault();
    errors.clear();
    const bad = cutoffError(cutoff.input.value);
    if (bad) {
      errors.set('filter.cutoff_hz', bad);
      return;
    }
    const body = {};
    if (cutoff.input.value.trim()) body.filter = { cutoff_hz: Number(cutoff.input.value) };
    if (enhancer.input.value.trim()) body.enhancer = { model: enhancer.input.value.trim() };
    submit.disabled = true;
    try {
      await sendJson('POST', `/trials/${trial.id}/process`, body);
      await onChanged();
    } catch (exc) {
      errors.set(exc instanceof ApiError ? (exc.field ?? 'form') : 'form', exc.message);
    } finally {
      submit.disabled = false;
    }
  });
  return form;
}
