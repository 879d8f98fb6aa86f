//! The modified Phong BRDF (Lafortune & Willems 1994).

use glam::DVec3;

/// A modified Phong BRDF `f = kd/π + ks·(n+2)/(2π)·cos^n α`, α the angle between the view and the
/// mirror direction of the light; energy conserving when `max(kd) + ks ≤ 1`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Phong {
    /// Diffuse albedo per channel (linear RGB).
    pub kd: [f64; 3],
    /// Specular albedo (white).
    pub ks: f64,
    /// Phong exponent n.
    pub exponent: f64,
}

impl Phong {
    /// A BRDF from its parameters.
    pub const fn new(kd: [f64; 3], ks: f64, exponent: f64) -> Self {
        Self { kd, ks, exponent }
    }

    /// A Lambertian BRDF.
    pub const fn diffuse(kd: [f64; 3]) -> Self {
        Self::new(kd, 0.0, 1.0)
    }

    /// Reflected radiance towards unit `view` from a white directional light of irradiance π
    /// (normal incidence) in unit direction `light`, at a point with unit shading normal `n`:
    /// `π·f·max(0, n·l)`, so a white Lambertian surface facing the light reflects 1. Black when
    /// the light is below the shading normal's horizon.
    pub fn radiance(&self, n: DVec3, light: DVec3, view: DVec3) -> [f64; 3] {
        let cos_l = n.dot(light);
        if cos_l <= 0.0 {
            return [0.0; 3];
        }
        let spec = if self.ks > 0.0 {
            let r = n * (2.0 * cos_l) - light;
            let c = r.dot(view);
            if c > 0.0 {
                self.ks * 0.5 * (self.exponent + 2.0) * c.powf(self.exponent)
            } else {
                0.0
            }
        } else {
            0.0
        };
        self.kd.map(|k| (k + spec) * cos_l)
    }
}
