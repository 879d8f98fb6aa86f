//! The VDIM-grid sampling experiment of the thesis (§8.3, Fig. 8.4): how far the indirection
//! interpolated from a θ×φ grid of views (spec §9.4, eq. 8.2) lands from the indirection ray
//! cast directly for the same view.
//!
//! For each grid `Gθ × Gφ` ([`VdimGridSpec`], views `θ_p = p·θ_max/(Gθ−1)`,
//! `φ_q = 360°·q/Gφ`), the grid is built by ray casting ([`build_vdim_grid`]); then for `N`
//! random view directions ([`random_views`]: uniform in solid angle on the cap `θ ≤ θ_max`,
//! deterministic in the seed) the interpolated offset [`VdimGrid::offset`] of every reference
//! texel is compared with the offset ray cast for that view with the same [`VdimOptions`]
//! ([`build_vdim`]). The error of a texel is the Euclidean distance between the two flat
//! positions in texels of the flat grid, `|(Δx·Wf, Δy·Hf)|`, where `(Δx, Δy)` is the difference
//! of the two offsets. Errors are gathered per θ bin ([`theta_bin`]) and summarized by
//! [`ErrorStats`]: mean, RMS, 95th percentile, maximum and the fraction above one texel.
//!
//! The thesis found 8×32 and 16×16 the best trade-offs between error and memory, θ needing more
//! samples than φ (the interpolation is directional in φ but only linear in the distance `d`
//! along θ) and the error growing at grazing views.
//!
//! The mesostructure comes from a synthetic material ([`material_surface`], as `fbtf synth`
//! builds it) or from a `.fbtf` file that carries one ([`file_surface`]).

use std::path::Path;
use std::time::Instant;

use rayon::prelude::*;
use serde::Serialize;

use fbtf::{DType, Reader, layers};
use fbtf_meso::{
    Direction, FlatMap, Heightfield, HeightfieldTracer, MeshTracer, Mesostructure, SplitMix64,
    SubTexel, Vdim, VdimGrid, VdimGridSpec, VdimOptions, build_vdim, build_vdim_grid,
};
use fbtf_synth::{Material, MaterialKind, Scene, SynthOptions, Tracer};
use glam::{DVec2, DVec3};

use crate::Error;

/// The grids of the thesis's figure, `θ × φ`.
pub const DEFAULT_GRIDS: [(usize, usize); 2] = [(8, 32), (16, 16)];

/// Largest number of grid samples `Gθ·Gφ` accepted.
pub const MAX_GRID_VIEWS: usize = 16_384;

/// Largest number of random views accepted.
pub const MAX_VIEWS: usize = 100_000;

/// Most bytes the experiment may hold for one VDIM (grid or random views).
pub const MAX_VDIM_BYTES: u64 = 2 << 30;

/// Parses a grid `GθxGφ` (e.g. `8x32`; `Gθ ≥ 2`, `Gφ ≥ 1`, `Gθ·Gφ ≤` [`MAX_GRID_VIEWS`]).
pub fn parse_grid(s: &str) -> Result<(usize, usize), Error> {
    let bad = || {
        Error::options(format!(
            "grid '{s}': want GθxGφ, e.g. 8x32, with Gθ ≥ 2 and Gφ ≥ 1"
        ))
    };
    let (a, b) = s.trim().split_once(['x', 'X', '×']).ok_or_else(bad)?;
    let a: usize = a.trim().parse().map_err(|_| bad())?;
    let b: usize = b.trim().parse().map_err(|_| bad())?;
    if a < 2 || b < 1 {
        return Err(bad());
    }
    if a.saturating_mul(b) > MAX_GRID_VIEWS {
        return Err(Error::options(format!(
            "grid '{s}': {} views, more than {MAX_GRID_VIEWS}",
            a.saturating_mul(b)
        )));
    }
    Ok((a, b))
}

/// `n` directions uniform in solid angle on the cap `θ ≤ θ_max` (`cos θ` uniform in
/// `[cos θ_max, 1]`, φ uniform in `[0°, 360°)`), deterministic in `seed`.
pub fn random_views(n: usize, theta_max_deg: f64, seed: u64) -> Vec<Direction> {
    let mut rng = SplitMix64(seed ^ 0x5644_494D_5341_4D50);
    let c_max = theta_max_deg.to_radians().cos();
    (0..n)
        .map(|_| {
            let c = 1.0 - rng.next_f64() * (1.0 - c_max);
            let phi = 360.0 * rng.next_f64();
            let theta = c.clamp(-1.0, 1.0).acos().to_degrees().min(theta_max_deg);
            Direction::new(theta, phi)
        })
        .collect()
}

