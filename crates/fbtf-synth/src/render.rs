//! Rendering: the classic BTF from the reference plane (§6.4) and the Flat-BTF from geometry
//! images (§6.5), with hard shadows and optional one-bounce Monte-Carlo indirect light.

use fbtf_meso::{
    Direction, DirectionVec, FlatMap, GeometryImages, HeightfieldTracer, Hit, MeshTracer,
    Mesostructure, MvcOptions, NO_FACE, Ray, SplitMix64, VdimGridSpec, geometry_images,
};
use glam::{DVec2, DVec3};
use rayon::prelude::*;

use crate::material::{Geometry, Material};
use crate::shade::Phong;

/// Offset of secondary ray origins along the geometric normal, in tile widths.
const EPS: f64 = 1e-6;

/// Settings of a synthesis.
#[derive(Clone, Debug, PartialEq)]
pub struct SynthOptions {
    /// Reference and flat resolution (texels per side).
    pub size: usize,
    /// View directions (`θ < 90°`).
    pub views: Vec<Direction>,
    /// Light directions.
    pub lights: Vec<Direction>,
    /// Supersampling factor `s`: `s×s` stratified rays per reference texel for the classic images
    /// and the VDIM, geometry images at `s·size` for the Flat-BTF.
    pub supersample: u32,
    /// Seed of the procedural content and of Monte-Carlo sampling.
    pub seed: u64,
    /// Cosine-weighted rays per shading point for one bounce of indirect light (0: direct light
    /// only, as the thesis's data set).
    pub indirect_samples: u32,
    /// Fill undefined Flat-BTF samples with the toolchain's filler ([`fbtf::fill::ViewFill`]:
    /// the texel's mean over the views that define it, push-pull where none does; otherwise they
    /// are black). Masks are written either way.
    pub push_pull: bool,
    /// The VDIM view grid to write besides the per-view VDIM (`None`: none).
    pub vdim_grid: Option<VdimGridSpec>,
    /// Relief grid cells per side (default: `max(size, 64)`, at most 512).
    pub relief_resolution: Option<usize>,
    /// File stem of the written `.fbtf` (default: the material's name).
    pub file_stem: Option<String>,
}

impl SynthOptions {
    /// `size` texels, the 81 Bonn directions for views and lights, one sample per texel, seed 1,
    /// direct light only, no filling, an 8×32 VDIM grid.
    pub fn new(size: usize) -> Self {
        Self {
            size,
            views: fbtf::preset_directions("ubo2003-81").expect("the Bonn preset"),
            lights: fbtf::preset_directions("ubo2003-81").expect("the Bonn preset"),
            supersample: 1,
            seed: 1,
            indirect_samples: 0,
            push_pull: false,
            vdim_grid: Some(VdimGridSpec::new(8, 32)),
            relief_resolution: None,
            file_stem: None,
        }
    }

    /// The relief grid resolution used.
    pub fn relief(&self) -> usize {
        self.relief_resolution
            .unwrap_or(self.size.clamp(64, 512))
            .max(8)
    }
}

/// A heightfield or mesh tracer.
#[derive(Clone, Debug)]
pub enum Tracer {
    /// Min/max-mip heightfield tracer.
    Heightfield(HeightfieldTracer),
    /// BVH mesh tracer.
    Mesh(MeshTracer),
}

impl Mesostructure for Tracer {
    fn intersect(&self, ray: &Ray, t_min: f64, t_max: f64) -> Option<Hit> {
        match self {
            Tracer::Heightfield(t) => t.intersect(ray, t_min, t_max),
            Tracer::Mesh(t) => t.intersect(ray, t_min, t_max),
        }
    }
    fn occluded(&self, ray: &Ray, t_min: f64, t_max: f64) -> bool {
        match self {
            Tracer::Heightfield(t) => t.occluded(ray, t_min, t_max),
            Tracer::Mesh(t) => t.occluded(ray, t_min, t_max),
        }
    }
    fn z_range(&self) -> (f64, f64) {
        match self {
            Tracer::Heightfield(t) => t.z_range(),
            Tracer::Mesh(t) => t.z_range(),
        }
    }
}

