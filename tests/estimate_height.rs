//! `fbtf convert --estimate-height auto` on the thesis's four synthesized materials: the relief
//! found from the BTF alone (photometric shape, parallax scale) against the true one — height
//! error, and the coherence and reconstruction of the Flat-BTFs made with each. Bounds are
//! those measured at this size (`docs/estimate-height.md`) with some slack.

use std::path::Path;

mod common;
use common::{fbtf, s, text};

/// A few directions (views and lights alike): the zenith, 30° and 60° rings.
const DIRECTIONS: &str = "0 0\n30 0\n30 90\n30 180\n30 270\n60 0\n60 45\n60 90\n60 135\n60 180\n\
                          60 225\n60 270\n60 315\n";

const SIZE: usize = 64;

fn json(args: &[&str]) -> serde_json::Value {
    let o = fbtf(args);
    assert!(o.status.success(), "{args:?}: {}", text(&o));
    serde_json::from_slice(&o.stdout).unwrap_or_else(|e| panic!("{e}: {}", text(&o)))
}

fn heights(path: &Path) -> Vec<f32> {
    let r = fbtf::Reader::open(path).unwrap();
    r.read_height(0).unwrap().unwrap().values
}

/// `(σ ratio flat ignored / classic, mean ΔE76 of the rebuilt classic images)`.
fn quality(file: &Path, classic: &Path) -> (f64, f64) {
    let c = json(&[
        "analyze",
        "coherence",
        s(file),
        "--classic",
        s(classic),
        "--json",
    ]);
    let r = json(&[
        "analyze",
        "reconstruction",
        s(file),
        "--classic",
        s(classic),
        "--json",
    ]);
    (
        c["ratio_mean_ignored"].as_f64().unwrap(),
        r["samples"]["mean"].as_f64().unwrap(),
    )
}

struct Bounds {
    /// Largest RMS height error, tile widths (heightfields only: isba is a mesh).
    rms: Option<f64>,
    /// Largest σ ratio of the estimate's Flat-BTF over that of the true relief's.
    coherence: f64,
    /// Largest mean ΔE of the estimate's reconstruction minus the true relief's.
    reconstruction: f64,
}

fn check(material: &str, b: &Bounds) {
    let dir = tempfile::tempdir().unwrap();
    let dirs = dir.path().join("dirs.txt");
    std::fs::write(&dirs, DIRECTIONS).unwrap();
    let m = dir.path().join(material);
    let o = fbtf(&[
        "synth",
        material,
        "-o",
        s(&m),
        "--size",
        &SIZE.to_string(),
        "--directions",
        s(&dirs),
        "--vdim-grid",
        "none",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let classic = m.join("classic");
    let truth = dir.path().join("truth.fbtf");
    let obj = m.join(format!("{material}.obj"));
    let height = m.join("height.exr");
    let given = if height.exists() {
        ["--height", s(&height)]
    } else {
        ["--mesh", s(&obj)]
    };
    json(&[
        "convert",
        s(&classic),
        "-o",
        s(&truth),
        given[0],
        given[1],
        "--orientation",
        "spec",
        "--json",
    ]);
    let est = dir.path().join("auto.fbtf");
    let j = json(&[
        "convert",
        s(&classic),
        "-o",
        s(&est),
        "--estimate-height",
        "auto",
        "--json",
    ]);
    let range = &j["height_range"];
    assert!(
        range[1].as_f64().unwrap() > range[0].as_f64().unwrap(),
        "{j}"
    );
    assert_eq!(j["orientation"]["chosen"], "spec", "{}", j["orientation"]);
    let rms = if height.exists() {
        let (a, t) = (heights(&est), heights(&m.join(format!("{material}.fbtf"))));
        assert_eq!(a.len(), t.len());
        let e = a
            .iter()
            .zip(&t)
            .map(|(x, y)| f64::from(x - y).powi(2))
            .sum::<f64>()
            / a.len() as f64;
        let lo = t.iter().copied().fold(f32::INFINITY, f32::min);
        let hi = t.iter().copied().fold(f32::NEG_INFINITY, f32::max);
        eprintln!("{material}: true heights [{lo}, {hi}]");
        Some(e.sqrt())
    } else {
        None
    };
    let (tc, tr) = quality(&truth, &classic);
    let (ec, er) = quality(&est, &classic);
    eprintln!(
        "{material}: estimated heights {range}, RMS error {rms:?}; σ ratio {ec:.3} (true relief \
         {tc:.3}); reconstruction ΔE {er:.3} (true relief {tr:.3})"
    );
    assert_eq!(
        rms.is_some(),
        b.rms.is_some(),
        "{material}: a height map iff a bound"
    );
    if let (Some(rms), Some(bound)) = (rms, b.rms) {
        assert!(rms <= bound, "{material}: RMS height error {rms} > {bound}");
    }
    assert!(
        ec <= tc * b.coherence,
        "{material}: σ ratio {ec} > {} × the true relief's {tc}",
        b.coherence
    );
    assert!(
        er <= tr + b.reconstruction,
        "{material}: reconstruction {er} > the true relief's {tr} + {}",
        b.reconstruction
    );
}

#[test]
fn tricot() {
    check(
        "tricot",
        &Bounds {
            rms: Some(0.007),
            coherence: 1.45,
            reconstruction: 0.3,
        },
    );
}

#[test]
fn bouton() {
    check(
        "bouton",
        &Bounds {
            rms: Some(0.025),
            coherence: 1.7,
            reconstruction: 0.3,
        },
    );
}

#[test]
fn eponge() {
    check(
        "eponge",
        &Bounds {
            rms: Some(0.022),
            coherence: 1.7,
            reconstruction: 0.3,
        },
    );
}

#[test]
fn isba() {
    check(
        "isba",
        &Bounds {
            rms: None,
            // measured 1.39: the true relief is isba's mesh, which folds and gets its own
            // resampling defaults (docs/masks.md); the estimate is a heightfield
            coherence: 1.5,
            reconstruction: 0.3,
        },
    );
}
