//! Streams PLY through the quantizer (stdin to stdout), or writes a synthetic input PLY.
//!
//! `ply_stream gen N` writes N random vertices (float x y z, nx ny nz, uchar red green blue);
//! `ply_stream quantize [SCHEME_ID]` and `ply_stream decode` convert stdin to stdout and print
//! the statistics on stderr.

use std::io::{self, BufWriter, Write};

use fbtf_quant::rng::SplitMix64;
use fbtf_quant::{AppearanceScheme, DecodeOptions, Options, decode_ply, quantize_ply};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let stdin = io::stdin().lock();
    let stdout = io::stdout().lock();
    match args.first().map(String::as_str) {
        Some("gen") => {
            let n: u64 = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(1000);
            let mut w = BufWriter::new(stdout);
            write!(
                w,
                "ply\nformat binary_little_endian 1.0\nelement vertex {n}\n\
                 property float x\nproperty float y\nproperty float z\n\
                 property float nx\nproperty float ny\nproperty float nz\n\
                 property uchar red\nproperty uchar green\nproperty uchar blue\nend_header\n"
            )?;
            let mut r = SplitMix64::new(7);
            for _ in 0..n {
                let p = r.unit_vector();
                let v = r.next_u64();
                for x in [p[0], p[1], p[2], p[0], p[1], p[2]] {
                    w.write_all(&(x as f32).to_le_bytes())?;
                }
                w.write_all(&[v as u8, (v >> 8) as u8, (v >> 16) as u8])?;
            }
            w.flush()?;
        }
        Some("quantize") => {
            let scheme = match args.get(1) {
                Some(id) => AppearanceScheme::from_id(id)?,
                None => AppearanceScheme::default(),
            };
            let opts = Options {
                scheme,
                ..Options::default()
            };
            let st = quantize_ply(stdin, stdout, &opts)?;
            eprintln!("{st:?}");
        }
        Some("decode") => {
            let st = decode_ply(stdin, stdout, &DecodeOptions::default())?;
            eprintln!("{st:?}");
        }
        _ => eprintln!("usage: ply_stream gen N | quantize [SCHEME_ID] | decode"),
    }
    Ok(())
}
