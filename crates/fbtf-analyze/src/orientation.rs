//! Finding the source frame of a classic BTF (spec §2.7) from the data itself.
//!
//! Data sets differ in the order of their image rows and in the turning sense of φ, and seldom
//! say which. Relative to a given relief a wrong frame undoes the parallax in the wrong direction:
//! the Flat-BTF then varies across views as much as the classic BTF does. [`detect`] resamples a
//! few views and lights into flat space under each candidate frame ([`FlatSampler`], as
//! `fbtf convert` does) and measures the appearance coherence of the result
//! ([`crate::coherence::Accumulator`], undefined samples ignored): the frame with the smallest mean σ
//! wins. When the runner-up is within [`AMBIGUOUS_MARGIN`] of it (a flat sample, a relief with
//! the symmetry that separates them) the evidence is *ambiguous* and the spec's frame is kept.

use rayon::prelude::*;
use serde::Serialize;

use fbtf::Direction;
use fbtf_classic::{Catalog, Image};
use fbtf_convert::orient::subset;
use fbtf_convert::{ConvertOptions, FlatSampler, Frame, Meso};

use crate::coherence::{Accumulator, lab_images};
use crate::{BoxError, Error};

/// Relative margin (runner-up σ / best σ − 1) under which the evidence is ambiguous.
///
/// Measured on the 32² tricot of `tests/orientation.rs`: the true frame's σ is 2.3–2.4× smaller
/// than that of a frame that undoes the parallax in the wrong direction (rows or φ alone
/// wrong), but only 1.10–1.13× smaller than that of the mirrored material (rows and φ both
/// wrong: the parallax is undone right, only the height map is not mirrored with the images;
/// the knit is nearly symmetric). On a flat relief all candidates tie exactly.
pub const AMBIGUOUS_MARGIN: f64 = 0.05;

/// One candidate's measurement.
#[derive(Clone, Debug, Serialize)]
pub struct FrameScore {
    /// The candidate.
    pub frame: Frame,
    /// Mean σ (ΔE76) of the subset in flat space, undefined samples ignored.
    pub flat_sigma: f64,
    /// `flat_sigma` over the classic σ of the same subset.
    pub ratio: f64,
}

/// What [`detect`] found.
#[derive(Clone, Debug, Serialize)]
pub struct Detection {
    /// The frame to convert in: the winner, or [`Frame::Spec`] when the evidence is ambiguous.
    pub chosen: Frame,
    /// The candidate with the smallest σ.
    pub best: Frame,
    /// Runner-up σ over the best σ (1: a tie; NaN without evidence).
    pub margin: f64,
    /// Whether the runner-up was within [`AMBIGUOUS_MARGIN`] (or there was no evidence).
    pub ambiguous: bool,
    /// Candidates within the margin of the best, the best among them.
    pub tied: Vec<Frame>,
    /// Mean σ (ΔE76) of the subset's classic images.
    pub classic_sigma: f64,
    /// Every candidate, best first.
    pub scores: Vec<FrameScore>,
    /// Views and lights of the subset.
    pub views: usize,
    /// See `views`.
    pub lights: usize,
    /// In words, for a summary or a warning.
    pub note: String,
}

