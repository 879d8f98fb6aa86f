//! End-to-end tests of the factorized codec (spec §9.11): `convert --compress` → `export` → ΔE,
//! `compress` in both spaces, `analyze rate-distortion`, and a 1.0 reader's refusal.

mod common;
use common::{fbtf, s, text};

fn analyze_mean(file: &std::path::Path, classic: &std::path::Path) -> f64 {
    let o = fbtf(&[
        "analyze",
        "reconstruction",
        s(file),
        "--classic",
        s(classic),
        "--json",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    v["samples"]["mean"].as_f64().unwrap()
}

#[test]
fn convert_compress_export_and_the_error_of_the_rebuilt_images() {
    let dir = tempfile::tempdir().unwrap();
    let t = dir.path().join("t");
    let o = fbtf(&[
        "synth",
        "tricot",
        "-o",
        s(&t),
        "--size",
        "24",
        "--vdim-grid",
        "none",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let classic = t.join("classic");
    let lossless = dir.path().join("lossless.fbtf");
    let o = fbtf(&[
        "convert",
        s(&classic),
        "--height",
        s(&t.join("height.exr")),
        "-o",
        s(&lossless),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let small = dir.path().join("small.fbtf");
    let o = fbtf(&[
        "convert",
        s(&classic),
        "--height",
        s(&t.join("height.exr")),
        "-o",
        s(&small),
        "--compress",
        "16",
        "--json",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let rep = &v["compress"];
    assert_eq!(rep["components"], serde_json::json!([16, 4, 4]), "{v}");
    let (big, out) = (
        std::fs::metadata(&lossless).unwrap().len(),
        std::fs::metadata(&small).unwrap().len(),
    );
    assert_eq!(rep["output_bytes"].as_u64(), Some(out));
    assert!(out * 4 < big, "compressed {out} bytes, lossless {big}");
    // no temporary file is left beside the output
    let left: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with(".fbtf-lossless-"))
        .collect();
    assert!(left.is_empty(), "{left:?}");
    let o = fbtf(&["validate", "--deep", s(&small)]);
    assert!(o.status.success(), "{}", text(&o));

    // Export rebuilds classic images from the factors; their error against the rendered images
    // is the lossless conversion's plus the codec's.
    let exported = dir.path().join("exported");
    let o = fbtf(&["export", s(&small), "-o", s(&exported)]);
    assert!(o.status.success(), "{}", text(&o));
    let e_lossless = analyze_mean(&lossless, &classic);
    let e_small = analyze_mean(&small, &classic);
    let e_exported = {
        // the exported images against the rendered ones, through a flat-relief conversion
        let o = fbtf(&[
            "analyze",
            "reconstruction",
            s(&small),
            "--classic",
            s(&exported),
            "--json",
        ]);
        assert!(o.status.success(), "{}", text(&o));
        let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        v["samples"]["mean"].as_f64().unwrap()
    };
    assert!(
        e_small >= e_lossless - 0.5 && e_small < e_lossless + 4.0,
        "ΔE76 lossless {e_lossless}, compressed {e_small}"
    );
    // The exported images are the decoded file's rebuild, 8-bit rounded.
    assert!(e_exported < 0.5, "exported vs decoded: {e_exported}");
}

#[test]
fn compress_in_both_spaces_and_a_1_0_reader() {
    let dir = tempfile::tempdir().unwrap();
    let t = dir.path().join("t");
    let o = fbtf(&[
        "synth",
        "bouton",
        "-o",
        s(&t),
        "--size",
        "16",
        "--vdim-grid",
        "none",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let input = t.join("bouton.fbtf");
    for space in ["flat", "classic"] {
        let out = dir.path().join(format!("{space}.fbtf"));
        let o = fbtf(&[
            "compress",
            s(&input),
            "-o",
            s(&out),
            "--components",
            "8",
            "--space",
            space,
            "--json",
        ]);
        assert!(o.status.success(), "{space}: {}", text(&o));
        let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        let e = v["delta_e_vs_input"]["mean"].as_f64().unwrap();
        assert!(e > 0.0 && e < 20.0, "{space}: ΔE76 {e}");
        let r = fbtf::Reader::open(&out).unwrap();
        assert!(r.is_factorized(0));
        // bouton's studs cast shadows: in flat space they are stored as factor_visibility
        // (--shadows auto, minor version 4); classic space has none (minor version 1)
        let shadows = space == "flat";
        assert_eq!(r.array("factor_visibility", 0).is_some(), shadows);
        assert_eq!(r.header().minor_version, if shadows { 4 } else { 1 });
        assert_eq!(v["visibility_bytes"].as_u64().unwrap() > 0, shadows, "{v}");
        if space == "classic" {
            // the identity VDIM of classic space
            assert_eq!(r.meta().flat, r.meta().reference);
            assert!(r.array("mask", 0).is_none());
        }
        let e = fbtf::Reader::open_with(&out, fbtf::ReadOptions::default().with_reader_minor(0))
            .unwrap_err();
        assert_eq!(e.code(), Some("FB4004"));
    }
    // --shadows on in classic space is refused by name; off writes a 1.1 file in flat space.
    let o = fbtf(&[
        "compress",
        s(&input),
        "-o",
        s(&dir.path().join("x.fbtf")),
        "--space",
        "classic",
        "--shadows",
        "on",
    ]);
    assert!(!o.status.success() && text(&o).contains("--shadows on with --space classic"));
    let off = dir.path().join("off.fbtf");
    let o = fbtf(&[
        "compress",
        s(&input),
        "-o",
        s(&off),
        "--components",
        "8",
        "--shadows",
        "off",
        "--json",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let r = fbtf::Reader::open(&off).unwrap();
    assert!(r.array("factor_visibility", 0).is_none() && r.header().minor_version == 1);
    // --max-error: the fewest components within the bound, or nothing written.
    let me = dir.path().join("max-error.fbtf");
    let o = fbtf(&[
        "compress",
        s(&input),
        "-o",
        s(&me),
        "--components",
        "8",
        "--max-error",
        "0.01",
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(
        text(&o).contains("not reached with 8 components"),
        "{}",
        text(&o)
    );
    assert!(!me.exists());
    let o = fbtf(&[
        "compress",
        s(&input),
        "-o",
        s(&me),
        "--components",
        "8",
        "--max-error",
        "30",
        "--json",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let mean = v["delta_e_vs_input"]["mean"].as_f64().unwrap();
    assert!(mean <= 30.0, "{v}");
    let k = v["components"][0].as_u64().unwrap();
    assert!((1..=8).contains(&k), "{v}");
    assert!(fbtf::Reader::open(&me).unwrap().is_factorized(0));
    let left: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with(".fbtf-max-error-"))
        .collect();
    assert!(left.is_empty(), "{left:?}");

    // A component count of 0 is refused, and nothing is written.
    let bad = dir.path().join("bad.fbtf");
    let o = fbtf(&["compress", s(&input), "-o", s(&bad), "--components", "0"]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(!bad.exists());

    let o = fbtf(&[
        "analyze",
        "rate-distortion",
        s(&input),
        "--components",
        "2,8",
        "--json",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let points = v["points"].as_array().unwrap();
    assert_eq!(points.len(), 4);
    // flat space casts its offsets from the heightfield; both spaces write the renderer's layers
    for p in points {
        let want = if p["space"] == "flat" {
            "cast"
        } else {
            "stored"
        };
        assert_eq!(p["vdim"], want, "{v}");
        assert_eq!(p["render_layers_only"], true, "{v}");
    }
    // more components: more bytes, less error (each space)
    for pair in points.chunks(2) {
        assert!(pair[1]["bytes"].as_u64() > pair[0]["bytes"].as_u64(), "{v}");
        assert!(pair[1]["mean"].as_f64() < pair[0]["mean"].as_f64(), "{v}");
    }

    // The local-PCA family against the global one, in the same run.
    let o = fbtf(&[
        "analyze",
        "rate-distortion",
        s(&input),
        "--family",
        "global,local-pca",
        "--clusters",
        "2",
        "--space",
        "flat",
        "--components",
        "2,8",
        // like for like: local PCA stores the offsets and keeps every layer
        "--vdim",
        "stored",
        "--all-layers",
        "--json",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let points = v["points"].as_array().unwrap();
    let family: Vec<&str> = points
        .iter()
        .map(|p| p["family"].as_str().unwrap())
        .collect();
    assert_eq!(
        family,
        ["global", "global", "local-pca", "local-pca"],
        "{v}"
    );
    assert!(points[2]["clusters"].as_u64() == Some(2), "{v}");
    let u = |p: &serde_json::Value, k: &str| p[k].as_u64().unwrap();
    for p in &points[2..] {
        // the same VDIM and masks as the global family's files; the rest within what the two
        // families' arrays add besides their stored tiles (alignment padding of each tile,
        // tile indexes, descriptors: at most 256 bytes per tile and a few hundred)
        assert_eq!(u(p, "vdim_bytes"), u(&points[0], "vdim_bytes"), "{v}");
        assert_eq!(u(p, "mask_bytes"), u(&points[0], "mask_bytes"), "{v}");
        let rest = |q: &serde_json::Value| u(q, "bytes") as i64 - u(q, "factor_bytes") as i64;
        assert!((rest(p) - rest(&points[0])).abs() < 4096, "{v}");
        let e = p["mean"].as_f64().unwrap();
        assert!(e > 0.0 && e < 30.0, "{v}");
    }
    assert!(
        u(&points[3], "factor_bytes") > u(&points[2], "factor_bytes"),
        "{v}"
    );
    let o = fbtf(&[
        "analyze",
        "rate-distortion",
        s(&input),
        "--family",
        "per-texel",
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
}

/// `--vdim cast` (spec §9.12, annex VC): the offsets are left out, every reader casts them from
/// `meso_height`, and the file rebuilds the same classic images as the one storing them.
#[test]
fn vdim_cast_leaves_the_offsets_out_and_rebuilds_the_same_images() {
    let dir = tempfile::tempdir().unwrap();
    let t = dir.path().join("t");
    let o = fbtf(&[
        "synth",
        "tricot",
        "-o",
        s(&t),
        "--size",
        "16",
        "--vdim-grid",
        "none",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let input = t.join("tricot.fbtf");
    let compress = |out: &std::path::Path, extra: &[&str]| {
        // without factor_visibility (minor version 4), so that the cast's own version shows
        let mut a = vec![
            "compress",
            s(&input),
            "-o",
            s(out),
            "--components",
            "4",
            "--shadows",
            "off",
        ];
        a.extend_from_slice(extra);
        fbtf(&a)
    };
    let stored = dir.path().join("stored.fbtf");
    let o = compress(&stored, &["--no-check"]);
    assert!(o.status.success(), "{}", text(&o));
    let cast = dir.path().join("cast.fbtf");
    let o = compress(&cast, &["--vdim", "cast", "--json"]);
    assert!(o.status.success(), "{}", text(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let c = &v["vdim_cast"][0];
    // synth traces 1 ray per texel through the heightfield's mesh: the cast finds both
    assert_eq!(c["rays"], 1, "{v}");
    assert_eq!(c["flat_map"], "meso_uv", "{v}");
    assert!(
        c["max_difference"].as_f64().unwrap() <= 1.0 / 32.0 + 1e-6,
        "{v}"
    );
    assert_eq!(c["beyond_half_step"], 0, "{v}");
    assert!(std::fs::metadata(&cast).unwrap().len() < std::fs::metadata(&stored).unwrap().len());
    let o = fbtf(&["validate", "--deep", s(&cast)]);
    assert!(o.status.success(), "{}", text(&o));

    let rc = fbtf::Reader::open(&cast).unwrap();
    let rs = fbtf::Reader::open(&stored).unwrap();
    assert_eq!(rc.header().minor_version, 2);
    assert!(rc.array("vdim_offset", 0).is_none() && rc.array("vdim_cast", 0).is_some());
    assert!(rc.has_vdim_offsets(0));
    let fw = rc.meta().flat.width as f32;
    for view in 0..rc.meta().views.len() as u64 {
        let a = rc.read_vdim_offset(view, 0).unwrap();
        let b = rs.read_vdim_offset(view, 0).unwrap();
        for (x, y) in a.iter().zip(&b) {
            // half a grid step, plus the f16 rounding of the stored offsets
            assert!(
                (x - y).abs() * fw <= 1.0 / 32.0 + 2e-3,
                "view {view}: {x} vs {y}"
            );
        }
    }
    // the same rebuilt classic images, near enough
    let classic = t.join("classic");
    let (ec, es) = (
        analyze_mean(&cast, &classic),
        analyze_mean(&stored, &classic),
    );
    assert!((ec - es).abs() < 0.02, "cast {ec} vs stored {es}");
    // the work a cast may ask for is bounded by the reader's limits (FB9001)
    let mut limits = fbtf::Limits::default();
    limits.max_cast_rays = 255; // a 16 × 16 grid with 1 ray per texel is 256
    let tight =
        fbtf::Reader::open_with(&cast, fbtf::ReadOptions::default().with_limits(limits)).unwrap();
    let e = tight.read_vdim_offset(1, 0).unwrap_err();
    assert_eq!(e.code(), Some("FB9001"), "{e}");
    assert!(e.to_string().contains("max_cast_rays"), "{e}");
    // a 1.1 reader refuses the layer by name
    let e = fbtf::Reader::open_with(&cast, fbtf::ReadOptions::default().with_reader_minor(1))
        .unwrap_err();
    assert_eq!(e.code(), Some("FB4004"), "{e}");

    // nothing to cast from: refused, nothing written
    let bare = dir.path().join("bare.fbtf");
    let o = compress(&bare, &["--no-check", "--render-layers-only"]);
    assert!(o.status.success(), "{}", text(&o));
    let out = dir.path().join("bare-cast.fbtf");
    let o = fbtf(&[
        "compress",
        s(&bare),
        "-o",
        s(&out),
        "--components",
        "4",
        "--vdim",
        "cast",
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(text(&o).contains("meso_height"), "{}", text(&o));
    assert!(!out.exists());
    let o = compress(&out, &["--vdim", "cast", "--space", "classic"]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
}

/// `--vdim cast` on a mesh that folds over (`isba`, no heightfield): the offsets are cast from
/// the tile mesh (`vdim_cast_mesh`, minor version 3), which a 1.2 reader refuses; `vdim_grid`
/// is left out unless `--keep-vdim-grid`.
#[test]
fn vdim_cast_mesh_casts_a_folding_mesh_and_vdim_grid_is_left_out() {
    let dir = tempfile::tempdir().unwrap();
    let t = dir.path().join("t");
    let o = fbtf(&["synth", "isba", "-o", s(&t), "--size", "16"]);
    assert!(o.status.success(), "{}", text(&o));
    let input = t.join("isba.fbtf");
    let ri = fbtf::Reader::open(&input).unwrap();
    assert!(ri.array("meso_height", 0).is_none() && ri.array("meso_triangles", 0).is_some());
    assert!(
        ri.array("vdim_grid", 0).is_some(),
        "synth writes a view grid"
    );
    let compress = |out: &std::path::Path, extra: &[&str]| {
        // without factor_visibility (minor version 4), so that the cast's own version shows
        let mut a = vec![
            "compress",
            s(&input),
            "-o",
            s(out),
            "--components",
            "4",
            "--shadows",
            "off",
        ];
        a.extend_from_slice(extra);
        fbtf(&a)
    };
    let stored = dir.path().join("stored.fbtf");
    let o = compress(&stored, &["--no-check"]);
    assert!(o.status.success(), "{}", text(&o));
    let kept = dir.path().join("kept.fbtf");
    let o = compress(&kept, &["--no-check", "--keep-vdim-grid"]);
    assert!(o.status.success(), "{}", text(&o));
    let (rs, rk) = (
        fbtf::Reader::open(&stored).unwrap(),
        fbtf::Reader::open(&kept).unwrap(),
    );
    assert!(rs.array("vdim_grid", 0).is_none());
    assert!(rk.array("vdim_grid", 0).is_some());

    let cast = dir.path().join("cast.fbtf");
    let o = compress(&cast, &["--vdim", "cast", "--render-layers-only", "--json"]);
    assert!(o.status.success(), "{}", text(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let c = &v["vdim_cast"][0];
    assert_eq!(c["surface"], "mesh", "{v}");
    assert_eq!(c["flat_map"], "meso_uv", "{v}");
    assert_eq!(c["rays"], 1, "{v}");
    assert!(
        c["mean_difference"].as_f64().unwrap() < 0.05,
        "the mesh cast reproduces the stored offsets: {v}"
    );
    let o = fbtf(&["validate", "--deep", s(&cast)]);
    assert!(o.status.success(), "{}", text(&o));
    let rc = fbtf::Reader::open(&cast).unwrap();
    assert_eq!(rc.header().minor_version, 3);
    assert!(rc.array("vdim_offset", 0).is_none() && rc.array("vdim_cast_mesh", 0).is_some());
    assert!(rc.vdim_cast_is_mesh(0) && rc.has_vdim_offsets(0));
    // the cast needs the mesh, which --render-layers-only keeps; the geometry images go
    for name in ["meso_vertices", "meso_uv", "meso_triangles"] {
        assert!(rc.array(name, 0).is_some(), "{name}");
    }
    assert!(rc.array("geom_position", 0).is_none());
    let fw = rc.meta().flat.width as f32;
    let mut beyond = 0;
    for view in 0..rc.meta().views.len() as u64 {
        let a = rc.read_vdim_offset(view, 0).unwrap();
        let b = rs.read_vdim_offset(view, 0).unwrap();
        for (x, y) in a.iter().zip(&b) {
            if (x - y).abs() * fw > 1.0 / 32.0 + 2e-3 {
                beyond += 1;
            }
        }
    }
    // rays that graze a fold's edge may hit another sheet (annex VC.2.1): a handful at most
    assert!(beyond <= 16, "{beyond} components beyond half a grid step");
    let classic = t.join("classic");
    let (ec, es) = (
        analyze_mean(&cast, &classic),
        analyze_mean(&stored, &classic),
    );
    assert!((ec - es).abs() < 0.05, "cast {ec} vs stored {es}");
    // a 1.2 reader does not know the layer, which is critical: FB4004
    let e = fbtf::Reader::open_with(&cast, fbtf::ReadOptions::default().with_reader_minor(2))
        .unwrap_err();
    assert_eq!(e.code(), Some("FB4004"), "{e}");
}
