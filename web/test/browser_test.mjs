// The page in a real browser: headless Chromium on SwiftShader's WebGPU, driven through a
// scripted session, checked against the native command line on this machine's GPU driver.
//
// `node web/test/browser_test.mjs` after web/build.sh and `cargo build --release --bin volslice
// --example image_diff` (web/test/run.sh does all of it). Writes web/test/out/: the page's
// frames (.f32), the native ones (.exr), a screenshot (page.png) and results.json; exits
// non-zero when a check fails.
//
// Checks:
// - the page starts with no console error (a bad file's message is the page's, not the
//   console's);
// - each GPU method's frame of the same scene as `volslice render` (CT phantom 64^3, 256x256,
//   and the Marschner-Lobb phantom at 32^3 picked in the page's selects;
//   the command line's defaults, three views: orthographic on each side of the axis-aligned
//   stack switch, and perspective)
//   matches the native frame within IMAGE_BOUND per channel (max abs, linear premultiplied
//   RGBA; PERSPECTIVE_BOUND under perspective); so do the View and Mode selects, the Clip
//   fieldset's clipping plane, crop and both (against --clip and --crop, the flags the page
//   shows) and a small anisotropic NRRD loaded through the file input;
// - a label map: a 3D Slicer .seg.nrrd loaded through the file input is listed with its
//   segments' names and matches `volslice render` on the same file (both take it for a label
//   map by --labels auto); unchecking a label changes the frame, and so does a colour input,
//   each matching the command line given the table the page offers (--labels-table, the flag
//   the page shows); the label-map phantom picked in the page matches the command line's;
// - the comparison view's RMSE per method agrees with `volslice compare` (same scene, 160x160,
//   the reference at the methods' step) within COMPARE_BOUND;
// - the quality target: aiming at 40 dB chooses (calibrating the ray caster on this device
//   first) and draws the frame at the choice, which equals `volslice render` with the chosen
//   options and whose true RMSE (--measure-error) is within [target / 4, target]; a move
//   relaxes it; the cost model is cached in localStorage, another adapter's refused;
// - orbiting by dragging the canvas changes the frame, the canvas shows the measured frame,
//   and a bad file shows a message that names it;
// - with WebGPU off, the page falls back to WebGL2 and each method's frame matches the
//   command line's on GL within IMAGE_BOUND.
import { execFileSync } from 'node:child_process';
import { mkdirSync, writeFileSync, readFileSync } from 'node:fs';
import { join } from 'node:path';
import { fileURLToPath } from 'node:url';
import { serve } from '../serve.mjs';

const here = fileURLToPath(new URL('.', import.meta.url));
const repo = join(here, '..', '..');
const out = join(here, 'out');
mkdirSync(out, { recursive: true });
const { chromium } = await import(join(here, 'node_modules', 'playwright-core', 'index.mjs'));
const target = process.env.CARGO_TARGET_DIR || join(repo, 'target');
const volslice = process.env.VOLSLICE_BIN || join(target, 'release', 'volslice');
const imageDiff = join(target, 'release', 'examples', 'image_diff');
const chromiumPath = process.env.CHROMIUM || '/usr/bin/chromium';

// SwiftShader (the browser's CPU Vulkan) against lavapipe or llvmpipe (the command line's):
// the same WGSL and the same f32 arithmetic on two devices, so frames agree within f32
// rounding (measured: at most 4.8e-7 per channel; the bricking issue's 1e-5 for "equal
// within f32 rounding"). Every sample position comes from the pixel's own ray, never from
// vertices the rasteriser snaps (which moved axis-aligned samples by up to 1/32 pixel on
// SwiftShader, 2e-2 per channel, before fs_slice computed its point per pixel). A wrong option,
// transfer function or camera mapping moves pixels by 1e-2 and more.
const IMAGE_BOUND = 1e-5;
// Under perspective each pixel's ray direction is normalised, and WGSL lets `normalize` and
// `inverseSqrt` err by a few ulps, differently per device: a direction off by ~1e-7 moves a
// sample 100 voxels down the ray by ~1e-5 voxel. Measured: 2.3e-5 (ray caster), 1.9e-5
// (view-aligned); axis-aligned slices, whose points come from a projective map without a
// square root, 4.2e-7.
const PERSPECTIVE_BOUND = 1e-4;
// The comparison's RMSEs come from such frames: two RMSEs of errors that differ by at most d
// per pixel differ by at most d (the triangle inequality of the RMS), so the same bound holds.
const COMPARE_BOUND = IMAGE_BOUND;

// Frames compared with the command line, n x n.
const SIZE = 256;
const n = SIZE;
const failures = [];
const results = { images: [], compare: [], console: [] };
function check(ok, what) {
  console.log(`${ok ? 'ok  ' : 'FAIL'} ${what}`);
  if (!ok) failures.push(what);
}

function run(cmd, args) {
  return execFileSync(cmd, args, { encoding: 'utf8', stdio: ['ignore', 'pipe', 'pipe'] });
}

