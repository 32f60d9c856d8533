// Drives the viewer in Debian's headless chromium (playwright-core) against a live server and
// checks what tests/viewer.rs asks of it; tests/viewer.rs runs it and reads its verdict.
//
//   node check.mjs URL OUT_DIR CAR_JSON
//
// URL: the server (http://127.0.0.1:PORT); OUT_DIR: where the screenshots and results.json
// go; CAR_JSON: a request file to upload through the page's file input. The node_modules
// folder is given by VIEWER_NODE (tests/viewer/setup-browser.sh prints it). Exits 1 with the
// reasons when a check fails.

import { createRequire } from 'node:module';
import { mkdirSync, readFileSync, writeFileSync } from 'node:fs';
import { join, resolve } from 'node:path';

const [url, out, carPath] = process.argv.slice(2);
const require = createRequire(resolve(process.env.VIEWER_NODE, 'package.json'));
const { chromium } = require('playwright-core');
mkdirSync(out, { recursive: true });

const failures = [];
const results = {};
const check = (ok, what) => {
  console.log(`${ok ? 'ok  ' : 'FAIL'} ${what}`);
  if (!ok) failures.push(what);
};
const origin = new URL(url).origin;

/// Flags of the machine's probe (no network beyond loopback) plus WebGL on SwiftShader.
function launch(extra = []) {
  return chromium.launch({
    executablePath: process.env.CHROMIUM ?? '/usr/bin/chromium',
    headless: true,
    args: ['--no-sandbox', '--disable-quic', '--no-first-run', '--disable-background-networking',
      '--disable-component-update', '--disable-sync', '--disable-dev-shm-usage', ...extra],
  });
}
const WEBGL = ['--use-angle=swiftshader', '--enable-unsafe-swiftshader', '--ignore-gpu-blocklist'];

/// A page that records every request it makes and everything it logs.
async function open(browser, options = {}) {
  const context = await browser.newContext({ viewport: { width: 1280, height: 800 }, acceptDownloads: true, ...options });
  const page = await context.newPage();
  page.requests = [];
  page.on('request', (r) => page.requests.push(r.url()));
  page.on('console', (m) => m.type() === 'error' && console.log(`  page console: ${m.text()}`));
  page.on('pageerror', (e) => { console.log(`  page error: ${e.message}`); failures.push(`page error: ${e.message}`); });
  return page;
}

/// Runs `action` and waits until the next run ends (done or error), and returns the numbers shown.
async function finished(page, action, timeout = 180_000) {
  const before = await page.evaluate(() => Number(document.body?.dataset.finished ?? 0));
  await action();
  await page.waitForFunction((n) => Number(document.body.dataset.finished ?? 0) > n,
    before, { timeout });
  return page.evaluate(() => Object.fromEntries(
    ['status', 'method', 'mse', 'closest-mse', 'max-error', 'closest-max-error', 'error',
      'cloud-name'].map((id) => [id, document.getElementById(id).textContent])));
}

async function api(body, headers = { 'Content-Type': 'application/json' }) {
  const r = await fetch(`${url}/v1/parameterize`, { method: 'POST', headers, body });
  const answer = await r.json();
  if (!r.ok) throw new Error(`API answered ${r.status}: ${answer.detail}`);
  return answer;
}

/// The page's number agrees with the API's to the six digits it prints.
function same(shown, value, what) {
  const x = Number(shown);
  const ok = Number.isFinite(x) && Math.abs(x - value) <= 1e-5 * Math.abs(value)
    && shown.replace(/e.*/, '').replace(/[-.]/g, '').replace(/^0+/, '').length >= 4;
  check(ok, `${what}: page ${shown}, API ${value}`);
}

/// How many distinct colours an element's screenshot holds (decoded by the browser itself).
async function colours(page, selector, file) {
  const png = await page.locator(selector).screenshot({ path: join(out, file) });
  return page.evaluate(async (b64) => {
    const img = new Image();
    img.src = `data:image/png;base64,${b64}`;
    await img.decode();
    const c = document.createElement('canvas');
    c.width = img.width;
    c.height = img.height;
    const g = c.getContext('2d');
    g.drawImage(img, 0, 0);
    const data = g.getImageData(0, 0, c.width, c.height).data;
    const seen = new Set();
    for (let i = 0; i < data.length; i += 4) seen.add((data[i] << 16) | (data[i + 1] << 8) | data[i + 2]);
    return seen.size;
  }, png.toString('base64'));
}

