//! `fbtf info`.

use std::fmt::Write as _;
use std::path::PathBuf;
use std::process::ExitCode;

use fbtf::inspect::Inspect;
use fbtf::{DirectionSet, Reader};
use serde_json::json;

use crate::CliResult;
use crate::exit::{Exit, classify};

/// Arguments of `fbtf info`.
#[derive(clap::Args)]
#[command(
    after_help = "Examples:\n  fbtf info material.fbtf\n  fbtf info --json material.fbtf | jq .arrays\n  fbtf info carpet05_W400xH400_L151xV151.btf\n\nA .btf file (Bonn UBO2014: DFMF, FMF, PVF, BDI) is described by its headers."
)]
pub struct Args {
    /// Files to describe.
    #[arg(required = true)]
    files: Vec<PathBuf>,
    /// Print JSON (one object per file, in an array when several files are given).
    #[arg(long)]
    json: bool,
}

pub fn run(args: Args) -> CliResult {
    let mut docs = Vec::new();
    // the code of the first file that could not be described
    let mut failed: Option<Exit> = None;
    for path in &args.files {
        if crate::btf::is_btf(path) {
            match fbtf_classic::ubo::UboBtf::open(path) {
                Ok(b) if args.json => docs.push(crate::btf::info_json(path, &b)),
                Ok(b) => out!("{}", crate::btf::info_text(path, &b)),
                Err(e) => {
                    failed.get_or_insert(classify(&e));
                    eprintln!("fbtf info: {}: {e}", path.display());
                    if args.json {
                        docs.push(
                            json!({"file": path.display().to_string(), "error": e.to_string()}),
                        );
                    }
                }
            }
            continue;
        }
        match Reader::open(path) {
            Ok(r) => {
                if args.json {
                    docs.push(to_json(path, &r));
                } else {
                    out!("{}", to_text(path, &r));
                }
            }
            Err(e) => {
                failed.get_or_insert(classify(&e));
                eprintln!("fbtf info: {}: {e}", path.display());
                if args.json {
                    docs.push(json!({"file": path.display().to_string(), "error": e.to_string(), "code": e.code()}));
                }
            }
        }
    }
    if args.json {
        let out = if docs.len() == 1 {
            docs.remove(0)
        } else {
            serde_json::Value::Array(docs)
        };
        outln!("{}", serde_json::to_string_pretty(&out)?);
    }
    Ok(failed.unwrap_or(Exit::Success).into())
}

fn human(bytes: u64) -> String {
    let units = ["B", "KiB", "MiB", "GiB", "TiB"];
    let mut v = bytes as f64;
    let mut u = 0;
    while v >= 1024.0 && u + 1 < units.len() {
        v /= 1024.0;
        u += 1;
    }
    if u == 0 {
        format!("{bytes} B")
    } else {
        format!("{v:.1} {}", units[u])
    }
}

fn ratio(raw: u64, stored: u64) -> f64 {
    if stored == 0 {
        0.0
    } else {
        raw as f64 / stored as f64
    }
}

/// θ rings of a direction set: `θ (count)` per ring.
fn rings(set: &DirectionSet) -> String {
    let mut rings: Vec<(f64, usize)> = Vec::new();
    for d in &set.directions {
        match rings.iter_mut().find(|(t, _)| (*t - d.theta).abs() < 1e-9) {
            Some(r) => r.1 += 1,
            None => rings.push((d.theta, 1)),
        }
    }
    rings.sort_by(|a, b| a.0.total_cmp(&b.0));
    rings
        .iter()
        .map(|(t, n)| format!("{t}°×{n}"))
        .collect::<Vec<_>>()
        .join(" ")
}

fn levels<S: fbtf::ReadAt>(r: &Reader<S>) -> Vec<u64> {
    let mut l: Vec<u64> = r.arrays().map(|(_, a)| a.spec.level).collect();
    l.sort();
    l.dedup();
    l
}

