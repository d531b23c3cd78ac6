// The OpenSim skeleton in the 3D view: each body a group placed per frame by the run's body
// transforms, holding its bone meshes (GLB, from our own API), each scaled and offset within
// the body as the scaled model says. Bodies IK skipped at a frame are hidden for it.

import * as THREE from '../../vendor/three/three.module.js';
import { GLTFLoader } from '../../vendor/three/loaders/GLTFLoader.js';
import { assetsOf, bodyPose, frameAt, geometryUrl } from './body-transforms.js';

/** Run A's bones (ivory), run B's (green, comparing), a highlighted joint's (magenta): apart
 * from the keypoints' blue and the markers' orange. */
export const SKELETON_COLORS = { a: 0xe6dcc3, b: 0x2f9e68, highlight: 0xd6249f };

/** The meshes of a loaded glTF, each with its node transforms baked in (the scene's frame). */
export function geometriesOf(gltf) {
  const out = [];
  gltf.scene.updateMatrixWorld(true);
  gltf.scene.traverse((obj) => {
    if (!obj.isMesh) return;
    const geometry = obj.geometry.clone().applyMatrix4(obj.matrixWorld);
    if (!geometry.getAttribute('normal')) geometry.computeVertexNormals();
    out.push(geometry);
  });
  return out;
}

const fetched = new Map(); // url -> Promise<BufferGeometry[]>: the two runs share the bones

/** The geometries of one asset, fetched once per page load. */
export function fetchAsset(asset) {
  const url = geometryUrl(asset);
  if (!fetched.has(url)) {
    const promise = new GLTFLoader().loadAsync(url).then(geometriesOf);
    promise.catch(() => fetched.delete(url)); // a failed load is tried again next time
    fetched.set(url, promise);
  }
  return fetched.get(url);
}

/**
 * The skeleton of `transforms` (parseBodyTransforms). `load(asset)` resolves to that asset's
 * geometries (fetchAsset by default). Returns {mesh (the root), ready (resolves to the number
 * of meshes once every asset settled), show(t), frame(), time(), highlight(names),
 * meshCount(), bodyWorldPosition(name), dispose()}.
 */
export function createSkeleton(transforms, { color = SKELETON_COLORS.a, opacity = 1, load = fetchAsset } = {}) {
  const root = new THREE.Group();
  root.name = 'skeleton';
  const bodies = new Map();
  for (const body of transforms.bodies) {
    const group = new THREE.Group();
    group.name = body.name;
    const material = new THREE.MeshLambertMaterial({
      color,
      transparent: opacity < 1,
      opacity,
      side: THREE.DoubleSide, // the .vtp meshes' windings are not all consistent
    });
    root.add(group);
    bodies.set(body.name, { body, group, material, meshes: 0 });
  }

  let frame = -1;
  let meshes = 0;
  let highlighted = new Set();
  const loaded = new Set();
  const attach = (entry, g, geometries) => {
    // Mesh-local v -> offset.R (scale * v) + offset.t in the body: Object3D's T * R * S.
    const holder = new THREE.Group();
    holder.position.fromArray(g.offset.translation);
    holder.quaternion.fromArray(g.offset.quaternion);
    holder.scale.fromArray(g.scale);
    for (const geometry of geometries) {
      holder.add(new THREE.Mesh(geometry, entry.material));
      entry.meshes += 1;
      meshes += 1;
    }
    entry.group.add(holder);
  };
  const ready = Promise.all(
    assetsOf(transforms).map(async (asset) => {
      let geometries;
      try {
        geometries = await load(asset);
      } catch (exc) {
        console.warn(`skeleton: cannot load ${asset}`, exc);
        return;
      }
      for (const entry of bodies.values()) {
        for (const g of entry.body.geometry) if (g.asset === asset) attach(entry, g, geometries);
      }
      loaded.add(asset);
    }),
  ).then(() => meshes);

  const showFrame = (f) => {
    frame = f;
    for (const { body, group } of bodies.values()) {
      const pose = bodyPose(body, f);
      group.visible = pose !== null;
      if (!pose) continue;
      group.position.fromArray(pose.translation);
      group.quaternion.fromArray(pose.quaternion);
    }
    root.updateMatrixWorld(true);
  };
  showFrame(frameAt(transforms, transforms.times[0] ?? 0));

  return {
    mesh: root,
    ready,
    show(t) {
      showFrame(frameAt(transforms, t));
    },
    /** The index into transforms.times drawn now (-1: none at this time). */
    frame: () => frame,
    time: () => (frame >= 0 ? transforms.times[frame] : null),
    highlight(names) {
      highlighted = new Set(names);
      for (const [name, entry] of bodies) {
        entry.material.color.setHex(highlighted.has(name) ? SKELETON_COLORS.highlight : color);
      }
    },
    highlighted: () => [...highlighted].filter((n) => bodies.has(n)),
    meshCount: () => meshes,
    assetsLoaded: () => loaded.size,
    /** The body's origin in world coordinates, from its object's matrixWorld; null if hidden. */
    bodyWorldPosition(name) {
      const entry = bodies.get(name);
      if (!entry || !entry.group.visible || !root.visible) return null;
      entry.group.updateWorldMatrix(true, false);
      return new THREE.Vector3().setFromMatrixPosition(entry.group.matrixWorld).toArray();
    },
    /** Every mesh's world matrix of a body, column-major (for checks of scale and offset). */
    meshWorldMatrices(name) {
      const entry = bodies.get(name);
      if (!entry) return [];
      entry.group.updateWorldMatrix(true, true);
      const out = [];
      entry.group.traverse((obj) => {
        if (obj.isMesh) out.push(obj.matrixWorld.toArray());
      });
      return out;
    },
    dispose() {
      for (const entry of bodies.values()) entry.material.dispose();
      root.removeFromParent();
    },
  };
}
