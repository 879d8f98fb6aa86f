//! End-to-end tests of `fbtf synth`: the output folder, UBO2003 names, a valid `.fbtf`, the JSON
//! summary, and determinism.

use std::collections::HashSet;
use std::path::Path;

mod common;
use common::{fbtf, text};

/// `tlTTT plPPP tvTTT pvPPP.EXT` → `[θl, φl, θv, φv]` in whole degrees.
fn parse_ubo(name: &str, ext: &str) -> Option<[u32; 4]> {
    let stem = name.strip_suffix(ext)?.strip_suffix('.')?;
    let parts: Vec<&str> = stem.split(' ').collect();
    if parts.len() != 4 {
        return None;
    }
    let mut out = [0; 4];
    for (k, (p, pre)) in parts.iter().zip(["tl", "pl", "tv", "pv"]).enumerate() {
        let digits = p.strip_prefix(pre)?;
        if digits.len() != 3 || !digits.bytes().all(|b| b.is_ascii_digit()) {
            return None;
        }
        out[k] = digits.parse().ok()?;
    }
    Some(out)
}

/// The 81 Bonn directions in whole degrees, from the preset the file format knows.
fn bonn81() -> Vec<[u32; 2]> {
    fbtf::preset_directions("ubo2003-81")
        .expect("the Bonn preset")
        .iter()
        .map(|d| [d.theta.round() as u32, d.phi.round() as u32])
        .collect()
}

#[test]
fn synth_writes_classic_images_ground_truth_and_height_map() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("tricot");
    let o = fbtf(&[
        "synth",
        "tricot",
        "-o",
        out.to_str().unwrap(),
        "--size",
        "32",
        "--json",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["material"], "tricot");
    assert_eq!(
        (v["size"].as_u64(), v["views"].as_u64()),
        (Some(32), Some(81))
    );
    assert_eq!(v["lights"], 81);
    assert_eq!(v["images"], 81 * 81);
    assert_eq!(
        v["misses"], 0,
        "rays from the viewer always hit a heightfield"
    );
    let (tests, rays) = (
        v["shadow_tests"].as_u64().unwrap(),
        v["shadow_rays"].as_u64().unwrap(),
    );
    assert!(
        rays > 0 && rays < tests / 2,
        "{rays} shadow rays for {tests} decisions"
    );
    let masked = v["masked_fraction"].as_f64().unwrap();
    assert!(masked > 0.0 && masked < 0.5, "masked fraction {masked}");
    let fbtf_path = Path::new(v["fbtf"].as_str().unwrap()).to_path_buf();
    assert_eq!(fbtf_path, out.join("tricot.fbtf"));
    assert_eq!(
        Path::new(v["classic_dir"].as_str().unwrap()),
        out.join("classic")
    );

    // layout
    for f in [
        "tricot.fbtf",
        "height.png",
        "height.exr",
        "height.json",
        "README.txt",
    ] {
        assert!(out.join(f).is_file(), "{f} missing");
    }
    let listed: Vec<String> = v["height_files"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p.as_str().unwrap().to_string())
        .collect();
    assert_eq!(listed.len(), 3);
    let readme = std::fs::read_to_string(out.join("README.txt")).unwrap();
    assert!(readme.contains("classic/") && readme.contains("tricot.fbtf"));
    let height: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("height.json")).unwrap()).unwrap();
    assert!(height["png_scale"].as_f64().unwrap() > 0.0);

    // names: UBO2003, one image per (light, view) of the Bonn set, and nothing else
    let dirs = bonn81();
    let want: HashSet<[u32; 4]> = dirs
        .iter()
        .flat_map(|l| dirs.iter().map(move |v| [l[0], l[1], v[0], v[1]]))
        .collect();
    let mut seen = HashSet::new();
    for e in std::fs::read_dir(out.join("classic")).unwrap() {
        let name = e.unwrap().file_name().to_string_lossy().into_owned();
        let key = parse_ubo(&name, "png").unwrap_or_else(|| panic!("not a UBO2003 name: {name}"));
        assert!(want.contains(&key), "{name} is no Bonn (light, view) pair");
        assert!(seen.insert(key));
    }
    assert_eq!(seen.len(), want.len());
    let img = image::open(out.join("classic/tl045 pl120 tv060 pv000.png")).unwrap();
    assert_eq!((img.width(), img.height()), (32, 32));

    // the ground truth reads back and validates
    let r = fbtf::Reader::open(&fbtf_path).unwrap();
    r.verify_data().unwrap();
    assert_eq!(r.meta().views.len(), 81);
    let report = fbtf_validate::validate_path(
        &fbtf_path,
        &fbtf_validate::Options {
            deep: true,
            ..Default::default()
        },
    )
    .unwrap();
    assert!(report.valid, "{}", report.to_text());
    for name in [
        "mask",
        "vdim_ref",
        "vdim_offset",
        "vdim_grid",
        "meso_height",
    ] {
        assert!(r.array(name, 0).is_some(), "no {name} array");
    }
}

