// The volslice page: controls, orbit/zoom, the transfer-function editor and the comparison
// view over the wasm module (web/src/lib.rs). Every call into the module goes through
// `serial`, one at a time, since a render or a comparison awaits the GPU.
import init, { App } from './pkg/volslice_web.js';

const $ = (id) => document.getElementById(id);
const view = { azimuth: 30, elevation: 20, zoom: 1 };
let app = null;
let queue = Promise.resolve();
let dirty = true;
let lastMove = 0;
let compareDue = true;
let pumping = false;

/** Runs `f` after every call queued before it; resolves to its result. */
function serial(f) {
  const run = queue.then(f);
  queue = run.catch(() => {});
  return run;
}

function showError(e) {
  const box = $('error');
  box.hidden = false;
  box.textContent = (e && e.message) ? e.message : String(e);
}

function clearError() {
  $('error').hidden = true;
  $('error').textContent = '';
}

function method() {
  return document.querySelector('input[name=method]:checked').value;
}

function size() {
  return parseInt($('size').value, 10);
}

function stepVoxels() {
  return Math.pow(2, parseFloat($('step').value));
}

function put(canvas, bytes, w, h) {
  canvas.width = w;
  canvas.height = h;
  const pixels = new Uint8ClampedArray(bytes.buffer, bytes.byteOffset, bytes.length);
  canvas.getContext('2d').putImageData(new ImageData(pixels, w, h), 0, 0);
}

/** Renders the current view into the main canvas. */
async function renderFrame() {
  const n = size();
  app.set_camera(view.azimuth, view.elevation, view.zoom);
  const stats = JSON.parse(await app.render(method(), n, n));
  put($('canvas'), app.display_rgba8(), n, n);
  const slices = stats.slices === null ? '' : `, ${stats.slices} slices`;
  let aim = '';
  if (stats.aim && stats.aim.refused) {
    aim = '; the target is refused (the step above applies)';
  } else if (stats.aim) {
    aim = stats.aim.relaxed
      ? `; moving: step ${stats.aim.step_voxels.toPrecision(3)} voxel, about ` +
        `${psnr(stats.aim.about_rmse).toFixed(1)} dB until the view rests`
      : `; aimed: ${stats.aim.classification} at ${stats.aim.step_voxels.toPrecision(3)} ` +
        `voxel, estimated RMSE ${stats.aim.estimated_rmse.toExponential(2)}`;
  }
  $('frame').textContent = `${stats.method}: ${stats.millis.toFixed(1)} ms per frame ` +
    `(submit to pixels read back)${slices}, ${stats.format}, ` +
    `${(stats.gpu_memory_bytes / 1048576).toFixed(1)} MiB on the GPU${aim}`;
  return stats;
}

function psnr(rmse) {
  return -20 * Math.log10(rmse);
}

// --- the quality target: a PSNR in dB instead of the step ---
const MODEL_CACHE = 'volslice-cost-model:';

/** Takes the cost model this browser cached for this adapter, if any (a stale one is
 * dropped: the next choice calibrates again). */
function loadCostModel() {
  const key = MODEL_CACHE + app.cost_model_key();
  const json = localStorage.getItem(key);
  if (!json) return false;
  try {
    app.set_cost_model(json);
    return true;
  } catch (e) {
    localStorage.removeItem(key);
    return false;
  }
}

/** Chooses for the target at the current view, then shows what was chosen (or why not).
 * Resolves to the choice's JSON, or null after a refusal. */
async function choose() {
  const n = size();
  app.set_camera(view.azimuth, view.elevation, view.zoom);
  $('aim-status').textContent = 'choosing (probe frames at the target)…';
  try {
    const choice = JSON.parse(await app.choose(method(), n, n));
    const model = app.cost_model();
    if (model) localStorage.setItem(MODEL_CACHE + choice.cost_model_key, model);
    const best = choice.candidates[choice.chosen];
    const calibrated = choice.calibration_s > 0
      ? `; calibrated this method on this device in ${choice.calibration_s.toFixed(1)} s` : '';
    $('aim-status').textContent = `${best.classification} at ` +
      `${best.step_voxels.toPrecision(3)} voxel, termination at 1 - ` +
      `${(1 - best.early_termination).toExponential(1)}, ` +
      `estimated RMSE ${choice.estimated_rmse.toExponential(2)}, predicted ` +
      `${choice.predicted_ms.toFixed(1)} ms; probes took ${(choice.probe_ms / 1000).toFixed(1)} s` +
      calibrated;
    $('aim-status').title = choice.explain;
    return choice;
  } catch (e) {
    $('aim-status').textContent = (e && e.message) ? e.message : String(e);
    $('aim-status').title = '';
    return null;
  }
}

