//! Whole-process read timings for the container benchmark, to pair with `/usr/bin/time -v` or
//! any tool that alternates two commands:
//!
//! ```text
//! read_bench limit BLOB.zst RAW_BYTES   # std::fs::read + one single-threaded zstd decompression
//! read_bench tiled FILE.fbtf THREADS    # open + decode every reflectance tile (streamed)
//! read_bench array FILE.fbtf THREADS    # open + the whole reflectance array in one buffer
//! ```
//!
//! The files are those `cargo bench -p fbtf --bench container` leaves in `target/fbtf-bench/`.

use std::sync::atomic::{AtomicU64, Ordering};

fn main() {
    let a: Vec<String> = std::env::args().collect();
    let usage = "usage: read_bench limit BLOB RAW_BYTES | tiled FILE THREADS | array FILE THREADS";
    if a.len() != 4 {
        eprintln!("{usage}");
        std::process::exit(2);
    }
    match a[1].as_str() {
        "limit" => {
            let raw: usize = a[3].parse().expect("RAW_BYTES");
            let stored = std::fs::read(&a[2]).expect("blob");
            let mut out = vec![0u8; raw];
            let n = zstd::bulk::Decompressor::new()
                .and_then(|mut d| d.decompress_to_buffer(&stored, &mut out))
                .expect("decompress");
            assert_eq!(n, raw);
            println!("{}", out[raw / 2]);
        }
        mode @ ("tiled" | "array") => {
            let threads: usize = a[3].parse().expect("THREADS");
            rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build_global()
                .expect("pool");
            let r = fbtf::Reader::open(&a[2]).expect("open");
            let id = r.array("reflectance", 0).expect("reflectance");
            if mode == "tiled" {
                let sum = AtomicU64::new(0);
                r.for_each_tile(id, |_, t| {
                    sum.fetch_add(t[t.len() / 2] as u64, Ordering::Relaxed);
                })
                .expect("read");
                println!("{}", sum.load(Ordering::Relaxed));
            } else {
                let v = r.read_array(id).expect("read");
                println!("{}", v[v.len() / 2]);
            }
        }
        _ => {
            eprintln!("{usage}");
            std::process::exit(2);
        }
    }
}