/// Finds the source frame of `catalog` among `candidates`, each with the relief to use under
/// it (one relief for all when it is given; an estimate differs per frame). The subset's images
/// are decoded once. `opts` gives the reference plane and mask rules of the conversion; the
/// subset's VDIMs are cast with one ray per texel.
///
/// Without evidence (fewer than two views in the subset, or constant images) the result is
/// ambiguous and keeps the spec's frame; `note` says why.
pub fn detect(
    catalog: &Catalog,
    candidates: &[(Frame, &Meso)],
    opts: &ConvertOptions,
) -> Result<Detection, Error> {
    let (vs, ls) = subset(&catalog.views, &catalog.lights);
    let k = probe_step(catalog.width, catalog.height);
    let size = (catalog.width / k, catalog.height / k);
    // Only the subset's images, each decoded once (and averaged over k × k pixels).
    let mut source: Vec<(Direction, Vec<Image>)> = Vec::with_capacity(vs.len());
    for &v in &vs {
        let imgs = ls
            .par_iter()
            .map(|&l| catalog.read_image(v, l).map(|i| box_down(i, k)))
            .collect::<Result<Vec<Image>, _>>()
            .map_err(|e| Error::Classic(BoxError::from(e)))?;
        source.push((catalog.views[v], imgs));
    }
    let texels = size.0 * size.1;
    let mut classic = Accumulator::new(texels, ls.len());
    for (_, imgs) in &source {
        let rgb: Vec<Vec<f32>> = imgs.iter().map(|i| i.rgb.clone()).collect();
        classic.add_view(&lab_images(&rgb), None);
    }
    let classic_sigma = classic.figures().mean;
    let mut scores = Vec::with_capacity(candidates.len());
    // One ray per texel and the tents alone (no linear interpolant, one-texel tents or
    // back-projection): the candidates differ by whole mirror images of the parallax, which the
    // plain resampling shows as well as the conversion's sub-texel refinements do, at a fraction
    // of the cost (docs/convert-speed.md). The defined test stays the conversion's.
    let probe = ConvertOptions {
        rays_per_axis: 1,
        linear_edge: f64::INFINITY,
        sharp_weight: Some(f32::INFINITY),
        refine: Some(0),
        ..opts.clone()
    };
    for &(frame, meso) in candidates {
        let sampler = FlatSampler::new(meso, size, &probe);
        let mut acc = Accumulator::new(texels, ls.len());
        for (view, imgs) in &source {
            let imgs: Vec<Image> = imgs
                .par_iter()
                .map(|i| {
                    let mut i = i.clone();
                    frame.image(&mut i);
                    i
                })
                .collect();
            let (flat, defined) = sampler.flat_view(frame.direction(*view), &imgs);
            let mask: Vec<u8> = defined.iter().map(|&d| u8::from(d)).collect();
            acc.add_view(&lab_images(&flat), Some(&mask));
        }
        let flat_sigma = acc.figures().mean;
        scores.push(FrameScore {
            frame,
            flat_sigma,
            ratio: if classic_sigma > 0.0 {
                flat_sigma / classic_sigma
            } else {
                f64::NAN
            },
        });
    }
    Ok(decide(scores, classic_sigma, vs.len(), ls.len()))
}

/// Images whose sides are at least this many pixels, and even, are probed at half their
/// resolution (each pixel the mean of 2 × 2): [`probe_step`].
pub const PROBE_HALF_FROM: usize = 128;

/// The step at which [`detect`] samples the images: 2 where both sides are even and at least
/// [`PROBE_HALF_FROM`], else 1. The candidates differ by mirror images of the whole parallax,
/// several texels wide at every oblique view, which half the resolution still shows; the relief
/// is cast at the probe's resolution (its rays are continuous). A quarter of the rays and
/// pixels (docs/convert-speed.md).
pub fn probe_step(width: usize, height: usize) -> usize {
    if width >= PROBE_HALF_FROM
        && height >= PROBE_HALF_FROM
        && width.is_multiple_of(2)
        && height.is_multiple_of(2)
    {
        2
    } else {
        1
    }
}

/// `img` with each `k × k` block of pixels averaged (linear RGB); `img` itself for `k` = 1.
fn box_down(img: Image, k: usize) -> Image {
    if k <= 1 {
        return img;
    }
    let (w, h) = (img.width / k, img.height / k);
    let mut rgb = vec![0f32; w * h * 3];
    let scale = 1.0 / (k * k) as f32;
    for y in 0..h {
        for x in 0..w {
            let o = (y * w + x) * 3;
            for dy in 0..k {
                for dx in 0..k {
                    let i = ((y * k + dy) * img.width + x * k + dx) * 3;
                    for c in 0..3 {
                        rgb[o + c] += img.rgb[i + c];
                    }
                }
            }
            for c in 0..3 {
                rgb[o + c] *= scale;
            }
        }
    }
    Image {
        width: w,
        height: h,
        rgb,
    }
}

