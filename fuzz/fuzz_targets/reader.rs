//! The reader on raw bytes under tight limits: open, read every array, verify every tile.
#![no_main]

use fbtf::{Limits, ReadOptions, Reader};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let opts = ReadOptions::default().with_limits(Limits::tight());
    if let Ok(r) = Reader::from_source(data.to_vec(), opts) {
        let ids: Vec<_> = r.arrays().map(|(id, _)| id).collect();
        for id in ids {
            let _ = r.read_array(id);
            let _ = r.read_tile(id, &vec![0; r.info(id).grid.rank()]);
        }
        let _ = r.read_image(0, 0, 0);
        let _ = r.read_abrdf(0, 0, 0);
        let _ = r.read_mask(0, 0);
        // factorized files (spec §9.11) decode through the factors
        let _ = r.factors(0);
        let _ = r.read_image_linear(0, 0, 0);
        let _ = r.verify_data();
    }
});
