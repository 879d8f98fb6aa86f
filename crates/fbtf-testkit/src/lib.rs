//! Test kit of the fbtf workspace (not published): generators of the committed conformance suite
//! (`fixtures/conformance/`), the spec's Appendix C test vector, and a small procedural Flat-BTF
//! for tests and benchmarks.
//!
//! One command regenerates every committed fixture:
//!
//! ```sh
//! cargo run -p fbtf-testkit --example make_fixtures -- fixtures/conformance
//! ```
//!
//! The generators build fixed, known content; where building it fails, they panic with the reason
//! (a test that uses them fails loudly) rather than return something empty.

#![forbid(unsafe_code)]

pub mod conformance;
pub mod fixtures;
pub mod synthetic;
pub mod test_vector;

/// What the procedural generator of [`synthetic`] can fail with.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// Writing the container.
    #[error(transparent)]
    Format(#[from] fbtf::Error),
    /// Quantizing appearance words.
    #[error(transparent)]
    Quant(#[from] fbtf_quant::Error),
}

/// The golden outputs of a conformance case: `validate --deep` as text and as JSON.
pub fn conformance_outputs(c: &conformance::Case) -> (String, String) {
    let opts = fbtf_validate::Options {
        deep: true,
        ..fbtf_validate::Options::default()
    };
    match fbtf_validate::validate_source(c.bytes.clone(), &c.name, &opts) {
        Ok(r) => {
            let json = serde_json::to_string_pretty(&fbtf_validate::to_json(
                std::slice::from_ref(&r),
                true,
            ))
            .expect("a validation report serializes to JSON")
                + "\n";
            (r.to_text(), json)
        }
        Err(e) => (format!("error: {e}\n"), String::new()),
    }
}
