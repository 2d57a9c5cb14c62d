// The report page in headless Chromium, driven by playwright-core (web/package.json):
//   node tests/report/report_test.mjs --mapdiff build/bin/mapdiff --work DIR
//        [--chromium /usr/bin/chromium] [--screenshot docs/img/report.png]
// Simulates an office, detects with c2c (with and without the reference side), writes one page
// for both results, loads it and checks: no console errors, the canvas shows grey, green and red
// pixels (read back from a screenshot), hiding the appeared layer removes the green and hiding
// the disappeared layer the red, a click on a point shows its score, and the result picker
// switches to the second result (no red). Prints "SKIPPED: ..." (CTest skips) when chromium or
// the npm packages are missing; exits 1 on a failed check.
import { execFileSync } from 'node:child_process';
import { createRequire } from 'node:module';
import fs from 'node:fs';
import path from 'node:path';
import { fileURLToPath, pathToFileURL } from 'node:url';

const here = path.dirname(fileURLToPath(import.meta.url));
const args = Object.fromEntries(
  process.argv.slice(2).reduce((acc, a, i, all) => (a.startsWith('--') ? [...acc, [a.slice(2), all[i + 1]]] : acc), []));
const mapdiff = args.mapdiff, work = args.work, chromium = args.chromium ?? '/usr/bin/chromium';
if (!mapdiff || !work) {
  console.error('usage: report_test.mjs --mapdiff BIN --work DIR [--chromium PATH] [--screenshot PNG]');
  process.exit(2);
}
if (!fs.existsSync(chromium)) {
  console.log(`SKIPPED: no chromium at ${chromium} (Debian package chromium; scripts/setup.sh)`);
  process.exit(0);
}
let playwright;
try {
  playwright = createRequire(path.join(here, '../../web/package.json'))('playwright-core');
} catch {
  console.log('SKIPPED: playwright-core not installed (npm ci in web/; scripts/setup.sh)');
  process.exit(0);
}

let failures = 0;
function check(ok, what) {
  console.log(`${ok ? 'ok  ' : 'FAIL'} ${what}`);
  if (!ok) failures++;
}

// ---- the result and its page ----
fs.rmSync(work, { recursive: true, force: true });
fs.mkdirSync(work, { recursive: true });
const run = (...a) => execFileSync(mapdiff, a, { stdio: ['ignore', 'pipe', 'pipe'] }).toString();
const sim = path.join(work, 'sim');
run('simulate', '--scenario', 'office', '--seed', '3', '--output', sim);
const poseLine = fs.readFileSync(path.join(sim, 'poses.txt'), 'utf8').split('\n').find((l) => l && !l.startsWith('#'));
const pose = poseLine.trim().split(/\s+/).slice(1).join(' ');
run('detect', '--method', 'c2c', '--reference', path.join(sim, 'reference.ply'),
    '--scan', path.join(sim, 'scans', '000000.ply'), '--scan-pose', pose,
    '--output', path.join(work, 'out.ply'), '--removed', path.join(work, 'removed.ply'),
    '--report', path.join(work, 'result.json'));
// A second result with no reference side (an empty disappeared layer), for the result picker.
run('detect', '--method', 'c2c', '--set', 'removed=false', '--reference', path.join(sim, 'reference.ply'),
    '--scan', path.join(sim, 'scans', '000000.ply'), '--scan-pose', pose,
    '--output', path.join(work, 'out_scan_only.ply'), '--report', path.join(work, 'scan_only.json'));
const html = path.join(work, 'report.html');
run('report', path.join(work, 'result.json'), path.join(work, 'scan_only.json'), '-o', html);

