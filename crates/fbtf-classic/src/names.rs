//! Angles from Bonn-style file names and back, and the manifest alternative.

use fbtf::Direction;
use serde::Serialize;

/// The four angles of one BTF image, in degrees (spec §2.4): light `(θl, φl)`, view `(θv, φv)`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct ImageAngles {
    /// Light polar angle θl, from +z.
    pub theta_l: f64,
    /// Light azimuth φl, from +x towards +y.
    pub phi_l: f64,
    /// View polar angle θv.
    pub theta_v: f64,
    /// View azimuth φv.
    pub phi_v: f64,
}

impl ImageAngles {
    /// The light direction `(θl, φl)`.
    pub fn light(&self) -> Direction {
        Direction::new(self.theta_l, self.phi_l)
    }

    /// The view direction `(θv, φv)`.
    pub fn view(&self) -> Direction {
        Direction::new(self.theta_v, self.phi_v)
    }
}

/// What is wrong with a manifest, naming the line (CSV) or the entry (JSON).
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("{0}")]
pub struct ManifestError(pub String);

/// Longest number accepted after a key (`tl`, `pl`, `tv`, `pv`), in characters.
const MAX_NUMBER_CHARS: usize = 12;

/// Finds `key` followed by a number (`015`, `22.5`) in `s`, ASCII case-insensitively, where the
/// key is not preceded by a letter. Returns every value found.
fn find_key(s: &str, key: &[u8; 2]) -> Vec<f64> {
    let b = s.as_bytes();
    let mut out = Vec::new();
    let mut k = 0;
    while k + 2 < b.len() {
        let at_key = b[k].eq_ignore_ascii_case(&key[0]) && b[k + 1].eq_ignore_ascii_case(&key[1]);
        let boundary = k == 0 || !b[k - 1].is_ascii_alphabetic();
        if at_key && boundary && b[k + 2].is_ascii_digit() {
            let start = k + 2;
            let mut end = start;
            let mut dot = false;
            while end < b.len() && end - start < MAX_NUMBER_CHARS {
                if b[end].is_ascii_digit() {
                    end += 1;
                } else if b[end] == b'.' && !dot && end + 1 < b.len() && b[end + 1].is_ascii_digit()
                {
                    dot = true;
                    end += 1;
                } else {
                    break;
                }
            }
            // A number running on past the limit is not an angle.
            let runs_on = end < b.len() && b[end].is_ascii_digit();
            // The slice is ASCII digits and at most one dot, so it is valid UTF-8 and parses.
            if !runs_on && let Some(v) = s.get(start..end).and_then(|t| t.parse::<f64>().ok()) {
                out.push(v);
            }
            k = end;
        } else {
            k += 1;
        }
    }
    out
}

/// One angle: the nearest path component (from the file name back to the root) that names `key`
/// decides; within it, every occurrence must agree.
fn angle(components: &[&str], key: &[u8; 2]) -> Option<f64> {
    for c in components.iter().rev() {
        let found = find_key(c, key);
        if let Some(&first) = found.first() {
            return found.iter().all(|v| *v == first).then_some(first);
        }
    }
    None
}

/// The four angles named by a relative path, or `None` if it does not name all four (or names
/// one twice with different values, or an angle out of range: θ in `[0, 90]`, φ in `[0, 360]`).
///
/// The keys `tl`, `pl`, `tv`, `pv` (any case) followed by a number (whole or decimal degrees) are
/// looked for anywhere in the path, separated by anything that is not a letter: spaces
/// (`tl015 pl060 tv030 pv090.jpg`, UBO2003), underscores
/// (`tv000_pv000/tl000_pl000_tv000_pv000.png`, UTIA), with a counter prefix
/// (`tv030_pv030/00008 tl000 pl000 tv030 pv030.jpg`) or in any order with decimals
/// (`tv22.5_pv15_tl0_pl0.exr`, btflib). The file name decides over folder names, so per-view
/// folders only fill in what the file name lacks. `φ = 360` is returned as 0, and φ is set to 0
/// where θ = 0. Never panics.
pub fn parse_name(path: &str) -> Option<ImageAngles> {
    let components: Vec<&str> = path.split(['/', '\\']).filter(|c| !c.is_empty()).collect();
    let last = components.last()?;
    // Without its extension, the file name must not end inside a number that was cut off.
    let stem_end = last.rfind('.').unwrap_or(last.len());
    let mut comps = components.clone();
    let stem = &last[..stem_end];
    let stem = if stem.is_empty() { *last } else { stem };
    let n = comps.len();
    comps[n - 1] = stem;
    let theta_l = angle(&comps, b"tl")?;
    let phi_l = angle(&comps, b"pl")?;
    let theta_v = angle(&comps, b"tv")?;
    let phi_v = angle(&comps, b"pv")?;
    let theta_ok = |t: f64| (0.0..=90.0).contains(&t);
    let phi_ok = |p: f64| (0.0..=360.0).contains(&p);
    if !(theta_ok(theta_l) && theta_ok(theta_v) && phi_ok(phi_l) && phi_ok(phi_v)) {
        return None;
    }
    let norm = |t: f64, p: f64| if t == 0.0 || p == 360.0 { 0.0 } else { p };
    Some(ImageAngles {
        theta_l,
        phi_l: norm(theta_l, phi_l),
        theta_v,
        phi_v: norm(theta_v, phi_v),
    })
}

