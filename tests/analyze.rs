//! End-to-end tests of `fbtf analyze coherence | reconstruction | abrdf | storage | report` on
//! hand-computable inputs (a constant BTF, a pure one-texel shift between black and white) and on
//! small synthetic materials.

use std::path::Path;

use fbtf_classic::image_io::{self, Format, Image};

mod common;
use common::{fbtf, s, text};

fn json(args: &[&str]) -> serde_json::Value {
    let o = fbtf(args);
    assert!(o.status.success(), "{args:?}: {}", text(&o));
    serde_json::from_slice(&o.stdout).unwrap_or_else(|e| panic!("{args:?}: {e}: {}", text(&o)))
}

const VIEWS: [(f64, f64); 4] = [(0.0, 0.0), (30.0, 0.0), (30.0, 180.0), (60.0, 90.0)];
const LIGHTS: [(f64, f64); 2] = [(0.0, 0.0), (45.0, 90.0)];
const N: usize = 4;

/// Writes a classic BTF (UBO2003 names, 8-bit PNG) whose image of view `v`, light `l` is
/// `pixel(v, l, i, j)` (linear RGB).
fn write_classic(dir: &Path, pixel: impl Fn(usize, usize, usize, usize) -> f32) {
    std::fs::create_dir_all(dir).unwrap();
    for (v, vd) in VIEWS.iter().enumerate() {
        for (l, ld) in LIGHTS.iter().enumerate() {
            let rgb = (0..N)
                .flat_map(|j| (0..N).map(move |i| (i, j)))
                .flat_map(|(i, j)| [pixel(v, l, i, j); 3])
                .collect();
            let img = Image {
                width: N,
                height: N,
                rgb,
            };
            let name = format!("{}.png", fbtf_classic::ubo_name((*ld).into(), (*vd).into()));
            std::fs::write(dir.join(name), image_io::encode(Format::Png, &img).unwrap()).unwrap();
        }
    }
}

/// Converts a classic folder with a flat relief (VDIM = identity: the Flat-BTF is the images).
fn convert_flat(src: &Path, out: &Path) {
    let o = fbtf(&["convert", s(src), "-o", s(out)]);
    assert!(o.status.success(), "{}", text(&o));
}

fn close(a: &serde_json::Value, want: f64, tol: f64) -> bool {
    a.as_f64().is_some_and(|x| (x - want).abs() <= tol)
}

#[test]
fn a_constant_btf_has_zero_variance_and_zero_error() {
    let dir = tempfile::tempdir().unwrap();
    let src = dir.path().join("constant");
    write_classic(&src, |_, l, _, _| [0.2, 0.6][l]);
    let file = dir.path().join("constant.fbtf");
    convert_flat(&src, &file);
    let j = json(&["analyze", "coherence", s(&file), "--json"]);
    for k in ["classic", "flat_filled", "flat_ignored"] {
        assert!(close(&j[k]["mean"], 0.0, 1e-9), "{k}: {j}");
        assert!(close(&j[k]["max"], 0.0, 1e-9), "{k}: {j}");
        assert_eq!(j[k]["texels"], (N * N) as u64, "{k}");
    }
    let j = json(&[
        "analyze",
        "reconstruction",
        s(&file),
        "--classic",
        s(&src),
        "--json",
    ]);
    assert!(close(&j["samples"]["max"], 0.0, 1e-9), "{j}");
    assert_eq!(j["per_image"]["images"], 8);
    assert_eq!(j["per_view"].as_array().unwrap().len(), VIEWS.len());
    // a classic folder alone: the classic figures only
    let j = json(&["analyze", "coherence", s(&src), "--json"]);
    assert!(close(&j["classic"]["max"], 0.0, 1e-9), "{j}");
    assert!(j["flat_filled"].is_null());
}

