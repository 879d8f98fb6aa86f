// fbtf view: loads one .fbtf file from the server that serves this page, level by level (or a
// factorized file component by component), and renders it with btf.glsl. No external code.
'use strict';

const LIN = 4096; // width of the linear data textures (btf.glsl LIN)
const RAD = Math.PI / 180;

const state = {
  view: [30, 0], light: [30, 120], shape: 'plane', texel: null, tiles: 2, zoom: 1,
  size: 512, budget: 256, // MB of reflectance the page may hold on the GPU
};

const app = {
  meta: null, gl: null, prog: null, uni: {}, tex: {}, loaded: null, // loaded: the level drawn
  firstPicture: null, status: [], done: false, error: null,
};

let resolveReady;
window.fbtfView = {
  ready: new Promise((r) => { resolveReady = r; }),
  state, app,
  pixels: () => readPixels(),
  probe: (points) => probe(points),
  pickAt: (px, py) => pick(px, py),
};

function log(msg) {
  app.status.push(msg);
  const el = document.getElementById('status');
  if (el) el.textContent = app.status.slice(-6).join('\n');
}

function fail(msg) {
  app.error = msg;
  const el = document.getElementById('error');
  el.textContent = msg;
  el.hidden = false;
  finish();
}

function finish() {
  app.done = true;
  document.body.dataset.done = '1';
  resolveReady({ error: app.error, firstPicture: app.firstPicture, level: app.loaded && app.loaded.level });
}

// --- URL state ------------------------------------------------------------------------------
function parsePair(s) {
  if (!s) return null;
  const p = s.split(',').map(Number);
  return p.length === 2 && p.every(Number.isFinite) ? p : null;
}

function readUrl() {
  const q = new URLSearchParams(location.search);
  state.view = parsePair(q.get('view')) || state.view;
  state.light = parsePair(q.get('light')) || state.light;
  if (q.get('shape') === 'sphere' || q.get('shape') === 'plane') state.shape = q.get('shape');
  state.texel = parsePair(q.get('texel'));
  const num = (k, lo, hi) => {
    const v = Number(q.get(k));
    return q.has(k) && Number.isFinite(v) && v >= lo && v <= hi ? v : null;
  };
  state.tiles = num('tiles', 0.01, 1000) || state.tiles;
  state.size = Math.round(num('size', 16, 4096) || state.size);
  state.budget = num('budget', 1, 4096) || state.budget;
  state.zoom = num('zoom', 0.1, 100) || state.zoom;
  state.view[0] = Math.min(90, Math.max(0, state.view[0]));
  state.light[0] = Math.min(90, Math.max(0, state.light[0]));
}

function writeUrl() {
  const f = (p) => `${+p[0].toFixed(2)},${+p[1].toFixed(2)}`;
  const q = new URLSearchParams(location.search);
  q.set('view', f(state.view));
  q.set('light', f(state.light));
  q.set('shape', state.shape);
  if (state.texel) q.set('texel', state.texel.join(','));
  if (state.tiles !== 2) q.set('tiles', state.tiles);
  if (state.zoom !== 1) q.set('zoom', state.zoom);
  history.replaceState(null, '', `?${q.toString().replace(/%2C/g, ',')}`);
}

// --- fetching ---------------------------------------------------------------------------------
// A GET whose answer must come within 30 s (asked up to 3 times: a lost request never stalls
// the page); `kind` is 'json', 'text' or raw bytes.
async function get(url, kind) {
  for (let attempt = 1; ; attempt++) {
    const ctl = new AbortController();
    const timer = setTimeout(() => ctl.abort(), 30000);
    try {
      const r = await fetch(url, { signal: ctl.signal });
      if (!r.ok) {
        let msg = `${url}: HTTP ${r.status}`;
        try { msg = `${url}: ${(await r.json()).error}`; } catch (_) { /* not JSON */ }
        throw new Error(msg);
      }
      if (kind === 'json') return await r.json();
      if (kind === 'text') return await r.text();
      return await r.arrayBuffer();
    } catch (e) {
      if (e.name !== 'AbortError' || attempt >= 3) throw e;
      log(`${url}: no answer in 30 s, asking again`);
    } finally {
      clearTimeout(timer);
    }
  }
}

// Runs `jobs` (functions returning promises) with at most `n` in flight.
async function pool(jobs, n) {
  let next = 0;
  const run = async () => {
    while (next < jobs.length) {
      const k = next++;
      await jobs[k]();
    }
  };
  await Promise.all(Array.from({ length: Math.min(n, jobs.length) }, run));
}

// --- GL setup ---------------------------------------------------------------------------------
const VERT = `#version 300 es
void main() { vec2 p = vec2(float((gl_VertexID << 1) & 2), float(gl_VertexID & 2));
  gl_Position = vec4(p * 2.0 - 1.0, 0.0, 1.0); }`;

