//! Copies a file with its level-0 `vdim_offset` replaced by the offsets cast from its heightfield
//! ([`fbtf::vdim_cast`], stored as `f32`), so that the cast's rebuild error can be measured with
//! the tools that read any file (`fbtf analyze reconstruction`). Prints the stored bytes a file
//! that cast its offsets at load would leave out.
//!
//! `cargo run --release -p fbtf --example vdim_cast_rewrite -- IN.fbtf OUT.fbtf [RAYS]`

use fbtf::inspect::Inspect as _;
use fbtf::vdim_cast::{CastGrid, CastSurface, cast_map, cast_offsets};
use fbtf::{Reader, Writer, WriterOptions, layers};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let (Some(input), Some(output)) = (args.get(1), args.get(2)) else {
        return Err("usage: vdim_cast_rewrite IN.fbtf OUT.fbtf [RAYS]".into());
    };
    let rays: u32 = args.get(3).map_or(Ok(1), |s| s.parse())?;
    let r = Reader::open(input)?;
    let hf = r.read_height(0)?.ok_or("the file has no meso_height")?;
    let mesh = r.read_mesh()?;
    let uv = mesh
        .as_ref()
        .filter(|m| m.uv.len() == (hf.width + 1) * (hf.height + 1))
        .map(|m| m.uv.as_slice());
    let surface = CastSurface::new(&hf, uv)?;
    let grid = CastGrid::for_level(r.meta(), 0, rays);
    let zenith = cast_map(&surface, fbtf::Direction::new(0.0, 0.0), &grid)?;
    let mut w = Writer::create_with(output, r.meta().clone(), WriterOptions::default())?;
    let (mut off_bytes, mut ref_bytes, mut geom_bytes) = (0u64, 0u64, 0u64);
    for (id, a) in r.arrays() {
        match (a.spec.name.as_str(), a.spec.level) {
            (layers::VDIM_OFFSET, 0) => {
                off_bytes += a.stored_bytes;
                let mut all = Vec::new();
                for dir in &r.meta().views.directions {
                    all.extend(cast_offsets(&surface, *dir, &zenith, &grid)?);
                }
                let mut spec = a.spec.clone();
                spec.dtype = fbtf::DType::F32;
                let nid = w.add_array(spec)?;
                let bytes: Vec<u8> = all.iter().flat_map(|x| x.to_le_bytes()).collect();
                w.write_array(nid, &bytes)?;
            }
            (name, _) => {
                if name == layers::VDIM_REF && a.spec.level == 0 {
                    ref_bytes += a.stored_bytes;
                }
                if name.starts_with("geom_") {
                    geom_bytes += a.stored_bytes;
                }
                w.copy_array(&r, id)?;
            }
        }
    }
    for k in 0..r.skipped_arrays().len() {
        w.copy_skipped_array(&r, k)?;
    }
    w.finish()?;
    let total = std::fs::metadata(input)?.len();
    let mib = |b: u64| b as f64 / (1024.0 * 1024.0);
    println!("| quantity | bytes | MiB |");
    println!("|---|---|---|");
    println!("| input file | {total} | {:.3} |", mib(total));
    println!(
        "| stored vdim_offset (level 0) | {off_bytes} | {:.3} |",
        mib(off_bytes)
    );
    println!(
        "| stored vdim_ref (level 0) | {ref_bytes} | {:.3} |",
        mib(ref_bytes)
    );
    println!(
        "| input without vdim_offset | {} | {:.3} |",
        total - off_bytes,
        mib(total - off_bytes)
    );
    println!(
        "| input without vdim_offset and vdim_ref | {} | {:.3} |",
        total - off_bytes - ref_bytes,
        mib(total - off_bytes - ref_bytes)
    );
    println!(
        "| input without vdim_offset and geometry images (the mesostructure kept for the cast) | {} | {:.3} |",
        total - off_bytes - geom_bytes,
        mib(total - off_bytes - geom_bytes)
    );
    Ok(())
}
