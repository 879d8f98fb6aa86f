//! End-to-end tests of `fbtf render`: PNGs through the CPU reference and the GPU, the two agreeing,
//! and refused arguments. The GPU test is `#[ignore]`d (listed as skipped without
//! `--run-ignored`); the full suite and CI (Mesa's lavapipe) run it, and there a missing adapter
//! fails.

use std::path::Path;

use fbtf_testkit::synthetic::{SyntheticOptions, synthetic};

mod common;
use common::{fbtf, text};

/// `(width, height, RGB bytes)`.
fn read_png(p: &Path) -> (u32, u32, Vec<u8>) {
    let (w, h, px) = fbtf_gpu::read_png(p).unwrap();
    let rgb = px
        .iter()
        .flat_map(|x| x.to_le_bytes()[..3].to_vec())
        .collect();
    (w, h, rgb)
}

fn material(dir: &Path, opts: &SyntheticOptions) -> String {
    let p = dir.join("m.fbtf");
    std::fs::write(&p, synthetic(opts).unwrap()).unwrap();
    p.to_str().unwrap().to_string()
}

#[test]
fn cpu_renders_planes_and_spheres_in_both_modes() {
    let dir = tempfile::tempdir().unwrap();
    let file = material(dir.path(), &SyntheticOptions::default());
    for (shape, mode) in [("plane", "phong"), ("sphere", "btf"), ("sphere", "phong")] {
        let out = dir.path().join(format!("{shape}-{mode}.png"));
        let o = fbtf(&[
            "render",
            &file,
            "-o",
            out.to_str().unwrap(),
            "--shape",
            shape,
            "--mode",
            mode,
            "--size",
            "80x60",
            "--view",
            "40,30",
            "--light",
            "35,200",
            "--cpu",
        ]);
        assert!(o.status.success(), "{}", text(&o));
        assert!(text(&o).contains("CPU reference"), "{}", text(&o));
        let (w, h, px) = read_png(&out);
        assert_eq!((w, h, px.len()), (80, 60, 80 * 60 * 3));
        let distinct: std::collections::HashSet<&[u8]> = px.chunks(3).collect();
        assert!(
            distinct.len() > 40,
            "{shape} {mode}: {} colours",
            distinct.len()
        );
        if shape == "sphere" {
            assert_eq!(&px[..3], &[30, 30, 30], "background in the corner");
        }
    }
    // Only the PNGs and the material: no temporary files left behind.
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 4);
}

#[test]
#[ignore = "needs a GPU adapter (CI: lavapipe)"]
fn gpu_render_matches_the_cpu_reference() {
    let dir = tempfile::tempdir().unwrap();
    let file = material(dir.path(), &SyntheticOptions::default());
    let args = |out: &Path| {
        vec![
            "render".to_string(),
            file.clone(),
            "-o".into(),
            out.to_str().unwrap().into(),
            "--shape".into(),
            "sphere".into(),
            "--mode".into(),
            "btf".into(),
            "--size".into(),
            "64x64".into(),
            "--view".into(),
            "20,45".into(),
            "--light".into(),
            "50,300".into(),
        ]
    };
    let gpu_out = dir.path().join("gpu.png");
    let a = args(&gpu_out);
    let o = fbtf(&a.iter().map(String::as_str).collect::<Vec<_>>());
    assert!(
        o.status.success(),
        "this test needs a GPU adapter (CI: Mesa's lavapipe): {}",
        text(&o)
    );
    let cpu_out = dir.path().join("cpu.png");
    let mut c = args(&cpu_out);
    c.push("--cpu".into());
    let o = fbtf(&c.iter().map(String::as_str).collect::<Vec<_>>());
    assert!(o.status.success(), "{}", text(&o));
    let (_, _, g) = read_png(&gpu_out);
    let (_, _, cp) = read_png(&cpu_out);
    let off = g
        .iter()
        .zip(&cp)
        .filter(|(a, b)| a.abs_diff(**b) > 1)
        .count();
    assert!(
        off * 200 <= g.len(),
        "{off} channel values differ by more than 1"
    );
}

#[test]
fn phong_without_appearance_words_says_it_estimates_them() {
    let dir = tempfile::tempdir().unwrap();
    let file = material(
        dir.path(),
        &SyntheticOptions {
            scheme: None,
            grid: None,
            ..Default::default()
        },
    );
    let out = dir.path().join("p.png");
    let o = fbtf(&[
        "render",
        &file,
        "-o",
        out.to_str().unwrap(),
        "--size",
        "32x32",
        "--mode",
        "phong",
        "--cpu",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("no appearance_q layer"), "{}", text(&o));
    assert!(out.exists());
}

#[test]
fn bad_arguments_are_refused_without_writing() {
    let dir = tempfile::tempdir().unwrap();
    let file = material(dir.path(), &SyntheticOptions::default());
    let out = dir.path().join("never.png");
    let o = out.to_str().unwrap();
    for bad in [
        vec!["--view", "95,0"],
        vec!["--light", "10"],
        vec!["--size", "0x10"],
        vec!["--shape", "cube"],
        vec!["--level", "7"],
    ] {
        let mut a = vec!["render", file.as_str(), "-o", o, "--cpu"];
        a.extend(bad.iter());
        let r = fbtf(&a);
        assert_eq!(r.status.code(), Some(2), "{bad:?}: {}", text(&r));
        assert!(!out.exists(), "{bad:?}");
    }
    let r = fbtf(&["render", "/nonexistent.fbtf", "-o", o, "--cpu"]);
    assert_eq!(r.status.code(), Some(3), "I/O error: {}", text(&r));
}