#[test]
fn a_pure_shift_between_black_and_white_gives_the_known_figures() {
    // Columns alternate black and white; views 1 and 2 see the pattern shifted by one texel.
    let dir = tempfile::tempdir().unwrap();
    let stripes = |shift: usize| move |i: usize| ((i + shift) % 2) as f32;
    let src = dir.path().join("stripes");
    write_classic(&src, |v, _, i, _| stripes(usize::from(v == 1 || v == 2))(i));
    let file = dir.path().join("stripes.fbtf");
    convert_flat(&src, &file);
    // Every texel is black in two views and white in two: μ has L* 50 and every view is 50 away.
    let j = json(&["analyze", "coherence", s(&file), "--json"]);
    for k in ["classic", "flat_filled", "flat_ignored"] {
        assert!(close(&j[k]["mean"], 50.0, 0.01), "{k}: {j}");
        assert!(close(&j[k]["max"], 50.0, 0.01), "{k}: {j}");
        assert!(close(&j[k]["mean_variance"], 2500.0, 1.0), "{k}: {j}");
    }
    // Against a reference shifted by one texel everywhere, every sample is black against white.
    let shifted = dir.path().join("shifted");
    write_classic(&shifted, |v, _, i, _| {
        stripes(1 + usize::from(v == 1 || v == 2))(i)
    });
    let j = json(&[
        "analyze",
        "reconstruction",
        s(&file),
        "--classic",
        s(&shifted),
        "--json",
    ]);
    assert!(close(&j["samples"]["mean"], 100.0, 0.01), "{j}");
    assert!(close(&j["samples"]["max"], 100.0, 0.01), "{j}");
    assert!(close(&j["samples"]["variance"], 0.0, 1e-6), "{j}");
    assert!(close(&j["per_image"]["max"], 100.0, 0.01), "{j}");
    // and against itself, nothing
    let j = json(&[
        "analyze",
        "reconstruction",
        s(&file),
        "--classic",
        s(&src),
        "--json",
    ]);
    assert!(close(&j["samples"]["max"], 0.0, 1e-9), "{j}");
}