/// One row of a manifest: an image path (relative to the manifest's folder) and its angles.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ManifestEntry {
    /// The image path, relative to the manifest's folder (or inside the zip).
    pub path: String,
    /// Its angles.
    pub angles: ImageAngles,
}

/// Longest manifest accepted, in bytes.
pub const MAX_MANIFEST_BYTES: usize = 16 << 20;
/// Most rows of a manifest.
pub const MAX_MANIFEST_ROWS: usize = 1 << 20;

/// Parses a manifest: CSV or JSON, one image per row with its path and `θl, φl, θv, φv` in
/// degrees.
///
/// * **CSV**: `path,theta_l,phi_l,theta_v,phi_v` per line; a first line whose angle fields are
///   not numbers is a header and is skipped; empty lines and lines starting with `#` are
///   skipped; a path may be double-quoted (`""` inside for a quote).
/// * **JSON** (first non-blank byte `[` or `{`): an array of objects
///   `{"path": ..., "theta_l": ..., "phi_l": ..., "theta_v": ..., "phi_v": ...}`, or an object
///   with such an array under `"images"`.
///
/// Angles must be finite with θ in `[0, 90]` and φ in `[0, 360]` (360 is read as 0). Errors name
/// the line (CSV) or the entry index (JSON). Never panics; input above
/// [`MAX_MANIFEST_BYTES`] or [`MAX_MANIFEST_ROWS`] is refused.
pub fn parse_manifest(bytes: &[u8]) -> Result<Vec<ManifestEntry>, ManifestError> {
    manifest(bytes).map_err(ManifestError)
}

fn manifest(bytes: &[u8]) -> Result<Vec<ManifestEntry>, String> {
    if bytes.len() > MAX_MANIFEST_BYTES {
        return Err(format!(
            "manifest of {} bytes is larger than the limit of {MAX_MANIFEST_BYTES}",
            bytes.len()
        ));
    }
    let text = std::str::from_utf8(bytes).map_err(|e| format!("manifest is not UTF-8: {e}"))?;
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    match text.trim_start().as_bytes().first() {
        Some(b'[' | b'{') => parse_json(text),
        _ => parse_csv(text),
    }
}

fn check_angles(t_l: f64, p_l: f64, t_v: f64, p_v: f64) -> Result<ImageAngles, String> {
    for (name, v, max) in [
        ("theta_l", t_l, 90.0),
        ("phi_l", p_l, 360.0),
        ("theta_v", t_v, 90.0),
        ("phi_v", p_v, 360.0),
    ] {
        if !v.is_finite() || !(0.0..=max).contains(&v) {
            return Err(format!("{name} = {v} is outside [0, {max}]"));
        }
    }
    let norm = |t: f64, p: f64| if t == 0.0 || p == 360.0 { 0.0 } else { p };
    Ok(ImageAngles {
        theta_l: t_l,
        phi_l: norm(t_l, p_l),
        theta_v: t_v,
        phi_v: norm(t_v, p_v),
    })
}