/// The decision of [`detect`] from the candidates' scores.
fn decide(
    mut scores: Vec<FrameScore>,
    classic_sigma: f64,
    views: usize,
    lights: usize,
) -> Detection {
    scores.sort_by(|a, b| a.flat_sigma.total_cmp(&b.flat_sigma));
    let names = |fs: &[Frame]| fs.iter().map(|f| f.name()).collect::<Vec<_>>().join(", ");
    let no_evidence = if views < 2 {
        Some("fewer than two views to compare".to_string())
    } else if scores.len() < 2 {
        Some("one candidate only".to_string())
    } else if scores[0].flat_sigma.is_nan() || scores[0].flat_sigma <= 1e-9 {
        Some("the images do not vary across views".to_string())
    } else {
        None
    };
    let best = scores.first().map_or(Frame::Spec, |s| s.frame);
    if let Some(why) = no_evidence {
        return Detection {
            chosen: Frame::Spec,
            best,
            margin: f64::NAN,
            ambiguous: true,
            tied: scores.iter().map(|s| s.frame).collect(),
            classic_sigma,
            scores,
            views,
            lights,
            note: format!("no evidence for the source frame ({why}): kept the spec's (§2.7)"),
        };
    }
    let b = scores[0].flat_sigma;
    let margin = scores[1].flat_sigma / b;
    let tied: Vec<Frame> = scores
        .iter()
        .filter(|s| s.flat_sigma <= b * (1.0 + AMBIGUOUS_MARGIN))
        .map(|s| s.frame)
        .collect();
    let ambiguous = tied.len() > 1;
    let chosen = if ambiguous { Frame::Spec } else { best };
    let note = if ambiguous {
        format!(
            "ambiguous source frame: {} agree within {:.0}% (a flat or symmetric relief?); kept \
             the spec's (§2.7); force one with --orientation",
            names(&tied),
            AMBIGUOUS_MARGIN * 100.0
        )
    } else {
        format!(
            "source frame {} (flat σ {:.2} ΔE, {:.2}× the classic; the runner-up {} is {:.2}× \
             worse)",
            best.name(),
            b,
            scores[0].ratio,
            scores[1].frame.name(),
            margin
        )
    };
    Detection {
        chosen,
        best,
        margin,
        ambiguous,
        tied,
        classic_sigma,
        scores,
        views,
        lights,
        note,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_probe_averages_two_by_two_pixels_of_large_even_images() {
        assert_eq!(probe_step(256, 128), 2);
        assert_eq!(probe_step(126, 256), 1);
        assert_eq!(probe_step(257, 256), 1);
        // 4 × 2 pixels, red = x + 10 y, green = 1, blue = y
        let img = Image {
            width: 4,
            height: 2,
            rgb: (0..8)
                .flat_map(|p| [(p % 4 + 10 * (p / 4)) as f32, 1.0, (p / 4) as f32])
                .collect(),
        };
        let d = box_down(img.clone(), 2);
        assert_eq!((d.width, d.height), (2, 1));
        assert_eq!(d.rgb, vec![5.5, 1.0, 0.5, 7.5, 1.0, 0.5]);
        assert_eq!(box_down(img.clone(), 1).rgb, img.rgb);
    }

    fn score(frame: Frame, s: f64) -> FrameScore {
        FrameScore {
            frame,
            flat_sigma: s,
            ratio: s / 10.0,
        }
    }

    #[test]
    fn a_clear_winner_is_chosen_and_a_tie_keeps_the_spec() {
        let d = decide(
            vec![
                score(Frame::Spec, 9.0),
                score(Frame::RowsFlipped, 3.0),
                score(Frame::PhiClockwise, 8.0),
            ],
            10.0,
            9,
            6,
        );
        assert_eq!(
            (d.chosen, d.best, d.ambiguous),
            (Frame::RowsFlipped, Frame::RowsFlipped, false)
        );
        assert!((d.margin - 8.0 / 3.0).abs() < 1e-12);
        let d = decide(
            vec![
                score(Frame::Spec, 9.0),
                score(Frame::RowsFlipped, 3.0),
                score(Frame::PhiClockwise, 3.05),
            ],
            10.0,
            9,
            6,
        );
        assert_eq!((d.chosen, d.ambiguous), (Frame::Spec, true));
        assert_eq!(d.tied, vec![Frame::RowsFlipped, Frame::PhiClockwise]);
        let d = decide(
            vec![score(Frame::Spec, 0.0), score(Frame::RowsFlipped, 0.0)],
            0.0,
            9,
            6,
        );
        assert!(
            d.ambiguous && d.chosen == Frame::Spec && d.margin.is_nan(),
            "{d:?}"
        );
        let d = decide(
            vec![score(Frame::Spec, 2.0), score(Frame::RowsFlipped, 1.0)],
            3.0,
            1,
            6,
        );
        assert!(d.ambiguous && d.chosen == Frame::Spec, "{d:?}");
    }
}
