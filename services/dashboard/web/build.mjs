// Build the dashboard into ../static/: our ES modules and CSS as they are, plus three.js
// and OrbitControls copied from node_modules (installed by `npm ci`). No bundler: the
// browser loads the modules directly, and OrbitControls' bare `three` import is rewritten
// to a relative path, so no import map (and no inline script) is needed.
//
// The output is written to a temporary folder and renamed into place, so the API never
// serves a half-built dashboard.

import { cpSync, existsSync, mkdirSync, readFileSync, renameSync, rmSync, writeFileSync } from 'node:fs';
import { dirname, join } from 'node:path';
import { fileURLToPath } from 'node:url';

const here = dirname(fileURLToPath(import.meta.url));
const outDir = join(here, '..', 'static');
const tmpDir = join(here, '..', `.static-${process.pid}.tmp`);
const three = join(here, 'node_modules', 'three');

function fail(message) {
  console.error(`dashboard build: ${message}`);
  process.exit(1);
}

if (!existsSync(join(three, 'package.json'))) {
  fail('three.js is missing; run `npm ci` in services/dashboard/web first');
}
const pinned = JSON.parse(readFileSync(join(here, 'package.json'), 'utf8')).dependencies.three;
const installed = JSON.parse(readFileSync(join(three, 'package.json'), 'utf8')).version;
if (installed !== pinned) {
  fail(`three ${installed} is installed but package.json pins ${pinned}; run \`npm ci\``);
}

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
const controls = readFileSync(join(three, 'examples', 'jsm', 'controls', 'OrbitControls.js'), 'utf8');
const rewritten = controls.replace(/from\s+'three'/g, "from './three.module.js'");
if (rewritten === controls) fail("OrbitControls.js no longer imports from 'three'; update build.mjs");
writeFileSync(join(vendor, 'OrbitControls.js'), rewritten);

writeFileSync(join(tmpDir, 'build.json'), `${JSON.stringify({ three: installed }, null, 2)}\n`);

rmSync(outDir, { recursive: true, force: true });
renameSync(tmpDir, outDir);
console.log(`dashboard built into ${outDir} (three ${installed})`);