fn to_text<S: fbtf::ReadAt>(path: &std::path::Path, r: &Reader<S>) -> String {
    let m = r.meta();
    let mut s = String::new();
    let size = r.header().file_length;
    let _ = writeln!(
        s,
        "{}: fbtf 1.{}, {}",
        path.display(),
        r.header().minor_version,
        human(size)
    );
    let _ = writeln!(s, "  material     {}", m.material.name);
    if let Some(d) = &m.material.description {
        let _ = writeln!(s, "  description  {d}");
    }
    let p = &m.provenance;
    let _ = writeln!(
        s,
        "  written by   {} {}: {}",
        p.tool, p.tool_version, p.command
    );
    if !p.sources.is_empty() {
        let shown: Vec<&str> = p.sources.iter().take(3).map(|x| x.as_str()).collect();
        let more = if p.sources.len() > 3 {
            format!(" (+{} more)", p.sources.len() - 3)
        } else {
            String::new()
        };
        let _ = writeln!(s, "  sources      {}{more}", shown.join(", "));
    }
    let _ = writeln!(
        s,
        "  reference    {} x {} texels",
        m.reference.width, m.reference.height
    );
    let _ = writeln!(
        s,
        "  flat         {} x {} texels, levels {:?}",
        m.flat.width,
        m.flat.height,
        levels(r)
    );
    for (what, set) in [("views", &m.views), ("lights", &m.lights)] {
        let preset = set
            .preset
            .as_deref()
            .map(|p| format!(" ({p})"))
            .unwrap_or_default();
        let _ = writeln!(s, "  {what:<12} {}{preset}: {}", set.len(), rings(set));
    }
    let _ = writeln!(
        s,
        "  samples      {} {} ({:?})",
        m.samples.encoding.name(),
        m.samples.channels.join(""),
        m.samples.color_space
    );
    if let Some(ms) = &m.mesostructure {
        let h = ms
            .max_height
            .map(|h| format!(", max height {h}"))
            .unwrap_or_default();
        let _ = writeln!(s, "  mesostructure units {}{h}", ms.units);
    }
    let _ = writeln!(s, "  arrays:");
    let _ = writeln!(
        s,
        "    {:<18} {:<4} {:<22} {:<18} {:>7} {:>10} {:>10} {:>6}  codecs",
        "name@level", "type", "shape", "chunks", "tiles", "raw", "stored", "ratio"
    );
    let (mut raw, mut stored) = (0u64, 0u64);
    for (_, a) in r.arrays() {
        raw += a.raw_bytes;
        stored += a.stored_bytes;
        let codecs: Vec<String> = a
            .spec
            .codecs
            .iter()
            .map(|c| match c {
                fbtf::Codec::Shuffle => "shuffle".to_string(),
                fbtf::Codec::Zstd { level } => format!("zstd({level})"),
            })
            .collect();
        let tiles = if a.empty_tiles > 0 {
            format!("{}({}e)", a.grid.tile_count(), a.empty_tiles)
        } else {
            a.grid.tile_count().to_string()
        };
        let _ = writeln!(
            s,
            "    {:<18} {:<4} {:<22} {:<18} {:>7} {:>10} {:>10} {:>6.2}  {}",
            a.spec.label(),
            a.spec.dtype.name(),
            format!("{:?}", a.spec.shape),
            format!("{:?}", a.spec.chunk_shape),
            tiles,
            human(a.raw_bytes),
            human(a.stored_bytes),
            ratio(a.raw_bytes, a.stored_bytes),
            if codecs.is_empty() {
                "none".to_string()
            } else {
                codecs.join("+")
            }
        );
    }
    let _ = writeln!(
        s,
        "  total        {} raw in {} stored: {:.2}:1 ({:.2}:1 against the whole file)",
        human(raw),
        human(stored),
        ratio(raw, stored),
        ratio(raw, size)
    );
    for sk in r.skipped_arrays() {
        let _ = writeln!(
            s,
            "  skipped      {}@{}: {}",
            sk.descriptor.name, sk.descriptor.level, sk.reason
        );
    }
    for n in r.notices() {
        let sev = n.severity.name();
        let _ = writeln!(s, "  {sev:<12} {} {}: {}", n.code, n.location, n.message);
    }
    s
}

fn to_json<S: fbtf::ReadAt>(path: &std::path::Path, r: &Reader<S>) -> serde_json::Value {
    let m = r.meta();
    let arrays: Vec<_> = r
        .arrays()
        .map(|(_, a)| {
            json!({
                "name": a.spec.name, "level": a.spec.level, "dtype": a.spec.dtype.name(),
                "shape": a.spec.shape, "chunk_shape": a.spec.chunk_shape,
                "tiles": a.grid.tile_count(), "empty_tiles": a.empty_tiles,
                "raw_bytes": a.raw_bytes, "stored_bytes": a.stored_bytes,
                "ratio": ratio(a.raw_bytes, a.stored_bytes),
                "codecs": m.arrays.iter().find(|d| d.name == a.spec.name && d.level == a.spec.level).map(|d| &d.codecs),
                "critical": a.spec.critical,
            })
        })
        .collect();
    let raw: u64 = r.arrays().map(|(_, a)| a.raw_bytes).sum();
    let stored: u64 = r.arrays().map(|(_, a)| a.stored_bytes).sum();
    json!({
        "file": path.display().to_string(),
        "version": format!("1.{}", r.header().minor_version),
        "file_bytes": r.header().file_length,
        "material": m.material,
        "provenance": m.provenance,
        "reference": m.reference,
        "flat": m.flat,
        "levels": levels(r),
        "views": {"count": m.views.len(), "preset": m.views.preset, "directions": m.views.directions},
        "lights": {"count": m.lights.len(), "preset": m.lights.preset, "directions": m.lights.directions},
        "samples": m.samples,
        "mesostructure": m.mesostructure,
        "arrays": arrays,
        "raw_bytes": raw,
        "stored_bytes": stored,
        "ratio": ratio(raw, stored),
        "skipped_arrays": r.skipped_arrays().iter().map(|s| json!({"name": s.descriptor.name, "level": s.descriptor.level, "reason": s.reason})).collect::<Vec<_>>(),
        "notices": r.notices().iter().map(|n| json!({"code": n.code, "severity": n.severity, "location": n.location.to_string(), "message": n.message})).collect::<Vec<_>>(),
    })
}

/// Print the text info of one file (used by `demo`).
pub fn run_one(path: &std::path::Path) -> CliResult {
    let r = Reader::open(path)?;
    out!("{}", to_text(path, &r));
    Ok(ExitCode::SUCCESS)
}
