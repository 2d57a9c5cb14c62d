// How long a mapdiff report page takes in headless Chromium (software WebGL, SwiftShader): from
// navigation to the first picture, and per frame while orbiting. Not a test (no timing is
// asserted anywhere); the figures in README.md come from it:
//   node tests/report/page_timing.mjs PAGE.html [--chromium /usr/bin/chromium] [--frames 20]
import { createRequire } from 'node:module';
import path from 'node:path';
import { fileURLToPath, pathToFileURL } from 'node:url';

const here = path.dirname(fileURLToPath(import.meta.url));
const argv = process.argv.slice(2);
const opt = (name, fallback) => (argv.includes(name) ? argv[argv.indexOf(name) + 1] : fallback);
const page_file = argv[0];
const { chromium } = createRequire(path.join(here, '../../web/package.json'))('playwright-core');
const browser = await chromium.launch({
  executablePath: opt('--chromium', '/usr/bin/chromium'),
  args: ['--headless', '--no-sandbox', '--disable-gpu', '--enable-unsafe-swiftshader'],
});
const page = await browser.newPage({ viewport: { width: 1400, height: 900 } });
page.on('pageerror', (e) => console.error(`page error: ${e}`));
const t0 = Date.now();
await page.goto(pathToFileURL(page_file).href);
await page.waitForFunction(() => document.body.dataset.ready === '1', null, { timeout: 600000 });
const ready_ms = Date.now() - t0;
const frames = Number(opt('--frames', '20'));
const frame_ms = await page.evaluate((n) => window.mapdiffReport.timeFrames(n), frames);
const sampling = await page.locator('#sampling').textContent();
console.log(JSON.stringify({ page: page_file, ready_ms, frame_ms: Number(frame_ms.toFixed(1)), frames, sampling }));
await browser.close();
