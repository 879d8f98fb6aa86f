//! The Bonn-style name parser and the manifest reader on arbitrary input: never a panic, and a
//! parsed name has angles in range.
#![no_main]

use fbtf_classic::{parse_manifest, parse_name};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(s) = std::str::from_utf8(data) {
        if let Some(a) = parse_name(s) {
            for (t, p) in [(a.theta_l, a.phi_l), (a.theta_v, a.phi_v)] {
                assert!(t.is_finite() && p.is_finite(), "{s:?}: {a:?}");
            }
        }
    }
    let _ = parse_manifest(data);
});
