// Bundles the report viewer (report.js and the parts of three.js it imports) into one minified
// classic script, which CMake embeds into the mapdiff binary: node build.mjs OUT.js
import * as esbuild from 'esbuild';
import { fileURLToPath } from 'node:url';
import path from 'node:path';

const here = path.dirname(fileURLToPath(import.meta.url));
const out = process.argv[2];
if (!out) {
  console.error('usage: node build.mjs OUT.js');
  process.exit(2);
}
await esbuild.build({
  entryPoints: [path.join(here, 'report.js')],
  bundle: true,
  minify: true,
  format: 'iife',
  target: 'es2020',
  legalComments: 'inline',  // keeps three.js's @license line in the page
  outfile: out,
  logLevel: 'warning',
});
