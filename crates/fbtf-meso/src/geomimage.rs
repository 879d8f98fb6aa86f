//! Geometry images: the surface sampled on the flat-space grid.

use glam::{DVec2, DVec3};

use crate::geom::{wrap_half, wrap01};
use crate::mesh::TileMesh;

/// Position, normal and face per flat texel (thesis §6.5, after Gu et al. 2002).
///
/// Flat texel `(a, b)` (row `b = 0` first) has its centre at `((a+½)/W, (b+½)/H)` in flat space.
#[derive(Clone, Debug, PartialEq)]
pub struct GeometryImages {
    /// Width in texels.
    pub width: usize,
    /// Height in texels.
    pub height: usize,
    /// Surface point (x and y wrapped to `[0,1)`, z the height), `[H, W]`.
    pub positions: Vec<[f32; 3]>,
    /// Unit geometric normal of the face there, `[H, W]`.
    pub normals: Vec<[f32; 3]>,
    /// Face index, `u32::MAX` where no triangle covers the texel, `[H, W]`.
    pub faces: Vec<u32>,
}

/// No face at this texel.
pub const NO_FACE: u32 = u32::MAX;

/// Rasterizes a parameterized tile mesh in flat space at `(s·width) × (s·height)` texels
/// (`s = supersample`, the thesis uses 2).
///
/// Each triangle is drawn with its per-vertex `uvs` as positions, periodically (a triangle over
/// the square's border wraps around); a texel centre is inside a triangle when its barycentric
/// coordinates are all `≥ −1e-9`; where triangles overlap (shared edges), the one in which the
/// centre lies deepest wins. Positions are interpolated linearly over the triangle, so they are
/// exactly the inverse of the parameterization at texel centres.
///
/// # Panics
/// If `uvs` does not have one entry per vertex or a size is zero.
pub fn geometry_images(
    mesh: &TileMesh,
    uvs: &[DVec2],
    width: usize,
    height: usize,
    supersample: u32,
) -> GeometryImages {
    assert_eq!(uvs.len(), mesh.positions.len(), "one uv per vertex");
    let s = supersample.max(1) as usize;
    let (w, h) = (width * s, height * s);
    assert!(w > 0 && h > 0, "empty image");
    let mut out = GeometryImages {
        width: w,
        height: h,
        positions: vec![[0.0; 3]; w * h],
        normals: vec![[0.0; 3]; w * h],
        faces: vec![NO_FACE; w * h],
    };
    let mut depth = vec![f64::NEG_INFINITY; w * h];
    let scale = DVec2::new(w as f64, h as f64);
    for (f, tri) in mesh.triangles.iter().enumerate() {
        // texel space: centre of texel (a, b) at (a, b)
        let q = tri.map(|v| uvs[v as usize] * scale - 0.5);
        let p = tri.map(|v| mesh.positions[v as usize]);
        let area = (q[1] - q[0]).perp_dot(q[2] - q[0]);
        if area == 0.0 {
            continue;
        }
        let normal = (p[1] - p[0]).cross(p[2] - p[0]).normalize_or_zero();
        let lo = q[0].min(q[1]).min(q[2]);
        let hi = q[0].max(q[1]).max(q[2]);
        for b in (lo.y.ceil() as i64)..=(hi.y.floor() as i64) {
            for a in (lo.x.ceil() as i64)..=(hi.x.floor() as i64) {
                let c = DVec2::new(a as f64, b as f64);
                let l0 = (q[1] - c).perp_dot(q[2] - c) / area;
                let l1 = (q[2] - c).perp_dot(q[0] - c) / area;
                let l2 = 1.0 - l0 - l1;
                let d = l0.min(l1).min(l2);
                if d < -1e-9 {
                    continue;
                }
                let k = (b.rem_euclid(h as i64) as usize) * w + a.rem_euclid(w as i64) as usize;
                if d <= depth[k] {
                    continue;
                }
                depth[k] = d;
                let pos: DVec3 = p[0] * l0 + p[1] * l1 + p[2] * l2;
                out.positions[k] = [wrap01(pos.x) as f32, wrap01(pos.y) as f32, pos.z as f32];
                out.normals[k] = normal.as_vec3().to_array();
                out.faces[k] = f as u32;
            }
        }
    }
    out
}

impl GeometryImages {
    /// Filters down by an integer factor (sizes must be multiples of it): per output texel, over
    /// the covered samples of its `factor × factor` block, the periodic mean of x and y, the mean of
    /// z, the normalized mean normal and the most frequent face (the first one in row order among
    /// ties). Texels without covered samples stay at zero with [`NO_FACE`].
    ///
    /// # Panics
    /// If the sizes are not multiples of `factor`.
    pub fn downsample(&self, factor: usize) -> GeometryImages {
        let f = factor.max(1);
        assert!(
            self.width.is_multiple_of(f) && self.height.is_multiple_of(f),
            "size not a multiple of the factor"
        );
        let (w, h) = (self.width / f, self.height / f);
        let mut out = GeometryImages {
            width: w,
            height: h,
            positions: vec![[0.0; 3]; w * h],
            normals: vec![[0.0; 3]; w * h],
            faces: vec![NO_FACE; w * h],
        };
        let mut faces = Vec::with_capacity(f * f);
        for b in 0..h {
            for a in 0..w {
                faces.clear();
                let mut first: Option<DVec2> = None;
                let mut sum_xy = DVec2::ZERO;
                let mut sum_z = 0.0;
                let mut sum_n = DVec3::ZERO;
                for y in b * f..(b + 1) * f {
                    for x in a * f..(a + 1) * f {
                        let k = y * self.width + x;
                        if self.faces[k] == NO_FACE {
                            continue;
                        }
                        let p = self.positions[k];
                        let xy = DVec2::new(f64::from(p[0]), f64::from(p[1]));
                        let base = *first.get_or_insert(xy);
                        sum_xy += DVec2::new(wrap_half(xy.x - base.x), wrap_half(xy.y - base.y));
                        sum_z += f64::from(p[2]);
                        let nn = self.normals[k];
                        sum_n += DVec3::new(f64::from(nn[0]), f64::from(nn[1]), f64::from(nn[2]));
                        faces.push(self.faces[k]);
                    }
                }
                let Some(base) = first else { continue };
                let n = faces.len() as f64;
                let xy = base + sum_xy / n;
                let o = b * w + a;
                out.positions[o] = [wrap01(xy.x) as f32, wrap01(xy.y) as f32, (sum_z / n) as f32];
                out.normals[o] = sum_n.normalize_or_zero().as_vec3().to_array();
                let mut best = (0, NO_FACE);
                for &fc in &faces {
                    let c = faces.iter().filter(|&&g| g == fc).count();
                    if c > best.0 {
                        best = (c, fc);
                    }
                }
                out.faces[o] = best.1;
            }
        }
        out
    }
}
