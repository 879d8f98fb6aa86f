//! Image and mesh readers of the importer on arbitrary bytes: Radiance HDR (with ATRIUM's
//! resolution line), any image format, and OBJ meshes. Never a panic, never an allocation sized
//! from an unchecked header.
#![no_main]

use fbtf_classic::{hdr, image_io};
use fbtf_convert::meso;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let _ = hdr::decode(data, 1 << 16);
    if data.len() < 1 << 16 {
        let _ = image_io::decode(data);
    }
    let _ = meso::parse_obj(data);
});
