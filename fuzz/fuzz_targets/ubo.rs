//! The UBO2014 `.btf` reader on arbitrary bytes (seeded from `fixtures/ubo/`): headers under
//! tight limits, then an image, a view and an ABRDF when the file opens. Never a panic, never an
//! allocation sized from an unchecked field.
#![no_main]

use std::path::Path;

use fbtf_classic::ubo::UboBtf;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(b) = UboBtf::from_source(
        Box::new(data.to_vec()),
        Path::new("fuzz.btf"),
        fbtf::Limits::tight(),
    ) else {
        return;
    };
    let _ = b.read_image(0, 0);
    let _ = b.read_view(b.info.views.len() - 1);
    let _ = b.read_abrdf(b.info.width - 1, 0);
    let _ = b.read_image(b.info.views.len(), 0);
});
