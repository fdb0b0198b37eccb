#!/usr/bin/env node
// Validate a glTF / GLB file with the Khronos glTF-Validator (npm package `gltf-validator`)
// and print its JSON report to stdout.
//
// Usage: node tools/validate.mjs <file.glb|file.gltf> [--strict]
//
// Exit status: 0 when a report was printed (whatever it contains; with --strict, only if
// it has 0 errors and 0 warnings, else 1); 2 on bad usage or unreadable input; 3 when
// the validator itself failed (e.g. the format could not be detected).
import { readFile } from 'node:fs/promises';
import { createRequire } from 'node:module';
import path from 'node:path';

const require = createRequire(import.meta.url);

const args = process.argv.slice(2);
const strict = args.includes('--strict');
const files = args.filter((a) => a !== '--strict');
if (files.length !== 1) {
  process.stderr.write('usage: node validate.mjs <file.glb|file.gltf> [--strict]\n');
  process.exit(2);
}
const file = files[0];

let validator;
try {
  validator = require('gltf-validator');
} catch (err) {
  process.stderr.write(
    `validate.mjs: cannot load the npm package gltf-validator (${err.code || err.message}); ` +
      'run scripts/setup.sh (or `npm ci` in tools/)\n',
  );
  process.exit(2);
}

let bytes;
try {
  bytes = new Uint8Array(await readFile(file));
} catch (err) {
  process.stderr.write(`validate.mjs: cannot read ${file}: ${err.message}\n`);
  process.exit(2);
}

const ext = path.extname(file).toLowerCase();
const options = {
  uri: path.basename(file),
  maxIssues: 0, // report every issue
  writeTimestamp: false,
  externalResourceFunction: (uri) =>
    readFile(path.resolve(path.dirname(file), decodeURIComponent(uri))).then((b) => new Uint8Array(b)),
};
if (ext === '.glb') options.format = 'glb';
else if (ext === '.gltf') options.format = 'gltf';

let report;
try {
  report = await validator.validateBytes(bytes, options);
} catch (err) {
  process.stderr.write(`validate.mjs: the validator failed on ${file}: ${err}\n`);
  process.exit(3);
}
process.stdout.write(JSON.stringify(report, null, 2) + '\n');
const issues = report.issues || {};
if (strict && ((issues.numErrors || 0) > 0 || (issues.numWarnings || 0) > 0)) process.exitCode = 1;
