//! End-to-end tests of the `fbtf` command: the README's main job, `info` in text and JSON, exit
//! codes on refused files.

use std::path::{Path, PathBuf};

mod common;
use common::{fbtf, text};

fn fixtures() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fixtures")
}

#[test]
fn demo_writes_a_readable_material() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("demo");
    let o = fbtf(&["demo", "--size", "16", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", text(&o));
    let s = String::from_utf8_lossy(&o.stdout);
    assert!(s.contains("views        81 (ubo2003-81)"), "{s}");
    assert!(s.contains("reflectance@0"), "{s}");
    assert!(s.contains("validation: valid"), "{s}");
    // The classic images rebuilt through the VDIM are close to the rendered ones: the ΔE76 of
    // the ground truth's own rebuild (bilinear resampling of the knit) is 7.6 at 16², 3.9 at
    // the default 40².
    let mean: f64 = s
        .split("mean ΔE76 = ")
        .nth(1)
        .and_then(|r| r.split(',').next())
        .and_then(|x| x.trim().parse().ok())
        .unwrap_or_else(|| panic!("no mean error in {s}"));
    assert!(mean > 0.5 && mean < 10.0, "mean ΔE76 {mean}");

    let file = out.join("demo.fbtf");
    let r = fbtf::Reader::open(&file).unwrap();
    r.verify_data().unwrap();
    assert_eq!(r.meta().material.name, "tricot");
    let report = fbtf_validate::validate_path(
        &file,
        &fbtf_validate::Options {
            deep: true,
            ..Default::default()
        },
    )
    .unwrap();
    assert!(report.valid, "{}", report.to_text());
    let views = &r.meta().views.directions;
    assert_eq!(views.len(), 81);
    // Parallax is there: offsets are zero at the zenith and grow towards grazing views.
    let zenith = r.read_vdim_offset(0, 0).unwrap();
    assert!(zenith.iter().all(|&d| d == 0.0));
    let mean_offset = |theta: f64| {
        let (mut sum, mut count) = (0.0f64, 0);
        for (v, d) in views.iter().enumerate() {
            if d.theta == theta {
                let off = r.read_vdim_offset(v as u64, 0).unwrap();
                sum += off
                    .chunks(2)
                    .map(|o| f64::from(o[0]).hypot(f64::from(o[1])))
                    .sum::<f64>();
                count += off.len() / 2;
            }
        }
        sum / count as f64
    };
    let (m15, m45, m75) = (mean_offset(15.0), mean_offset(45.0), mean_offset(75.0));
    assert!(
        0.0 < m15 && m15 < m45 && m45 < m75 && m75 > 0.005,
        "mean |offset| at 15°, 45°, 75°: {m15} {m45} {m75}"
    );
    // Masks: everything visible from the zenith, some texels hidden at 75°.
    assert!(r.read_mask(0, 0).unwrap().iter().all(|&m| m == 1));
    let grazing = views.iter().position(|d| d.theta == 75.0).unwrap();
    assert!(r.read_mask(grazing as u64, 0).unwrap().contains(&0));
    // The outputs the demo names are there.
    let classic = std::fs::read_dir(out.join("classic")).unwrap().count();
    assert_eq!(classic, 81 * 81);
    let preview = image::open(out.join("preview.png")).unwrap();
    assert!(preview.width() > 4 * 16 && preview.height() > 16);

    let o = fbtf(&["info", "--json", file.to_str().unwrap()]);
    assert!(o.status.success(), "{}", text(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["views"]["count"], 81);
    assert_eq!(v["flat"]["width"], 16);
    assert_eq!(v["arrays"][0]["name"], "reflectance");
    assert!(v["ratio"].as_f64().unwrap() > 1.0);
    assert_eq!(v["provenance"]["tool"], "fbtf");
}

#[test]
fn info_describes_fixtures_and_reports_notices() {
    let f = fixtures().join("conformance/valid-newer-minor.fbtf");
    let o = fbtf(&["info", f.to_str().unwrap()]);
    assert!(o.status.success(), "{}", text(&o));
    let s = text(&o);
    assert!(s.contains("fbtf 1.7"), "{s}");
    assert!(s.contains("FB1007"), "{s}");
    assert!(s.contains("skipped      future_layer@0"), "{s}");
}

#[test]
fn info_refuses_invalid_files_with_exit_1() {
    let bad = fixtures().join("conformance/FB1002-future-major.fbtf");
    let good = fixtures().join("conformance/valid-small.fbtf");
    let o = fbtf(&["info", good.to_str().unwrap(), bad.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    let s = text(&o);
    assert!(
        s.contains("unsupported: major version '2'") && s.contains("[FB1002]"),
        "{s}"
    );
    assert!(
        s.contains("material     fixture"),
        "the valid file is still described: {s}"
    );

    let o = fbtf(&["info", "--json", bad.to_str().unwrap()]);
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["code"], "FB1002");
}

#[test]
fn usage_errors_exit_2_and_help_has_examples() {
    let o = fbtf(&["info"]);
    assert_eq!(o.status.code(), Some(2));
    for cmd in [&["--help"][..], &["info", "--help"], &["demo", "--help"]] {
        let o = fbtf(cmd);
        assert!(o.status.success());
        assert!(
            String::from_utf8_lossy(&o.stdout).contains("Examples:"),
            "{cmd:?}"
        );
    }
    let o = fbtf(&["info", "/nonexistent/x.fbtf"]);
    assert_eq!(o.status.code(), Some(3), "I/O: {}", text(&o));
    assert!(
        text(&o).contains("opening /nonexistent/x.fbtf"),
        "{}",
        text(&o)
    );
}

/// Every command that reads a `.fbtf`, with `FILE` where the file goes and `OUT` for an output
/// path (a folder that does not exist yet).
const READERS: &[&[&str]] = &[
    &["info", "FILE"],
    &["info", "--json", "FILE"],
    &["validate", "FILE"],
    &["render", "FILE", "-o", "OUT", "--cpu"],
    &["analyze", "coherence", "FILE"],
    &["analyze", "reconstruction", "FILE", "--classic", "FILE"],
    &["analyze", "abrdf", "FILE", "--texel", "0,0", "-o", "OUT"],
    &["analyze", "storage", "FILE"],
    &["analyze", "ao", "FILE", "-o", "OUT"],
    &["analyze", "vdim-sampling", "FILE", "--views", "4"],
    &["export", "FILE", "-o", "OUT"],
    &["compress", "FILE", "-o", "OUT"],
    &["analyze", "rate-distortion", "FILE", "--classic", "FILE"],
];

fn run_with(cmd: &[&str], file: &str, out: &str) -> std::process::Output {
    let args: Vec<&str> = cmd
        .iter()
        .map(|a| match *a {
            "FILE" => file,
            "OUT" => out,
            a => a,
        })
        .collect();
    fbtf(&args)
}

#[test]
fn one_exit_code_table_for_every_command() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out").join("x.png");
    let out = out.to_str().unwrap();
    let checksum = fixtures().join("conformance/FB2008-section-checksum.fbtf");
    // a valid file cut short: its header's file_length no longer matches
    let valid = std::fs::read(fixtures().join("conformance/valid-small.fbtf")).unwrap();
    let truncated = dir.path().join("truncated.fbtf");
    std::fs::write(&truncated, &valid[..valid.len() / 2]).unwrap();
    let missing = dir.path().join("missing.fbtf");
    for cmd in READERS {
        // a file that breaks the spec: 1, with its code
        for (file, code) in [(&checksum, "FB2008"), (&truncated, "FB1004")] {
            let o = run_with(cmd, file.to_str().unwrap(), out);
            assert_eq!(o.status.code(), Some(1), "{cmd:?} {file:?}: {}", text(&o));
            assert!(text(&o).contains(code), "{cmd:?} {file:?}: {}", text(&o));
        }
        // a missing file: 3, naming it
        let o = run_with(cmd, missing.to_str().unwrap(), out);
        assert_eq!(o.status.code(), Some(3), "{cmd:?}: {}", text(&o));
        assert!(text(&o).contains("missing.fbtf"), "{cmd:?}: {}", text(&o));
        // a bad flag: 2
        let mut bad = cmd.to_vec();
        bad.push("--no-such-flag");
        let o = run_with(&bad, checksum.to_str().unwrap(), out);
        assert_eq!(o.status.code(), Some(2), "{bad:?}: {}", text(&o));
    }
    assert!(!dir.path().join("out").exists(), "nothing written");
    // the table is in the help
    let o = fbtf(&["--help"]);
    let help = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success());
    for line in [
        "Exit codes",
        "0  success",
        "1  a .fbtf input was refused",
        "2  usage",
        "3  I/O",
    ] {
        assert!(help.contains(line), "{line}: {help}");
    }
    // --version succeeds
    assert_eq!(fbtf(&["--version"]).status.code(), Some(0));
}

#[test]
fn a_reader_that_stops_early_ends_the_command_quietly() {
    // 200 files' JSON (about 370 kB) is more than a pipe holds: the command is still writing when
    // the reader goes away after one byte, as `fbtf info --json ... | head -c 1` does.
    use std::io::Read;
    let f = fixtures().join("conformance/valid-small.fbtf");
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_fbtf"))
        .arg("info")
        .arg("--json")
        .args(std::iter::repeat_n(&f, 200))
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("run fbtf");
    let mut first = [0u8; 1];
    child.stdout.take().unwrap().read_exact(&mut first).unwrap();
    let o = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(&first, b"[");
    assert_eq!(o.status.code(), Some(0), "{err}");
    assert!(!err.contains("panicked"), "{err}");
}