function compile(gl, type, src) {
  const s = gl.createShader(type);
  gl.shaderSource(s, src);
  gl.compileShader(s);
  if (!gl.getShaderParameter(s, gl.COMPILE_STATUS)) throw new Error(`shader: ${gl.getShaderInfoLog(s)}`);
  return s;
}

function linTexture(gl, unit, data, internal, format, type, comps) {
  const n = data.length / comps;
  const rows = Math.max(1, Math.ceil(n / LIN));
  const padded = new data.constructor(rows * LIN * comps);
  padded.set(data);
  const t = gl.createTexture();
  gl.activeTexture(gl.TEXTURE0 + unit);
  gl.bindTexture(gl.TEXTURE_2D, t);
  gl.texImage2D(gl.TEXTURE_2D, 0, internal, LIN, rows, 0, format, type, padded);
  nearest(gl, gl.TEXTURE_2D);
  return t;
}

function nearest(gl, target) {
  gl.texParameteri(target, gl.TEXTURE_MIN_FILTER, gl.NEAREST);
  gl.texParameteri(target, gl.TEXTURE_MAG_FILTER, gl.NEAREST);
  gl.texParameteri(target, gl.TEXTURE_WRAP_S, gl.CLAMP_TO_EDGE);
  gl.texParameteri(target, gl.TEXTURE_WRAP_T, gl.CLAMP_TO_EDGE);
}

const UNITS = {
  u_lut: 0, u_meshf: 1, u_meshi: 2, u_vref: 3, u_voff: 4, u_refl: 5, u_fang: 6, u_fspat: 7, u_fvis: 8,
};
const PROBE_UNIT = 15; // the probe's render target (never sampled)

async function setupGl() {
  const canvas = document.getElementById('canvas');
  canvas.width = state.size;
  canvas.height = state.size;
  const gl = canvas.getContext('webgl2', { preserveDrawingBuffer: true, antialias: false });
  if (!gl) throw new Error('this browser has no WebGL2');
  app.gl = gl;
  const src = await get('/btf.glsl', 'text');
  const p = gl.createProgram();
  gl.attachShader(p, compile(gl, gl.VERTEX_SHADER, VERT));
  gl.attachShader(p, compile(gl, gl.FRAGMENT_SHADER, src));
  gl.linkProgram(p);
  if (!gl.getProgramParameter(p, gl.LINK_STATUS)) throw new Error(`link: ${gl.getProgramInfoLog(p)}`);
  app.prog = p;
  gl.useProgram(p);
  const n = gl.getProgramParameter(p, gl.ACTIVE_UNIFORMS);
  for (let k = 0; k < n; k++) {
    const name = gl.getActiveUniform(p, k).name.replace(/\[0\]$/, '');
    app.uni[name] = gl.getUniformLocation(p, name);
  }
  for (const [name, unit] of Object.entries(UNITS)) if (app.uni[name]) gl.uniform1i(app.uni[name], unit);
  gl.pixelStorei(gl.UNPACK_ALIGNMENT, 1);
  // sRGB codes to linear: fbtf::colour::srgb8_table (f64 formula rounded to f32)
  const lut = new Float32Array(256);
  for (let k = 0; k < 256; k++) {
    const s = k / 255;
    lut[k] = s <= 0.04045 ? s / 12.92 : Math.pow((s + 0.055) / 1.055, 2.4);
  }
  gl.activeTexture(gl.TEXTURE0 + UNITS.u_lut);
  app.tex.lut = gl.createTexture();
  gl.bindTexture(gl.TEXTURE_2D, app.tex.lut);
  gl.texImage2D(gl.TEXTURE_2D, 0, gl.R32F, 256, 1, 0, gl.RED, gl.FLOAT, lut);
  nearest(gl, gl.TEXTURE_2D);
  // every sampler gets a texture of the right kind, even those this file does not use
  const dummyArray = (unit, internal, format, type, data) => {
    gl.activeTexture(gl.TEXTURE0 + unit);
    const t = gl.createTexture();
    gl.bindTexture(gl.TEXTURE_2D_ARRAY, t);
    gl.texImage3D(gl.TEXTURE_2D_ARRAY, 0, internal, 1, 1, 1, 0, format, type, data);
    nearest(gl, gl.TEXTURE_2D_ARRAY);
  };
  dummyArray(UNITS.u_refl, gl.RGB8, gl.RGB, gl.UNSIGNED_BYTE, new Uint8Array(3));
  dummyArray(UNITS.u_fspat, gl.R16F, gl.RED, gl.HALF_FLOAT, new Uint16Array(1));
  dummyArray(UNITS.u_fvis, gl.R8, gl.RED, gl.UNSIGNED_BYTE, new Uint8Array([255]));
  linTexture(gl, UNITS.u_fang, new Uint16Array(1), gl.R16F, gl.RED, gl.HALF_FLOAT, 1);
}

