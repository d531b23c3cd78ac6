// The trial page: 3D playback of one run's OpenSim skeleton, keypoints and markers, the
// camera videos with their 2D keypoints overlaid, its joint angles with a cursor synced to
// the playback (one clock for all), its dynamics and quality report, the trial's runs (compare two,
// their skeletons overlaid; retry a failed one, process again) and downloads. Everything is
// read from the public API.

import { getAll, getJson, getText } from '../api.js';
import { badge, card, formatHeight, formatNumber, h, replace } from '../dom.js';
import { RUN_BUSY, TRIAL_BUSY, currentStep } from '../status.js';
import { anglesPanel } from '../trial/angles.js';
import { parseBodyTransforms } from '../trial/body-transforms.js';
import { downloadsPanel } from '../trial/downloads.js';
import { dynamicsCard } from '../trial/dynamics.js';
import { parseStorage, parseTrc } from '../trial/opensim-files.js';
import { createPlayback } from '../trial/playback.js';
import { qualityPanel } from '../trial/quality.js';
import { processForm, runsPanel } from '../trial/runs.js';
import { skeletonLayers } from '../trial/skeleton-layers.js';
import { videosPanel } from '../trial/videos.js';
import { trustPanel } from '../trial/trust.js';
import { createViewer } from '../trial/viewer3d.js';

const FAST_MS = 2000;
const SLOW_MS = 15_000;
const PARSERS = {
  keypoints_trc: parseTrc,
  markers_trc: parseTrc,
  kinematics_mot: parseStorage,
  ik_errors: parseStorage,
  report_json: (text) => JSON.parse(text),
  uncertainty_json: (text) => JSON.parse(text),
  body_transforms: parseBodyTransforms,
  dynamics_json: (text) => JSON.parse(text),
};

/** A run's artifacts by kind, with a signature that changes when one is added. */
async function listArtifacts(runId) {
  const list = (await getJson(`/runs/${runId}/artifacts`)).data;
  const byKind = new Map(list.filter((a) => a.kind !== 'keypoints_2d').map((a) => [a.kind, a]));
  return { runId, byKind, signature: `${runId}:${list.map((a) => a.id).join(',')}` };
}

/** The parsed files the page shows (null where missing), added to `listed`. */
async function loadFiles(listed) {
  const { runId, byKind } = listed;
  const files = {};
  await Promise.all(
    Object.entries(PARSERS).map(async ([kind, parse]) => {
      const artifact = byKind.get(kind);
      files[kind] = null;
      if (!artifact) return;
      try {
        files[kind] = parse(await getText(`/artifacts/${artifact.id}/download`));
      } catch (exc) {
        console.warn(`run ${runId}: cannot read ${kind}`, exc);
      }
    }),
  );
  return { ...listed, files };
}

async function loadRunFiles(runId) {
  return loadFiles(await listArtifacts(runId));
}

/** The scaled model a dynamic trial's IK used: the static trial's current run's. */
async function staticModel(trial) {
  if (trial.kind === 'static') return null;
  const statics = await getJson(`/trials?session_id=${trial.session_id}&kind=static&limit=1`);
  const runId = statics.data[0]?.current_run_id;
  if (!runId) return null;
  const artifacts = (await getJson(`/runs/${runId}/artifacts`)).data;
  return artifacts.find((a) => a.kind === 'scaled_osim') ?? null;
}

function runStatusNote(run) {
  if (!run) return h('p', { class: 'muted' }, 'This trial has not been processed yet.');
  if (RUN_BUSY.has(run.status)) {
    const step = currentStep(run);
    return h(
      'p',
      { class: 'notice', id: 'run-progress' },
      `Run #${run.id} is ${run.status}${step ? ` (${step.name}, ${Math.round(step.progress_pct)}%)` : ''}; results appear as its steps finish.`,
    );
  }
  return null;
}