function setAim() {
  const on = $('aim').checked;
  const db = parseFloat($('aim-db').value);
  $('aim-db').disabled = !on;
  $('step').disabled = on;
  $('aim-db-out').textContent = `${db} dB`;
  $('aim-rmse-out').textContent = Math.pow(10, -db / 20).toExponential(1);
  if (!on) $('aim-status').textContent = '';
  return setOption('aim', on ? String(db) : 'off');
}

/** Runs the comparison line-up and shows each panel, its heat map and its numbers. */
async function compare() {
  const n = 160;
  $('compare-status').textContent = 'comparing (the CPU reference runs in this tab)…';
  app.set_camera(view.azimuth, view.elevation, view.zoom);
  const result = JSON.parse(await app.compare(n, n, parseFloat($('ref-step').value)));
  const panels = $('panels');
  panels.replaceChildren();
  result.rows.forEach((row, i) => {
    const div = document.createElement('div');
    div.className = 'panel';
    const img = document.createElement('canvas');
    put(img, app.panel_rgba8(i), n, n);
    const heat = document.createElement('canvas');
    put(heat, app.heat_rgba8(i), n, n);
    const text = document.createElement('p');
    const psnr = row.psnr_color === null ? '∞' : row.psnr_color.toFixed(1);
    text.textContent = `${row.label}: RMSE ${row.rmse_color.toExponential(2)}, ` +
      `PSNR ${psnr} dB, max ${row.max_abs_color.toExponential(2)}, ` +
      `${row.millis.toFixed(1)} ms`;
    div.append(img, heat, text);
    panels.append(div);
  });
  const bar = app.colour_bar_rgba8(320);
  const rows = new Uint8Array(320 * 4 * 16);
  for (let y = 0; y < 16; y++) rows.set(bar, y * 320 * 4);
  put($('colour-bar'), rows, 320, 16);
  $('bar-low').textContent = `≤ 1e${result.scale[0]}`;
  $('bar-high').textContent = `≥ 1e${result.scale[1]} per channel`;
  $('compare-status').textContent = '';
  return result;
}

/** Draws what is dirty, then (when the view has rested) the quality target's choice for the
 * view and its frame, and the comparison. */
async function pump() {
  if (pumping) return;
  pumping = true;
  try {
    while (dirty || compareDue) {
      if (dirty) {
        dirty = false;
        await serial(renderFrame).then(clearError, showError);
        continue;
      }
      const rest = 400 - (performance.now() - lastMove);
      if (rest > 0) {
        await new Promise((r) => setTimeout(r, rest));
        continue;
      }
      const n = size();
      if (await serial(() => app.aim_due(method(), n, n))) {
        await serial(choose);
        // The frame at the choice (or, refused, at the step); a move meanwhile wins.
        dirty = true;
        continue;
      }
      compareDue = false;
      if ($('auto-compare').checked) await serial(compare).catch(showError);
    }
  } finally {
    pumping = false;
  }
}

function changed() {
  dirty = true;
  compareDue = true;
  lastMove = performance.now();
  pump();
}

function setOption(key, value) {
  return serial(() => app.set(key, value)).then(changed, showError);
}

// --- the clipping plane and the crop box ---
const AXES = ['x', 'y', 'z'];

/** Shows the command line's flags for the page's plane and crop. */
async function showFlags() {
  const flags = await serial(() => app.flags());
  $('clip-flags').textContent = flags || '(no plane, no crop)';
  $('summary').textContent = await serial(() => app.summary());
}

/** The oblique normal of the two angle sliders: azimuth about +y from +z toward +x,
 * elevation toward +y (the viewer's convention). */
function obliqueNormal() {
  const az = parseFloat($('clip-azimuth').value) * Math.PI / 180;
  const el = parseFloat($('clip-elevation').value) * Math.PI / 180;
  return [Math.cos(el) * Math.sin(az), Math.sin(el), Math.cos(el) * Math.cos(az)].join(',');
}