#[test]
fn errors_name_what_is_wrong() {
    let dir = tempfile::tempdir().unwrap();
    let src = dir.path().join("c");
    write_classic(&src, |_, _, _, _| 0.5);
    let file = dir.path().join("c.fbtf");
    convert_flat(&src, &file);
    // a reference missing one view
    let fewer = dir.path().join("fewer");
    std::fs::create_dir_all(&fewer).unwrap();
    for e in std::fs::read_dir(&src).unwrap() {
        let p = e.unwrap().path();
        if !p.to_str().unwrap().contains("tv060") {
            std::fs::copy(&p, fewer.join(p.file_name().unwrap())).unwrap();
        }
    }
    let o = fbtf(&[
        "analyze",
        "reconstruction",
        s(&file),
        "--classic",
        s(&fewer),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(text(&o).contains("(60, 90)"), "{}", text(&o));
    let o = fbtf(&["analyze", "reconstruction", s(&file)]);
    assert!(text(&o).contains("--classic"), "{}", text(&o));
    let o = fbtf(&["analyze", "abrdf", s(&file), "--texel", "9,0"]);
    assert!(text(&o).contains("outside the 4x4"), "{}", text(&o));
    let o = fbtf(&["analyze", "abrdf", s(&file), "--texel", "a,b"]);
    assert!(text(&o).contains("not a texel index"), "{}", text(&o));
    let o = fbtf(&["analyze", "coherence", s(&dir.path().join("missing.fbtf"))]);
    assert_eq!(o.status.code(), Some(3));
    assert!(text(&o).contains("missing.fbtf"), "{}", text(&o));
}

#[test]
fn synthetic_material_coherence_abrdf_and_storage() {
    let dir = tempfile::tempdir().unwrap();
    let t = dir.path().join("tricot");
    let o = fbtf(&[
        "synth",
        "tricot",
        "-o",
        s(&t),
        "--size",
        "16",
        "--push-pull",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let file = t.join("tricot.fbtf");
    let classic = t.join("classic");
    let maps = dir.path().join("maps");
    let j = json(&[
        "analyze",
        "coherence",
        s(&file),
        "--classic",
        s(&classic),
        "--images",
        s(&maps),
        "--json",
    ]);
    let (c, f, i) = (
        j["classic"]["mean"].as_f64().unwrap(),
        j["flat_filled"]["mean"].as_f64().unwrap(),
        j["flat_ignored"]["mean"].as_f64().unwrap(),
    );
    // the relief's parallax makes the classic BTF less coherent than its Flat-BTF
    assert!(
        c > 1.0 && f < c && i <= f,
        "classic {c}, filled {f}, ignored {i}"
    );
    assert!((j["ratio_mean_filled"].as_f64().unwrap() - f / c).abs() < 1e-9);
    for name in [
        "sigma-classic.png",
        "sigma-flat-filled.png",
        "sigma-flat-ignored.png",
    ] {
        let img = image::open(maps.join(name)).unwrap();
        assert_eq!((img.width(), img.height()), (16, 16), "{name}");
    }
    // the rebuilt classic side is close to the synthesized images' figure
    let j2 = json(&["analyze", "coherence", s(&file), "--json"]);
    assert!(j2["classic_source"].as_str().unwrap().contains("rebuilt"));
    assert_eq!(j2["flat_filled"], j["flat_filled"]);

    let out = dir.path().join("ab/abrdf.png");
    let j = json(&[
        "analyze",
        "abrdf",
        s(&file),
        "--texel",
        "5,7",
        "-o",
        s(&out),
        "--json",
    ]);
    assert_eq!(
        (j["rows"].as_u64(), j["cols"].as_u64()),
        (Some(81), Some(81))
    );
    for side in ["classic", "flat"] {
        let png = j["sizes"][side]["png"].as_u64().unwrap();
        let p = dir.path().join(format!("ab/abrdf-{side}.png"));
        assert_eq!(std::fs::metadata(&p).unwrap().len(), png, "{side}");
        let img = image::open(&p).unwrap();
        assert_eq!((img.width(), img.height()), (81, 81));
        assert!(j["sizes"][side]["jpeg"].as_u64().unwrap() > 0);
    }
    let img = image::open(&out).unwrap();
    assert_eq!(img.height(), 81 * 4);

    let j = json(&[
        "analyze",
        "storage",
        s(&file),
        "--classic",
        s(&classic),
        "--json",
    ]);
    let (ct, ft) = (
        j["classic_reflectance"].as_u64().unwrap(),
        j["flat_total"].as_u64().unwrap(),
    );
    assert_eq!(
        ft,
        j["flat_reflectance"].as_u64().unwrap()
            + j["flat_vdim"].as_u64().unwrap()
            + j["flat_masks"].as_u64().unwrap()
    );
    assert!(ct > 0 && ft > 0);
    assert_eq!(j["raw_reflectance"], 81 * 81 * 16 * 16 * 3);
}

#[test]
fn report_on_small_materials() {
    let dir = tempfile::tempdir().unwrap();
    let md = dir.path().join("REPORT.md");
    let j = json(&[
        "analyze",
        "report",
        "--size",
        "16",
        "--dir",
        s(dir.path()),
        "-o",
        s(&md),
        "--json",
    ]);
    let names: Vec<&str> = j["materials"]
        .as_array()
        .unwrap()
        .iter()
        .map(|m| m["material"].as_str().unwrap())
        .collect();
    assert_eq!(names, ["bouton", "isba", "tricot", "eponge"]);
    let m = &j["materials"][3];
    assert!(m["coherence"]["classic"]["mean"].as_f64().unwrap() > 0.0);
    assert!(m["converted"]["coherence"]["flat_filled"]["mean"].is_number());
    assert_eq!(m["thesis"]["coherence_mean"][0], 39.82);
    // six of the thesis's claims and the codec's two targets per material
    assert_eq!(j["claims"].as_array().unwrap().len(), 4 * 8);
    for m in j["materials"].as_array().unwrap() {
        // flat space casts its offsets: from the heightfield, or from isba's folding mesh
        for p in m["rate_distortion"]["points"].as_array().unwrap() {
            let want = if p["space"] == "flat" {
                "cast"
            } else {
                "stored"
            };
            assert_eq!(p["vdim"], want, "{}", m["material"]);
        }
    }
    // every material: both Flat-BTFs are more coherent than the classic BTF, and the filled one
    // at least as coherent as the one with undefined samples ignored (the filler writes each
    // hidden sample as the texel's mean over the views that see it, which adds no spread; up to
    // the 8-bit rounding of the stored fill)
    for m in j["materials"].as_array().unwrap() {
        let c = &m["coherence"];
        let (cl, fi, ig) = (
            c["classic"]["mean"].as_f64().unwrap(),
            c["flat_filled"]["mean"].as_f64().unwrap(),
            c["flat_ignored"]["mean"].as_f64().unwrap(),
        );
        assert!(
            fi <= ig + 0.05 && ig < cl && fi < cl,
            "{}: {cl} {fi} {ig}",
            m["material"]
        );
    }
    let report = std::fs::read_to_string(&md).unwrap();
    assert!(report.contains("### Table 7.1"), "{report}");
    assert!(report.contains("| mean, BTF |"), "{report}");
    assert!(dir.path().join("eponge/eponge.fbtf").exists());
    let grids = m["vdim_sampling"]["grids"].as_array().unwrap();
    assert_eq!(grids.len(), 2);
    assert!(
        grids
            .iter()
            .all(|g| g["overall"]["mean"].as_f64().unwrap() >= 0.0)
    );
    assert_eq!(m["ao_per_theta"].as_array().unwrap().len(), 6);
    let pictures = dir.path().join("eponge/pictures");
    for p in [
        "sigma-classic.png",
        "sigma-flat-filled.png",
        "sigma-flat-ignored.png",
        "vdim-sampling.png",
        "ao/ao-sheet.png",
    ] {
        assert!(pictures.join(p).exists(), "{p}");
    }
    assert!(report.contains("### Fig. 8.4"), "{report}");
    let o = fbtf(&["analyze", "report", "--material", "velvet"]);
    assert!(
        text(&o).contains("unknown material 'velvet'"),
        "{}",
        text(&o)
    );
}

#[test]
fn hostile_and_odd_files_give_errors_not_panics() {
    // Every committed fixture (the conformance suite: valid files and one per validation code) through every analysis
    // that takes a .fbtf: exit 0, 1 with the rule's code (a refused file), or 2 with a message (a
    // file without what the analysis needs), never a panic (101) or a hang.
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fixtures");
    let mut files = Vec::new();
    for sub in ["conformance"] {
        for e in std::fs::read_dir(root.join(sub)).unwrap() {
            let p = e.unwrap().path();
            if p.extension().is_some_and(|x| x == "fbtf") {
                files.push(p);
            }
        }
    }
    files.sort();
    assert!(files.len() > 70, "{} fixtures", files.len());
    let dir = tempfile::tempdir().unwrap();
    let ao = dir.path().join("ao");
    let ab = dir.path().join("ab.png");
    for f in &files {
        for args in [
            vec!["analyze", "coherence", s(f), "--json"],
            vec!["analyze", "abrdf", s(f), "--texel", "0,0", "-o", s(&ab)],
            vec!["analyze", "storage", s(f)],
            vec!["analyze", "reconstruction", s(f), "--classic", s(f)],
            vec!["analyze", "ao", s(f), "-o", s(&ao)],
            vec!["analyze", "vdim-sampling", s(f), "--views", "4"],
        ] {
            let o = fbtf(&args);
            let code = o.status.code();
            assert!(
                matches!(code, Some(0..=2)),
                "{args:?}: exit {code:?}: {}",
                text(&o)
            );
            if code != Some(0) {
                assert!(text(&o).contains("fbtf: "), "{args:?}: {}", text(&o));
            }
            if code == Some(1) {
                assert!(text(&o).contains("[FB"), "{args:?}: {}", text(&o));
            }
        }
    }
}

/// Issue 14's masks and filler in the report at the size the suite affords (64²; the 256²
/// figures are in docs/analysis-256.md and docs/masks.md). The bounds are the values measured
/// at 64² with the current resampling (one ray per pixel, every texel a tent reaches defined,
/// the linear interpolant, one pass of back-projection, tents reaching 1.5 × 1/cos θ) and view
/// filler, plus a margin of 0.03
/// (coherence) or 5 % (reconstruction): a change that makes conversion's masks or fill worse
/// fails here. At 64² bouton's "filled" ratio is 0.46 (0.27 at 256²): low resolution leaves
/// fewer defined samples per texel.
#[test]
fn report_at_64_keeps_the_masks_and_filler_figures() {
    let j = json(&[
        "analyze",
        "report",
        "--size",
        "64",
        "--rate-distortion",
        "none",
        "--json",
    ]);
    // (material, converted filled ≤, converted ignored ≤, converted reconstruction ≤)
    let bounds = [
        ("bouton", 0.494, 0.530, 9.16),
        ("isba", 0.411, 0.446, 3.26),
        ("tricot", 0.336, 0.340, 2.10),
        ("eponge", 0.361, 0.384, 4.34),
    ];
    let materials = j["materials"].as_array().unwrap();
    assert_eq!(materials.len(), 4);
    for (m, (name, filled, ignored, rec)) in materials.iter().zip(bounds) {
        assert_eq!(m["material"], name);
        let cv = &m["converted"];
        let c = &cv["coherence"];
        let f = c["ratio_mean_filled"].as_f64().unwrap();
        let i = c["ratio_mean_ignored"].as_f64().unwrap();
        let r = cv["reconstruction"]["per_image"]["mean"].as_f64().unwrap();
        assert!(f <= filled, "{name}: filled {f} > {filled}");
        assert!(i <= ignored, "{name}: ignored {i} > {ignored}");
        assert!(r <= rec, "{name}: reconstruction {r} > {rec}");
        // the view filler adds no spread across views: filled is at most ignored
        assert!(f <= i + 0.01, "{name}: filled {f}, ignored {i}");
        // the ground truth's filled samples are view-consistent too
        let g = &m["coherence"];
        assert!(
            g["ratio_mean_filled"].as_f64().unwrap()
                <= g["ratio_mean_ignored"].as_f64().unwrap() + 0.01,
            "{name}: {g}"
        );
    }
}