function setMeshes(meta) {
  const gl = app.gl;
  const vm = meta.view_mesh;
  const lm = meta.light_mesh;
  const pts = new Float32Array([...vm.points.flat(), ...lm.points.flat()]);
  linTexture(gl, UNITS.u_meshf, pts, gl.RG32F, gl.RG, gl.FLOAT, 2);
  const ints = [];
  const bases = (m, pointBase) => {
    const b = [pointBase, ints.length];
    ints.push(...m.triangles.flat());
    b.push(ints.length);
    ints.push(...m.cell_start);
    b.push(ints.length);
    ints.push(...m.cell_list);
    return b;
  };
  const vb = bases(vm, 0);
  const lb = bases(lm, vm.points.length);
  linTexture(gl, UNITS.u_meshi, new Int32Array(ints), gl.R32I, gl.RED_INTEGER, gl.INT, 1);
  gl.uniform4i(app.uni.u_vmesh, ...vb);
  gl.uniform4i(app.uni.u_lmesh, ...lb);
  gl.uniform2i(app.uni.u_vcount, vm.triangles.length, vm.points.length);
  gl.uniform2i(app.uni.u_lcount, lm.triangles.length, lm.points.length);
}

// --- loading ------------------------------------------------------------------------------------
// The VDIM of a level (spec 9.3): R and every view's offsets; R = texel centres, Δ = 0 without.
async function loadVdim(lv) {
  const gl = app.gl;
  const [w, h, nv] = [lv.width, lv.height, app.meta.views.length];
  let ref;
  if (lv.vdim) {
    ref = new Float32Array(await get(`/api/level/${lv.level}/vdim_ref`));
  } else {
    ref = new Float32Array(w * h * 2);
    for (let j = 0; j < h; j++) for (let i = 0; i < w; i++) {
      ref[(j * w + i) * 2] = (i + 0.5) / w;
      ref[(j * w + i) * 2 + 1] = (j + 0.5) / h;
    }
  }
  const offs = [];
  if (lv.vdim) {
    await pool(app.meta.views.map((_, v) => async () => {
      offs[v] = new Float32Array(await get(`/api/level/${lv.level}/vdim_offset/${v}`));
    }), 6);
  }
  const tref = gl.createTexture();
  gl.activeTexture(gl.TEXTURE0 + UNITS.u_vref);
  gl.bindTexture(gl.TEXTURE_2D, tref);
  gl.texImage2D(gl.TEXTURE_2D, 0, gl.RG32F, w, h, 0, gl.RG, gl.FLOAT, ref);
  nearest(gl, gl.TEXTURE_2D);
  const toff = gl.createTexture();
  gl.activeTexture(gl.TEXTURE0 + UNITS.u_voff);
  gl.bindTexture(gl.TEXTURE_2D_ARRAY, toff);
  gl.texImage3D(gl.TEXTURE_2D_ARRAY, 0, gl.RG32F, w, h, nv, 0, gl.RG, gl.FLOAT, null);
  nearest(gl, gl.TEXTURE_2D_ARRAY);
  const zero = new Float32Array(w * h * 2);
  for (let v = 0; v < nv; v++) {
    gl.texSubImage3D(gl.TEXTURE_2D_ARRAY, 0, 0, 0, v, w, h, 1, gl.RG, gl.FLOAT, offs[v] || zero);
  }
  return { ref, offs, tref, toff };
}

// Binds the level being drawn (textures and uniforms): a level still loading never shows.
function applyLoaded() {
  const gl = app.gl;
  const L = app.loaded;
  const bind = (unit, target, t) => { gl.activeTexture(gl.TEXTURE0 + unit); gl.bindTexture(target, t); };
  bind(UNITS.u_vref, gl.TEXTURE_2D, L.vdim.tref);
  bind(UNITS.u_voff, gl.TEXTURE_2D_ARRAY, L.vdim.toff);
  if (L.refl) bind(UNITS.u_refl, gl.TEXTURE_2D_ARRAY, L.refl);
  if (L.fspat) bind(UNITS.u_fspat, gl.TEXTURE_2D_ARRAY, L.fspat);
  if (L.fang) bind(UNITS.u_fang, gl.TEXTURE_2D, L.fang);
  if (L.fvis) bind(UNITS.u_fvis, gl.TEXTURE_2D_ARRAY, L.fvis);
  gl.uniform1i(app.uni.u_vis, L.fvis ? 1 : 0);
  gl.uniform1i(app.uni.u_vis_per, L.visPer || 1);
  gl.uniform1i(app.uni.u_format, L.format);
  if (L.rows) gl.uniform1i(app.uni.u_atlas_rows, L.rows);
  if (L.components) gl.uniform3i(app.uni.u_fcomp, ...L.components);
  gl.uniform2i(app.uni.u_ref_size, L.width, L.height);
  gl.uniform2i(app.uni.u_flat_size, L.flat_width, L.flat_height);
  gl.uniform1i(app.uni.u_lights, app.meta.lights.length);
  gl.uniform1i(app.uni.u_views, app.meta.views.length);
  gl.uniform1i(app.uni.u_channels, Math.min(3, Math.max(1, app.meta.channels)));
}

