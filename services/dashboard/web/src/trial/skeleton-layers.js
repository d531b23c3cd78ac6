// The trial page's skeletons: run A's (the run shown, or the first of two compared) and, when
// comparing, run B's over it in a second colour; the joint of the picked joint-angle plot
// tinted; a legend under the 3D view; and window.__skeleton, which the browser tests read.

import { h, replace } from '../dom.js';
import { dofBody } from './body-transforms.js';
import { SKELETON_COLORS, createSkeleton } from './skeleton.js';

const hex = (color) => `#${color.toString(16).padStart(6, '0')}`;
const key = (color, ...text) => h('span', { class: 'key', style: { '--key': hex(color) } }, ...text);

/**
 * `viewerBox`: the 3D view's element (it gets data-skeleton-meshes once the bones load).
 * Returns {note (the legend element), set(role, transforms, runId, viewer), select(columns),
 * show(on), clear(), dispose()}.
 */
export function skeletonLayers(viewerBox) {
  const skeletons = {}; // role -> {runId, transforms, skeleton, loaded, viewer}
  const note = h('p', { class: 'muted small', id: 'skeleton-legend' });
  let shown = true;
  let bodies = []; // highlighted

  const drawNote = () => {
    const roles = Object.keys(skeletons).sort();
    if (!roles.length) {
      replace(note);
      return;
    }
    const failed = roles.some((r) => skeletons[r].loaded && skeletons[r].skeleton.meshCount() === 0);
    const lit = skeletons.a?.skeleton.highlighted() ?? skeletons.b?.skeleton.highlighted() ?? [];
    replace(
      note,
      'OpenSim skeleton ',
      h('span', { class: 'legend' }, roles.map((r) => key(SKELETON_COLORS[r], `run #${skeletons[r].runId}`))),
      roles.some((r) => !skeletons[r].loaded) ? ' · loading the bones…' : '',
      failed ? h('span', { class: 'form-error' }, ' · the bone meshes could not be loaded') : '',
      lit.length
        ? [' · highlighted: ', key(SKELETON_COLORS.highlight, lit.join(', '))]
        : ' · click a joint-angle plot to highlight its joint',
    );
  };

  const remove = (role) => {
    const entry = skeletons[role];
    if (!entry) return;
    entry.viewer.removeLayer(`skeleton-${role}`);
    entry.skeleton.dispose();
    delete skeletons[role];
  };

  /** Show run `runId`'s `transforms` (parseBodyTransforms; null: none) as `role` in `viewer`. */
  const set = (role, transforms, runId, viewer) => {
    const current = skeletons[role];
    const same = current && current.runId === runId && current.viewer === viewer && transforms;
    if (!same) {
      remove(role);
      if (transforms && viewer) add(role, transforms, runId, viewer);
    }
    drawNote();
  };

  const add = (role, transforms, runId, viewer) => {
    const skeleton = createSkeleton(transforms, { color: SKELETON_COLORS[role], opacity: role === 'b' ? 0.75 : 1 });
    const entry = { runId, transforms, skeleton, loaded: false, viewer };
    skeletons[role] = entry;
    skeleton.mesh.visible = shown;
    skeleton.highlight(bodies);
    viewer.addLayer(`skeleton-${role}`, { mesh: skeleton.mesh, show: (t) => skeleton.show(t) });
    skeleton.ready.then((count) => {
      if (skeletons[role] !== entry) return;
      entry.loaded = true;
      viewerBox.dataset.skeletonMeshes = String(count);
      viewer.render();
      drawNote();
    });
  };

  // Read by the browser tests: which frame is drawn, and where a body is in the 3D scene.
  const at = (role) => skeletons[role]?.skeleton;
  const hook = {
    roles: () => Object.keys(skeletons).sort(),
    runId: (role = 'a') => skeletons[role]?.runId ?? null,
    loaded: (role = 'a') => Boolean(skeletons[role]?.loaded),
    frame: (role = 'a') => at(role)?.frame() ?? -1,
    time: (role = 'a') => at(role)?.time() ?? null,
    meshCount: (role = 'a') => at(role)?.meshCount() ?? 0,
    highlighted: (role = 'a') => at(role)?.highlighted() ?? [],
    bodyWorldPosition: (name, role = 'a') => at(role)?.bodyWorldPosition(name) ?? null,
    meshWorldMatrices: (name, role = 'a') => at(role)?.meshWorldMatrices(name) ?? [],
  };
  window.__skeleton = hook;

  return {
    note,
    set,
    /** A picked plot's DOF columns ([]: none): tint the bodies those DOFs move. */
    select(columns) {
      bodies = [...new Set(columns.map(dofBody).filter(Boolean))];
      for (const entry of Object.values(skeletons)) {
        entry.skeleton.highlight(bodies);
        entry.viewer.render();
      }
      drawNote();
    },
    show(on) {
      shown = on;
      for (const role of Object.keys(skeletons)) skeletons[role].viewer.setVisible(`skeleton-${role}`, on);
    },
    /** Forget every skeleton (their viewer is being disposed). */
    clear() {
      for (const role of Object.keys(skeletons)) delete skeletons[role];
      delete viewerBox.dataset.skeletonMeshes;
      shown = true;
      drawNote();
    },
    dispose() {
      this.clear();
      if (window.__skeleton === hook) delete window.__skeleton;
    },
  };
}
