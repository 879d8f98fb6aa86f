//! End-to-end tests of `fbtf validate`: exit codes, text and JSON reports, deep checks.

use std::path::{Path, PathBuf};

mod common;
use common::fbtf;

fn conformance(name: &str) -> String {
    let p: PathBuf = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../fixtures/conformance")
        .join(name);
    p.to_str().unwrap().to_string()
}

#[test]
fn exit_codes() {
    let valid = conformance("valid-small.fbtf");
    let invalid = conformance("FB5007-tile-checksum.fbtf");
    let warning = conformance("FB6005-vdim-into-hidden.fbtf");
    assert_eq!(fbtf(&["validate", &valid]).status.code(), Some(0));
    // A tile checksum is only checked when tiles are decoded: reflectance needs --deep.
    assert_eq!(fbtf(&["validate", &invalid]).status.code(), Some(0));
    assert_eq!(
        fbtf(&["validate", "--deep", &invalid]).status.code(),
        Some(1)
    );
    assert_eq!(
        fbtf(&["validate", &valid, "--deep", &invalid])
            .status
            .code(),
        Some(1)
    );
    assert_eq!(fbtf(&["validate", &warning]).status.code(), Some(0));
    assert_eq!(
        fbtf(&["validate", "--warnings-as-errors", &warning])
            .status
            .code(),
        Some(1)
    );
    assert_eq!(
        fbtf(&["validate", "/nonexistent.fbtf"]).status.code(),
        Some(3)
    );
    // an unreadable file outranks the findings of the others
    assert_eq!(
        fbtf(&["validate", "--deep", &invalid, "/nonexistent.fbtf"])
            .status
            .code(),
        Some(3)
    );
    assert_eq!(fbtf(&["validate"]).status.code(), Some(2));
    assert_eq!(
        fbtf(&["validate", "--format", "yaml", &valid])
            .status
            .code(),
        Some(2)
    );
}

#[test]
fn json_report_follows_the_schema() {
    let files = [
        conformance("valid-small.fbtf"),
        conformance("FB2008-section-checksum.fbtf"),
    ];
    let o = fbtf(&[
        "validate", "--deep", "--format", "json", &files[0], &files[1],
    ]);
    assert_eq!(o.status.code(), Some(1));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["spec"], "fbtf-1.0");
    assert_eq!(v["deep"], true);
    assert_eq!(v["files"].as_array().unwrap().len(), 2);
    assert_eq!(v["files"][0]["valid"], true);
    let bad = &v["files"][1];
    assert_eq!(bad["valid"], false);
    assert_eq!(bad["counts"]["error"], 1);
    assert_eq!(bad["findings"][0]["code"], "FB2008");
    assert_eq!(bad["findings"][0]["severity"], "error");
    assert!(
        bad["findings"][0]["location"]
            .as_str()
            .unwrap()
            .contains("META")
    );
    // Only the keys the schema allows.
    let schema: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(
            Path::new(env!("CARGO_MANIFEST_DIR")).join("../../spec/validate-report.schema.json"),
        )
        .unwrap(),
    )
    .unwrap();
    let allowed: Vec<&str> = schema["properties"]
        .as_object()
        .unwrap()
        .keys()
        .map(|k| k.as_str())
        .collect();
    for k in v.as_object().unwrap().keys() {
        assert!(allowed.contains(&k.as_str()), "key {k} not in the schema");
    }
    let file_keys: Vec<&str> = schema["properties"]["files"]["items"]["properties"]
        .as_object()
        .unwrap()
        .keys()
        .map(|k| k.as_str())
        .collect();
    for k in bad.as_object().unwrap().keys() {
        assert!(
            file_keys.contains(&k.as_str()),
            "file key {k} not in the schema"
        );
    }
}

#[test]
fn all_findings_are_collected_and_capped() {
    let f = conformance("FB2004-sections-overlap.fbtf");
    let o = fbtf(&["validate", &f]);
    let s = String::from_utf8_lossy(&o.stdout);
    assert!(s.matches("FB2004").count() >= 2, "{s}");
    let o = fbtf(&["validate", "--max-findings", "1", "--format", "json", &f]);
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["files"][0]["findings"].as_array().unwrap().len(), 1);
    assert_eq!(v["files"][0]["truncated"], true);
}
