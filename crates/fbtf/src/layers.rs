//! The layers of a Flat-BTF (spec §9): names, element types, shapes and levels.

use crate::array::{ArraySpec, DType};
use crate::error::{Error, FormatKind, Location, Result};
use crate::meta::Metadata;

/// Reflectance samples `[V, L, Hf, Wf, C]` (spec §9.1).
pub const REFLECTANCE: &str = "reflectance";
/// Visibility masks `[V, Hf, Wf]` (spec §9.2).
pub const MASK: &str = "mask";
/// VDIM reference `[H, W, 2]` (spec §9.3).
pub const VDIM_REF: &str = "vdim_ref";
/// VDIM offsets `[V, H, W, 2]` (spec §9.3).
pub const VDIM_OFFSET: &str = "vdim_offset";
/// VDIM on a view grid `[Gθ, Gφ, H, W, 3]` (spec §9.4).
pub const VDIM_GRID: &str = "vdim_grid";
/// Heightfield `[Hm, Wm]` (spec §9.5).
pub const MESO_HEIGHT: &str = "meso_height";
/// Mesh vertex positions `[N, 3]` (spec §9.5).
pub const MESO_VERTICES: &str = "meso_vertices";
/// Mesh vertex flat coordinates `[N, 2]` (spec §9.5).
pub const MESO_UV: &str = "meso_uv";
/// Mesh triangles `[T, 3]` (spec §9.5).
pub const MESO_TRIANGLES: &str = "meso_triangles";
/// Geometry image positions `[Hg, Wg, 3]` (spec §9.6).
pub const GEOM_POSITION: &str = "geom_position";
/// Geometry image normals `[Hg, Wg, 3]` (spec §9.6).
pub const GEOM_NORMAL: &str = "geom_normal";
/// Geometry image triangle ids `[Hg, Wg]` (spec §9.6).
pub const GEOM_FACE: &str = "geom_face";
/// Quantized appearance `[Hf, Wf]` (spec §9.7).
pub const APPEARANCE_Q: &str = "appearance_q";
/// Angular factors `[C, N, V, L]` (spec §9.11, annex FZ; minor version 1).
pub const FACTOR_ANGULAR: &str = "factor_angular";
/// Spatial factors `[C, N, Hf, Wf]` (spec §9.11, annex FZ; minor version 1).
pub const FACTOR_SPATIAL: &str = "factor_spatial";
/// Offsets cast from the heightfield instead of stored, `u8 [V]` (spec §9.12, annex VC; minor
/// version 2).
pub const VDIM_CAST: &str = "vdim_cast";
/// Offsets cast from the tile mesh instead of stored, `u8 [V]` (spec §9.12, annex VC; minor
/// version 3).
pub const VDIM_CAST_MESH: &str = "vdim_cast_mesh";
/// The share of each light reaching each flat texel of a factorized level, `u8 [L, Hf, Wf]` (spec
/// §9.11, annex FZ.1.7; minor version 4).
pub const FACTOR_VISIBILITY: &str = "factor_visibility";

/// Every layer name of this version with its criticality (spec §9 table).
pub const KNOWN: [(&str, bool); 18] = [
    (REFLECTANCE, true),
    (MASK, true),
    (VDIM_REF, true),
    (VDIM_OFFSET, true),
    (VDIM_GRID, false),
    (MESO_HEIGHT, false),
    (MESO_VERTICES, false),
    (MESO_UV, false),
    (MESO_TRIANGLES, false),
    (GEOM_POSITION, false),
    (GEOM_NORMAL, false),
    (GEOM_FACE, false),
    (APPEARANCE_Q, false),
    (FACTOR_ANGULAR, true),
    (FACTOR_SPATIAL, true),
    (VDIM_CAST, true),
    (VDIM_CAST_MESH, true),
    (FACTOR_VISIBILITY, true),
];

/// Criticality of a known layer, `None` for unknown names.
pub fn known_critical(name: &str) -> Option<bool> {
    KNOWN.iter().find(|(n, _)| *n == name).map(|(_, c)| *c)
}

/// The minor version that defines a known layer (annex FZ.1.2, VC.1.3): 1 for the factor
/// layers, 2 for `vdim_cast`, 3 for `vdim_cast_mesh`, 4 for `factor_visibility`, 0 for the
/// others.
pub fn since_minor(name: &str) -> u16 {
    match name {
        FACTOR_ANGULAR | FACTOR_SPATIAL => 1,
        VDIM_CAST => 2,
        VDIM_CAST_MESH => 3,
        FACTOR_VISIBILITY => 4,
        _ => 0,
    }
}

