// The viewer of `mapdiff report` pages: the layers of one detect result as three.js point clouds
// (reference grey, appeared green, disappeared red, cluster boxes), a toggle per layer, point
// picking, and beside it the metrics and PR / ROC plots when the page has truth. Bundled with
// three.js into one script by web/build.mjs; reads the JSON block #mapdiff-data.
import * as THREE from 'three';
import { OrbitControls } from 'three/examples/jsm/controls/OrbitControls.js';

const data = JSON.parse(document.getElementById('mapdiff-data').textContent);
const viewEl = document.getElementById('view');
const pickEl = document.getElementById('pick');

// ---- data ----------------------------------------------------------------------------------

// null: no such array (e.g. no scores); "" is an empty layer.
function decode(b64, Type) {
  if (b64 === null || b64 === undefined) return null;
  const bin = atob(b64);
  const bytes = new Uint8Array(bin.length);
  for (let i = 0; i < bin.length; ++i) bytes[i] = bin.charCodeAt(i);
  return new Type(bytes.buffer);
}

const fmt = (v, digits = 4) =>
  v === null || v === undefined ? '–' : Number.isInteger(v) ? String(v) : Number(v).toPrecision(digits);
const el = (tag, attrs = {}, ...children) => {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) e.setAttribute(k, v);
  for (const c of children) e.append(c);
  return e;
};

// ---- 3D view --------------------------------------------------------------------------------

const renderer = new THREE.WebGLRenderer({ antialias: false, preserveDrawingBuffer: true });
renderer.setPixelRatio(window.devicePixelRatio);
renderer.setClearColor(0x181a1f);
viewEl.prepend(renderer.domElement);
const scene = new THREE.Scene();
const camera = new THREE.PerspectiveCamera(50, 1, 0.01, 1e6);
camera.up.set(0, 0, 1);  // z up, as the maps are
const controls = new OrbitControls(camera, renderer.domElement);
const raycaster = new THREE.Raycaster();
let objects = {};  // layer key -> THREE.Object3D
let current = null;  // the result shown
let marker = null;

function render() {
  renderer.render(scene, camera);
}
controls.addEventListener('change', render);

function resize() {
  const w = viewEl.clientWidth, h = viewEl.clientHeight;
  renderer.setSize(w, h, false);
  camera.aspect = w / Math.max(h, 1);
  camera.updateProjectionMatrix();
  render();
}
window.addEventListener('resize', resize);

function pointsObject(layer) {
  const positions = decode(layer.positions, Float32Array);
  const geometry = new THREE.BufferGeometry();
  geometry.setAttribute('position', new THREE.BufferAttribute(positions, 3));
  geometry.computeBoundingBox();
  geometry.computeBoundingSphere();
  const changed = layer.key === 'appeared' || layer.key === 'disappeared';
  const material = new THREE.PointsMaterial({
    color: new THREE.Color(layer.colour),
    size: changed ? 4 : 2,
    sizeAttenuation: false,
  });
  const points = new THREE.Points(geometry, material);
  points.renderOrder = changed ? 1 : 0;
  points.userData = { layer, indices: decode(layer.indices, Uint32Array),
                      scores: decode(layer.scores, Float32Array) };
  return points;
}

function clusterBoxes(clusters) {
  const group = new THREE.Group();
  for (const c of clusters) {
    const box = new THREE.Box3(new THREE.Vector3(...c.box_min), new THREE.Vector3(...c.box_max));
    group.add(new THREE.Box3Helper(box, new THREE.Color(c.appeared ? '#7dff9a' : '#ff8a80')));
  }
  return group;
}

function frame(box) {
  if (box.isEmpty()) return;
  const centre = box.getCenter(new THREE.Vector3());
  const radius = Math.max(box.getSize(new THREE.Vector3()).length() / 2, 1e-3);
  const az = -60 * Math.PI / 180, el = 35 * Math.PI / 180;  // as mapdiff render's perspective
  const dist = radius / Math.sin((camera.fov / 2) * Math.PI / 180) * 1.05;
  camera.position.set(centre.x + dist * Math.cos(el) * Math.cos(az),
                      centre.y + dist * Math.cos(el) * Math.sin(az),
                      centre.z + dist * Math.sin(el));
  camera.near = dist / 1000;
  camera.far = dist * 10;
  camera.updateProjectionMatrix();
  controls.target.copy(centre);
  controls.update();
  raycaster.params.Points.threshold = radius / 300;
}

