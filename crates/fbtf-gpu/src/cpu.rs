//! CPU references of the kernels: the same operations as the WGSL shaders, in `f32`, in the
//! same order, so the GPU results can be checked against them.

use fbtf_quant::AppearanceScheme;

use fbtf::Direction;
use fbtf::colour::srgb8_table;

use crate::material::{Material, VdimGridData};

#[inline]
fn wrapi(i: i32, n: usize) -> usize {
    i.rem_euclid(n as i32) as usize
}

#[inline]
fn lerp3(tx: f32, ty: f32, s00: [f32; 3], s10: [f32; 3], s01: [f32; 3], s11: [f32; 3]) -> [f32; 3] {
    let mut o = [0.0; 3];
    for k in 0..3 {
        o[k] = (1.0 - ty) * ((1.0 - tx) * s00[k] + tx * s10[k])
            + ty * ((1.0 - tx) * s01[k] + tx * s11[k]);
    }
    o
}

/// Bilinear lookup of loaded view `v`, light `l` at flat coordinates `uv` with periodic wrap
/// (thesis eq. 5.1; continuous texel coordinate `u·Wf − ½`, spec §2.5).
pub fn flat_bilinear(m: &Material, v: usize, l: usize, uv: [f32; 2]) -> [f32; 3] {
    let FlatCell {
        a0,
        a1,
        b0,
        b1,
        tx,
        ty,
    } = flat_cell(m, uv);
    lerp3(
        tx,
        ty,
        m.sample(v, l, a0, b0),
        m.sample(v, l, a1, b0),
        m.sample(v, l, a0, b1),
        m.sample(v, l, a1, b1),
    )
}

/// The four flat texels around `uv` (periodic) and the weights towards the second of each pair.
struct FlatCell {
    a0: usize,
    a1: usize,
    b0: usize,
    b1: usize,
    tx: f32,
    ty: f32,
}

fn flat_cell(m: &Material, uv: [f32; 2]) -> FlatCell {
    let fx = uv[0] * m.flat_width as f32 - 0.5;
    let fy = uv[1] * m.flat_height as f32 - 0.5;
    let (x0, y0) = (fx.floor(), fy.floor());
    let a0 = wrapi(x0 as i32, m.flat_width);
    let b0 = wrapi(y0 as i32, m.flat_height);
    FlatCell {
        a0,
        a1: (a0 + 1) % m.flat_width,
        b0,
        b1: (b0 + 1) % m.flat_height,
        tx: fx - x0,
        ty: fy - y0,
    }
}

/// `R(i, j)`.
#[inline]
pub fn vref(m: &Material, i: usize, j: usize) -> [f32; 2] {
    let k = (j * m.width + i) * 2;
    [m.vdim_ref[k], m.vdim_ref[k + 1]]
}

/// `Δ_v(i, j)` of loaded view `v`.
#[inline]
pub fn voff(m: &Material, v: usize, i: usize, j: usize) -> [f32; 2] {
    let k = ((v * m.height + j) * m.width + i) * 2;
    [m.vdim_offset[k], m.vdim_offset[k + 1]]
}

#[inline]
fn unwrap(r: [f32; 2], r0: [f32; 2]) -> [f32; 2] {
    [
        r[0] - (r[0] - r0[0] + 0.5).floor(),
        r[1] - (r[1] - r0[1] + 0.5).floor(),
    ]
}

#[inline]
fn add(a: [f32; 2], b: [f32; 2]) -> [f32; 2] {
    [a[0] + b[0], a[1] + b[1]]
}

struct Corners {
    i0: usize,
    i1: usize,
    j0: usize,
    j1: usize,
    tx: f32,
    ty: f32,
}

fn corners(m: &Material, x: f32, y: f32) -> Corners {
    let fx = x * m.width as f32 - 0.5;
    let fy = y * m.height as f32 - 0.5;
    let (x0, y0) = (fx.floor(), fy.floor());
    let i0 = wrapi(x0 as i32, m.width);
    let j0 = wrapi(y0 as i32, m.height);
    Corners {
        tx: fx - x0,
        ty: fy - y0,
        i0,
        j0,
        i1: (i0 + 1) % m.width,
        j1: (j0 + 1) % m.height,
    }
}