/// A shading point: position, geometric and shading normals, BRDF.
#[derive(Clone, Copy, Debug)]
pub struct SurfacePoint {
    /// Position (tile widths; x and y need not be wrapped).
    pub position: DVec3,
    /// Unit geometric normal of the triangle.
    pub geometric: DVec3,
    /// Unit smooth shading normal.
    pub shading: DVec3,
    /// The BRDF there.
    pub brdf: Phong,
}

/// A material prepared for rendering: its tracer with the flat map and its geometry images.
#[derive(Debug)]
pub struct Scene<'a> {
    /// The material.
    pub material: &'a Material,
    /// The tracer; hits carry flat coordinates.
    pub tracer: Tracer,
    /// Flat coordinates per mesh vertex (the mean value parameterization; unwrapped).
    pub uvs: Vec<DVec2>,
    /// Geometry images at `s·size` (supersampled, not filtered down).
    pub geometry: GeometryImages,
    /// Supersampling factor.
    pub supersample: u32,
    face_normals: Vec<DVec3>,
    indirect: u32,
    seed: u64,
}

/// Why a scene cannot be built.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct SceneError(pub String);

impl<'a> Scene<'a> {
    /// Parameterizes the material (mean value coordinates, thesis §6.2), builds its tracer and
    /// rasterizes its geometry images at `supersample·size`.
    pub fn new(material: &'a Material, opts: &SynthOptions) -> Result<Self, SceneError> {
        let mvc = fbtf_meso::mvc_parameterize(&material.mesh, &MvcOptions::default())
            .map_err(|e| SceneError(format!("parameterizing {}: {e}", material.kind)))?;
        let uvs = mvc.uvs;
        let tracer = match &material.geometry {
            Geometry::Heightfield(hf) => Tracer::Heightfield(HeightfieldTracer::with_flat_map(
                hf.clone(),
                FlatMap::PerVertex(uvs.clone()),
            )),
            Geometry::Mesh(m) => Tracer::Mesh(MeshTracer::new(m.clone(), Some(uvs.clone()))),
        };
        let s = opts.supersample.max(1);
        let geometry = geometry_images(&material.mesh, &uvs, opts.size, opts.size, s);
        let face_normals = (0..material.mesh.triangles.len())
            .map(|f| material.mesh.face_normal(f))
            .collect();
        Ok(Self {
            material,
            tracer,
            uvs,
            geometry,
            supersample: s,
            face_normals,
            indirect: opts.indirect_samples,
            seed: opts.seed,
        })
    }

    /// The shading point on triangle `face` at position `p` (any periodic copy).
    pub fn surface_point(&self, face: u32, p: DVec3) -> SurfacePoint {
        let m = self.material;
        let tri = m.mesh.triangles[face as usize];
        let [a, b, c] = tri.map(|v| m.mesh.positions[v as usize]);
        let centroid = (a + b + c) / 3.0;
        let k = (centroid.truncate() - p.truncate()).round();
        let q = p + k.extend(0.0);
        let (e1, e2, d) = (b - a, c - a, q - a);
        let (d00, d01, d11) = (e1.dot(e1), e1.dot(e2), e2.dot(e2));
        let (d20, d21) = (d.dot(e1), d.dot(e2));
        let den = d00 * d11 - d01 * d01;
        let (mut w1, mut w2) = if den > 0.0 {
            ((d11 * d20 - d01 * d21) / den, (d00 * d21 - d01 * d20) / den)
        } else {
            (1.0 / 3.0, 1.0 / 3.0)
        };
        w1 = w1.clamp(0.0, 1.0);
        w2 = w2.clamp(0.0, 1.0 - w1);
        let w0 = 1.0 - w1 - w2;
        let [na, nb, nc] = tri.map(|v| m.vertex_normals[v as usize]);
        let [pa, pb, pc] = tri.map(|v| m.vertex_params[v as usize]);
        let geometric = self.face_normals[face as usize];
        let mut shading = (na * w0 + nb * w1 + nc * w2).normalize_or_zero();
        if shading == DVec3::ZERO {
            shading = geometric;
        }
        let param = pa * w0 + pb * w1 + pc * w2;
        SurfacePoint {
            position: p,
            geometric,
            shading,
            brdf: m.brdf_at(param, q, shading),
        }
    }

