//! Small vector helpers shared by the normal schemes.

/// Dot product in `f64`.
#[inline]
pub(crate) fn dot64(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// Normalizes an `f64` vector (must be non-zero).
#[inline]
pub(crate) fn normalize64(v: [f64; 3]) -> [f64; 3] {
    let l = dot64(v, v).sqrt();
    [v[0] / l, v[1] / l, v[2] / l]
}

/// Widens to `f64`.
#[inline]
pub(crate) fn to64(v: [f32; 3]) -> [f64; 3] {
    [v[0] as f64, v[1] as f64, v[2] as f64]
}

/// Angle in radians between two unit vectors, accurate also for tiny angles.
#[inline]
pub(crate) fn angle64(a: [f64; 3], b: [f64; 3]) -> f64 {
    // atan2(|a x b|, a . b) is well conditioned at 0 and at pi.
    let c = [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ];
    dot64(c, c).sqrt().atan2(dot64(a, b))
}

/// Angle in degrees between two (not necessarily unit) vectors.
pub fn angle_deg(a: [f64; 3], b: [f64; 3]) -> f64 {
    angle64(normalize64(a), normalize64(b)).to_degrees()
}
