//! Measured errors of every scheme: normals over uniformly random unit vectors and hard cases,
//! colours over all 8-bit RGB colours.

use rayon::prelude::*;
use serde::Serialize;

use crate::colour::{ColourDecode, srgb8_to_lab};
use crate::geom::{angle64, normalize64, to64};
use crate::normal::{NormalEncoder, NormalScheme};
use crate::rng::SplitMix64;

/// What to measure.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct ReportOptions {
    /// Uniformly random unit vectors per normal encoder (the same vectors for every encoder).
    pub samples: u64,
    /// Seed of the random vectors.
    pub seed: u64,
    /// Colours measured: every `colour_stride`-th of the 2^24 8-bit RGB colours (1: all).
    pub colour_stride: u32,
    /// Random perturbations added around each hard case (half at 1e-6 rad, half at 1e-3 rad).
    pub hard_case_jitter: usize,
}

impl Default for ReportOptions {
    fn default() -> Self {
        Self {
            samples: 10_000_000,
            seed: 0x5EED_F8BF,
            colour_stride: 1,
            hard_case_jitter: 8,
        }
    }
}

/// Errors of one normal encoder, in degrees.
#[derive(Clone, Debug, Serialize)]
pub struct NormalRow {
    /// Scheme id (`cube17`, ...).
    pub scheme: &'static str,
    /// Encoder name (`table`, `direct`, `precise`, `nearest`, `fast`).
    pub encoder: &'static str,
    /// Whether the encoder is designed to return the nearest code.
    pub nearest_by_design: bool,
    /// Valid codes of the scheme.
    pub valid_codes: u32,
    /// Distinct decoded normals over all valid codes.
    pub distinct_normals: u32,
    /// Maximum error over the random vectors.
    pub max_deg: f64,
    /// Largest error found: `max_deg` improved by a local search (hill climbing) from the worst
    /// random vectors; a lower bound of the true maximum.
    pub max_found_deg: f64,
    /// A proven upper bound of the error, where one is known.
    pub bound_deg: Option<f64>,
    /// Mean error over the random vectors.
    pub mean_deg: f64,
    /// Root mean square error over the random vectors.
    pub rms_deg: f64,
    /// Maximum error over the hard cases.
    pub hard_max_deg: f64,
    /// Fraction of random vectors whose code is farther than the nearest code (by more than
    /// 1e-9 degrees), judged against the scheme's exact nearest encoder.
    pub not_nearest_fraction: f64,
    /// Largest excess over the nearest code's error, in degrees.
    pub not_nearest_max_excess_deg: f64,
}

/// Errors of one colour decode rule (nearest-level encoding of 8-bit input).
#[derive(Clone, Debug, Serialize)]
pub struct ColourRow {
    /// Rule id (`rep`, `shl3`).
    pub rule: &'static str,
    /// Largest per-channel error, 8-bit units.
    pub max_abs_8bit: u32,
    /// Mean per-channel absolute error, 8-bit units.
    pub mean_abs_8bit: f64,
    /// Largest CIE76 colour difference (sRGB, D65).
    pub max_delta_e76: f64,
    /// Mean CIE76 colour difference.
    pub mean_delta_e76: f64,
    /// What white (255, 255, 255) decodes to.
    pub white_decodes_to: [u8; 3],
}

/// The full report.
#[derive(Clone, Debug, Serialize)]
pub struct Report {
    /// The options used.
    pub options: ReportOptions,
    /// Number of hard-case vectors.
    pub hard_cases: usize,
    /// Colours measured.
    pub colours_measured: u64,
    /// One row per normal encoder.
    pub normals: Vec<NormalRow>,
    /// One row per colour decode rule.
    pub colours: Vec<ColourRow>,
}

