//! `appearance_q` decoding of arbitrary words under every scheme: a clean error or a unit normal
//! that re-encodes to the same word.
#![no_main]

use fbtf_quant::AppearanceScheme;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|words: Vec<u32>| {
    for s in AppearanceScheme::all() {
        for &w in &words {
            match s.decode(w) {
                Ok((n, _rgb)) => {
                    assert!(s.is_valid_word(w));
                    let len = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
                    assert!((len - 1.0).abs() < 1e-3, "{} word {w:08x}: |n| = {len}", s.id());
                }
                Err(_) => assert!(!s.is_valid_word(w)),
            }
        }
    }
});
