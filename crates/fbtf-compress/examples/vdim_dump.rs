//! Dumps `vdim_offset@0` as raw little-endian f32 `[V, H, W, 2]` (for experiments).
fn main() -> Result<(), Box<dyn std::error::Error>> {
    let a: Vec<String> = std::env::args().collect();
    let r = fbtf::Reader::open(&a[1])?;
    let mut out = Vec::new();
    for v in 0..r.meta().views.len() as u64 {
        for x in r.read_vdim_offset(v, 0)? {
            out.extend_from_slice(&x.to_le_bytes());
        }
    }
    std::fs::write(&a[2], out)?;
    Ok(())
}