    /// Whether the light in unit direction `l` reaches the point (facing it, not shadowed).
    pub fn lit(&self, sp: &SurfacePoint, l: DVec3) -> bool {
        sp.shading.dot(l) > 0.0 && self.unshadowed(sp, l)
    }

    /// Whether the point's triangle faces the light in unit direction `l` and a shadow ray towards
    /// it hits nothing (the shading normal is not looked at).
    pub fn unshadowed(&self, sp: &SurfacePoint, l: DVec3) -> bool {
        sp.geometric.dot(l) > 0.0
            && !self.tracer.occluded(
                &Ray::new(sp.position + sp.geometric * EPS, l),
                0.0,
                f64::INFINITY,
            )
    }

    /// Whether the point is seen from a viewer at infinity in unit direction `v`.
    pub fn visible(&self, sp: &SurfacePoint, v: DVec3) -> bool {
        sp.geometric.dot(v) > 0.0
            && !self.tracer.occluded(
                &Ray::new(sp.position + sp.geometric * EPS, v),
                0.0,
                f64::INFINITY,
            )
    }

    /// Per light, the irradiance-weighted diffuse radiance arriving by one bounce, as a factor of
    /// the point's diffuse albedo (zero without indirect sampling). Deterministic in `key`.
    fn indirect(&self, sp: &SurfacePoint, lights: &[DVec3], key: u64) -> Vec<[f64; 3]> {
        let mut out = vec![[0.0; 3]; lights.len()];
        if self.indirect == 0 {
            return out;
        }
        let mut rng = SplitMix64(self.seed ^ key.wrapping_mul(0xD6E8_FEB8_6659_FD93));
        let n = sp.shading;
        let t = if n.x.abs() < 0.9 { DVec3::X } else { DVec3::Y };
        let u = n.cross(t).normalize();
        let w = n.cross(u);
        for _ in 0..self.indirect {
            let (r1, r2) = (rng.next_f64(), rng.next_f64());
            let (s, c) = (std::f64::consts::TAU * r1).sin_cos();
            let r = r2.sqrt();
            let dir = (u * (r * c) + w * (r * s) + n * (1.0 - r2).sqrt()).normalize();
            if dir.dot(sp.geometric) <= 0.0 {
                continue;
            }
            let Some(h) = self.tracer.intersect(
                &Ray::new(sp.position + sp.geometric * EPS, dir),
                0.0,
                f64::INFINITY,
            ) else {
                continue;
            };
            let hp = self.surface_point(h.face, h.position);
            if hp.geometric.dot(dir) >= 0.0 {
                continue; // the back of a surface
            }
            for (o, l) in out.iter_mut().zip(lights) {
                if self.lit(&hp, *l) {
                    let cos = hp.shading.dot(*l);
                    for (ok, kd) in o.iter_mut().zip(hp.brdf.kd) {
                        *ok += kd * cos;
                    }
                }
            }
        }
        let inv = 1.0 / f64::from(self.indirect);
        for o in &mut out {
            for v in o.iter_mut() {
                *v *= inv;
            }
        }
        out
    }

