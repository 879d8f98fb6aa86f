//! The test vector of spec Appendix C: a tiny complete file, and its annotated dump.

use fbtf::format::*;
use fbtf::{
    ArraySpec, DType, Direction, DirectionSet, Metadata, Provenance, Resolution, Samples, Writer,
    WriterOptions,
};

/// Build the test vector file (deterministic).
pub fn build() -> Vec<u8> {
    let mut samples = Samples::rgb(fbtf::SampleEncoding::U8Srgb);
    samples.channels = vec!["Y".into()];
    let provenance = Provenance {
        tool: "fbtf".into(),
        tool_version: "1.0".into(),
        command: "test_vector".into(),
        sources: vec![],
        created: None,
        source_frame: None,
        extra: Default::default(),
    };
    let meta = Metadata::new(
        "tv",
        Resolution {
            width: 2,
            height: 2,
        },
        Resolution {
            width: 2,
            height: 2,
        },
        DirectionSet::from_list(vec![Direction::new(0.0, 0.0)]),
        DirectionSet::from_list(vec![Direction::new(0.0, 0.0), Direction::new(45.0, 90.0)]),
        samples,
        provenance,
    );
    let opts = WriterOptions::default()
        .with_batch_tiles(1)
        .with_empty_zero_tiles(true)
        .with_allow_missing_tiles(false);
    let build = || -> fbtf::Result<Vec<u8>> {
        let mut w = Writer::in_memory(meta, opts)?;
        let r = w.add_array(
            ArraySpec::new(
                "reflectance",
                0,
                DType::U8,
                &[1, 2, 2, 2, 1],
                &[1, 1, 2, 2, 1],
            )
            .with_codecs(vec![]),
        )?;
        w.write_array(r, &[10, 20, 30, 40, 50, 60, 70, 80])?;
        let m = w.add_array(
            ArraySpec::new("mask", 0, DType::Bit, &[1, 2, 2], &[1, 2, 2]).with_codecs(vec![]),
        )?;
        w.write_array(m, &[1, 1, 1, 0])?;
        w.finish()
    };
    build().expect("the fixed valid content builds")
}

fn hex(b: &[u8]) -> String {
    b.iter()
        .map(|x| format!("{x:02x}"))
        .collect::<Vec<_>>()
        .join(" ")
}

struct Dump {
    lines: Vec<String>,
}

impl Dump {
    fn field(&mut self, at: usize, bytes: &[u8], note: &str) {
        self.lines
            .push(format!("{at:08x}  {:<47}  ; {note}", hex(bytes)));
    }
    fn rows(&mut self, at: usize, bytes: &[u8], note: &str, text: bool) {
        for (k, row) in bytes.chunks(16).enumerate() {
            let n = if text {
                format!("{note} {:?}", String::from_utf8_lossy(row))
            } else {
                note.to_string()
            };
            self.field(at + 16 * k, row, &n);
        }
    }
    fn zeros(&mut self, at: usize, n: usize, note: &str) {
        if n > 0 {
            self.lines.push(format!("{at:08x}  00*{n:<44}  ; {note}"));
        }
    }
}

