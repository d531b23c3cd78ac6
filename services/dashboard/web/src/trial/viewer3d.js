// 3D playback with three.js: triangulated keypoints (with segments between them) and the
// enhancer's anatomical markers, over a floor grid and axes in the Y-up frame, with an
// orbit camera; more layers (the OpenSim skeleton) can be added. Renders on demand: when the
// frame or the camera changes.

import * as THREE from '../../vendor/three/three.module.js';
import { OrbitControls } from '../../vendor/three/OrbitControls.js';
import { nearestIndex } from './opensim-files.js';
import { SEGMENTS } from './segments.js';

export { SEGMENTS };

const COLORS = { keypoint: 0x1f5fbf, marker: 0xe07b00, segment: 0x23395d, background: 0xf3f5f8 };
const HIDDEN = new THREE.Matrix4().makeScale(0, 0, 0);

export class WebGLUnavailableError extends Error {}

function point(trc, frame, index, out) {
  const at = (frame * trc.names.length + index) * 3;
  out.set(trc.positions[at], trc.positions[at + 1], trc.positions[at + 2]);
  return Number.isFinite(out.x) && Number.isFinite(out.y) && Number.isFinite(out.z);
}

function bounds(trc) {
  const box = new THREE.Box3();
  const v = new THREE.Vector3();
  const step = Math.max(1, Math.floor(trc.times.length / 60));
  for (let f = 0; f < trc.times.length; f += step) {
    for (let i = 0; i < trc.names.length; i += 1) if (point(trc, f, i, v)) box.expandByPoint(v);
  }
  return box;
}

function spheres(count, radius, color) {
  const mesh = new THREE.InstancedMesh(
    new THREE.SphereGeometry(radius, 12, 8),
    new THREE.MeshLambertMaterial({ color }),
    count,
  );
  mesh.instanceMatrix.setUsage(THREE.DynamicDrawUsage);
  mesh.frustumCulled = false;
  return mesh;
}

/** One TRC drawn as spheres; `only` picks the indices to draw. */
class PointLayer {
  constructor(trc, only, radius, color) {
    this.trc = trc;
    this.only = only;
    this.mesh = spheres(Math.max(1, only.length), radius, color);
    this.v = new THREE.Vector3();
    this.m = new THREE.Matrix4();
  }

  show(t) {
    const frame = nearestIndex(this.trc.times, t);
    this.only.forEach((index, k) => {
      const ok = point(this.trc, frame, index, this.v);
      this.mesh.setMatrixAt(k, ok ? this.m.makeTranslation(this.v.x, this.v.y, this.v.z) : HIDDEN);
    });
    this.mesh.instanceMatrix.needsUpdate = true;
  }
}

/**
 * Draw `keypoints` and `markers` (parsed TRCs; either may be null) in `container`.
 * Returns {canvas, setTime(t), setVisible(layer, on), addLayer(name, layer), removeLayer(name),
 * render(), dispose()}.
 */
