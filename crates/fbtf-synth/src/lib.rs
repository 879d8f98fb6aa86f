//! Procedural materials with ground truth, after the thesis's synthetic data set (§6–§7.1).
//!
//! For a material ([`MaterialKind`]: `bouton`, `isba`, `tricot`, `eponge`), a direction set, a
//! resolution and a supersampling factor, [`write_material`] produces
//! - the classic BTF, rendered from the reference plane (thesis §6.4): per reference texel and
//!   view, rays through the texel's sub-sample points towards the viewer, the nearest hit, its
//!   shadowing per light, shading. [`Scene::render_classic`] casts one shadow ray per hit and
//!   light; [`write_material`] uses [`Scene::render_classic_prepared`], which takes the answer
//!   of the Flat-BTF's samples around the hit where they agree (shadowing does not depend on the
//!   view) and casts a ray only near shadow edges — about 6% of the decisions at 256 texels;
//! - the Flat-BTF (§6.5): geometry images of the mean value parameterization at `s×` resolution;
//!   per fine flat sample and view, a ray towards the viewer — blocked or facing away: undefined
//!   (mask 0) — else shading per light, filtered down ([`Scene::render_flat`]); undefined samples
//!   optionally filled by the toolchain's filler ([`fbtf::fill::ViewFill`], from the texel's
//!   other views);
//! - the VDIM per view (and on a θ×φ grid), the mesostructure and the geometry images,
//!
//! all in one `.fbtf`, next to the classic images (UBO2003 names, [`ubo_name`]) and a height map.
//!
//! Shading: the modified Phong BRDF ([`Phong`], Lafortune & Willems 1994) with a procedural albedo
//! defined on the surface (by the material's own surface coordinates, position and normal), a white
//! directional light of irradiance π at normal incidence, hard shadows, and optionally one bounce of
//! Monte-Carlo indirect light. Both renderings shade the same surface point identically (smooth
//! normals interpolated from per-vertex normals, the BRDF evaluated at the same surface
//! coordinates), so a classic image equals the Flat-BTF looked up through the VDIM up to filtering.
//!
//! ```
//! use fbtf_synth::{Material, MaterialKind, Scene, SynthOptions};
//! let mut opts = SynthOptions::new(8);
//! opts.views.truncate(7);
//! opts.lights.truncate(7);
//! let m = Material::new(MaterialKind::Tricot, 16, 1);
//! let scene = Scene::new(&m, &opts).unwrap();
//! let (img, misses) = scene.render_classic(opts.views[3], &opts.lights, 8);
//! assert_eq!((img.len(), misses), (7 * 8 * 8 * 3, 0));
//! ```

mod material;
mod output;
mod render;
mod shade;

pub use material::{Geometry, Material, MaterialKind};
pub use output::{
    ImageFormat, Progress, Report, SynthError, ubo_name, vdim_options, write_material,
};
pub use render::{ClassicStats, FlatPrep, Scene, SceneError, SurfacePoint, SynthOptions, Tracer};
pub use shade::Phong;

/// Re-exported for callers building direction lists and view grids.
pub use fbtf_meso::{Direction, VdimGridSpec};