/// Criticality of a layer as a reader of minor version `minor` knows it: `None` for names that
/// version does not define.
pub fn known_critical_in(name: &str, minor: u16) -> Option<bool> {
    known_critical(name).filter(|_| since_minor(name) <= minor)
}

/// Size of a spatial axis at a level (spec §9.8).
pub fn level_size(size0: u64, level: u64) -> u64 {
    if level >= 64 {
        1
    } else {
        (size0 >> level).max(1)
    }
}

/// The default `reflectance` chunk grid (spec §9.9): `[3, 9, 16, 16, C]`, clipped to the shape.
pub fn default_reflectance_chunks(shape: [u64; 5]) -> [u64; 5] {
    let want = [3, 9, 16, 16, shape[4]];
    std::array::from_fn(|k| want[k].min(shape[k]))
}

/// Check a known layer's dtype, shape, criticality and level sizes against the metadata
/// (spec §9, FB4010, FB4011). `geom_w0` etc. are the level-0 shapes of layers sized by themselves.
pub(crate) fn check_layer(spec: &ArraySpec, meta: &Metadata) -> Result<()> {
    let loc = || Location::array(spec.label());
    let v = meta.views.len() as u64;
    let l = meta.lights.len() as u64;
    let c = meta.samples.channels.len() as u64;
    let lv = spec.level;
    let (fw, fh) = (
        level_size(meta.flat.width, lv),
        level_size(meta.flat.height, lv),
    );
    let (rw, rh) = (
        level_size(meta.reference.width, lv),
        level_size(meta.reference.height, lv),
    );
    let bad = |expected: String| {
        Error::format(
            FormatKind::LayerShape,
            loc(),
            format!(
                "{} {:?}, expected {expected}",
                spec.dtype.name(),
                spec.shape
            ),
        )
    };
    let s = spec.shape.as_slice();
    let dt = spec.dtype;
    let rank_ok = |r: usize| s.len() == r;
    match spec.name.as_str() {
        REFLECTANCE => {
            let want = meta.samples.encoding.dtype();
            if dt != want || s != [v, l, fh, fw, c] {
                return Err(bad(format!(
                    "{} [{v}, {l}, {fh}, {fw}, {c}] (views, lights, flat height, flat width, channels at level {lv})",
                    want.name()
                )));
            }
        }
        MASK => {
            if dt != DType::Bit || s != [v, fh, fw] {
                return Err(bad(format!("bit [{v}, {fh}, {fw}]")));
            }
        }
        VDIM_REF => {
            if dt != DType::F32 || s != [rh, rw, 2] {
                return Err(bad(format!("f32 [{rh}, {rw}, 2]")));
            }
        }
        VDIM_OFFSET => {
            if !matches!(dt, DType::F32 | DType::F16) || s != [v, rh, rw, 2] {
                return Err(bad(format!("f32 or f16 [{v}, {rh}, {rw}, 2]")));
            }
        }
        VDIM_CAST | VDIM_CAST_MESH => {
            if dt != DType::U8 || s != [v] {
                return Err(bad(format!("u8 [{v}] (views)")));
            }
        }
        VDIM_GRID => {
            if dt != DType::F32 || !rank_ok(5) || s[0] < 2 || s[2..] != [rh, rw, 3] {
                return Err(bad(format!("f32 [Gθ >= 2, Gφ, {rh}, {rw}, 3]")));
            }
        }
        MESO_HEIGHT => {
            if dt != DType::F32 || !rank_ok(2) {
                return Err(bad("f32 [Hm, Wm]".into()));
            }
        }
        MESO_VERTICES | GEOM_POSITION | GEOM_NORMAL => {
            let r = if spec.name == MESO_VERTICES { 2 } else { 3 };
            if dt != DType::F32 || !rank_ok(r) || s[r - 1] != 3 {
                return Err(bad(format!("f32 with rank {r} and last axis 3")));
            }
        }
        MESO_UV => {
            if dt != DType::F32 || !rank_ok(2) || s[1] != 2 {
                return Err(bad("f32 [N, 2]".into()));
            }
        }
        MESO_TRIANGLES => {
            if dt != DType::U32 || !rank_ok(2) || s[1] != 3 {
                return Err(bad("u32 [T, 3]".into()));
            }
        }
        GEOM_FACE => {
            if dt != DType::U32 || !rank_ok(2) {
                return Err(bad("u32 [Hg, Wg]".into()));
            }
        }
        FACTOR_VISIBILITY => {
            if dt != DType::U8 || s != [l, fh, fw] {
                return Err(bad(format!(
                    "u8 [{l}, {fh}, {fw}] (lights, flat height, flat width at level {lv})"
                )));
            }
        }
        APPEARANCE_Q => {
            if dt != DType::U32 || s != [fh, fw] {
                return Err(bad(format!("u32 [{fh}, {fw}]")));
            }
        }
        FACTOR_ANGULAR | FACTOR_SPATIAL => {
            let (a, b, what) = if spec.name == FACTOR_ANGULAR {
                (v, l, "views, lights")
            } else {
                (fh, fw, "flat height, flat width")
            };
            let max = crate::factor::MAX_COMPONENTS;
            if dt != DType::F16 || !rank_ok(4) || s[0] != c || !(1..=max).contains(&s[1]) {
                return Err(bad(format!(
                    "f16 [{c}, N, {a}, {b}] (channels, components N in 1..={max}, {what})"
                )));
            }
            if s[2..] != [a, b] {
                return Err(bad(format!(
                    "f16 [{c}, {}, {a}, {b}] ({what} at level {lv})",
                    s[1]
                )));
            }
        }
        _ => return Ok(()),
    }
    if let Some(want) = known_critical(&spec.name)
        && want != spec.critical
    {
        return Err(Error::format(
            FormatKind::LayerShape,
            loc(),
            format!("critical is {}, expected {want}", spec.critical),
        ));
    }
    if matches!(
        spec.name.as_str(),
        MESO_HEIGHT | MESO_VERTICES | MESO_UV | MESO_TRIANGLES | FACTOR_ANGULAR
    ) && spec.level != 0
    {
        return Err(Error::format(
            FormatKind::LevelSize,
            loc(),
            format!(
                "level {}, expected 0: {} has no levels",
                spec.level,
                if spec.name == FACTOR_ANGULAR {
                    "the angular factor (annex FZ.1.1)"
                } else {
                    "a mesostructure layer"
                }
            ),
        ));
    }
    Ok(())
}

