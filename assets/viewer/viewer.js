// The pargcn viewer: load a cloud (an example, a request JSON or a point file), send it to
// POST /v1/parameterize with the chosen options, and show what came back: the cloud coloured
// by closest-point distance with the fitted surface and its control net (three.js, vendored),
// the parameter domain, a histogram of the distances, and the numbers.
//
// The server computes everything, the surface on a grid for drawing included
// (`report: {surface_grid: true}`); the page only draws.
//
// Test hooks (DESIGN §5.1): #status (ready, working, done, error), #method, #mse,
// #closest-mse, #max-error, each number with six significant digits.

const $ = (id) => document.getElementById(id);

const state = {
  cloud: null,     // {kind: 'request', request, name} or {kind: 'file', file, name}
  answer: null,    // the parsed JSON answer
  answerText: '',  // as it came, for the JSON download
  sent: null,      // () => fetch options of the last request, for the file downloads
  view: null,      // the 3D view, once WebGL is up
  t: [],           // each point's distance over the largest, for colouring
};

// --- status -------------------------------------------------------------------------------

let ticking = null;
function setStatus(status, detail) {
  $('status').textContent = status;
  if (status === 'done' || status === 'error') {
    // How many runs have ended, for tests that wait for the next one.
    document.body.dataset.finished = Number(document.body.dataset.finished ?? 0) + 1;
  }
  $('progress').hidden = status !== 'working';
  clearInterval(ticking);
  if (status === 'working') {
    const started = performance.now();
    $('elapsed').textContent = '';
    ticking = setInterval(() => {
      $('elapsed').textContent = `${((performance.now() - started) / 1000).toFixed(1)} s`;
    }, 200);
  }
  $('error').hidden = status !== 'error';
  $('error').textContent = status === 'error' ? detail : '';
  $('fit').disabled = status === 'working' || !state.cloud;
  for (const b of document.querySelectorAll('#downloads button')) {
    b.disabled = status !== 'done';
  }
}

/// Six significant digits, in exponent form for the small numbers errors are.
function num(x) {
  if (x === null || x === undefined) return '–';
  const a = Math.abs(x);
  return a !== 0 && (a < 1e-3 || a >= 1e6) ? Number(x).toExponential(5) : Number(x).toPrecision(6);
}

// --- options ------------------------------------------------------------------------------

function fillForm(request) {
  $('opt-method').value = request.method ?? 'pargcn';
  // A model the list does not hold (a name without version, one not loaded) is still sent
  // as the request says: the server resolves it, or names the problem.
  const model = request.model ?? '';
  if (model && ![...$('opt-model').options].some((o) => o.value === model)) {
    $('opt-model').add(new Option(model, model));
  }
  $('opt-model').value = model;
  const fit = request.fit === undefined ? { kind: 'bezier' } : request.fit;
  $('fit-kind').value = fit === null ? 'none' : fit.kind;
  const degree = fit?.degree ?? [3, 3];
  $('degree-u').value = degree[0];
  $('degree-v').value = degree[1];
  $('levels').value = fit?.levels ?? 4;
  $('smoothing').value = fit?.smoothing ?? 1e-6;
  const c = request.correction;
  $('iterations').value = c ? (c.iterations ?? 20) : 0;
  $('boundary-mode').value = c?.boundary ?? '';
  showFitFields();
}

function showFitFields() {
  const kind = $('fit-kind').value;
  for (const e of document.querySelectorAll('.bspline-only')) e.hidden = kind !== 'bspline';
  $('degree-u').disabled = $('degree-v').disabled = kind === 'none';
  $('opt-model').disabled = $('opt-method').value !== 'pargcn';
}