/// Hard-case directions: axes (poles), cube edges and corners, face and quadrant seams, the
/// octahedral equator and fold seams; each with random perturbations.
pub fn hard_cases(jitter: usize, seed: u64) -> Vec<[f64; 3]> {
    let mut base: Vec<[f64; 3]> = Vec::new();
    let signs = [1.0, -1.0];
    for a in 0..3 {
        for s in signs {
            let mut p = [0.0; 3];
            p[a] = s;
            base.push(p);
        }
    }
    for sx in signs {
        for sy in signs {
            for sz in signs {
                base.push(normalize64([sx, sy, sz]));
            }
        }
    }
    let steps = 200;
    for k in 0..=steps {
        let t = -1.0 + 2.0 * k as f64 / steps as f64;
        for a in 0..3 {
            let (b, c) = ((a + 1) % 3, (a + 2) % 3);
            for s1 in signs {
                for s2 in signs {
                    // Cube edges: |n_b| = |n_c| = 1, n_a = t.
                    let mut p = [0.0; 3];
                    p[a] = t;
                    p[b] = s1;
                    p[c] = s2;
                    base.push(normalize64(p));
                }
                // Quadrant seams: n_b = +-1, n_c = 0, n_a = t (and the other way round).
                let mut p = [0.0; 3];
                p[a] = t;
                p[b] = s1;
                base.push(normalize64(p));
                let mut p = [0.0; 3];
                p[a] = t;
                p[c] = s1;
                base.push(normalize64(p));
            }
        }
    }
    for k in 0..720 {
        let phi = std::f64::consts::TAU * k as f64 / 720.0;
        base.push([phi.cos(), phi.sin(), 0.0]);
        // Octahedral fold seams: x = 0 or y = 0 on the lower hemisphere.
        let th = std::f64::consts::PI * k as f64 / 720.0;
        base.push([0.0, th.cos(), -th.sin()]);
        base.push([th.cos(), 0.0, -th.sin()]);
    }
    let mut rng = SplitMix64::new(seed ^ 0xA5A5);
    let mut out = Vec::with_capacity(base.len() * (1 + jitter));
    for p in base {
        out.push(p);
        for j in 0..jitter {
            let eps = if j % 2 == 0 { 1e-6 } else { 1e-3 };
            let r = rng.unit_vector();
            out.push(normalize64([
                p[0] + eps * r[0],
                p[1] + eps * r[1],
                p[2] + eps * r[2],
            ]));
        }
    }
    out
}

#[derive(Clone, Copy)]
struct Acc {
    max: f64,
    worst: [f64; 3],
    sum: f64,
    sumsq: f64,
    not_nearest: u64,
    excess: f64,
}

impl Acc {
    const ZERO: Acc = Acc {
        max: 0.0,
        worst: [0.0, 0.0, 1.0],
        sum: 0.0,
        sumsq: 0.0,
        not_nearest: 0,
        excess: 0.0,
    };
    fn merge(self, o: Acc) -> Acc {
        Acc {
            max: self.max.max(o.max),
            worst: if o.max > self.max {
                o.worst
            } else {
                self.worst
            },
            sum: self.sum + o.sum,
            sumsq: self.sumsq + o.sumsq,
            not_nearest: self.not_nearest + o.not_nearest,
            excess: self.excess.max(o.excess),
        }
    }
}

fn error_rad(enc: NormalEncoder, p: [f64; 3]) -> f64 {
    let n = [p[0] as f32, p[1] as f32, p[2] as f32];
    match enc.encode(n).and_then(|c| enc.scheme().decode(c)) {
        Ok(d) => angle64(normalize64(to64(d)), p),
        Err(_) => f64::INFINITY,
    }
}

/// Hill climbing from `p` (error `e`) towards a larger error; returns the largest error seen.
fn climb(enc: NormalEncoder, mut p: [f64; 3], mut e: f64, seed: u64) -> f64 {
    let mut rng = SplitMix64::new(seed ^ 0xC11B);
    let mut step = 0.2f64.to_radians();
    for _ in 0..3000 {
        let r = rng.unit_vector();
        let q = normalize64([p[0] + step * r[0], p[1] + step * r[1], p[2] + step * r[2]]);
        let eq = error_rad(enc, q);
        if eq > e {
            e = eq;
            p = q;
        } else {
            step = (step * 0.998).max(1e-7);
        }
    }
    e
}

/// Distinct decoded normals of a scheme (bitwise distinct `f32` triples).
pub fn distinct_normals(s: NormalScheme) -> u32 {
    let mut v: Vec<[u32; 3]> = s
        .codes()
        .filter_map(|c| s.decode(c).ok())
        .map(|n| n.map(|x| (x + 0.0).to_bits()))
        .collect();
    v.sort_unstable();
    v.dedup();
    v.len() as u32
}

