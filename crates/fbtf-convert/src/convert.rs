//! Classic BTF → Flat-BTF (thesis §5.4, Algorithm 1), streamed view by view.

use std::path::Path;
use std::time::Instant;

use glam::DVec2;
use rayon::prelude::*;
use serde::Serialize;

use fbtf::{
    ArraySpec, DType, Direction, DirectionSet, Metadata, Provenance, Resolution, SampleEncoding,
    Samples, Writer, layers,
};
use fbtf_meso::{
    Direction as MDir, FlatMap, Heightfield, HeightfieldTracer, MeshTracer, Mesostructure as _,
    SubTexel, TileMesh, VdimOptions, vdim_map,
};

use fbtf_classic::Catalog;
use fbtf_classic::image_io::Image;

use crate::Error;
use crate::orient::Frame;

/// The mesostructure used to build the VDIM.
#[derive(Clone, Debug)]
pub enum Meso {
    /// A heightfield (heights in tile widths at texel centres), identity parameterization.
    Height(Heightfield),
    /// A tile mesh with per-vertex flat coordinates (its parameterization).
    Mesh(TileMesh, Vec<DVec2>),
}

impl Meso {
    /// A flat relief (zero heights) on a `w × h` grid: no parallax, VDIM = identity.
    pub fn flat(w: usize, h: usize) -> Meso {
        Meso::Height(Heightfield::flat(w.max(1), h.max(1), 0.0))
    }
}

/// Options of [`convert`].
#[derive(Clone, Debug)]
pub struct ConvertOptions {
    /// Sample encoding of the output: `U8Srgb` or `F16Linear`.
    pub encoding: SampleEncoding,
    /// Extra resolution levels `1..=levels` (spec §9.8).
    pub levels: u32,
    /// Rays per reference texel per axis for the VDIM (2 gives 2×2, averaged). The default, 1,
    /// casts the ray of the pixel's centre, where its colour was taken: an average of 2×2 hits
    /// across an occluding edge lands on surface the pixel does not show (docs/masks.md).
    pub rays_per_axis: u32,
    /// Accumulated splat weight from which a flat texel counts as defined. The default, 0.005,
    /// counts every texel a pixel's tent reaches (docs/masks.md: with one ray per pixel, the
    /// texels no tent reaches are those the view does not see).
    pub defined_weight: f32,
    /// Classic pixels resampled into a flat texel (each pixel's splat counted as one pixel
    /// spread over its footprint) from which the flat texel counts as defined: excludes samples
    /// seen so obliquely that a flat texel holds a fraction of a pixel. 0 disables the test.
    /// `None` chooses per relief: [`FOLD_MIN_PIXELS`] for a mesh that folds (see
    /// [`FOLD_OVERHANG`]), 0 (off) otherwise; 0.13 was the default with 2 × 2 rays per pixel
    /// (docs/masks.md).
    pub min_pixels: Option<f32>,
    /// A reference pixel whose VDIM jumps to one of its four neighbours by more than this many
    /// times its own footprint (in flat texels) lies across a depth discontinuity (its colour
    /// mixes two surfaces): it is not resampled. `f64::INFINITY` (the default) disables the
    /// test, which measured worse (docs/masks.md).
    pub edge_jump: f64,
    /// How far a pixel's tent may reach, as a multiple of the view's `1/cos θ` (at most 4
    /// texels): the tent's radius is the VDIM's local stretch, clamped to `[1, tent_reach ·
    /// min(1/cos θ, 4)]`. A wall tilted away from the view is stretched beyond `1/cos θ`; a reach
    /// above 1 defines the texels such a pixel covers. The default, [`TENT_REACH`], is measured
    /// in docs/masks.md.
    pub tent_reach: f64,
    /// Where a flat texel gathers at least this weight from one-texel (bilinear) tents, its
    /// values come from those tents instead of the footprint-wide ones; which texels are
    /// defined does not change (the wide tents decide). `f32::INFINITY` disables it; `None`
    /// chooses per relief: [`SHARP_WEIGHT`] for a heightfield, off for a mesh (docs/masks.md).
    pub sharp_weight: Option<f32>,
    /// Where the linear interpolant of a view's pixels over its mapped reference grid covers a
    /// defined flat texel, the texel's values come from it (the barycentric blend of the three
    /// pixels around it) instead of the tents; which texels are defined does not change. A
    /// triangle of the grid with an edge longer than this many times the view's largest tent
    /// radius (`1/cos θ`, at most 4 texels), or turned over, spans an occlusion and is not used.
    /// `f64::INFINITY` disables it. The default, [`LINEAR_EDGE`], is measured in docs/masks.md.
    pub linear_edge: f64,
    /// Passes of back-projection after the resampling: each pixel's residual against its
    /// bilinear lookup at its VDIM target (the rebuild of spec §9.3) is spread back onto the
    /// four flat texels it reads, by their bilinear weights, normalized per texel. Lowers the
    /// rebuild error and raises the spread across views a little; 0 disables it. `None` chooses
    /// per relief: 1, or 0 for a mesh that folds (see [`FOLD_OVERHANG`]), where the spread it
    /// adds at the overhangs' rims outweighs its gain (docs/masks.md).
    pub refine: Option<usize>,
    /// How undefined samples are filled.
    pub fill: Fill,
    /// Material name.
    pub material: String,
    /// The command line, for the provenance.
    pub command: String,
    /// How the mesostructure was obtained, for the provenance (e.g. `height map h.png, scale 0.08`).
    pub meso_note: String,
    /// Height (tile widths) of the plane the input images are registered to (spec §2.2); VDIM
    /// rays start from it. 0: the sample's base.
    pub reference_plane: f64,
    /// The frame the source images and directions are in (spec §2.7): they are mapped into the
    /// spec's frame before anything else, and the frame is recorded as
    /// `provenance.source_frame`.
    pub frame: Frame,
    /// How the frame was chosen (the evidence of a detection, or that it was forced), kept in
    /// the provenance's `convert.orientation`.
    pub frame_note: Option<serde_json::Value>,
}

impl Default for ConvertOptions {
    fn default() -> Self {
        ConvertOptions {
            encoding: SampleEncoding::U8Srgb,
            levels: 0,
            rays_per_axis: 1,
            defined_weight: 0.005,
            min_pixels: None,
            edge_jump: f64::INFINITY,
            tent_reach: TENT_REACH,
            sharp_weight: None,
            linear_edge: LINEAR_EDGE,
            refine: None,
            fill: Fill::Views,
            material: "material".into(),
            command: String::new(),
            meso_note: String::new(),
            reference_plane: 0.0,
            frame: Frame::Spec,
            frame_note: None,
        }
    }
}

/// The filler of undefined samples.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub enum Fill {
    /// [`fbtf::fill::ViewFill`]: the texel's mean over the views that define it, push-pull where
    /// no view does (two passes: the first keeps the views it made in a temporary file).
    Views,
    /// [`fbtf::fill::push_pull`] per view from the neighbouring texels of the same view.
    PushPull,
}

/// Seconds spent per stage, summed over views. Decoding, VDIM, scattering, push-pull and the
/// compression of each view's level-0 reflectance tiles run on the converting thread; appending
/// finished views and their coarser levels runs on the writer thread at the same time, so the
/// stages add up to more than the total.
#[derive(Clone, Debug, Default, Serialize)]
pub struct StageTimes {
    /// Reading and decoding images.
    pub decode_s: f64,
    /// Ray casting the VDIM.
    pub vdim_s: f64,
    /// Scattering reference texels into flat space.
    pub scatter_s: f64,
    /// Filling undefined samples (both passes of the view filler, or push-pull).
    pub pushpull_s: f64,
    /// Resolution levels.
    pub levels_s: f64,
    /// Encoding and writing tiles, and committing the file: the level-0 reflectance compressed
    /// on the converting thread plus what the writer thread spends.
    pub write_s: f64,
    /// The converting thread waiting for the writer thread to take a finished view (the part of
    /// the writing that is not overlapped).
    pub write_wait_s: f64,
    /// Wall time of the view filler's first pass (every view made once, its defined samples
    /// gathered), included in the stages above; 0 with push-pull.
    pub first_pass_s: f64,
}

/// Per-view result.
#[derive(Clone, Debug, Serialize)]
pub struct ViewSummary {
    /// View `[θ, φ]` in degrees.
    pub view: [f64; 2],
    /// Fraction of flat texels that are undefined (mask 0) at level 0.
    pub masked_fraction: f64,
    /// Largest VDIM offset length in this view, in flat texels.
    pub max_offset_texels: f64,
}

/// What [`convert`] did.
#[derive(Clone, Debug, Serialize)]
pub struct ConvertSummary {
    /// Views.
    pub views: usize,
    /// Lights.
    pub lights: usize,
    /// Reference width and height.
    pub size: [usize; 2],
    /// Output encoding.
    pub encoding: String,
    /// Time per stage.
    pub times: StageTimes,
    /// Total conversion time (after the scan), seconds.
    pub total_s: f64,
    /// Per view.
    pub per_view: Vec<ViewSummary>,
    /// Pairs filled from the nearest light.
    pub filled_pairs: usize,
}

/// Either tracer behind one interface.
enum Tracer {
    H(HeightfieldTracer),
    M(MeshTracer),
}

impl Tracer {
    fn new(meso: &Meso) -> Tracer {
        match meso {
            Meso::Height(hfld) => Tracer::H(HeightfieldTracer::with_flat_map(
                hfld.clone(),
                FlatMap::Identity,
            )),
            Meso::Mesh(m, uv) => Tracer::M(MeshTracer::new(m.clone(), Some(uv.clone()))),
        }
    }
    fn map(&self, view: MDir, opts: &VdimOptions) -> Vec<DVec2> {
        match self {
            Tracer::H(t) => vdim_map(t, view, opts).0,
            Tracer::M(t) => vdim_map(t, view, opts).0,
        }
    }
    fn max_height(&self) -> f64 {
        match self {
            Tracer::H(t) => t.z_range().1,
            Tracer::M(t) => t.z_range().1,
        }
    }
}

fn tent(d: f64) -> f64 {
    (1.0 - d.abs()).max(0.0)
}

/// The map at reference pixel `(i, j)` of the periodic grid, unwrapped: a pixel `k` periods
/// away maps `k` flat periods away.
#[inline]
fn unwrapped(map: &[DVec2], (w, h): (usize, usize), i: i64, j: i64) -> DVec2 {
    let (wi, hi) = (w as i64, h as i64);
    if (0..wi).contains(&i) && (0..hi).contains(&j) {
        // inside the tile: no period to add (and no division)
        return map[j as usize * w + i as usize];
    }
    let (ii, jj) = (i.rem_euclid(wi), j.rem_euclid(hi));
    let shift = DVec2::new(((i - ii) / wi) as f64, ((j - jj) / hi) as f64);
    map[jj as usize * w + ii as usize] + shift
}

/// The smaller in magnitude of two differences (a one-sided slope across an occlusion jump).
fn minmod(a: f64, b: f64) -> f64 {
    if a.abs() < b.abs() { a } else { b }
}