/// The options of the form, as request keys.
function formOptions() {
  const o = { method: $('opt-method').value };
  if (o.method === 'pargcn' && $('opt-model').value) o.model = $('opt-model').value;
  const kind = $('fit-kind').value;
  const degree = [Number($('degree-u').value), Number($('degree-v').value)];
  if (kind === 'none') o.fit = null;
  else if (kind === 'bezier') o.fit = { kind, degree };
  else {
    o.fit = { kind, degree, levels: Number($('levels').value),
              smoothing: Number($('smoothing').value) };
  }
  const iterations = Number($('iterations').value);
  if (iterations > 0 && kind !== 'none') {
    o.correction = { iterations };
    if ($('boundary-mode').value) o.correction.boundary = $('boundary-mode').value;
  }
  o.report = { distances: true, radius_graph: true, surface_grid: true, points: true };
  return o;
}

/// What to send for the current cloud: a JSON request (the loaded one's points, boundary and
/// true parameters, with `options`), or the point file with the options beside it.
function buildRequest(accept, options) {
  const headers = { Accept: accept };
  if (state.cloud.kind === 'request') {
    const r = { ...state.cloud.request };
    for (const k of ['method', 'model', 'fit', 'correction', 'source', 'description']) delete r[k];
    Object.assign(r, options);
    headers['Content-Type'] = 'application/json';
    return { method: 'POST', headers, body: JSON.stringify(r) };
  }
  const form = new FormData();
  form.append('cloud', state.cloud.file, state.cloud.file.name);
  form.append('options', new Blob([JSON.stringify(options)], { type: 'application/json' }));
  return { method: 'POST', headers, body: form };
}

// --- talking to the server ----------------------------------------------------------------

/// The problem's `detail` (and field) of an error answer, or its status line.
async function problemText(response) {
  const text = await response.text();
  try {
    const p = JSON.parse(text);
    const where = p.field ? ` (${p.field})` : '';
    return `${response.status} ${p.title ?? ''}: ${p.detail ?? text}${where}`;
  } catch {
    return `${response.status} ${response.statusText}: ${text.slice(0, 500)}`;
  }
}

async function fit() {
  if (!state.cloud) return;
  setStatus('working');
  try {
    // The downloads ask for the answer shown, whatever the form says by then.
    const options = formOptions();
    state.sent = (accept) => buildRequest(accept, options);
    const response = await fetch('/v1/parameterize', state.sent('application/json'));
    if (!response.ok) throw new Error(await problemText(response));
    state.answerText = await response.text();
    state.answer = JSON.parse(state.answerText);
    show(state.answer);
    setStatus('done');
  } catch (e) {
    setStatus('error', e.message);
  }
}

async function openExample(name) {
  setStatus('working');
  try {
    const response = await fetch(`/v1/examples/${encodeURIComponent(name)}`);
    if (!response.ok) throw new Error(await problemText(response));
    loadRequest(await response.json(), name);
    $('example').value = name;
    await fit();
  } catch (e) {
    setStatus('error', e.message);
  }
}

function loadRequest(request, name) {
  if (!Array.isArray(request.points)) throw new Error(`${name}: a request needs "points"`);
  state.cloud = { kind: 'request', request, name };
  fillForm(request);
  $('cloud-name').textContent = `${name}: ${request.points.length} points`;
}

async function openFile(file) {
  setStatus('working');
  try {
    if (file.name.toLowerCase().endsWith('.json')) {
      let request;
      try {
        request = JSON.parse(await file.text());
      } catch (e) {
        throw new Error(`${file.name} is not JSON: ${e.message}`);
      }
      loadRequest(request, file.name);
    } else {
      state.cloud = { kind: 'file', file, name: file.name };
      $('cloud-name').textContent = `${file.name}: ${(file.size / 1024).toFixed(1)} KiB, sent as it is`;
    }
    await fit();
  } catch (e) {
    setStatus('error', e.message);
  }
}