/// Number of θ bins of `bin_deg` degrees covering `[0, θ_max]` (the last one may be narrower).
pub fn bin_count(theta_max_deg: f64, bin_deg: f64) -> usize {
    ((theta_max_deg / bin_deg - 1e-9).ceil() as usize).max(1)
}

/// The bin of θ: `⌊θ / bin⌋`, θ_max itself in the last bin, negative θ in the first.
pub fn theta_bin(theta_deg: f64, theta_max_deg: f64, bin_deg: f64) -> usize {
    let n = bin_count(theta_max_deg, bin_deg);
    ((theta_deg.max(0.0) / bin_deg).floor() as usize).min(n - 1)
}

/// Summary of a set of errors (texels).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct ErrorStats {
    /// Number of (view, texel) errors.
    pub samples: u64,
    /// Mean error.
    pub mean: f64,
    /// Root mean square error.
    pub rms: f64,
    /// 95th percentile (the smallest error at or above 95% of them).
    pub p95: f64,
    /// Largest error.
    pub max: f64,
    /// Fraction of errors above one texel.
    pub over_1: f64,
}

/// [`ErrorStats`] of `errors` (reordered in place). All zero for an empty set.
pub fn error_stats(errors: &mut [f32]) -> ErrorStats {
    let n = errors.len();
    if n == 0 {
        return ErrorStats::default();
    }
    let (mut sum, mut sq, mut max, mut over) = (0.0f64, 0.0f64, 0.0f64, 0u64);
    for &e in errors.iter() {
        let e = f64::from(e);
        sum += e;
        sq += e * e;
        max = max.max(e);
        over += u64::from(e > 1.0);
    }
    let k = (n * 95).div_ceil(100).clamp(1, n) - 1;
    let (_, p95, _) = errors.select_nth_unstable_by(k, f32::total_cmp);
    ErrorStats {
        samples: n as u64,
        mean: sum / n as f64,
        rms: (sq / n as f64).sqrt(),
        p95: f64::from(*p95),
        max,
        over_1: over as f64 / n as f64,
    }
}

/// The errors of one θ bin.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct BinReport {
    /// Lower θ bound, degrees (included).
    pub theta_lo: f64,
    /// Upper θ bound, degrees (excluded, except for the last bin).
    pub theta_hi: f64,
    /// Random views in the bin.
    pub views: usize,
    /// Their errors.
    #[serde(flatten)]
    pub stats: ErrorStats,
}

/// The errors of one grid.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct GridReport {
    /// `GθxGφ`.
    pub grid: String,
    /// Gθ.
    pub n_theta: usize,
    /// Gφ.
    pub n_phi: usize,
    /// Size of the `vdim_grid` layer as `f32`: `Gθ·Gφ·W·H·3·4` bytes.
    pub bytes: u64,
    /// Seconds to ray cast the grid.
    pub build_s: f64,
    /// Over every random view.
    pub overall: ErrorStats,
    /// Per θ bin, θ increasing.
    pub bins: Vec<BinReport>,
    /// Mean error of each random view, in the order of [`SamplingReport::views`].
    pub per_view_mean: Vec<f64>,
}

/// Options of [`vdim_sampling`].
#[derive(Clone, Debug, PartialEq)]
pub struct SamplingOptions {
    /// Grids `(Gθ, Gφ)`.
    pub grids: Vec<(usize, usize)>,
    /// Number of random views.
    pub views: usize,
    /// Seed of the random views.
    pub seed: u64,
    /// θ_max of the grids and of the random views, degrees in `(0, 89]`.
    pub theta_max_deg: f64,
    /// Width of the θ bins, degrees.
    pub bin_deg: f64,
    /// Reference grid and rays per texel, shared by the grids and the direct ray casting.
    pub vdim: VdimOptions,
    /// Flat grid size `(Wf, Hf)` that converts offsets to texels.
    pub flat_size: (usize, usize),
}