function sendNormal() {
  const oblique = $('clip-normal').value === 'oblique';
  $('clip-azimuth').disabled = !oblique;
  $('clip-elevation').disabled = !oblique;
  return setOption('clip_normal', oblique ? obliqueNormal() : $('clip-normal').value)
    .then(showFlags);
}

/** The crop box of the six range inputs, keeping lo < hi per axis (`moved`: the input the
 * user moved, whose partner gives way). */
function cropValue(moved) {
  return AXES.map((a) => {
    const lo = $(`crop-${a}0`);
    const hi = $(`crop-${a}1`);
    let [l, h] = [parseInt(lo.value, 10), parseInt(hi.value, 10)];
    if (l >= h) {
      if (moved === hi) l = h - 1; else h = l + 1;
      lo.value = String(l);
      hi.value = String(h);
      [l, h] = [parseInt(lo.value, 10), parseInt(hi.value, 10)];
    }
    $(`crop-${a}-out`).textContent = `${l}:${h}`;
    return `${l}:${h}`;
  }).join(',');
}

/** The crop inputs spanning the whole volume of the volume shown (after a load: no crop). */
async function resetCropInputs() {
  const dims = await serial(() => app.dims());
  AXES.forEach((a, i) => {
    const lo = $(`crop-${a}0`);
    const hi = $(`crop-${a}1`);
    lo.max = String(dims[i] - 1);
    hi.max = String(dims[i]);
    lo.value = '0';
    hi.value = String(dims[i]);
  });
  cropValue(null);
  await showFlags();
}

function setupClip() {
  $('clip').addEventListener('change', (e) =>
    setOption('clip', e.target.checked ? 'on' : 'off').then(showFlags));
  $('clip-flip').addEventListener('change', (e) =>
    setOption('clip_flip', e.target.checked ? 'on' : 'off').then(showFlags));
  $('clip-normal').addEventListener('change', sendNormal);
  for (const id of ['clip-azimuth', 'clip-elevation']) {
    $(id).addEventListener('input', (e) => {
      $(`${id}-out`).textContent = e.target.value;
      sendNormal();
    });
  }
  $('clip-offset').addEventListener('input', (e) => {
    $('clip-offset-out').textContent = Number(e.target.value).toFixed(2);
    setOption('clip_offset', e.target.value).then(showFlags);
  });
  // The numbers follow the thumbs; the crop (a re-upload of the region) on release.
  for (const a of AXES) {
    for (const end of ['0', '1']) {
      const input = $(`crop-${a}${end}`);
      input.addEventListener('input', () => cropValue(input));
      input.addEventListener('change', () => setOption('crop', cropValue(input)).then(showFlags));
    }
  }
  $('crop-reset').addEventListener('click', async () => {
    await setOption('crop', 'none');
    await resetCropInputs();
  });
}

// --- a label map's labels: visibility, colour and opacity per label ---
let labelsCsvUrl = null;

/** Offers the page's table as labels.csv (what --labels-table reads). */
async function refreshLabelsCsv() {
  if (labelsCsvUrl) URL.revokeObjectURL(labelsCsvUrl);
  labelsCsvUrl = null;
  const link = $('labels-csv');
  if ($('labels-fieldset').hidden) return;
  const csv = await serial(() => app.labels_csv());
  labelsCsvUrl = URL.createObjectURL(new Blob([csv], { type: 'text/csv' }));
  link.href = labelsCsvUrl;
}

function setLabel(value, field, setting) {
  return serial(() => app.set_label(value, field, setting))
    .then(() => { changed(); return Promise.all([refreshLabelsCsv(), showFlags()]); }, showError);
}

/** The Labels list for the volume shown (hidden for a scalar volume, whose transfer-function
 * editor shows instead; a label map's table would be overwritten by it). */