/// Measures every scheme (see [`ReportOptions`]).
pub fn report(opts: &ReportOptions) -> Report {
    for s in NormalScheme::ALL {
        s.warm_up();
    }
    let encs = NormalEncoder::ALL;
    let chunk = 1u64 << 16;
    let chunks = opts.samples.div_ceil(chunk);
    let accs: [Acc; 6] = (0..chunks)
        .into_par_iter()
        .map(|ci| {
            let mut rng = SplitMix64::new(opts.seed.wrapping_add(ci.wrapping_mul(0x9E37_79B9)));
            let n = chunk.min(opts.samples - ci * chunk);
            let mut acc = [Acc::ZERO; 6];
            for _ in 0..n {
                let p = rng.unit_vector();
                let e: Vec<f64> = encs.iter().map(|&e| error_rad(e, p)).collect();
                for (k, &enc) in encs.iter().enumerate() {
                    let a = &mut acc[k];
                    if e[k] > a.max {
                        a.max = e[k];
                        a.worst = p;
                    }
                    a.sum += e[k];
                    a.sumsq += e[k] * e[k];
                    let nearest = encs
                        .iter()
                        .position(|&x| x == enc.scheme().default_encoder())
                        .unwrap_or(k);
                    let ex = e[k] - e[nearest];
                    if ex.to_degrees() > 1e-9 {
                        a.not_nearest += 1;
                        a.excess = a.excess.max(ex);
                    }
                }
            }
            acc
        })
        .reduce(
            || [Acc::ZERO; 6],
            |a, b| std::array::from_fn(|k| a[k].merge(b[k])),
        );
    let hard = hard_cases(opts.hard_case_jitter, opts.seed);
    let normals = encs
        .iter()
        .enumerate()
        .map(|(k, &enc)| {
            let a = accs[k];
            let hard_max = hard
                .par_iter()
                .map(|&p| error_rad(enc, p))
                .reduce(|| 0.0, f64::max);
            let m = opts.samples.max(1) as f64;
            NormalRow {
                scheme: enc.scheme().id(),
                encoder: enc.name(),
                nearest_by_design: enc.is_nearest(),
                valid_codes: enc.scheme().valid_codes(),
                distinct_normals: distinct_normals(enc.scheme()),
                max_deg: a.max.to_degrees(),
                max_found_deg: climb(enc, a.worst, a.max, opts.seed).to_degrees(),
                bound_deg: enc.error_bound_deg(),
                mean_deg: (a.sum / m).to_degrees(),
                rms_deg: (a.sumsq / m).sqrt().to_degrees(),
                hard_max_deg: hard_max.to_degrees(),
                not_nearest_fraction: a.not_nearest as f64 / m,
                not_nearest_max_excess_deg: a.excess.to_degrees(),
            }
        })
        .collect();
    let (colours, measured) = colour_report(opts.colour_stride.max(1));
    Report {
        options: *opts,
        hard_cases: hard.len(),
        colours_measured: measured,
        normals,
        colours,
    }
}