fn bilerp2(c: &Corners, q: [[f32; 2]; 4]) -> [f32; 2] {
    let (tx, ty) = (c.tx, c.ty);
    let mut o = [0.0; 2];
    for k in 0..2 {
        o[k] = (1.0 - ty) * ((1.0 - tx) * q[0][k] + tx * q[1][k])
            + ty * ((1.0 - tx) * q[2][k] + tx * q[3][k]);
    }
    o
}

fn vdim_corners(m: &Material, c: &Corners, off: impl Fn(usize, usize) -> [f32; 2]) -> [f32; 2] {
    let r00 = vref(m, c.i0, c.j0);
    let q = [
        add(r00, off(c.i0, c.j0)),
        add(unwrap(vref(m, c.i1, c.j0), r00), off(c.i1, c.j0)),
        add(unwrap(vref(m, c.i0, c.j1), r00), off(c.i0, c.j1)),
        add(unwrap(vref(m, c.i1, c.j1), r00), off(c.i1, c.j1)),
    ];
    bilerp2(c, q)
}

/// Unwrapped flat coordinates of loaded view `v` at reference-plane point `(x, y)` (tile units):
/// bilinear over the four nearest reference texels of `R + Δ_v`, each `R` unwrapped to the
/// period of the first.
pub fn vdim_at(m: &Material, v: usize, x: f32, y: f32) -> [f32; 2] {
    let c = corners(m, x, y);
    vdim_corners(m, &c, |i, j| voff(m, v, i, j))
}

/// Kernel 1: the classic image of loaded view `v` under light `l`, `[H, W]` linear RGB:
/// `BTF_{v,l}(i, j) = FlatBTF_{v,l}(R(i, j) + Δ_v(i, j))`.
pub fn reconstruct(m: &Material, v: usize, l: usize) -> Vec<[f32; 3]> {
    let mut out = Vec::with_capacity(m.width * m.height);
    for j in 0..m.height {
        for i in 0..m.width {
            out.push(flat_bilinear(m, v, l, add(vref(m, i, j), voff(m, v, i, j))));
        }
    }
    out
}

/// Position of a view in a VDIM grid: `(s, t, a0, α, b0, β)`.
struct GridPos {
    s: f32,
    t: f32,
    a0: usize,
    al: f32,
    b0: usize,
    be: f32,
}

fn grid_pos(g: &VdimGridData, theta: f32, phi: f32) -> GridPos {
    let th = theta.clamp(0.0, g.theta_max_deg);
    let s = th / g.theta_max_deg * (g.n_theta - 1) as f32;
    let a0 = (s.floor() as usize).min(g.n_theta - 2);
    let ph = phi - 360.0 * (phi / 360.0).floor();
    let t = ph / 360.0 * g.n_phi as f32;
    let fl = t.floor();
    GridPos {
        s,
        t,
        a0,
        al: s - a0 as f32,
        b0: (fl as usize) % g.n_phi,
        be: t - fl,
    }
}

fn finish_delta(d: f32, dx: f32, dy: f32, phi: f32) -> [f32; 2] {
    let len = (dx * dx + dy * dy).sqrt();
    let (ux, uy) = if len < 1e-6 {
        let r = phi.to_radians();
        (r.cos(), r.sin())
    } else {
        (dx / len, dy / len)
    };
    [d * ux, d * uy]
}

