// Flat-BTF kernels. Every function has a twin in the crate's CPU reference (cpu.rs, render.rs)
// written with the same operations in the same order.

struct Params {
    w: u32, h: u32, fw: u32, fh: u32,
    nv: u32, nl: u32, format: u32, count: u32,
    gt: u32, gp: u32, has_grid: u32, has_vdim: u32,
    normal_scheme: u32, colour_rule: u32, view: u32, light: u32,
    theta_max: f32, out_w: u32, out_h: u32, shape: u32,
    mode: u32, tiles: f32, light_mesh: u32, normal_off: u32,
    cam: vec4<f32>,
    light_dir: vec4<f32>,
    right: vec4<f32>,
    up: vec4<f32>,
    fac: vec4<u32>,
    fac_comps: vec4<u32>,
}

@group(0) @binding(0) var<storage, read> refl: array<u32>;
@group(0) @binding(1) var<storage, read> vdim: array<f32>;
@group(0) @binding(2) var<storage, read> grid: array<vec4<f32>>;
@group(0) @binding(3) var<storage, read> words: array<u32>;
@group(0) @binding(4) var<storage, read> tables: array<f32>;
@group(0) @binding(5) var<storage, read> dirs: array<u32>;
@group(0) @binding(6) var grid_tex: texture_2d<f32>;
@group(0) @binding(7) var grid_samp: sampler;

@group(1) @binding(0) var<uniform> P: Params;
@group(1) @binding(1) var<storage, read> input: array<u32>;
@group(1) @binding(2) var<storage, read_write> output: array<u32>;

const GRID: u32 = 16u;
const PI: f32 = 3.14159265358979;

fn wrapi(i: i32, n: u32) -> u32 {
    let m = i32(n);
    return u32(((i % m) + m) % m);
}

// sRGB-encoded e (clamped to [0, 1]) to linear (annex FZ.2.3).
fn srgb_inv(x: f32) -> f32 {
    var e = 0.0;
    if (x > 0.0) {
        e = min(x, 1.0);
    }
    if (e <= 0.04045) {
        return e / 12.92;
    }
    return pow((e + 0.055) / 1.055, 2.4);
}

// Whether the factorized level has factor_visibility (annex FZ.1.7): flag bit 4 of P.fac.z,
// the word offset of its packed codes in P.fac_comps.w.
fn has_visibility() -> bool {
    return (P.fac.z & 16u) != 0u;
}

// The share q / 255 of light l reaching flat texel (a, b): code i = (l Hf + b) Wf + a is byte
// i % 4 (little-endian) of word P.fac_comps.w + i / 4.
fn factor_share(l: u32, a: u32, b: u32) -> f32 {
    let i = (l * P.fh + b) * P.fw + a;
    let q = (refl[P.fac_comps.w + i / 4u] >> (8u * (i % 4u))) & 255u;
    return f32(q) / 255.0;
}

// A sample of a factorized level (annex FZ.2): per channel the sum over its components in
// increasing order, YCoCg to RGB, the share of its light (FZ.2.2a), the transfer to linear.
fn factor_sample(v: u32, l: u32, a: u32, b: u32) -> vec3<f32> {
    let n = P.fac.x;
    var y = vec3<f32>(0.0);
    let c = min(P.fac.w, 3u);
    for (var ch = 0u; ch < 3u; ch++) {
        if (ch >= c) {
            break;
        }
        var acc = 0.0;
        for (var k = 0u; k < P.fac_comps[ch]; k++) {
            let ai = ((ch * n + k) * P.nv + v) * P.nl + l;
            let si = P.fac.y + ((ch * n + k) * P.fh + b) * P.fw + a;
            acc = acc + bitcast<f32>(refl[ai]) * bitcast<f32>(refl[si]);
        }
        y[ch] = acc;
    }
    var share = 1.0;
    if (has_visibility()) {
        share = factor_share(l, a, b);
    }
    return factor_decode(y, share);
}