    /// Radiance of a point towards `v` for every light, added into `acc` (`[L][3]`).
    fn shade_into(&self, sp: &SurfacePoint, v: DVec3, lights: &[DVec3], key: u64, acc: &mut [f64]) {
        let ind = self.indirect(sp, lights, key);
        for (k, l) in lights.iter().enumerate() {
            let mut c = if self.lit(sp, *l) {
                sp.brdf.radiance(sp.shading, *l, v)
            } else {
                [0.0; 3]
            };
            for ch in 0..3 {
                c[ch] += sp.brdf.kd[ch] * ind[k][ch];
                acc[3 * k + ch] += c[ch];
            }
        }
    }

    /// The classic BTF images of one view (§6.4): per reference texel, `s×s` stratified rays from
    /// the reference plane towards the viewer, the nearest hit, a shadow ray per light, shading;
    /// averaged in linear RGB. Returns `[L, H, W, 3]` linear values, row `j = 0` first, and the
    /// number of rays that missed.
    pub fn render_classic(
        &self,
        view: Direction,
        lights: &[Direction],
        size: usize,
    ) -> (Vec<f32>, u64) {
        let v = view.to_dvec3();
        let lv: Vec<DVec3> = lights.iter().map(|d| d.to_dvec3()).collect();
        let nl = lv.len();
        let s = self.supersample as usize;
        let z_start = self.tracer.z_range().1 + 1e-3;
        let rows: Vec<(Vec<f64>, u64)> = (0..size)
            .into_par_iter()
            .map(|j| {
                let mut row = vec![0.0; size * nl * 3];
                let mut acc = vec![0.0; nl * 3];
                let mut misses = 0;
                for i in 0..size {
                    acc.fill(0.0);
                    let mut n = 0;
                    for sb in 0..s {
                        for sa in 0..s {
                            let x = (i as f64 + (sa as f64 + 0.5) / s as f64) / size as f64;
                            let y = (j as f64 + (sb as f64 + 0.5) / s as f64) / size as f64;
                            let ray = Ray::from_viewer(x, y, v, z_start);
                            let Some(hit) = self.tracer.intersect(&ray, 0.0, f64::INFINITY) else {
                                misses += 1;
                                continue;
                            };
                            let sp = self.surface_point(hit.face, hit.position);
                            let key = ((j * size + i) * s * s + sb * s + sa) as u64;
                            self.shade_into(&sp, v, &lv, key, &mut acc);
                            n += 1;
                        }
                    }
                    if n > 0 {
                        for (k, a) in acc.iter().enumerate() {
                            let (l, ch) = (k / 3, k % 3);
                            row[(l * size + i) * 3 + ch] = a / f64::from(n);
                        }
                    }
                }
                (row, misses)
            })
            .collect();
        let misses = rows.iter().map(|r| r.1).sum();
        let rows: Vec<Vec<f64>> = rows.into_iter().map(|r| r.0).collect();
        (light_major(&rows, nl, size), misses)
    }