function showResult(result) {
  for (const o of Object.values(objects)) scene.remove(o);
  if (marker) scene.remove(marker);
  marker = null;
  pickEl.textContent = '';
  objects = {};
  current = result;
  const box = new THREE.Box3();
  for (const layer of result.layers) {
    const o = pointsObject(layer);
    o.visible = layer.visible;
    objects[layer.key] = o;
    scene.add(o);
    if (layer.shown) box.union(o.geometry.boundingBox);
  }
  objects.clusters = clusterBoxes(result.clusters);
  scene.add(objects.clusters);
  frame(box);
  fillSide(result);
  render();
}

function setVisible(key, visible) {
  if (objects[key]) objects[key].visible = visible;
  if (key !== 'clusters' && current) current.layers.find((l) => l.key === key).visible = visible;
  render();
}

// Click (not drag): the nearest visible point to the ray, its layer, index and score.
let downAt = null;
renderer.domElement.addEventListener('pointerdown', (e) => { downAt = [e.clientX, e.clientY]; });
renderer.domElement.addEventListener('pointerup', (e) => {
  if (!downAt || Math.hypot(e.clientX - downAt[0], e.clientY - downAt[1]) > 4) return;
  const r = renderer.domElement.getBoundingClientRect();
  pick(new THREE.Vector2(((e.clientX - r.left) / r.width) * 2 - 1,
                         -((e.clientY - r.top) / r.height) * 2 + 1));
});

function pick(ndc) {
  raycaster.setFromCamera(ndc, camera);
  const visible = Object.values(objects).filter((o) => o.visible && o.isPoints);
  const hits = raycaster.intersectObjects(visible, false);
  if (!hits.length) {
    pickEl.textContent = '';
    if (marker) scene.remove(marker);
    marker = null;
    render();
    return null;
  }
  // Of the hits near the front, the one closest to the ray.
  const front = hits[0].distance;
  let best = hits[0];
  for (const h of hits) {
    if (h.distance > front * 1.02) break;
    if (h.distanceToRay < best.distanceToRay) best = h;
  }
  const { layer, indices, scores } = best.object.userData;
  const p = best.object.geometry.attributes.position;
  const i = best.index;
  const o = current.origin;
  const info = {
    layer: layer.label, index: indices[i], score: scores ? scores[i] : null,
    x: o[0] + p.getX(i), y: o[1] + p.getY(i), z: o[2] + p.getZ(i),
  };
  pickEl.textContent =
    `${info.layer}  #${info.index} of ${layer.file.split('/').pop()}\n` +
    `score ${info.score === null ? '(none)' : fmt(info.score)}\n` +
    `x ${info.x.toFixed(3)}  y ${info.y.toFixed(3)}  z ${info.z.toFixed(3)}`;
  if (marker) scene.remove(marker);
  const g = new THREE.BufferGeometry();
  g.setAttribute('position', new THREE.Float32BufferAttribute([p.getX(i), p.getY(i), p.getZ(i)], 3));
  marker = new THREE.Points(g, new THREE.PointsMaterial({ color: 0xffe14d, size: 10, sizeAttenuation: false }));
  marker.renderOrder = 2;
  scene.add(marker);
  render();
  return info;
}

// ---- side panel -----------------------------------------------------------------------------

function fillSide(result) {
  document.getElementById('title').textContent = result.name;
  fillLayers(result);
  fillEvaluation(result.evaluation);
  fillRun(result);
}