/// The annotated dump printed in spec Appendix C. Each line is `OFFSET  BYTES  ; note`, with
/// `00*N` for `N` zero bytes.
pub fn dump(file: &[u8]) -> String {
    let mut d = Dump { lines: Vec::new() };
    let u64at = |o: usize| {
        let mut a = [0u8; 8];
        a.copy_from_slice(&file[o..o + 8]);
        u64::from_le_bytes(a)
    };
    d.field(0, &file[0..12], "identifier «FBTF 1»\\r\\n\\x1A\\n");
    d.field(12, &file[12..14], "minor_version = 0");
    d.field(14, &file[14..16], "header_flags = 0");
    let count = u32::from_le_bytes([file[16], file[17], file[18], file[19]]) as usize;
    d.field(16, &file[16..20], &format!("section_count = {count}"));
    d.field(20, &file[20..24], "reserved");
    let idx = u64at(24) as usize;
    d.field(24, &file[24..32], &format!("section_index_offset = {idx}"));
    d.field(32, &file[32..40], &format!("file_length = {}", u64at(32)));
    d.field(
        40,
        &file[40..48],
        "section_index_checksum (XXH3-64 of the index)",
    );
    d.field(48, &file[48..56], "reserved");
    d.field(56, &file[56..64], "header_checksum (XXH3-64 of bytes 0-55)");
    let entries: Vec<SectionEntry> = (0..count)
        .map(|k| SectionEntry::from_bytes(&file[idx + 32 * k..idx + 32 * k + 32]))
        .collect();
    let mut regions: Vec<(usize, usize, usize)> = entries
        .iter()
        .enumerate()
        .map(|(k, e)| (e.offset as usize, e.length as usize, k))
        .collect();
    regions.sort();
    let mut pos = 64;
    let mut tidx_no = 0;
    for (off, len, k) in regions {
        d.zeros(pos, off - pos, "zero padding (gap)");
        let e = &entries[k];
        let name = e.type_name();
        match &e.kind {
            b"DATA" => {
                // Tiles of the test vector: 256-aligned, each followed by zero padding.
                let mut p = off;
                while p < off + len {
                    let end = (p + 256).min(off + len);
                    let data_end = (p..end).rev().find(|&i| file[i] != 0).map_or(p, |i| i + 1);
                    d.rows(p, &file[p..data_end], &format!("DATA: tile at {p}"), false);
                    d.zeros(
                        data_end,
                        end - data_end,
                        "DATA: zero padding to the next tile",
                    );
                    p = end;
                }
            }
            b"TIDX" => {
                for t in 0..len / 32 {
                    let b = off + 32 * t;
                    let te = TileEntry::from_bytes(&file[b..b + 32]);
                    let what = format!("TIDX {tidx_no} (section {k}) tile {t}");
                    d.field(
                        b,
                        &file[b..b + 8],
                        &format!("{what}: offset = {}", te.offset),
                    );
                    d.field(
                        b + 8,
                        &file[b + 8..b + 16],
                        &format!("stored_length = {}", te.stored_length),
                    );
                    d.field(
                        b + 16,
                        &file[b + 16..b + 24],
                        &format!("raw_length = {}", te.raw_length),
                    );
                    d.field(b + 24, &file[b + 24..b + 32], "checksum");
                }
                tidx_no += 1;
            }
            _ => d.rows(off, &file[off..off + len], &format!("{name}:"), true),
        }
        pos = off + len;
    }
    d.zeros(pos, idx - pos, "zero padding (gap)");
    for (k, e) in entries.iter().enumerate() {
        let b = idx + 32 * k;
        d.field(
            b,
            &file[b..b + 8],
            &format!("section {k}: type {}, flags {}", e.type_name(), e.flags),
        );
        d.field(
            b + 8,
            &file[b + 8..b + 16],
            &format!("offset = {}", e.offset),
        );
        d.field(
            b + 16,
            &file[b + 16..b + 24],
            &format!("length = {}", e.length),
        );
        d.field(b + 24, &file[b + 24..b + 32], "checksum");
    }
    d.lines.join("\n") + "\n"
}

/// Parse a dump made by [`dump`] back into bytes; `None` if a line is malformed or offsets are not
/// contiguous.
pub fn parse_dump(text: &str) -> Option<Vec<u8>> {
    let mut out = Vec::new();
    for line in text.lines().filter(|l| !l.trim().is_empty()) {
        let body = line.split(';').next()?;
        let mut parts = body.split_whitespace();
        let off = usize::from_str_radix(parts.next()?, 16).ok()?;
        if off != out.len() {
            return None;
        }
        for p in parts {
            if let Some(n) = p.strip_prefix("00*") {
                out.extend(std::iter::repeat_n(0u8, n.parse().ok()?));
            } else {
                out.push(u8::from_str_radix(p, 16).ok()?);
            }
        }
    }
    Some(out)
}