/// Kernel 2: `Δ` at reference texel `(i, j)` for the view `(θ, φ)` in degrees, interpolated in
/// the VDIM grid by the rule of spec §9.4 (`d` bilinear, `δ` bilinear then normalized).
pub fn grid_offset(
    g: &VdimGridData,
    w: usize,
    h: usize,
    i: usize,
    j: usize,
    theta: f32,
    phi: f32,
) -> [f32; 2] {
    let p = grid_pos(g, theta, phi);
    let at = |a: usize, b: usize| g.data[((a * g.n_phi + b % g.n_phi) * h + j) * w + i];
    let (s00, s01) = (at(p.a0, p.b0), at(p.a0, p.b0 + 1));
    let (s10, s11) = (at(p.a0 + 1, p.b0), at(p.a0 + 1, p.b0 + 1));
    let (al, be) = (p.al, p.be);
    let mut mm = [0.0f32; 3];
    for k in 0..3 {
        mm[k] = (1.0 - al) * ((1.0 - be) * s00[k] + be * s01[k])
            + al * ((1.0 - be) * s10[k] + be * s11[k]);
    }
    finish_delta(mm[0], mm[1], mm[2], phi)
}

/// The grid texture coordinates `(u, v)` in `[0, 1]²` of the filtered fetch of spec §9.4's GPU
/// packing, for reference texel `(i, j)` of a `W × H` grid.
pub fn grid_uv(
    g: &VdimGridData,
    w: usize,
    h: usize,
    i: usize,
    j: usize,
    theta: f32,
    phi: f32,
) -> [f32; 2] {
    let p = grid_pos(g, theta, phi);
    [
        ((i * g.n_theta) as f32 + 0.5 + p.s) / (w * g.n_theta) as f32,
        ((j * (g.n_phi + 1)) as f32 + 0.5 + p.t) / (h * (g.n_phi + 1)) as f32,
    ]
}

/// The GPU packing of a VDIM grid (spec §9.4): a `(W·Gθ) × (H·(Gφ+1))` image of `(d, δx, δy, 0)`,
/// row-major, reference texel `(i, j)` owning the block at `(i·Gθ, j·(Gφ+1))`, the first φ
/// column repeated as column `Gφ`.
pub fn pack_grid(g: &VdimGridData, w: usize, h: usize) -> Vec<[f32; 4]> {
    let tw = w * g.n_theta;
    let th = h * (g.n_phi + 1);
    let mut out = vec![[0.0f32; 4]; tw * th];
    for j in 0..h {
        for i in 0..w {
            for p in 0..g.n_theta {
                for q in 0..=g.n_phi {
                    let s = g.data[((p * g.n_phi + q % g.n_phi) * h + j) * w + i];
                    out[(j * (g.n_phi + 1) + q) * tw + i * g.n_theta + p] = [s[0], s[1], s[2], 0.0];
                }
            }
        }
    }
    out
}

/// One decoded appearance word: the normal, the 8-bit sRGB colour, and whether the normal code
/// is used by the scheme (otherwise the normal is `(0, 0, 0)`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Decoded {
    /// Unit normal (zero for an invalid word).
    pub normal: [f32; 3],
    /// 8-bit sRGB colour.
    pub rgb: [u8; 3],
    /// Whether the word's normal code is used by the scheme.
    pub valid: bool,
}

/// Kernel 3: decodes words with `fbtf-quant` (the reference the GPU kernel must match bit for
/// bit); invalid words keep their colour and get a zero normal.
pub fn dequantize(scheme: AppearanceScheme, words: &[u32]) -> Vec<Decoded> {
    words
        .iter()
        .map(|&w| match scheme.decode(w) {
            Ok((normal, rgb)) => Decoded {
                normal,
                rgb,
                valid: true,
            },
            Err(_) => Decoded {
                normal: [0.0; 3],
                rgb: scheme.colour.decode_rgb8(fbtf_quant::unpack(w).1),
                valid: false,
            },
        })
        .collect()
}

