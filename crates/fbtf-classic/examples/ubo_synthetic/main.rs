//! Writes the synthetic Bonn-sized DFMF the UBO benchmarks read (docs/ubo2014.md, "Measured"):
//!
//! ```text
//! cargo run --release -p fbtf-classic --example ubo_synthetic -- OUT.btf [SIDE [COMPONENTS]]
//! ```
//!
//! 151 views × 151 lights (the UBO dome), `SIDE²` texels (400 by default), `COMPONENTS` half-float
//! components per channel (32 by default), colour model 11; the same bytes on every run.

mod synthetic;

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let usage = "usage: ubo_synthetic OUT.btf [SIDE [COMPONENTS]]";
    let Some(out) = args.first() else {
        eprintln!("{usage}");
        std::process::exit(2);
    };
    let num = |i: usize, default: usize| match args.get(i) {
        None => default,
        Some(s) => s.parse().unwrap_or_else(|_| {
            eprintln!("{s:?} is not a count; {usage}");
            std::process::exit(2)
        }),
    };
    let (side, k) = (num(1, 400), num(2, 32));
    if let Err(e) = synthetic::write(std::path::Path::new(out), side, k) {
        eprintln!("{out}: {e}");
        std::process::exit(1);
    }
    let bytes = std::fs::metadata(out).map_or(0, |m| m.len());
    println!("{out}: {bytes} bytes, 151 × 151 directions, {side}² texels, {k} components");
}
