// Trial and run statuses as the API names them, and what a session's status is made of.

export const TRIAL_BUSY = new Set(['queued', 'processing']);
export const RUN_BUSY = new Set(['queued', 'running']);

/** One status for a session from its trials': busy wins, then failed, then done. */
export function sessionStatus(trials) {
  if (!trials.length) return 'empty';
  const statuses = new Set(trials.map((t) => t.status));
  if (statuses.has('processing')) return 'processing';
  if (statuses.has('queued')) return 'queued';
  if (statuses.has('failed')) return 'failed';
  if ([...statuses].every((s) => s === 'done')) return 'done';
  if (statuses.has('created')) return 'created';
  return 'uploaded';
}

export function isBusy(trials) {
  return trials.some((t) => TRIAL_BUSY.has(t.status));
}

/** "2/3 done" style summary of trial statuses. */
export function trialSummary(trials) {
  const done = trials.filter((t) => t.status === 'done').length;
  return `${done}/${trials.length} done`;
}

/** The step a failed run stopped at, or null. */
export function failedStep(run) {
  return run.steps.find((step) => step.status === 'failed') ?? null;
}

/** The step a running run is at: the first running one, else the first pending. */
export function currentStep(run) {
  return run.steps.find((s) => s.status === 'running') ?? run.steps.find((s) => s.status === 'pending') ?? null;
}