function diff(a, b, size) {
  return JSON.parse(run(imageDiff, [a, b, size]));
}

/** A small anisotropic u16 NRRD (a ball with a ramp), attached raw data, little-endian. */
function writeNrrd(path) {
  const [x, y, z] = [40, 32, 24];
  const data = new Uint16Array(x * y * z);
  for (let k = 0; k < z; k++) {
    for (let j = 0; j < y; j++) {
      for (let i = 0; i < x; i++) {
        const dx = (i - x / 2) / (x / 2);
        const dy = (j - y / 2) / (y / 2);
        const dz = (k - z / 2) / (z / 2);
        const r = Math.sqrt(dx * dx + dy * dy + dz * dz);
        data[i + x * (j + y * k)] = Math.round(Math.max(0, 1 - r) * 3000 + i * 10);
      }
    }
  }
  const header = 'NRRD0004\ntype: ushort\ndimension: 3\n' +
    `sizes: ${x} ${y} ${z}\nspacings: 1 1.25 2\nendian: little\nencoding: raw\n\n`;
  writeFileSync(path, Buffer.concat([Buffer.from(header), Buffer.from(data.buffer)]));
}

/** Two touching blocks of labels 4 and 7 in a 24^3 u8 volume (background 0), as a 3D Slicer
 * segmentation: its header names the two segments and their colours. */
function writeSegNrrd(path) {
  const n = 24;
  const data = new Uint8Array(n * n * n);
  const inside = (c) => c >= 4 && c < 20;
  for (let k = 0; k < n; k++) {
    for (let j = 0; j < n; j++) {
      for (let i = 0; i < n; i++) {
        if (inside(i) && inside(k) && inside(j)) data[i + n * (j + n * k)] = j < 12 ? 4 : 7;
      }
    }
  }
  const header = 'NRRD0004\ntype: uchar\ndimension: 3\n' +
    `sizes: ${n} ${n} ${n}\nspacings: 1 1 1\nencoding: raw\n` +
    'Segment0_ID:=Segment_1\nSegment0_LabelValue:=4\nSegment0_Layer:=0\nSegment0_Name:=liver\n' +
    'Segment0_Color:=0.9 0.4 0.2\n' +
    'Segment1_ID:=Segment_2\nSegment1_LabelValue:=7\nSegment1_Layer:=0\nSegment1_Name:=kidney\n' +
    'Segment1_Color:=0.3 0.5 0.95\n\n';
  writeFileSync(path, Buffer.concat([Buffer.from(header), Buffer.from(data.buffer)]));
}

/** Each method's frame time at 512x512 (the default view): median of 5 after a warm-up,
 * submit to pixels read back. */
async function frameTimes(page, where) {
  const medians = {};
  for (const m of ['raycast', 'axis', 'view']) {
    const times = await page.evaluate(async (method) => {
      const v = window.volslice;
      const app = v.app();
      const t = [];
      await v.serial(async () => {
        app.set_camera(30, 20, 1);
        await app.render(method, 512, 512);
        for (let i = 0; i < 5; i++) t.push(JSON.parse(await app.render(method, 512, 512)).millis);
      });
      return t;
    }, m);
    times.sort((a, b) => a - b);
    medians[m] = times[2];
    console.log(`     ${m} at 512x512 ${where}: median ${times[2].toFixed(1)} ms`);
  }
  return medians;
}