/// Kernel 4: the BTF at reference-plane point `(x, y)` (tile units) for a local view and light
/// direction (unit vectors, `+z` out of the surface): the three neighbour views × three
/// neighbour lights of the triangulations with their barycentric weights, each view through its
/// own VDIM, each sample bilinear in flat space.
pub fn btf_sample(m: &Material, x: f32, y: f32, vd: [f32; 3], ld: [f32; 3]) -> [f32; 3] {
    let (vi, vw) = m.view_mesh.locate([vd[0], vd[1]]);
    let (li, lw) = m.light_mesh.locate([ld[0], ld[1]]);
    let mut c = [0.0f32; 3];
    if m.format == crate::TexelFormat::Factors {
        for k in 0..3 {
            if vw[k] == 0.0 {
                continue;
            }
            let uv = vdim_at(m, vi[k] as usize, x, y);
            let s = factor_view(m, vi[k] as usize, li, lw, uv);
            for ch in 0..3 {
                c[ch] += vw[k] * s[ch];
            }
        }
        return c;
    }
    for k in 0..3 {
        if vw[k] == 0.0 {
            continue;
        }
        let uv = vdim_at(m, vi[k] as usize, x, y);
        for q in 0..3 {
            if lw[q] == 0.0 {
                continue;
            }
            let s = flat_bilinear(m, vi[k] as usize, li[q] as usize, uv);
            let w = vw[k] * lw[q];
            for ch in 0..3 {
                c[ch] += w * s[ch];
            }
        }
    }
    c
}

/// The three lights of one view of a factorized material at flat coordinates `uv`, blended with
/// weights `lw` (annex FZ.2.5): each spatial factor is filtered bilinearly once (periodic wrap,
/// as [`flat_bilinear`]) and shared by the three lights; each light's sum is then turned into
/// RGB and linear values. Filtering the factors filters the transfer-domain samples, not the
/// linear ones: this is the renderer's sampling of a compressed file.
///
/// With `factor_visibility` (annex FZ.1.7) each light's shares at the four texels are filtered
/// with the same weights and multiply its RGB values before the transfer (FZ.2.2a): a product
/// of two filtered quantities, equal to filtering the decoded samples inside regions of constant
/// visibility only (FZ.2.5), exact at texel centres.
#[allow(clippy::needless_range_loop)] // channel, component and light index parallel arrays
pub fn factor_view(m: &Material, v: usize, li: [u32; 3], lw: [f32; 3], uv: [f32; 2]) -> [f32; 3] {
    let f = &m.factors;
    let (fw, fh) = (m.flat_width, m.flat_height);
    let FlatCell {
        a0,
        a1,
        b0,
        b1,
        tx,
        ty,
    } = flat_cell(m, uv);
    let (nv, nl) = (m.views.len(), m.lights.len());
    let c = m.channels.min(3);
    let word = |i: usize| f32::from_bits(m.reflectance[i]);
    let mut y = [[0f32; 3]; 3];
    for ch in 0..c {
        for k in 0..f.components[ch] as usize {
            let base = f.spatial_offset + (ch * f.n + k) * fh * fw;
            let s00 = word(base + b0 * fw + a0);
            let s10 = word(base + b0 * fw + a1);
            let s01 = word(base + b1 * fw + a0);
            let s11 = word(base + b1 * fw + a1);
            let s = (1.0 - ty) * ((1.0 - tx) * s00 + tx * s10) + ty * ((1.0 - tx) * s01 + tx * s11);
            let row = ((ch * f.n + k) * nv + v) * nl;
            for q in 0..3 {
                y[q][ch] += word(row + li[q] as usize) * s;
            }
        }
    }
    let mut sh = [1f32; 3];
    if f.visibility_offset.is_some() {
        for q in 0..3 {
            let l = li[q] as usize;
            let q00 = m.factor_share(l, a0, b0);
            let q10 = m.factor_share(l, a1, b0);
            let q01 = m.factor_share(l, a0, b1);
            let q11 = m.factor_share(l, a1, b1);
            sh[q] = (1.0 - ty) * ((1.0 - tx) * q00 + tx * q10) + ty * ((1.0 - tx) * q01 + tx * q11);
        }
    }
    let d: Vec<[f32; 3]> = y
        .iter()
        .zip(sh)
        .map(|(yq, k)| m.factor_decode(*yq, k))
        .collect();
    std::array::from_fn(|ch| lw[0] * d[0][ch] + lw[1] * d[1][ch] + lw[2] * d[2][ch])
}