function sameOrigin(page, what) {
  const foreign = page.requests.filter((u) => !u.startsWith(`${origin}/`) && !/^(data|blob):/.test(u));
  check(foreign.length === 0, `${what}: no request to another origin (${page.requests.length} made${foreign.length ? `; foreign: ${foreign.join(', ')}` : ''})`);
}

const browser = await launch(WEBGL);
try {
  // 1. The example, fitted at once.
  const page = await open(browser);
  const shown = await finished(page, () => page.goto(`${url}/?example=shiphull-264`));
  check(shown.status === 'done', `/?example=shiphull-264 ends done (${shown.status} ${shown.error})`);
  const example = await (await fetch(`${url}/v1/examples/shiphull-264`)).text();
  const expected = await api(example);
  same(shown['closest-mse'], expected.closest_mse, 'shiphull-264 #closest-mse');
  same(shown.mse, expected.mse, 'shiphull-264 #mse');
  same(shown['max-error'], expected.max_error, 'shiphull-264 #max-error');
  check(shown.method === expected.method, `#method ${shown.method}`);
  results.shiphull = { page: shown, api: { closest_mse: expected.closest_mse, mse: expected.mse } };
  await page.screenshot({ path: join(out, 'viewer-shiphull.png') });
  const webgl = await page.evaluate(() => !document.getElementById('canvas3d').hidden
    && !!document.querySelector('#canvas3d canvas'));
  check(webgl, '3D view is up (WebGL on SwiftShader)');
  const n3d = await colours(page, '#canvas3d', 'viewer-shiphull-3d.png');
  check(n3d >= 50, `3D canvas is not blank: ${n3d} distinct colours`);
  const nuv = await colours(page, '#uv', 'viewer-shiphull-uv.png');
  check(nuv >= 20, `parameter plot is not blank: ${nuv} distinct colours`);
  results.colours = { canvas3d: n3d, uv: nuv };

  // 2. A request file through the file input.
  const car = await finished(page, () => page.setInputFiles('#file', carPath));
  check(car.status === 'done' && car['cloud-name'].includes('car-1132'),
    `car-1132.json uploaded ends done (${car.status} ${car.error})`);
  const carExpected = await api(readFileSync(carPath));
  same(car['closest-mse'], carExpected.closest_mse, 'car-1132.json #closest-mse');
  results.car = { page: car, api: { closest_mse: carExpected.closest_mse } };
  await page.evaluate(() => window.scrollTo(0, 0));
  await page.screenshot({ path: join(out, 'viewer-car.png') });

  // Downloads: the JSON answer as shown, and a STEP file of the same surface.
  const [json] = await Promise.all([page.waitForEvent('download'), page.click('#downloads [data-format=json]')]);
  const saved = JSON.parse(readFileSync(await json.path(), 'utf8'));
  check(saved.closest_mse === carExpected.closest_mse, `JSON download holds the answer (${json.suggestedFilename()})`);
  const [step] = await Promise.all([page.waitForEvent('download'), page.click('#downloads [data-format="model/step"]')]);
  const stepText = readFileSync(await step.path(), 'utf8');
  check(stepText.startsWith('ISO-10303-21;') && stepText.includes('B_SPLINE_SURFACE_WITH_KNOTS'),
    `STEP download is a STEP file with the surface (${step.suggestedFilename()}, ${stepText.length} bytes)`);

  // 3. A point file (XYZ), sent as multipart: the boundary detected by the server.
  const points = JSON.parse(readFileSync(carPath, 'utf8')).points;
  const xyz = points.map((p) => p.join(' ')).join('\n');
  const xyzPath = join(out, 'car-1132.xyz');
  writeFileSync(xyzPath, `${xyz}\n`);
  const scan = await finished(page, () => page.setInputFiles('#file', xyzPath));
  const form = new FormData();
  form.append('cloud', new Blob([`${xyz}\n`]), 'car-1132.xyz');
  form.append('options', new Blob([JSON.stringify({ method: 'pargcn', fit: { kind: 'bezier', degree: [3, 3] } })],
    { type: 'application/json' }));
  const scanExpected = await api(form, {});
  check(scan.status === 'done', `car-1132.xyz uploaded ends done (${scan.status} ${scan.error})`);
  same(scan['closest-mse'], scanExpected.closest_mse, 'car-1132.xyz #closest-mse');

  // 4. Bad input: the problem's detail shows.
  const badPath = join(out, 'bad.json');
  writeFileSync(badPath, JSON.stringify({ points: [[0, 0, 0], [1, 0, 0]], radious: 0.1 }));
  const bad = await finished(page, () => page.setInputFiles('#file', badPath));
  check(bad.status === 'error' && /radious/.test(bad.error) && /radius/.test(bad.error),
    `a misspelled key shows the server's detail: ${bad.error}`);

  // 5. By keyboard: Tab to the Fit button, Enter.
  await page.setInputFiles('#file', carPath);
  await page.waitForFunction(() => document.getElementById('status').textContent === 'done', null, { timeout: 180_000 });
  await page.evaluate(() => document.activeElement?.blur());
  let reached = false;
  for (let k = 0; k < 40 && !reached; k++) {
    await page.keyboard.press('Tab');
    reached = await page.evaluate(() => document.activeElement?.id === 'fit');
  }
  check(reached, 'the Fit button is reached by Tab');
  const keyed = await finished(page, () => page.keyboard.press('Enter'));
  check(keyed.status === 'done' && keyed['closest-mse'] === car['closest-mse'],
    `Enter on Fit fits again (${keyed.status}, ${keyed['closest-mse']})`);
  sameOrigin(page, 'desktop page');

  // 6. A phone-sized screen, opening plain `/` (the first example, at once): the numbers
  // show, nothing runs off to the side.
  const phone = await open(browser, { viewport: { width: 390, height: 844 }, isMobile: true, hasTouch: true });
  const small = await finished(phone, () => phone.goto(`${url}/`));
  check(small['cloud-name'].startsWith('shiphull-264'), `plain / opens shiphull-264 (${small['cloud-name']})`);
  same(small['closest-mse'], expected.closest_mse, 'phone #closest-mse');
  const layout = await phone.evaluate(() => ({
    scroll: document.documentElement.scrollWidth,
    width: window.innerWidth,
    number: document.getElementById('closest-mse').getBoundingClientRect().width > 0,
  }));
  check(layout.scroll <= 390 && layout.width <= 390 && layout.number,
    `phone layout fits ${layout.width} px (scroll width ${layout.scroll})`);
  await phone.screenshot({ path: join(out, 'viewer-phone.png'), fullPage: true });
  sameOrigin(phone, 'phone page');
} finally {
  await browser.close();
}

// 7. No WebGL at all: the numbers and the parameter plot still show.
const plain = await launch(['--disable-webgl', '--disable-3d-apis']);
try {
  const page = await open(plain);
  const shown = await finished(page, () => page.goto(`${url}/?example=shiphull-264`));
  check(shown.status === 'done', `without WebGL: ends done (${shown.status} ${shown.error})`);
  const message = await page.evaluate(() => !document.getElementById('no-webgl').hidden);
  check(message, 'without WebGL: the page says the 3D view is missing');
  const nuv = await colours(page, '#uv', 'viewer-nowebgl-uv.png');
  check(nuv >= 20, `without WebGL: parameter plot drawn (${nuv} colours)`);
  results.nowebgl = shown;
} finally {
  await plain.close();
}

results.failures = failures;
writeFileSync(join(out, 'results.json'), JSON.stringify(results, null, 2));
if (failures.length) {
  console.log(`${failures.length} check(s) failed`);
  process.exit(1);
}
console.log('viewer: all checks passed');
