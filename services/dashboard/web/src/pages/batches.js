// Batches: re-running many trials with one setting. The list shows each batch's progress;
// a batch's page lists its runs, failures first, with links to their trials.

import { ApiError, getAll, getJson, sendJson } from '../api.js';
import { badge, card, formatDate, formatNumber, h, replace, table } from '../dom.js';
import { FieldErrors, field } from '../fields.js';
import { RUN_BUSY, failedStep } from '../status.js';
import { cutoffError } from '../upload/validate.js';

const ORDER = ['done', 'failed', 'running', 'queued'];

function progressBar(batch) {
  const total = batch.run_count || 1;
  const bar = h('div', {
    class: 'stacked',
    role: 'img',
    'aria-label': ORDER.map((s) => `${batch.counts[s] ?? 0} ${s}`).join(', '),
  });
  for (const status of ORDER) {
    const n = batch.counts[status] ?? 0;
    if (n)
      bar.append(
        h('span', {
          class: `seg status-${status}`,
          style: { width: `${(100 * n) / total}%` },
          title: `${n} ${status}`,
        }),
      );
  }
  return bar;
}

function summary(batch) {
  const parts = ORDER.filter((s) => batch.counts[s]).map((s) => `${batch.counts[s]} ${s}`);
  return `${parts.join(' · ') || 'no runs'} of ${batch.run_count}`;
}

/** "k: v · …" of a filter or of nested run overrides (by key path: "filter.cutoff_hz: 8"). */
function describe(obj, prefix = '') {
  return Object.entries(obj ?? {})
    .filter(([, v]) => v !== false && v !== null)
    .map(([k, v]) =>
      v && typeof v === 'object' && !Array.isArray(v)
        ? describe(v, `${prefix}${k}.`)
        : `${prefix}${k}: ${Array.isArray(v) ? v.join(', ') : v}`,
    )
    .join(' · ');
}

function createForm(onCreated) {
  const formError = h('div', { class: 'form-error', role: 'alert' });
  const errors = new FieldErrors(formError);
  const sessions = field('Session ids', h('input', { id: 'batch-sessions', placeholder: 'e.g. 3, 4, 7' }));
  const enhancer = field('Made with enhancer', h('input', { id: 'batch-enhancer', placeholder: 'any' }));
  const cutoff = field('New filter cutoff (Hz)', h('input', { id: 'batch-cutoff', type: 'number', step: 'any' }));
  errors.add('filter.session_ids', sessions.input, sessions.error);
  errors.add('filter.enhancer', enhancer.input, enhancer.error);
  errors.add('settings.filter.cutoff_hz', cutoff.input, cutoff.error);
  const submit = h('button', { type: 'submit', class: 'primary' }, 'Queue batch');
  const form = h(
    'form',
    { novalidate: true, id: 'batch-form' },
    h('div', { class: 'grid-3' }, sessions.wrap, enhancer.wrap, cutoff.wrap),
    h('div', { class: 'actions' }, submit),
    formError,
  );
  form.addEventListener('submit', async (event) => {
    event.preventDefault();
    errors.clear();
    const ids = sessions.input.value.split(/[\s,]+/).filter(Boolean);
    const bad = ids.find((id) => !/^\d+$/.test(id) || Number(id) < 1);
    if (bad) errors.set('filter.session_ids', `Not a session id: ${bad}.`);
    const cutoffBad = cutoffError(cutoff.input.value);
    if (cutoffBad) errors.set('settings.filter.cutoff_hz', cutoffBad);
    if (!ids.length && !enhancer.input.value.trim())
      errors.set('filter.session_ids', 'Give session ids or an enhancer.');
    if (errors.any) return;
    const body = { filter: {}, settings: {} };
    if (ids.length) body.filter.session_ids = ids.map(Number);
    if (enhancer.input.value.trim()) body.filter.enhancer = enhancer.input.value.trim();
    if (cutoff.input.value.trim()) body.settings.filter = { cutoff_hz: Number(cutoff.input.value) };
    submit.disabled = true;
    try {
      const created = await sendJson('POST', '/batches', body);
      onCreated(created);
    } catch (exc) {
      const key = exc instanceof ApiError && exc.field ? exc.field.replace(/\.\d+$/, '') : 'form';
      errors.set(key, exc.message);
    } finally {
      submit.disabled = false;
    }
  });
  return form;
}