async function download(button) {
  const format = button.dataset.format;
  const base = (state.cloud?.name ?? 'answer').replace(/\.[^.]*$/, '');
  if (format === 'json') {
    save(new Blob([state.answerText], { type: 'application/json' }), `${base}.json`);
    return;
  }
  button.disabled = true;
  try {
    const response = await fetch('/v1/parameterize', state.sent(format));
    if (!response.ok) throw new Error(await problemText(response));
    save(await response.blob(), `${base}.${button.dataset.ext}`);
  } catch (e) {
    setStatus('error', e.message);
  } finally {
    button.disabled = false;
  }
}

function save(blob, name) {
  const a = document.createElement('a');
  a.href = URL.createObjectURL(blob);
  a.download = name;
  a.click();
  setTimeout(() => URL.revokeObjectURL(a.href), 10000);
}

// --- colours ------------------------------------------------------------------------------

// viridis at five stops, interpolated: dark blue (on the surface) to yellow (farthest).
const STOPS = [[68, 1, 84], [59, 82, 139], [33, 145, 140], [94, 201, 98], [253, 231, 37]];
function colour(t) {
  const x = Math.min(Math.max(t, 0), 1) * (STOPS.length - 1);
  const i = Math.min(Math.floor(x), STOPS.length - 2);
  const f = x - i;
  return STOPS[i].map((c, k) => Math.round(c + f * (STOPS[i + 1][k] - c)));
}
const css = (rgb) => `rgb(${rgb[0]},${rgb[1]},${rgb[2]})`;

function drawColourBar(max) {
  const c = $('colorbar');
  const g = c.getContext('2d');
  for (let x = 0; x < c.width; x++) {
    g.fillStyle = css(colour(x / (c.width - 1)));
    g.fillRect(x, 0, 1, c.height);
  }
  $('bar-max').textContent = max > 0 ? num(max) : '–';
}

// --- drawing ------------------------------------------------------------------------------

function show(a) {
  const points = a.points;
  // Signed distances (positive along the normal); colours and the histogram show their size.
  const distances = (a.distances ?? []).map(Math.abs);
  const max = distances.reduce((m, d) => Math.max(m, d), 0);
  const t = distances.map((d) => (max > 0 ? d / max : 0));
  state.t = t;
  drawColourBar(max);
  showNumbers(a);
  drawDomain(a, t);
  drawHistogram(distances, max);
  drawCurve(a.correction?.closest_mse ?? []);
  if (state.view) state.view.show(points, a, t);
}

function showNumbers(a) {
  $('method').textContent = a.method;
  $('model').textContent = a.model ? `${a.model.name}@${a.model.version}` : '–';
  $('mse').textContent = num(a.mse);
  $('closest-mse').textContent = num(a.closest_mse);
  $('max-error').textContent = num(a.max_error);
  $('closest-max-error').textContent = num(a.closest_max_error);
  $('distance').textContent = a.distance
    ? `${num(a.distance.rms)} / ${num(a.distance.p95)} / ${num(a.distance.max)}` : '–';
  $('param-error').textContent = a.param_error
    ? `${num(a.param_error.rms)} / ${num(a.param_error.max)}` : '–';
  const d = a.diagnostics;
  const detected = a.boundary?.detected ? ' (detected)' : '';
  $('cloud-info').textContent =
    `${num(a.radius)} · ${d.interior + d.boundary} · ${d.boundary}${detected} · ${d.holes}`;
  // The shape's faces (one for a one-patch answer).
  const faces = a.faces ?? [];
  $('surface-info').textContent = faces.length
    ? faces.map(({ surface: s }) =>
      `${s.kind}, degree ${s.degree.join('×')}, ${s.size.join('×')} poles`).join('; ')
    : 'none';
  const body = $('timings').tBodies[0];
  body.replaceChildren();
  for (const [stage, ms] of Object.entries(a.timings_ms)) {
    const row = body.insertRow();
    row.insertCell().textContent = stage;
    row.insertCell().textContent = ms.toFixed(1);
  }
}