async function refreshLabels() {
  const labels = JSON.parse(await serial(() => app.labels()));
  const isLabels = labels.length > 0;
  $('labels-fieldset').hidden = !isLabels;
  $('tf-fieldset').hidden = isLabels;
  // Composite only: the projections and isosurfaces of a label field are not defined.
  $('mode').disabled = isLabels;
  $('iso').disabled = isLabels;
  if (isLabels) $('mode').value = 'composite';
  const list = $('labels');
  list.replaceChildren();
  for (const l of labels) {
    const row = document.createElement('label');
    row.className = 'label-row';
    row.title = `${l.voxels} voxels`;
    const visible = document.createElement('input');
    visible.type = 'checkbox';
    visible.checked = l.visible;
    visible.dataset.label = String(l.value);
    visible.addEventListener('change', () =>
      setLabel(l.value, 'visible', visible.checked ? 'on' : 'off'));
    const colour = document.createElement('input');
    colour.type = 'color';
    colour.value = l.srgb;
    colour.dataset.label = String(l.value);
    colour.addEventListener('change', () => setLabel(l.value, 'color', colour.value));
    const opacity = document.createElement('input');
    opacity.type = 'number';
    opacity.min = '0';
    opacity.max = '1';
    opacity.step = '0.05';
    opacity.value = String(l.opacity);
    opacity.title = 'opacity per opacity unit distance';
    opacity.addEventListener('change', () => setLabel(l.value, 'opacity', opacity.value));
    const text = document.createElement('span');
    text.textContent = l.name === null ? String(l.value) : `${l.value} ${l.name}`;
    row.append(visible, colour, text, opacity);
    list.append(row);
  }
  await refreshLabelsCsv();
}

function setupLabels() {
  for (const [id, on] of [['labels-show', true], ['labels-hide', false]]) {
    $(id).addEventListener('click', async () => {
      for (const box of document.querySelectorAll('#labels input[type=checkbox]')) {
        if (box.checked === on) continue;
        box.checked = on;
        await setLabel(Number(box.dataset.label), 'visible', on ? 'on' : 'off');
      }
    });
  }
}

// --- transfer-function editor: the histogram (log counts) and the opacity of each point ---
let tf = null;
let histogram = null;
let dragging = -1;

async function refreshTf() {
  tf = JSON.parse(await serial(() => app.transfer_function()));
  histogram = await serial(() => app.histogram(160));
  drawTf();
}

function tfX(value, w) {
  const lo = histogram[histogram.length - 2];
  const hi = histogram[histogram.length - 1];
  return hi > lo ? ((value - lo) / (hi - lo)) * w : 0;
}

function drawTf() {
  const c = $('tf');
  const g = c.getContext('2d');
  const w = c.width;
  const h = c.height;
  g.clearRect(0, 0, w, h);
  const bins = histogram.length - 2;
  const top = Math.log1p(Math.max(...histogram.slice(0, bins)));
  g.fillStyle = '#555';
  for (let i = 0; i < bins; i++) {
    const bh = top > 0 ? (Math.log1p(histogram[i]) / top) * h : 0;
    g.fillRect((i / bins) * w, h - bh, w / bins + 0.5, bh);
  }
  g.strokeStyle = '#fff';
  g.beginPath();
  tf.points.forEach((p, i) => {
    const x = tfX(p[0], w);
    const y = h - p[4] * h;
    if (i === 0) g.moveTo(x, y); else g.lineTo(x, y);
  });
  g.stroke();
  tf.points.forEach((p) => {
    const [r, gg, b] = p.slice(1, 4).map((v) => Math.round(Math.min(1, v) * 255));
    g.fillStyle = `rgb(${r},${gg},${b})`;
    g.beginPath();
    g.arc(tfX(p[0], w), h - p[4] * h, 4, 0, 2 * Math.PI);
    g.fill();
    g.stroke();
  });
}

function tfPointer(e) {
  const c = $('tf');
  const r = c.getBoundingClientRect();
  return [((e.clientX - r.left) / r.width) * c.width, ((e.clientY - r.top) / r.height) * c.height];
}

function tfValue(x, w) {
  const lo = histogram[histogram.length - 2];
  const hi = histogram[histogram.length - 1];
  return lo + (x / w) * (hi - lo);
}

/** The transfer function's colour and opacity at `value`, linear between its points. */
function tfAt(value) {
  const p = tf.points;
  if (value <= p[0][0]) return p[0].slice(1);
  for (let i = 1; i < p.length; i++) {
    if (value <= p[i][0]) {
      const t = (value - p[i - 1][0]) / (p[i][0] - p[i - 1][0]);
      return [1, 2, 3, 4].map((k) => p[i - 1][k] + t * (p[i][k] - p[i - 1][k]));
    }
  }
  return p[p.length - 1].slice(1);
}