/// `(θ, φ)` in degrees of a unit vector ([`Direction::from_vector`]).
pub fn dir_angles(d: [f32; 3]) -> [f32; 2] {
    let a = Direction::from_vector(d.map(f64::from));
    [a.theta as f32, a.phi as f32]
}

/// Flat coordinates for any local view: through the VDIM grid if the material has one, else
/// the three neighbour views' VDIMs blended with their weights.
pub fn vdim_any(m: &Material, x: f32, y: f32, vd: [f32; 3]) -> [f32; 2] {
    if let Some(g) = &m.vdim_grid {
        let a = dir_angles(vd);
        let c = corners(m, x, y);
        return vdim_corners(m, &c, |i, j| {
            grid_offset(g, m.width, m.height, i, j, a[0], a[1])
        });
    }
    let (vi, vw) = m.view_mesh.locate([vd[0], vd[1]]);
    let mut uv = [0.0f32; 2];
    for k in 0..3 {
        if vw[k] != 0.0 {
            let q = vdim_at(m, vi[k] as usize, x, y);
            uv[0] += vw[k] * q[0];
            uv[1] += vw[k] * q[1];
        }
    }
    uv
}

fn texel_appearance(m: &Material, a: usize, b: usize) -> ([f32; 3], [f32; 3]) {
    let w = m.appearance[b * m.flat_width + a];
    match m.scheme.decode(w) {
        Ok((n, rgb)) => {
            let lut = srgb8_table();
            (n, rgb.map(|c| lut[c as usize]))
        }
        Err(_) => ([0.0, 0.0, 1.0], [0.0; 3]),
    }
}

/// Phong shading of the quantized normal and albedo (the thesis's test renderer), looked up
/// bilinearly in flat space through the VDIM of the local view.
pub fn phong(m: &Material, x: f32, y: f32, vd: [f32; 3], ld: [f32; 3]) -> [f32; 3] {
    let uv = vdim_any(m, x, y, vd);
    let fx = uv[0] * m.flat_width as f32 - 0.5;
    let fy = uv[1] * m.flat_height as f32 - 0.5;
    let (x0, y0) = (fx.floor(), fy.floor());
    let (tx, ty) = (fx - x0, fy - y0);
    let a0 = wrapi(x0 as i32, m.flat_width);
    let b0 = wrapi(y0 as i32, m.flat_height);
    let a1 = (a0 + 1) % m.flat_width;
    let b1 = (b0 + 1) % m.flat_height;
    let (n00, c00) = texel_appearance(m, a0, b0);
    let (n10, c10) = texel_appearance(m, a1, b0);
    let (n01, c01) = texel_appearance(m, a0, b1);
    let (n11, c11) = texel_appearance(m, a1, b1);
    let nn = lerp3(tx, ty, n00, n10, n01, n11);
    let alb = lerp3(tx, ty, c00, c10, c01, c11);
    let len = (nn[0] * nn[0] + nn[1] * nn[1] + nn[2] * nn[2])
        .sqrt()
        .max(1e-12);
    let n = nn.map(|x| x / len);
    let mut c = alb.map(|a| 0.03 * a);
    let nl = n[0] * ld[0] + n[1] * ld[1] + n[2] * ld[2];
    if nl > 0.0 && ld[2] > 0.0 {
        let r = [
            2.0 * nl * n[0] - ld[0],
            2.0 * nl * n[1] - ld[1],
            2.0 * nl * n[2] - ld[2],
        ];
        let s = (r[0] * vd[0] + r[1] * vd[1] + r[2] * vd[2])
            .max(0.0)
            .powf(32.0);
        for k in 0..3 {
            c[k] += nl * alb[k] + 0.2 * s;
        }
    }
    c
}