    /// The shading points of the fine flat grid (geometry images at `s·size`), `None` where no
    /// triangle covers a sample.
    pub fn flat_points(&self) -> Vec<Option<SurfacePoint>> {
        let g = &self.geometry;
        (0..g.width * g.height)
            .into_par_iter()
            .map(|k| {
                (g.faces[k] != NO_FACE).then(|| {
                    let p = g.positions[k];
                    let p = DVec3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2]));
                    self.surface_point(g.faces[k], p)
                })
            })
            .collect()
    }

    /// Per fine flat sample, its shadow bits (one per light: [`Scene::unshadowed`]) and indirect
    /// factors: all that does not depend on the view.
    pub fn prepare_flat(&self, points: &[Option<SurfacePoint>], lights: &[Direction]) -> FlatPrep {
        let lv: Vec<DVec3> = lights.iter().map(|d| d.to_dvec3()).collect();
        let words = lv.len().div_ceil(64);
        let per: Vec<(Vec<u64>, Vec<[f64; 3]>)> = points
            .par_iter()
            .enumerate()
            .map(|(k, sp)| {
                let mut bits = vec![0u64; words];
                let Some(sp) = sp else {
                    return (
                        bits,
                        vec![[0.0; 3]; if self.indirect > 0 { lv.len() } else { 0 }],
                    );
                };
                for (l, d) in lv.iter().enumerate() {
                    if self.unshadowed(sp, *d) {
                        bits[l / 64] |= 1 << (l % 64);
                    }
                }
                let ind = if self.indirect > 0 {
                    self.indirect(sp, &lv, u64::MAX - k as u64)
                } else {
                    Vec::new()
                };
                (bits, ind)
            })
            .collect();
        let mut unshadowed = Vec::with_capacity(points.len() * words);
        let mut indirect = Vec::new();
        for (b, i) in per {
            unshadowed.extend_from_slice(&b);
            indirect.extend_from_slice(&i);
        }
        FlatPrep {
            words,
            unshadowed,
            indirect,
            defined: points.iter().map(Option::is_some).collect(),
            width: self.geometry.width,
            height: self.geometry.height,
            lights: lv,
        }
    }

    /// The classic BTF images of one view like [`Scene::render_classic`], with shadows reused
    /// from the Flat-BTF's prepared samples: shadowing does not depend on the view, and each hit
    /// is a surface point with flat coordinates. Per hit and light, when the four flat samples
    /// around the hit's flat coordinates are all defined and agree (all lit or all shadowed), the
    /// hit takes their answer; otherwise (near a shadow edge) a shadow ray is cast. Indirect light
    /// is interpolated bilinearly from the samples' one-bounce estimates. The result equals the
    /// exact render except where a shadow feature slips between four neighbouring samples.
    /// Returns `[L, H, W, 3]` linear values, row `j = 0` first, and counts.
    pub fn render_classic_prepared(
        &self,
        view: Direction,
        prep: &FlatPrep,
        size: usize,
    ) -> (Vec<f32>, ClassicStats) {
        let v = view.to_dvec3();
        let lv = &prep.lights;
        let nl = lv.len();
        let words = prep.words;
        let s = self.supersample as usize;
        let z_start = self.tracer.z_range().1 + 1e-3;
        let rows: Vec<(Vec<f64>, ClassicStats)> = (0..size)
            .into_par_iter()
            .map(|j| {
                let mut row = vec![0.0; size * nl * 3];
                let mut acc = vec![0.0; nl * 3];
                let mut stats = ClassicStats::default();
                let mut and = vec![0u64; words];
                let mut or = vec![0u64; words];
                for i in 0..size {
                    acc.fill(0.0);
                    let mut n = 0;
                    for sb in 0..s {
                        for sa in 0..s {
                            let x = (i as f64 + (sa as f64 + 0.5) / s as f64) / size as f64;
                            let y = (j as f64 + (sb as f64 + 0.5) / s as f64) / size as f64;
                            let ray = Ray::from_viewer(x, y, v, z_start);
                            let Some(hit) = self.tracer.intersect(&ray, 0.0, f64::INFINITY) else {
                                stats.misses += 1;
                                continue;
                            };
                            n += 1;
                            let sp = self.surface_point(hit.face, hit.position);
                            let (ks, ws) = prep.neighbours(hit.uv);
                            let all_defined = ks.iter().all(|&k| prep.defined[k]);
                            and.fill(u64::MAX);
                            or.fill(0);
                            for &k in &ks {
                                let b = &prep.unshadowed[k * words..(k + 1) * words];
                                for w in 0..words {
                                    and[w] &= b[w];
                                    or[w] |= b[w];
                                }
                            }
                            for (l, d) in lv.iter().enumerate() {
                                let a = &mut acc[3 * l..3 * l + 3];
                                if !prep.indirect.is_empty() {
                                    let mut wsum = 0.0;
                                    let mut ind = [0.0; 3];
                                    for (&k, &wk) in ks.iter().zip(&ws) {
                                        if prep.defined[k] {
                                            wsum += wk;
                                            for (o, x) in
                                                ind.iter_mut().zip(prep.indirect[k * nl + l])
                                            {
                                                *o += wk * x;
                                            }
                                        }
                                    }
                                    if wsum > 0.0 {
                                        for ch in 0..3 {
                                            a[ch] += sp.brdf.kd[ch] * ind[ch] / wsum;
                                        }
                                    }
                                }
                                if sp.shading.dot(*d) <= 0.0 || sp.geometric.dot(*d) <= 0.0 {
                                    continue;
                                }
                                stats.shadow_tests += 1;
                                let (w, bit) = (l / 64, 1u64 << (l % 64));
                                let lit = if all_defined && (and[w] & bit) == (or[w] & bit) {
                                    and[w] & bit != 0
                                } else {
                                    stats.shadow_rays += 1;
                                    self.unshadowed(&sp, *d)
                                };
                                if lit {
                                    let c = sp.brdf.radiance(sp.shading, *d, v);
                                    for ch in 0..3 {
                                        a[ch] += c[ch];
                                    }
                                }
                            }
                        }
                    }
                    if n > 0 {
                        for (k, a) in acc.iter().enumerate() {
                            let (l, ch) = (k / 3, k % 3);
                            row[(l * size + i) * 3 + ch] = a / f64::from(n);
                        }
                    }
                }
                (row, stats)
            })
            .collect();
        let mut stats = ClassicStats::default();
        for (_, st) in &rows {
            stats.misses += st.misses;
            stats.shadow_tests += st.shadow_tests;
            stats.shadow_rays += st.shadow_rays;
        }
        let rows: Vec<Vec<f64>> = rows.into_iter().map(|r| r.0).collect();
        (light_major(&rows, nl, size), stats)
    }

    /// The Flat-BTF of one view (§6.5): per fine flat sample, a ray towards the viewer (blocked or
    /// facing away: undefined), else shading per light with the prepared shadows; filtered down by
    /// averaging the defined samples of each `s×s` block. Returns `[L, Hf, Wf, 3]` linear values
    /// (0 where undefined) and the mask `[Hf, Wf]` (1 = at least one defined sample).
    pub fn render_flat(
        &self,
        view: Direction,
        points: &[Option<SurfacePoint>],
        prep: &FlatPrep,
        size: usize,
    ) -> (Vec<f32>, Vec<u8>) {
        let v = view.to_dvec3();
        let nl = prep.lights.len();
        let s = self.supersample as usize;
        let gw = self.geometry.width;
        let rows: Vec<(Vec<f32>, Vec<u8>)> = (0..size)
            .into_par_iter()
            .map(|b| {
                let mut row = vec![0.0f32; nl * size * 3];
                let mut mask = vec![0u8; size];
                let mut acc = vec![0.0f64; nl * 3];
                for a in 0..size {
                    acc.fill(0.0);
                    let mut n = 0;
                    for y in b * s..(b + 1) * s {
                        for x in a * s..(a + 1) * s {
                            let k = y * gw + x;
                            let Some(sp) = &points[k] else { continue };
                            if !self.visible(sp, v) {
                                continue;
                            }
                            n += 1;
                            let bits = &prep.unshadowed[k * prep.words..(k + 1) * prep.words];
                            for (l, d) in prep.lights.iter().enumerate() {
                                if bits[l / 64] >> (l % 64) & 1 == 1 {
                                    // black where the shading normal faces away
                                    let c = sp.brdf.radiance(sp.shading, *d, v);
                                    for ch in 0..3 {
                                        acc[3 * l + ch] += c[ch];
                                    }
                                }
                                if let Some(ind) = prep.indirect.get(k * nl + l) {
                                    for ch in 0..3 {
                                        acc[3 * l + ch] += sp.brdf.kd[ch] * ind[ch];
                                    }
                                }
                            }
                        }
                    }
                    if n > 0 {
                        mask[a] = 1;
                        for l in 0..nl {
                            for ch in 0..3 {
                                row[(l * size + a) * 3 + ch] =
                                    (acc[3 * l + ch] / f64::from(n)) as f32;
                            }
                        }
                    }
                }
                (row, mask)
            })
            .collect();
        let mut out = vec![0.0f32; nl * size * size * 3];
        let mask = rows.iter().flat_map(|r| r.1.iter().copied()).collect();
        out.par_chunks_mut(size * size * 3)
            .enumerate()
            .for_each(|(l, img)| {
                for (dst, (row, _)) in img.chunks_mut(size * 3).zip(&rows) {
                    dst.copy_from_slice(&row[l * size * 3..(l + 1) * size * 3]);
                }
            });
        (out, mask)
    }
}

