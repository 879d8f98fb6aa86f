//! Print the annotated dump of the spec's test vector (Appendix C of spec/fbtf-1.md).
//!
//! `cargo run -p fbtf-testkit --example test_vector > /tmp/tv.txt` — the spec embeds this output between
//! its `test-vector` markers; the test `spec_test_vector` checks they agree.

fn main() {
    print!(
        "{}",
        fbtf_testkit::test_vector::dump(&fbtf_testkit::test_vector::build())
    );
}
