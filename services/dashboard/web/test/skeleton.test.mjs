// The skeleton's parts: the body-transforms contract (kinematics_bodies.json), the frame drawn
// at a clock time, frames IK skipped, which body a DOF's plot highlights, and the bones built
// from GLB meshes (made here with three's GLTFExporter) placed as the file says. Run with
// `node --test`.

import assert from 'node:assert/strict';
import { existsSync, readFileSync } from 'node:fs';
import { register } from 'node:module';
import { test } from 'node:test';

import {
  assetsOf,
  bodyPose,
  dofBody,
  frameAt,
  geometryUrl,
  parseBodyTransforms,
  perFrame,
} from '../src/trial/body-transforms.js';
import { FileFormatError } from '../src/trial/opensim-files.js';

register('./vendor-three.mjs', import.meta.url);
const THREE = await import('three');
const { GLTFExporter } = await import('three/examples/jsm/exporters/GLTFExporter.js');
const { GLTFLoader } = await import('three/examples/jsm/loaders/GLTFLoader.js');
const { createSkeleton, geometriesOf, SKELETON_COLORS } = await import('../src/trial/skeleton.js');

const S = Math.SQRT1_2;
const add3 = (a, b) => a.map((v, i) => v + b[i]);
const close = (a, b, tol, what) =>
  a.forEach((v, i) => assert.ok(Math.abs(v - b[i]) < tol, `${what}: ${a} vs ${b}`));
/** Three frames at 60 Hz; IK skipped the second (nulls). Pelvis turned 90 deg about Y. */
function contract() {
  return {
    schema: 1,
    model: 'Model_Pose2Sim_simple_scaled.osim',
    rate_hz: 60,
    times: [1.0, 1 + 1 / 60, 1 + 2 / 60],
    frame: 'Y up, metres; quaternions [x, y, z, w]',
    bodies: [
      {
        name: 'pelvis',
        geometry: [
          {
            mesh: 'r_pelvis.vtp',
            asset: 'r_pelvis.glb',
            scale: [2, 1, 1],
            offset: { translation: [0, 0.1, 0], quaternion: [0, 0, S, S] },
          },
        ],
        translation: [0.1, 0.9, 0.2, null, null, null, 0.12, 0.91, 0.2],
        quaternion: [0, S, 0, S, null, null, null, null, 0, 0, 0, 2], // the last one not unit
      },
      {
        name: 'femur_r',
        geometry: [
          { mesh: 'femur_r.vtp', asset: 'femur_r.glb', scale: [1, 1, 1], offset: { translation: [0, 0, 0], quaternion: [0, 0, 0, 1] } },
          { mesh: 'r_pelvis.vtp', asset: 'r_pelvis.glb', scale: [1, 1, 1], offset: { translation: [0, 0, 0], quaternion: [0, 0, 0, 1] } },
        ],
        translation: [0.05, 0.8, 0.25, null, null, null, 0.06, 0.8, 0.25],
        quaternion: [0, 0, 0, 1, null, null, null, null, 0, 0, 0, 1],
      },
    ],
  };
}

test('parseBodyTransforms reads the contract: times, poses, geometry, NaN for skipped frames', () => {
  const t = parseBodyTransforms(JSON.stringify(contract()));
  assert.equal(t.rateHz, 60);
  assert.equal(t.model, 'Model_Pose2Sim_simple_scaled.osim');
  assert.deepEqual(Array.from(t.times), [1.0, 1 + 1 / 60, 1 + 2 / 60]);
  assert.deepEqual(t.bodies.map((b) => b.name), ['pelvis', 'femur_r']);
  const pelvis = t.bodies[0];
  assert.deepEqual(pelvis.geometry[0].scale, [2, 1, 1]);
  assert.deepEqual(pelvis.geometry[0].offset.translation, [0, 0.1, 0]);
  assert.ok(Number.isNaN(pelvis.translation[3]) && Number.isNaN(pelvis.quaternion[4]));
  // Quaternions are normalised, so a sloppy one cannot scale the bones.
  assert.deepEqual(Array.from(pelvis.quaternion.subarray(8, 12)), [0, 0, 0, 1]);
  assert.deepEqual(assetsOf(t), ['r_pelvis.glb', 'femur_r.glb']);
  assert.equal(geometryUrl('r_pelvis.glb'), '/geometry/r_pelvis.glb');
});

test('one list (or null) per frame reads the same as the flat lists', () => {
  const flat = perFrame([1, 2, 3, null, null, null], 3, 2, 'x');
  const nested = perFrame([[1, 2, 3], null], 3, 2, 'x');
  assert.deepEqual(Array.from(nested), Array.from(flat));
  assert.ok(Number.isNaN(flat[4]));
});