// Decorrelated channels to linear RGB (annex FZ.2.2-2.3; one channel as grey), the stored
// channels multiplied by share before the transfer where the level has factor_visibility
// (FZ.2.2a; share is ignored where it has none).
fn factor_decode(y: vec3<f32>, share: f32) -> vec3<f32> {
    let c = min(P.fac.w, 3u);
    var x = y;
    if ((P.fac.z & 1u) != 0u && c == 3u) {
        x = vec3<f32>(y.x + y.y - y.z, y.x + y.z, y.x - y.y - y.z);
    } else if (c == 1u) {
        x = vec3<f32>(y.x);
    }
    if (has_visibility()) {
        x = x * share;
    }
    if ((P.fac.z & 2u) != 0u) {
        return vec3<f32>(srgb_inv(x.x), srgb_inv(x.y), srgb_inv(x.z));
    }
    return max(x, vec3<f32>(0.0));
}

// The three lights of one view of a factorized material at flat coordinates uv, blended with
// weights lw (annex FZ.2.5): each spatial factor filtered bilinearly once and shared by the
// three lights, then each light's sum decoded; with factor_visibility each light's four corner
// shares filtered with the same weights and multiplied in before the transfer (FZ.2.2a).
fn factor_view(v: u32, li: vec3<u32>, lw: vec3<f32>, uv: vec2<f32>) -> vec3<f32> {
    let cell = flat_cell(uv);
    let tx = cell.tx;
    let ty = cell.ty;
    let a0 = cell.a0;
    let a1 = cell.a1;
    let b0 = cell.b0;
    let b1 = cell.b1;
    let n = P.fac.x;
    let c = min(P.fac.w, 3u);
    var y0v = vec3<f32>(0.0);
    var y1v = vec3<f32>(0.0);
    var y2v = vec3<f32>(0.0);
    for (var ch = 0u; ch < 3u; ch++) {
        if (ch >= c) {
            break;
        }
        for (var k = 0u; k < P.fac_comps[ch]; k++) {
            let base = P.fac.y + (ch * n + k) * P.fh * P.fw;
            let s00 = bitcast<f32>(refl[base + b0 * P.fw + a0]);
            let s10 = bitcast<f32>(refl[base + b0 * P.fw + a1]);
            let s01 = bitcast<f32>(refl[base + b1 * P.fw + a0]);
            let s11 = bitcast<f32>(refl[base + b1 * P.fw + a1]);
            let s = (1.0 - ty) * ((1.0 - tx) * s00 + tx * s10) + ty * ((1.0 - tx) * s01 + tx * s11);
            let row = ((ch * n + k) * P.nv + v) * P.nl;
            y0v[ch] = y0v[ch] + bitcast<f32>(refl[row + li.x]) * s;
            y1v[ch] = y1v[ch] + bitcast<f32>(refl[row + li.y]) * s;
            y2v[ch] = y2v[ch] + bitcast<f32>(refl[row + li.z]) * s;
        }
    }
    var sh = vec3<f32>(1.0);
    if (has_visibility()) {
        for (var m = 0u; m < 3u; m++) {
            let q00 = factor_share(li[m], a0, b0);
            let q10 = factor_share(li[m], a1, b0);
            let q01 = factor_share(li[m], a0, b1);
            let q11 = factor_share(li[m], a1, b1);
            sh[m] = (1.0 - ty) * ((1.0 - tx) * q00 + tx * q10) + ty * ((1.0 - tx) * q01 + tx * q11);
        }
    }
    let d0 = factor_decode(y0v, sh.x);
    let d1 = factor_decode(y1v, sh.y);
    let d2 = factor_decode(y2v, sh.z);
    return lw.x * d0 + lw.y * d1 + lw.z * d2;
}