// Shows a newly complete level and frees the one it replaces.
function switchTo(next) {
  const gl = app.gl;
  const old = app.loaded;
  app.loaded = next;
  draw();
  if (old && old !== next) {
    for (const t of [old.vdim.tref, old.vdim.toff, old.refl]) if (t) gl.deleteTexture(t);
  }
}

function levelBytes(lv) {
  const per = app.meta.encoding === 'u8' ? 3 : 6;
  return app.meta.views.length * app.meta.lights.length * lv.flat_width * lv.flat_height * per;
}

// Stored reflectance, coarsest level first: each level drawn once all its views have arrived.
async function loadStored() {
  const gl = app.gl;
  const maxTex = gl.getParameter(gl.MAX_TEXTURE_SIZE);
  const maxLayers = gl.getParameter(gl.MAX_ARRAY_TEXTURE_LAYERS);
  const nl = app.meta.lights.length;
  const nv = app.meta.views.length;
  const levels = app.meta.levels.filter((l) => !l.factorized).sort((a, b) => b.level - a.level);
  let drew = false;
  for (const lv of levels) {
    const rows = Math.min(nl, Math.floor(maxTex / lv.flat_height));
    const cols = Math.ceil(nl / Math.max(1, rows));
    const mb = levelBytes(lv) / 1e6;
    if (rows < 1 || cols * lv.flat_width > maxTex || nv > maxLayers) {
      log(`level ${lv.level}: its ${nl} lights do not fit a ${maxTex}² texture; skipped`);
      continue;
    }
    if (mb > state.budget) {
      log(`level ${lv.level} (${lv.flat_width}x${lv.flat_height}): ${mb.toFixed(0)} MB over the ${state.budget} MB budget; not loaded`);
      continue;
    }
    const t0 = performance.now();
    const vd = await loadVdim(lv);
    const u8 = app.meta.encoding === 'u8';
    const tex = gl.createTexture();
    gl.activeTexture(gl.TEXTURE0 + UNITS.u_refl);
    gl.bindTexture(gl.TEXTURE_2D_ARRAY, tex);
    const [iw, ih] = [cols * lv.flat_width, rows * lv.flat_height];
    gl.texImage3D(gl.TEXTURE_2D_ARRAY, 0, u8 ? gl.RGB8 : gl.RGB16F, iw, ih, nv, 0, gl.RGB,
      u8 ? gl.UNSIGNED_BYTE : gl.HALF_FLOAT, null);
    nearest(gl, gl.TEXTURE_2D_ARRAY);
    const per = lv.flat_width * lv.flat_height * 3;
    await pool(app.meta.views.map((_, v) => async () => {
      const buf = await get(`/api/level/${lv.level}/view/${v}`);
      const data = u8 ? new Uint8Array(buf) : new Uint16Array(buf);
      gl.activeTexture(gl.TEXTURE0 + UNITS.u_refl);
      gl.bindTexture(gl.TEXTURE_2D_ARRAY, tex);
      for (let c = 0; c < cols; c++) {
        const n = Math.min(rows, nl - c * rows);
        const part = data.subarray(c * rows * per, (c * rows + n) * per);
        gl.texSubImage3D(gl.TEXTURE_2D_ARRAY, 0, c * lv.flat_width, 0, v, lv.flat_width,
          n * lv.flat_height, 1, gl.RGB, u8 ? gl.UNSIGNED_BYTE : gl.HALF_FLOAT, part);
      }
    }), 6);
    switchTo({ ...lv, vdim: vd, refl: tex, format: u8 ? 0 : 1, rows });
    drew = true;
    log(`level ${lv.level} (${lv.flat_width}x${lv.flat_height}, ${mb.toFixed(1)} MB) in ${(performance.now() - t0).toFixed(0)} ms`);
  }
  if (!drew) throw new Error(`no level fits the page's budget of ${state.budget} MB (add &budget=MB to the URL)`);
}

