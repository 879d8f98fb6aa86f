//! The colour models of DFMF files (docs/ubo2014.md §6): the inverse of the decorrelation btflib
//! applies before factorizing, value vector by value vector.

use serde::Serialize;

/// The `ε` btflib adds before taking logarithms (`drr_eps`, never stored in a file).
pub const DRR_EPS: f32 = 1e-5;

/// A DFMF colour model (`color_model`, an `int32`), as btflib's `undecorrelate` numbers them.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ColorModel {
    /// 0: the channels as stored (RGB, or any channel count).
    Rgb,
    /// 1: YUV (BT.601 analogue matrix).
    Yuv,
    /// 2: CIELAB (D65), back to sRGB-encoded values.
    Lab,
    /// 3: a per-file linear transform (`color_transformation_matrix`) plus `color_mean`.
    Pca,
    /// 4: YCoCg.
    YCoCg,
    /// 5: spectral, read as the stored channels.
    Spectral,
    /// 6: spectral (linear variant), read as the stored channels.
    SpectralLinear,
    /// 9: `log Y`, U, V.
    YlogUv,
    /// 10: `log Y`, signed `log U`, signed `log V`.
    YlogUlogVlog,
    /// 11: `log Y`, `U/Y`, `V/Y`.
    YlogUdivYVdivY,
    /// 12: `log` of each channel.
    LogRgb,
}

impl ColorModel {
    /// The model of a stored code, or `None` for a code btflib does not define.
    pub fn from_code(code: i32) -> Option<Self> {
        Some(match code {
            0 => ColorModel::Rgb,
            1 => ColorModel::Yuv,
            2 => ColorModel::Lab,
            3 => ColorModel::Pca,
            4 => ColorModel::YCoCg,
            5 => ColorModel::Spectral,
            6 => ColorModel::SpectralLinear,
            9 => ColorModel::YlogUv,
            10 => ColorModel::YlogUlogVlog,
            11 => ColorModel::YlogUdivYVdivY,
            12 => ColorModel::LogRgb,
            _ => return None,
        })
    }

    /// The stored code.
    pub fn code(self) -> i32 {
        match self {
            ColorModel::Rgb => 0,
            ColorModel::Yuv => 1,
            ColorModel::Lab => 2,
            ColorModel::Pca => 3,
            ColorModel::YCoCg => 4,
            ColorModel::Spectral => 5,
            ColorModel::SpectralLinear => 6,
            ColorModel::YlogUv => 9,
            ColorModel::YlogUlogVlog => 10,
            ColorModel::YlogUdivYVdivY => 11,
            ColorModel::LogRgb => 12,
        }
    }

    /// btflib's name of the model.
    pub fn name(self) -> &'static str {
        match self {
            ColorModel::Rgb => "SIMPLE (RGB)",
            ColorModel::Yuv => "YUV",
            ColorModel::Lab => "LAB",
            ColorModel::Pca => "PCA",
            ColorModel::YCoCg => "YCoCg",
            ColorModel::Spectral => "SPECTRAL",
            ColorModel::SpectralLinear => "SPECTRAL_LINEAR",
            ColorModel::YlogUv => "Ylog_UV",
            ColorModel::YlogUlogVlog => "Ylog_Ulog_Vlog",
            ColorModel::YlogUdivYVdivY => "Ylog_UdivY_VdivY",
            ColorModel::LogRgb => "SIMPLE_LOG (log RGB)",
        }
    }

    /// Whether the model's values are spectral channels (left as stored).
    pub fn is_spectral(self) -> bool {
        matches!(self, ColorModel::Spectral | ColorModel::SpectralLinear)
    }

    /// Whether the model needs exactly three channels.
    pub fn needs_three(self) -> bool {
        !matches!(
            self,
            ColorModel::Rgb
                | ColorModel::LogRgb
                | ColorModel::Spectral
                | ColorModel::SpectralLinear
        )
    }
}

/// btflib's `mat_YUV2RGB`.
const YUV2RGB: [[f32; 3]; 3] = [
    [1.0, 0.0, 1.139_83],
    [1.0, -0.394_65, -0.580_6],
    [1.0, 2.032_11, 0.0],
];

fn yuv_to_rgb(v: &mut [f32]) {
    let (y, u, w) = (v[0], v[1], v[2]);
    for (o, m) in v.iter_mut().zip(YUV2RGB) {
        *o = m[0] * y + m[1] * u + m[2] * w;
    }
}