/// A 2D canvas sized to its box at the screen's pixel ratio, with a context in CSS pixels.
function canvas2d(id) {
  const c = $(id);
  const ratio = window.devicePixelRatio || 1;
  const w = c.clientWidth || c.width;
  const h = c.clientHeight || c.height;
  c.width = Math.round(w * ratio);
  c.height = Math.round(h * ratio);
  const g = c.getContext('2d');
  g.setTransform(ratio, 0, 0, ratio, 0, 0);
  g.clearRect(0, 0, w, h);
  return { g, w, h };
}

function drawDomain(a, t) {
  const { g, w, h } = canvas2d('uv');
  const pad = 12;
  const s = Math.min(w, h) - 2 * pad;
  const X = (u) => pad + u * s;
  const Y = (v) => pad + (1 - v) * s;
  g.strokeStyle = '#999';
  g.lineWidth = 1;
  g.strokeRect(X(0), Y(1), s, s);
  const uv = a.params;
  if ($('show-graph').checked && a.radius_graph) {
    g.strokeStyle = 'rgba(90, 90, 90, 0.35)';
    g.lineWidth = 0.5;
    g.beginPath();
    for (const [i, j] of a.radius_graph) {
      g.moveTo(X(uv[i][0]), Y(uv[i][1]));
      g.lineTo(X(uv[j][0]), Y(uv[j][1]));
    }
    g.stroke();
  }
  const boundary = a.boundary?.indices ?? [];
  if ($('show-loop').checked && boundary.length > 1) {
    g.strokeStyle = '#c0392b';
    g.lineWidth = 1.5;
    g.beginPath();
    boundary.forEach((i, k) => (k ? g.lineTo : g.moveTo).call(g, X(uv[i][0]), Y(uv[i][1])));
    g.closePath();
    g.stroke();
  }
  const onBoundary = new Set(boundary);
  uv.forEach(([u, v], i) => {
    g.fillStyle = onBoundary.has(i) ? '#c0392b' : css(colour(t[i] ?? 0));
    g.beginPath();
    g.arc(X(u), Y(v), onBoundary.has(i) ? 2.5 : 2, 0, 2 * Math.PI);
    g.fill();
  });
}

function drawHistogram(distances, max) {
  const { g, w, h } = canvas2d('histogram');
  if (!distances.length || !(max > 0)) return;
  const bins = 30;
  const counts = new Array(bins).fill(0);
  for (const d of distances) counts[Math.min(bins - 1, Math.floor((d / max) * bins))]++;
  const top = Math.max(...counts);
  const base = h - 18;
  const bw = (w - 20) / bins;
  counts.forEach((c, k) => {
    g.fillStyle = css(colour((k + 0.5) / bins));
    const bh = (c / top) * (base - 14);
    g.fillRect(10 + k * bw, base - bh, bw - 1, bh);
  });
  g.fillStyle = '#333';
  g.font = '11px sans-serif';
  g.fillText('0', 10, h - 4);
  g.textAlign = 'right';
  g.fillText(num(max), w - 10, h - 4);
  g.fillText(`${top} points`, w - 10, 11);
}

function drawCurve(history) {
  const { g, w, h } = canvas2d('curve');
  g.fillStyle = '#333';
  g.font = '11px sans-serif';
  if (history.length < 1) {
    g.fillText('no correction ran', 10, h / 2);
    return;
  }
  const logs = history.map((x) => Math.log10(Math.max(x, 1e-300)));
  const lo = Math.min(...logs);
  const hi = Math.max(...logs);
  const span = hi - lo || 1;
  const X = (k) => 60 + (history.length > 1 ? (k / (history.length - 1)) * (w - 70) : 0);
  const Y = (y) => 10 + (1 - (y - lo) / span) * (h - 30);
  g.strokeStyle = '#2c7fb8';
  g.lineWidth = 1.5;
  g.beginPath();
  logs.forEach((y, k) => (k ? g.lineTo : g.moveTo).call(g, X(k), Y(y)));
  g.stroke();
  g.fillText(num(history[0]), 2, Y(logs[0]) + 4);
  g.fillText(num(history[history.length - 1]), 2, Y(logs[logs.length - 1]) + 4);
  g.fillText(`iteration 1 … ${history.length}`, 60, h - 4);
}

