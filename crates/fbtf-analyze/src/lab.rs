//! CIE L\*a\*b\* (D65 white) of linear sRGB colours and the CIE76 colour difference ΔE.

/// Linear sRGB (IEC 61966-2-1 primaries, D65) to CIE XYZ with white at `Y = 1`.
pub const SRGB_TO_XYZ: [[f64; 3]; 3] = [
    [0.412_456_4, 0.357_576_1, 0.180_437_5],
    [0.212_672_9, 0.715_152_2, 0.072_175_0],
    [0.019_333_9, 0.119_192_0, 0.950_304_1],
];

/// The D65 white point of [`SRGB_TO_XYZ`].
pub const D65: [f64; 3] = [0.950_47, 1.0, 1.088_83];

fn f(t: f64) -> f64 {
    const D: f64 = 6.0 / 29.0;
    if t > D * D * D {
        t.cbrt()
    } else {
        t / (3.0 * D * D) + 4.0 / 29.0
    }
}

/// CIE L\*a\*b\* of a linear sRGB colour. Values are clamped to `[0, 1]` first (a display
/// colour; HDR samples above 1 count as white).
pub fn lab(rgb: [f32; 3]) -> [f32; 3] {
    let c = rgb.map(|x| f64::from(x).clamp(0.0, 1.0));
    let xyz: [f64; 3] =
        std::array::from_fn(|r| SRGB_TO_XYZ[r].iter().zip(&c).map(|(m, v)| m * v).sum());
    let (fx, fy, fz) = (f(xyz[0] / D65[0]), f(xyz[1] / D65[1]), f(xyz[2] / D65[2]));
    [
        (116.0 * fy - 16.0) as f32,
        (500.0 * (fx - fy)) as f32,
        (200.0 * (fy - fz)) as f32,
    ]
}

/// L\* of a linear luminance `Y` (white = 1).
pub fn lightness(y: f64) -> f64 {
    116.0 * f(y.clamp(0.0, 1.0)) - 16.0
}

/// CIE76 ΔE: the Euclidean distance of two L\*a\*b\* colours.
pub fn delta_e(a: [f32; 3], b: [f32; 3]) -> f64 {
    let d: [f64; 3] = std::array::from_fn(|k| f64::from(a[k]) - f64::from(b[k]));
    (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt()
}

/// An interleaved linear RGB image (`[..][3]`) as L\*a\*b\* colours.
pub fn lab_image(rgb: &[f32]) -> Vec<[f32; 3]> {
    rgb.chunks_exact(3)
        .map(|p| lab([p[0], p[1], p[2]]))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reference_colours() {
        let w = lab([1.0; 3]);
        assert!(
            (w[0] - 100.0).abs() < 1e-3 && w[1].abs() < 1e-2 && w[2].abs() < 1e-2,
            "{w:?}"
        );
        assert_eq!(lab([0.0; 3]), [0.0; 3]);
        // sRGB red: L* 53.24, a* 80.09, b* 67.20 (published values)
        let r = lab([1.0, 0.0, 0.0]);
        assert!((r[0] - 53.24).abs() < 0.02, "{r:?}");
        assert!((r[1] - 80.09).abs() < 0.05, "{r:?}");
        assert!((r[2] - 67.20).abs() < 0.05, "{r:?}");
        // 18% grey has L* ≈ 49.5
        assert!((lab([0.18; 3])[0] - 49.5).abs() < 0.1);
        assert!((lightness(0.18) - f64::from(lab([0.18; 3])[0])).abs() < 1e-3);
        assert_eq!(delta_e([50.0, 3.0, 0.0], [50.0, 0.0, 4.0]), 5.0);
    }
}
