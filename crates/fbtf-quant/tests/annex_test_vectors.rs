//! Annex AQ.8 of the spec: every cell of the test-vector table is recomputed — the word the
//! reference encoder writes, its bytes, its fields, and the decoded values, the normal written as
//! AQ.8 says (the reference decoder's binary32 output, rounded to 7 decimals, ties to even).

use fbtf_quant::{AppearanceScheme, unpack};

fn annex() -> String {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../spec/annex-appearance-q.md"
    );
    std::fs::read_to_string(path).expect("spec/annex-appearance-q.md")
}

/// `(0.3, −0.5, 0.81)` → the numbers (the annex writes U+2212 for minus).
fn numbers(cell: &str) -> Vec<f64> {
    cell.replace('−', "-")
        .split(|c: char| !(c.is_ascii_digit() || c == '.' || c == '-'))
        .filter(|s| !s.is_empty())
        .map(|s| s.parse().expect("a number"))
        .collect()
}

fn backticked(cell: &str) -> &str {
    cell.trim().trim_matches('`')
}

#[test]
fn annex_test_vectors() {
    let text = annex();
    let a = text.find("## AQ.8").expect("AQ.8");
    let b = text[a..].find("\n## ").expect("end of AQ.8") + a;
    let rows: Vec<Vec<&str>> = text[a..b]
        .lines()
        .filter(|l| l.starts_with("| `"))
        .map(|l| l.split('|').map(str::trim).collect())
        .collect();
    assert_eq!(rows.len(), 5, "AQ.8 has five rows");
    for cells in rows {
        let scheme = AppearanceScheme::from_id(backticked(cells[1])).expect("a scheme id");
        // Input: a normal and an 8-bit colour.
        let input = numbers(cells[2]);
        let normal = [input[0] as f32, input[1] as f32, input[2] as f32];
        let colour = [input[3] as u8, input[4] as u8, input[5] as u8];
        let word = scheme.encode_rgb8(normal, colour).expect("encodes");
        let want_word = u32::from_str_radix(backticked(cells[3]).trim_start_matches("0x"), 16)
            .expect("a hex word");
        assert_eq!(word, want_word, "{}: word", cells[1]);
        let bytes: Vec<String> = word
            .to_le_bytes()
            .iter()
            .map(|b| format!("{b:02x}"))
            .collect();
        assert_eq!(bytes.join(" "), backticked(cells[4]), "{}: bytes", cells[1]);
        // Fields: N (and for cube17 its header, i, j), then the colour levels.
        let (n, _) = unpack(word);
        let field = cells[5];
        let want_n = u32::from_str_radix(
            backticked(field.split(' ').next().unwrap()).trim_start_matches("0x"),
            16,
        )
        .expect("a hex code");
        assert_eq!(n, want_n, "{}: N", cells[1]);
        if let Some(open) = field.find('(') {
            let hij = numbers(&field[open..]);
            assert_eq!(
                hij,
                vec![(n >> 12) as f64, ((n >> 6) & 63) as f64, (n & 63) as f64]
            );
        }
        let levels = numbers(cells[6]);
        assert_eq!(
            levels,
            vec![
                (word & 31) as f64,
                ((word >> 27) & 31) as f64,
                ((word >> 16) & 31) as f64
            ],
            "{}: R G B",
            cells[1]
        );
        // Decoded: the binary32 normal written with 7 decimals, and the 8-bit colour.
        let (dn, dc) = scheme.decode(word).expect("a used code");
        let shown = format!(
            "({:.7}, {:.7}, {:.7}), ({}, {}, {})",
            dn[0], dn[1], dn[2], dc[0], dc[1], dc[2]
        )
        .replace('-', "−");
        assert_eq!(shown, cells[7], "{}: decoded", cells[1]);
    }
}
