//! End-to-end tests of `fbtf analyze ao` and `fbtf analyze vdim-sampling` on a small synthetic
//! material (`fbtf synth tricot --size 16`): files written, JSON fields and values, agreement
//! between the inputs that hold the same material, and error messages.

use std::path::Path;

use serde_json::Value;

mod common;
use common::{fbtf, s, text};

fn ok_json(args: &[&str]) -> Value {
    let o = fbtf(args);
    assert!(o.status.success(), "{args:?}: {}", text(&o));
    serde_json::from_slice(&o.stdout).unwrap_or_else(|e| panic!("{args:?}: {e}: {}", text(&o)))
}

/// `fbtf synth tricot --size N` into `dir`.
fn synth_size(dir: &Path, size: u32) {
    let o = fbtf(&["synth", "tricot", "-o", s(dir), "--size", &size.to_string()]);
    assert!(o.status.success(), "{}", text(&o));
}

/// `fbtf synth tricot --size 16` into `dir`.
fn synth(dir: &Path) {
    synth_size(dir, 16);
}

/// The values of a grey PNG.
fn grey(p: &Path) -> Vec<f64> {
    let img = image::open(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
    img.to_luma8()
        .pixels()
        .map(|px| f64::from(px.0[0]))
        .collect()
}

fn f(v: &Value) -> f64 {
    v.as_f64().unwrap_or_else(|| panic!("not a number: {v}"))
}

/// Pearson correlation.
fn correlation(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len() as f64;
    let (ma, mb) = (a.iter().sum::<f64>() / n, b.iter().sum::<f64>() / n);
    let (mut ab, mut aa, mut bb) = (0.0, 0.0, 0.0);
    for (x, y) in a.iter().zip(b) {
        ab += (x - ma) * (y - mb);
        aa += (x - ma) * (x - ma);
        bb += (y - mb) * (y - mb);
    }
    ab / (aa * bb).sqrt()
}

/// A copy of a `.fbtf` with its reflectance only (no VDIM, no mesostructure).
fn strip(src: &Path, dst: &Path) {
    let r = fbtf::Reader::open(src).unwrap();
    let mut w = fbtf::Writer::create(dst, r.meta().clone()).unwrap();
    let id = r.array(fbtf::layers::REFLECTANCE, 0).unwrap();
    w.copy_array(&r, id).unwrap();
    w.finish().unwrap();
}

#[test]
fn ao_of_a_flat_btf_reveals_the_relief() {
    let dir = tempfile::tempdir().unwrap();
    synth(dir.path());
    let file = dir.path().join("tricot.fbtf");
    let out = dir.path().join("ao");
    let j = ok_json(&["analyze", "ao", s(&file), "-o", s(&out), "--json"]);
    assert_eq!(j["input_kind"], "fbtf");
    assert_eq!(j["normalize"], "texel");
    assert_eq!(j["lights"], 81);
    assert_eq!(
        (j["width"].as_u64(), j["height"].as_u64()),
        (Some(16), Some(16))
    );
    let views = j["views"].as_array().unwrap();
    assert_eq!(views.len(), 81);
    for v in views {
        let (mean, min, max) = (f(&v["mean"]), f(&v["min"]), f(&v["max"]));
        // per texel, A lies in [1/K, 1] (no texel of the synthetic material is black under
        // every light)
        assert!(
            min >= 1.0 / 81.0 - 1e-9 && min <= mean && mean <= max && max <= 1.0,
            "{v}"
        );
        let p = Path::new(v["file"].as_str().unwrap());
        assert!(p.starts_with(&out));
        let name = p.file_name().unwrap().to_str().unwrap();
        let want = format!("ao tv{:03.0} pv{:03.0}.png", f(&v["theta"]), f(&v["phi"]));
        assert_eq!(name, want);
        let img = image::open(p).unwrap();
        assert_eq!((img.width(), img.height()), (16, 16));
        assert!(matches!(img, image::DynamicImage::ImageLuma8(_)), "{name}");
    }
    let rings: Vec<f64> = j["rings"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| f(&r["theta"]))
        .collect();
    assert_eq!(rings, [0.0, 15.0, 30.0, 45.0, 60.0, 75.0]);
    // the contact sheet: one row per θ ring, the widest ring (24 views) across
    let sheet = image::open(out.join("ao-sheet.png")).unwrap();
    assert!(
        sheet.width() > 24 * 48 && sheet.height() >= 6 * 48,
        "{:?}",
        (sheet.width(), sheet.height())
    );

    // the zenith estimate follows the height map: crests bright, cavities dark
    let zen = image::open(out.join("ao tv000 pv000.png"))
        .unwrap()
        .to_luma8();
    let hmap = image::open(dir.path().join("height.png"))
        .unwrap()
        .to_luma32f();
    let k = (hmap.width() / 16) as usize;
    assert!(k >= 1 && hmap.width() as usize == 16 * k);
    let mut a = Vec::new();
    let mut h = Vec::new();
    for y in 0..16 {
        for x in 0..16 {
            a.push(f64::from(zen.get_pixel(x, y).0[0]));
            let mut sum = 0.0;
            for dy in 0..k {
                for dx in 0..k {
                    let px = hmap.get_pixel(x * k as u32 + dx as u32, y * k as u32 + dy as u32);
                    sum += f64::from(px.0[0]);
                }
            }
            h.push(sum);
        }
    }
    let c = correlation(&a, &h);
    // and in the right orientation (file rows top first, as the height map's)
    let upside_down: Vec<f64> = (0..16)
        .rev()
        .flat_map(|y| a[y * 16..(y + 1) * 16].to_vec())
        .collect();
    let c_flipped = correlation(&upside_down, &h);
    assert!(
        c > 0.5 && c > c_flipped + 0.1,
        "correlation of the zenith estimate with the height map: {c} (upside down {c_flipped})"
    );

    // l_max over the whole image is at least each texel's own: A can only drop
    let ji = ok_json(&[
        "analyze",
        "ao",
        s(&file),
        "-o",
        s(&dir.path().join("ao-image")),
        "--normalize",
        "image",
        "--theta",
        "0",
        "--view",
        "60,90",
        "--json",
    ]);
    assert_eq!(ji["normalize"], "image");
    let vi = ji["views"].as_array().unwrap();
    assert_eq!(vi.len(), 2);
    for v in vi {
        let same = views
            .iter()
            .find(|w| w["theta"] == v["theta"] && w["phi"] == v["phi"])
            .unwrap();
        assert!(f(&v["mean"]) <= f(&same["mean"]) + 1e-12, "{v} vs {same}");
        assert!(f(&v["max"]) <= 1.0);
    }

    // the human summary
    let o = fbtf(&[
        "analyze",
        "ao",
        s(&file),
        "-o",
        s(&dir.path().join("ao-h")),
        "--theta",
        "45",
        "--stretch",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let t = text(&o);
    assert!(
        t.contains("wrote 18 view images") && t.contains("45.0"),
        "{t}"
    );
    assert!(t.contains("VDIM"), "{t}");
}

#[test]
fn ao_of_the_classic_images_and_of_a_file_without_vdim() {
    let dir = tempfile::tempdir().unwrap();
    // 32 texels: at 16 the knit's loops are barely a texel wide and the classic images (one
    // ray per texel) alias where the flat images are filtered
    synth_size(dir.path(), 32);
    let file = dir.path().join("tricot.fbtf");
    let fj = ok_json(&[
        "analyze",
        "ao",
        s(&file),
        "-o",
        s(&dir.path().join("a")),
        "--theta",
        "0",
        "--theta",
        "45",
        "--json",
    ]);
    let cj = ok_json(&[
        "analyze",
        "ao",
        s(&dir.path().join("classic")),
        "-o",
        s(&dir.path().join("b")),
        "--theta",
        "0",
        "--theta",
        "45",
        "--json",
    ]);
    assert_eq!(cj["input_kind"], "classic");
    let (fv, cv) = (
        fj["views"].as_array().unwrap(),
        cj["views"].as_array().unwrap(),
    );
    assert_eq!((fv.len(), cv.len()), (19, 19));
    // the classic images and those rebuilt through the VDIM show the same relief
    for (a, b) in fv.iter().zip(cv) {
        assert_eq!((&a["theta"], &a["phi"]), (&b["theta"], &b["phi"]));
        assert!((f(&a["mean"]) - f(&b["mean"])).abs() < 0.05, "{a} vs {b}");
        let (ia, ib) = (
            grey(Path::new(a["file"].as_str().unwrap())),
            grey(Path::new(b["file"].as_str().unwrap())),
        );
        let c = correlation(&ia, &ib);
        assert!(c > 0.6, "{a} vs {b}: correlation {c}");
    }
    // without VDIM the flat images are used, and the summary says so
    let bare = dir.path().join("bare.fbtf");
    strip(&file, &bare);
    let o = fbtf(&[
        "analyze",
        "ao",
        s(&bare),
        "-o",
        s(&dir.path().join("c")),
        "--view",
        "0",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("no VDIM"), "{}", text(&o));
    let bj = ok_json(&[
        "analyze",
        "ao",
        s(&bare),
        "-o",
        s(&dir.path().join("c")),
        "--view",
        "0",
        "--json",
    ]);
    assert_eq!(bj["input_kind"], "fbtf-flat");
    assert_eq!(bj["views"].as_array().unwrap().len(), 1);
    // at the zenith the flat space of a heightfield is close to the reference plane's
    assert!((f(&bj["views"][0]["mean"]) - f(&fv[0]["mean"])).abs() < 0.05);

    // errors name what is wrong
    for (args, want) in [
        (vec!["--view", "999"], "999"),
        (vec!["--view", "33,0"], "no view (33°, 0°)"),
        (vec!["--theta", "33"], "no view of that θ"),
    ] {
        let d = dir.path().join("d");
        let mut a = vec!["analyze", "ao", s(&file), "-o", s(&d)];
        a.extend(args);
        let o = fbtf(&a);
        assert!(!o.status.success());
        assert!(text(&o).contains(want), "{a:?}: {}", text(&o));
    }
    let missing = dir.path().join("missing.fbtf");
    let o = fbtf(&["analyze", "ao", s(&missing), "-o", s(&dir.path().join("d"))]);
    assert!(
        !o.status.success() && text(&o).contains("missing.fbtf"),
        "{}",
        text(&o)
    );
}

#[test]
fn vdim_sampling_of_a_material_and_of_its_file() {
    let dir = tempfile::tempdir().unwrap();
    let plot = dir.path().join("plots").join("sampling.png");
    let args = ["--size", "16", "--views", "40", "--json"];
    let mut a = vec![
        "analyze",
        "vdim-sampling",
        "--material",
        "tricot",
        "-o",
        s(&plot),
    ];
    a.extend(args);
    let j = ok_json(&a);
    let r = &j["report"];
    assert_eq!(
        (r["width"].as_u64(), r["flat_width"].as_u64()),
        (Some(16), Some(16))
    );
    assert_eq!(r["views"].as_array().unwrap().len(), 40);
    assert!(
        r["views"]
            .as_array()
            .unwrap()
            .iter()
            .all(|v| (0.0..=80.0).contains(&f(&v["theta"])))
    );
    let grids = r["grids"].as_array().unwrap();
    let names: Vec<&str> = grids.iter().map(|g| g["grid"].as_str().unwrap()).collect();
    assert_eq!(names, ["8x32", "16x16"]);
    for g in grids {
        let o = &g["overall"];
        assert_eq!(o["samples"], 40 * 256);
        let (mean, rms, p95, max) = (f(&o["mean"]), f(&o["rms"]), f(&o["p95"]), f(&o["max"]));
        assert!(mean > 0.0 && mean <= rms && p95 <= max && max < 64.0, "{o}");
        assert!((0.0..=1.0).contains(&f(&o["over_1"])));
        assert_eq!(g["bytes"], 256 * 256 * 12);
        let bins = g["bins"].as_array().unwrap();
        assert_eq!(bins.len(), 8);
        assert_eq!(
            bins.iter()
                .map(|b| b["views"].as_u64().unwrap())
                .sum::<u64>(),
            40
        );
        assert_eq!(
            (f(&bins[0]["theta_lo"]), f(&bins[7]["theta_hi"])),
            (0.0, 80.0)
        );
        // grazing views are the hard ones
        let first = bins.iter().find(|b| b["views"] != 0).unwrap();
        assert!(f(&bins[7]["mean"]) > f(&first["mean"]), "{g}");
        assert_eq!(g["per_view_mean"].as_array().unwrap().len(), 40);
    }
    let img = image::open(&plot).unwrap();
    assert_eq!((img.width(), img.height()), (800, 520));
    assert_eq!(j["plot"], s(&plot));

    // the same mesostructure read from the file that synth writes (heights and flat
    // coordinates stored as f32) gives the same figures
    synth(dir.path());
    let file = dir.path().join("tricot.fbtf");
    let mut a = vec!["analyze", "vdim-sampling", s(&file)];
    a.extend(args);
    let jf = ok_json(&a);
    assert!(
        jf["mesostructure"].as_str().unwrap().contains("meso_uv"),
        "{}",
        jf["mesostructure"]
    );
    for (g, h) in grids.iter().zip(jf["report"]["grids"].as_array().unwrap()) {
        let (a, b) = (f(&g["overall"]["mean"]), f(&h["overall"]["mean"]));
        assert!((a - b).abs() <= 0.01 * a, "{a} vs {b}");
    }

    // the table
    let o = fbtf(&[
        "analyze",
        "vdim-sampling",
        "--material",
        "tricot",
        "--size",
        "16",
        "--views",
        "20",
        "--grid",
        "4x8",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let t = text(&o);
    assert!(
        t.contains("grid 4x8") && t.contains("70–80") && !t.contains("grid 16x16"),
        "{t}"
    );
}

#[test]
fn vdim_sampling_refuses_bad_input() {
    let dir = tempfile::tempdir().unwrap();
    synth(dir.path());
    let bare = dir.path().join("bare.fbtf");
    strip(&dir.path().join("tricot.fbtf"), &bare);
    let missing = dir.path().join("missing.fbtf");
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (vec![s(&bare)], "no mesostructure"),
        (vec!["--material", "tricot", "--grid", "1x8"], "1x8"),
        (vec!["--material", "tricot", "--grid", "8by32"], "8by32"),
        (vec!["--material", "velours"], "velours"),
        (vec!["--material", "tricot", "--theta-max", "90"], "θ_max"),
        (vec!["--material", "tricot", "--views", "0"], "random views"),
        (vec![], "--material"),
        (vec![s(&missing)], "missing.fbtf"),
    ];
    for (args, want) in cases {
        let mut a = vec!["analyze", "vdim-sampling", "--size", "8"];
        a.extend(args);
        let o = fbtf(&a);
        assert!(!o.status.success(), "{a:?}");
        assert!(text(&o).contains(want), "{a:?}: {}", text(&o));
    }
}