function commitTf() {
  serial(() => app.set_transfer_function(JSON.stringify(tf))).then(changed, showError);
}

/** The point nearest x (within 12 px), or -1. */
function nearestPoint(x, w) {
  let best = -1;
  let bestD = 12;
  tf.points.forEach((p, i) => {
    const d = Math.abs(tfX(p[0], w) - x);
    if (d < bestD) { best = i; bestD = d; }
  });
  return best;
}

// Drag a point up or down (opacity); double-click adds a point there (the colour the function
// has at that value); shift-click or right-click removes one (two stay at least).
function setupTfEditor() {
  const c = $('tf');
  c.addEventListener('dblclick', (e) => {
    if (!tf) return;
    const [x, y] = tfPointer(e);
    const value = tfValue(x, c.width);
    const [r, g, b] = tfAt(value);
    const opacity = Math.min(1, Math.max(0, 1 - y / c.height));
    tf.points.push([value, r, g, b, opacity]);
    tf.points.sort((a, b2) => a[0] - b2[0]);
    drawTf();
    commitTf();
  });
  const remove = (e) => {
    if (!tf || tf.points.length <= 2) return false;
    const i = nearestPoint(tfPointer(e)[0], c.width);
    if (i < 0) return false;
    tf.points.splice(i, 1);
    drawTf();
    commitTf();
    return true;
  };
  c.addEventListener('contextmenu', (e) => { e.preventDefault(); remove(e); });
  c.addEventListener('pointerdown', (e) => {
    if (!tf || e.button !== 0) return;
    if (e.shiftKey) { remove(e); return; }
    dragging = nearestPoint(tfPointer(e)[0], c.width);
    if (dragging >= 0) c.setPointerCapture(e.pointerId);
  });
  c.addEventListener('pointermove', (e) => {
    if (dragging < 0) return;
    const [, y] = tfPointer(e);
    tf.points[dragging][4] = Math.min(1, Math.max(0, 1 - y / c.height));
    drawTf();
  });
  c.addEventListener('pointerup', () => {
    if (dragging < 0) return;
    dragging = -1;
    commitTf();
  });
}

// --- orbit (mouse and touch through pointer events), wheel and pinch zoom ---
function setupOrbit() {
  const canvas = $('canvas');
  const pointers = new Map();
  let pinch = 0;
  canvas.addEventListener('pointerdown', (e) => {
    canvas.setPointerCapture(e.pointerId);
    pointers.set(e.pointerId, [e.clientX, e.clientY]);
  });
  canvas.addEventListener('pointermove', (e) => {
    if (!pointers.has(e.pointerId)) return;
    const [px, py] = pointers.get(e.pointerId);
    pointers.set(e.pointerId, [e.clientX, e.clientY]);
    if (pointers.size === 2) {
      const [a, b] = [...pointers.values()];
      const d = Math.hypot(a[0] - b[0], a[1] - b[1]);
      if (pinch > 0) view.zoom = Math.min(20, Math.max(0.2, view.zoom * (d / pinch)));
      pinch = d;
    } else {
      view.azimuth -= (e.clientX - px) * 0.5;
      view.elevation = Math.min(90, Math.max(-90, view.elevation + (e.clientY - py) * 0.5));
    }
    changed();
  });
  const up = (e) => {
    pointers.delete(e.pointerId);
    if (pointers.size < 2) pinch = 0;
  };
  canvas.addEventListener('pointerup', up);
  canvas.addEventListener('pointercancel', up);
  canvas.addEventListener('wheel', (e) => {
    e.preventDefault();
    view.zoom = Math.min(20, Math.max(0.2, view.zoom * Math.exp(-e.deltaY * 0.001)));
    changed();
  }, { passive: false });
}