/// A tile mesh (spec §9.5): `meso_vertices`, `meso_uv` (its flat coordinates, the
/// parameterization) and `meso_triangles`, as [`crate::Writer::write_mesh`] writes and
/// [`crate::Reader::read_mesh`] reads them.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Mesh {
    /// Vertex positions in tile widths, one period.
    pub positions: Vec<[f32; 3]>,
    /// Flat coordinates of each vertex (spec §2.5).
    pub uv: Vec<[f32; 2]>,
    /// Vertex indices, counter-clockwise seen from outside the material.
    pub triangles: Vec<[u32; 3]>,
}

/// A tileable heightfield (`meso_height`, spec §9.5): `width × height` samples at texel centres,
/// row `y = 0` first, in tile widths.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Heightfield {
    /// Samples per row (`Wm`).
    pub width: usize,
    /// Rows (`Hm`).
    pub height: usize,
    /// `height × width` heights, row-major.
    pub values: Vec<f32>,
}

/// The view-grid VDIM (`vdim_grid`, spec §9.4) of one level.
#[derive(Debug, Clone, PartialEq)]
pub struct VdimGrid {
    /// Grid size along θ (`Gθ ≥ 2`).
    pub g_theta: usize,
    /// Grid size along φ (`Gφ`).
    pub g_phi: usize,
    /// Reference width `W_l`.
    pub width: usize,
    /// Reference height `H_l`.
    pub height: usize,
    /// The `theta_max_deg` attribute (80 when absent).
    pub theta_max_deg: f64,
    /// `[Gθ, Gφ, H, W, 3]` values `(d, δx, δy)`.
    pub values: Vec<f32>,
}