impl SamplingOptions {
    /// The thesis's grids (8×32, 16×16), 200 views, seed 1, θ_max 80°, 10° bins, one ray per
    /// texel centre, on a `size × size` reference and flat grid.
    pub fn new(size: usize) -> Self {
        Self {
            grids: DEFAULT_GRIDS.to_vec(),
            views: 200,
            seed: 1,
            theta_max_deg: 80.0,
            bin_deg: 10.0,
            vdim: VdimOptions {
                samples: SubTexel::Stratified(1),
                ..VdimOptions::new(size, size)
            },
            flat_size: (size, size),
        }
    }

    fn check(&self) -> Result<(), Error> {
        if !(self.theta_max_deg > 0.0 && self.theta_max_deg <= 89.0) {
            return Err(Error::options(format!(
                "θ_max {}° is outside (0°, 89°]",
                self.theta_max_deg
            )));
        }
        if !(self.bin_deg > 0.0 && self.bin_deg.is_finite())
            || bin_count(self.theta_max_deg, self.bin_deg) > 1000
        {
            return Err(Error::options(format!(
                "θ bin width {}° is not usable",
                self.bin_deg
            )));
        }
        if self.views == 0 || self.views > MAX_VIEWS {
            return Err(Error::options(format!(
                "{} random views: want 1 to {MAX_VIEWS}",
                self.views
            )));
        }
        if self.grids.is_empty() {
            return Err(Error::options("no grid to measure"));
        }
        let (w, h) = (self.vdim.width, self.vdim.height);
        let (wf, hf) = self.flat_size;
        if w == 0 || h == 0 || wf == 0 || hf == 0 {
            return Err(Error::options(format!(
                "empty reference ({w}x{h}) or flat ({wf}x{hf}) grid"
            )));
        }
        let texels = (w as u64).saturating_mul(h as u64);
        for &(a, b) in &self.grids {
            if a < 2 || b < 1 || a.saturating_mul(b) > MAX_GRID_VIEWS {
                return Err(Error::options(format!(
                    "grid {a}x{b}: want Gθ ≥ 2, Gφ ≥ 1, at most {MAX_GRID_VIEWS} views"
                )));
            }
            if texels.saturating_mul((a * b) as u64 * 12) > MAX_VDIM_BYTES {
                return Err(Error::options(format!(
                    "grid {a}x{b} on {w}x{h} texels needs more than {} MiB",
                    MAX_VDIM_BYTES >> 20
                )));
            }
        }
        if texels.saturating_mul(self.views as u64 * 12) > MAX_VDIM_BYTES {
            return Err(Error::options(format!(
                "{} views on {w}x{h} texels need more than {} MiB",
                self.views,
                MAX_VDIM_BYTES >> 20
            )));
        }
        Ok(())
    }
}

/// One random view of a [`SamplingReport`].
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct ViewDir {
    /// θ, degrees.
    pub theta: f64,
    /// φ, degrees.
    pub phi: f64,
}

/// Everything [`vdim_sampling`] measured.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SamplingReport {
    /// Reference grid width W.
    pub width: usize,
    /// Reference grid height H.
    pub height: usize,
    /// Flat grid width Wf (errors are in its texels).
    pub flat_width: usize,
    /// Flat grid height Hf.
    pub flat_height: usize,
    /// Rays per reference texel.
    pub rays_per_texel: usize,
    /// θ_max, degrees.
    pub theta_max_deg: f64,
    /// θ bin width, degrees.
    pub bin_deg: f64,
    /// Seed of the random views.
    pub seed: u64,
    /// The random views.
    pub views: Vec<ViewDir>,
    /// Seconds to ray cast the random views.
    pub direct_s: f64,
    /// Rays of the direct ray casting that hit nothing.
    pub misses: u64,
    /// Per grid, in the order asked.
    pub grids: Vec<GridReport>,
    /// Seconds in all.
    pub seconds: f64,
}