/// CIELAB (D65 white) to sRGB-encoded values: CIE 1976 inverse, the IEC 61966-2-1 XYZ→linear
/// matrix, then the sRGB transfer (values outside `[0, 1]` kept, as `fbtf::colour` does).
pub fn lab_to_srgb(lab: [f32; 3]) -> [f32; 3] {
    const WHITE: [f64; 3] = [0.950_47, 1.0, 1.088_83];
    const DELTA: f64 = 6.0 / 29.0;
    let finv = |t: f64| {
        if t > DELTA {
            t * t * t
        } else {
            3.0 * DELTA * DELTA * (t - 4.0 / 29.0)
        }
    };
    let (l, a, b) = (f64::from(lab[0]), f64::from(lab[1]), f64::from(lab[2]));
    let fy = (l + 16.0) / 116.0;
    let xyz = [
        WHITE[0] * finv(fy + a / 500.0),
        WHITE[1] * finv(fy),
        WHITE[2] * finv(fy - b / 200.0),
    ];
    const M: [[f64; 3]; 3] = [
        [3.240_454_2, -1.537_138_5, -0.498_531_4],
        [-0.969_266_0, 1.876_010_8, 0.041_556_0],
        [0.055_643_4, -0.204_025_9, 1.057_225_2],
    ];
    let mut out = [0.0f32; 3];
    for (o, m) in out.iter_mut().zip(M) {
        let lin = m[0] * xyz[0] + m[1] * xyz[1] + m[2] * xyz[2];
        *o = fbtf::colour::linear_to_srgb(lin) as f32;
    }
    out
}

/// The per-file data of the PCA model.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct ColorTransform {
    /// `color_mean`, added after the matrix.
    pub mean: [f32; 3],
    /// `color_transformation_matrix`, row-major: output channel `j` is `Σ_i value_i · m[3i + j]`.
    pub matrix: [f32; 9],
}

/// Undoes `model` on one value vector (its channels), in place, as btflib's `undecorrelate`.
#[inline(always)]
pub fn undecorrelate(model: ColorModel, t: &ColorTransform, v: &mut [f32]) {
    let eps = DRR_EPS;
    match model {
        ColorModel::Rgb | ColorModel::Spectral | ColorModel::SpectralLinear => {}
        ColorModel::Yuv => yuv_to_rgb(v),
        ColorModel::Lab => {
            let o = lab_to_srgb([v[0], v[1], v[2]]);
            v[..3].copy_from_slice(&o);
        }
        ColorModel::Pca => {
            let x = [v[0], v[1], v[2]];
            for (j, o) in v.iter_mut().enumerate().take(3) {
                *o = x[0] * t.matrix[j]
                    + x[1] * t.matrix[3 + j]
                    + x[2] * t.matrix[6 + j]
                    + t.mean[j];
            }
        }
        ColorModel::YCoCg => {
            let (y, co, cg) = (v[0], v[1], v[2]);
            v[0] = y + co - cg;
            v[1] = y + cg;
            v[2] = y - co - cg;
        }
        ColorModel::YlogUv => {
            v[0] = v[0].exp() - eps;
            yuv_to_rgb(v);
        }
        ColorModel::YlogUlogVlog => {
            v[0] = v[0].exp() - eps;
            for x in &mut v[1..3] {
                // sign(x)·exp(|x| + log ε); sign(0) = 0 as MATLAB's
                *x = if *x == 0.0 {
                    0.0
                } else {
                    x.signum() * (x.abs() + eps.ln()).exp()
                };
            }
            yuv_to_rgb(v);
        }
        ColorModel::YlogUdivYVdivY => {
            v[0] = v[0].exp() - eps;
            // btflib: U·(Y + ε), Y already exp(·) − ε
            let s = v[0] + eps;
            v[1] *= s;
            v[2] *= s;
            yuv_to_rgb(v);
        }
        ColorModel::LogRgb => {
            for x in v.iter_mut() {
                *x = x.exp() - eps;
            }
        }
    }
}

/// [`undecorrelate`] on every value vector of `vals` (`nc` channels each), with the model's
/// branch taken once for all of them (the same operations, so the same values, as one call per
/// vector).
pub(crate) fn undecorrelate_all(
    model: ColorModel,
    t: &ColorTransform,
    vals: &mut [f32],
    nc: usize,
) {
    macro_rules! each {
        ($m:expr) => {
            for px in vals.chunks_exact_mut(nc) {
                undecorrelate($m, t, px)
            }
        };
    }
    match model {
        ColorModel::Rgb | ColorModel::Spectral | ColorModel::SpectralLinear => {}
        ColorModel::Yuv => each!(ColorModel::Yuv),
        ColorModel::Lab => each!(ColorModel::Lab),
        ColorModel::Pca => each!(ColorModel::Pca),
        ColorModel::YCoCg => each!(ColorModel::YCoCg),
        ColorModel::YlogUv => each!(ColorModel::YlogUv),
        ColorModel::YlogUlogVlog => each!(ColorModel::YlogUlogVlog),
        ColorModel::YlogUdivYVdivY => each!(ColorModel::YlogUdivYVdivY),
        ColorModel::LogRgb => each!(ColorModel::LogRgb),
    }
}
