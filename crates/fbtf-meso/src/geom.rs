//! Directions, rays, hits and periodic helpers shared by the whole crate.

use glam::{DVec2, DVec3};

/// The direction type of the whole toolchain: `(θ, φ)` in degrees with the unit vector of spec
/// §2.4, `(sinθ cosφ, sinθ sinφ, cosθ)`, pointing from the surface towards the viewer or the light.
pub use fbtf::Direction;

/// The unit vector of a [`Direction`] as a `glam` vector: [`Direction::to_vector`], and
/// [`Direction::from_vector`] back.
pub trait DirectionVec {
    /// [`Direction::to_vector`] as a [`DVec3`].
    fn to_dvec3(self) -> DVec3;
}

impl DirectionVec for Direction {
    fn to_dvec3(self) -> DVec3 {
        DVec3::from_array(self.to_vector())
    }
}

/// A ray `origin + t·dir`. `dir` need not be normalized; hit distances are in units of `dir`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ray {
    /// Start point (any position; everything is periodic in x and y).
    pub origin: DVec3,
    /// Direction (non-zero).
    pub dir: DVec3,
}

impl Ray {
    /// A ray from an origin and a direction.
    pub const fn new(origin: DVec3, dir: DVec3) -> Self {
        Self { origin, dir }
    }

    /// The point at parameter `t`.
    pub fn at(&self, t: f64) -> DVec3 {
        self.origin + self.dir * t
    }

    /// The ray that sees, from a viewer at infinity in direction `view`, the surface point visible
    /// through the reference-plane point `(x, y, 0)`: it starts on that line at height `z_start`
    /// (above the whole mesostructure) and travels towards the plane, so its first hit is the hit
    /// nearest to the viewer. `view` must have `θ < 90°`.
    pub fn from_viewer(x: f64, y: f64, view: DVec3, z_start: f64) -> Self {
        let s = z_start / view.z;
        Self::new(DVec3::new(x + view.x * s, y + view.y * s, z_start), -view)
    }
}

/// A ray–surface intersection.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hit {
    /// Ray parameter of the hit.
    pub t: f64,
    /// Hit point `origin + t·dir` (not wrapped: x and y may lie outside the unit tile).
    pub position: DVec3,
    /// Unit geometric normal of the hit triangle, oriented by its winding (outwards; for a
    /// heightfield always `z > 0`). It is not flipped towards the ray.
    pub normal: DVec3,
    /// Index of the hit triangle in the tile's mesh (see [`crate::Heightfield::to_mesh`] for the
    /// numbering of heightfield triangles).
    pub face: u32,
    /// Flat-space coordinates `(u, v)` of the hit, in `[0, 1)²`.
    pub uv: DVec2,
    /// The same flat coordinates unwrapped: the flat coordinates of the hit on the tile copy that
    /// was hit plus that copy's lattice translation, so they vary continuously along the unwrapped
    /// surface (`uv` is this reduced modulo 1). For a flat map close to `(x, y)` they stay close
    /// to the hit's `(x, y)`.
    pub uv_unwrapped: DVec2,
}

/// Anything rays can be cast against: a periodic mesostructure with its flat-space parameterization.
pub trait Mesostructure: Sync {
    /// Nearest hit with `t ∈ [t_min, t_max]`, if any. Rays leaving the surface (shadow rays)
    /// should start slightly off it or use a small positive `t_min` to skip the starting point.
    /// Rays staying within the surface's height range are followed for at most
    /// [`crate::MAX_TRAVEL`] tile widths.
    fn intersect(&self, ray: &Ray, t_min: f64, t_max: f64) -> Option<Hit>;

    /// Whether anything is hit with `t ∈ [t_min, t_max]` (shadow rays). The default calls
    /// [`Mesostructure::intersect`]; the tracers of this crate override it with an any-hit query
    /// that stops at the first triangle found.
    fn occluded(&self, ray: &Ray, t_min: f64, t_max: f64) -> bool {
        self.intersect(ray, t_min, t_max).is_some()
    }