// Linear RGB of reflectance sample (v, l, a, b).
fn sample(v: u32, l: u32, a: u32, b: u32) -> vec3<f32> {
    if (P.format == 2u) {
        return factor_sample(v, l, a, b);
    }
    let t = ((v * P.nl + l) * P.fh + b) * P.fw + a;
    if (P.format == 0u) {
        let w = refl[t];
        return vec3<f32>(tables[w & 255u], tables[(w >> 8u) & 255u], tables[(w >> 16u) & 255u]);
    }
    let rg = unpack2x16float(refl[2u * t]);
    let bb = unpack2x16float(refl[2u * t + 1u]);
    return vec3<f32>(rg.x, rg.y, bb.x);
}

// The four flat texels around uv (periodic) and the weights towards the second of each pair.
struct FlatCell {
    a0: u32, a1: u32, b0: u32, b1: u32, tx: f32, ty: f32,
}

fn flat_cell(uv: vec2<f32>) -> FlatCell {
    let fx = uv.x * f32(P.fw) - 0.5;
    let fy = uv.y * f32(P.fh) - 0.5;
    let x0 = floor(fx);
    let y0 = floor(fy);
    var c: FlatCell;
    c.a0 = wrapi(i32(x0), P.fw);
    c.b0 = wrapi(i32(y0), P.fh);
    c.a1 = (c.a0 + 1u) % P.fw;
    c.b1 = (c.b0 + 1u) % P.fh;
    c.tx = fx - x0;
    c.ty = fy - y0;
    return c;
}

// Bilinear lookup in flat space with periodic wrap (eq. 5.1).
fn flat_bilinear(v: u32, l: u32, uv: vec2<f32>) -> vec3<f32> {
    let c = flat_cell(uv);
    let tx = c.tx;
    let ty = c.ty;
    let s00 = sample(v, l, c.a0, c.b0);
    let s10 = sample(v, l, c.a1, c.b0);
    let s01 = sample(v, l, c.a0, c.b1);
    let s11 = sample(v, l, c.a1, c.b1);
    return (1.0 - ty) * ((1.0 - tx) * s00 + tx * s10) + ty * ((1.0 - tx) * s01 + tx * s11);
}

fn vref(i: u32, j: u32) -> vec2<f32> {
    let k = (j * P.w + i) * 2u;
    return vec2<f32>(vdim[k], vdim[k + 1u]);
}

fn voff(v: u32, i: u32, j: u32) -> vec2<f32> {
    let k = P.w * P.h * 2u + ((v * P.h + j) * P.w + i) * 2u;
    return vec2<f32>(vdim[k], vdim[k + 1u]);
}

// R(i', j') unwrapped to the period of r0.
fn unwrap(r: vec2<f32>, r0: vec2<f32>) -> vec2<f32> {
    return r - floor(r - r0 + 0.5);
}

struct Corners {
    i0: u32, i1: u32, j0: u32, j1: u32, tx: f32, ty: f32,
}

fn corners(x: f32, y: f32) -> Corners {
    let fx = x * f32(P.w) - 0.5;
    let fy = y * f32(P.h) - 0.5;
    let x0 = floor(fx);
    let y0 = floor(fy);
    var c: Corners;
    c.tx = fx - x0;
    c.ty = fy - y0;
    c.i0 = wrapi(i32(x0), P.w);
    c.j0 = wrapi(i32(y0), P.h);
    c.i1 = (c.i0 + 1u) % P.w;
    c.j1 = (c.j0 + 1u) % P.h;
    return c;
}

fn bilerp2(c: Corners, q00: vec2<f32>, q10: vec2<f32>, q01: vec2<f32>, q11: vec2<f32>) -> vec2<f32> {
    return (1.0 - c.ty) * ((1.0 - c.tx) * q00 + c.tx * q10) + c.ty * ((1.0 - c.tx) * q01 + c.tx * q11);
}