fn split_csv_line(line: &str) -> Result<Vec<String>, String> {
    let mut fields = Vec::new();
    let mut cur = String::new();
    let mut chars = line.chars().peekable();
    let mut quoted = false;
    let mut was_quoted = false;
    while let Some(c) = chars.next() {
        if quoted {
            if c == '"' {
                if chars.peek() == Some(&'"') {
                    chars.next();
                    cur.push('"');
                } else {
                    quoted = false;
                }
            } else {
                cur.push(c);
            }
        } else if c == '"' && cur.trim().is_empty() && !was_quoted {
            cur.clear();
            quoted = true;
            was_quoted = true;
        } else if c == ',' {
            fields.push(if was_quoted {
                std::mem::take(&mut cur)
            } else {
                std::mem::take(&mut cur).trim().to_string()
            });
            was_quoted = false;
        } else {
            cur.push(c);
        }
    }
    if quoted {
        return Err("unterminated quote".into());
    }
    fields.push(if was_quoted {
        cur
    } else {
        cur.trim().to_string()
    });
    Ok(fields)
}

fn parse_csv(text: &str) -> Result<Vec<ManifestEntry>, String> {
    let mut out = Vec::new();
    let mut first = true;
    for (k, line) in text.lines().enumerate() {
        let line_no = k + 1;
        let t = line.trim();
        if t.is_empty() || t.starts_with('#') {
            continue;
        }
        let fields = split_csv_line(line).map_err(|e| format!("line {line_no}: {e}"))?;
        if fields.len() != 5 {
            return Err(format!(
                "line {line_no}: {} fields, expected 5 (path,theta_l,phi_l,theta_v,phi_v)",
                fields.len()
            ));
        }
        let nums: Vec<Option<f64>> = fields[1..].iter().map(|f| f.parse::<f64>().ok()).collect();
        if nums.iter().any(Option::is_none) {
            if first {
                first = false;
                continue; // header
            }
            return Err(format!("line {line_no}: an angle is not a number"));
        }
        first = false;
        let n: Vec<f64> = nums.into_iter().flatten().collect();
        let angles =
            check_angles(n[0], n[1], n[2], n[3]).map_err(|e| format!("line {line_no}: {e}"))?;
        if fields[0].is_empty() {
            return Err(format!("line {line_no}: empty path"));
        }
        if out.len() >= MAX_MANIFEST_ROWS {
            return Err(format!("more than {MAX_MANIFEST_ROWS} rows"));
        }
        out.push(ManifestEntry {
            path: fields[0].clone(),
            angles,
        });
    }
    if out.is_empty() {
        return Err("the manifest lists no image".into());
    }
    Ok(out)
}

fn parse_json(text: &str) -> Result<Vec<ManifestEntry>, String> {
    let v: serde_json::Value =
        serde_json::from_str(text).map_err(|e| format!("manifest is not valid JSON: {e}"))?;
    let list = match &v {
        serde_json::Value::Array(a) => a,
        serde_json::Value::Object(o) => match o.get("images") {
            Some(serde_json::Value::Array(a)) => a,
            _ => return Err("JSON manifest object has no \"images\" array".into()),
        },
        _ => return Err("JSON manifest must be an array or an object".into()),
    };
    if list.len() > MAX_MANIFEST_ROWS {
        return Err(format!("more than {MAX_MANIFEST_ROWS} entries"));
    }
    let mut out = Vec::with_capacity(list.len());
    for (k, e) in list.iter().enumerate() {
        let get = |key: &str| {
            e.get(key)
                .and_then(serde_json::Value::as_f64)
                .ok_or_else(|| format!("entry {k}: \"{key}\" missing or not a number"))
        };
        let path = e
            .get("path")
            .and_then(serde_json::Value::as_str)
            .filter(|p| !p.is_empty())
            .ok_or_else(|| format!("entry {k}: \"path\" missing or not a string"))?;
        let angles = check_angles(
            get("theta_l")?,
            get("phi_l")?,
            get("theta_v")?,
            get("phi_v")?,
        )
        .map_err(|e| format!("entry {k}: {e}"))?;
        out.push(ManifestEntry {
            path: path.to_string(),
            angles,
        });
    }
    if out.is_empty() {
        return Err("the manifest lists no image".into());
    }
    Ok(out)
}

/// The UBO2003 file name stem of a (light, view) pair: `tl015 pl060 tv030 pv090`, the one
/// formatter of Bonn-style names. Each angle is written with at least three integer digits;
/// whole degrees have no decimals (the UBO2003 names exactly), other angles keep theirs, up to
/// six (UBO2014's rings: `tl023.5 pl007.5 tv011 pv345`), so [`parse_name`] reads back the same
/// angles to 1e-6°. φ is reduced to `[0, 360)`.
pub fn ubo_name(light: Direction, view: Direction) -> String {
    format!(
        "tl{} pl{} tv{} pv{}",
        angle_label(light.theta, false),
        angle_label(light.phi, true),
        angle_label(view.theta, false),
        angle_label(view.phi, true)
    )
}