/// Splat lists: for each reference texel, the flat texels it reaches and their weights.
///
/// `map` holds unwrapped flat coordinates per reference texel (`[H, W]`). The footprint of
/// reference texel `(i, j)` in flat texels is the local derivative of the map (the smaller
/// one-sided difference per axis, so that occlusion jumps do not widen it), at least one flat
/// texel and at most `r_max`; the filter is a separable tent of that radius centred on the mapped
/// point, periodic in flat space. A flat map equal to the texel centres (flat relief) therefore
/// gives weight 1 to exactly one flat texel.
fn splats(
    map: &[DVec2],
    w: usize,
    h: usize,
    wf: usize,
    hf: usize,
    r_max: f64,
    edge_jump: f64,
) -> Splats {
    let at = |i: i64, j: i64| unwrapped(map, (w, h), i, j);
    // one row of reference texels per task: its lists end to end, and where each ends
    type Row = (Vec<u32>, Vec<(u32, f32)>);
    let rows: Vec<Row> = (0..h)
        .into_par_iter()
        .map(|j| {
            let mut ends = Vec::with_capacity(w);
            let mut out = Vec::new();
            for i in 0..w {
                let (i, j) = (i as i64, j as i64);
                let c = at(i, j);
                let dx = minmod(at(i + 1, j).x - c.x, c.x - at(i - 1, j).x);
                let dy = minmod(at(i, j + 1).x - c.x, c.x - at(i, j - 1).x);
                let ex = minmod(at(i + 1, j).y - c.y, c.y - at(i - 1, j).y);
                let ey = minmod(at(i, j + 1).y - c.y, c.y - at(i, j - 1).y);
                let sx = dx.abs().max(dy.abs()) * wf as f64;
                let sy = ex.abs().max(ey.abs()) * hf as f64;
                if edge_jump.is_finite() {
                    // The longest step to a neighbour against the local footprint: a pixel at a
                    // depth discontinuity has one neighbour on the other surface.
                    let step = [(1, 0), (-1, 0), (0, 1), (0, -1)]
                        .iter()
                        .map(|&(a, b)| {
                            let d = at(i + a, j + b) - c;
                            (d.x * wf as f64).hypot(d.y * hf as f64)
                        })
                        .fold(0.0, f64::max);
                    if step > edge_jump * sx.max(sy).max(1.0) {
                        ends.push(out.len() as u32);
                        continue;
                    }
                }
                let rx = sx.clamp(1.0, r_max);
                let ry = sy.clamp(1.0, r_max);
                let fx = c.x * wf as f64 - 0.5;
                let fy = c.y * hf as f64 - 0.5;
                let (a0, a1) = ((fx - rx).floor() as i64, (fx + rx).ceil() as i64);
                let (b0, b1) = ((fy - ry).floor() as i64, (fy + ry).ceil() as i64);
                for b in b0..=b1 {
                    let wy = tent((b as f64 - fy) / ry);
                    if wy <= 1e-9 {
                        continue;
                    }
                    for a in a0..=a1 {
                        let wx = tent((a as f64 - fx) / rx);
                        if wx <= 1e-9 {
                            continue;
                        }
                        let (aa, bb) = (
                            a.rem_euclid(wf as i64) as usize,
                            b.rem_euclid(hf as i64) as usize,
                        );
                        out.push(((bb * wf + aa) as u32, (wx * wy) as f32));
                    }
                }
                ends.push(out.len() as u32);
            }
            (ends, out)
        })
        .collect();
    let total: usize = rows.iter().map(|r| r.1.len()).sum();
    let mut sp = Splats {
        start: Vec::with_capacity(w * h + 1),
        entries: Vec::with_capacity(total),
    };
    sp.start.push(0);
    for (ends, out) in rows {
        let base = sp.entries.len() as u32;
        sp.start.extend(ends.iter().map(|&e| base + e));
        sp.entries.extend_from_slice(&out);
    }
    sp
}

/// Per reference texel, the `(flat texel, weight)` pairs of its splat ([`splats`]), stored end
/// to end: texel `r`'s are `entries[start[r]..start[r + 1]]`.
struct Splats {
    start: Vec<u32>,
    entries: Vec<(u32, f32)>,
}

impl Splats {
    /// Reference texels.
    fn len(&self) -> usize {
        self.start.len() - 1
    }

    /// Each reference texel's pairs, in order.
    fn iter(&self) -> impl Iterator<Item = &[(u32, f32)]> {
        self.start
            .windows(2)
            .map(|s| &self.entries[s[0] as usize..s[1] as usize])
    }
}

impl std::ops::Index<usize> for Splats {
    type Output = [(u32, f32)];
    fn index(&self, r: usize) -> &[(u32, f32)] {
        &self.entries[self.start[r] as usize..self.start[r + 1] as usize]
    }
}

/// The linear interpolant of a view's pixels over its mapped reference grid: each quad of four
/// neighbouring reference pixels, mapped into flat space by the view's VDIM (`map`, unwrapped
/// flat coordinates per reference texel `[H, W]`), is split into two triangles, and every flat
/// texel centre inside a triangle takes the barycentric blend of its three pixels. Exact for a
/// reflectance linear over the surface, where the tents' normalized average is biased towards
/// the side with more pixels. A triangle across an occlusion (turned over against the view's
/// prevailing orientation, or with an edge longer than `max_edge` flat texels) covers surface
/// the view does not see and is left out. Returns per flat texel the `(pixel, weight)` triples
/// that make it, empty where no triangle covers it; a texel on a shared edge averages its
/// triangles.
fn linear_interpolant(
    map: &[DVec2],
    (w, h): (usize, usize),
    (wf, hf): (usize, usize),
    max_edge: f64,
) -> Vec<Vec<(u32, f32)>> {
    let at = |i: i64, j: i64| -> DVec2 {
        let m = unwrapped(map, (w, h), i, j);
        DVec2::new(m.x * wf as f64 - 0.5, m.y * hf as f64 - 0.5)
    };
    let src = |i: i64, j: i64| -> u32 {
        (j.rem_euclid(h as i64) as usize * w + i.rem_euclid(w as i64) as usize) as u32
    };
    let tri_area = |a: DVec2, b: DVec2, c: DVec2| (b - a).perp_dot(c - a);
    // the prevailing orientation of the mapped grid (a flat parameterization may mirror it): the
    // sign most triangles have (not their summed area, which a few long ones across a jump or
    // the wrap of a mirrored map would decide)
    let orientation: f64 = (0..h as i64)
        .into_par_iter()
        .map(|j| {
            (0..w as i64)
                .map(|i| tri_area(at(i, j), at(i + 1, j), at(i + 1, j + 1)).signum())
                .sum::<f64>()
        })
        .sum::<f64>()
        .signum();
    if orientation == 0.0 {
        return vec![Vec::new(); wf * hf];
    }
    // (flat texel, three pixels, their weights) per covered texel centre, in parallel over rows
    let hits: Vec<(u32, [u32; 3], [f32; 3])> = (0..h as i64)
        .into_par_iter()
        .flat_map_iter(|j| {
            let mut out = Vec::new();
            for i in 0..w as i64 {
                let q = [(i, j), (i + 1, j), (i + 1, j + 1), (i, j + 1)];
                for tri in [[0usize, 1, 2], [0, 2, 3]] {
                    let v = tri.map(|k| at(q[k].0, q[k].1));
                    let area = tri_area(v[0], v[1], v[2]) * orientation;
                    if area <= 1e-12 {
                        continue;
                    }
                    let longest = (v[1] - v[0])
                        .length()
                        .max((v[2] - v[1]).length())
                        .max((v[0] - v[2]).length());
                    if longest > max_edge {
                        continue;
                    }
                    let ids = tri.map(|k| src(q[k].0, q[k].1));
                    let lo = v[0].min(v[1]).min(v[2]);
                    let hi = v[0].max(v[1]).max(v[2]);
                    for b in lo.y.ceil() as i64..=hi.y.floor() as i64 {
                        for a in lo.x.ceil() as i64..=hi.x.floor() as i64 {
                            let p = DVec2::new(a as f64, b as f64);
                            // barycentric weights (each the sub-triangle opposite its vertex)
                            let l0 = tri_area(p, v[1], v[2]) * orientation / area;
                            let l1 = tri_area(v[0], p, v[2]) * orientation / area;
                            let l2 = 1.0 - l0 - l1;
                            if l0 < -1e-9 || l1 < -1e-9 || l2 < -1e-9 {
                                continue;
                            }
                            let t = (b.rem_euclid(hf as i64) as usize * wf
                                + a.rem_euclid(wf as i64) as usize)
                                as u32;
                            out.push((t, ids, [l0 as f32, l1 as f32, l2.max(0.0) as f32]));
                        }
                    }
                }
            }
            out
        })
        .collect();
    let mut count = vec![0u32; wf * hf];
    for &(t, _, _) in &hits {
        count[t as usize] += 1;
    }
    let mut out: Vec<Vec<(u32, f32)>> = vec![Vec::new(); wf * hf];
    for (t, ids, lam) in hits {
        let n = count[t as usize] as f32;
        let cell = &mut out[t as usize];
        for (&id, &l) in ids.iter().zip(&lam) {
            if l > 0.0 {
                cell.push((id, l / n));
            }
        }
    }
    out
}

/// 2×2 box reduction of a `[h][w][c]` buffer to `max(1, w/2) × max(1, h/2)`.
fn reduce<T: Copy + Into<f32>>(
    src: &[T],
    w: usize,
    h: usize,
    c: usize,
) -> (Vec<f32>, usize, usize) {
    let (nw, nh) = ((w / 2).max(1), (h / 2).max(1));
    let mut out = vec![0f32; nw * nh * c];
    for b in 0..nh {
        for a in 0..nw {
            let mut n = 0.0;
            for (y, x) in [
                (2 * b, 2 * a),
                (2 * b, 2 * a + 1),
                (2 * b + 1, 2 * a),
                (2 * b + 1, 2 * a + 1),
            ] {
                if x < w && y < h {
                    n += 1.0;
                    for k in 0..c {
                        out[(b * nw + a) * c + k] += src[(y * w + x) * c + k].into();
                    }
                }
            }
            for k in 0..c {
                out[(b * nw + a) * c + k] /= n;
            }
        }
    }
    (out, nw, nh)
}

fn pack_bits(bits: &[bool]) -> Vec<u8> {
    let mut out = vec![0u8; bits.len().div_ceil(8)];
    for (k, &b) in bits.iter().enumerate() {
        if b {
            out[k / 8] |= 1 << (k % 8);
        }
    }
    out
}

struct LevelIds {
    refl: fbtf::ArrayId,
    mask: fbtf::ArrayId,
    vref: fbtf::ArrayId,
    voff: fbtf::ArrayId,
    ref_size: (usize, usize),
    flat_size: (usize, usize),
}