// factor_visibility [L][Hf][Wf] u8 (annex FZ.1.7) as an R8 array texture: `per` lights per layer,
// stacked in rows (one light per layer unless there are more lights than layers).
function visTexture(lv, data) {
  const gl = app.gl;
  const nl = app.meta.lights.length;
  const [w, h] = [lv.flat_width, lv.flat_height];
  const per = Math.ceil(nl / gl.getParameter(gl.MAX_ARRAY_TEXTURE_LAYERS));
  if (per * h > gl.getParameter(gl.MAX_TEXTURE_SIZE)) {
    throw new Error(`level ${lv.level}: the factor_visibility of ${nl} lights does not fit this browser's textures`);
  }
  if (data.length !== nl * w * h) {
    throw new Error(`level ${lv.level}: factor_visibility has ${data.length} bytes, expected ${nl * w * h}`);
  }
  const layers = Math.ceil(nl / per);
  const t = gl.createTexture();
  gl.activeTexture(gl.TEXTURE0 + UNITS.u_fvis);
  gl.bindTexture(gl.TEXTURE_2D_ARRAY, t);
  gl.texImage3D(gl.TEXTURE_2D_ARRAY, 0, gl.R8, w, per * h, layers, 0, gl.RED, gl.UNSIGNED_BYTE, null);
  nearest(gl, gl.TEXTURE_2D_ARRAY);
  for (let j = 0; j < layers; j++) {
    const n = Math.min(per, nl - j * per);
    gl.texSubImage3D(gl.TEXTURE_2D_ARRAY, 0, 0, 0, j, w, n * h, 1, gl.RED, gl.UNSIGNED_BYTE,
      data.subarray(j * per * w * h, (j * per + n) * w * h));
  }
  return { tex: t, per };
}

// A factorized level (annex FZ): the angular factors (and the level's factor_visibility, which
// multiplies every decoded sample, FZ.2.2a), then the spatial factors component after component,
// each round drawn with the components received so far.
async function loadFactors() {
  const gl = app.gl;
  const f = app.meta.factors;
  const lv = app.meta.levels.filter((l) => l.factorized).sort((a, b) => a.level - b.level)[0];
  const nc = Math.min(3, Math.max(1, app.meta.channels));
  const t0 = performance.now();
  const [ang, vd, visBuf] = await Promise.all([
    get('/api/factor_angular'), loadVdim(lv),
    lv.factor_visibility ? get(`/api/level/${lv.level}/factor_visibility`) : null,
  ]);
  log(`angular factors${visBuf ? ', factor_visibility' : ''} and VDIM after ${performance.now().toFixed(0)} ms`);
  const fang = linTexture(gl, UNITS.u_fang, new Uint16Array(ang), gl.R16F, gl.RED, gl.HALF_FLOAT, 1);
  const vis = visBuf ? visTexture(lv, new Uint8Array(visBuf)) : null;
  const tex = gl.createTexture();
  gl.activeTexture(gl.TEXTURE0 + UNITS.u_fspat);
  gl.bindTexture(gl.TEXTURE_2D_ARRAY, tex);
  gl.texImage3D(gl.TEXTURE_2D_ARRAY, 0, gl.R16F, lv.flat_width, lv.flat_height, nc * f.n, 0,
    gl.RED, gl.HALF_FLOAT, null);
  nearest(gl, gl.TEXTURE_2D_ARRAY);
  gl.uniform1i(app.uni.u_fn, f.n);
  gl.uniform1i(app.uni.u_ycocg, f.colour === 'ycocg' ? 1 : 0);
  gl.uniform1i(app.uni.u_fsrgb, f.transfer === 'srgb' ? 1 : 0);
  const next = {
    ...lv, vdim: vd, fspat: tex, fang, format: 2, components: [0, 0, 0],
    fvis: vis && vis.tex, visPer: vis ? vis.per : 1,
  };
  const most = Math.max(...f.components.slice(0, nc));
  for (let k = 0; k < most; k++) {
    const chans = [...Array(nc).keys()].filter((c) => k < f.components[c]);
    const planes = await Promise.all(chans.map((c) => get(`/api/level/${lv.level}/factor_spatial/${c}/${k}`)));
    gl.activeTexture(gl.TEXTURE0 + UNITS.u_fspat);
    gl.bindTexture(gl.TEXTURE_2D_ARRAY, tex);
    chans.forEach((c, i) => gl.texSubImage3D(gl.TEXTURE_2D_ARRAY, 0, 0, 0, c * f.n + k,
      lv.flat_width, lv.flat_height, 1, gl.RED, gl.HALF_FLOAT, new Uint16Array(planes[i])));
    next.components = [0, 1, 2].map((c) => (c < nc ? Math.min(k + 1, f.components[c]) : 0));
    if (app.loaded === next) draw(); else switchTo(next);
  }
  log(`factorized level ${lv.level}: ${most} components in ${(performance.now() - t0).toFixed(0)} ms`);
}

