//! End-to-end tests of `fbtf convert --orientation` (spec §2.7): a synthesized material's classic
//! images mirrored the ways data sets made elsewhere differ (rows, then φ, then both) are found
//! to be so and convert to the same Flat-BTF as the original; a flat relief is ambiguous and
//! keeps the spec's frame; a forced frame is used as given.

use std::collections::HashMap;
use std::path::Path;

use fbtf_classic::image_io::{self, Format};

mod common;
use common::{fbtf, s, text};

/// A few directions (views and lights alike): the zenith, 30° and 60° rings.
const DIRECTIONS: &str = "0 0\n30 0\n30 90\n30 180\n30 270\n60 0\n60 45\n60 90\n60 135\n60 180\n\
                          60 225\n60 270\n60 315\n";

/// Synthesizes `material` at `size`² on [`DIRECTIONS`] into `dir`.
fn synth(dir: &Path, material: &str, size: usize) {
    let dirs = dir.join("dirs.txt");
    std::fs::write(&dirs, DIRECTIONS).unwrap();
    let out = dir.join(material);
    let o = fbtf(&[
        "synth",
        material,
        "-o",
        s(&out),
        "--size",
        &size.to_string(),
        "--directions",
        s(&dirs),
        "--vdim-grid",
        "none",
    ]);
    assert!(o.status.success(), "{}", text(&o));
}

/// Copies the classic images of `from` into `to`, each decoded and re-encoded (rows reversed
/// when `rows`), its angles' φ mirrored (`360 − φ`) in the name when `phi`.
fn mirrored(from: &Path, to: &Path, rows: bool, phi: bool) {
    std::fs::create_dir_all(to).unwrap();
    let mirror = |p: u32| if phi { (360 - p) % 360 } else { p };
    for e in std::fs::read_dir(from).unwrap() {
        let path = e.unwrap().path();
        let name = path.file_name().unwrap().to_str().unwrap().to_string();
        // tl015 pl060 tv030 pv090.png
        let parts: Vec<&str> = name.trim_end_matches(".png").split(' ').collect();
        assert_eq!(parts.len(), 4, "{name}");
        let num = |p: &str| p[2..].parse::<u32>().unwrap();
        let new = format!(
            "tl{:03} pl{:03} tv{:03} pv{:03}.png",
            num(parts[0]),
            mirror(num(parts[1])),
            num(parts[2]),
            mirror(num(parts[3]))
        );
        let (_, mut img) = image_io::decode(&std::fs::read(&path).unwrap()).unwrap();
        if rows {
            img.rgb = image_io::flip_rows(&img.rgb, img.width * 3, img.height);
        }
        std::fs::write(to.join(new), image_io::encode(Format::Png, &img).unwrap()).unwrap();
    }
}

/// Runs `fbtf convert ... --json` and returns its JSON summary.
fn convert(classic: &Path, out: &Path, extra: &[&str]) -> serde_json::Value {
    let mut args = vec!["convert", s(classic), "-o", s(out), "--json"];
    args.extend_from_slice(extra);
    let o = fbtf(&args);
    assert!(o.status.success(), "{}", text(&o));
    serde_json::from_slice(&o.stdout).unwrap_or_else(|e| panic!("{e}: {}", text(&o)))
}

/// Every flat image of a file by its (view, light) directions in tenths of a degree, with the
/// view's mask.
type Images = HashMap<((i64, i64), (i64, i64)), (Vec<u8>, Vec<u8>)>;

fn images(path: &Path) -> Images {
    let r = fbtf::Reader::open(path).unwrap();
    let key = |d: &fbtf::Direction| {
        (
            (d.theta * 10.0).round() as i64,
            (d.phi * 10.0).round() as i64,
        )
    };
    let (views, lights) = (
        r.meta().views.directions.clone(),
        r.meta().lights.directions.clone(),
    );
    let mut out = HashMap::new();
    for (v, vd) in views.iter().enumerate() {
        let mask = r.read_mask(v as u64, 0).unwrap();
        for (l, ld) in lights.iter().enumerate() {
            let img = r.read_image(v as u64, l as u64, 0).unwrap();
            out.insert((key(vd), key(ld)), (img, mask.clone()));
        }
    }
    out
}

fn source_frame(path: &Path) -> String {
    let r = fbtf::Reader::open(path).unwrap();
    r.meta().provenance.source_frame.clone().unwrap()
}

#[test]
fn mirrored_sources_are_found_and_convert_like_the_original() {
    mirrored_sources_at(32);
}

/// At 128² the detection probes at half the resolution (`fbtf_analyze::orientation::probe_step`).
#[test]
fn mirrored_sources_are_found_at_half_resolution() {
    assert_eq!(fbtf_analyze::orientation::probe_step(128, 128), 2);
    assert_eq!(fbtf_analyze::orientation::probe_step(32, 32), 1);
    mirrored_sources_at(128);
}