// Unwrapped flat coordinates of view v at reference-plane point (x, y): bilinear over the four
// nearest reference texels of R + Δ_v.
fn vdim_at(v: u32, x: f32, y: f32) -> vec2<f32> {
    let c = corners(x, y);
    let r00 = vref(c.i0, c.j0);
    let q00 = r00 + voff(v, c.i0, c.j0);
    let q10 = unwrap(vref(c.i1, c.j0), r00) + voff(v, c.i1, c.j0);
    let q01 = unwrap(vref(c.i0, c.j1), r00) + voff(v, c.i0, c.j1);
    let q11 = unwrap(vref(c.i1, c.j1), r00) + voff(v, c.i1, c.j1);
    return bilerp2(c, q00, q10, q01, q11);
}

// ---- Kernel 1: classic image of (view, light) ----
@compute @workgroup_size(64)
fn reconstruct(@builtin(global_invocation_id) gid: vec3<u32>) {
    let t = gid.x;
    if (t >= P.w * P.h || 4u * t + 3u >= arrayLength(&output)) {
        return;
    }
    let i = t % P.w;
    let j = t / P.w;
    let uv = vref(i, j) + voff(P.view, i, j);
    let c = flat_bilinear(P.view, P.light, uv);
    output[4u * t] = bitcast<u32>(c.x);
    output[4u * t + 1u] = bitcast<u32>(c.y);
    output[4u * t + 2u] = bitcast<u32>(c.z);
    output[4u * t + 3u] = 0u;
}

// ---- Kernel 2: VDIM grid interpolation ----
struct GridPos {
    s: f32, t: f32, a0: u32, al: f32, b0: u32, be: f32,
}

fn grid_pos(theta: f32, phi: f32) -> GridPos {
    var g: GridPos;
    let th = clamp(theta, 0.0, P.theta_max);
    g.s = th / P.theta_max * f32(P.gt - 1u);
    g.a0 = min(u32(floor(g.s)), P.gt - 2u);
    g.al = g.s - f32(g.a0);
    let ph = phi - 360.0 * floor(phi / 360.0);
    g.t = ph / 360.0 * f32(P.gp);
    let fl = floor(g.t);
    g.be = g.t - fl;
    g.b0 = u32(fl) % P.gp;
    return g;
}

fn gfetch(i: u32, j: u32, a: u32, b: u32) -> vec3<f32> {
    let x = i * P.gt + a;
    let y = j * (P.gp + 1u) + b;
    return grid[y * (P.w * P.gt) + x].xyz;
}

fn finish_delta(d: f32, dx: f32, dy: f32, phi: f32) -> vec2<f32> {
    let len = sqrt(dx * dx + dy * dy);
    var u = vec2<f32>(dx, dy);
    if (len < 1e-6) {
        let r = radians(phi);
        u = vec2<f32>(cos(r), sin(r));
    } else {
        u = u / len;
    }
    return d * u;
}

// Δ at reference texel (i, j) for view (θ, φ), manual bilinear over the packed layout.
fn grid_offset(i: u32, j: u32, theta: f32, phi: f32) -> vec2<f32> {
    let g = grid_pos(theta, phi);
    let s00 = gfetch(i, j, g.a0, g.b0);
    let s01 = gfetch(i, j, g.a0, g.b0 + 1u);
    let s10 = gfetch(i, j, g.a0 + 1u, g.b0);
    let s11 = gfetch(i, j, g.a0 + 1u, g.b0 + 1u);
    let m = (1.0 - g.al) * ((1.0 - g.be) * s00 + g.be * s01) + g.al * ((1.0 - g.be) * s10 + g.be * s11);
    return finish_delta(m.x, m.y, m.z, phi);
}

// The same through one filtered texture fetch (thesis §8.4).
fn grid_offset_tex(i: u32, j: u32, theta: f32, phi: f32) -> vec2<f32> {
    let g = grid_pos(theta, phi);
    let u = (f32(i * P.gt) + 0.5 + g.s) / f32(P.w * P.gt);
    let v = (f32(j * (P.gp + 1u)) + 0.5 + g.t) / f32(P.h * (P.gp + 1u));
    let m = textureSampleLevel(grid_tex, grid_samp, vec2<f32>(u, v), 0.0);
    return finish_delta(m.x, m.y, m.z, phi);
}