// --- the 3D view (three.js) ---------------------------------------------------------------

async function startView() {
  let THREE;
  let renderer;
  try {
    THREE = await import('/viewer/vendor/three.bundle.min.js');
    renderer = new THREE.WebGLRenderer({ antialias: true, preserveDrawingBuffer: true });
  } catch (e) {
    $('canvas3d').hidden = true;
    $('no-webgl').hidden = false;
    console.warn('no 3D view:', e);
    return null;
  }
  const box = $('canvas3d');
  renderer.setPixelRatio(window.devicePixelRatio || 1);
  box.appendChild(renderer.domElement);
  const scene = new THREE.Scene();
  scene.background = new THREE.Color(0xf4f4f4);
  const camera = new THREE.PerspectiveCamera(40, 1, 0.001, 1000);
  const light = new THREE.DirectionalLight(0xffffff, 2.2);
  camera.add(light);
  scene.add(camera, new THREE.AmbientLight(0xffffff, 0.9));
  const controls = new THREE.OrbitControls(camera, renderer.domElement);
  controls.listenToKeyEvents(box);
  let objects = [];
  const render = () => renderer.render(scene, camera);
  controls.addEventListener('change', render);
  const resize = () => {
    const w = box.clientWidth;
    const h = box.clientHeight;
    renderer.setSize(w, h);
    camera.aspect = w / Math.max(h, 1);
    camera.updateProjectionMatrix();
    render();
  };
  new ResizeObserver(resize).observe(box);

  const visibility = () => {
    for (const o of objects) o.visible = $(`show-${o.name}`).checked;
    render();
  };
  for (const id of ['show-points', 'show-surface', 'show-net']) {
    $(id).addEventListener('change', visibility);
  }

  function show(points, a, t) {
    for (const o of objects) {
      scene.remove(o);
      o.geometry.dispose();
    }
    objects = [];
    const faces = a.faces ?? [];
    if (points) {
      const g = new THREE.BufferGeometry();
      g.setAttribute('position', new THREE.Float32BufferAttribute(points.flat(), 3));
      const colours = new Float32Array(points.length * 3);
      points.forEach((_, i) => colours.set(colour(t[i] ?? 0).map((c) => c / 255), 3 * i));
      g.setAttribute('color', new THREE.BufferAttribute(colours, 3));
      const cloud = new THREE.Points(g, new THREE.PointsMaterial({
        size: 5, sizeAttenuation: false, vertexColors: true }));
      cloud.name = 'points';
      objects.push(cloud);
    }
    if (faces.length && a.surface_grid) {
      const res = a.surface_grid.resolution + 1;
      const g = new THREE.BufferGeometry();
      g.setAttribute('position', new THREE.Float32BufferAttribute(a.surface_grid.points.flat(), 3));
      const index = [];
      for (let b = 0; b + 1 < res; b++) {
        for (let a2 = 0; a2 + 1 < res; a2++) {
          const k = a2 + b * res;
          index.push(k, k + 1, k + res, k + 1, k + res + 1, k + res);
        }
      }
      g.setIndex(index);
      g.computeVertexNormals();
      const mesh = new THREE.Mesh(g, new THREE.MeshPhongMaterial({
        color: 0x8fa8c8, side: THREE.DoubleSide, transparent: true, opacity: 0.75,
        shininess: 40, polygonOffset: true, polygonOffsetFactor: 1 }));
      mesh.name = 'surface';
      objects.push(mesh);
      // The control net of every face.
      const net = [];
      for (const { surface } of faces) {
        const [nu, nv] = surface.size;
        const cp = surface.control_points;
        for (let b = 0; b < nv; b++) {
          for (let a2 = 0; a2 < nu; a2++) {
            const c = cp[a2 + b * nu];
            if (a2 + 1 < nu) net.push(...c, ...cp[a2 + 1 + b * nu]);
            if (b + 1 < nv) net.push(...c, ...cp[a2 + (b + 1) * nu]);
          }
        }
      }
      const ng = new THREE.BufferGeometry();
      ng.setAttribute('position', new THREE.Float32BufferAttribute(net, 3));
      const lines = new THREE.LineSegments(ng, new THREE.LineBasicMaterial({ color: 0xc0392b }));
      lines.name = 'net';
      objects.push(lines);
    }
    scene.add(...objects);
    // Frame what is there: the points, else the control net.
    const bounds = (objects[0]?.geometry);
    if (bounds) {
      bounds.computeBoundingSphere();
      const { center, radius } = bounds.boundingSphere;
      controls.target.copy(center);
      const dir = new THREE.Vector3(1, -1.4, 1.1).normalize();
      camera.position.copy(center).addScaledVector(dir, radius * 2.5);
      camera.near = radius / 100;
      camera.far = radius * 100;
      camera.updateProjectionMatrix();
      controls.update();
    }
    visibility();
  }
  resize();
  return { show };
}