fn c16(n: usize) -> u64 {
    n.min(16) as u64
}
fn c64(n: usize) -> u64 {
    n.min(64) as u64
}

/// Writes the tiles of one view of a `[V, L, Hf, Wf, C]` reflectance array from per-light
/// images already encoded (`[Hf][Wf][3]` samples each), gathering tiles row by row.
fn write_reflectance_view(
    w: &mut Writer,
    id: fbtf::ArrayId,
    v: usize,
    encoded: &[Vec<u8>],
    size: (usize, usize),
) -> fbtf::Result<()> {
    let enc = w.tile_encoder(id)?;
    for t in encode_reflectance_view(&enc, v, encoded, size)? {
        w.write_encoded(id, t)?;
    }
    Ok(())
}

/// The reflectance tiles of view `v` (its samples per light, `encoded`), gathered from the
/// images and compressed in parallel, in the order they are appended.
fn encode_reflectance_view(
    enc: &fbtf::TileEncoder,
    v: usize,
    encoded: &[Vec<u8>],
    (wf, hf): (usize, usize),
) -> fbtf::Result<Vec<fbtf::EncodedTile>> {
    let ch = enc.grid().chunk_shape().to_vec();
    let (cl, cb, ca) = (ch[1] as usize, ch[2] as usize, ch[3] as usize);
    let nl = encoded.len();
    let texel = encoded
        .first()
        .map_or(0, |img| img.len() / (wf * hf).max(1));
    (0..nl.div_ceil(cl))
        .into_par_iter()
        .flat_map_iter(|tl| {
            (0..hf.div_ceil(cb))
                .flat_map(move |tb| (0..wf.div_ceil(ca)).map(move |ta| (tl, tb, ta)))
        })
        .map(|(tl, tb, ta)| {
            let ls = &encoded[tl * cl..((tl + 1) * cl).min(nl)];
            let (a0, a1) = (ta * ca, ((ta + 1) * ca).min(wf));
            let rows = tb * cb..((tb + 1) * cb).min(hf);
            let mut raw = Vec::with_capacity(ls.len() * rows.len() * (a1 - a0) * texel);
            for img in ls {
                for b in rows.clone() {
                    raw.extend_from_slice(&img[(b * wf + a0) * texel..(b * wf + a1) * texel]);
                }
            }
            enc.encode(&[v as u64, tl as u64, tb as u64, ta as u64, 0], &raw)
        })
        .collect()
}

/// Writes `[H, W, k]`-shaped per-view data (`k` f32 values per texel) as tiles of view `v` of an
/// array whose first axis is the view (or with no view axis when `v` is `None`).
fn write_spatial_f32(
    w: &mut Writer,
    id: fbtf::ArrayId,
    v: Option<usize>,
    data: &[f32],
    (cw, chh): (usize, usize),
    k: usize,
) -> fbtf::Result<()> {
    let grid = w.grid(id).clone();
    let cs = grid.chunk_shape().to_vec();
    let off = usize::from(v.is_some());
    let (cb, ca) = (cs[off] as usize, cs[off + 1] as usize);
    for tb in 0..chh.div_ceil(cb) {
        for ta in 0..cw.div_ceil(ca) {
            let mut raw = Vec::new();
            for b in tb * cb..((tb + 1) * cb).min(chh) {
                for a in ta * ca..((ta + 1) * ca).min(cw) {
                    for c in 0..k {
                        raw.extend_from_slice(&data[(b * cw + a) * k + c].to_le_bytes());
                    }
                }
            }
            let mut t = Vec::new();
            if let Some(v) = v {
                t.push(v as u64);
            }
            t.extend([tb as u64, ta as u64]);
            if k > 1 {
                t.push(0);
            }
            w.write_tile(id, &t, &raw)?;
        }
    }
    Ok(())
}

fn write_mask_view(
    w: &mut Writer,
    id: fbtf::ArrayId,
    v: usize,
    mask: &[u8],
    (wf, hf): (usize, usize),
) -> fbtf::Result<()> {
    let cs = w.grid(id).chunk_shape().to_vec();
    let (cb, ca) = (cs[1] as usize, cs[2] as usize);
    for tb in 0..hf.div_ceil(cb) {
        for ta in 0..wf.div_ceil(ca) {
            let mut bits = Vec::new();
            for b in tb * cb..((tb + 1) * cb).min(hf) {
                for a in ta * ca..((ta + 1) * ca).min(wf) {
                    bits.push(mask[b * wf + a] != 0);
                }
            }
            w.write_tile(id, &[v as u64, tb as u64, ta as u64], &pack_bits(&bits))?;
        }
    }
    Ok(())
}

/// `x` reduced to `[0, 1)` in `f32` (a value just below 1 would round up to 1).
fn wrap01(x: f64) -> f32 {
    let y = (x - x.floor()) as f32;
    if y >= 1.0 { 0.0 } else { y }
}

/// Progress of a conversion: a stage name, steps done and steps in all. [`convert`] reports
/// stage `"views"` with `(0, V)` before the first view and `(v, V)` after each (with
/// [`Fill::Views`] first the same for stage `"gathering views for the fill"`); a caller draws
/// it (the `fbtf` tool as a progress bar) or ignores it (`&|_, _, _| {}`).
pub type Progress<'a> = &'a (dyn Fn(&str, usize, usize) + Sync);

/// The view-independent parts of a conversion, made before the first view.
struct Setup {
    tracer: Tracer,
    levels: Vec<LevelIds>,
    /// VDIM options per level.
    vopts: Vec<VdimOptions>,
    /// The zenith map (the VDIM's `R`, spec §9.3) per level.
    zenith: Vec<Vec<DVec2>>,
    /// The defined test and resampling, chosen per relief once.
    rule: MaskRule,
}

/// Converts the images of `catalog` to a Flat-BTF at `out`, with the VDIM of `meso`.
///
/// For each view: decode its images; cast the VDIM (unwrapped flat coordinates per reference
/// texel, spec §9.3); scatter every reference texel's values for all lights into flat space with
/// the footprint filter of `splats` (growing up to `1/cos θ` flat texels at grazing views);
/// normalize by the accumulated weights; flat texels with weight below
/// [`ConvertOptions::defined_weight`] or resampled from fewer than
/// [`ConvertOptions::min_pixels`] classic pixels are undefined (mask 0) and filled
/// ([`ConvertOptions::fill`]); write the view's tiles. With [`Fill::Views`] (the default) there
/// are two passes: the first makes every view once, adds its defined samples to
/// [`fbtf::fill::ViewFill`] and keeps its encoded level-0 samples, mask and map in an anonymous
/// temporary file beside `out` (about `V · L · W · H · 3` samples of the output encoding: 1.3 GB
/// for a 256² × 81 × 81 material in `u8_srgb`; deleted when the conversion ends or crashes); the
/// second reads the views back, fills their undefined samples and writes them. The coarser
/// levels (§9.8) are reduced from the level-0 samples as stored. The tiles of a finished view
/// are compressed and written on a writer thread while the next view is made, in view order (the
/// file is the one a single thread would write); at most three views are held at a time (one
/// being made, one queued, one being written). The flat grid equals the reference grid. The file
/// is committed atomically at the end. Progress goes to `progress` (stage `"gathering views for
/// the fill"`, then `"views"`, from the writer thread after each view is written).
pub fn convert(
    catalog: &Catalog,
    meso: &Meso,
    out: &Path,
    opts: &ConvertOptions,
    progress: Progress<'_>,
) -> Result<ConvertSummary, Error> {
    let started = Instant::now();
    let (w, h) = (catalog.width, catalog.height);
    let nv = catalog.view_count();
    let mut times = StageTimes::default();
    let (wr, setup) = create(catalog, meso, out, opts, &mut times)?;
    let spill_at = out
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let io_err = |e: std::io::Error| Error::Io {
        path: spill_at.to_path_buf(),
        source: std::io::Error::new(
            e.kind(),
            format!("the temporary file of the view filler's first pass in this folder: {e}"),
        ),
    };
    let mut first = match opts.fill {
        Fill::Views => {
            // First pass: every view scattered once; its defined samples go into the filler,
            // its encoded level-0 samples, mask and map to a spill file that the second pass
            // reads back instead of decoding and scattering the view again.
            let pass = Instant::now();
            let mut f = fbtf::fill::ViewFill::new(w * h, catalog.light_count(), 3);
            let mut spill = Spill::new(spill_at).map_err(io_err)?;
            progress("gathering views for the fill", 0, nv);
            for v in 0..nv {
                let (_, map0, flat, defined) = scatter_view(catalog, &setup, v, opts, &mut times)?;
                let t = Instant::now();
                let mask = mask_bytes(&defined);
                f.add_view(&flat, &mask);
                times.pushpull_s += t.elapsed().as_secs_f64();
                let t = Instant::now();
                let encoded = encode_view(&flat, opts.encoding);
                drop(flat);
                spill.put(&encoded, &mask, &map0).map_err(io_err)?;
                times.write_s += t.elapsed().as_secs_f64();
                progress("gathering views for the fill", v + 1, nv);
            }
            let t = Instant::now();
            f.finish(w, h);
            // The filled mean image of each light, encoded: filling an encoded view copies its
            // samples into the undefined texels (encoding is per sample, so this equals
            // encoding the filled image).
            let means: Vec<Vec<u8>> = (0..catalog.light_count())
                .into_par_iter()
                .map(|l| opts.encoding.encode_linear(f.mean_image(l)))
                .collect();
            times.pushpull_s += t.elapsed().as_secs_f64();
            spill.rewind().map_err(io_err)?;
            times.first_pass_s = pass.elapsed().as_secs_f64();
            Some((spill, means))
        }
        Fill::PushPull => None,
    };
    progress("views", 0, nv);
    // Two threads: this one makes view v + 1 while the writer thread compresses and appends the
    // finished view v and its coarser levels. The writer takes the views in order, so the file
    // is the same as written in one thread; the queue holds one finished view, which with the
    // view being made and the one being written bounds the memory to three views.
    let refl_enc = wr.tile_encoder(setup.levels[0].refl)?;
    let (per_view, wr) = std::thread::scope(|s| -> Result<_, Error> {
        let (tx, rx) = std::sync::mpsc::sync_channel::<Finished>(1);
        let setup = &setup;
        let writer = s.spawn(move || -> Result<(Writer, StageTimes), Error> {
            let mut wr = wr;
            let mut t_w = StageTimes::default();
            for f in rx {
                let t = Instant::now();
                write_view(&mut wr, setup, f.v, (f.tiles, &f.mask), &f.maps, (w, h))?;
                t_w.write_s += t.elapsed().as_secs_f64();
                let t = Instant::now();
                write_levels(
                    &mut wr,
                    setup,
                    f.v,
                    &f.encoded,
                    &f.mask,
                    (w, h),
                    opts.encoding,
                )?;
                t_w.levels_s += t.elapsed().as_secs_f64();
                progress("views", f.v + 1, nv);
            }
            Ok((wr, t_w))
        });
        let mut per_view = Vec::with_capacity(nv);
        let mut made: Result<(), Error> = Ok(());
        for v in 0..nv {
            let view = match &mut first {
                Some((spill, means)) => {
                    let t = Instant::now();
                    let vd = opts.frame.direction(catalog.views[v]);
                    let got = spill.take(vd, (w, h), catalog.light_count(), opts.encoding);
                    times.write_s += t.elapsed().as_secs_f64();
                    got.map_err(io_err).map(|mut view| {
                        let t = Instant::now();
                        fill_encoded(&mut view, means, opts.encoding);
                        times.pushpull_s += t.elapsed().as_secs_f64();
                        view
                    })
                }
                None => convert_view(catalog, setup, v, opts, &mut times),
            };
            let finished = view.and_then(|view| finish_view(setup, &refl_enc, v, view, &mut times));
            match finished {
                Ok((summary, finished)) => {
                    per_view.push(summary);
                    let t = Instant::now();
                    // A closed queue: the writer stopped on an error, which its join returns.
                    let sent = tx.send(finished);
                    times.write_wait_s += t.elapsed().as_secs_f64();
                    if sent.is_err() {
                        break;
                    }
                }
                Err(e) => {
                    made = Err(e);
                    break;
                }
            }
        }
        drop(tx);
        let written = writer
            .join()
            .unwrap_or_else(|panic| std::panic::resume_unwind(panic));
        made?;
        let (wr, t_w) = written?;
        times.write_s += t_w.write_s;
        times.levels_s += t_w.levels_s;
        Ok((per_view, wr))
    })?;
    drop(first);
    let t = Instant::now();
    wr.finish()?;
    times.write_s += t.elapsed().as_secs_f64();
    Ok(ConvertSummary {
        views: nv,
        lights: catalog.light_count(),
        size: [w, h],
        encoding: opts.encoding.name().into(),
        times,
        total_s: started.elapsed().as_secs_f64(),
        per_view,
        filled_pairs: catalog.filled.len(),
    })
}

