//! Mutation campaign: thousands of deterministic mutants of the valid fixtures. Every reader and
//! validator call returns `Ok` or a clean error, quickly, without allocating more than the limits
//! allow; every single-bit flip is reported by a deep validation.

use std::time::{Duration, Instant};

use fbtf::format::TileEntry;
use fbtf::{Limits, ReadOptions, Reader};
use fbtf_testkit::fixtures::{Model, valid_small};
use fbtf_validate::{Options, validate_source};
use peak_alloc::PeakAlloc;

#[global_allocator]
static PEAK: PeakAlloc = PeakAlloc;

fn bases() -> Vec<(String, Vec<u8>)> {
    let mut out = vec![
        ("valid-small".to_string(), valid_small()),
        (
            "test-vector".to_string(),
            fbtf_testkit::test_vector::build(),
        ),
    ];
    for c in fbtf_testkit::conformance::all() {
        if c.code.is_none() && c.name.starts_with("valid-") && c.name != "valid-small.fbtf" {
            out.push((c.name.clone(), c.bytes));
        }
    }
    out
}

struct Rng(u64);
impl Rng {
    fn next(&mut self, m: u64) -> u64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        self.0 % m.max(1)
    }
}

fn mutants(file: &[u8], rng: &mut Rng) -> Vec<(String, Vec<u8>)> {
    let mut out = Vec::new();
    let n = file.len() as u64;
    for _ in 0..300 {
        let (byte, bit) = (rng.next(n) as usize, rng.next(8));
        let mut f = file.to_vec();
        f[byte] ^= 1 << bit;
        out.push((format!("flip {byte}.{bit}"), f));
    }
    for _ in 0..40 {
        let at = rng.next(n) as usize;
        out.push((format!("truncate {at}"), file[..at].to_vec()));
        let mut f = file.to_vec();
        f.insert(at, rng.next(256) as u8);
        out.push((format!("insert {at}"), f));
    }
    let huge = [u64::MAX, u64::MAX - 7, 1 << 62, 1 << 40, n + 1, 0];
    // Every 8-aligned u64 set to a huge value (checksums then disagree).
    for at in (0..file.len().saturating_sub(8)).step_by(8) {
        let mut f = file.to_vec();
        f[at..at + 8].copy_from_slice(&huge[rng.next(huge.len() as u64) as usize].to_le_bytes());
        out.push((format!("u64 at {at}"), f));
    }
    // The same with every checksum recomputed, so the reader must catch them by structure.
    let m = Model::parse(file);
    for k in 0..m.sections.len() {
        for h in huge {
            out.push((
                format!("section {k} offset {h}"),
                m.assemble_with(|e| e[k].offset = h),
            ));
            out.push((
                format!("section {k} length {h}"),
                m.assemble_with(|e| e[k].length = h),
            ));
        }
        let j = rng.next(m.sections.len() as u64) as usize;
        out.push((
            format!("swap offsets {k} {j}"),
            m.assemble_with(|e| {
                let o = e[k].offset;
                e[k].offset = e[j].offset;
                e[j].offset = o;
            }),
        ));
    }
    let tidx = m.sections.iter().filter(|s| &s.kind == b"TIDX").count();
    for t in 0..tidx {
        let k = m
            .sections
            .iter()
            .enumerate()
            .filter(|(_, s)| &s.kind == b"TIDX")
            .nth(t)
            .map(|(k, _)| k)
            .unwrap_or(0);
        let tiles = m.sections[k].bytes.len() / 32;
        for lin in 0..tiles.min(4) {
            let e = m.tile(t, lin);
            for h in huge {
                for field in 0..3 {
                    let mut mm = m.clone();
                    let mut e2 = e;
                    match field {
                        0 => e2.offset = h,
                        1 => e2.stored_length = h,
                        _ => e2.raw_length = h,
                    }
                    mm.set_tile(t, lin, e2);
                    out.push((format!("tile {t}/{lin} field {field} = {h}"), mm.assemble()));
                }
            }
            let other = m.tile(t, (lin + 1) % tiles);
            let mut mm = m.clone();
            mm.set_tile(
                t,
                lin,
                TileEntry {
                    offset: other.offset,
                    ..e
                },
            );
            out.push((format!("tile {t}/{lin} offset swapped"), mm.assemble()));
        }
    }
    // Metadata sizes set to huge values, consistent checksums.
    let meta = m.meta();
    let arrays = meta["arrays"].as_array().map_or(0, |a| a.len());
    for a in 0..arrays {
        let rank = meta["arrays"][a]["shape"].as_array().map_or(0, |s| s.len());
        for axis in 0..rank {
            for h in [1u64 << 24, 1 << 32, u64::MAX] {
                for key in ["shape", "chunk_shape"] {
                    let mut mm = m.clone();
                    let mut v = meta.clone();
                    v["arrays"][a][key][axis] = h.into();
                    mm.set_meta(&v);
                    out.push((format!("array {a} {key}[{axis}] = {h}"), mm.assemble()));
                }
            }
        }
        let mut mm = m.clone();
        let mut v = meta.clone();
        v["arrays"][a]["tile_index"] = u64::MAX.into();
        mm.set_meta(&v);
        out.push((format!("array {a} tile_index max"), mm.assemble()));
    }
    for key in ["reference", "flat"] {
        let mut mm = m.clone();
        let mut v = meta.clone();
        v[key]["width"] = (1u64 << 40).into();
        mm.set_meta(&v);
        out.push((format!("{key} width 2^40"), mm.assemble()));
    }
    out
}

fn exercise(bytes: &[u8]) {
    let tight = Limits::tight();
    let opts = ReadOptions::default().with_limits(tight);
    if let Ok(r) = Reader::from_source(bytes.to_vec(), opts) {
        let ids: Vec<_> = r.arrays().map(|(id, _)| id).collect();
        for id in ids {
            let _ = r.read_array(id);
        }
        let _ = r.read_image(0, 0, 0);
        let _ = r.read_abrdf(0, 0, 0);
        let _ = r.verify_data();
    }
    let v = Options {
        deep: true,
        max_findings: 200,
        limits: tight,
    };
    validate_source(bytes.to_vec(), "mutant", &v).expect("the validator reports on any bytes");
}

#[test]
fn mutants_fail_cleanly_within_bounds() {
    let mut rng = Rng(0x9E37_79B9_7F4A_7C15);
    let mut total = 0;
    let budget = Limits::tight().max_alloc_bytes as usize * 4;
    for (name, base) in bases() {
        for (what, m) in mutants(&base, &mut rng) {
            let before = PEAK.current_usage();
            PEAK.reset_peak_usage();
            let t = Instant::now();
            exercise(&m);
            let took = t.elapsed();
            let peak = PEAK.peak_usage().saturating_sub(before);
            assert!(
                took < Duration::from_secs(2),
                "{name}: {what} took {took:?}"
            );
            assert!(peak < budget, "{name}: {what} allocated {peak} bytes");
            total += 1;
        }
    }
    assert!(total > 3000, "only {total} mutants");
}

#[test]
fn every_single_bit_flip_is_reported_by_deep_validation() {
    let opts = Options {
        deep: true,
        ..Options::default()
    };
    for (name, base) in bases().into_iter().take(2) {
        assert!(validate_source(base.clone(), &name, &opts).unwrap().valid);
        for byte in 0..base.len() {
            for bit in 0..8 {
                let mut f = base.clone();
                f[byte] ^= 1 << bit;
                let r = validate_source(f, &name, &opts).unwrap();
                assert!(
                    !r.valid,
                    "{name}: flip of bit {bit} of byte {byte} not reported"
                );
            }
        }
    }
}