const server = await serve(0);
const port = server.address().port;
const browser = await chromium.launch({
  executablePath: chromiumPath,
  args: ['--headless=new', '--enable-unsafe-webgpu', '--use-webgpu-adapter=swiftshader',
    '--enable-features=Vulkan', '--use-vulkan=swiftshader', '--no-sandbox'],
});
let exitCode = 1;
try {
  const page = await browser.newPage({ viewport: { width: 1280, height: 1500 } });
  page.on('console', (m) => {
    results.console.push(`${m.type()}: ${m.text()}`);
    if (m.type() === 'error') failures.push(`console error: ${m.text()}`);
  });
  page.on('pageerror', (e) => failures.push(`page error: ${e.message}`));
  await page.goto(`http://127.0.0.1:${port}/`);
  await page.evaluate(() => window.volslice.ready);
  await page.evaluate(() => window.volslice.idle());
  results.adapter = await page.textContent('#adapter');
  console.log(`adapter: ${results.adapter}`);
  check(/BrowserWebGpu/.test(results.adapter), 'the page runs on WebGPU');

  // Frames of fixed scenes, read back as f32, against the command line's.
  async function frame(method, azimuth, elevation, n) {
    await page.check(`input[name=method][value=${method}]`);
    await page.evaluate(() => window.volslice.idle());
    return page.evaluate(async ([m, az, el, size]) => {
      const v = window.volslice;
      const app = v.app();
      v.view.azimuth = az;
      v.view.elevation = el;
      v.view.zoom = 1;
      await v.serial(async () => {
        app.set_camera(az, el, 1);
        await app.render(m, size, size);
      });
      return Array.from(await v.serial(() => app.image_f32()));
    }, [method, azimuth, elevation, n]);
  }

  for (const [az, el, projection] of [[30, 20, 'ortho'], [60, -15, 'ortho'], [30, 20, 'perspective']]) {
    await page.selectOption('#projection', projection);
    for (const m of ['raycast', 'axis', 'view']) {
      const pixels = await frame(m, az, el, n);
      const name = `ct64_${m}_az${az}_el${el}_${projection}`;
      writeFileSync(join(out, `browser_${name}.f32`), Buffer.from(new Float32Array(pixels).buffer));
      run(volslice, ['render', '--phantom', 'ct', '--phantom-size', '64', '--method', m,
        '--size', `${n}x${n}`, '--azimuth', String(az), '--elevation', String(el),
        '--projection', projection, '--out', join(out, `native_${name}.exr`)]);
      const d = diff(join(out, `native_${name}.exr`), join(out, `browser_${name}.f32`), `${n}x${n}`);
      results.images.push({ name, ...d });
      const bound = projection === 'perspective' ? PERSPECTIVE_BOUND : IMAGE_BOUND;
      check(d.max_abs_color <= bound && d.max_abs_alpha <= bound,
        `${name}: browser vs native max |d| colour ${d.max_abs_color.toExponential(2)}, ` +
        `alpha ${d.max_abs_alpha.toExponential(2)} (bound ${bound})`);
    }
  }

  await page.selectOption('#projection', 'ortho');

  // The View select and the Mode select (with the isosurface value at the middle of the CT
  // phantom's range, -1000..2000 HU), each against the command line's flags.
  const selects = [
    ['view_anterior', { '#view': 'anterior', '#mode': 'composite' }, ['--view', 'anterior'], 10, 5],
    ['mode_mip', { '#view': 'auto', '#mode': 'mip' }, ['--mode', 'mip'], 30, 20],
    ['mode_average', { '#view': 'auto', '#mode': 'average' }, ['--mode', 'average'], 30, 20],
    ['mode_iso', { '#view': 'auto', '#mode': 'iso' }, ['--iso', '500'], 30, 20],
  ];
  for (const [label, choice, flags, az, el] of selects) {
    for (const [sel, value] of Object.entries(choice)) await page.selectOption(sel, value);
    for (const m of ['raycast', 'axis', 'view']) {
      const pixels = await frame(m, az, el, n);
      const name = `ct64_${m}_${label}`;
      writeFileSync(join(out, `browser_${name}.f32`), Buffer.from(new Float32Array(pixels).buffer));
      run(volslice, ['render', '--phantom', 'ct', '--phantom-size', '64', '--method', m,
        '--size', `${n}x${n}`, '--azimuth', String(az), '--elevation', String(el), ...flags,
        '--out', join(out, `native_${name}.exr`)]);
      const d = diff(join(out, `native_${name}.exr`), join(out, `browser_${name}.f32`), `${n}x${n}`);
      results.images.push({ name, ...d });
      check(d.max_abs_color <= IMAGE_BOUND && d.max_abs_alpha <= IMAGE_BOUND,
        `${name}: browser vs native max |d| colour ${d.max_abs_color.toExponential(2)}, ` +
        `alpha ${d.max_abs_alpha.toExponential(2)} (bound ${IMAGE_BOUND})`);
    }
  }
  await page.selectOption('#view', 'auto');
  await page.selectOption('#mode', 'composite');

  // The Clip fieldset: a clipping plane (oblique by the two angle sliders, flipped), a crop by
  // the range inputs, and both, each against `volslice render` with the flags the page shows
  // (--clip=NX,NY,NZ,D, --crop=X0:X1,Y0:Y1,Z0:Z1), within IMAGE_BOUND; each cut must also move
  // the native frame away from the uncut one (a plane or crop lost on both sides would pass).
  const pageFlags = async () => {
    await page.evaluate(() => window.volslice.idle());
    const flags = await page.evaluate(() => window.volslice.serial(() => window.volslice.app().flags()));
    await page.waitForFunction((f) =>
      document.getElementById('clip-flags').textContent === (f || '(no plane, no crop)'), flags);
    return flags;
  };
  const deg = Math.PI / 180;
  const oblique = [Math.cos(25 * deg) * Math.sin(40 * deg), Math.sin(25 * deg),
    Math.cos(25 * deg) * Math.cos(40 * deg)];
  const cuts = [
    ['clip_oblique_flip', async () => {
      await page.check('#clip');
      await page.selectOption('#clip-normal', 'oblique');
      await page.fill('#clip-azimuth', '40');
      await page.fill('#clip-elevation', '25');
      await page.fill('#clip-offset', '-0.2');
      await page.check('#clip-flip');
    }, (flags) => {
      // Flipped: the normal and the offset negated (-0.2 of the radius becomes +0.2).
      const m = /^--clip=([^,]+),([^,]+),([^,]+),([^,\s]+)$/.exec(flags);
      return m !== null && [1, 2, 3].every((i) => Math.abs(Number(m[i]) + oblique[i - 1]) < 1e-12) &&
        Number(m[4]) > 0;
    }],
    ['crop', async () => {
      await page.uncheck('#clip');
      await page.fill('#crop-x0', '8');
      await page.fill('#crop-x1', '56');
      await page.fill('#crop-z0', '16');
    }, (flags) => flags === '--crop=8:56,0:64,16:64'],
    ['clip_z_and_crop', async () => {
      await page.check('#clip');
      await page.uncheck('#clip-flip');
      await page.selectOption('#clip-normal', 'z');
      await page.fill('#clip-offset', '0.1');
    }, (flags) => /^--clip=0,0,1,[\d.e-]+ --crop=8:56,0:64,16:64$/.test(flags)],
  ];
  for (const [label, set, expected] of cuts) {
    await set();
    const flags = await pageFlags();
    check(expected(flags), `${label}: the page's flags "${flags}"`);
    for (const m of ['raycast', 'axis', 'view']) {
      const pixels = await frame(m, 30, 20, n);
      const name = `ct64_${m}_${label}`;
      writeFileSync(join(out, `browser_${name}.f32`), Buffer.from(new Float32Array(pixels).buffer));
      run(volslice, ['render', '--phantom', 'ct', '--phantom-size', '64', '--method', m,
        '--size', `${n}x${n}`, '--azimuth', '30', '--elevation', '20', ...flags.split(' '),
        '--out', join(out, `native_${name}.exr`)]);
      const d = diff(join(out, `native_${name}.exr`), join(out, `browser_${name}.f32`), `${n}x${n}`);
      const uncut = JSON.parse(run(imageDiff, [join(out, `native_${name}.exr`),
        join(out, `native_ct64_${m}_az30_el20_ortho.exr`)]));
      results.images.push({ name, flags, ...d, uncut_max_abs_color: uncut.max_abs_color });
      check(d.max_abs_color <= IMAGE_BOUND && d.max_abs_alpha <= IMAGE_BOUND &&
        uncut.max_abs_color > 1e-2,
        `${name}: browser vs native max |d| colour ${d.max_abs_color.toExponential(2)}, ` +
        `alpha ${d.max_abs_alpha.toExponential(2)} (bound ${IMAGE_BOUND}); against the uncut ` +
        `frame ${uncut.max_abs_color.toExponential(2)} (> 1e-2)`);
    }
  }
  await page.uncheck('#clip');
  await page.click('#crop-reset');
  check(await pageFlags() === '', 'the plane off and the crop reset leave no flags');

  // Frame times at 512x512 on SwiftShader: median of 5 after a warm-up, submit to readback.
  results.timings = await frameTimes(page, 'in the browser (WebGPU)');

  // Orbiting by mouse changes the frame.
  await page.check('input[name=method][value=raycast]');
  await page.evaluate(() => window.volslice.idle());
  const before = await page.evaluate(() => Array.from(window.volslice.app().display_rgba8()));
  const box = await page.locator('#canvas').boundingBox();
  await page.mouse.move(box.x + box.width / 2, box.y + box.height / 2);
  await page.mouse.down();
  await page.mouse.move(box.x + box.width / 2 + 60, box.y + box.height / 2 + 20, { steps: 5 });
  await page.mouse.up();
  await page.evaluate(() => window.volslice.idle());
  const after = await page.evaluate(() => Array.from(window.volslice.app().display_rgba8()));
  const moved = before.length === after.length && before.some((b, i) => b !== after[i]);
  check(moved, 'dragging the canvas orbits the camera (the frame changes)');
  // What the canvas shows is the frame that was read back and measured.
  const shown = await page.evaluate(() => {
    const c = document.getElementById('canvas');
    return Array.from(c.getContext('2d').getImageData(0, 0, c.width, c.height).data);
  });
  check(shown.length === after.length && shown.every((b, i) => b === after[i]),
    'the canvas holds the rendered frame (sRGB over black)');

  // The comparison view against `volslice compare` (reference at the methods' step).
  await page.selectOption('#ref-step', '0');
  const compared = await page.evaluate(async () => {
    const v = window.volslice;
    v.view.azimuth = 30;
    v.view.elevation = 20;
    v.view.zoom = 1;
    return v.compare();
  });
  run(volslice, ['compare', '--phantom', 'ct', '--phantom-size', '64', '--size', '160x160',
    '--repeats', '1', '--out', join(out, 'native_compare.png'),
    '--table', join(out, 'native_compare.json')]);
  const native = JSON.parse(readFileSync(join(out, 'native_compare.json'), 'utf8'));
  check(compared.rows.length === native.methods.length,
    `the comparison has ${compared.rows.length} rows, as compare's ${native.methods.length}`);
  compared.rows.forEach((row, i) => {
    const nat = native.methods[i];
    if (!nat) return;
    const d = Math.abs(row.rmse_color - nat.rmse_rgb);
    const ok = row.label === nat.label && d <= COMPARE_BOUND;
    results.compare.push({ label: row.label, browser: row.rmse_color, native: nat.rmse_rgb });
    check(ok, `compare "${row.label}": RMSE browser ${row.rmse_color.toExponential(4)}, ` +
      `native ${nat.rmse_rgb.toExponential(4)}, |d| ${d.toExponential(1)} (bound ${COMPARE_BOUND})`);
  });

  // The quality target (the Options' "aim at an error"): checked in the page, the pump
  // chooses for the view once it rests (calibrating the ray caster's cost-model lines on this
  // device first) and draws the frame at the choice. That frame must equal `volslice render`
  // with the chosen method, classification, step and termination (IMAGE_BOUND), and the
  // command line's --measure-error on that frame (against the f64 reference) must be at most
  // the target: the page's own measurement of the same image. A move relaxes the choice
  // (step x 2) until the view rests; the cost model is cached per adapter in localStorage.
  {
    await page.check('input[name=method][value=raycast]');
    await page.selectOption('#size', '256');
    await page.evaluate(() => {
      const v = window.volslice;
      v.view.azimuth = 30;
      v.view.elevation = 20;
      v.view.zoom = 1;
    });
    const t0 = Date.now();
    await page.check('#aim');
    // The pump: a frame at the page's step, the rest, the choice, the frame at it.
    await page.waitForFunction(() => /aimed:/.test(document.getElementById('frame').textContent),
      null, { timeout: 600000 });
    await page.evaluate(() => window.volslice.idle());
    const aimMs = Date.now() - t0;
    const status = await page.textContent('#aim-status');
    const frameText = await page.textContent('#frame');
    console.log(`     aim 40 dB in the page: ${status} (${(aimMs / 1000).toFixed(1)} s, calibration included); frame: ${frameText}`);
    results.aim = { status, frame: frameText, seconds: aimMs / 1000 };
    check(/estimated RMSE/.test(status) && /calibrated this method/.test(status),
      `the page's target chose, calibrating first: "${status}"`);
    const [stats, choice, pixels, model] = await page.evaluate(async () => {
      const v = window.volslice;
      return v.serial(async () => {
        const app = v.app();
        app.set_camera(30, 20, 1);
        const st = JSON.parse(await app.render('raycast', 256, 256));
        const key = 'volslice-cost-model:' + app.cost_model_key();
        return [st, JSON.parse(await app.choose('raycast', 256, 256)),
          Array.from(app.image_f32()), localStorage.getItem(key)];
      });
    });
    results.aim.choice = choice;
    const best = choice.candidates[choice.chosen];
    check(stats.aim && stats.aim.relaxed === false && best.method === 'raycast' &&
      choice.calibration_s === 0,
      `the frame takes the choice (${best.classification} at ${best.step_voxels.toFixed(4)} ` +
      `voxel, termination ${best.early_termination}); a second choice does not calibrate`);
    check(typeof model === 'string' && JSON.parse(model).lines.length === 2,
      'the page cached the cost model (two lines: the ray caster under both classifications)');
    const name = 'aim40_raycast';
    writeFileSync(join(out, `browser_${name}.f32`), Buffer.from(new Float32Array(pixels).buffer));
    run(volslice, ['render', '--phantom', 'ct', '--phantom-size', '64', '--method', 'raycast',
      '--size', '256x256', '--classification', best.classification,
      '--sample-distance', String(best.sample_distance),
      '--early-termination', String(best.early_termination), '--measure-error', 'on',
      '--stats', join(out, `native_${name}.json`), '--out', join(out, `native_${name}.exr`)]);
    const d = diff(join(out, `native_${name}.exr`), join(out, `browser_${name}.f32`), '256x256');
    results.images.push({ name, ...d });
    check(d.max_abs_color <= IMAGE_BOUND && d.max_abs_alpha <= IMAGE_BOUND,
      `${name}: the aimed frame vs native with the chosen options, max |d| colour ` +
      `${d.max_abs_color.toExponential(2)} (bound ${IMAGE_BOUND})`);
    const measured = JSON.parse(readFileSync(join(out, `native_${name}.json`), 'utf8')).measured_rmse;
    results.aim.measured_rmse = measured;
    check(measured <= choice.target_rmse && measured >= choice.target_rmse / 4,
      `the aimed frame's true RMSE ${measured.toExponential(2)} (against the f64 reference) is ` +
      `in [target / 4, target] = [${(choice.target_rmse / 4).toExponential(2)}, ` +
      `${choice.target_rmse.toExponential(2)}]; estimated ${choice.estimated_rmse.toExponential(2)}`);
    // A move relaxes the choice until the view rests and it is chosen again.
    const moved = await page.evaluate(async () => {
      const v = window.volslice;
      return v.serial(async () => {
        const app = v.app();
        app.set_camera(40, 20, 1);
        const st = JSON.parse(await app.render('raycast', 256, 256));
        const due = app.aim_due('raycast', 256, 256);
        app.set_camera(30, 20, 1);
        return [st, due];
      });
    });
    check(moved[0].aim.relaxed === true && moved[1] === true &&
      Math.abs(moved[0].aim.step_voxels - 2 * best.step_voxels) < 1e-9,
      `a moved view relaxes the choice (step ${moved[0].aim.step_voxels.toFixed(4)} voxel, ` +
      `about ${moved[0].aim.about_rmse.toExponential(2)}) and asks for a new one`);
    // The cache: the page's model is taken back; another adapter's, and a bad target, are refused by name.
    const refusals = await page.evaluate(async (json) => {
      const v = window.volslice;
      return v.serial(async () => {
        const app = v.app();
        const msg = (f) => { try { f(); return ''; } catch (e) { return e.message; } };
        const other = JSON.parse(json);
        other.key = 'another adapter';
        return [msg(() => app.set_cost_model(json)), msg(() => app.set_cost_model(JSON.stringify(other))),
          msg(() => app.set('aim', 'loud')), msg(() => app.set('aim', '300'))];
      });
    }, model);
    check(refusals[0] === '' && /not on this adapter/.test(refusals[1]) &&
      /aim: "loud"/.test(refusals[2]) && /target-psnr/.test(refusals[3]),
      `the cached model is taken back; refused: ${refusals.slice(1).map((r) => `"${r}"`).join(', ')}`);
    await page.uncheck('#aim');
    await page.selectOption('#size', '512');
    await page.evaluate(() => window.volslice.idle());
  }

  // Another phantom through the page's own selects, against the command line.
  await page.selectOption('#phantom-size', '32');
  await page.selectOption('#phantom', 'marschner-lobb');
  await page.waitForFunction(() =>
    /marschner-lobb phantom: 32x32x32/.test(document.getElementById('summary').textContent));
  for (const m of ['raycast', 'axis', 'view']) {
    const pixels = await frame(m, 30, 20, n);
    const name = `ml32_${m}`;
    writeFileSync(join(out, `browser_${name}.f32`), Buffer.from(new Float32Array(pixels).buffer));
    run(volslice, ['render', '--phantom', 'marschner-lobb', '--phantom-size', '32', '--method', m,
      '--size', `${n}x${n}`, '--out', join(out, `native_${name}.exr`)]);
    const d = diff(join(out, `native_${name}.exr`), join(out, `browser_${name}.f32`), `${n}x${n}`);
    results.images.push({ name, ...d });
    check(d.max_abs_color <= IMAGE_BOUND && d.max_abs_alpha <= IMAGE_BOUND,
      `${name} (picked in the page): browser vs native max |d| colour ` +
      `${d.max_abs_color.toExponential(2)} (bound ${IMAGE_BOUND})`);
  }

  // A small NRRD through the file input, against the command line on the same file.
  const nrrd = join(out, 'ball.nrrd');
  writeNrrd(nrrd);
  await page.setInputFiles('#file', nrrd);
  await page.waitForFunction(() => /ball\.nrrd: 40x32x24/.test(document.getElementById('summary').textContent));
  const ball = await frame('raycast', 30, 20, n);
  writeFileSync(join(out, 'browser_ball.f32'), Buffer.from(new Float32Array(ball).buffer));
  run(volslice, ['render', '--volume', nrrd, '--method', 'raycast', '--size', `${n}x${n}`,
    '--out', join(out, 'native_ball.exr')]);
  const db = diff(join(out, 'native_ball.exr'), join(out, 'browser_ball.f32'), `${n}x${n}`);
  results.images.push({ name: 'ball.nrrd raycast', ...db });
  check(db.max_abs_color <= IMAGE_BOUND && db.max_abs_alpha <= IMAGE_BOUND,
    `ball.nrrd: browser vs native max |d| colour ${db.max_abs_color.toExponential(2)} ` +
    `(bound ${IMAGE_BOUND})`);

  // The transfer-function editor: a double-click adds a point, a right-click removes it.
  const points = () => page.evaluate(async () => JSON.parse(
    await window.volslice.serial(() => window.volslice.app().transfer_function())).points.length);
  const tfBox = await page.locator('#tf').boundingBox();
  const count = await points();
  await page.mouse.dblclick(tfBox.x + tfBox.width * 0.37, tfBox.y + tfBox.height * 0.5);
  await page.evaluate(() => window.volslice.idle());
  const added = await points();
  await page.mouse.click(tfBox.x + tfBox.width * 0.37, tfBox.y + tfBox.height * 0.5,
    { button: 'right' });
  await page.evaluate(() => window.volslice.idle());
  const removed = await points();
  check(added === count + 1 && removed === count,
    `the editor adds a point by double-click and removes it by right-click (${count} -> ` +
    `${added} -> ${removed} points)`);

  // A bad file: a message on the page naming it, the last volume still shown.
  const bad = join(out, 'broken.nrrd');
  writeFileSync(bad, 'NRRD0004\ntype: ushort\ndimension: 3\nsizes: 40 32\n\n');
  await page.setInputFiles('#file', bad);
  await page.waitForFunction(() => !document.getElementById('error').hidden);
  const message = await page.textContent('#error');
  results.bad_file_message = message;
  check(/broken\.nrrd/.test(message), `a bad file names itself on the page: "${message}"`);
  const still = await page.textContent('#summary');
  check(/ball\.nrrd: 40x32x24/.test(still), `the volume before it stays shown: "${still}"`);

  // A label map: a .seg.nrrd through the file input, against the command line on the same
  // file (both take it for a label map, coloured by its header's segments).
  const seg = join(out, 'blocks.seg.nrrd');
  writeSegNrrd(seg);
  await page.setInputFiles('#file', seg);
  await page.waitForFunction(() =>
    /blocks\.seg\.nrrd: 24x24x24.*a label map of 2 labels/.test(document.getElementById('summary').textContent));
  await page.evaluate(() => window.volslice.idle());
  const listed = await page.evaluate(() => Array.from(
    document.querySelectorAll('#labels .label-row'), (r) => r.textContent.trim()));
  const tfHidden = await page.evaluate(() => document.getElementById('tf-fieldset').hidden);
  check(listed.length === 2 && /4 liver/.test(listed[0]) && /7 kidney/.test(listed[1]) && tfHidden,
    `the Labels list shows the segments (${JSON.stringify(listed)}), the scalar editor hidden (${tfHidden})`);
  check(await pageFlags() === '', 'a label map as loaded needs no flag (--labels auto)');
  const labelFrame = async (name, method, flags) => {
    const pixels = await frame(method, 30, 20, n);
    writeFileSync(join(out, `browser_${name}.f32`), Buffer.from(new Float32Array(pixels).buffer));
    run(volslice, ['render', '--volume', seg, '--method', method, '--size', `${n}x${n}`,
      ...flags, '--out', join(out, `native_${name}.exr`)]);
    const d = diff(join(out, `native_${name}.exr`), join(out, `browser_${name}.f32`), `${n}x${n}`);
    results.images.push({ name, flags, ...d });
    check(d.max_abs_color <= IMAGE_BOUND && d.max_abs_alpha <= IMAGE_BOUND,
      `${name}: browser vs native max |d| colour ${d.max_abs_color.toExponential(2)}, ` +
      `alpha ${d.max_abs_alpha.toExponential(2)} (bound ${IMAGE_BOUND})`);
  };
  for (const m of ['raycast', 'axis', 'view']) await labelFrame(`seg_${m}`, m, []);
  // The page's table as the file its flag names.
  const tableFlags = async (file) => {
    const flags = await pageFlags();
    const csv = await page.evaluate(() => window.volslice.serial(() => window.volslice.app().labels_csv()));
    writeFileSync(join(out, file), csv);
    check(flags === '--labels-table=labels.csv', `an edited table shows its flag: "${flags}"`);
    return [`--labels-table=${join(out, file)}`];
  };
  await page.uncheck('#labels input[type=checkbox][data-label="4"]');
  await labelFrame('seg_hidden_raycast', 'raycast', await tableFlags('labels_hidden.csv'));
  const hiddenVsAll = JSON.parse(run(imageDiff, [join(out, 'native_seg_hidden_raycast.exr'),
    join(out, 'native_seg_raycast.exr')]));
  check(hiddenVsAll.max_abs_color > 1e-2,
    `unchecking label 4 changes the frame (max |d| ${hiddenVsAll.max_abs_color.toExponential(2)} > 1e-2)`);
  await page.fill('#labels input[type=color][data-label="7"]', '#00ff00');
  await labelFrame('seg_green_raycast', 'raycast', await tableFlags('labels_green.csv'));
  const greenVsHidden = JSON.parse(run(imageDiff, [join(out, 'native_seg_green_raycast.exr'),
    join(out, 'native_seg_hidden_raycast.exr')]));
  check(greenVsHidden.max_abs_color > 1e-2,
    `a new colour for label 7 changes the frame (max |d| ${greenVsHidden.max_abs_color.toExponential(2)} > 1e-2)`);

  // The label-map phantom picked in the page: the default table on both sides.
  await page.selectOption('#phantom', 'label-map');
  await page.waitForFunction(() =>
    /label-map phantom: 32x30x12/.test(document.getElementById('summary').textContent));
  const lmSummary = await page.textContent('#summary');
  check(/a label map of \d+ labels/.test(lmSummary), `the label-map phantom is taken for one: "${lmSummary}"`);
  const lm = await frame('raycast', 30, 20, n);
  writeFileSync(join(out, 'browser_labelmap32_raycast.f32'), Buffer.from(new Float32Array(lm).buffer));
  run(volslice, ['render', '--phantom', 'label-map', '--phantom-size', '32', '--method', 'raycast',
    '--size', `${n}x${n}`, '--out', join(out, 'native_labelmap32_raycast.exr')]);
  const dl = diff(join(out, 'native_labelmap32_raycast.exr'), join(out, 'browser_labelmap32_raycast.f32'), `${n}x${n}`);
  results.images.push({ name: 'labelmap32_raycast', ...dl });
  check(dl.max_abs_color <= IMAGE_BOUND && dl.max_abs_alpha <= IMAGE_BOUND,
    `label-map phantom 32 (picked in the page): browser vs native max |d| colour ` +
    `${dl.max_abs_color.toExponential(2)} (bound ${IMAGE_BOUND})`);

  await page.screenshot({ path: join(out, 'page.png'), fullPage: true });
} catch (e) {
  failures.push(`the session failed: ${e.stack || e}`);
} finally {
  await browser.close();
}