function fillLayers(result) {
  const box = document.getElementById('layers');
  box.replaceChildren();
  const rows = result.layers.map((l) => ({ key: l.key, label: l.label, colour: l.colour,
    visible: l.visible, count: `${l.shown.toLocaleString()} of ${l.total.toLocaleString()}` }));
  rows.push({ key: 'clusters', label: 'cluster boxes', colour: '#c7d0dc', visible: true,
              count: String(result.clusters.length), disabled: !result.clusters.length });
  for (const r of rows) {
    const input = el('input', { type: 'checkbox', id: `layer-${r.key}` });
    input.checked = r.visible;
    input.disabled = !!r.disabled;
    input.addEventListener('change', () => setVisible(r.key, input.checked));
    const sw = el('span', { class: 'swatch', style: `background:${r.colour}` });
    box.append(el('label', { class: 'layer', for: `layer-${r.key}` }, input, sw, r.label,
                  el('span', { class: 'count' }, r.count)));
  }
  const shown = result.layers.reduce((s, l) => s + l.shown, 0);
  const total = result.layers.reduce((s, l) => s + l.total, 0);
  document.getElementById('sampling').textContent = shown < total
    ? `Showing ${shown.toLocaleString()} of ${total.toLocaleString()} points: decimated for ` +
      `display (at most ${result.max_points.toLocaleString()}), changed points kept first, the ` +
      'rest thinned evenly by index. Metrics and curves use every point.'
    : `Showing all ${total.toLocaleString()} finite points.`;
}

const METRIC_ROWS = ['kappa', 'precision', 'recall', 'f1', 'iou', 'accuracy', 'sa', 'da', 'aa',
                     'ha', 'tp', 'fp', 'fn', 'tn'];
const SIDES = [['new_points', 'appeared (scan)', '#39c45a'],
               ['gone_points', 'disappeared (reference)', '#e0413a']];

function fillEvaluation(evaluation) {
  const box = document.getElementById('evaluation');
  box.replaceChildren();
  const sides = SIDES.filter(([k]) => evaluation[k]);
  if (!sides.length) {
    box.append(el('h2', {}, 'Metrics'), el('p', { class: 'note' }, 'No truth: no metrics.'));
    return;
  }
  const head = el('tr', {}, el('th', {}, 'metric'), ...sides.map(([, label]) => el('th', {}, label)));
  const table = el('table', { id: 'metrics' }, head);
  const extra = [['average_precision', 'AP'], ['roc_auc', 'ROC AUC']];
  for (const m of METRIC_ROWS)
    table.append(el('tr', {}, el('td', {}, m), ...sides.map(([k]) => el('td', {}, fmt(evaluation[k].metrics[m])))));
  for (const [m, label] of extra)
    table.append(el('tr', {}, el('td', {}, label), ...sides.map(([k]) => el('td', {}, fmt(evaluation[k][m])))));
  box.append(el('h2', {}, 'Metrics'), table);
  for (const [k, label] of sides)
    box.append(el('p', { class: 'note' }, `${label}: truth is the `, el('code', {}, evaluation[k].truth)));
  const withCurves = sides.filter(([k]) => evaluation[k].pr);
  if (!withCurves.length) return;
  const plots = el('div', { class: 'plots' });
  plots.append(plot('Precision–recall', 'recall', 'precision',
                    withCurves.map(([k, label, c]) => ({ label, colour: c, points: evaluation[k].pr }))));
  plots.append(plot('ROC', 'false positive rate', 'true positive rate',
                    withCurves.map(([k, label, c]) => ({ label, colour: c, points: evaluation[k].roc })), true));
  box.append(el('h2', {}, 'Curves'), plots);
}