// --- wiring -------------------------------------------------------------------------------

async function fillSelects() {
  try {
    const examples = await (await fetch('/v1/examples')).json();
    $('example').replaceChildren(...examples.examples.map((e) => {
      const o = new Option(`${e.name} (${e.points} points)`, e.name);
      o.title = e.description;
      return o;
    }));
  } catch (e) {
    $('example').replaceChildren(new Option('(none)', ''));
  }
  try {
    const models = await (await fetch('/v1/models')).json();
    const select = $('opt-model');
    for (const m of models.models) {
      const id = `${m.name}@${m.version}`;
      select.add(new Option(`${id}${m.default ? ' (default)' : ''}`, id));
    }
  } catch (e) {
    console.warn('no model list:', e);
  }
}

async function main() {
  $('controls').addEventListener('submit', (e) => { e.preventDefault(); fit(); });
  $('open-example').addEventListener('click', () => $('example').value && openExample($('example').value));
  $('file').addEventListener('change', (e) => e.target.files[0] && openFile(e.target.files[0]));
  $('fit-kind').addEventListener('change', showFitFields);
  $('opt-method').addEventListener('change', showFitFields);
  const redraw2d = () => {
    if (!state.answer) return;
    drawDomain(state.answer, state.t);
    drawHistogram((state.answer.distances ?? []).map(Math.abs), state.answer.distance?.max ?? 0);
    drawCurve(state.answer.correction?.closest_mse ?? []);
  };
  for (const id of ['show-graph', 'show-loop']) $(id).addEventListener('change', redraw2d);
  window.addEventListener('resize', redraw2d);
  for (const b of document.querySelectorAll('#downloads button')) {
    b.addEventListener('click', () => download(b));
  }
  // A file dropped anywhere on the page opens like a picked one.
  document.addEventListener('dragover', (e) => { e.preventDefault(); document.body.classList.add('dragging'); });
  document.addEventListener('dragleave', () => document.body.classList.remove('dragging'));
  document.addEventListener('drop', (e) => {
    e.preventDefault();
    document.body.classList.remove('dragging');
    const file = e.dataTransfer?.files?.[0];
    if (file) openFile(file);
  });
  showFitFields();
  drawColourBar(0);
  drawCurve([]);
  [state.view] = await Promise.all([startView(), fillSelects()]);
  // `/` opens the first example, so that the page shows a result at once; `/?example=NAME`
  // another one, `/?example=` none.
  const query = new URLSearchParams(location.search);
  const example = query.has('example') ? query.get('example') : $('example').options[0]?.value;
  if (example) await openExample(example);
  else setStatus('ready');
}

main();