fn grid_query(t: u32) -> vec4<f32> {
    return vec4<f32>(bitcast<f32>(input[4u * t]), bitcast<f32>(input[4u * t + 1u]),
        bitcast<f32>(input[4u * t + 2u]), bitcast<f32>(input[4u * t + 3u]));
}

fn write2(t: u32, d: vec2<f32>) {
    output[2u * t] = bitcast<u32>(d.x);
    output[2u * t + 1u] = bitcast<u32>(d.y);
}

@compute @workgroup_size(64)
fn vdim_grid_buffer(@builtin(global_invocation_id) gid: vec3<u32>) {
    let t = gid.x;
    if (t >= P.count || 4u * t + 3u >= arrayLength(&input) || 2u * t + 1u >= arrayLength(&output)) {
        return;
    }
    let q = grid_query(t);
    write2(t, grid_offset(u32(q.x), u32(q.y), q.z, q.w));
}

@compute @workgroup_size(64)
fn vdim_grid_texture(@builtin(global_invocation_id) gid: vec3<u32>) {
    let t = gid.x;
    if (t >= P.count || 4u * t + 3u >= arrayLength(&input) || 2u * t + 1u >= arrayLength(&output)) {
        return;
    }
    let q = grid_query(t);
    write2(t, grid_offset_tex(u32(q.x), u32(q.y), q.z, q.w));
}

// ---- Kernel 3: appearance words ----
struct Decoded {
    n: vec3<f32>, rgb: vec3<u32>, valid: bool,
}

fn level(q: u32) -> u32 {
    if (P.colour_rule == 0u) {
        return (q << 3u) | (q >> 2u);
    }
    return q << 3u;
}

fn ntable(k: u32) -> vec3<f32> {
    let o = P.normal_off + 3u * k;
    return vec3<f32>(tables[o], tables[o + 1u], tables[o + 2u]);
}

fn decode_word(w: u32) -> Decoded {
    var r: Decoded;
    let code = (((w >> 11u) & 31u) << 12u) | (((w >> 5u) & 63u) << 6u) | ((w >> 21u) & 63u);
    r.rgb = vec3<u32>(level(w & 31u), level((w >> 27u) & 31u), level((w >> 16u) & 31u));
    r.valid = false;
    r.n = vec3<f32>(0.0);
    if (P.normal_scheme == 0u) {
        let header = code >> 12u;
        if (header >= 24u) {
            return r;
        }
        let e = ntable(code & 0xFFFu);
        let face = header >> 2u;
        let neg = 0x80000000u;
        let sx = select(0u, neg, (face & 1u) != 0u);
        let sy = select(0u, neg, (header & 2u) != 0u);
        let sz = select(0u, neg, (header & 1u) != 0u);
        let x = bitcast<f32>(bitcast<u32>(e.x) ^ sx);
        let y = bitcast<f32>(bitcast<u32>(e.y) ^ sy);
        let z = bitcast<f32>(bitcast<u32>(e.z) ^ sz);
        let axis = face >> 1u;
        if (axis == 0u) {
            r.n = vec3<f32>(x, y, z);
        } else if (axis == 1u) {
            r.n = vec3<f32>(z, x, y);
        } else {
            r.n = vec3<f32>(z, y, x);
        }
        r.valid = true;
        return r;
    }
    let count = select(131072u, 131044u, P.normal_scheme == 1u);
    if (code >= count) {
        return r;
    }
    r.n = ntable(code);
    r.valid = true;
    return r;
}