// ---- the browser ----
const browser = await playwright.chromium.launch({
  executablePath: chromium,
  // SwiftShader (software WebGL 2) explicitly: with --disable-gpu Chromium falls back to it
  // anyway but warns that the automatic fallback is deprecated.
  args: ['--headless', '--no-sandbox', '--disable-gpu', '--enable-unsafe-swiftshader'],
});
try {
  const page = await browser.newPage({ viewport: { width: 1400, height: 1000 } });
  const errors = [];
  page.on('console', (m) => { if (m.type() === 'error') errors.push(m.text()); });
  page.on('pageerror', (e) => errors.push(String(e)));
  page.on('request', (r) => { if (!r.url().startsWith('file:') && !r.url().startsWith('data:')) errors.push(`fetched ${r.url()}`); });
  await page.goto(pathToFileURL(html).href);
  await page.waitForFunction(() => document.body.dataset.ready === '1', null, { timeout: 60000 });

  // Pixels of the 3D view, decoded from a PNG screenshot by a blank page's <canvas>.
  const decoder = await browser.newPage();
  async function counts() {
    const png = await page.locator('#view canvas').screenshot();
    return decoder.evaluate(async (b64) => {
      const img = new Image();
      img.src = `data:image/png;base64,${b64}`;
      await img.decode();
      const c = document.createElement('canvas');
      c.width = img.width; c.height = img.height;
      const ctx = c.getContext('2d');
      ctx.drawImage(img, 0, 0);
      const px = ctx.getImageData(0, 0, c.width, c.height).data;
      const n = { grey: 0, green: 0, red: 0, pixels: c.width * c.height };
      for (let i = 0; i < px.length; i += 4) {
        const [r, g, b] = [px[i], px[i + 1], px[i + 2]];
        if (Math.abs(r - g) < 12 && Math.abs(g - b) < 12 && r > 110 && r < 200) n.grey++;
        if (g > 150 && r < 110 && b < 140) n.green++;
        if (r > 170 && g < 110 && b < 110) n.red++;
      }
      return n;
    }, png.toString('base64'));
  }

  const before = await counts();
  console.log('pixels', JSON.stringify(before));
  check(before.grey > 2000, `grey reference pixels (${before.grey})`);
  check(before.green > 100, `green appeared pixels (${before.green})`);
  check(before.red > 100, `red disappeared pixels (${before.red})`);

  await page.click('#layer-appeared');
  const noGreen = await counts();
  check(noGreen.green < before.green * 0.05, `appeared layer off: green ${before.green} -> ${noGreen.green}`);
  check(noGreen.red > 100, `appeared layer off: red stays (${noGreen.red})`);
  await page.click('#layer-disappeared');
  const noRed = await counts();
  check(noRed.red < before.red * 0.05, `disappeared layer off: red ${before.red} -> ${noRed.red}`);
  await page.click('#layer-appeared');
  await page.click('#layer-disappeared');
  const again = await counts();
  check(Math.abs(again.green - before.green) <= before.green * 0.05, `back on: green ${again.green}`);

  // A click on an appeared point (its projected position) shows its score and index.
  const target = await page.evaluate(() => window.mapdiffReport.screenOf('appeared', 0));
  await page.mouse.click(target.x, target.y);
  const pickText = await page.locator('#pick').textContent();
  console.log('pick:', JSON.stringify(pickText));
  check(/score -?\d/.test(pickText) && /#\d+ of /.test(pickText), 'click shows a point with its score and index');

  const metrics = await page.locator('#metrics tr').count();
  check(metrics >= 14, `metrics table (${metrics} rows)`);
  const curves = await page.locator('.plots svg polyline').count();
  check(curves >= 2, `PR / ROC curves drawn (${curves} lines)`);
  const sampling = await page.locator('#sampling').textContent();
  check(/Showing/.test(sampling), `sampling note: ${sampling}`);

  // The second result: no disappeared points, so no red; then back to the first.
  await page.selectOption('#result', '1');
  const second = await counts();
  check(second.red === 0 && second.green > 100 && second.grey > 2000,
        `second result (no reference side): red ${second.red}, green ${second.green}`);
  await page.selectOption('#result', '0');

  if (args.screenshot) {
    await page.mouse.click(5, 5);  // clear the pick
    await page.screenshot({ path: args.screenshot });
    console.log(`wrote ${args.screenshot}`);
  }
  check(errors.length === 0, `no console errors${errors.length ? ': ' + errors.join(' | ') : ''}`);
} finally {
  await browser.close();
}
process.exit(failures ? 1 : 0);