/// Rows `[H][L, W, 3]` (row `j` holding every light) as images `[L, H, W, 3]` of `f32`, in
/// parallel over the lights.
fn light_major(rows: &[Vec<f64>], nl: usize, size: usize) -> Vec<f32> {
    let mut out = vec![0.0f32; nl * size * size * 3];
    out.par_chunks_mut(size * size * 3)
        .enumerate()
        .for_each(|(l, img)| {
            for (dst, row) in img.chunks_mut(size * 3).zip(rows) {
                for (d, s) in dst.iter_mut().zip(&row[l * size * 3..(l + 1) * size * 3]) {
                    *d = *s as f32;
                }
            }
        });
    out
}

/// View-independent data of the fine flat samples: shadow bits per light and indirect factors.
#[derive(Clone, Debug)]
pub struct FlatPrep {
    /// `u64` words of shadow bits per sample.
    words: usize,
    /// Per sample, `words` words: bit `l` set when light `l` is unshadowed there.
    unshadowed: Vec<u64>,
    /// Per sample and light, the one-bounce indirect factors (empty without indirect light).
    indirect: Vec<[f64; 3]>,
    /// Whether a triangle covers the sample.
    defined: Vec<bool>,
    width: usize,
    height: usize,
    lights: Vec<DVec3>,
}

