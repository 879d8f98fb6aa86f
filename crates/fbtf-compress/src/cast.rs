//! `--vdim cast`: the offsets left out and cast from the heightfield (`vdim_cast`) or the tile
//! mesh (`vdim_cast_mesh`) at read time (spec §9.12, annex VC), after checking that the cast
//! reproduces the stored ones.

use fbtf::vdim_cast::{CastAttrs, CastGrid, CastSurface, GRID_STEPS, cast_map, cast_offsets};
use fbtf::{Direction, ReadAt, Reader, layers};

use crate::Error;

/// Rays per texel axis tried: `fbtf synth` casts 1, `fbtf convert` 2 (annex VC.4).
const RAY_CANDIDATES: [u32; 2] = [1, 2];

/// The largest mean difference (flat texels) between cast and stored offsets that still counts
/// as reproducing them.
pub const MAX_MEAN_DIFFERENCE: f64 = 0.25;

/// How the cast offsets of one level compare with the stored ones.
#[derive(Debug, Clone, serde::Serialize)]
pub struct CastCheck {
    /// The level.
    pub level: u64,
    /// The surface cast: `"heightfield"` (layer `vdim_cast`) or `"mesh"` (`vdim_cast_mesh`).
    pub surface: &'static str,
    /// The attributes written on `vdim_cast` (rays, grid steps, flat map).
    pub rays: u32,
    /// Rounding steps per flat texel.
    pub grid_steps: u32,
    /// `"identity"` or `"meso_uv"`.
    pub flat_map: &'static str,
    /// Largest difference of one offset component, in flat texels.
    pub max_difference: f64,
    /// Mean difference over all components of all views, in flat texels.
    pub mean_difference: f64,
    /// Components that differ by more than half a grid step (1/32 flat texel).
    pub beyond_half_step: u64,
    /// Components compared.
    pub components: u64,
    /// Stored bytes of the `vdim_offset` the cast replaces.
    pub stored_bytes: u64,
    /// Seconds casting (every view, every candidate).
    pub seconds: f64,
}

impl CastCheck {
    /// The layer that replaces the offsets: `vdim_cast` or `vdim_cast_mesh`.
    pub fn layer(&self) -> &'static str {
        if self.surface == "mesh" {
            layers::VDIM_CAST_MESH
        } else {
            layers::VDIM_CAST
        }
    }

    /// Whether the output must keep the mesh layers (the mesh cast, or `"meso_uv"`).
    pub fn needs_mesh(&self) -> bool {
        self.surface == "mesh" || self.flat_map == "meso_uv"
    }

    /// The attributes of the layer.
    pub fn attrs(&self) -> CastAttrs {
        CastAttrs {
            rays: self.rays,
            grid_steps: self.grid_steps,
            meso_uv: self.flat_map == "meso_uv",
        }
    }
}