/// One view's level 0 as it will be stored: its direction (spec frame), its samples per light
/// encoded (`[Hf][Wf][3]` each), its defined texels (1) and its level-0 map.
struct View {
    vd: Direction,
    encoded: Vec<Vec<u8>>,
    mask: Vec<u8>,
    map0: Vec<DVec2>,
}

/// The first pass's views in an anonymous temporary file (deleted when dropped, also on a
/// crash), written in view order and read back in the same order. Each record is the view's
/// encoded samples per light, mask bytes and map (2 × f64 per texel, little-endian).
struct Spill {
    file: std::io::BufWriter<std::fs::File>,
    reader: Option<std::io::BufReader<std::fs::File>>,
}

impl Spill {
    fn new(dir: &Path) -> std::io::Result<Spill> {
        let file = tempfile::tempfile_in(dir)?;
        Ok(Spill {
            file: std::io::BufWriter::with_capacity(1 << 20, file),
            reader: None,
        })
    }

    fn put(&mut self, encoded: &[Vec<u8>], mask: &[u8], map0: &[DVec2]) -> std::io::Result<()> {
        use std::io::Write as _;
        let f = &mut self.file;
        for img in encoded {
            f.write_all(img)?;
        }
        f.write_all(mask)?;
        let map: Vec<u8> = map0
            .iter()
            .flat_map(|p| p.x.to_le_bytes().into_iter().chain(p.y.to_le_bytes()))
            .collect();
        f.write_all(&map)
    }

    fn rewind(&mut self) -> std::io::Result<()> {
        use std::io::{Seek as _, Write as _};
        self.file.flush()?;
        let mut file = self.file.get_ref().try_clone()?;
        file.seek(std::io::SeekFrom::Start(0))?;
        self.reader = Some(std::io::BufReader::with_capacity(1 << 20, file));
        Ok(())
    }

    /// The next view, as [`Spill::put`] wrote it, which is view `vd`.
    fn take(
        &mut self,
        vd: Direction,
        (w, h): (usize, usize),
        lights: usize,
        enc: SampleEncoding,
    ) -> std::io::Result<View> {
        use std::io::Read as _;
        let r = self
            .reader
            .as_mut()
            .ok_or_else(|| std::io::Error::other("spill file read before it was rewound"))?;
        let n = w * h * 3 * enc.dtype().size();
        let mut encoded = Vec::with_capacity(lights);
        for _ in 0..lights {
            let mut img = vec![0u8; n];
            r.read_exact(&mut img)?;
            encoded.push(img);
        }
        let mut mask = vec![0u8; w * h];
        r.read_exact(&mut mask)?;
        let mut raw = vec![0u8; w * h * 16];
        r.read_exact(&mut raw)?;
        let map0 = raw
            .chunks_exact(16)
            .map(|c| {
                let x = f64::from_le_bytes(c[..8].try_into().expect("8 bytes"));
                let y = f64::from_le_bytes(c[8..].try_into().expect("8 bytes"));
                DVec2::new(x, y)
            })
            .collect();
        Ok(View {
            vd,
            encoded,
            mask,
            map0,
        })
    }
}

/// Each light's encoded samples, in parallel.
fn encode_view(flat: &[Vec<f32>], enc: SampleEncoding) -> Vec<Vec<u8>> {
    flat.par_iter().map(|img| enc.encode_linear(img)).collect()
}

/// The undefined texels of an encoded view filled with the encoded mean images `means`.
fn fill_encoded(view: &mut View, means: &[Vec<u8>], enc: SampleEncoding) {
    let tb = 3 * enc.dtype().size();
    let mask = &view.mask;
    view.encoded
        .par_iter_mut()
        .zip(means)
        .for_each(|(img, mean)| {
            for (t, &m) in mask.iter().enumerate() {
                if m == 0 {
                    img[t * tb..(t + 1) * tb].copy_from_slice(&mean[t * tb..(t + 1) * tb]);
                }
            }
        });
}

/// The file's metadata: directions from the catalogue, the provenance of the conversion, and
/// the mesostructure's units and height (spec §9.5).
fn metadata(
    catalog: &Catalog,
    opts: &ConvertOptions,
    max_height: f64,
    rule: &MaskRule,
) -> Metadata {
    let (w, h) = (catalog.width, catalog.height);
    let json_of = |d: Direction| serde_json::json!([d.theta, d.phi]);
    let mut prov = Provenance::this_tool(opts.command.clone(), vec![catalog.source_name.clone()]);
    prov.source_frame = Some(opts.frame.name().into());
    let dir_json = |d: Direction| json_of(opts.frame.direction(d));
    prov.extra.insert(
        "convert".into(),
        serde_json::json!({
            "source_format": catalog.format.extension(),
            "images": catalog.names.len(),
            "mesostructure": opts.meso_note,
            "orientation": opts.frame_note,
            "resampling": rule.provenance(),
            "filled_from_nearest_light": catalog.filled.iter().map(|f| serde_json::json!({
                "view": dir_json(catalog.views[f.view]),
                "light": dir_json(catalog.lights[f.light]),
                "from_light": dir_json(catalog.lights[f.from_light]),
            })).collect::<Vec<_>>(),
        }),
    );
    let res = |w: usize, h: usize| Resolution {
        width: w as u64,
        height: h as u64,
    };
    let mut meta = Metadata::new(
        &opts.material,
        res(w, h),
        res(w, h),
        DirectionSet::from_list(opts.frame.directions(&catalog.views)),
        DirectionSet::from_list(opts.frame.directions(&catalog.lights)),
        Samples::rgb(opts.encoding),
        prov,
    );
    meta.mesostructure = Some(fbtf::Mesostructure {
        units: "tile_width".into(),
        max_height: Some(max_height.max(0.0)),
        tile_size_mm: None,
        reference_plane: (opts.reference_plane != 0.0).then_some(opts.reference_plane),
        extra: Default::default(),
    });
    meta
}

/// Declares the reflectance, mask and VDIM arrays of every level (spec §9.8).
fn add_levels(
    wr: &mut Writer,
    opts: &ConvertOptions,
    (nv, nl): (usize, usize),
    (w, h): (usize, usize),
) -> fbtf::Result<Vec<LevelIds>> {
    let (wf, hf) = (w, h);
    let (v64, l64) = (nv as u64, nl as u64);
    let mut lv = Vec::new();
    for level in 0..=opts.levels {
        let sz = |n: usize| layers::level_size(n as u64, u64::from(level)) as usize;
        let (rw, rh, fw, fh) = (sz(w), sz(h), sz(wf), sz(hf));
        let shape = [v64, l64, fh as u64, fw as u64, 3];
        let refl = wr.add_array(ArraySpec::new(
            layers::REFLECTANCE,
            u64::from(level),
            opts.encoding.dtype(),
            &shape,
            &[1, l64.min(9), c16(fh), c16(fw), 3],
        ))?;
        let mask = wr.add_array(ArraySpec::new(
            layers::MASK,
            u64::from(level),
            DType::Bit,
            &[v64, fh as u64, fw as u64],
            &[1, c64(fh), c64(fw)],
        ))?;
        let vref = wr.add_array(ArraySpec::new(
            layers::VDIM_REF,
            u64::from(level),
            DType::F32,
            &[rh as u64, rw as u64, 2],
            &[c64(rh), c64(rw), 2],
        ))?;
        let voff = wr.add_array(ArraySpec::new(
            layers::VDIM_OFFSET,
            u64::from(level),
            DType::F32,
            &[v64, rh as u64, rw as u64, 2],
            &[1, c64(rh), c64(rw), 2],
        ))?;
        lv.push(LevelIds {
            refl,
            mask,
            vref,
            voff,
            ref_size: (rw, rh),
            flat_size: (fw, fh),
        });
    }
    Ok(lv)
}

/// Writes the mesostructure itself: the height map, or the mesh and its parameterization
/// (spec §9.5), so the file carries it.
fn write_meso(wr: &mut Writer, meso: &Meso) -> fbtf::Result<()> {
    match meso {
        Meso::Height(hfld) => {
            let (mw, mh) = (hfld.width(), hfld.height());
            let id = wr.add_array(ArraySpec::new(
                layers::MESO_HEIGHT,
                0,
                DType::F32,
                &[mh as u64, mw as u64],
                &[c64(mh), c64(mw)],
            ))?;
            let data: Vec<f32> = hfld.heights().iter().map(|&x| x as f32).collect();
            write_spatial_f32(wr, id, None, &data, (mw, mh), 1)
        }
        Meso::Mesh(m, uv) => {
            let f32x = |v: f64| v as f32;
            wr.write_mesh(&layers::Mesh {
                positions: m.positions.iter().map(|p| p.to_array().map(f32x)).collect(),
                uv: uv.iter().map(|p| p.to_array().map(f32x)).collect(),
                triangles: m.triangles.clone(),
            })
        }
    }
}