// --- drawing --------------------------------------------------------------------------------------
function vec(d) {
  const [t, p] = [d[0] * RAD, d[1] * RAD];
  return [Math.sin(t) * Math.cos(p), Math.sin(t) * Math.sin(p), Math.cos(t)];
}
const cross = (a, b) => [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]];

// render.rs camera
function camera() {
  const cam = vec(state.view);
  const r = cross([0, 0, 1], cam);
  const len = Math.hypot(...r);
  const right = len < 1e-6 ? [1, 0, 0] : r.map((x) => x / len);
  return { cam, light: vec(state.light), right, up: cross(cam, right) };
}

function setFrame(gl, w, h) {
  const c = camera();
  gl.uniform2f(app.uni.u_out, w, h);
  gl.uniform1i(app.uni.u_shape, state.shape === 'sphere' ? 1 : 0);
  gl.uniform1f(app.uni.u_tiles, state.tiles);
  gl.uniform1f(app.uni.u_zoom, state.zoom);
  gl.uniform3f(app.uni.u_cam, ...c.cam);
  gl.uniform3f(app.uni.u_light, ...c.light);
  gl.uniform3f(app.uni.u_right, ...c.right);
  gl.uniform3f(app.uni.u_up, ...c.up);
}

function draw() {
  const gl = app.gl;
  if (!app.loaded) return;
  applyLoaded();
  gl.bindFramebuffer(gl.FRAMEBUFFER, null);
  gl.viewport(0, 0, gl.canvas.width, gl.canvas.height);
  gl.uniform1i(app.uni.u_probe, 0);
  setFrame(gl, gl.canvas.width, gl.canvas.height);
  gl.drawArrays(gl.TRIANGLES, 0, 3);
  gl.finish();
  if (app.firstPicture === null) {
    app.firstPicture = performance.now();
    log(`first picture after ${app.firstPicture.toFixed(0)} ms (level ${app.loaded.level})`);
  }
  document.getElementById('where').textContent =
    `view ${state.view.map((x) => x.toFixed(1)).join(', ')}  light ${state.light.map((x) => x.toFixed(1)).join(', ')}  ${state.shape}  level ${app.loaded.level}` +
    (app.loaded.components ? `  components ${app.loaded.components.join('/')}` : '') +
    (app.loaded.fvis ? '  with factor_visibility' : '');
  drawHemisphere();
}

// RGBA8 of the canvas, top row first.
function readPixels() {
  const gl = app.gl;
  draw();
  const [w, h] = [gl.canvas.width, gl.canvas.height];
  const px = new Uint8Array(w * h * 4);
  gl.readPixels(0, 0, w, h, gl.RGBA, gl.UNSIGNED_BYTE, px);
  const out = new Uint8Array(w * h * 4);
  for (let y = 0; y < h; y++) out.set(px.subarray((h - 1 - y) * w * 4, (h - y) * w * 4), y * w * 4);
  let s = '';
  for (let k = 0; k < out.length; k += 0x8000) s += String.fromCharCode.apply(null, out.subarray(k, k + 0x8000));
  return { width: w, height: h, rgba: btoa(s) };
}

// btf_sample at given points (tests): [{x, y, vd: [3], ld: [3]}] -> linear RGB.
function probe(points) {
  const gl = app.gl;
  if (!gl.getExtension('EXT_color_buffer_float')) throw new Error('no EXT_color_buffer_float');
  applyLoaded();
  const t = gl.createTexture();
  gl.activeTexture(gl.TEXTURE0 + PROBE_UNIT);
  gl.bindTexture(gl.TEXTURE_2D, t);
  gl.texImage2D(gl.TEXTURE_2D, 0, gl.RGBA32F, 1, 1, 0, gl.RGBA, gl.FLOAT, null);
  const fb = gl.createFramebuffer();
  gl.bindFramebuffer(gl.FRAMEBUFFER, fb);
  gl.framebufferTexture2D(gl.FRAMEBUFFER, gl.COLOR_ATTACHMENT0, gl.TEXTURE_2D, t, 0);
  gl.viewport(0, 0, 1, 1);
  gl.uniform1i(app.uni.u_probe, 1);
  const out = [];
  const px = new Float32Array(4);
  for (const p of points) {
    gl.uniform4f(app.uni.u_probe_xy, p.x, p.y, 0, 0);
    gl.uniform3f(app.uni.u_probe_vd, ...p.vd);
    gl.uniform3f(app.uni.u_probe_ld, ...p.ld);
    gl.drawArrays(gl.TRIANGLES, 0, 3);
    gl.readPixels(0, 0, 1, 1, gl.RGBA, gl.FLOAT, px);
    out.push([px[0], px[1], px[2]]);
  }
  gl.bindFramebuffer(gl.FRAMEBUFFER, null);
  gl.uniform1i(app.uni.u_probe, 0);
  gl.deleteFramebuffer(fb);
  gl.deleteTexture(t);
  return out;
}

