//! Buffer-split independence: a source that serves every read one byte at a time gives the same
//! results as one slice.
#![no_main]

use fbtf::{Limits, ReadAt, ReadOptions, Reader};
use libfuzzer_sys::fuzz_target;

struct OneByte(Vec<u8>);

impl ReadAt for OneByte {
    fn size(&self) -> u64 {
        self.0.len() as u64
    }
    fn read_exact_at(&self, offset: u64, buf: &mut [u8]) -> std::io::Result<()> {
        for (k, b) in buf.iter_mut().enumerate() {
            let at = usize::try_from(offset).ok().and_then(|o| o.checked_add(k));
            *b = *at.and_then(|a| self.0.get(a)).ok_or(std::io::ErrorKind::UnexpectedEof)?;
        }
        Ok(())
    }
}

fn summary<S: ReadAt>(r: Result<Reader<S>, fbtf::Error>) -> Vec<String> {
    match r {
        Err(e) => vec![e.to_string()],
        Ok(r) => {
            let mut out = vec![format!("{:?}", r.header())];
            for (id, a) in r.arrays() {
                out.push(a.spec.label());
                out.push(format!("{:?}", r.read_array(id).map_err(|e| e.to_string())));
            }
            out.push(format!("{:?}", r.verify_data().map_err(|e| e.to_string())));
            out
        }
    }
}

fuzz_target!(|data: &[u8]| {
    let opts = ReadOptions::default().with_limits(Limits::tight());
    let a = summary(Reader::from_source(data.to_vec(), opts));
    let b = summary(Reader::from_source(OneByte(data.to_vec()), opts));
    assert_eq!(a, b);
});
