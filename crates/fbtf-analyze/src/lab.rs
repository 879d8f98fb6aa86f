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

/// CIE L\*a\*b\* of a linear sRGB colour, computed exactly in `f64`. Values are clamped to
/// `[0, 1]` first (a display colour; HDR samples above 1 count as white).
pub fn lab_exact(rgb: [f32; 3]) -> [f32; 3] {
    let c = rgb.map(|x| {
        if x.is_nan() {
            0.0
        } else {
            f64::from(x).clamp(0.0, 1.0)
        }
    });
    let xyz: [f64; 3] =
        std::array::from_fn(|r| SRGB_TO_XYZ[r].iter().zip(&c).map(|(m, v)| m * v).sum());
    let (fx, fy, fz) = (f(xyz[0] / D65[0]), f(xyz[1] / D65[1]), f(xyz[2] / D65[2]));
    [
        (116.0 * fy - 16.0) as f32,
        (500.0 * (fx - fy)) as f32,
        (200.0 * (fy - fz)) as f32,
    ]
}

/// Entries of the table of `f` over `[0, 1]`.
const F_STEPS: usize = 1 << 16;

/// `f(k / F_STEPS)` for `k = 0..=F_STEPS`, and one more entry so that interpolation at 1 works.
fn f_table() -> &'static [f32] {
    static T: std::sync::OnceLock<Vec<f32>> = std::sync::OnceLock::new();
    T.get_or_init(|| {
        (0..=F_STEPS + 1)
            .map(|k| f(k as f64 / F_STEPS as f64) as f32)
            .collect()
    })
}

/// `f` by linear interpolation in [`f_table`] (absolute error below 1e-7 over `[0, 1]`: the
/// table's spacing is 2^−16 and `f` is linear below (6/29)³).
fn f_fast(t: f32, table: &[f32]) -> f32 {
    let x = t.clamp(0.0, 1.0) * F_STEPS as f32;
    let k = (x as usize).min(F_STEPS);
    let a = x - k as f32;
    table[k] + a * (table[k + 1] - table[k])
}

/// CIE L\*a\*b\* of a linear sRGB colour. Values are clamped to `[0, 1]` first (a display
/// colour; HDR samples above 1 count as white). Uses a table for the cube root; within 1e-3 of
/// [`lab_exact`] in every component.
pub fn lab(rgb: [f32; 3]) -> [f32; 3] {
    const M: [[f32; 3]; 3] = [
        [
            (SRGB_TO_XYZ[0][0] / D65[0]) as f32,
            (SRGB_TO_XYZ[0][1] / D65[0]) as f32,
            (SRGB_TO_XYZ[0][2] / D65[0]) as f32,
        ],
        [
            SRGB_TO_XYZ[1][0] as f32,
            SRGB_TO_XYZ[1][1] as f32,
            SRGB_TO_XYZ[1][2] as f32,
        ],
        [
            (SRGB_TO_XYZ[2][0] / D65[2]) as f32,
            (SRGB_TO_XYZ[2][1] / D65[2]) as f32,
            (SRGB_TO_XYZ[2][2] / D65[2]) as f32,
        ],
    ];
    let t = f_table();
    let c = rgb.map(|x| if x.is_nan() { 0.0 } else { x.clamp(0.0, 1.0) });
    let g = |r: usize| f_fast(M[r][0] * c[0] + M[r][1] * c[1] + M[r][2] * c[2], t);
    let (fx, fy, fz) = (g(0), g(1), g(2));
    [116.0 * fy - 16.0, 500.0 * (fx - fy), 200.0 * (fy - fz)]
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

    #[test]
    fn the_table_matches_the_exact_conversion() {
        // every 8-bit grey, the primaries, and a dense pseudo-random sample of colours
        let mut worst = 0f32;
        let mut check = |rgb: [f32; 3]| {
            let (a, b) = (lab(rgb), lab_exact(rgb));
            for k in 0..3 {
                worst = worst.max((a[k] - b[k]).abs());
            }
        };
        for &x in fbtf::colour::srgb8_table() {
            check([x; 3]);
        }
        let mut s = 0x9e37_79b9_7f4a_7c15u64;
        for _ in 0..200_000 {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            let c = [0, 21, 42].map(|k| ((s >> k) & 0xfffff) as f32 / 1_048_575.0);
            check(c.map(|x| x * x * x));
        }
        check([1.0, 0.0, 0.0]);
        check([0.0, 0.0, 1.0]);
        check([2.0, -1.0, f32::NAN]);
        assert!(worst < 1e-3, "worst component difference {worst}");
    }
}