/// Casts the offsets of every level of `r` that stores `vdim_offset` and compares them with the
/// stored ones: per level, the rays per axis (of 1 and 2) that reproduce them best. The surface
/// is the heightfield (`meso_height`, with `meso_uv` where the file's mesh is the heightfield's)
/// or, where the file has a mesh that is not the heightfield's (one that folds over), the tile
/// mesh with its `meso_uv`. Refused (naming the reason) without either, or where the cast does
/// not reproduce the stored offsets (a mean difference above [`MAX_MEAN_DIFFERENCE`] flat
/// texels: a relief that is not the file's, another parameterization).
pub fn check_cast<S: ReadAt>(r: &Reader<S>) -> Result<Vec<CastCheck>, Error> {
    let t = std::time::Instant::now();
    let hf = r.read_height(0)?;
    let mesh = r.read_mesh()?;
    let heightfield_mesh =
        |hf: &layers::Heightfield, m: &layers::Mesh| m.uv.len() == (hf.width + 1) * (hf.height + 1);
    let (surface, kind, meso_uv) = match (&hf, &mesh) {
        (Some(hf), Some(m)) if heightfield_mesh(hf, m) => {
            (CastSurface::new(hf, Some(&m.uv))?, "heightfield", true)
        }
        (Some(hf), None) => (CastSurface::new(hf, None)?, "heightfield", false),
        (_, Some(m)) => (CastSurface::mesh(m, true)?, "mesh", true),
        (None, None) => {
            return Err(Error::Options(
                "--vdim cast needs the mesostructure (meso_height or the mesh layers): this \
                 file has neither, keep --vdim stored"
                    .into(),
            ));
        }
    };
    let meta = r.meta();
    let views = &meta.views.directions;
    let mut out = Vec::new();
    for (id, a) in r.arrays() {
        if a.spec.name != layers::VDIM_OFFSET {
            continue;
        }
        let level = a.spec.level;
        let (fw, fh) = (
            layers::level_size(meta.flat.width, level) as f64,
            layers::level_size(meta.flat.height, level) as f64,
        );
        let texels = (a.spec.shape[1] * a.spec.shape[2]) as usize;
        let stored = |v: usize| r.read_vdim_offset(v as u64, level);
        // the candidate that reproduces a few views best (the most grazing one among them)
        let probe: Vec<usize> = {
            let mut p: Vec<usize> = (0..views.len())
                .step_by(views.len().div_ceil(4).max(1))
                .collect();
            if let Some(g) =
                (0..views.len()).max_by(|&x, &y| views[x].theta.total_cmp(&views[y].theta))
            {
                p.push(g);
            }
            p.sort_unstable();
            p.dedup();
            p
        };
        let diff =
            |grid: &CastGrid, zenith: &[[f64; 2]], v: usize| -> Result<(f64, f64, u64), Error> {
                let cast = cast_offsets(&surface, views[v], zenith, grid)?;
                let have = stored(v)?;
                let (mut max, mut sum, mut beyond) = (0.0f64, 0.0f64, 0u64);
                for (k, (c, s)) in cast.iter().zip(&have).enumerate() {
                    let d =
                        (f64::from(*c) - f64::from(*s)).abs() * if k % 2 == 0 { fw } else { fh };
                    max = max.max(d);
                    sum += d;
                    if d > 0.5 / f64::from(GRID_STEPS) + 1e-9 {
                        beyond += 1;
                    }
                }
                Ok((max, sum, beyond))
            };
        let mut best: Option<(f64, CastGrid, Vec<[f64; 2]>)> = None;
        for rays in RAY_CANDIDATES {
            let grid = CastGrid::for_level(meta, level, rays);
            let zenith = cast_map(&surface, Direction::new(0.0, 0.0), &grid)?;
            let mut sum = 0.0;
            for &v in &probe {
                sum += diff(&grid, &zenith, v)?.1;
            }
            if best.as_ref().is_none_or(|(b, _, _)| sum < *b) {
                best = Some((sum, grid, zenith));
            }
        }
        let (_, grid, zenith) =
            best.ok_or_else(|| Error::Options("--vdim cast: no ray count to try".into()))?;
        let rays = grid.rays;
        let (mut max, mut sum, mut beyond) = (0.0f64, 0.0f64, 0u64);
        for v in 0..views.len() {
            let (m, s, b) = diff(&grid, &zenith, v)?;
            max = max.max(m);
            sum += s;
            beyond += b;
        }
        let components = (views.len() * texels * 2) as u64;
        let mean = sum / components.max(1) as f64;
        if mean > MAX_MEAN_DIFFERENCE {
            return Err(Error::Options(format!(
                "--vdim cast: the offsets cast from the {kind} differ from the stored \
                 vdim_offset@{level} by {mean:.3} flat texels on average (largest {max:.2}, \
                 best of {RAY_CANDIDATES:?} rays per axis), above {MAX_MEAN_DIFFERENCE}: the \
                 stored offsets do not come from this {kind}; keep --vdim stored"
            )));
        }
        out.push(CastCheck {
            level,
            surface: kind,
            rays,
            grid_steps: GRID_STEPS,
            flat_map: if meso_uv { "meso_uv" } else { "identity" },
            max_difference: max,
            mean_difference: mean,
            beyond_half_step: beyond,
            components,
            stored_bytes: r.info(id).stored_bytes,
            seconds: 0.0,
        });
    }
    let secs = t.elapsed().as_secs_f64();
    for c in &mut out {
        c.seconds = secs;
    }
    Ok(out)
}