@compute @workgroup_size(64)
fn dequantize(@builtin(global_invocation_id) gid: vec3<u32>) {
    let t = gid.x;
    if (t >= P.count || t >= arrayLength(&input) || 4u * t + 3u >= arrayLength(&output)) {
        return;
    }
    let d = decode_word(input[t]);
    output[4u * t] = bitcast<u32>(d.n.x);
    output[4u * t + 1u] = bitcast<u32>(d.n.y);
    output[4u * t + 2u] = bitcast<u32>(d.n.z);
    output[4u * t + 3u] = d.rgb.x | (d.rgb.y << 8u) | (d.rgb.z << 16u) | (select(0u, 1u, d.valid) << 24u);
}

// ---- Kernel 4: full BTF sampling ----
struct Near {
    idx: vec3<u32>, w: vec3<f32>,
}

fn dpoint(base: u32, k: u32) -> vec2<f32> {
    return vec2<f32>(bitcast<f32>(dirs[base + 2u + 2u * k]), bitcast<f32>(dirs[base + 3u + 2u * k]));
}

fn cell_of(x: f32) -> u32 {
    let c = floor((x + 1.0) * 0.5 * f32(GRID));
    return u32(clamp(c, 0.0, f32(GRID - 1u)));
}

fn locate(base: u32, p: vec2<f32>) -> Near {
    var r: Near;
    let np = dirs[base];
    let nt = dirs[base + 1u];
    if (nt == 0u) {
        var best = 0u;
        var bd = 3.4e38;
        for (var k = 0u; k < np; k++) {
            let q = dpoint(base, k) - p;
            let d = q.x * q.x + q.y * q.y;
            if (d < bd) {
                bd = d;
                best = k;
            }
        }
        r.idx = vec3<u32>(best);
        r.w = vec3<f32>(1.0, 0.0, 0.0);
        return r;
    }
    let tris = base + 2u + 2u * np;
    let cs = tris + 3u * nt;
    let cl = cs + GRID * GRID + 1u;
    let cell = cell_of(p.y) * GRID + cell_of(p.x);
    let s = dirs[cs + cell];
    let e = dirs[cs + cell + 1u];
    var best_t = dirs[cl + s];
    var best_b = vec3<f32>(0.0);
    var best_score = -3.4e38;
    for (var k = s; k < e; k++) {
        let t = dirs[cl + k];
        let a = dpoint(base, dirs[tris + 3u * t]);
        let b = dpoint(base, dirs[tris + 3u * t + 1u]);
        let c = dpoint(base, dirs[tris + 3u * t + 2u]);
        let v0 = b - a;
        let v1 = c - a;
        let v2 = p - a;
        let den = v0.x * v1.y - v1.x * v0.y;
        let l1 = (v2.x * v1.y - v1.x * v2.y) / den;
        let l2 = (v0.x * v2.y - v2.x * v0.y) / den;
        let bc = vec3<f32>(1.0 - l1 - l2, l1, l2);
        let score = min(min(bc.x, bc.y), bc.z);
        if (score > best_score) {
            best_score = score;
            best_t = t;
            best_b = bc;
        }
    }
    let w = max(best_b, vec3<f32>(0.0));
    let sum = w.x + w.y + w.z;
    r.idx = vec3<u32>(dirs[tris + 3u * best_t], dirs[tris + 3u * best_t + 1u], dirs[tris + 3u * best_t + 2u]);
    r.w = w / sum;
    return r;
}

fn btf(x: f32, y: f32, vd: vec3<f32>, ld: vec3<f32>) -> vec3<f32> {
    let nv = locate(0u, vd.xy);
    let nl = locate(P.light_mesh, ld.xy);
    var c = vec3<f32>(0.0);
    if (P.format == 2u) {
        for (var k = 0u; k < 3u; k++) {
            let wv = nv.w[k];
            if (wv == 0.0) {
                continue;
            }
            let uv = vdim_at(nv.idx[k], x, y);
            c = c + wv * factor_view(nv.idx[k], nl.idx, nl.w, uv);
        }
        return c;
    }
    for (var k = 0u; k < 3u; k++) {
        let wv = nv.w[k];
        if (wv == 0.0) {
            continue;
        }
        let uv = vdim_at(nv.idx[k], x, y);
        for (var m = 0u; m < 3u; m++) {
            let wl = nl.w[m];
            if (wl == 0.0) {
                continue;
            }
            c = c + (wv * wl) * flat_bilinear(nv.idx[k], nl.idx[m], uv);
        }
    }
    return c;
}