// --- picking: the reference texel under a canvas pixel (render.rs pixel's mapping) -------------
function surfacePoint(px, py) {
  const [w, h] = [app.gl.canvas.width, app.gl.canvas.height];
  if (state.shape === 'plane') return [px / w * state.tiles, (h - py) / w * state.tiles];
  const c = camera();
  const half = 0.5 * Math.min(w, h);
  const sx = (px - 0.5 * w) / half * 1.05 / state.zoom;
  const sy = (0.5 * h - py) / half * 1.05 / state.zoom;
  const r2 = sx * sx + sy * sy;
  if (r2 >= 1) return null;
  const z = Math.sqrt(1 - r2);
  const n = [0, 1, 2].map((k) => sx * c.right[k] + sy * c.up[k] + z * c.cam[k]);
  const lam = Math.atan2(n[1], n[0]);
  const vth = Math.acos(Math.min(1, Math.max(-1, n[2])));
  return [lam / (2 * Math.PI) * state.tiles, (1 - vth / Math.PI) * state.tiles * 0.5];
}

function pick(px, py) {
  const p = surfacePoint(px, py);
  if (!p || !app.meta) return null;
  const r = app.meta.metadata.reference;
  const wrap = (x, n) => ((Math.floor(x * n) % n) + n) % n;
  state.texel = [wrap(p[0], r.width), wrap(p[1], r.height)];
  writeUrl();
  return showAbrdf();
}

async function showAbrdf() {
  if (!state.texel) return null;
  const [i, j] = state.texel;
  const info = document.getElementById('abrdf-info');
  info.textContent = `texel (${i}, ${j}): loading…`;
  const r = await fetch(`/api/abrdf/${i}/${j}.png`);
  if (!r.ok) {
    let msg = `HTTP ${r.status}`;
    try { msg = (await r.json()).error; } catch (_) { /* not JSON */ }
    info.textContent = `texel (${i}, ${j}): ${msg}`;
    return null;
  }
  const img = document.getElementById('abrdf');
  const url = URL.createObjectURL(await r.blob());
  await new Promise((ok, bad) => { img.onload = ok; img.onerror = bad; img.src = url; });
  info.textContent = `texel (${i}, ${j}) = flat texel (${r.headers.get('X-Fbtf-Flat-Texel')}); ` +
    `${r.headers.get('X-Fbtf-Abrdf-Size')} (views x lights, spiral order); classic left, flat right; ` +
    `${r.headers.get('X-Fbtf-Undefined-Rows')} undefined rows marked red`;
  img.dataset.texel = `${i},${j}`;
  return { texel: state.texel, width: img.naturalWidth, height: img.naturalHeight };
}

// The nearest measured direction (largest weight of the triangulation) of a set.
function nearestIndex(dirs, d) {
  let best = 0;
  let bd = Infinity;
  const v = vec(d);
  dirs.forEach((q, k) => {
    const u = vec(q);
    const dd = (u[0] - v[0]) ** 2 + (u[1] - v[1]) ** 2 + (u[2] - v[2]) ** 2;
    if (dd < bd) { bd = dd; best = k; }
  });
  return best;
}

// The flat image and mask of the measured view and light nearest the current ones (level 0).
function showFlat() {
  if (!app.meta) return;
  const v = nearestIndex(app.meta.views, state.view);
  const l = nearestIndex(app.meta.lights, state.light);
  const lv = Math.min(...app.meta.levels.map((x) => x.level));
  const img = document.getElementById('flat');
  const mask = document.getElementById('mask');
  const src = `/api/level/${lv}/image/${v}/${l}.png`;
  if (img.getAttribute('src') !== src) img.src = src;
  const msrc = `/api/level/${lv}/mask/${v}.png`;
  if (mask.getAttribute('src') !== msrc) mask.src = msrc;
  const d = (x) => `${x[0]}°, ${x[1]}°`;
  document.getElementById('flat-info').textContent =
    `measured view ${v} (${d(app.meta.views[v])}), light ${l} (${d(app.meta.lights[l])})`;
}