/// Levels (spec §9.8, FB4011) and layer dependencies (§9.10, FB4013), array by array in
/// descriptor order. Presence is by descriptor (understood or skipped); the `vdim_grid` grid axes
/// are compared between understood arrays. The reader (spec §13 step 7) and the writer both
/// apply these rules.
pub(crate) fn level_and_dependency_errors(
    meta: &Metadata,
    understood: &[&ArraySpec],
) -> Vec<Error> {
    let present = |name: &str, level: u64| {
        meta.arrays
            .iter()
            .any(|a| a.name == name && a.level == level)
    };
    let mut seen = std::collections::HashSet::new();
    let mut out = Vec::new();
    for d in &meta.arrays {
        if !seen.insert((d.name.as_str(), d.level)) {
            continue; // a duplicate, FB4003
        }
        let loc = || Location::array(format!("{}@{}", d.name, d.level));
        if d.level > 0 && !present(&d.name, 0) {
            out.push(Error::format(
                FormatKind::LevelSize,
                loc(),
                format!("level {} exists without level 0", d.level),
            ));
        } else if d.name == VDIM_GRID
            && d.level > 0
            && let Some(a) = understood
                .iter()
                .find(|a| a.name == d.name && a.level == d.level)
            && let Some(b) = understood.iter().find(|b| b.name == d.name && b.level == 0)
            && a.shape[..2] != b.shape[..2]
        {
            out.push(Error::format(
                FormatKind::LevelSize,
                loc(),
                format!(
                    "grid axes {:?} at level {}, but level 0 has {:?}",
                    &a.shape[..2],
                    d.level,
                    &b.shape[..2]
                ),
            ));
        }
        if d.name == MASK && !present(REFLECTANCE, d.level) && !present(FACTOR_SPATIAL, d.level) {
            out.push(Error::format(
                FormatKind::LayerDependency,
                loc(),
                format!(
                    "mask@{0} requires reflectance@{0} or factor_spatial@{0}",
                    d.level
                ),
            ));
        }
        // The angular factor is level 0 only: every level's spatial factor needs it there.
        let at = if d.name == FACTOR_SPATIAL { 0 } else { d.level };
        let at_of = |need: &str| {
            if matches!(need, MESO_HEIGHT | MESO_VERTICES | MESO_UV | MESO_TRIANGLES) {
                0
            } else {
                at
            }
        };
        let needs: &[&str] = match d.name.as_str() {
            FACTOR_SPATIAL => &[FACTOR_ANGULAR],
            FACTOR_ANGULAR => &[FACTOR_SPATIAL],
            FACTOR_VISIBILITY => &[FACTOR_SPATIAL],
            VDIM_OFFSET | VDIM_GRID => &[VDIM_REF],
            VDIM_CAST => &[VDIM_REF, MESO_HEIGHT],
            VDIM_CAST_MESH => &[VDIM_REF, MESO_VERTICES, MESO_UV, MESO_TRIANGLES],
            MESO_VERTICES => &[MESO_UV, MESO_TRIANGLES],
            MESO_UV => &[MESO_VERTICES, MESO_TRIANGLES],
            MESO_TRIANGLES => &[MESO_VERTICES, MESO_UV],
            _ => &[],
        };
        for need in needs.iter().filter(|n| !present(n, at_of(n))) {
            out.push(Error::format(
                FormatKind::LayerDependency,
                loc(),
                format!("{}@{} requires {need}@{}", d.name, d.level, at_of(need)),
            ));
        }
        // The component axis N is one for both factor layers (annex FZ.1.1).
        if d.name == FACTOR_SPATIAL
            && let Some(sp) = understood
                .iter()
                .find(|a| a.name == d.name && a.level == d.level)
            && let Some(an) = understood
                .iter()
                .find(|a| a.name == FACTOR_ANGULAR && a.level == 0)
            && sp.shape[1] != an.shape[1]
        {
            out.push(Error::format(
                FormatKind::LayerShape,
                loc(),
                format!(
                    "{} components, but factor_angular@0 has {}",
                    sp.shape[1], an.shape[1]
                ),
            ));
        }
    }
    // Two representations of one quantity at a level, in increasing level: the reflectance
    // (annex FZ.1.4) and the offsets (annex VC.1.4).
    for (layer, other, kind, what) in [
        (
            FACTOR_SPATIAL,
            REFLECTANCE,
            FormatKind::TwoReflectances,
            "one representation per level",
        ),
        (
            VDIM_CAST,
            VDIM_OFFSET,
            FormatKind::TwoOffsets,
            "the offsets are stored or cast, not both",
        ),
        (
            VDIM_CAST_MESH,
            VDIM_OFFSET,
            FormatKind::TwoOffsets,
            "the offsets are stored or cast, not both",
        ),
        (
            VDIM_CAST_MESH,
            VDIM_CAST,
            FormatKind::TwoOffsets,
            "the offsets are cast from one surface, not two",
        ),
    ] {
        let mut levels: Vec<u64> = meta
            .arrays
            .iter()
            .filter(|a| a.name == layer && present(other, a.level))
            .map(|a| a.level)
            .collect();
        levels.sort_unstable();
        levels.dedup();
        for l in levels {
            out.push(Error::format(
                kind,
                Location::array(format!("{layer}@{l}")),
                format!("{other}@{l} and {layer}@{l}: {what}"),
            ));
        }
    }
    out
}