export async function batchesPage(ctx) {
  document.title = 'Batches · markerflow';
  const listBox = h('div', { id: 'batches' }, h('p', { class: 'muted' }, 'Loading…'));
  const skippedBox = h('div');
  let batches = [];
  const draw = () => {
    if (!batches.length) {
      replace(listBox, h('p', { class: 'muted' }, 'No batches yet.'));
      return;
    }
    const rows = batches.map((b) =>
      h(
        'tr',
        { dataset: { batchId: String(b.id) } },
        h('td', {}, h('a', { href: `/batches/${b.id}` }, `#${b.id}`)),
        h('td', {}, progressBar(b), h('span', { class: 'small muted' }, summary(b))),
        h(
          'td',
          {},
          b.counts.failed ? h('a', { href: `/batches/${b.id}`, class: 'danger' }, `${b.counts.failed} failed`) : '–',
        ),
        h('td', { class: 'small' }, describe(b.filter)),
        h('td', { class: 'small' }, describe(b.settings) || 'defaults'),
        h('td', { class: 'small' }, formatDate(b.created_at)),
      ),
    );
    replace(
      listBox,
      table(['Batch', 'Progress', 'Failures', 'Filter', 'Settings', 'Created'], rows, { class: 'list' }),
    );
  };
  const onCreated = (created) => {
    replace(
      skippedBox,
      created.skipped.length
        ? h(
            'details',
            { class: 'notice' },
            h('summary', {}, `${created.skipped.length} trial(s) skipped`),
            h(
              'ul',
              {},
              created.skipped.map((s) =>
                h('li', {}, h('a', { href: `/trials/${s.trial_id}` }, `trial ${s.trial_id}`), `: ${s.reason}`),
              ),
            ),
          )
        : null,
    );
    batches = [created, ...batches.filter((b) => b.id !== created.id)];
    draw();
  };
  replace(
    ctx.main,
    card('Batches', listBox),
    card(
      'New batch',
      h('p', { class: 'muted' }, 'Run every matching trial again; older runs are kept.'),
      createForm(onCreated),
      skippedBox,
    ),
  );
  ctx.poll(
    async () => {
      batches = (await getJson('/batches?limit=100')).data;
      if (ctx.alive) draw();
    },
    () => (batches.some((b) => (b.counts.queued ?? 0) + (b.counts.running ?? 0) > 0) ? 2000 : 10_000),
  );
}

export async function batchPage(ctx) {
  const batchId = Number(ctx.params[0]);
  document.title = `Batch #${batchId} · markerflow`;
  const head = h('div');
  const body = h('div', { id: 'batch-runs' });
  replace(
    ctx.main,
    h('nav', { class: 'crumbs' }, h('a', { href: '/batches' }, 'Batches'), ` › Batch #${batchId}`),
    head,
    body,
  );
  let busy = true;
  ctx.poll(
    async () => {
      const [batch, runs] = await Promise.all([getJson(`/batches/${batchId}`), getAll(`/runs?batch_id=${batchId}`)]);
      if (!ctx.alive) return;
      busy = runs.some((r) => RUN_BUSY.has(r.status));
      replace(
        head,
        card(
          `Batch #${batchId}`,
          progressBar(batch),
          h('p', {}, summary(batch)),
          h(
            'p',
            { class: 'small muted' },
            `${describe(batch.filter)} · settings: ${describe(batch.settings) || 'defaults'}`,
          ),
        ),
      );
      const failedFirst = (a, b) => (b.status === 'failed') - (a.status === 'failed') || a.id - b.id;
      const sorted = [...runs].sort(failedFirst);
      const rows = sorted.map((run) => {
        const step = failedStep(run);
        return h(
          'tr',
          { dataset: { runId: String(run.id), status: run.status } },
          h('td', {}, h('a', { href: `/trials/${run.trial_id}?run=${run.id}` }, `run #${run.id}`)),
          h('td', {}, h('a', { href: `/trials/${run.trial_id}` }, `trial ${run.trial_id}`)),
          h('td', {}, badge(run.status)),
          h('td', { class: 'num' }, `${formatNumber(run.settings?.filter?.cutoff_hz)} Hz`),
          h(
            'td',
            { class: 'small' },
            run.status === 'failed'
              ? `${step ? `${step.name}: ` : ''}${step?.error_message ?? run.error_message ?? ''}`
              : '',
          ),
        );
      });
      replace(
        body,
        card(
          'Runs',
          rows.length
            ? table(['Run', 'Trial', 'Status', 'Cutoff', 'Failure'], rows, { class: 'list' })
            : h('p', {}, 'No runs.'),
        ),
      );
    },
    () => (busy ? 2000 : 15_000),
  );
}
