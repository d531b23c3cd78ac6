// Build the dashboard into ../static/: our ES modules and CSS as they are, plus three.js,
// OrbitControls and GLTFLoader copied from node_modules (installed by `npm ci`). No bundler:
// the browser loads the modules directly, and the add-ons' bare `three` imports are rewritten
// to relative paths, so no import map (and no inline script) is needed.
//
// Swagger UI and ReDoc (for the API's /docs and /redoc) are copied from their pinned npm
// packages the same way, so the docs pages load nothing from a CDN and work offline.
//
// The output is written to a temporary folder and renamed into place, so the API never
// serves a half-built dashboard.

import { cpSync, existsSync, mkdirSync, readFileSync, renameSync, rmSync, writeFileSync } from 'node:fs';
import { dirname, join } from 'node:path';
import { fileURLToPath } from 'node:url';

const here = dirname(fileURLToPath(import.meta.url));
const outDir = join(here, '..', 'static');
const tmpDir = join(here, '..', `.static-${process.pid}.tmp`);
const modules = join(here, 'node_modules');
const three = join(modules, 'three');

function fail(message) {
  console.error(`dashboard build: ${message}`);
  process.exit(1);
}

if (!existsSync(join(three, 'package.json'))) {
  fail('three.js is missing; run `npm ci` in services/dashboard/web first');
}
const pins = JSON.parse(readFileSync(join(here, 'package.json'), 'utf8')).dependencies;
const versions = {};
for (const name of ['three', 'swagger-ui-dist', 'redoc']) {
  const manifest = join(modules, name, 'package.json');
  if (!existsSync(manifest)) fail(`${name} is missing; run \`npm ci\` in services/dashboard/web`);
  versions[name] = JSON.parse(readFileSync(manifest, 'utf8')).version;
  if (versions[name] !== pins[name]) {
    fail(`${name} ${versions[name]} is installed but package.json pins ${pins[name]}; run \`npm ci\``);
  }
}
const installed = versions.three;

rmSync(tmpDir, { recursive: true, force: true });
const assets = join(tmpDir, 'assets');
const vendor = join(assets, 'vendor', 'three');
mkdirSync(vendor, { recursive: true });

cpSync(join(here, 'index.html'), join(tmpDir, 'index.html'));
cpSync(join(here, 'styles.css'), join(assets, 'styles.css'));
cpSync(join(here, 'src'), join(assets, 'js'), { recursive: true });

for (const name of ['three.module.js', 'three.core.js']) {
  cpSync(join(three, 'build', name), join(vendor, name));
}
cpSync(join(three, 'LICENSE'), join(vendor, 'LICENSE'));
/** Copy three's examples/jsm/`from` to vendor/three/`to`, its bare `three` import made relative. */
function copyAddon(from, to) {
  const text = readFileSync(join(three, 'examples', 'jsm', from), 'utf8');
  const up = '../'.repeat(to.split('/').length - 1) || './';
  const rewritten = text.replace(/from\s+'three'/g, `from '${up}three.module.js'`);
  if (rewritten === text) fail(`${from} no longer imports from 'three'; update build.mjs`);
  mkdirSync(dirname(join(vendor, to)), { recursive: true });
  writeFileSync(join(vendor, to), rewritten);
}
copyAddon('controls/OrbitControls.js', 'OrbitControls.js');
// The skeleton's bone meshes (GLB): the loader and the two utils it imports, same layout.
copyAddon('loaders/GLTFLoader.js', 'loaders/GLTFLoader.js');
copyAddon('utils/BufferGeometryUtils.js', 'utils/BufferGeometryUtils.js');
copyAddon('utils/SkeletonUtils.js', 'utils/SkeletonUtils.js');

const swagger = join(assets, 'vendor', 'swagger-ui');
mkdirSync(swagger, { recursive: true });
for (const name of ['swagger-ui-bundle.js', 'swagger-ui.css', 'LICENSE', 'NOTICE']) {
  cpSync(join(modules, 'swagger-ui-dist', name), join(swagger, name));
}
const redoc = join(assets, 'vendor', 'redoc');
mkdirSync(redoc, { recursive: true });
cpSync(join(modules, 'redoc', 'bundles', 'redoc.standalone.js'), join(redoc, 'redoc.standalone.js'));
cpSync(join(modules, 'redoc', 'LICENSE'), join(redoc, 'LICENSE'));

writeFileSync(join(tmpDir, 'build.json'), `${JSON.stringify(versions, null, 2)}\n`);

rmSync(outDir, { recursive: true, force: true });
renameSync(tmpDir, outDir);
console.log(`dashboard built into ${outDir} (${JSON.stringify(versions)})`);