@compute @workgroup_size(64)
fn btf_sample(@builtin(global_invocation_id) gid: vec3<u32>) {
    let t = gid.x;
    if (t >= P.count || 8u * t + 7u >= arrayLength(&input) || 4u * t + 3u >= arrayLength(&output)) {
        return;
    }
    var q: array<f32, 8>;
    for (var k = 0u; k < 8u; k++) {
        q[k] = bitcast<f32>(input[8u * t + k]);
    }
    let c = btf(q[0], q[1], vec3<f32>(q[2], q[3], q[4]), vec3<f32>(q[5], q[6], q[7]));
    output[4u * t] = bitcast<u32>(c.x);
    output[4u * t + 1u] = bitcast<u32>(c.y);
    output[4u * t + 2u] = bitcast<u32>(c.z);
    output[4u * t + 3u] = 0u;
}

// ---- The renderer ----
fn dir_angles(d: vec3<f32>) -> vec2<f32> {
    let th = degrees(acos(clamp(d.z, -1.0, 1.0)));
    var ph = degrees(atan2(d.y, d.x));
    if (ph < 0.0) {
        ph = ph + 360.0;
    }
    return vec2<f32>(th, ph);
}

// Flat coordinates for an arbitrary local view: the VDIM grid if there is one, otherwise the
// three neighbour views' VDIMs blended with their barycentric weights.
fn vdim_any(x: f32, y: f32, vd: vec3<f32>) -> vec2<f32> {
    if (P.has_grid != 0u) {
        let a = dir_angles(vd);
        let c = corners(x, y);
        let r00 = vref(c.i0, c.j0);
        let q00 = r00 + grid_offset(c.i0, c.j0, a.x, a.y);
        let q10 = unwrap(vref(c.i1, c.j0), r00) + grid_offset(c.i1, c.j0, a.x, a.y);
        let q01 = unwrap(vref(c.i0, c.j1), r00) + grid_offset(c.i0, c.j1, a.x, a.y);
        let q11 = unwrap(vref(c.i1, c.j1), r00) + grid_offset(c.i1, c.j1, a.x, a.y);
        return bilerp2(c, q00, q10, q01, q11);
    }
    let nv = locate(0u, vd.xy);
    var uv = vec2<f32>(0.0);
    for (var k = 0u; k < 3u; k++) {
        if (nv.w[k] != 0.0) {
            uv = uv + nv.w[k] * vdim_at(nv.idx[k], x, y);
        }
    }
    return uv;
}

fn texel_appearance(a: u32, b: u32, n: ptr<function, vec3<f32>>, alb: ptr<function, vec3<f32>>) {
    let d = decode_word(words[b * P.fw + a]);
    if (d.valid) {
        *n = d.n;
        *alb = vec3<f32>(tables[d.rgb.x], tables[d.rgb.y], tables[d.rgb.z]);
    } else {
        *n = vec3<f32>(0.0, 0.0, 1.0);
        *alb = vec3<f32>(0.0);
    }
}

