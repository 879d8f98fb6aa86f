//! The PLY reader of the streaming quantizer on arbitrary bytes, both directions.
#![no_main]

use fbtf_quant::{DecodeOptions, InvalidPolicy, Options, decode_ply, quantize_ply};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let mut out = Vec::new();
    let opts = Options { buffer_vertices: 7, invalid: InvalidPolicy::Replace, ..Options::default() };
    let _ = quantize_ply(data, &mut out, &opts);
    let mut back = Vec::new();
    let dopts = DecodeOptions { buffer_vertices: 5, ..DecodeOptions::default() };
    let _ = decode_ply(data, &mut back, &dopts);
});