#[test]
fn the_same_command_twice_gives_identical_bytes() {
    let dir = tempfile::tempdir().unwrap();
    let run = |name: &str| {
        let out = dir.path().join(name);
        // indirect light and push-pull too: every random and parallel path
        let o = fbtf(&[
            "synth",
            "eponge",
            "-o",
            out.to_str().unwrap(),
            "--size",
            "16",
            "--indirect",
            "2",
            "--push-pull",
            "--seed",
            "7",
        ]);
        assert!(o.status.success(), "{}", text(&o));
        out
    };
    let (a, b) = (run("a"), run("b"));
    let read = |p: &Path| std::fs::read(p).unwrap();
    assert!(read(&a.join("eponge.fbtf")) == read(&b.join("eponge.fbtf")));
    for f in ["height.png", "height.exr", "README.txt"] {
        assert!(read(&a.join(f)) == read(&b.join(f)), "{f} differs");
    }
    let mut names: Vec<_> = std::fs::read_dir(a.join("classic"))
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    names.sort();
    assert_eq!(names.len(), 81 * 81);
    for name in names.iter().step_by(97) {
        let (x, y) = (
            read(&a.join("classic").join(name)),
            read(&b.join("classic").join(name)),
        );
        assert!(x == y, "{} differs", name.to_string_lossy());
    }
    // another seed changes the material
    let out = dir.path().join("c");
    let o = fbtf(&[
        "synth",
        "eponge",
        "-o",
        out.to_str().unwrap(),
        "--size",
        "16",
        "--indirect",
        "2",
        "--push-pull",
        "--seed",
        "8",
        "--vdim-grid",
        "none",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(read(&out.join("height.png")) != read(&a.join("height.png")));
}

#[test]
fn the_classic_folder_and_height_map_convert_back() {
    // Our own importer reads the Bonn-style folder (UBO2003 names) with the 16-bit height map and
    // the scale its sidecar gives.
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("t");
    let o = fbtf(&[
        "synth",
        "tricot",
        "-o",
        out.to_str().unwrap(),
        "--size",
        "16",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let height: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("height.json")).unwrap()).unwrap();
    let scale = height["png_scale"].as_f64().unwrap().to_string();
    let conv = out.join("converted.fbtf");
    let o = fbtf(&[
        "convert",
        out.join("classic").to_str().unwrap(),
        "--height",
        out.join("height.png").to_str().unwrap(),
        "--height-scale",
        &scale,
        "-o",
        conv.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let r = fbtf::Reader::open(&conv).unwrap();
    r.verify_data().unwrap();
    assert_eq!((r.meta().views.len(), r.meta().lights.len()), (81, 81));
    assert_eq!(r.meta().reference.width, 16);
    // its parallax grows towards grazing views like the ground truth's
    let truth = fbtf::Reader::open(out.join("tricot.fbtf")).unwrap();
    let grazing = r
        .meta()
        .views
        .directions
        .iter()
        .position(|d| d.theta == 75.0)
        .unwrap() as u64;
    let mean = |r: &fbtf::Reader<_>| {
        let off = r.read_vdim_offset(grazing, 0).unwrap();
        off.iter().map(|d| f64::from(d.abs())).sum::<f64>() / off.len() as f64
    };
    let (a, b) = (mean(&r), mean(&truth));
    assert!(
        a > 0.5 * b && a < 2.0 * b,
        "mean |offset| at 75°: converted {a}, truth {b}"
    );
}