/// Creates the file: metadata, arrays of every level, the mesostructure, and the zenith maps
/// (`vdim_ref`) of every level.
fn create(
    catalog: &Catalog,
    meso: &Meso,
    out: &Path,
    opts: &ConvertOptions,
    times: &mut StageTimes,
) -> Result<(Writer, Setup), Error> {
    let (w, h) = (catalog.width, catalog.height);
    let tracer = Tracer::new(meso);
    let rule = MaskRule::of(opts, &tracer);
    let meta = metadata(catalog, opts, tracer.max_height(), &rule);
    let mut wr = Writer::create(out, meta)?;
    let levels = add_levels(
        &mut wr,
        opts,
        (catalog.view_count(), catalog.light_count()),
        (w, h),
    )?;
    write_meso(&mut wr, meso)?;

    // Zenith maps (R) per level.
    // Coarser levels cast more rays per texel so that each covers the same area.
    let vopts: Vec<VdimOptions> = levels
        .iter()
        .enumerate()
        .map(|(k, l)| VdimOptions {
            width: l.ref_size.0,
            height: l.ref_size.1,
            samples: SubTexel::Stratified(opts.rays_per_axis.clamp(1, 8) << k.min(3)),
            reference_z: opts.reference_plane,
        })
        .collect();
    let t0 = Instant::now();
    let zenith: Vec<Vec<DVec2>> = vopts
        .iter()
        .map(|o| tracer.map(MDir::new(0.0, 0.0), o))
        .collect();
    for (l, z) in levels.iter().zip(&zenith) {
        let r: Vec<f32> = z.iter().flat_map(|p| [wrap01(p.x), wrap01(p.y)]).collect();
        write_spatial_f32(&mut wr, l.vref, None, &r, l.ref_size, 2)?;
    }
    times.vdim_s += t0.elapsed().as_secs_f64();
    Ok((
        wr,
        Setup {
            tracer,
            levels,
            vopts,
            zenith,
            rule,
        },
    ))
}

/// The unwrapped flat coordinates of view `vd` per reference texel at level `k` (the zenith
/// map itself for the zenith view).
fn view_map(setup: &Setup, vd: Direction, k: usize) -> Vec<DVec2> {
    if vd.theta == 0.0 {
        setup.zenith[k].clone()
    } else {
        setup
            .tracer
            .map(MDir::new(vd.theta, vd.phi), &setup.vopts[k])
    }
}

/// The defined test of a flat sample (see [`ConvertOptions`]).
#[derive(Clone, Copy, Debug)]
struct MaskRule {
    /// The mesh folds ([`FOLD_OVERHANG`]).
    folds: bool,
    defined_weight: f32,
    min_pixels: f32,
    edge_jump: f64,
    tent_reach: f64,
    sharp_weight: f32,
    linear_edge: f64,
    refine: usize,
}

/// The one-texel tents' weight from which a heightfield relief's values come from them (the
/// default of [`ConvertOptions::sharp_weight`] for a heightfield): measured in docs/masks.md,
/// where it brings the rebuild error to the plain splat baseline's.
pub const SHARP_WEIGHT: f32 = 0.25;

/// A mesh folds (has overhangs) when the triangles turned over seen from above cover at least
/// this fraction of its projected area ([`fbtf_meso::TileMesh::overhang_fraction`]). Such a
/// mesh's flat space spreads over the overhangs' rims, which each view sees from few pixels at
/// its own grazing angle; there the defaults change ([`FOLD_MIN_PIXELS`], no back-projection),
/// measured in docs/masks.md. A heightfield's mesh has none.
pub const FOLD_OVERHANG: f64 = 1e-4;

/// The default of [`ConvertOptions::min_pixels`] for a mesh that folds (docs/masks.md).
pub const FOLD_MIN_PIXELS: f32 = 0.4;

/// The default of [`ConvertOptions::tent_reach`] (docs/masks.md).
pub const TENT_REACH: f64 = 1.5;

/// The default of [`ConvertOptions::linear_edge`] (docs/masks.md).
pub const LINEAR_EDGE: f64 = 1.5;

impl MaskRule {
    /// The rule as the provenance records it (`convert.resampling`): each option's value, off
    /// as `null`, and whether the mesh was found to fold (which chose some defaults).
    fn provenance(&self) -> serde_json::Value {
        let finite = |x: f64| x.is_finite().then_some(x);
        // an f32 by its shortest decimal (0.4, not 0.4000000059604645)
        let short = |x: f32| x.to_string().parse::<f64>().unwrap_or(x as f64);
        serde_json::json!({
            "folds": self.folds,
            "defined_weight": short(self.defined_weight),
            "min_pixels": short(self.min_pixels),
            "edge_jump": finite(self.edge_jump),
            "tent_reach": self.tent_reach,
            "sharp_weight": finite(short(self.sharp_weight)),
            "linear_edge": finite(self.linear_edge),
            "refine": self.refine,
        })
    }

    fn of(opts: &ConvertOptions, tracer: &Tracer) -> MaskRule {
        let sharp_weight = opts.sharp_weight.unwrap_or(match tracer {
            Tracer::H(_) => SHARP_WEIGHT,
            Tracer::M(_) => f32::INFINITY,
        });
        let folds = match tracer {
            Tracer::H(_) => false,
            Tracer::M(t) => t.mesh().overhang_fraction() >= FOLD_OVERHANG,
        };
        MaskRule {
            folds,
            defined_weight: opts.defined_weight,
            min_pixels: opts
                .min_pixels
                .unwrap_or(if folds { FOLD_MIN_PIXELS } else { 0.0 }),
            edge_jump: opts.edge_jump,
            tent_reach: opts.tent_reach,
            sharp_weight,
            linear_edge: opts.linear_edge,
            refine: opts.refine.unwrap_or(if folds { 0 } else { 1 }),
        }
    }
}

/// Scatters one view's images into flat space along `map` (level 0): per light the normalized
/// flat image, and which flat texels are defined: accumulated weight ≥ `defined_weight` and at
/// least `min_pixels` classic pixels resampled into the texel, pixels across a depth
/// discontinuity (`edge_jump`) left out.
fn scatter(
    images: &[Image],
    map: &[DVec2],
    (w, h): (usize, usize),
    theta: f64,
    rule: MaskRule,
) -> (Vec<Vec<f32>>, Vec<bool>) {
    let (wf, hf) = (w, h);
    let r_max = (1.0 / theta.to_radians().cos()).clamp(1.0, 4.0);
    let sp = splats(map, w, h, wf, hf, r_max * rule.tent_reach, rule.edge_jump);
    // one-texel tents for the values where they gather enough weight
    let sharp = (rule.sharp_weight.is_finite() && r_max > 1.0).then(|| {
        let sp1 = splats(map, w, h, wf, hf, 1.0, rule.edge_jump);
        let mut wt = vec![0f32; wf * hf];
        for list in sp1.iter() {
            for &(k, x) in list {
                wt[k as usize] += x;
            }
        }
        (sp1, wt)
    });
    let mut weight = vec![0f32; wf * hf];
    let mut pixels = vec![0f32; wf * hf];
    for list in sp.iter() {
        let total: f32 = list.iter().map(|x| x.1).sum();
        for &(k, x) in list {
            weight[k as usize] += x;
            pixels[k as usize] += x / total;
        }
    }
    let defined: Vec<bool> = weight
        .iter()
        .zip(&pixels)
        .map(|(&x, &p)| x >= rule.defined_weight && p >= rule.min_pixels)
        .collect();
    // the linear interpolant where it covers a defined texel
    let linear = rule.linear_edge.is_finite().then(|| {
        let mut lin = linear_interpolant(map, (w, h), (wf, hf), rule.linear_edge * r_max);
        for (cell, &d) in lin.iter_mut().zip(&defined) {
            if !d {
                cell.clear();
            }
        }
        lin
    });
    let linear_at = |t: usize| linear.as_ref().is_some_and(|l| !l[t].is_empty());
    // Whether a texel takes its value from the one-texel tents (where they gather `sharp_weight`).
    let sharp_at = |t: usize| {
        sharp
            .as_ref()
            .is_some_and(|(_, wt1)| wt1[t] >= rule.sharp_weight && wt1[t] > 0.0)
    };
    // One gather list per flat texel: its linear interpolant's pixels where it has one, else the
    // tents it takes its value from (the wide ones, or the one-texel ones where they gather
    // `sharp_weight`), each weight divided by their sum there.
    let n_flat = wf * hf;
    let plan = Gather::build(n_flat, |t, emit| {
        if let Some(cell) = linear.as_ref().map(|l| &l[t]).filter(|c| !c.is_empty()) {
            for &(p, x) in cell {
                emit(p, x);
            }
        }
    })
    .merged_with_scatter(n_flat, sp.len(), |r, emit| {
        for &(t, x) in &sp[r] {
            let t = t as usize;
            if !sharp_at(t) && !linear_at(t) {
                emit(t, x / weight[t]);
            }
        }
        if let Some((sp1, wt1)) = &sharp {
            for &(t, x) in &sp1[r] {
                let t = t as usize;
                if sharp_at(t) && !linear_at(t) {
                    emit(t, x / wt1[t]);
                }
            }
        }
    });
    drop(sp);
    drop(sharp);
    drop(linear);
    // Back-projection: the rebuild (spec §9.3) looks each pixel up bilinearly at its VDIM target;
    // each pass adds to every flat texel its bilinear weights' share of the residuals of the
    // pixels that read it (normalized), so that the rebuilt view comes closer to its pixels.
    let back = (rule.refine > 0).then(|| BackProjection::new(map, (wf, hf)));
    const GROUP: usize = 4;
    // The flat images of images packed `K` floats per pixel (`K / 3` images): the plan, then
    // the back-projection's passes.
    // `f` and `res` are scratch buffers, reused (a fresh buffer of this size is mapped anew by
    // the allocator, page by page: docs/convert-speed.md).
    fn flat_of<const K: usize>(
        src: &[f32],
        (plan, back, passes): (&Gather, Option<&BackProjection>, usize),
        f: &mut Vec<f32>,
        res: &mut Vec<f32>,
    ) {
        plan.apply_packed_into::<K>(src, f);
        if let Some(bp) = back {
            bp.run::<K>(f, src, res, passes);
        }
    }
    thread_local! {
        /// Per pool thread: four images packed, their flat images, the residuals.
        static SCRATCH: std::cell::RefCell<[Vec<f32>; 3]> = Default::default();
    }
    let how = (&plan, back.as_ref(), rule.refine);
    let flat: Vec<Vec<f32>> = images
        .par_chunks(GROUP)
        .flat_map_iter(|group| match group {
            [a, b, c, d] => SCRATCH.with_borrow_mut(|[src, f, res]| {
                pack_into([&a.rgb[..], &b.rgb[..], &c.rgb[..], &d.rgb[..]], src);
                flat_of::<12>(src, how, f, res);
                Vec::from(unpack::<4>(f))
            }),
            _ => group
                .iter()
                .map(|img| {
                    let (mut f, mut res) = (Vec::new(), Vec::new());
                    flat_of::<3>(&img.rgb, how, &mut f, &mut res);
                    f
                })
                .collect(),
        })
        .collect();
    (flat, defined)
}