/// The interpolation error of `grid` against the ray-cast `direct` offsets, per view of
/// `direct` and reference texel (`[V][H][W]`), in flat texels (`flat_size`).
///
/// # Panics
/// If the two VDIMs have different reference sizes.
pub fn grid_errors(grid: &VdimGrid, direct: &Vdim, flat_size: (usize, usize)) -> Vec<f32> {
    assert_eq!(
        (grid.width, grid.height),
        (direct.width, direct.height),
        "reference sizes differ"
    );
    let (w, h) = (direct.width, direct.height);
    let (sx, sy) = (flat_size.0 as f64, flat_size.1 as f64);
    direct
        .views
        .par_iter()
        .enumerate()
        .flat_map_iter(|(v, dir)| {
            let (t, p) = (dir.theta as f32, dir.phi as f32);
            (0..h).flat_map(move |j| {
                (0..w).map(move |i| {
                    let a = grid.offset(i, j, t, p);
                    let b = direct.offset(v, i, j);
                    let dx = f64::from(a[0] - b[0]) * sx;
                    let dy = f64::from(a[1] - b[1]) * sy;
                    dx.hypot(dy) as f32
                })
            })
        })
        .collect()
}

/// Runs the experiment on `surface`.
pub fn vdim_sampling(
    surface: &impl Mesostructure,
    opts: &SamplingOptions,
) -> Result<SamplingReport, Error> {
    opts.check()?;
    let started = Instant::now();
    let dirs = random_views(opts.views, opts.theta_max_deg, opts.seed);
    let t = Instant::now();
    let direct = build_vdim(surface, &dirs, &opts.vdim);
    let direct_s = t.elapsed().as_secs_f64();
    let n = opts.vdim.width * opts.vdim.height;
    let nbins = bin_count(opts.theta_max_deg, opts.bin_deg);
    let bin_of: Vec<usize> = dirs
        .iter()
        .map(|d| theta_bin(d.theta, opts.theta_max_deg, opts.bin_deg))
        .collect();
    let mut grids = Vec::with_capacity(opts.grids.len());
    for &(a, b) in &opts.grids {
        let spec = VdimGridSpec {
            n_theta: a,
            n_phi: b,
            theta_max_deg: opts.theta_max_deg,
        };
        let t = Instant::now();
        let grid = build_vdim_grid(surface, spec, &opts.vdim);
        let build_s = t.elapsed().as_secs_f64();
        let mut errors = grid_errors(&grid, &direct, opts.flat_size);
        drop(grid);
        let per_view_mean: Vec<f64> = errors
            .chunks_exact(n)
            .map(|c| c.iter().map(|&e| f64::from(e)).sum::<f64>() / n as f64)
            .collect();
        let mut by_bin: Vec<Vec<f32>> = vec![Vec::new(); nbins];
        let mut views_in = vec![0usize; nbins];
        for (v, c) in errors.chunks_exact(n).enumerate() {
            by_bin[bin_of[v]].extend_from_slice(c);
            views_in[bin_of[v]] += 1;
        }
        let overall = error_stats(&mut errors);
        drop(errors);
        let bins = by_bin
            .iter_mut()
            .enumerate()
            .map(|(k, e)| BinReport {
                theta_lo: k as f64 * opts.bin_deg,
                theta_hi: ((k + 1) as f64 * opts.bin_deg).min(opts.theta_max_deg),
                views: views_in[k],
                stats: error_stats(e),
            })
            .collect();
        grids.push(GridReport {
            grid: format!("{a}x{b}"),
            n_theta: a,
            n_phi: b,
            bytes: (a * b * n * 12) as u64,
            build_s,
            overall,
            bins,
            per_view_mean,
        });
    }
    Ok(SamplingReport {
        width: opts.vdim.width,
        height: opts.vdim.height,
        flat_width: opts.flat_size.0,
        flat_height: opts.flat_size.1,
        rays_per_texel: opts.vdim.samples.count(),
        theta_max_deg: opts.theta_max_deg,
        bin_deg: opts.bin_deg,
        seed: opts.seed,
        views: dirs
            .iter()
            .map(|d| ViewDir {
                theta: d.theta,
                phi: d.phi,
            })
            .collect(),
        direct_s,
        misses: direct.misses,
        grids,
        seconds: started.elapsed().as_secs_f64(),
    })
}