fn phong(x: f32, y: f32, vd: vec3<f32>, ld: vec3<f32>) -> vec3<f32> {
    let uv = vdim_any(x, y, vd);
    let fx = uv.x * f32(P.fw) - 0.5;
    let fy = uv.y * f32(P.fh) - 0.5;
    let x0 = floor(fx);
    let y0 = floor(fy);
    let tx = fx - x0;
    let ty = fy - y0;
    let a0 = wrapi(i32(x0), P.fw);
    let b0 = wrapi(i32(y0), P.fh);
    let a1 = (a0 + 1u) % P.fw;
    let b1 = (b0 + 1u) % P.fh;
    var n00: vec3<f32>; var n10: vec3<f32>; var n01: vec3<f32>; var n11: vec3<f32>;
    var c00: vec3<f32>; var c10: vec3<f32>; var c01: vec3<f32>; var c11: vec3<f32>;
    texel_appearance(a0, b0, &n00, &c00);
    texel_appearance(a1, b0, &n10, &c10);
    texel_appearance(a0, b1, &n01, &c01);
    texel_appearance(a1, b1, &n11, &c11);
    let nn = (1.0 - ty) * ((1.0 - tx) * n00 + tx * n10) + ty * ((1.0 - tx) * n01 + tx * n11);
    let alb = (1.0 - ty) * ((1.0 - tx) * c00 + tx * c10) + ty * ((1.0 - tx) * c01 + tx * c11);
    let n = nn / max(length(nn), 1e-12);
    var c = 0.03 * alb;
    let nl = dot(n, ld);
    if (nl > 0.0 && ld.z > 0.0) {
        let r = 2.0 * nl * n - ld;
        let s = pow(max(dot(r, vd), 0.0), 32.0);
        c = c + nl * alb + 0.2 * s * vec3<f32>(1.0);
    }
    return c;
}

fn to_srgb8(x: f32) -> u32 {
    let v = clamp(x, 0.0, 1.0);
    var s: f32;
    if (v <= 0.0031308) {
        s = 12.92 * v;
    } else {
        s = 1.055 * pow(v, 1.0 / 2.4) - 0.055;
    }
    return u32(floor(s * 255.0 + 0.5));
}

@compute @workgroup_size(8, 8)
fn render(@builtin(global_invocation_id) gid: vec3<u32>) {
    if (gid.x >= P.out_w || gid.y >= P.out_h) {
        return;
    }
    let t = gid.y * P.out_w + gid.x;
    if (t >= arrayLength(&output)) {
        return;
    }
    let px = f32(gid.x) + 0.5;
    let py = f32(gid.y) + 0.5;
    var x: f32;
    var y: f32;
    var vd: vec3<f32>;
    var ld: vec3<f32>;
    if (P.shape == 0u) {
        x = px / f32(P.out_w) * P.tiles;
        y = (f32(P.out_h) - py) / f32(P.out_w) * P.tiles;
        vd = P.cam.xyz;
        ld = P.light_dir.xyz;
    } else {
        let half_size = 0.5 * f32(min(P.out_w, P.out_h));
        let sx = (px - 0.5 * f32(P.out_w)) / half_size * 1.05;
        let sy = (0.5 * f32(P.out_h) - py) / half_size * 1.05;
        let r2 = sx * sx + sy * sy;
        if (r2 >= 1.0) {
            output[t] = 0xFF1E1E1Eu;
            return;
        }
        let nrm = sx * P.right.xyz + sy * P.up.xyz + sqrt(1.0 - r2) * P.cam.xyz;
        let lam = atan2(nrm.y, nrm.x);
        let vth = acos(clamp(nrm.z, -1.0, 1.0));
        x = lam / (2.0 * PI) * P.tiles;
        y = (1.0 - vth / PI) * P.tiles * 0.5;
        let tg = vec3<f32>(-sin(lam), cos(lam), 0.0);
        let bt = cross(nrm, tg);
        vd = vec3<f32>(dot(P.cam.xyz, tg), dot(P.cam.xyz, bt), dot(P.cam.xyz, nrm));
        ld = vec3<f32>(dot(P.light_dir.xyz, tg), dot(P.light_dir.xyz, bt), dot(P.light_dir.xyz, nrm));
    }
    var c = vec3<f32>(0.0);
    if (P.mode == 0u) {
        c = phong(x, y, vd, ld);
    } else if (ld.z > 0.0) {
        c = btf(x, y, vd, ld);
    }
    output[t] = to_srgb8(c.x) | (to_srgb8(c.y) << 8u) | (to_srgb8(c.z) << 16u) | 0xFF000000u;
}