/// A sparse linear map, gathered per output: output `o` (RGB) = Σ `weight[e]` · input `src[e]`
/// (RGB) for `e` in `start[o]..start[o + 1]`. Outputs are made in order, each from its own
/// list, so images are read at random but written once and in sequence.
#[derive(Default)]
struct Gather {
    start: Vec<u32>,
    src: Vec<u32>,
    weight: Vec<f32>,
}

impl Gather {
    /// From per-output lists: `each(o, emit)` emits output `o`'s `(input, weight)` pairs.
    fn build(outputs: usize, each: impl Fn(usize, &mut dyn FnMut(u32, f32))) -> Gather {
        let mut g = Gather {
            start: Vec::with_capacity(outputs + 1),
            ..Gather::default()
        };
        for o in 0..outputs {
            g.start.push(g.src.len() as u32);
            each(o, &mut |i, x| {
                g.src.push(i);
                g.weight.push(x);
            });
        }
        g.start.push(g.src.len() as u32);
        g
    }

    /// This map plus the transpose of per-input scatter lists: `each(i, emit)` emits the
    /// `(output, weight)` pairs input `i` adds to (called twice per input: to count, then to
    /// place). Each output's own entries come first.
    fn merged_with_scatter(
        self,
        outputs: usize,
        inputs: usize,
        each: impl Fn(usize, &mut dyn FnMut(usize, f32)),
    ) -> Gather {
        let mut count = vec![0u32; outputs + 1];
        for o in 0..outputs {
            count[o + 1] = self.start[o + 1] - self.start[o];
        }
        for i in 0..inputs {
            each(i, &mut |o, _| count[o + 1] += 1);
        }
        for o in 0..outputs {
            count[o + 1] += count[o];
        }
        let total = count[outputs] as usize;
        let mut src = vec![0u32; total];
        let mut weight = vec![0f32; total];
        let mut next = count.clone();
        for (o, at) in next.iter_mut().take(outputs).enumerate() {
            let (s, e) = (self.start[o] as usize, self.start[o + 1] as usize);
            let a = *at as usize;
            src[a..a + e - s].copy_from_slice(&self.src[s..e]);
            weight[a..a + e - s].copy_from_slice(&self.weight[s..e]);
            *at += (e - s) as u32;
        }
        for i in 0..inputs {
            each(i, &mut |o, x| {
                let at = next[o] as usize;
                src[at] = i as u32;
                weight[at] = x;
                next[o] += 1;
            });
        }
        Gather {
            start: count,
            src,
            weight,
        }
    }

    /// Calls `put(o, values)` with every output's `K` values, from inputs packed `K` floats per
    /// input (`K / 3` RGB images side by side, [`pack`]): each list is read once for them all,
    /// and each entry reads one run of `K` floats.
    #[inline]
    fn each_output_packed<const K: usize>(
        &self,
        src: &[f32],
        mut put: impl FnMut(usize, &[f32; K]),
    ) {
        for o in 0..self.start.len() - 1 {
            let (s, e) = (self.start[o] as usize, self.start[o + 1] as usize);
            let mut acc = [0f32; K];
            for (&i, &x) in self.src[s..e].iter().zip(&self.weight[s..e]) {
                let q = i as usize * K;
                let px: &[f32; K] = src[q..q + K].try_into().expect("K floats");
                for (a, &v) in acc.iter_mut().zip(px) {
                    *a += x * v;
                }
            }
            put(o, &acc);
        }
    }

    /// The outputs of inputs packed `K` floats per input, packed the same way.
    #[cfg(test)]
    fn apply_packed<const K: usize>(&self, src: &[f32]) -> Vec<f32> {
        let mut out = Vec::new();
        self.apply_packed_into::<K>(src, &mut out);
        out
    }

    /// [`Gather::apply_packed`] into `out` (resized; its capacity reused).
    fn apply_packed_into<const K: usize>(&self, src: &[f32], out: &mut Vec<f32>) {
        let n = self.start.len() - 1;
        out.clear();
        out.resize(n * K, 0.0);
        self.each_output_packed::<K>(src, |o, acc| {
            out[o * K..o * K + K].copy_from_slice(acc);
        });
    }
}

/// `N` RGB images of the same size side by side: pixel `p` of image `n` at `p · 3N + 3n`.
#[cfg(test)]
fn pack<const N: usize>(src: [&[f32]; N]) -> Vec<f32> {
    let mut out = Vec::new();
    pack_into(src, &mut out);
    out
}

/// [`pack`] into `out` (resized; its capacity reused).
fn pack_into<const N: usize>(src: [&[f32]; N], out: &mut Vec<f32>) {
    let pixels = src[0].len() / 3;
    out.clear();
    out.resize(pixels * 3 * N, 0.0);
    for (n, img) in src.iter().enumerate() {
        for (p, px) in img.chunks_exact(3).enumerate() {
            out[p * 3 * N + 3 * n..p * 3 * N + 3 * n + 3].copy_from_slice(px);
        }
    }
}

/// The `N` images of [`pack`].
fn unpack<const N: usize>(packed: &[f32]) -> [Vec<f32>; N] {
    let pixels = packed.len() / (3 * N);
    std::array::from_fn(|n| {
        let mut img = Vec::with_capacity(pixels * 3);
        for px in packed.chunks_exact(3 * N) {
            img.extend_from_slice(&px[3 * n..3 * n + 3]);
        }
        img
    })
}

/// The back-projection of a view (spec §9.3's bilinear lookup and its transpose): `look` rebuilds
/// each pixel from the flat texels, `back` sums each texel's share of the pixels' residuals, and
/// `inv_norm` is one over each texel's summed share (0 where it has none).
struct BackProjection {
    look: Gather,
    back: Gather,
    inv_norm: Vec<f32>,
}

impl BackProjection {
    fn new(map: &[DVec2], (wf, hf): (usize, usize)) -> BackProjection {
        let taps = |m: &DVec2| {
            let c = fbtf::rebuild::BilinearCell::at(wf, hf, m.x, m.y);
            let ([xa, xb], [ya, yb]) = (c.x, c.y);
            let (ax, ay) = (c.ax, c.ay);
            [
                (ya * wf + xa, (1.0 - ax) * (1.0 - ay)),
                (ya * wf + xb, ax * (1.0 - ay)),
                (yb * wf + xa, (1.0 - ax) * ay),
                (yb * wf + xb, ax * ay),
            ]
        };
        let look = Gather::build(map.len(), |p, emit| {
            for (t, x) in taps(&map[p]) {
                emit(t as u32, x);
            }
        });
        let back =
            Gather::build(wf * hf, |_, _| {}).merged_with_scatter(wf * hf, map.len(), |p, emit| {
                for (t, x) in taps(&map[p]) {
                    emit(t, x);
                }
            });
        let inv_norm = (0..wf * hf)
            .map(|t| {
                let (s, e) = (back.start[t] as usize, back.start[t + 1] as usize);
                let n: f32 = back.weight[s..e].iter().sum();
                if n > 1e-6 { 1.0 / n } else { 0.0 }
            })
            .collect();
        BackProjection {
            look,
            back,
            inv_norm,
        }
    }

    /// `passes` passes over the flat images `f` of the images `img`, both packed `K` floats per
    /// pixel ([`pack`]).
    /// `res` is scratch space (resized; its capacity reused).
    fn run<const K: usize>(&self, f: &mut [f32], img: &[f32], res: &mut Vec<f32>, passes: usize) {
        res.clear();
        res.resize(img.len(), 0.0);
        for _ in 0..passes {
            self.look.each_output_packed::<K>(f, |p, pred| {
                for k in 0..K {
                    res[p * K + k] = img[p * K + k] - pred[k];
                }
            });
            self.back.each_output_packed::<K>(res, |t, acc| {
                let k = self.inv_norm[t];
                if k > 0.0 {
                    for (v, &a) in f[t * K..t * K + K].iter_mut().zip(acc) {
                        *v = (*v + a * k).max(0.0);
                    }
                }
            });
        }
    }
}

/// Flat-space images of single views, made as [`convert`] makes them (level 0: VDIM, scatter,
/// normalization, the defined test; no filling). For analyses of a few views that need no file,
/// such as finding the source frame.
pub struct FlatSampler {
    tracer: Tracer,
    vopts: VdimOptions,
    rule: MaskRule,
}

impl FlatSampler {
    /// A sampler of `meso` for `w × h` images, with the ray count, reference plane and defined
    /// weight of `opts`.
    pub fn new(meso: &Meso, (w, h): (usize, usize), opts: &ConvertOptions) -> FlatSampler {
        let tracer = Tracer::new(meso);
        let rule = MaskRule::of(opts, &tracer);
        FlatSampler {
            tracer,
            vopts: VdimOptions {
                width: w,
                height: h,
                samples: SubTexel::Stratified(opts.rays_per_axis.clamp(1, 8)),
                reference_z: opts.reference_plane,
            },
            rule,
        }
    }

    /// The flat images (per light, `[Hf][Wf][3]` linear RGB) and defined texels of the view
    /// `view` (spec frame) from its images (spec frame, all of the sampler's size).
    pub fn flat_view(&self, view: Direction, images: &[Image]) -> (Vec<Vec<f32>>, Vec<bool>) {
        let map = self
            .tracer
            .map(MDir::new(view.theta, view.phi), &self.vopts);
        scatter(
            images,
            &map,
            (self.vopts.width, self.vopts.height),
            view.theta,
            self.rule,
        )
    }
}

/// Writes view `v` at level 0 (its reflectance tiles, compressed by [`encode_reflectance_view`],
/// and its mask) and its VDIM offsets at every level.
fn write_view(
    wr: &mut Writer,
    setup: &Setup,
    v: usize,
    (tiles, mask): (Vec<fbtf::EncodedTile>, &[u8]),
    maps: &[Vec<DVec2>],
    (wf, hf): (usize, usize),
) -> fbtf::Result<()> {
    let lv = &setup.levels;
    for t in tiles {
        wr.write_encoded(lv[0].refl, t)?;
    }
    write_mask_view(wr, lv[0].mask, v, mask, (wf, hf))?;
    for (l, (map, z)) in lv.iter().zip(maps.iter().zip(&setup.zenith)) {
        let off: Vec<f32> = map
            .iter()
            .zip(z)
            .flat_map(|(p, r)| {
                let d = (*p - *r).clamp(DVec2::splat(-4.0), DVec2::splat(4.0));
                [d.x as f32, d.y as f32]
            })
            .collect();
        write_spatial_f32(wr, l.voff, Some(v), &off, l.ref_size, 2)?;
    }
    Ok(())
}

/// The largest offset of a level-0 view map from the zenith map, in flat texels.
fn max_offset(map: &[DVec2], zenith: &[DVec2], (wf, hf): (usize, usize)) -> f64 {
    map.iter()
        .zip(zenith)
        .map(|(p, r)| ((p.x - r.x) * wf as f64).hypot((p.y - r.y) * hf as f64))
        .fold(0.0, f64::max)
}