fn mirrored_sources_at(size: usize) {
    let dir = tempfile::tempdir().unwrap();
    synth(dir.path(), "tricot", size);
    let m = dir.path().join("tricot");
    let height = m.join("height.exr");
    let h = ["--height", s(&height)];
    // The original through the same decode and re-encode as the mirrored copies.
    let cases = [
        ("spec", false, false),
        ("rows-flipped", true, false),
        ("phi-clockwise", false, true),
        ("rows-flipped-phi-clockwise", true, true),
    ];
    let mut reference: Option<Images> = None;
    for (name, rows, phi) in cases {
        let classic = dir.path().join(format!("classic-{name}"));
        mirrored(&m.join("classic"), &classic, rows, phi);
        let out = dir.path().join(format!("{name}.fbtf"));
        let j = convert(&classic, &out, &h);
        let o = &j["orientation"];
        assert_eq!(o["method"], "detected", "{o}");
        assert_eq!(o["chosen"], name, "{o}");
        let det = &o["detection"];
        assert_eq!(det["ambiguous"], false, "{det}");
        // Not ambiguous: the runner-up is more than AMBIGUOUS_MARGIN (5%) worse. Measured on
        // this material: the wrong parallax direction (rows-flipped or phi-clockwise alone) is
        // 2.4× worse; both at once (the mirrored material, its parallax right but the height map
        // not mirrored with it) 1.10× — tricot's knit is nearly symmetric under the mirror.
        let margin = det["margin"].as_f64().unwrap();
        eprintln!(
            "{size}² {name}: margin {margin:.3}, scores {}",
            det["scores"]
        );
        assert!(margin > 1.05, "{name}: margin {margin}: {det}");
        assert_eq!(source_frame(&out), name);
        let imgs = images(&out);
        match &reference {
            None => reference = Some(imgs),
            Some(r) => {
                assert_eq!(imgs.len(), r.len());
                // The same masks, and the same samples but for rounding: a mirrored φ's sine
                // and cosine are not bit for bit those of φ, so a sample on the boundary between
                // two 8-bit codes may take the other (measured at 128²: 2 samples of 8.3 M, one
                // level each, for phi-clockwise; none at 32²).
                let (mut samples, mut total, mut masks, mut most) = (0usize, 0usize, 0usize, 0u8);
                for (k, v) in r {
                    let m = imgs.get(k).expect("the same directions");
                    total += v.0.len();
                    samples += m.0.iter().zip(&v.0).filter(|(a, b)| a != b).count();
                    masks += m.1.iter().zip(&v.1).filter(|(a, b)| a != b).count();
                    let d = m.0.iter().zip(&v.0).map(|(a, b)| a.abs_diff(*b)).max();
                    most = most.max(d.unwrap_or(0));
                }
                eprintln!(
                    "{size}² {name}: {samples} of {total} samples differ from the original (at \
                     most {most} levels), {masks} mask texels"
                );
                assert_eq!(masks, 0, "{name}: masks differ from the original");
                assert!(
                    most <= 1,
                    "{name}: a sample {most} levels from the original"
                );
                assert!(
                    samples * 100_000 <= total,
                    "{name}: {samples} of {total} samples differ from the original"
                );
            }
        }
    }
}

#[test]
fn a_flat_relief_is_ambiguous_and_a_forced_frame_is_used() {
    let dir = tempfile::tempdir().unwrap();
    synth(dir.path(), "bouton", 16);
    let m = dir.path().join("bouton");
    let zero = dir.path().join("zero.png");
    std::fs::write(
        &zero,
        image_io::encode_gray_png(16, 16, &[0u8; 256]).unwrap(),
    )
    .unwrap();
    let out = dir.path().join("flat.fbtf");
    let o = fbtf(&[
        "convert",
        s(&m.join("classic")),
        "-o",
        s(&out),
        "--height",
        s(&zero),
        "--height-scale",
        "0.1",
        "--json",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let j: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let det = &j["orientation"]["detection"];
    assert_eq!(det["ambiguous"], true, "{det}");
    assert_eq!(j["orientation"]["chosen"], "spec");
    assert!(text(&o).contains("ambiguous source frame"), "{}", text(&o));
    assert_eq!(source_frame(&out), "spec");

    // Forced: no detection, the frame as given.
    let forced = dir.path().join("forced.fbtf");
    let height = m.join("height.exr");
    let j = convert(
        &m.join("classic"),
        &forced,
        &["--height", s(&height), "--orientation", "phi-clockwise"],
    );
    assert_eq!(j["orientation"]["method"], "given");
    assert_eq!(source_frame(&forced), "phi-clockwise");
    let r = fbtf::Reader::open(&forced).unwrap();
    let views = r.meta().views.directions.clone();
    // Source (30, 90) is the spec's (30, 270).
    assert!(views.iter().any(|d| d.theta == 30.0 && d.phi == 270.0));

    // No relief: a warning on stderr, JSON alone on stdout.
    let o = fbtf(&[
        "convert",
        s(&m.join("classic")),
        "-o",
        s(&dir.path().join("none.fbtf")),
        "--json",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(String::from_utf8_lossy(&o.stderr).contains("parallax is not removed"));
    let j: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(j["orientation"]["chosen"], "spec");

    // --estimate-height auto measures the scale: --height-scale is refused by name.
    let o = fbtf(&[
        "convert",
        s(&m.join("classic")),
        "-o",
        s(&dir.path().join("refused.fbtf")),
        "--estimate-height",
        "auto",
        "--height-scale",
        "0.1",
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(text(&o).contains("--height-scale conflicts with --estimate-height auto"));

    // Without a zenith view the estimate fails: a warning, and a flat relief.
    for e in std::fs::read_dir(m.join("classic")).unwrap() {
        let p = e.unwrap().path();
        if p.file_name().unwrap().to_str().unwrap().contains("tv000") {
            std::fs::remove_file(p).unwrap();
        }
    }
    let o = fbtf(&[
        "convert",
        s(&m.join("classic")),
        "-o",
        s(&dir.path().join("fallback.fbtf")),
        "--estimate-height",
        "auto",
        "--json",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("the relief estimate failed"),
        "{}",
        text(&o)
    );
    let j: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(j["height_range"], serde_json::json!([0.0, 0.0]), "{j}");
}
