//! Mesostructures for Flat-BTFs.
//!
//! A BTF is a set of images of a material, one per (view, light) pair, rectified onto a flat
//! reference plane. The relief of the material (its *mesostructure*) causes parallax. A Flat-BTF
//! stores reflectance on the mesostructure's own surface through a global parameterization onto
//! the unit square (*flat space*), plus *view-dependent indirection maps* (VDIM) giving, per view
//! and reference texel, the flat coordinates of the surface point seen there.
//!
//! This crate provides:
//! - tileable [`Heightfield`]s (with procedural constructors) and periodic [`TileMesh`]es that may
//!   fold over;
//! - fast periodic ray casting: [`HeightfieldTracer`] (min/max mip hierarchy) and [`MeshTracer`]
//!   (BVH), both implementing [`Mesostructure`];
//! - the mean value parameterization onto the unit square ([`mvc_parameterize`]) and
//!   [`GeometryImages`] rasterized from a parameterization;
//! - VDIM construction for a list of views ([`build_vdim`]) or a θ×φ grid ([`build_vdim_grid`]),
//!   and the normative interpolation rule ([`VdimGrid::offset`]).
//!
//! # Example
//! ```
//! use fbtf_meso::{
//!     Direction, FlatMap, Heightfield, HeightfieldTracer, MvcOptions, VdimGridSpec, VdimOptions,
//!     build_vdim, build_vdim_grid,
//! };
//! let hf = Heightfield::random_sines(32, 32, 6, 3, 0.05, 1);
//! let mvc = hf.mvc_uvs(&MvcOptions::default()).unwrap();
//! let tracer = HeightfieldTracer::with_flat_map(hf, FlatMap::PerVertex(mvc.uvs));
//! let opts = VdimOptions::new(16, 16); // 16×16 texels, 2×2 rays each
//! let vdim = build_vdim(&tracer, &fbtf::preset_directions("ubo2003-81").expect("the Bonn preset"), &opts);
//! assert_eq!(vdim.offsets.len(), 81 * 16 * 16);
//! let grid = build_vdim_grid(&tracer, VdimGridSpec::new(4, 8), &opts);
//! let delta = grid.offset(3, 7, 52.0, 100.0); // Δ for view (52°, 100°) at texel (3, 7)
//! assert!(delta[0].hypot(delta[1]) < 0.5);
//! ```
//!
//! # Conventions
//! - **Units.** The tile is the unit square `[0,1)²` in x and y; heights z are in tile widths. The
//!   reference plane is the sample's base `z = 0`, heights are `≥ 0` (by default at most 0.10).
//!   Everything is periodic with period 1 in x and y.
//! - **Texels.** Texel `(i, j)` of a `W×H` grid has column `i` (x) and row `j` (y) and its centre at
//!   `((i+½)/W, (j+½)/H)`. Arrays store row `j = 0` first (y grows with the row index, as in
//!   OpenGL). Image files store the top row first, so image row `r` is `j = H−1−r`.
//! - **Directions.** `(θ, φ)` in degrees is the unit vector `(sinθ cosφ, sinθ sinφ, cosθ)`, pointing
//!   from the surface towards the viewer or light; φ turns from +x towards +y (counter-clockwise
//!   seen from +z). See [`Direction`].
//! - **Flat space.** Coordinates `(u, v) ∈ [0,1)²`, periodic; flat texel `(a, b)` of a `Wf×Hf` grid
//!   has its centre at `((a+½)/Wf, (b+½)/Hf)`.
//! - **VDIM.** For view `v` and reference texel `(i, j)`: the flat coordinates of the surface point
//!   visible from a viewer at infinity in direction `v` along the line through the reference-plane
//!   point `(x, y, 0)`, i.e. the hit nearest to the viewer, averaged over several sub-texel
//!   positions on unwrapped coordinates (the hit's flat coordinates plus the whole periods between
//!   the reference point's tile and the tile copy hit). Stored as the reference `R(i, j)` = VDIM of
//!   the zenith view wrapped to `[0,1)²` plus offsets `Δ_v(i, j) = VDIM_v(i, j) − VDIM_0(i, j)` on
//!   unwrapped coordinates: displacements, not reduced modulo 1, each axis within `[−4, 4]`, in
//!   unit-square units (thesis eq. 8.1). Array layouts: `R` is `[H, W, 2]` (u, v) and offsets are
//!   `[V, H, W, 2]`.
//! - **VDIM grid** (thesis eq. 8.2): views `θ_a = a·θ_max/(Gθ−1)`, `a = 0..Gθ`, and
//!   `φ_b = b·360°/Gφ`, `b = 0..Gφ`; per texel `d = |Δ| ≥ 0` and the unit `δ = Δ/|Δ|`, with
//!   `δ := (cos φ_b, sin φ_b)` where `d = 0`. Layout `[Gθ, Gφ, H, W, 3]` = `(d, δx, δy)`. See
//!   [`VdimGrid::offset`] for the interpolation rule.
//! - **Geometry images.** Per flat texel: position, unit normal, face id (`u32::MAX` = none),
//!   computed at `s·Wf × s·Hf` for a supersampling factor `s` and optionally filtered down.
//! - **Identity parameterization.** For a heightfield, `(u, v) = (x, y)` of the surface point
//!   (modulo 1).
//!
//! # Notes
//! - Offsets are unwrapped: with heights up to 0.10 and views up to θ = 80°, the parallax
//!   `h·tanθ` reaches 0.57, beyond ½, and `d` stays continuous between neighbouring grid views.
//! - Mean value coordinates are close to conformal rather than area preserving. For relief that
//!   varies along one axis they spread area exactly uniformly (arc length); for relief varying in
//!   both axes (bumps, random sines) their spread of flat-to-surface area ratios can exceed that of
//!   the identity map `(x, y)`, which is therefore offered too.

mod geom;
mod geomimage;
mod heightfield;
mod hf_trace;
mod mesh;
mod param;
mod vdim;

pub use geom::{
    Direction, DirectionVec, Hit, Mesostructure, Ray, SplitMix64, periodic_mean, wrap_half,
    wrap_half_2, wrap01, wrap01_2,
};
pub use geomimage::{GeometryImages, NO_FACE, geometry_images};
pub use heightfield::{Bump, Heightfield, Sine};
pub use hf_trace::{FlatMap, HeightfieldTracer};
pub use mesh::{MAX_TRAVEL, MeshTracer, TileMesh};
pub use param::{MvcOptions, ParamError, Parameterization, mvc_parameterize};
pub use vdim::{
    SubTexel, Vdim, VdimGrid, VdimGridSpec, VdimOptions, build_vdim, build_vdim_grid, vdim_map,
};
