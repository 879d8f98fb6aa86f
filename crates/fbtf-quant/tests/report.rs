//! The error report, at a reduced sample count.

use fbtf_quant::{ReportOptions, report, to_text};

#[test]
fn small_report() {
    let opts = ReportOptions {
        samples: 30_000,
        colour_stride: 4099,
        hard_case_jitter: 1,
        ..ReportOptions::default()
    };
    let r = report(&opts);
    assert_eq!(r.normals.len(), 6);
    assert_eq!(r.colours.len(), 2);
    for n in &r.normals {
        assert!(n.max_deg > 0.3 && n.max_deg < 0.6, "{n:?}");
        assert!(n.max_found_deg >= n.max_deg);
        if let Some(b) = n.bound_deg {
            assert!(
                n.max_found_deg <= b + 1e-6 && n.hard_max_deg <= b + 1e-6,
                "{n:?}"
            );
        }
        if n.nearest_by_design {
            assert_eq!(n.not_nearest_fraction, 0.0, "{n:?}");
        }
    }
    let rep = &r.colours[0];
    assert_eq!((rep.rule, rep.white_decodes_to), ("rep", [255; 3]));
    assert_eq!(r.colours[1].white_decodes_to, [248; 3]);
    let json = serde_json::to_value(&r).expect("serializes");
    assert_eq!(json["normals"][0]["scheme"], "cube17");
    let text = to_text(&r);
    for id in ["cube17", "oct17", "sf17", "precise", "fast", "rep", "shl3"] {
        assert!(text.contains(id), "{id} missing from\n{text}");
    }
    // Deterministic for a seed.
    let again = report(&opts);
    assert_eq!(again.normals[4].max_deg, r.normals[4].max_deg);
}