/// The view part of a UBO2003 name: `tv030 pv090` (angles written as by [`ubo_name`]).
pub fn ubo_view_name(view: Direction) -> String {
    format!(
        "tv{} pv{}",
        angle_label(view.theta, false),
        angle_label(view.phi, true)
    )
}

/// One angle of a Bonn-style name in millionths of a degree: three integer digits at least,
/// then the decimals without trailing zeros. An azimuth (`wrap`) is reduced to `[0, 360)`.
/// Non-finite values (never an angle of a catalogue) are written as 0.
fn angle_label(a: f64, wrap: bool) -> String {
    const MICRO: i64 = 1_000_000;
    let mut m = if a.is_finite() {
        (a * MICRO as f64).round() as i64
    } else {
        0
    };
    if wrap {
        m = m.rem_euclid(360 * MICRO);
    }
    let sign = if m < 0 { "-" } else { "" };
    let (whole, frac) = (
        m.unsigned_abs() / MICRO as u64,
        m.unsigned_abs() % MICRO as u64,
    );
    if frac == 0 {
        format!("{sign}{whole:03}")
    } else {
        let decimals = format!("{frac:06}");
        format!("{sign}{whole:03}.{}", decimals.trim_end_matches('0'))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn a(tl: f64, pl: f64, tv: f64, pv: f64) -> Option<ImageAngles> {
        Some(ImageAngles {
            theta_l: tl,
            phi_l: pl,
            theta_v: tv,
            phi_v: pv,
        })
    }

    #[test]
    fn every_layout() {
        assert_eq!(
            parse_name("tl015 pl060 tv030 pv090.jpg"),
            a(15., 60., 30., 90.)
        );
        assert_eq!(
            parse_name("UBO_CORDUROY256/tl015 pl060 tv030 pv090.jpg"),
            a(15., 60., 30., 90.)
        );
        assert_eq!(
            parse_name("UBO2003/MANYFILES/tv030_pv030/00008 tl000 pl000 tv030 pv030.jpg"),
            a(0., 0., 30., 30.)
        );
        assert_eq!(
            parse_name("tv000_pv000/tl000_pl000_tv000_pv000.png"),
            a(0., 0., 0., 0.)
        );
        assert_eq!(
            parse_name("tv22.5_pv15.5_tl75_pl345.exr"),
            a(75., 345., 22.5, 15.5)
        );
        assert_eq!(
            parse_name("TL015 PL060 TV030 PV090.JPG"),
            a(15., 60., 30., 90.)
        );
        assert_eq!(
            parse_name("x\\tv030_pv090\\tl015_pl060.hdr"),
            a(15., 60., 30., 90.)
        );
        // Folder fills in the view; the file name decides where both say something.
        assert_eq!(
            parse_name("tv030 pv090/tl015 pl060.png"),
            a(15., 60., 30., 90.)
        );
        assert_eq!(
            parse_name("tv045 pv000/tl015 pl060 tv030 pv090.png"),
            a(15., 60., 30., 90.)
        );
        // φ = 360 is 0; φ at the pole is 0.
        assert_eq!(
            parse_name("tl000 pl090 tv030 pv360.png"),
            a(0., 0., 30., 0.)
        );
    }

    #[test]
    fn refuses_what_is_not_a_name() {
        for s in [
            "",
            "/",
            "readme.txt",
            "tl015 pl060 tv030.jpg",
            "tl015 pl060 tv030 pv090 tv045.jpg",
            "tl095 pl060 tv030 pv090.jpg",
            "tl015 pl361 tv030 pv090.jpg",
            "subtl015 pl060 tv030 pv090.jpg",
            "tl0150000000000000000 pl060 tv030 pv090.jpg",
        ] {
            assert_eq!(parse_name(s), None, "{s:?}");
        }
    }

    #[test]
    fn hostile_names_never_panic() {
        let pieces = [
            "tl", "pl", "tv", "pv", "0", "9", ".", "..", "/", "\\", " ", "_", "é", "\u{0}", "1.",
            ".5", "360", "tlé", "ñpv",
        ];
        let mut seed = 7u64;
        for _ in 0..20_000 {
            let mut s = String::new();
            for _ in 0..(seed % 12) {
                seed = seed
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                s.push_str(pieces[(seed >> 33) as usize % pieces.len()]);
            }
            seed = seed.wrapping_add(0x9E37_79B9);
            if let Some(a) = parse_name(&s) {
                assert!((0.0..=90.0).contains(&a.theta_v) && (0.0..360.0).contains(&a.phi_v));
            }
            let _ = parse_manifest(s.as_bytes());
        }
    }

    #[test]
    fn manifests() {
        let csv = b"path,theta_l,phi_l,theta_v,phi_v\n# comment\n\"a, b.png\",15,60,30,90\nc.png, 0, 0, 0, 0\n";
        let m = parse_manifest(csv).unwrap();
        assert_eq!(m.len(), 2);
        assert_eq!(m[0].path, "a, b.png");
        assert_eq!(m[0].angles, a(15., 60., 30., 90.).unwrap());
        let json = br#"{"images": [{"path": "x.exr", "theta_l": 15, "phi_l": 60, "theta_v": 30, "phi_v": 90}]}"#;
        let m = parse_manifest(json).unwrap();
        assert_eq!(m[0].path, "x.exr");
        let e = parse_manifest(b"a.png,1,2,3\n").unwrap_err().0;
        assert!(e.contains("line 1"), "{e}");
        let e = parse_manifest(b"a.png,1,2,3,4\nb.png,1,2,95,4\n")
            .unwrap_err()
            .0;
        assert!(e.contains("line 2") && e.contains("theta_v"), "{e}");
        let e = parse_manifest(br#"[{"path": "x", "theta_l": 1}]"#)
            .unwrap_err()
            .0;
        assert!(e.contains("entry 0"), "{e}");
    }

    fn d(t: f64, p: f64) -> Direction {
        Direction::new(t, p)
    }

    #[test]
    fn ubo_names_keep_integer_names_and_decimals() {
        assert_eq!(
            ubo_name(d(15., 60.), d(30., 90.)),
            "tl015 pl060 tv030 pv090"
        );
        assert_eq!(ubo_name(d(0., 0.), d(75., 345.)), "tl000 pl000 tv075 pv345");
        assert_eq!(ubo_view_name(d(22.5, 7.5)), "tv022.5 pv007.5");
        assert_eq!(
            ubo_name(d(23.5, 352.5), d(11., 15.)),
            "tl023.5 pl352.5 tv011 pv015"
        );
        assert_eq!(ubo_view_name(d(37.5, 0.125)), "tv037.5 pv000.125");
        // φ = 360 (and rounding up to it) is 0, as synth's names always wrote it
        assert_eq!(ubo_view_name(d(60., 360.)), "tv060 pv000");
        assert_eq!(ubo_view_name(d(60., 359.999_999_9)), "tv060 pv000");
        assert_eq!(ubo_view_name(d(f64::NAN, -7.5)), "tv000 pv352.5");
    }

    #[test]
    fn format_then_parse_round_trips_integer_and_decimal_angles() {
        // UBO2003's rings, UBO2014's rings and offsets, and finer decimals
        let thetas = [
            0., 11., 15., 23.5, 30., 37.5, 45., 52.5, 67.5, 75., 89.25, 90.,
        ];
        let phis = [
            0.,
            7.5,
            15.,
            22.5,
            60.,
            97.5,
            180.,
            352.5,
            359.75,
            0.000_001,
            123.456_789,
        ];
        // at the pole φ means nothing and is named 0
        let pole = |t: f64, p: f64| if t == 0.0 { 0.0 } else { p };
        for &tl in &thetas {
            for &pl in &phis {
                for (&tv, &pv) in thetas.iter().zip(phis.iter().rev()) {
                    let (l, v) = (d(tl, pole(tl, pl)), d(tv, pole(tv, pv)));
                    let stem = ubo_name(l, v);
                    let got = parse_name(&format!("{stem}.png")).expect(&stem);
                    assert_eq!((got.light(), got.view()), (l, v), "{stem}");
                    assert_eq!(ubo_name(got.light(), got.view()), stem);
                }
            }
        }
        // angles known to 1e-6° come back to within that
        let stem = ubo_name(d(1.0 / 3.0, 200.0 / 3.0), d(45., 0.));
        assert_eq!(stem, "tl000.333333 pl066.666667 tv045 pv000");
        let got = parse_name(&format!("{stem}.exr")).unwrap();
        assert!((got.theta_l - 1.0 / 3.0).abs() < 1e-6 && (got.phi_l - 200.0 / 3.0).abs() < 1e-6);
    }
}