export async function trialPage(ctx) {
  const trialId = Number(ctx.params[0]);
  let trial = await getJson(`/trials/${trialId}`);
  const session = await getJson(`/sessions/${trial.session_id}`);
  const subject = await getJson(`/subjects/${session.subject_id}`).catch(() => null);
  let runs = await getAll(`/trials/${trialId}/runs`);
  document.title = `${trial.name} · markerflow`;

  const requested = Number(ctx.query.get('run')) || null;
  const selectedId = () => requested ?? trial.current_run_id ?? runs[0]?.id ?? null;
  const selectedRun = () => runs.find((r) => r.id === selectedId()) ?? null;
  let comparing = null;
  const picked = new Set(); // runs ticked for comparing
  let runsSignature = null;
  let shown = null; // {signature, files, byKind} of the run on screen
  let live = []; // disposers of the viewer and playback
  const cursorTargets = [];
  let selectedPlot = null; // the joint-angle plot picked (its base name), kept across redraws

  const statusBox = h('div');
  const viewerBox = h('div', { class: 'viewer', id: 'viewer' });
  const controlsBox = h('div');
  const runsBox = h('div');
  const runsCard = card(
    'Runs of this trial',
    runsBox,
    processForm(trial, () => refresh()),
  );
  const downloadsBox = h('div');
  const videosBox = h('div', { id: 'videos-card' });
  const anglesBox = h('div', { id: 'angles' });
  const trustBox = h('div', { id: 'trust-card' });
  const qualityBox = h('div', { id: 'quality' });
  const dynamics = dynamicsCard({ trialKind: trial.kind, onSeek: (t) => playback?.seekTime(t) });

  const header = () =>
    card(
      null,
      h('h1', {}, trial.name, ' ', badge(trial.status)),
      h(
        'p',
        { class: 'muted' },
        `${trial.kind} trial · session #${session.id}`,
        subject
          ? ` · ${subject.name}, ${formatHeight(subject.height_m)}, ${formatNumber(subject.mass_kg, 1)} kg`
          : '',
        ` · cameras ${session.cameras.join(', ')}`,
      ),
      statusBox,
    );
  const headerBox = h('div', {}, header());

  replace(
    ctx.main,
    h(
      'nav',
      { class: 'crumbs' },
      h('a', { href: '/sessions' }, 'Sessions'),
      ' › ',
      h('a', { href: `/sessions/${session.id}` }, `Session #${session.id}`),
      ' › ',
      trial.name,
    ),
    headerBox,
    trustBox,
    h(
      'div',
      { class: 'trial-grid' },
      card(
        '3D playback',
        viewerBox,
        controlsBox,
        h(
          'p',
          { class: 'muted small' },
          'Drag to orbit, scroll to zoom. Floor grid: 20 cm; axes: X red, Y (up) green, Z blue.',
        ),
      ),
      h('div', { class: 'side' }, runsCard, downloadsBox),
    ),
    videosBox,
    anglesBox,
    dynamics.el,
    qualityBox,
  );

  const seek = (t) => playback?.seekTime(t);
  let playback = null;
  let viewer = null;

  function disposeLive() {
    for (const fn of live.splice(0)) fn();
    replace(videosBox);
    cursorTargets.length = 0;
    playback = null;
    viewer = null;
    skeletons.clear();
  }
  ctx.onLeave(disposeLive);
  const skeletons = skeletonLayers(viewerBox);
  ctx.onLeave(() => skeletons.dispose());
  const selectDofs = (columns, base) => {
    selectedPlot = base;
    skeletons.select(columns);
  };

  function drawAngles(files, other = null) {
    const mot = files.kinematics_mot;
    cursorTargets.splice(0, cursorTargets.length, ...cursorTargets.filter((c) => c.kind !== 'angles'));
    if (!mot) {
      const why =
        trial.kind === 'static'
          ? 'A static trial is used for scaling; it has no joint angles.'
          : 'The kinematics (IK) are not ready yet.';
      replace(anglesBox, card('Joint angles', h('p', { class: 'muted' }, why)));
      return;
    }
    // Comparing: `files` are run A's, `other` holds run B's kinematics.
    const uncertainty = files.uncertainty_json;
    const select = { onSelect: selectDofs, selected: selectedPlot };
    const panel = other
      ? anglesPanel(mot, {
          label: `run #${other.runId}`,
          other: { mot: other.otherMot, label: `run #${other.otherId}`, uncertainty: other.otherUncertainty },
          onSeek: seek,
          uncertainty,
          ...select,
        })
      : anglesPanel(mot, { onSeek: seek, uncertainty, ...select });
    cursorTargets.push({ kind: 'angles', setCursor: panel.setCursor });
    replace(
      anglesBox,
      card(other ? `Joint angles: run #${other.runId} vs run #${other.otherId}` : 'Joint angles', panel.el),
    );
  }

  function drawRun(loaded) {
    disposeLive();
    const { files } = loaded;
    const times = files.keypoints_trc?.times ?? files.markers_trc?.times ?? files.kinematics_mot?.time ?? null;
    replace(viewerBox);
    replace(controlsBox);
    if (times && times.length) {
      playback = createPlayback(times);
      live.push(() => playback.dispose());
      replace(controlsBox, playback.el, layerToggles(Boolean(files.body_transforms)), skeletons.note);
      if (files.keypoints_trc || files.markers_trc) {
        try {
          const v = createViewer(viewerBox, { keypoints: files.keypoints_trc, markers: files.markers_trc });
          viewer = v;
          live.push(() => v.dispose());
          cursorTargets.push({ kind: 'viewer', setCursor: (t) => v.setTime(t) });
          skeletons.set('a', files.body_transforms, loaded.runId, v);
        } catch (exc) {
          replace(viewerBox, h('p', { class: 'form-error' }, exc.message));
        }
      }
    } else {
      replace(viewerBox, h('p', { class: 'muted empty-viewer' }, 'No keypoints yet.'));
      drawVideosAlone();
    }
    if (playback) drawVideos(loaded.runId, playback, times[0]);
    drawAngles(files);
    replace(trustBox, trial.kind === 'static' ? null : card('How far to trust this run', trustPanel(files.uncertainty_json)));
    const quality = qualityPanel(files.report_json, files.ik_errors, { onSeek: seek });
    cursorTargets.push({ kind: 'quality', setCursor: quality.setCursor });
    dynamics.show(selectedRun(), files.dynamics_json);
    cursorTargets.push({ kind: 'dynamics', setCursor: dynamics.setCursor });
    replace(qualityBox, quality.el);
    playback?.subscribe((t) => {
      for (const target of cursorTargets) target.setCursor(t);
    });
  }

  /** The videos with the run's 2D keypoints, on `clock`; left out when there are none. */
  async function drawVideos(runId, clock, t0) {
    let videos;
    let keypoints = null;
    try {
      [videos, keypoints] = await Promise.all([
        getJson(`/trials/${trialId}/videos`),
        getJson(`/runs/${runId}/keypoints-2d`).catch((exc) => {
          console.warn(`run ${runId}: no 2D keypoints`, exc);
          return null;
        }),
      ]);
    } catch (exc) {
      if (playback === clock) replace(videosBox, card('Videos', h('p', { class: 'form-error' }, exc.message)));
      return;
    }
    // The run shown may have changed meanwhile; then its own call draws.
    if (!ctx.alive || playback !== clock || !videos.data.length) return;
    const panel = videosPanel({ videos: videos.data, keypoints, playback: clock, t0, renew: renewVideo });
    live.push(() => panel.dispose());
    replace(videosBox, card('Videos and 2D keypoints', panel.el));
  }

  /** A fresh signed link for one camera's video (GET /trials/{id}/videos), or undefined. */
  async function renewVideo(camera) {
    return (await getJson(`/trials/${trialId}/videos`)).data.find((v) => v.camera === camera);
  }

  /** Before any keypoints: the videos alone, on a clock of the first one's frames. */
  let alonePending = false;
  async function drawVideosAlone() {
    if (playback || alonePending) return;
    alonePending = true;
    const videos = await getJson(`/trials/${trialId}/videos`).catch(() => null);
    alonePending = false;
    const first = videos?.data[0];
    if (!ctx.alive || playback || !first?.fps || !first.frame_count) return;
    const clock = createPlayback(Array.from({ length: first.frame_count }, (_, i) => i / first.fps));
    const panel = videosPanel({ videos: videos.data, keypoints: null, playback: clock, t0: 0, renew: renewVideo });
    playback = clock;
    live.push(() => panel.dispose(), () => clock.dispose());
    replace(videosBox, card('Videos', clock.el, panel.el));
  }

  function layerToggles(withSkeleton) {
    const toggle = (name, label, onChange = (on) => viewer?.setVisible(name, on)) => {
      const box = h('input', { type: 'checkbox', dataset: { layer: name } });
      box.checked = true;
      box.addEventListener('change', () => onChange(box.checked));
      return h('label', { class: 'inline' }, box, ` ${label}`);
    };
    return h(
      'div',
      { class: 'layers' },
      withSkeleton ? toggle('skeleton', 'skeleton', (on) => skeletons.show(on)) : null,
      toggle('keypoints', 'keypoints'),
      toggle('segments', 'segments'),
      toggle('markers', 'markers'),
    );
  }

  async function drawDownloads(loaded) {
    const scaledModel = loaded.byKind.has('scaled_osim') ? null : await staticModel(trial).catch(() => null);
    replace(
      downloadsBox,
      downloadsPanel({ artifacts: loaded.byKind, scaledModel, sessionId: session.id, runId: selectedId() }),
    );
  }

  async function startCompare(a, b, { scroll = false } = {}) {
    const [fa, fb] = await Promise.all([loadRunFiles(a), loadRunFiles(b)]);
    if (!fa.files.kinematics_mot || !fb.files.kinematics_mot) {
      replace(
        anglesBox,
        card('Joint angles', h('p', { class: 'form-error' }, 'Both runs need kinematics to be compared.')),
      );
      return;
    }
    comparing = [a, b];
    // The skeletons follow the plots: run A's bones, and run B's over them in its colour.
    skeletons.set('a', fa.files.body_transforms, a, viewer);
    skeletons.set('b', fb.files.body_transforms, b, viewer);
    drawAngles(fa.files, {
      runId: a,
      otherId: b,
      otherMot: fb.files.kinematics_mot,
      otherUncertainty: fb.files.uncertainty_json,
    });
    drawRuns();
    if (scroll) anglesBox.scrollIntoView({ block: 'start' });
  }

  function drawRuns({ force = true } = {}) {
    // Redrawn only when something changed, so a poll does not undo a click in progress.
    const signature = JSON.stringify([
      trial.status,
      trial.current_run_id,
      comparing,
      runs.map((r) => [r.id, r.status, r.steps.map((st) => [st.status, st.progress_pct])]),
    ]);
    if (!force && signature === runsSignature) return;
    runsSignature = signature;
    replace(
      runsBox,
      runsPanel(trial, runs, {
        selectedId: selectedId(),
        picked,
        comparing,
        onCompare: (a, b) => startCompare(a, b, { scroll: true }),
        onStopCompare: () => {
          comparing = null;
          skeletons.set('b', null, null, viewer);
          if (shown) {
            skeletons.set('a', shown.files.body_transforms, shown.runId, viewer);
            drawAngles(shown.files);
          }
          drawRuns();
        },
        onChanged: refresh,
      }),
    );
  }

  async function showSelected() {
    const run = selectedRun();
    replace(statusBox, runStatusNote(run));
    if (!run) {
      drawVideosAlone();
      replace(anglesBox);
      replace(qualityBox);
      dynamics.show(null);
      replace(
        downloadsBox,
        downloadsPanel({ artifacts: new Map(), scaledModel: null, sessionId: session.id, runId: null }),
      );
      return;
    }
    const listed = await listArtifacts(run.id);
    // A step's status can change with no new file (dynamics failing): the card follows it.
    if (ctx.alive && shown?.signature === listed.signature) dynamics.show(run, shown.files.dynamics_json);
    if (!ctx.alive || shown?.signature === listed.signature) return;
    const loaded = await loadFiles(listed);
    if (!ctx.alive) return;
    shown = loaded;
    drawRun(loaded);
    if (comparing) startCompare(...comparing);
    await drawDownloads(loaded);
  }

  async function refresh() {
    [trial, runs] = await Promise.all([getJson(`/trials/${trialId}`), getAll(`/trials/${trialId}/runs`)]);
    if (!ctx.alive) return;
    replace(headerBox, header());
    drawRuns({ force: false });
    await showSelected();
  }

  drawRuns();
  ctx.poll(refresh, () =>
    TRIAL_BUSY.has(trial.status) || runs.some((r) => RUN_BUSY.has(r.status)) ? FAST_MS : SLOW_MS,
  );
}