export function createViewer(container, { keypoints, markers }) {
  let renderer;
  try {
    renderer = new THREE.WebGLRenderer({ antialias: true, preserveDrawingBuffer: true });
  } catch (exc) {
    throw new WebGLUnavailableError(`the 3D view needs WebGL (${exc.message})`);
  }
  renderer.setPixelRatio(Math.min(window.devicePixelRatio, 2));
  const canvas = renderer.domElement;
  canvas.classList.add('viewer-canvas');
  container.append(canvas);

  const scene = new THREE.Scene();
  scene.background = new THREE.Color(COLORS.background);
  scene.add(new THREE.HemisphereLight(0xffffff, 0x8899aa, 2.2));
  const sun = new THREE.DirectionalLight(0xffffff, 1.2);
  sun.position.set(2, 4, 3);
  scene.add(sun);
  const grid = new THREE.GridHelper(6, 30, 0x8a94a6, 0xc9d0db); // 20 cm squares on the floor (y = 0)
  scene.add(grid, new THREE.AxesHelper(0.5)); // x red, y (up) green, z blue

  const layers = {};
  const base = keypoints ?? markers;
  if (keypoints) {
    layers.keypoints = new PointLayer(
      keypoints,
      keypoints.names.map((_, i) => i),
      0.022,
      COLORS.keypoint,
    );
    const index = new Map(keypoints.names.map((n, i) => [n, i]));
    const pairs = SEGMENTS.filter(([a, b]) => index.has(a) && index.has(b)).map(([a, b]) => [
      index.get(a),
      index.get(b),
    ]);
    const geometry = new THREE.BufferGeometry();
    geometry.setAttribute(
      'position',
      new THREE.BufferAttribute(new Float32Array(pairs.length * 6), 3).setUsage(THREE.DynamicDrawUsage),
    );
    const lines = new THREE.LineSegments(geometry, new THREE.LineBasicMaterial({ color: COLORS.segment }));
    lines.frustumCulled = false;
    layers.segments = {
      mesh: lines,
      show: (t) => showSegments(keypoints, lines, pairs, nearestIndex(keypoints.times, t)),
    };
  }
  if (markers) {
    // The markers file also holds the keypoints; draw only the anatomical markers from it.
    const kp = new Set(keypoints?.names ?? []);
    const only = markers.names
      .map((n, i) => [n, i])
      .filter(([n]) => !kp.has(n))
      .map(([, i]) => i);
    layers.markers = new PointLayer(markers, only, 0.013, COLORS.marker);
  }
  for (const layer of Object.values(layers)) scene.add(layer.mesh);

  const camera = new THREE.PerspectiveCamera(40, 1, 0.05, 100);
  const box = bounds(base);
  const center = box.isEmpty() ? new THREE.Vector3(0, 1, 0) : box.getCenter(new THREE.Vector3());
  const size = box.isEmpty() ? 2 : Math.max(1.5, box.getSize(new THREE.Vector3()).length());
  camera.position.set(center.x + size * 0.9, center.y + size * 0.45, center.z + size * 1.3);
  const controls = new OrbitControls(camera, canvas);
  controls.target.copy(center);
  controls.update();

  let frame = -1;
  const render = () => renderer.render(scene, camera);
  const resize = () => {
    const width = container.clientWidth || 640;
    const height = container.clientHeight || 400;
    renderer.setSize(width, height, false);
    camera.aspect = width / height;
    camera.updateProjectionMatrix();
    render();
  };
  controls.addEventListener('change', render);
  const observer = new ResizeObserver(resize);
  observer.observe(container);

  // Layers are placed by time: the markers file may not have the keypoints' frames.
  let time = base.times[0] ?? 0;
  const showTime = (t) => {
    time = t;
    frame = nearestIndex(base.times, t);
    for (const layer of Object.values(layers)) layer.show(t);
    render();
  };
  showTime(time);
  resize();

  return {
    canvas,
    frameCount: base.times.length,
    setTime(t) {
      if (nearestIndex(base.times, t) !== frame) showTime(t);
    },
    setVisible(name, on) {
      if (!layers[name]) return;
      layers[name].mesh.visible = on;
      render();
    },
    /** Add (or replace) a layer {mesh, show(t)} drawn from now on, e.g. a skeleton. */
    addLayer(name, layer) {
      layers[name]?.mesh.removeFromParent();
      layers[name] = layer;
      scene.add(layer.mesh);
      layer.show(time);
      render();
    },
    removeLayer(name) {
      layers[name]?.mesh.removeFromParent();
      delete layers[name];
      render();
    },
    /** Draw again (after a layer changed by itself, e.g. its meshes loaded). */
    render,
    dispose() {
      observer.disconnect();
      controls.dispose();
      scene.traverse((obj) => {
        obj.geometry?.dispose();
        obj.material?.dispose();
      });
      renderer.dispose();
      canvas.remove();
    },
  };
}

function showSegments(trc, lines, pairs, frame) {
  const attr = lines.geometry.getAttribute('position');
  const a = new THREE.Vector3();
  const b = new THREE.Vector3();
  pairs.forEach(([i, j], k) => {
    const okA = point(trc, frame, i, a);
    const ok = point(trc, frame, j, b) && okA;
    if (!ok) b.copy(a.set(0, -100, 0)); // a missing end: a zero-length segment far below the floor
    attr.setXYZ(2 * k, a.x, a.y, a.z);
    attr.setXYZ(2 * k + 1, b.x, b.y, b.z);
  });
  attr.needsUpdate = true;
}