    /// Lowest and highest z of the surface.
    fn z_range(&self) -> (f64, f64);
}

/// `x` reduced to `[0, 1)`.
#[inline]
pub fn wrap01(x: f64) -> f64 {
    let r = x - x.floor();
    // `x - floor(x)` can round up to exactly 1 for tiny negative x.
    if r >= 1.0 { 0.0 } else { r }
}

/// `x` reduced to `(−½, ½]` (the shortest periodic difference).
#[inline]
pub fn wrap_half(x: f64) -> f64 {
    let r = x - x.round();
    // `round` sends ±½ away from zero; we want ½ kept and −½ sent to ½.
    if r <= -0.5 { r + 1.0 } else { r }
}

/// Both components reduced to `[0, 1)`.
#[inline]
pub fn wrap01_2(p: DVec2) -> DVec2 {
    DVec2::new(wrap01(p.x), wrap01(p.y))
}

/// Both components reduced to `(−½, ½]`.
#[inline]
pub fn wrap_half_2(p: DVec2) -> DVec2 {
    DVec2::new(wrap_half(p.x), wrap_half(p.y))
}

/// Periodic mean of points of the unit torus: each point is unwrapped next to the first one, the
/// mean is taken and wrapped back to `[0, 1)²`. Returns `None` for an empty input.
pub fn periodic_mean(points: &[DVec2]) -> Option<DVec2> {
    let first = *points.first()?;
    let sum = points
        .iter()
        .fold(DVec2::ZERO, |acc, p| acc + wrap_half_2(*p - first));
    Some(wrap01_2(first + sum / points.len() as f64))
}

/// A small deterministic generator (SplitMix64) for procedural content and sampling jitter.
#[derive(Clone, Debug)]
pub struct SplitMix64(pub u64);

impl SplitMix64 {
    /// Next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in `[0, 1)`.
    pub fn next_f64(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Uniform in `[lo, hi)`.
    pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.next_f64()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn direction_convention() {
        let v = Direction::new(90.0, 90.0).to_dvec3();
        assert!((v - DVec3::Y).length() < 1e-12, "φ = 90° must point to +y");
        let v = Direction::new(90.0, 0.0).to_dvec3();
        assert!((v - DVec3::X).length() < 1e-12);
        assert!((Direction::new(0.0, 0.0).to_dvec3() - DVec3::Z).length() < 1e-12);
        let d = Direction::from_vector(Direction::new(37.0, 250.0).to_vector());
        assert!((d.theta - 37.0).abs() < 1e-9 && (d.phi - 250.0).abs() < 1e-9);
        assert_eq!(
            fbtf::preset_directions("ubo2003-81")
                .expect("the Bonn preset")
                .len(),
            81
        );
    }

    #[test]
    fn wrapping() {
        assert_eq!(wrap01(-0.25), 0.75);
        assert_eq!(wrap01(3.0), 0.0);
        assert!(wrap01(-1e-20) < 1.0);
        assert_eq!(wrap_half(0.5), 0.5);
        assert_eq!(wrap_half(-0.5), 0.5);
        assert_eq!(wrap_half(0.75), -0.25);
        assert!((wrap_half(-0.7) - 0.3).abs() < 1e-15);
        let m = periodic_mean(&[DVec2::new(0.95, 0.5), DVec2::new(0.05, 0.5)]).unwrap();
        assert!(m.x.abs() < 1e-12 || (m.x - 1.0).abs() < 1e-12, "{m}");
    }

    #[test]
    fn viewer_ray_passes_through_reference_point() {
        let v = Direction::new(70.0, 200.0).to_dvec3();
        let r = Ray::from_viewer(0.3, 0.6, v, 0.2);
        let t = r.origin.z / -r.dir.z;
        let p = r.at(t);
        assert!((p - DVec3::new(0.3, 0.6, 0.0)).length() < 1e-12);
    }
}