impl FlatPrep {
    /// Whether light `l` reaches fine flat sample `k` (row-major in the geometry images) unshadowed.
    pub fn is_unshadowed(&self, k: usize, l: usize) -> bool {
        self.unshadowed[k * self.words + l / 64] >> (l % 64) & 1 == 1
    }

    /// The four fine samples around flat coordinates `uv` (periodic) and their bilinear weights.
    fn neighbours(&self, uv: DVec2) -> ([usize; 4], [f64; 4]) {
        let (w, h) = (self.width, self.height);
        let x = uv.x * w as f64 - 0.5;
        let y = uv.y * h as f64 - 0.5;
        let (x0, y0) = (x.floor(), y.floor());
        let (fx, fy) = (x - x0, y - y0);
        let a0 = (x0 as i64).rem_euclid(w as i64) as usize;
        let b0 = (y0 as i64).rem_euclid(h as i64) as usize;
        let (a1, b1) = ((a0 + 1) % w, (b0 + 1) % h);
        (
            [b0 * w + a0, b0 * w + a1, b1 * w + a0, b1 * w + a1],
            [
                (1.0 - fx) * (1.0 - fy),
                fx * (1.0 - fy),
                (1.0 - fx) * fy,
                fx * fy,
            ],
        )
    }
}

/// Counts of a classic render with reused shadows.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ClassicStats {
    /// Primary rays that hit nothing.
    pub misses: u64,
    /// (hit, light) pairs facing each other, whose shadowing was decided.
    pub shadow_tests: u64,
    /// Of those, the ones decided by casting a shadow ray (the samples around disagreed).
    pub shadow_rays: u64,
}