// --- the hemisphere widget: the view (blue) and the light (yellow) in the projected disc ---------
function drawHemisphere() {
  const c = document.getElementById('hemi');
  const g = c.getContext('2d');
  const r = c.width / 2 - 4;
  g.clearRect(0, 0, c.width, c.height);
  g.strokeStyle = '#888';
  g.beginPath(); g.arc(c.width / 2, c.height / 2, r, 0, 2 * Math.PI); g.stroke();
  if (app.meta) {
    g.fillStyle = '#555';
    for (const d of app.meta.lights) {
      const u = vec(d);
      g.fillRect(c.width / 2 + u[0] * r - 1, c.height / 2 - u[1] * r - 1, 2, 2);
    }
  }
  const dot = (d, colour) => {
    const u = vec(d);
    g.fillStyle = colour;
    g.beginPath(); g.arc(c.width / 2 + u[0] * r, c.height / 2 - u[1] * r, 5, 0, 2 * Math.PI); g.fill();
  };
  dot(state.view, '#4af');
  dot(state.light, '#fd4');
}

function fromDisc(x, y) {
  const rr = Math.min(1, Math.hypot(x, y));
  return [Math.asin(rr) / RAD, ((Math.atan2(y, x) / RAD) + 360) % 360];
}

// --- input --------------------------------------------------------------------------------------
function bindInput() {
  const canvas = document.getElementById('canvas');
  let drag = null;
  canvas.addEventListener('contextmenu', (e) => e.preventDefault());
  canvas.addEventListener('mousedown', (e) => {
    drag = { x: e.clientX, y: e.clientY, moved: false, light: e.shiftKey || e.button === 2 };
  });
  window.addEventListener('mousemove', (e) => {
    if (!drag) return;
    const [dx, dy] = [e.clientX - drag.x, e.clientY - drag.y];
    if (Math.abs(dx) + Math.abs(dy) > 2) drag.moved = true;
    if (!drag.moved) return;
    const d = drag.light ? state.light : state.view;
    d[1] = ((d[1] - dx * 0.5) % 360 + 360) % 360;
    d[0] = Math.min(89.5, Math.max(0, d[0] + dy * 0.3));
    drag.x = e.clientX;
    drag.y = e.clientY;
    draw();
  });
  window.addEventListener('mouseup', (e) => {
    if (!drag) return;
    const rect = canvas.getBoundingClientRect();
    if (!drag.moved && e.target === canvas) {
      const sx = canvas.width / rect.width;
      // the centre of the canvas pixel under the pointer, as render.rs samples pixels
      pick(Math.floor((e.clientX - rect.left) * sx) + 0.5, Math.floor((e.clientY - rect.top) * sx) + 0.5);
    }
    drag = null;
    writeUrl();
    showFlat();
  });
  canvas.addEventListener('wheel', (e) => {
    e.preventDefault();
    const f = Math.exp(e.deltaY * 0.001);
    if (state.shape === 'plane') state.tiles = Math.min(64, Math.max(0.05, state.tiles * f));
    else state.zoom = Math.min(20, Math.max(0.2, state.zoom / f));
    draw();
    writeUrl();
  }, { passive: false });
  const hemi = document.getElementById('hemi');
  const setLight = (e) => {
    const rect = hemi.getBoundingClientRect();
    const r = rect.width / 2 - 4;
    state.light = fromDisc((e.clientX - rect.left - rect.width / 2) / r, -(e.clientY - rect.top - rect.height / 2) / r);
    draw();
  };
  let hdrag = false;
  hemi.addEventListener('mousedown', (e) => { hdrag = true; setLight(e); });
  window.addEventListener('mousemove', (e) => { if (hdrag) setLight(e); });
  window.addEventListener('mouseup', () => { if (hdrag) { hdrag = false; writeUrl(); showFlat(); } });
  document.getElementById('shape').addEventListener('change', (e) => {
    state.shape = e.target.value;
    draw();
    writeUrl();
  });
}

async function main() {
  readUrl();
  document.getElementById('shape').value = state.shape;
  bindInput();
  drawHemisphere();
  try {
    const meta = await get('/api/meta', 'json');
    app.meta = meta;
    log(`metadata of ${meta.file} after ${performance.now().toFixed(0)} ms`);
    document.title = `${meta.file} — fbtf view`;
    const m = meta.metadata;
    document.getElementById('meta').textContent = JSON.stringify({
      file: meta.file, bytes: meta.bytes, material: m.material, reference: m.reference, flat: m.flat,
      views: meta.views.length, lights: meta.lights.length, samples: m.samples,
      levels: meta.levels, factors: meta.factors, provenance: m.provenance,
    }, null, 1);
    await setupGl();
    setMeshes(meta);
    log(`shader ready after ${performance.now().toFixed(0)} ms`);
    showFlat();
    const abrdf = showAbrdf();
    if (meta.levels.some((l) => l.factorized)) await loadFactors();
    else await loadStored();
    await abrdf;
    writeUrl();
    log('done');
    finish();
  } catch (e) {
    fail(String(e && e.message ? e.message : e));
  }
}

main();