// WebGL2, wgpu's fallback where the browser offers no WebGPU adapter: the same page on
// Chromium with WebGPU off (ANGLE on SwiftShader). WebGL2 there filters float32 textures (the
// volume stays R32Float, as on Vulkan; llvmpipe's GL holds it as R16Float, so the command line
// on Vulkan is the counterpart) but does not blend them, so the slicers composite in the shader.
// Axis-aligned slicing then checks its early termination per run of slices instead of per
// slice, which moves pixels within 1 - T of the full composite on both sides: it is compared
// with termination off on both, within PATHS_BOUND: the two paths sample the same points but
// round the running image in different places (tests/rendering/precision.rs bounds them by 5e-5 on the
// CT phantom; measured here 2.8e-5).
const PATHS_BOUND = 5e-5;
const gl = await chromium.launch({
  executablePath: chromiumPath,
  args: ['--headless=new', '--disable-features=WebGPU', '--use-angle=swiftshader',
    '--enable-unsafe-swiftshader', '--no-sandbox'],
});
try {
  const page = await gl.newPage();
  page.on('console', (m) => {
    results.console.push(`webgl2 ${m.type()}: ${m.text()}`);
    if (m.type() === 'error') failures.push(`webgl2 console error: ${m.text()}`);
  });
  page.on('pageerror', (e) => failures.push(`webgl2 page error: ${e.message}`));
  await page.goto(`http://127.0.0.1:${port}/`);
  await page.evaluate(() => window.volslice.ready);
  await page.evaluate(() => window.volslice.idle());
  results.webgl2_adapter = await page.textContent('#adapter');
  console.log(`webgl2 adapter: ${results.webgl2_adapter}`);
  check(/\(Gl, /.test(results.webgl2_adapter), 'without WebGPU the page runs on WebGL2');
  for (const [az, el] of [[30, 20], [60, -15]]) {
    for (const m of ['raycast', 'axis', 'view']) {
      const termination = m === 'axis' ? 'off' : 'on';
      const [stats, pixels] = await page.evaluate(async ([method, a, e, size, et]) => {
        const v = window.volslice;
        return v.serial(async () => {
          const app = v.app();
          app.set('early_termination', et);
          app.set_camera(a, e, 1);
          const st = JSON.parse(await app.render(method, size, size));
          return [st, Array.from(app.image_f32())];
        });
      }, [m, az, el, n, termination]);
      const name = `webgl2_ct64_${m}_az${az}_el${el}`;
      writeFileSync(join(out, `browser_${name}.f32`), Buffer.from(new Float32Array(pixels).buffer));
      run(volslice, ['render', '--phantom', 'ct', '--phantom-size', '64', '--method', m,
        '--size', `${n}x${n}`, '--azimuth', String(az), '--elevation', String(el),
        '--early-termination', termination === 'off' ? 'off' : 'auto',
        '--out', join(out, `native_${name}.exr`)]);
      const d = diff(join(out, `native_${name}.exr`), join(out, `browser_${name}.f32`), `${n}x${n}`);
      results.images.push({ name, format: stats.format, ...d });
      const bound = m === 'axis' ? PATHS_BOUND : IMAGE_BOUND;
      check(d.max_abs_color <= bound && d.max_abs_alpha <= bound,
        `${name} (${stats.format}, termination ${termination}): WebGL2 vs native max |d| colour ` +
        `${d.max_abs_color.toExponential(2)}, alpha ${d.max_abs_alpha.toExponential(2)} ` +
        `(bound ${bound})`);
    }
  }
  await page.evaluate(() => window.volslice.serial(() => window.volslice.app().set('early_termination', 'on')));
  results.webgl2_timings = await frameTimes(page, 'on WebGL2');
} catch (e) {
  failures.push(`the WebGL2 session failed: ${e.stack || e}`);
} finally {
  await gl.close();
  server.close();
}
exitCode = failures.length === 0 ? 0 : 1;
results.failures = failures;
writeFileSync(join(out, 'results.json'), JSON.stringify(results, null, 2));
if (failures.length) {
  console.log(`browser test: ${failures.length} failure(s):\n  ${failures.join('\n  ')}`);
} else {
  console.log('browser test: all checks passed; screenshot in web/test/out/page.png');
}
process.exit(failures.length ? 1 : exitCode);