/// Writes the coarser levels of view `v` (spec §9.8): 2×2 box reductions of the level above,
/// starting from the level-0 samples as stored (`encoded`, filled); a coarse texel is defined
/// when any of its children is.
fn write_levels(
    wr: &mut Writer,
    setup: &Setup,
    v: usize,
    encoded: &[Vec<u8>],
    mask: &[u8],
    (wf, hf): (usize, usize),
    enc: SampleEncoding,
) -> fbtf::Result<()> {
    if setup.levels.len() < 2 {
        return Ok(());
    }
    let mut cur: Vec<Vec<f32>> = encoded
        .par_iter()
        .map(|img| fbtf::rebuild::samples_to_linear(enc, img))
        .collect();
    let mut cur_mask: Vec<f32> = mask.iter().map(|&d| f32::from(d != 0)).collect();
    let (mut cw, mut chh) = (wf, hf);
    for l in setup.levels.iter().skip(1) {
        let next: Vec<(Vec<f32>, usize, usize)> =
            cur.par_iter().map(|img| reduce(img, cw, chh, 3)).collect();
        let (m, nw, nh) = reduce(&cur_mask, cw, chh, 1);
        debug_assert_eq!((nw, nh), l.flat_size);
        cur = next.into_iter().map(|x| x.0).collect();
        cur_mask = m.iter().map(|&x| if x > 0.0 { 1.0 } else { 0.0 }).collect();
        (cw, chh) = (nw, nh);
        write_reflectance_view(wr, l.refl, v, &encode_view(&cur, enc), (cw, chh))?;
        let bits: Vec<u8> = cur_mask.iter().map(|&x| u8::from(x > 0.0)).collect();
        write_mask_view(wr, l.mask, v, &bits, (cw, chh))?;
    }
    Ok(())
}

fn mask_bytes(defined: &[bool]) -> Vec<u8> {
    defined.iter().map(|&d| u8::from(d)).collect()
}

/// A view made by [`finish_view`], waiting for the writer thread.
struct Finished {
    v: usize,
    /// Level 0's samples per light, encoded and filled.
    encoded: Vec<Vec<u8>>,
    /// Level 0's reflectance tiles, compressed.
    tiles: Vec<fbtf::EncodedTile>,
    /// Level 0's defined texels (1).
    mask: Vec<u8>,
    /// The view's map per level.
    maps: Vec<Vec<DVec2>>,
}

/// View `v` decoded, its level-0 VDIM cast, and scattered into flat space: its direction (spec
/// frame), its level-0 map, its flat images and defined texels (level 0, unfilled).
#[allow(clippy::type_complexity)]
fn scatter_view(
    catalog: &Catalog,
    setup: &Setup,
    v: usize,
    opts: &ConvertOptions,
    times: &mut StageTimes,
) -> Result<(Direction, Vec<DVec2>, Vec<Vec<f32>>, Vec<bool>), Error> {
    let size = (catalog.width, catalog.height);
    let vd = opts.frame.direction(catalog.views[v]);
    let t = Instant::now();
    let mut images: Vec<Image> = catalog.read_view(v)?;
    images.par_iter_mut().for_each(|img| opts.frame.image(img));
    times.decode_s += t.elapsed().as_secs_f64();

    let t = Instant::now();
    let map0 = view_map(setup, vd, 0);
    times.vdim_s += t.elapsed().as_secs_f64();

    let t = Instant::now();
    let (flat, defined) = scatter(&images, &map0, size, vd.theta, setup.rule);
    drop(images);
    times.scatter_s += t.elapsed().as_secs_f64();
    Ok((vd, map0, flat, defined))
}

/// One view in a single pass ([`Fill::PushPull`]): decode, VDIM, scatter, push-pull fill,
/// encode.
fn convert_view(
    catalog: &Catalog,
    setup: &Setup,
    v: usize,
    opts: &ConvertOptions,
    times: &mut StageTimes,
) -> Result<View, Error> {
    let size = (catalog.width, catalog.height);
    let (vd, map0, flat, defined) = scatter_view(catalog, setup, v, opts, times)?;

    let t = Instant::now();
    let mask = mask_bytes(&defined);
    let flat: Vec<Vec<f32>> = flat
        .into_par_iter()
        .map(|mut img| {
            fbtf::fill::push_pull(&mut img, &mask, size.0, size.1, 3);
            img
        })
        .collect();
    times.pushpull_s += t.elapsed().as_secs_f64();
    let t = Instant::now();
    let encoded = encode_view(&flat, opts.encoding);
    times.write_s += t.elapsed().as_secs_f64();
    Ok(View {
        vd,
        encoded,
        mask,
        map0,
    })
}

