//! Placeholder, replaced by the casting benchmark.
fn main() {}
