// A module-resolution hook for `node --test`: the dashboard's modules import three.js from
// the build's vendor folder (../../vendor/three/...), which only exists in the built output;
// here those imports resolve to the same pinned three in node_modules. Registered by the
// tests that load a three.js module (e.g. skeleton.test.mjs); it holds no tests itself.

const ADDONS = {
  'three.module.js': 'three',
  'OrbitControls.js': 'three/examples/jsm/controls/OrbitControls.js',
  'loaders/GLTFLoader.js': 'three/examples/jsm/loaders/GLTFLoader.js',
};

export async function resolve(specifier, context, nextResolve) {
  const match = /\/vendor\/three\/(.+)$/.exec(specifier);
  if (match && ADDONS[match[1]]) return nextResolve(ADDONS[match[1]], context);
  return nextResolve(specifier, context);
}