// A 0..1 x 0..1 line plot as inline SVG.
function plot(title, xLabel, yLabel, series, diagonal = false) {
  const NS = 'http://www.w3.org/2000/svg';
  const W = 360, H = 250, L = 44, R = 10, T = 22, B = 36;
  const sx = (x) => L + x * (W - L - R), sy = (y) => H - B - y * (H - T - B);
  const svg = document.createElementNS(NS, 'svg');
  svg.setAttribute('width', W);
  svg.setAttribute('height', H);
  svg.setAttribute('viewBox', `0 0 ${W} ${H}`);
  const add = (tag, attrs, text) => {
    const e = document.createElementNS(NS, tag);
    for (const [k, v] of Object.entries(attrs)) e.setAttribute(k, v);
    if (text !== undefined) e.textContent = text;
    svg.append(e);
    return e;
  };
  add('text', { x: W / 2, y: 15, fill: '#e4e6ea', 'text-anchor': 'middle', 'font-size': 12 }, title);
  for (const t of [0, 0.25, 0.5, 0.75, 1]) {
    add('line', { x1: sx(t), y1: sy(0), x2: sx(t), y2: sy(1), stroke: '#2c3038' });
    add('line', { x1: sx(0), y1: sy(t), x2: sx(1), y2: sy(t), stroke: '#2c3038' });
    add('text', { x: sx(t), y: sy(0) + 13, fill: '#9aa0aa', 'text-anchor': 'middle', 'font-size': 10 }, t);
    add('text', { x: sx(0) - 4, y: sy(t) + 3, fill: '#9aa0aa', 'text-anchor': 'end', 'font-size': 10 }, t);
  }
  add('rect', { x: sx(0), y: sy(1), width: sx(1) - sx(0), height: sy(0) - sy(1), fill: 'none', stroke: '#596070' });
  add('text', { x: (sx(0) + sx(1)) / 2, y: H - 6, fill: '#9aa0aa', 'text-anchor': 'middle', 'font-size': 11 }, xLabel);
  add('text', { x: 12, y: (sy(0) + sy(1)) / 2, fill: '#9aa0aa', 'text-anchor': 'middle', 'font-size': 11,
                transform: `rotate(-90 12 ${(sy(0) + sy(1)) / 2})` }, yLabel);
  if (diagonal)
    add('line', { x1: sx(0), y1: sy(0), x2: sx(1), y2: sy(1), stroke: '#596070', 'stroke-dasharray': '4 3' });
  series.forEach((s, k) => {
    const pts = (diagonal ? [[0, 0], ...s.points] : s.points)
      .filter(([x, y]) => x !== null && y !== null)
      .map(([x, y]) => `${sx(x).toFixed(1)},${sy(y).toFixed(1)}`).join(' ');
    add('polyline', { points: pts, fill: 'none', stroke: s.colour, 'stroke-width': 1.6 });
    add('text', { x: sx(1) - 4, y: sy(0) - 8 - 13 * k, fill: s.colour, 'text-anchor': 'end', 'font-size': 10 }, s.label);
  });
  return svg;
}

function fillRun(result) {
  const r = result.report;
  const box = document.getElementById('run');
  box.replaceChildren();
  const table = el('table');
  const row = (k, v) => table.append(el('tr', {}, el('td', {}, k), el('td', {}, v)));
  row('method', r.method ?? '');
  for (const [k, v] of Object.entries(r.parameters ?? {})) row(k, String(v));
  for (const [k, v] of Object.entries(r.timings_ms ?? {})) row(`${k} (ms)`, fmt(v));
  box.append(table);
  const files = el('p', { class: 'note' }, 'result ', el('code', {}, result.source));
  for (const [k, v] of Object.entries(r.files ?? {}))
    files.append(el('br'), `${k} `, el('code', {}, Array.isArray(v) ? v.join(', ') : v));
  box.append(files);
}

// ---- start ----------------------------------------------------------------------------------

if (data.results.length > 1) {
  const select = el('select', { id: 'result' });
  data.results.forEach((r, i) => select.append(el('option', { value: i }, r.name)));
  select.addEventListener('change', () => showResult(data.results[Number(select.value)]));
  document.getElementById('picker').append(select);
}
resize();
showResult(data.results[0]);
// For scripts driving the page (tests/report/).
// screenOf: the page coordinates of the i-th shown point of a layer.
function screenOf(key, i) {
  const p = objects[key].geometry.attributes.position;
  const v = new THREE.Vector3(p.getX(i), p.getY(i), p.getZ(i)).project(camera);
  const r = renderer.domElement.getBoundingClientRect();
  return { x: r.left + (v.x + 1) / 2 * r.width, y: r.top + (1 - v.y) / 2 * r.height };
}
// timeFrames: milliseconds per frame over n frames orbiting the view, each waited for (reading a
// pixel back blocks until the frame is drawn; finish() alone need not).
function timeFrames(n) {
  const gl = renderer.getContext();
  const pixel = new Uint8Array(4);
  const t0 = performance.now();
  for (let k = 0; k < n; ++k) {
    camera.position.sub(controls.target).applyAxisAngle(camera.up, 0.02).add(controls.target);
    controls.update();  // renders through the change event
    gl.readPixels(0, 0, 1, 1, gl.RGBA, gl.UNSIGNED_BYTE, pixel);
  }
  return (performance.now() - t0) / n;
}
window.mapdiffReport = { screenOf, setVisible, timeFrames };
document.body.dataset.ready = '1';