fn colour_report(stride: u32) -> (Vec<ColourRow>, u64) {
    let rules = ColourDecode::ALL;
    // Lab of every decoded colour, per rule.
    let dec_lab: Vec<Vec<[f64; 3]>> = rules
        .iter()
        .map(|&r| {
            (0u16..1 << 15)
                .map(|c| srgb8_to_lab(r.decode_rgb8(c)))
                .collect()
        })
        .collect();
    #[derive(Clone, Copy)]
    struct C {
        n: u64,
        max_abs: u32,
        sum_abs: u64,
        max_de: f64,
        sum_de: f64,
    }
    let zero = C {
        n: 0,
        max_abs: 0,
        sum_abs: 0,
        max_de: 0.0,
        sum_de: 0.0,
    };
    let total = 1u32 << 24;
    let res: [C; 2] = (0..total.div_ceil(stride))
        .into_par_iter()
        .with_min_len(1 << 12)
        .fold(
            || [zero; 2],
            |mut acc, k| {
                let v = k * stride;
                let c = [(v >> 16) as u8, (v >> 8) as u8, v as u8];
                let lab = srgb8_to_lab(c);
                for (ri, &r) in rules.iter().enumerate() {
                    let q = r.encode_rgb8(c);
                    let d = r.decode_rgb8(q);
                    let a = &mut acc[ri];
                    a.n += 1;
                    for ch in 0..3 {
                        let e = (c[ch] as i32 - d[ch] as i32).unsigned_abs();
                        a.max_abs = a.max_abs.max(e);
                        a.sum_abs += e as u64;
                    }
                    let l2 = dec_lab[ri][q as usize];
                    let de = ((lab[0] - l2[0]).powi(2)
                        + (lab[1] - l2[1]).powi(2)
                        + (lab[2] - l2[2]).powi(2))
                    .sqrt();
                    a.max_de = a.max_de.max(de);
                    a.sum_de += de;
                }
                acc
            },
        )
        .reduce(
            || [zero; 2],
            |a, b| {
                std::array::from_fn(|i| C {
                    n: a[i].n + b[i].n,
                    max_abs: a[i].max_abs.max(b[i].max_abs),
                    sum_abs: a[i].sum_abs + b[i].sum_abs,
                    max_de: a[i].max_de.max(b[i].max_de),
                    sum_de: a[i].sum_de + b[i].sum_de,
                })
            },
        );
    let rows = rules
        .iter()
        .zip(res)
        .map(|(&r, c)| ColourRow {
            rule: r.id(),
            max_abs_8bit: c.max_abs,
            mean_abs_8bit: c.sum_abs as f64 / (3 * c.n.max(1)) as f64,
            max_delta_e76: c.max_de,
            mean_delta_e76: c.sum_de / c.n.max(1) as f64,
            white_decodes_to: r.decode_rgb8(r.encode_rgb8([255; 3])),
        })
        .collect();
    (rows, res[0].n)
}

/// The report as a plain-text table.
pub fn to_text(r: &Report) -> String {
    use std::fmt::Write as _;
    let mut s = String::new();
    let _ = writeln!(
        s,
        "Normals: {} uniformly random unit vectors (seed {:#x}), {} hard cases; errors in degrees",
        r.options.samples, r.options.seed, r.hard_cases
    );
    let _ = writeln!(
        s,
        "{:<8} {:<8} {:>7} {:>8} {:>8} {:>9} {:>8} {:>8} {:>8} {:>9} {:>11} {:>10}",
        "scheme",
        "encoder",
        "codes",
        "distinct",
        "max",
        "max found",
        "bound",
        "mean",
        "rms",
        "hard max",
        "not nearest",
        "excess max"
    );
    for n in &r.normals {
        let _ = writeln!(
            s,
            "{:<8} {:<8} {:>7} {:>8} {:>8.4} {:>9.4} {:>8} {:>8.4} {:>8.4} {:>9.4} {:>10.5}% {:>10.2e}",
            n.scheme,
            n.encoder,
            n.valid_codes,
            n.distinct_normals,
            n.max_deg,
            n.max_found_deg,
            n.bound_deg
                .map(|b| format!("{b:.4}"))
                .unwrap_or_else(|| "-".into()),
            n.mean_deg,
            n.rms_deg,
            n.hard_max_deg,
            100.0 * n.not_nearest_fraction,
            n.not_nearest_max_excess_deg
        );
    }
    let _ = writeln!(
        s,
        "\nColours: {} 8-bit sRGB colours, nearest-level 5-5-5 encoding; CIE76 dE (D65)",
        r.colours_measured
    );
    let _ = writeln!(
        s,
        "{:<6} {:>8} {:>9} {:>8} {:>9} {:>16}",
        "rule", "max |e|", "mean |e|", "max dE", "mean dE", "white decodes to"
    );
    for c in &r.colours {
        let _ = writeln!(
            s,
            "{:<6} {:>8} {:>9.4} {:>8.4} {:>9.4} {:>16}",
            c.rule,
            c.max_abs_8bit,
            c.mean_abs_8bit,
            c.max_delta_e76,
            c.mean_delta_e76,
            format!("{:?}", c.white_decodes_to)
        );
    }
    s
}