/// The Fig. 8.4 plot: mean (solid) and 95th-percentile (dotted) error per θ bin, one colour per
/// grid.
pub fn plot(r: &SamplingReport) -> crate::plot::LinePlot {
    use crate::plot::{LinePlot, Series, palette};
    let mut p = LinePlot::new(
        format!(
            "VDIM GRID INTERPOLATION ERROR, {} RANDOM VIEWS, {}X{} TEXELS",
            r.views.len(),
            r.width,
            r.height
        ),
        "VIEW THETA (DEG)",
        "ERROR (FLAT TEXELS): MEAN SOLID, P95 DOTTED",
    );
    p.x_range = Some((0.0, r.theta_max_deg));
    p.x_step = Some(r.bin_deg.max(r.theta_max_deg / 20.0));
    for (k, g) in r.grids.iter().enumerate() {
        let pts = |f: &dyn Fn(&BinReport) -> f64| {
            g.bins
                .iter()
                .map(|b| {
                    let y = if b.views > 0 { f(b) } else { f64::NAN };
                    ((b.theta_lo + b.theta_hi) / 2.0, y)
                })
                .collect::<Vec<_>>()
        };
        p.series.push(Series::new(
            format!("{} MEAN {:.3}", g.grid.to_uppercase(), g.overall.mean),
            palette(k),
            pts(&|b| b.stats.mean),
        ));
        p.series.push(
            Series::new(
                format!("{} P95 {:.3}", g.grid.to_uppercase(), g.overall.p95),
                palette(k),
                pts(&|b| b.stats.p95),
            )
            .dotted(),
        );
    }
    p
}

/// A mesostructure to measure, with the grids it lives on.
#[derive(Debug)]
pub struct Surface {
    /// The ray caster (hits carry flat coordinates).
    pub tracer: Tracer,
    /// What it is, in words.
    pub note: String,
    /// Reference grid `(W, H)`.
    pub reference: (usize, usize),
    /// Flat grid `(Wf, Hf)`.
    pub flat: (usize, usize),
    /// Height of the reference plane (tile widths).
    pub reference_z: f64,
}

/// The mesostructure of a synthetic material as `fbtf synth` builds it (relief resolution
/// `max(size, 64)` up to 512, mean value parameterization), on a `size × size` grid.
pub fn material_surface(kind: MaterialKind, size: usize, seed: u64) -> Result<Surface, Error> {
    if !(1..=4096).contains(&size) {
        return Err(Error::options(format!("size {size} is outside 1..=4096")));
    }
    let opts = SynthOptions::new(size);
    let material = Material::new(kind, opts.relief(), seed);
    let scene = Scene::new(&material, &opts).map_err(|e| Error::Synth(e.into()))?;
    Ok(Surface {
        tracer: scene.tracer,
        note: format!(
            "synthetic {kind} (relief {r}x{r}, seed {seed}), {size}x{size} texels",
            r = opts.relief()
        ),
        reference: (size, size),
        flat: (size, size),
        reference_z: 0.0,
    })
}

/// An array's shape and its values.
type Shaped = (Vec<u64>, Vec<f32>);

/// A level-0 `f32` array of `dims` axes with finite values, if the file has it.
fn read_f32(r: &Reader, name: &str, dims: usize) -> Result<Option<Shaped>, Error> {
    let Some(id) = r.array(name, 0) else {
        return Ok(None);
    };
    let spec = &r.info(id).spec;
    if spec.dtype != DType::F32 || spec.shape.len() != dims {
        return Err(Error::input(format!(
            "{name} is {:?} of shape {:?}, want f32 of {dims} axes",
            spec.dtype, spec.shape
        )));
    }
    let shape = spec.shape.clone();
    let vals = fbtf::to_f32(
        DType::F32,
        &r.read_array(id).map_err(|e| Error::context(name, e))?,
    );
    if let Some(k) = vals.iter().position(|v| !v.is_finite()) {
        return Err(Error::input(format!(
            "{name} holds a non-finite value at element {k}"
        )));
    }
    Ok(Some((shape, vals)))
}