// --- loading a volume: progress while the file is read, a message for a bad one ---
async function loadFile(file) {
  const bar = $('progress');
  bar.hidden = false;
  bar.value = 0;
  const bytes = await new Promise((resolve, reject) => {
    const reader = new FileReader();
    reader.onprogress = (e) => { if (e.lengthComputable) bar.value = e.loaded / e.total; };
    reader.onload = () => resolve(new Uint8Array(reader.result));
    reader.onerror = () => reject(new Error(`${file.name}: cannot read the file`));
    reader.readAsArrayBuffer(file);
  });
  const before = $('summary').textContent;
  $('summary').textContent = `decoding ${file.name}…`;
  // Let the page paint before the (synchronous) decode.
  await new Promise((r) => setTimeout(r, 0));
  try {
    const summary = await serial(() => app.load_file(file.name, bytes));
    $('summary').textContent = summary;
    await refreshTf();
    await refreshLabels();
    await resetCropInputs();
    changed();
  } catch (e) {
    // The volume shown before stays, and so does its line.
    $('summary').textContent = before;
    showError(e);
  } finally {
    bar.hidden = true;
  }
}

async function loadPhantom() {
  const name = $('phantom').value;
  const n = parseInt($('phantom-size').value, 10);
  try {
    $('summary').textContent = await serial(() => app.load_phantom(name, n));
    await refreshTf();
    await refreshLabels();
    await resetCropInputs();
    changed();
  } catch (e) {
    showError(e);
  }
}

function setupControls() {
  $('phantom').addEventListener('change', loadPhantom);
  $('phantom-size').addEventListener('change', loadPhantom);
  $('file').addEventListener('change', (e) => { if (e.target.files[0]) loadFile(e.target.files[0]); });
  const drop = document.body;
  drop.addEventListener('dragover', (e) => { e.preventDefault(); $('drop').classList.add('over'); });
  drop.addEventListener('dragleave', () => $('drop').classList.remove('over'));
  drop.addEventListener('drop', (e) => {
    e.preventDefault();
    $('drop').classList.remove('over');
    if (e.dataTransfer.files[0]) loadFile(e.dataTransfer.files[0]);
  });
  document.querySelectorAll('input[name=method]').forEach((r) => r.addEventListener('change', changed));
  $('size').addEventListener('change', changed);
  $('step').addEventListener('input', () => {
    const v = stepVoxels();
    $('step-out').textContent = v < 1 ? v.toPrecision(3) : v.toFixed(2);
    setOption('step', String(v));
  });
  for (const id of ['interpolation', 'shading', 'skipping', 'early_termination']) {
    $(id).addEventListener('change', (e) => setOption(id, e.target.checked ? 'on' : 'off'));
  }
  $('iso').addEventListener('input', (e) => {
    $('iso-out').textContent = Number(e.target.value).toFixed(2);
    setOption('iso', e.target.value);
  });
  for (const id of ['opacity_correction', 'classification', 'projection', 'mode']) {
    $(id).addEventListener('change', (e) => setOption(id, e.target.value));
  }
  // A view is exact, as on the command line: the orbit restarts from it (auto: 30, 20).
  $('view').addEventListener('change', async (e) => {
    const auto = e.target.value === 'auto';
    view.azimuth = auto ? 30 : 0;
    view.elevation = auto ? 20 : 0;
    await setOption('view', e.target.value);
  });
  $('preset').addEventListener('change', async (e) => {
    await setOption('preset', e.target.value);
    await refreshTf();
  });
  $('ref-step').addEventListener('change', () => { compareDue = true; pump(); });
  $('aim').addEventListener('change', setAim);
  $('aim-db').addEventListener('input', () => {
    const db = parseFloat($('aim-db').value);
    $('aim-db-out').textContent = `${db} dB`;
    $('aim-rmse-out').textContent = Math.pow(10, -db / 20).toExponential(1);
  });
  $('aim-db').addEventListener('change', setAim);
  $('compare-now').addEventListener('click', () => serial(compare).catch(showError));
}

async function main() {
  await init();
  app = await App.create();
  $('adapter').textContent = app.adapter();
  loadCostModel();
  $('summary').textContent = app.summary();
  setupControls();
  setupClip();
  setupOrbit();
  setupTfEditor();
  setupLabels();
  await refreshTf();
  await refreshLabels();
  await resetCropInputs();
  changed();
}

// What the browser test drives (web/test/browser_test.mjs), through the same queue.
window.volslice = {
  ready: main().catch((e) => { showError(e); throw e; }),
  view,
  serial,
  app: () => app,
  renderFrame: () => serial(renderFrame),
  compare: () => serial(compare),
  choose: () => serial(choose),
  loadCostModel: () => loadCostModel(),
  idle: async () => {
    while (pumping) await new Promise((r) => setTimeout(r, 20));
    await queue;
  },
};
