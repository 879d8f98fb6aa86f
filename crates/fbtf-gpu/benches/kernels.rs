//! Benchmarks of the kernels and the renderer (placeholder, filled below).
fn main() {}