/// The mesostructure a `.fbtf` carries (spec §9.5), on the file's reference and flat grids:
/// `meso_height` with `meso_uv` as its parameterization when the mesh arrays are that
/// heightfield's mesh (as `fbtf synth` writes them); else the mesh `meso_vertices` +
/// `meso_uv` + `meso_triangles`; else `meso_height` with the identity parameterization. Errors
/// name the file and say what is missing or wrong.
pub fn file_surface(path: &Path) -> Result<Surface, Error> {
    let e = |err: Error| Error::in_file(path, err);
    let bad = |m: String| e(Error::input(m));
    let r = Reader::open(path).map_err(|err| e(err.into()))?;
    let meta = r.meta();
    let reference = (
        meta.reference.width as usize,
        meta.reference.height as usize,
    );
    let flat = (meta.flat.width as usize, meta.flat.height as usize);
    let reference_z = meta
        .mesostructure
        .as_ref()
        .and_then(|m| m.reference_plane)
        .unwrap_or(0.0);
    let height = read_f32(&r, layers::MESO_HEIGHT, 2).map_err(e)?;
    let verts = read_f32(&r, layers::MESO_VERTICES, 2).map_err(e)?;
    let uvs = read_f32(&r, layers::MESO_UV, 2).map_err(e)?;
    let tris = match r.array(layers::MESO_TRIANGLES, 0) {
        None => None,
        Some(id) => {
            let spec = &r.info(id).spec;
            if spec.dtype != DType::U32 || spec.shape.len() != 2 || spec.shape[1] != 3 {
                return Err(bad(format!(
                    "meso_triangles is {:?} of shape {:?}, want u32 [T, 3]",
                    spec.dtype, spec.shape
                )));
            }
            let bytes = r.read_array(id).map_err(|err| e(err.into()))?;
            let t: Vec<[u32; 3]> = bytes
                .chunks_exact(12)
                .map(|c| {
                    std::array::from_fn(|k| {
                        u32::from_le_bytes([c[4 * k], c[4 * k + 1], c[4 * k + 2], c[4 * k + 3]])
                    })
                })
                .collect();
            Some(t)
        }
    };
    let mesh = match (&verts, &uvs, &tris) {
        (Some((vs, v)), Some((us, u)), Some(t)) => {
            if vs[1] != 3 || us[1] != 2 || vs[0] != us[0] {
                return Err(bad(format!(
                    "meso_vertices {vs:?} and meso_uv {us:?} do not match ([N, 3] and [N, 2])"
                )));
            }
            let nv = vs[0];
            if t.is_empty() {
                return Err(bad("meso_triangles is empty".into()));
            }
            if let Some(k) = t.iter().position(|f| f.iter().any(|&i| u64::from(i) >= nv)) {
                return Err(bad(format!(
                    "meso_triangles {k} refers to a vertex beyond the {nv} of meso_vertices"
                )));
            }
            let pos: Vec<DVec3> = v
                .chunks_exact(3)
                .map(|p| DVec3::new(p[0].into(), p[1].into(), p[2].into()))
                .collect();
            let uv: Vec<DVec2> = u
                .chunks_exact(2)
                .map(|p| DVec2::new(p[0].into(), p[1].into()))
                .collect();
            Some((pos, uv, t.clone()))
        }
        _ => None,
    };
    if let Some((hs, h)) = &height {
        let (hh, hw) = (hs[0] as usize, hs[1] as usize);
        if hh == 0 || hw == 0 {
            return Err(bad("meso_height is empty".into()));
        }
        let hf = Heightfield::new(hw, hh, h.iter().map(|&x| f64::from(x)).collect());
        // the mesh arrays are this heightfield's mesh: use their flat coordinates
        if let Some((pos, uv, _)) = &mesh {
            let hm = hf.to_mesh();
            let same = hm.positions.len() == pos.len()
                && hm
                    .positions
                    .iter()
                    .zip(pos)
                    .all(|(a, b)| a.distance(*b) < 1e-4);
            if same {
                return Ok(Surface {
                    tracer: Tracer::Heightfield(HeightfieldTracer::with_flat_map(
                        hf,
                        FlatMap::PerVertex(uv.clone()),
                    )),
                    note: format!(
                        "the file's heightfield ({hw}x{hh}) with its parameterization (meso_uv)"
                    ),
                    reference,
                    flat,
                    reference_z,
                });
            }
        }
        if mesh.is_none() {
            return Ok(Surface {
                tracer: Tracer::Heightfield(HeightfieldTracer::with_flat_map(
                    hf,
                    FlatMap::Identity,
                )),
                note: format!(
                    "the file's heightfield ({hw}x{hh}), identity parameterization (no mesh with meso_uv)"
                ),
                reference,
                flat,
                reference_z,
            });
        }
    }
    if let Some((pos, uv, t)) = mesh {
        let (nv, nt) = (pos.len(), t.len());
        let tm = fbtf_meso::TileMesh {
            positions: pos,
            triangles: t,
            corners: [0; 4],
            origin: DVec2::ZERO,
        };
        return Ok(Surface {
            tracer: Tracer::Mesh(MeshTracer::new(tm, Some(uv))),
            note: format!(
                "the file's tile mesh ({nv} vertices, {nt} triangles) with its flat coordinates"
            ),
            reference,
            flat,
            reference_z,
        });
    }
    Err(bad(
        "the file carries no mesostructure (meso_height, or meso_vertices + meso_uv + \
         meso_triangles); measure a synthetic material with --material instead"
            .into(),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use fbtf_meso::Sine;

    #[test]
    fn grids_parse() {
        assert_eq!(parse_grid("8x32").unwrap(), (8, 32));
        assert_eq!(parse_grid(" 16X16 ").unwrap(), (16, 16));
        assert_eq!(parse_grid("4×8").unwrap(), (4, 8));
        for bad in ["8", "1x32", "8x0", "ax3", "8x32x2", "1000x1000", ""] {
            assert!(parse_grid(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn random_views_are_deterministic_and_uniform_in_solid_angle() {
        let a = random_views(4000, 80.0, 7);
        assert_eq!(a, random_views(4000, 80.0, 7));
        assert_ne!(a, random_views(4000, 80.0, 8));
        assert!(
            a.iter()
                .all(|d| (0.0..=80.0).contains(&d.theta) && (0.0..360.0).contains(&d.phi))
        );
        // cos θ uniform on [cos 80°, 1]: the fraction below θ is (1 − cos θ)/(1 − cos 80°)
        let c80 = 80f64.to_radians().cos();
        for t in [20.0, 45.0, 60.0, 75.0] {
            let want = (1.0 - f64::cos(f64::to_radians(t))) / (1.0 - c80);
            let got = a.iter().filter(|d| d.theta < t).count() as f64 / a.len() as f64;
            assert!((got - want).abs() < 0.03, "θ < {t}: {got} vs {want}");
        }
        let east = a.iter().filter(|d| d.phi < 180.0).count() as f64 / a.len() as f64;
        assert!((east - 0.5).abs() < 0.03, "{east}");
        // a narrow cap stays within it
        assert!(random_views(100, 5.0, 1).iter().all(|d| d.theta <= 5.0));
    }

    #[test]
    fn theta_bins() {
        assert_eq!(bin_count(80.0, 10.0), 8);
        assert_eq!(bin_count(75.0, 10.0), 8);
        assert_eq!(bin_count(1.0, 10.0), 1);
        assert_eq!(theta_bin(0.0, 80.0, 10.0), 0);
        assert_eq!(theta_bin(9.999, 80.0, 10.0), 0);
        assert_eq!(theta_bin(10.0, 80.0, 10.0), 1);
        assert_eq!(theta_bin(79.9, 80.0, 10.0), 7);
        assert_eq!(theta_bin(80.0, 80.0, 10.0), 7);
        assert_eq!(theta_bin(-1.0, 80.0, 10.0), 0);
        assert_eq!(theta_bin(74.0, 75.0, 10.0), 7);
    }

    #[test]
    fn error_statistics_by_hand() {
        // 20 errors 0.1, 0.2, ..., 2.0
        let mut e: Vec<f32> = (1..=20).rev().map(|k| k as f32 / 10.0).collect();
        let s = error_stats(&mut e);
        assert_eq!(s.samples, 20);
        assert!((s.mean - 1.05).abs() < 1e-6);
        let rms = ((1..=20).map(|k| (k as f64 / 10.0).powi(2)).sum::<f64>() / 20.0).sqrt();
        assert!((s.rms - rms).abs() < 1e-6);
        assert!((s.p95 - 1.9).abs() < 1e-6, "{}", s.p95); // 19th of 20
        assert!((s.max - 2.0).abs() < 1e-6);
        assert!((s.over_1 - 0.5).abs() < 1e-12); // 1.1 ..= 2.0
        assert_eq!(error_stats(&mut []), ErrorStats::default());
        let mut one = [0.5f32];
        assert_eq!(error_stats(&mut one).p95, 0.5);
    }

    fn opts(size: usize, grids: Vec<(usize, usize)>) -> SamplingOptions {
        SamplingOptions {
            grids,
            views: 40,
            ..SamplingOptions::new(size)
        }
    }

    #[test]
    fn zero_offsets_interpolate_to_exactly_zero_error() {
        // a VDIM whose offsets are all zero (no parallax): every grid gives Δ = 0 exactly
        let (w, h) = (5, 3);
        let reference: Vec<[f32; 2]> = (0..w * h).map(|t| [t as f32 / 15.0, 0.5]).collect();
        let zero = |views: Vec<Direction>| Vdim {
            width: w,
            height: h,
            offsets: vec![[0.0; 2]; views.len() * w * h],
            views,
            reference: reference.clone(),
            misses: 0,
        };
        let direct = zero(random_views(50, 80.0, 3));
        for (a, b) in [(2, 1), (8, 32), (16, 16), (5, 7)] {
            let spec = VdimGridSpec::new(a, b);
            let grid = VdimGrid::from_vdim(&zero(spec.views()), spec);
            let e = grid_errors(&grid, &direct, (w, h));
            assert_eq!(e.len(), 50 * w * h);
            assert!(e.iter().all(|&x| x == 0.0), "{a}x{b}");
        }
    }

    #[test]
    fn flat_relief_has_no_error_on_any_grid() {
        // ray cast on a flat relief at the reference plane: offsets are zero up to rounding of
        // the hit points (about 1e-17 tile widths), and so are the errors
        let tracer = HeightfieldTracer::new(Heightfield::flat(16, 16, 0.0));
        let r = vdim_sampling(&tracer, &opts(12, vec![(2, 1), (8, 32), (5, 7)])).unwrap();
        assert_eq!(r.grids.len(), 3);
        for g in &r.grids {
            assert_eq!(g.overall.samples, 40 * 144);
            assert!(g.overall.max < 1e-9, "{}: {}", g.grid, g.overall.max);
            assert_eq!(g.overall.over_1, 0.0);
            assert_eq!(g.bins.len(), 8);
            assert_eq!(g.bins.iter().map(|b| b.views).sum::<usize>(), 40);
            assert!(g.bins.iter().all(|b| b.stats.max < 1e-9));
        }
        assert_eq!(r.views.len(), 40);
        assert_eq!(r.misses, 0);
    }

    #[test]
    fn finer_grids_interpolate_better_on_a_sine_relief() {
        let hf = Heightfield::sines(
            32,
            32,
            0.04,
            &[
                Sine {
                    kx: 1,
                    ky: 1,
                    amplitude: 0.03,
                    phase: 0.2,
                },
                Sine {
                    kx: 2,
                    ky: 0,
                    amplitude: 0.01,
                    phase: 1.0,
                },
            ],
        );
        let tracer = HeightfieldTracer::new(hf);
        let r = vdim_sampling(&tracer, &opts(16, vec![(3, 4), (8, 32), (16, 64)])).unwrap();
        let m: Vec<f64> = r.grids.iter().map(|g| g.overall.mean).collect();
        assert!(m[0] > 0.0, "{m:?}");
        assert!(m[1] < m[0] && m[2] < m[1], "{m:?}");
        // at the zenith bin the error is small for every grid
        for g in &r.grids {
            assert!(g.bins[0].stats.mean <= g.overall.mean, "{}", g.grid);
            assert_eq!(g.per_view_mean.len(), 40);
            assert_eq!(g.bytes, (g.n_theta * g.n_phi * 16 * 16 * 12) as u64);
        }
    }

    #[test]
    fn bad_options_are_refused() {
        let tracer = HeightfieldTracer::new(Heightfield::flat(8, 8, 0.0));
        let mut o = opts(8, vec![(8, 32)]);
        o.theta_max_deg = 90.0;
        assert!(vdim_sampling(&tracer, &o).is_err());
        let mut o = opts(8, vec![]);
        assert!(vdim_sampling(&tracer, &o).is_err());
        o.grids = vec![(1, 4)];
        assert!(vdim_sampling(&tracer, &o).is_err());
        let mut o = opts(8, vec![(8, 32)]);
        o.views = 0;
        assert!(vdim_sampling(&tracer, &o).is_err());
        let mut o = opts(8, vec![(8, 32)]);
        o.bin_deg = 0.0;
        assert!(vdim_sampling(&tracer, &o).is_err());
    }
}
