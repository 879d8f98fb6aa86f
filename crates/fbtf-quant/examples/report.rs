//! Prints the error report: `cargo run --release -p fbtf-quant --example report [SAMPLES] [--json]`.

fn main() {
    let mut opts = fbtf_quant::ReportOptions::default();
    let mut json = false;
    for a in std::env::args().skip(1) {
        if a == "--json" {
            json = true;
        } else if let Ok(n) = a.parse() {
            opts.samples = n;
        }
    }
    let r = fbtf_quant::report(&opts);
    if json {
        println!("{}", serde_json::to_string_pretty(&r).unwrap_or_default());
    } else {
        print!("{}", fbtf_quant::to_text(&r));
    }
}