/// A filled view's maps at the coarser levels, its level-0 reflectance compressed (`refl`: here,
/// on all cores, while the writer thread appends the view before) and its summary; what is left
/// to write goes to the writer thread.
fn finish_view(
    setup: &Setup,
    refl: &fbtf::TileEncoder,
    v: usize,
    view: View,
    times: &mut StageTimes,
) -> Result<(ViewSummary, Finished), Error> {
    let size = setup.levels[0].flat_size;
    let summary = ViewSummary {
        view: [view.vd.theta, view.vd.phi],
        masked_fraction: view.mask.iter().filter(|d| **d == 0).count() as f64
            / view.mask.len().max(1) as f64,
        max_offset_texels: max_offset(&view.map0, &setup.zenith[0], size),
    };
    let View {
        vd,
        encoded,
        mask,
        map0,
    } = view;
    let t = Instant::now();
    let mut maps = Vec::with_capacity(setup.levels.len());
    maps.push(map0);
    maps.extend((1..setup.levels.len()).map(|k| view_map(setup, vd, k)));
    times.vdim_s += t.elapsed().as_secs_f64();
    let t = Instant::now();
    let tiles = encode_reflectance_view(refl, v, &encoded, size)?;
    times.write_s += t.elapsed().as_secs_f64();
    Ok((
        summary,
        Finished {
            v,
            encoded,
            tiles,
            mask,
            maps,
        },
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_mesh_that_folds_gets_its_own_defaults_and_options_override_them() {
        let ridge = |x: f64, y: f64| {
            let r = fbtf_meso::wrap01(x - 0.5).min(fbtf_meso::wrap01(0.5 - x));
            0.02 + 0.08
                * (-(r / 0.06).powi(2)).exp()
                * (1.0 + 0.3 * (std::f64::consts::TAU * y).sin())
        };
        let rule = |shear: f64, opts: &ConvertOptions| {
            let mesh = TileMesh::sheared_heightfield(48, 12, shear, ridge);
            MaskRule::of(opts, &Tracer::M(MeshTracer::new(mesh, None)))
        };
        let d = ConvertOptions::default();
        // the unsheared ridge is a heightfield's mesh: back-projection, no pixel count
        let flat = rule(0.0, &d);
        assert_eq!((flat.refine, flat.min_pixels), (1, 0.0));
        let hf = MaskRule::of(&d, &Tracer::new(&Meso::flat(8, 8)));
        assert_eq!((hf.refine, hf.min_pixels), (1, 0.0));
        // sheared, it folds over itself
        let folded = rule(1.5, &d);
        assert_eq!((folded.refine, folded.min_pixels), (0, FOLD_MIN_PIXELS));
        let forced = ConvertOptions {
            refine: Some(2),
            min_pixels: Some(0.0),
            ..ConvertOptions::default()
        };
        let f = rule(1.5, &forced);
        assert_eq!((f.refine, f.min_pixels), (2, 0.0));
    }

    #[test]
    fn flat_map_splats_one_texel_each() {
        let (w, h) = (8, 4);
        let map: Vec<DVec2> = (0..h)
            .flat_map(|j| {
                (0..w).map(move |i| {
                    DVec2::new((i as f64 + 0.5) / w as f64, (j as f64 + 0.5) / h as f64)
                })
            })
            .collect();
        let sp = splats(&map, w, h, w, h, 3.0, f64::INFINITY);
        for (r, list) in sp.iter().enumerate() {
            assert_eq!(list.len(), 1, "texel {r}: {list:?}");
            assert_eq!(list[0].0 as usize, r);
            assert!((list[0].1 - 1.0).abs() < 1e-6);
        }
    }

    #[test]
    fn stretched_map_widens_the_footprint_and_occlusion_jumps_do_not() {
        let (w, h) = (8, 1);
        // Half a texel shift and an x-stretch by 2 over the left half, a jump at i = 4.
        let map: Vec<DVec2> = (0..w)
            .map(|i| {
                let x = if i < 4 {
                    (2.0 * i as f64 + 0.5) / 16.0
                } else {
                    (i as f64 + 8.5) / 16.0
                };
                DVec2::new(x, 0.5)
            })
            .collect();
        let sp = splats(&map, w, h, 16, 1, 3.0, f64::INFINITY);
        // Inside the stretched part the tent has radius 2: 3 flat texels.
        assert_eq!(sp[1].len(), 3, "{:?}", &sp[1]);
        // At the jump the one-sided slope keeps the radius at 1 texel.
        assert!(sp[4].len() <= 2, "{:?}", &sp[4]);
    }
    #[test]
    fn the_tent_reach_defines_a_wall_stretched_beyond_the_views_inclination() {
        // Pixels 4 flat texels apart (a wall tilted away from a view at 60°, 1/cos θ = 2): a
        // tent clamped to radius 2 leaves the texels half-way between two pixels at weight 0,
        // a reach of 1.5 (radius 3) gives them a third of each.
        let xs: Vec<f64> = (0..16).map(|i| ((4 * i) % 16) as f64 + 0.5).collect();
        let map = row_map(&xs, 1);
        let defined = |tent_reach| {
            let rule = MaskRule {
                defined_weight: 0.005,
                tent_reach,
                ..OLD
            };
            scatter(&grey(16, 1), &map, (16, 1), 60.0, rule).1
        };
        let near = defined(1.0);
        assert_eq!(near.iter().filter(|&&d| d).count(), 12, "{near:?}");
        assert!(!near[2] && !near[6] && near[1] && near[3], "{near:?}");
        let far = defined(TENT_REACH);
        assert!(far.iter().all(|&d| d), "{far:?}");
    }

    /// A row map `x(i)` in flat texels (unwrapped), `h` identical rows.
    fn row_map(xs: &[f64], h: usize) -> Vec<DVec2> {
        let w = xs.len();
        (0..h)
            .flat_map(|j| {
                xs.iter()
                    .map(move |&x| DVec2::new(x / w as f64, (j as f64 + 0.5) / h as f64))
            })
            .collect()
    }

    fn grey(w: usize, h: usize) -> Vec<Image> {
        vec![Image {
            width: w,
            height: h,
            rgb: vec![0.5; w * h * 3],
        }]
    }

    const OLD: MaskRule = MaskRule {
        folds: false,
        defined_weight: 0.3,
        min_pixels: 0.0,
        edge_jump: f64::INFINITY,
        tent_reach: 1.0,
        sharp_weight: f32::INFINITY,
        linear_edge: f64::INFINITY,
        refine: 0,
    };
    const NEW: MaskRule = MaskRule {
        folds: false,
        defined_weight: 0.3,
        min_pixels: 0.25,
        edge_jump: 3.0,
        tent_reach: 1.0,
        sharp_weight: f32::INFINITY,
        linear_edge: f64::INFINITY,
        refine: 0,
    };

    #[test]
    fn sharp_values_keep_the_defined_texels_and_sharpen_a_stretched_edge() {
        // A view at 50° stretching the row by 1.5 (tents of radius 1.5; the row wraps around
        // flat space, which sees the same values in both periods), over a pattern with steps:
        // one-texel tents resample it closer to the pattern at the flat texel centres, and the
        // defined texels are those of the wide tents.
        let (w, h) = (16, 4);
        let f = |x: f64| {
            if x.rem_euclid(16.0) < 8.0 {
                0.0f32
            } else {
                1.0
            }
        };
        let xs: Vec<f64> = (0..w).map(|i| 1.5 * i as f64 + 0.5).collect();
        let map = row_map(&xs, h);
        let step = vec![Image {
            width: w,
            height: h,
            rgb: (0..w * h).flat_map(|k| [f(xs[k % w]); 3]).collect(),
        }];
        let sharp = MaskRule {
            sharp_weight: 0.25,
            ..OLD
        };
        let (wide, dw) = scatter(&step, &map, (w, h), 50.0, OLD);
        let (thin, dt) = scatter(&step, &map, (w, h), 50.0, sharp);
        assert_eq!(dw, dt, "the defined test does not change");
        let err = |img: &[f32]| -> f32 {
            (0..w)
                .map(|a| (img[(2 * w + a) * 3] - f(a as f64 + 0.5)).abs())
                .sum()
        };
        assert!(
            err(&thin[0]) < err(&wide[0]) - 0.1,
            "{} vs {}",
            err(&thin[0]),
            err(&wide[0])
        );
        // a frontal view is untouched (the tents are one texel anyway)
        let ys: Vec<f64> = (0..w).map(|i| i as f64 + 0.5).collect();
        let m1 = row_map(&ys, h);
        let (a, _) = scatter(&step, &m1, (w, h), 0.0, OLD);
        let (b, _) = scatter(&step, &m1, (w, h), 0.0, sharp);
        assert_eq!(a, b);
    }

    #[test]
    fn the_linear_interpolant_is_exact_on_a_ramp_where_the_tents_are_biased() {
        // Pixels mapped 0.6 and 1.4 texels apart in turn (a view at 50°): a reflectance linear
        // along the surface is rebuilt exactly at the flat texel centres by the interpolant,
        // not by the normalized tents, and which texels are defined does not change.
        let (w, h) = (16, 4);
        let xs: Vec<f64> = (0..w)
            .map(|i| i as f64 + 0.5 + if i % 2 == 0 { -0.2 } else { 0.2 })
            .collect();
        let map = row_map(&xs, h);
        let f = |x: f64| (0.1 + 0.05 * x) as f32;
        let ramp = vec![Image {
            width: w,
            height: h,
            rgb: (0..w * h).flat_map(|k| [f(xs[k % w] - 0.5); 3]).collect(),
        }];
        let linear = MaskRule {
            linear_edge: LINEAR_EDGE,
            ..OLD
        };
        let (tents, dt) = scatter(&ramp, &map, (w, h), 50.0, OLD);
        let (lin, dl) = scatter(&ramp, &map, (w, h), 50.0, linear);
        assert_eq!(dt, dl, "the defined test does not change");
        // the texels away from the wrap (where the ramp jumps back)
        let err = |img: &[f32]| -> f32 {
            (1..w - 1)
                .map(|a| (img[(2 * w + a) * 3] - f(a as f64)).abs())
                .fold(0.0, f32::max)
        };
        assert!(err(&lin[0]) < 1e-6, "{}", err(&lin[0]));
        assert!(err(&tents[0]) > 1e-3, "{}", err(&tents[0]));
    }

    #[test]
    fn the_linear_interpolant_leaves_out_triangles_across_an_occlusion() {
        let (w, h) = (16, 4);
        // pixels 0..8 on texels 0..8, then a jump of 6 texels (the surface between is hidden)
        let mut xs: Vec<f64> = (0..w).map(|i| i as f64 + 0.5).collect();
        for x in xs.iter_mut().skip(8) {
            *x = (*x + 6.0).min(15.9);
        }
        let lin = linear_interpolant(&row_map(&xs, h), (w, h), (w, h), 1.5 * 1.0);
        let row = |a: usize| &lin[2 * w + a];
        assert!(row(3).iter().all(|&(_, x)| x > 0.0) && !row(3).is_empty());
        for a in 9..14 {
            assert!(row(a).is_empty(), "texel {a} behind the jump: {:?}", row(a));
        }
        // a mirrored parameterization turns every triangle over: the prevailing orientation
        // follows it, and every texel is covered, its weights summing to 1
        let mirror: Vec<f64> = (0..w).map(|i| (w - 1 - i) as f64 + 0.5).collect();
        let lin = linear_interpolant(&row_map(&mirror, h), (w, h), (w, h), 1.5);
        for (t, cell) in lin.iter().enumerate() {
            let total: f32 = cell.iter().map(|x| x.1).sum();
            assert!((total - 1.0).abs() < 1e-6, "texel {t}: {cell:?}");
        }
        // a triangle turned over against the prevailing orientation covers nothing: pixels at
        // texel coordinates (i + 0.3, j + 0.25), so each texel centre lies inside one quad, and
        // pixel 6 of every row mapped back to 1.8: the quad of pixels 5 and 6 turns over (and
        // covers texel 3), the one of pixels 6 and 7 is longer than the edge bound
        let xs: Vec<f64> = (0..w)
            .map(|i| if i == 6 { 1.8 } else { i as f64 + 0.3 } + 0.5)
            .collect();
        let mut map = row_map(&xs, h);
        for m in &mut map {
            m.y += 0.25 / h as f64;
        }
        let folded = linear_interpolant(&map, (w, h), (w, h), 4.0);
        let cell = &folded[2 * w + 3];
        assert!(!cell.is_empty() && cell.len() <= 3, "{cell:?}");
        assert!(cell.iter().all(|&(p, _)| p as usize % w != 6), "{cell:?}");
    }

    #[test]
    fn frontal_samples_stay_defined() {
        let (w, h) = (16, 4);
        let xs: Vec<f64> = (0..w).map(|i| i as f64 + 0.5).collect();
        let (_, defined) = scatter(&grey(w, h), &row_map(&xs, h), (w, h), 0.0, NEW);
        assert!(defined.iter().all(|&d| d));
    }

    #[test]
    fn grazing_samples_resampled_from_a_fraction_of_a_pixel_are_undefined() {
        // A wall seen at 80°: reference pixels 0..4 spread over flat texels 0..24 (6 texels a
        // pixel), pixels 4..32 squeezed onto texels 24..32 (the top, seen frontally and denser).
        let (w, h) = (32, 4);
        let xs: Vec<f64> = (0..w)
            .map(|i| {
                if i < 4 {
                    6.0 * i as f64 + 0.5
                } else {
                    24.0 + (i - 4) as f64 * 8.0 / 28.0 + 0.1
                }
            })
            .collect();
        let map = row_map(&xs, h);
        let (_, old) = scatter(&grey(w, h), &map, (w, h), 80.0, OLD);
        let (_, new) = scatter(&grey(w, h), &map, (w, h), 80.0, NEW);
        // The weight test takes the whole wall between the pixels' centres (6, 12, 18): their
        // 4-texel tents overlap to a weight ≥ 0.5 …
        assert!((6..19).all(|a| old[a]), "{old:?}");
        // … the pixel count (≥ 0.25 here) keeps only the texels at a centre (a quarter of a pixel
        // there, less beside it, an eighth half-way) and the dense top.
        for a in [8, 9, 10, 14, 15, 16] {
            assert!(!new[a], "texel {a}: {new:?}");
        }
        assert!(new[6] && new[12], "{new:?}");
        assert!((25..31).all(|a| new[a]), "{new:?}");
    }

    #[test]
    fn pixels_across_a_depth_discontinuity_are_not_resampled() {
        // Pixels 16.. see a surface 8 texels further on (an occluding edge between pixels 15
        // and 16): those two pixels straddle it and mix both surfaces' colours.
        let (w, h) = (32, 4);
        let xs: Vec<f64> = (0..w)
            .map(|i| i as f64 + 0.5 + if i >= 16 { 8.0 } else { 0.0 })
            .collect();
        let map = row_map(&xs, h);
        let mut img = grey(w, h);
        for j in 0..h {
            for i in 16..w {
                img[0].rgb[(j * w + i) * 3] = 1.0;
            }
        }
        let (_, old) = scatter(&img, &map, (w, h), 30.0, OLD);
        let (flat, new) = scatter(&img, &map, (w, h), 30.0, NEW);
        assert!(old[15] && old[24], "{old:?}");
        assert!(!new[15] && !new[24], "{new:?}");
        // Texels inside either surface stay defined with their own colour (texels 0..8 see
        // both surfaces: the far one wraps around the tile).
        for a in [10, 12, 14, 26, 28, 30] {
            assert!(new[a], "texel {a}: {new:?}");
            let want = if a >= 24 { 1.0 } else { 0.5 };
            assert!((flat[0][a * 3] - want).abs() < 1e-6, "texel {a}");
        }
    }

    #[test]
    fn a_gather_merged_with_a_scatter_sums_both_for_four_inputs_at_once() {
        // outputs 0..3 from inputs 0..4: output 1 has an own entry, the scatter adds the rest
        let own = Gather::build(3, |o, emit| {
            if o == 1 {
                emit(3, 0.5);
            }
        });
        let lists: [&[(usize, f32)]; 4] = [&[(0, 1.0), (2, 0.25)], &[(2, 2.0)], &[], &[(0, 3.0)]];
        let g = own.merged_with_scatter(3, 4, |i, emit| {
            for &(o, x) in lists[i] {
                emit(o, x);
            }
        });
        let img = |k: f32| -> Vec<f32> { (0..12).map(|e| k + e as f32).collect() };
        let (a, b, c, d) = (img(0.0), img(100.0), img(-50.0), img(7.0));
        let got = unpack::<4>(&g.apply_packed::<12>(&pack([&a[..], &b[..], &c[..], &d[..]])));
        for (src, out) in [&a, &b, &c, &d].iter().zip(&got) {
            let px = |i: usize, ch: usize| src[i * 3 + ch];
            for ch in 0..3 {
                let want = [
                    px(0, ch) + 3.0 * px(3, ch),
                    0.5 * px(3, ch),
                    0.25 * px(0, ch) + 2.0 * px(1, ch),
                ];
                for o in 0..3 {
                    assert!((out[o * 3 + ch] - want[o]).abs() < 1e-4, "output {o}");
                }
            }
        }
        assert_eq!(g.apply_packed::<3>(&b), got[1]);
    }
}