test('a file off the contract is refused with the reason', () => {
  const bad = (edit, pattern) => {
    const doc = contract();
    edit(doc);
    assert.throws(() => parseBodyTransforms(doc), (e) => e instanceof FileFormatError && pattern.test(e.message));
  };
  bad((d) => (d.schema = 2), /schema 2/);
  bad((d) => d.bodies[0].translation.pop(), /pelvis translation: 8 values for 3 frames/);
  bad((d) => (d.times = [0, 0.1, 0.05]), /ascend/);
  bad((d) => delete d.bodies[1].geometry[0].asset, /femur_r's geometry has no asset/);
  bad((d) => (d.bodies[0].geometry[0].scale = [1, 1]), /scale must be 3 numbers/);
  bad((d) => (d.bodies[0].quaternion[0] = 'x'), /not a number/);
});

test('frameAt: the nearest frame within half a sample, -1 before, after and in gaps', () => {
  const t = parseBodyTransforms(contract());
  assert.equal(frameAt(t, 1.0), 0);
  assert.equal(frameAt(t, 1 + 0.4 / 60), 0);
  assert.equal(frameAt(t, 1 + 0.6 / 60), 1);
  assert.equal(frameAt(t, 1 + 2 / 60 + 0.4 / 60), 2);
  assert.equal(frameAt(t, 0.5), -1);
  assert.equal(frameAt(t, 1 + 3 / 60), -1);
  // Times that leave out skipped frames: the missing ones draw nothing.
  const gappy = parseBodyTransforms({ ...contract(), times: [1, 1.1, 1.2], rate_hz: 60 });
  assert.equal(frameAt(gappy, 1.05), -1);
  assert.equal(frameAt(gappy, 1.1 + 0.005), 1);
  // No rate given: it is the times' own.
  const unrated = parseBodyTransforms({ ...contract(), rate_hz: null });
  assert.ok(Math.abs(unrated.rateHz - 60) < 1e-9);
});

test('bodyPose is null where IK skipped the frame', () => {
  const [pelvis] = parseBodyTransforms(contract()).bodies;
  const pose = bodyPose(pelvis, 0);
  assert.deepEqual(pose.translation, [0.1, 0.9, 0.2]);
  close(pose.quaternion, [0, S, 0, S], 1e-12, 'quaternion');
  assert.equal(bodyPose(pelvis, 1), null);
  assert.equal(bodyPose(pelvis, -1), null);
  assert.equal(bodyPose(pelvis, 3), null);
});

test('a DOF highlights the child body of its joint', () => {
  const expected = {
    hip_flexion_r: 'femur_r',
    hip_adduction_l: 'femur_l',
    knee_angle_r: 'tibia_r',
    knee_angle_l: 'tibia_l',
    ankle_angle_r: 'talus_r',
    subtalar_angle_l: 'calcn_l',
    mtp_angle_r: 'toes_r',
    lumbar_extension: 'torso',
    L5_S1_Flex_Ext: 'torso',
    pelvis_tilt: 'pelvis',
    pelvis_tx: 'pelvis',
    arm_flex_r: 'humerus_r',
    arm_rot_l: 'humerus_l',
    elbow_flex_r: 'ulna_r',
    pro_sup_l: 'radius_l',
    wrist_flex_r: 'hand_r',
    neck_flexion: 'head',
  };
  for (const [dof, body] of Object.entries(expected)) assert.equal(dofBody(dof), body, dof);
  assert.equal(dofBody('beta'), null);
  assert.equal(dofBody('knee_angle'), null); // a sided joint without its side
});

const MODEL = new URL('../../../../models/assets/pose2sim-simple/0.10.49/Model_Pose2Sim_simple.osim', import.meta.url);

test('every coordinate of the Pose2Sim model highlights a body of that model', { skip: !existsSync(MODEL) && 'models not fetched' }, () => {
  const xml = readFileSync(MODEL, 'utf8');
  const bodies = new Set([...xml.matchAll(/<Body name="([^"]+)"/g)].map((m) => m[1]));
  const coordinates = [...xml.matchAll(/<Coordinate name="([^"]+)"/g)].map((m) => m[1]);
  assert.ok(coordinates.length > 30);
  for (const c of coordinates) assert.ok(bodies.has(dofBody(c)), `${c} -> ${dofBody(c)}`);
});

// --- the bones, with three.js ---------------------------------------------------------------

// GLTFExporter reads its Blob with FileReader, which Node lacks.
globalThis.FileReader ??= class {
  readAsArrayBuffer(blob) {
    blob.arrayBuffer().then((result) => {
      this.result = result;
      this.onloadend();
    });
  }
};

/** A one-triangle GLB; its mesh node moved by `nodeOffset` (baked in on load). */
async function triangleGlb(vertices, nodeOffset = [0, 0, 0]) {
  const geometry = new THREE.BufferGeometry();
  geometry.setAttribute('position', new THREE.Float32BufferAttribute(vertices.flat(), 3));
  const mesh = new THREE.Mesh(geometry, new THREE.MeshStandardMaterial());
  mesh.position.fromArray(nodeOffset);
  return new GLTFExporter().parseAsync(mesh, { binary: true });
}

const loader = new GLTFLoader();
async function bonesFrom(glbs) {
  const load = async (asset) => {
    if (!glbs[asset]) throw new Error(`${asset}: not served (expected by this test)`);
    return geometriesOf(await loader.parseAsync(glbs[asset], ''));
  };
  const skeleton = createSkeleton(parseBodyTransforms(contract()), { load });
  await skeleton.ready;
  return skeleton;
}

/** v rotated by the unit quaternion q = [x, y, z, w]: v + 2w(u x v) + 2u x (u x v). */
function rotate([x, y, z, w], v) {
  const cross = (a, b) => [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]];
  const u = [x, y, z];
  const c1 = cross(u, v);
  const c2 = cross(u, c1);
  return v.map((vi, i) => vi + 2 * w * c1[i] + 2 * c2[i]);
}

test('the bones are placed, scaled and offset as the file says, and follow the frames', async () => {
  const vertex = [0.03, 0.02, 0.01];
  const glbs = {
    'r_pelvis.glb': await triangleGlb([vertex, [0, 0, 0], [0, 0.01, 0]], [0.01, 0, 0]),
    'femur_r.glb': await triangleGlb([[0, 0, 0], [0, -0.4, 0], [0.02, -0.4, 0]]),
  };
  const skeleton = await bonesFrom(glbs);
  assert.equal(skeleton.meshCount(), 3); // the pelvis mesh, and femur_r's two
  assert.equal(skeleton.assetsLoaded(), 2);
  assert.equal(skeleton.frame(), 0);

  const doc = contract();
  close(skeleton.bodyWorldPosition('pelvis'), doc.bodies[0].translation.slice(0, 3), 1e-6, 'pelvis');
  close(skeleton.bodyWorldPosition('femur_r'), doc.bodies[1].translation.slice(0, 3), 1e-6, 'femur');

  // One vertex of the pelvis mesh, in the world: body pose ∘ offset ∘ scale ∘ GLB node.
  const [matrix] = skeleton.meshWorldMatrices('pelvis');
  const world = new THREE.Vector3(...vertex).applyMatrix4(new THREE.Matrix4().fromArray(matrix));
  const geometry = skeleton.mesh.getObjectByName('pelvis').children[0].children[0].geometry;
  const baked = Array.from(geometry.getAttribute('position').array.slice(0, 3));
  close(baked, add3(vertex, [0.01, 0, 0]), 1e-7, 'node offset baked in');
  const { offset, scale } = doc.bodies[0].geometry[0];
  const inBody = add3(rotate(offset.quaternion, baked.map((v, i) => v * scale[i])), offset.translation);
  const expected = add3(rotate([0, S, 0, S], inBody), [0.1, 0.9, 0.2]);
  const drawn = new THREE.Vector3(...baked).applyMatrix4(new THREE.Matrix4().fromArray(matrix)).toArray();
  close(drawn, expected, 1e-6, 'pelvis vertex');
  assert.ok(world.distanceTo(new THREE.Vector3(...expected)) > 1e-4); // the node offset matters

  // A skipped frame hides every body; the next frame shows them again, moved.
  skeleton.show(1 + 1 / 60);
  assert.equal(skeleton.frame(), 1);
  assert.equal(skeleton.bodyWorldPosition('pelvis'), null);
  assert.equal(skeleton.mesh.getObjectByName('femur_r').visible, false);
  skeleton.show(1 + 2 / 60);
  assert.equal(skeleton.time(), doc.times[2]);
  close(skeleton.bodyWorldPosition('pelvis'), [0.12, 0.91, 0.2], 1e-6, 'pelvis frame 2');
  skeleton.show(9);
  assert.equal(skeleton.frame(), -1);
  assert.equal(skeleton.bodyWorldPosition('femur_r'), null);
});

test('highlighting tints only the named bodies; a failed asset leaves the others drawn', async () => {
  const glbs = { 'femur_r.glb': await triangleGlb([[0, 0, 0], [0, -0.4, 0], [0.02, -0.4, 0]]) };
  const skeleton = await bonesFrom(glbs); // r_pelvis.glb is missing: its load throws
  assert.equal(skeleton.meshCount(), 1);
  const colorOf = (name) => skeleton.mesh.getObjectByName(name).children[0].children[0].material.color.getHex();
  skeleton.highlight(['femur_r', 'nope']);
  assert.deepEqual(skeleton.highlighted(), ['femur_r']);
  assert.equal(colorOf('femur_r'), SKELETON_COLORS.highlight);
  skeleton.highlight([]);
  assert.equal(colorOf('femur_r'), SKELETON_COLORS.a);
});
