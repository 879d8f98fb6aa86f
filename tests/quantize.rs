//! End-to-end tests of `fbtf quantize`: PLY round trip, malformed input, the report.

use std::path::Path;

mod common;
use common::fbtf;

/// A binary little-endian PLY of `n` points with float normals and float colours.
fn ply(n: usize) -> Vec<u8> {
    let mut out = format!(
        "ply\nformat binary_little_endian 1.0\nelement vertex {n}\nproperty float x\nproperty float y\nproperty float z\n\
         property float nx\nproperty float ny\nproperty float nz\nproperty float red\nproperty float green\nproperty float blue\nend_header\n"
    )
    .into_bytes();
    for k in 0..n {
        let t = k as f32 * 0.37;
        let nrm = [t.cos() * 0.6, t.sin() * 0.6, 0.8];
        let vals = [
            k as f32,
            0.5,
            -1.0,
            nrm[0],
            nrm[1],
            nrm[2],
            (k % 7) as f32 / 6.0,
            0.25,
            1.0,
        ];
        for v in vals {
            out.extend_from_slice(&v.to_le_bytes());
        }
    }
    out
}

fn path(d: &Path, name: &str) -> String {
    d.join(name).to_str().unwrap().to_string()
}

#[test]
fn quantize_and_decode_round_trip() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("in.ply"), ply(1000)).unwrap();
    let (inp, q, back) = (
        path(dir.path(), "in.ply"),
        path(dir.path(), "q.ply"),
        path(dir.path(), "back.ply"),
    );
    let o = fbtf(&["quantize", "--json", &inp, &q]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let stats: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(stats["vertices"], 1000);
    assert_eq!(stats["scheme"], "cube17-rgb555-rep");
    let qbytes = std::fs::read(&q).unwrap();
    let header = String::from_utf8_lossy(&qbytes[..400]);
    assert!(header.contains("property uint appearance"), "{header}");
    assert!(
        header.contains("comment fbtf-appearance-scheme cube17-rgb555-rep"),
        "{header}"
    );
    let o = fbtf(&["quantize", "--decode", &q, &back]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // Decoded normals are within the scheme's 0.5° of the originals.
    let b = std::fs::read(&back).unwrap();
    let text = String::from_utf8_lossy(&b);
    let start = text.find("end_header\n").unwrap() + "end_header\n".len();
    let hdr = &text[..start];
    assert!(
        hdr.contains("property float nx") && hdr.contains("property uchar red"),
        "{hdr}"
    );
    // x y z nx ny nz (floats) then red green blue (uchar): 27 bytes per vertex.
    let rec = &b[start..];
    assert_eq!(rec.len(), 1000 * 27);
    for k in (0..1000).step_by(97) {
        let f = |i: usize| {
            f32::from_le_bytes(rec[k * 27 + 4 * i..k * 27 + 4 * i + 4].try_into().unwrap())
        };
        let t = k as f32 * 0.37;
        let want = [t.cos() * 0.6, t.sin() * 0.6, 0.8];
        let dot: f32 = (0..3).map(|i| f(3 + i) * want[i]).sum();
        let angle = dot.clamp(-1.0, 1.0).acos().to_degrees();
        assert!(angle < 0.58, "vertex {k}: {angle}°");
        assert_eq!(f(0), k as f32, "positions are kept");
        assert_eq!(
            rec[k * 27 + 26],
            255,
            "blue 1.0 decodes to 255 with bit replication"
        );
    }
}

#[test]
fn malformed_ply_is_a_clean_error() {
    let dir = tempfile::tempdir().unwrap();
    let mut bad = ply(10);
    bad.truncate(bad.len() - 5);
    std::fs::write(dir.path().join("bad.ply"), &bad).unwrap();
    let o = fbtf(&[
        "quantize",
        &path(dir.path(), "bad.ply"),
        &path(dir.path(), "out.ply"),
    ]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("bad.ply"), "{err}");
    assert!(
        !dir.path().join("out.ply").exists(),
        "no partial output under the final name"
    );
    std::fs::write(
        dir.path().join("text.ply"),
        b"ply\nformat ascii 1.0\nend_header\n",
    )
    .unwrap();
    let o = fbtf(&[
        "quantize",
        &path(dir.path(), "text.ply"),
        &path(dir.path(), "out.ply"),
    ]);
    assert_eq!(o.status.code(), Some(2));
}

#[test]
fn report_lists_every_scheme() {
    let o = fbtf(&["quantize", "--report", "--samples", "20000", "--json"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s = String::from_utf8_lossy(&o.stdout);
    for id in ["cube17", "oct17", "sf17"] {
        assert!(s.contains(id), "{id} missing from the report");
    }
    let _: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
}
