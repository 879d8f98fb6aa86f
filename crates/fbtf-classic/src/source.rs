//! Finding and checking the images of a classic BTF source: a folder, a zip or a manifest.

use std::fmt;
use std::fs::File;
use std::io::Read;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

use fbtf::Direction;
use rayon::prelude::*;
use serde::Serialize;

use crate::Error;
use crate::image_io::{self, Format, Image, ImageError};
use crate::names::{ImageAngles, parse_manifest, parse_name, ubo_name, ubo_view_name};

/// Largest accepted image file, in bytes.
pub const MAX_FILE_BYTES: u64 = 1 << 30;
/// Most files looked at in one input.
pub const MAX_ENTRIES: usize = 1 << 20;

/// Projection of a direction onto the unit disc `(sinθ cosφ, sinθ sinφ)`.
fn disc(d: Direction) -> [f64; 2] {
    let [x, y, _] = d.to_vector();
    [x, y]
}

/// Two directions named alike (within 1e-6° per angle).
fn same(a: Direction, b: Direction) -> bool {
    (a.theta - b.theta).abs() < 1e-6 && (a.phi - b.phi).abs() < 1e-6
}

/// One problem with one input file.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Problem {
    /// The file (relative to the input), or the expected name of a missing file.
    pub file: String,
    /// What is wrong.
    pub message: String,
}

/// Every problem found while scanning an input, reported together before any work.
#[derive(Clone, Debug, PartialEq)]
pub struct ImportError {
    /// The problems, sorted by file name.
    pub problems: Vec<Problem>,
}

impl fmt::Display for ImportError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(f, "{} problem(s) with the input:", self.problems.len())?;
        for p in &self.problems {
            writeln!(f, "  {}: {}", p.file, p.message)?;
        }
        Ok(())
    }
}

impl std::error::Error for ImportError {}

impl ImportError {
    fn one(file: impl Into<String>, message: impl Into<String>) -> Self {
        ImportError {
            problems: vec![Problem {
                file: file.into(),
                message: message.into(),
            }],
        }
    }
}

/// Why one file of a source could not be read (the caller names the file, see
/// [`Error::Read`]).
#[derive(Debug, thiserror::Error)]
pub enum ReadError {
    /// The file system refused.
    #[error("{0}")]
    Io(#[from] std::io::Error),
    /// The zip archive refused.
    #[error("{0}")]
    Zip(#[from] zip::result::ZipError),
    /// The file is larger than [`MAX_FILE_BYTES`].
    #[error("{what} of {bytes} bytes is larger than the limit")]
    TooLarge {
        /// `file` or `entry`.
        what: &'static str,
        /// Its size.
        bytes: u64,
    },
    /// Another thread panicked while reading the zip.
    #[error("zip reader poisoned")]
    Poisoned,
}

/// Where the images are.
#[derive(Debug)]
enum Container {
    Folder(PathBuf),
    Zip(Mutex<zip::ZipArchive<File>>),
    /// A UBO2014 `.btf` file: images decoded from it (see [`crate::ubo_source`]).
    Ubo(Box<crate::ubo_source::UboSource>),
}

impl Container {
    fn read(&self, name: &str) -> Result<Vec<u8>, ReadError> {
        match self {
            Container::Folder(root) => {
                let p = root.join(name);
                let len = std::fs::metadata(&p)?.len();
                if len > MAX_FILE_BYTES {
                    return Err(ReadError::TooLarge {
                        what: "file",
                        bytes: len,
                    });
                }
                Ok(std::fs::read(&p)?)
            }
            Container::Zip(z) => {
                let mut z = z.lock().map_err(|_| ReadError::Poisoned)?;
                let mut f = z.by_name(name)?;
                if f.size() > MAX_FILE_BYTES {
                    return Err(ReadError::TooLarge {
                        what: "entry",
                        bytes: f.size(),
                    });
                }
                let mut out = Vec::with_capacity(f.size() as usize);
                f.by_ref().take(MAX_FILE_BYTES).read_to_end(&mut out)?;
                Ok(out)
            }
            Container::Ubo(_) => Err(ReadError::Io(std::io::Error::other(
                "images of a .btf file are decoded, not read",
            ))),
        }
    }
}

/// Options of [`scan`].
#[derive(Clone, Debug, Default)]
pub struct ImportOptions {
    /// Fill missing (view, light) pairs from the nearest light of the same view instead of failing.
    pub allow_missing: bool,
}

/// A missing (view, light) pair filled from another light.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Filled {
    /// View index.
    pub view: usize,
    /// Light index that had no image.
    pub light: usize,
    /// Light index whose image was used.
    pub from_light: usize,
}

/// The images of a classic BTF source, checked and indexed by (view, light).
#[derive(Debug)]
pub struct Catalog {
    container: Container,
    /// A name for the input (its file or folder name).
    pub source_name: String,
    /// Relative names of the images, by entry index.
    pub names: Vec<String>,
    /// View directions, θ then φ increasing.
    pub views: Vec<Direction>,
    /// Light directions, θ then φ increasing.
    pub lights: Vec<Direction>,
    /// Entry index of `(v, l)` at `v·L + l` (filled pairs point to the image used).
    pub table: Vec<usize>,
    /// Pairs filled by `allow_missing`.
    pub filled: Vec<Filled>,
    /// Image width.
    pub width: usize,
    /// Image height.
    pub height: usize,
    /// The images' format (the most common one if they mix JPEG and PNG).
    pub format: Format,
    /// Files that were neither images nor named by angles, ignored.
    pub ignored: Vec<String>,
}

fn walk(root: &Path, rel: &str, out: &mut Vec<String>, depth: usize) -> Result<(), ImportError> {
    if depth > 16 {
        return Err(ImportError::one(rel, "folders nested too deeply"));
    }
    let dir = if rel.is_empty() {
        root.to_path_buf()
    } else {
        root.join(rel)
    };
    let rd = std::fs::read_dir(&dir)
        .map_err(|e| ImportError::one(if rel.is_empty() { "." } else { rel }, e.to_string()))?;
    let mut items: Vec<_> = rd.filter_map(Result::ok).collect();
    items.sort_by_key(|e| e.file_name());
    for e in items {
        let name = e.file_name().to_string_lossy().to_string();
        let r = if rel.is_empty() {
            name.clone()
        } else {
            format!("{rel}/{name}")
        };
        let ft = e
            .file_type()
            .map_err(|err| ImportError::one(&r, err.to_string()))?;
        if ft.is_dir() {
            walk(root, &r, out, depth + 1)?;
        } else if ft.is_file() {
            if out.len() >= MAX_ENTRIES {
                return Err(ImportError::one(&r, "too many files in the input"));
            }
            out.push(r);
        }
    }
    Ok(())
}

/// Files that archive tools add and that are never images.
fn is_junk(name: &str) -> bool {
    name.split('/')
        .any(|c| c == "__MACOSX" || c.starts_with("._") || c == ".DS_Store" || c == "Thumbs.db")
}

/// Scans an input — a folder, a `.zip`, or a manifest (`.csv`/`.json`, paths relative to its
/// folder) — and checks it completely: every problem (files named by angles that are no image or
/// cannot be read, images without angles in their names, duplicates, mixed sizes, mixed sRGB and
/// linear formats, missing (view, light) pairs) is collected and reported together, naming the
/// files. Image headers are read; pixels are not decoded.
pub fn scan(input: &Path, opts: &ImportOptions) -> Result<Catalog, ImportError> {
    if crate::ubo::is_btf_path(input) {
        return crate::ubo_source::scan_btf(input, &crate::ubo_source::BtfImport::default());
    }
    let source_name = input.file_name().map_or_else(
        || input.display().to_string(),
        |n| n.to_string_lossy().to_string(),
    );
    let lower = source_name.to_ascii_lowercase();
    let meta =
        std::fs::metadata(input).map_err(|e| ImportError::one(&source_name, e.to_string()))?;
    // (name, angles if known from a manifest)
    let (container, listed): (Container, Vec<(String, Option<ImageAngles>)>) = if meta.is_dir() {
        let mut names = Vec::new();
        walk(input, "", &mut names, 0)?;
        (
            Container::Folder(input.to_path_buf()),
            names.into_iter().map(|n| (n, None)).collect(),
        )
    } else if lower.ends_with(".csv") || lower.ends_with(".json") {
        if meta.len() > crate::names::MAX_MANIFEST_BYTES as u64 {
            return Err(ImportError::one(&source_name, "manifest too large"));
        }
        let bytes =
            std::fs::read(input).map_err(|e| ImportError::one(&source_name, e.to_string()))?;
        let rows =
            parse_manifest(&bytes).map_err(|e| ImportError::one(&source_name, e.to_string()))?;
        let root = input.parent().unwrap_or(Path::new(".")).to_path_buf();
        (
            Container::Folder(root),
            rows.into_iter().map(|r| (r.path, Some(r.angles))).collect(),
        )
    } else {
        let f = File::open(input).map_err(|e| ImportError::one(&source_name, e.to_string()))?;
        let z = zip::ZipArchive::new(f).map_err(|e| {
            ImportError::one(
                &source_name,
                format!("not a folder, manifest or readable zip: {e}"),
            )
        })?;
        if z.len() > MAX_ENTRIES {
            return Err(ImportError::one(
                &source_name,
                "too many entries in the zip",
            ));
        }
        let names: Vec<(String, Option<ImageAngles>)> = z
            .file_names()
            .filter(|n| !n.ends_with('/'))
            .map(|n| (n.to_string(), None))
            .collect();
        (Container::Zip(Mutex::new(z)), names)
    };

    let mut problems = Vec::new();
    let mut ignored = Vec::new();
    let mut candidates: Vec<(String, ImageAngles)> = Vec::new();
    for (name, given) in listed {
        if is_junk(&name) {
            ignored.push(name);
            continue;
        }
        let angles = given.or_else(|| parse_name(&name));
        let is_image = Format::from_name(&name).is_some();
        match (angles, is_image) {
            (Some(a), true) => candidates.push((name, a)),
            (Some(a), false) if given.is_some() => candidates.push((name, a)),
            (Some(_), false) => problems.push(Problem {
                file: name,
                message: "named by angles but not an image file (.jpg, .png, .exr, .hdr)".into(),
            }),
            (None, true) => problems.push(Problem {
                file: name,
                message: "image whose name does not give the four angles tl, pl, tv, pv".into(),
            }),
            (None, false) => ignored.push(name),
        }
    }

    // Read every header, in parallel.
    let probes: Vec<Result<(Format, usize, usize), String>> = candidates
        .par_iter()
        .map(|(name, _)| {
            let bytes = container.read(name).map_err(|e| e.to_string())?;
            image_io::probe(&bytes).map_err(|e| e.to_string())
        })
        .collect();
    let mut ok: Vec<(String, ImageAngles, Format, usize, usize)> = Vec::new();
    for ((name, a), p) in candidates.into_iter().zip(probes) {
        match p {
            Ok((f, w, h)) => ok.push((name, a, f, w, h)),
            Err(e) => problems.push(Problem {
                file: name,
                message: format!("unreadable: {e}"),
            }),
        }
    }

    // Sizes and formats: the most common wins, the others are listed.
    let mut sizes: Vec<((usize, usize), usize)> = Vec::new();
    for (_, _, _, w, h) in &ok {
        match sizes.iter_mut().find(|(s, _)| *s == (*w, *h)) {
            Some(e) => e.1 += 1,
            None => sizes.push(((*w, *h), 1)),
        }
    }
    let (width, height) = sizes.iter().max_by_key(|e| e.1).map_or((0, 0), |e| e.0);
    let srgb_count = ok.iter().filter(|e| e.2.is_srgb()).count();
    let srgb = srgb_count * 2 >= ok.len();
    let mut fmt_counts = [0usize; 4];
    for e in &ok {
        fmt_counts[e.2 as usize] += 1;
    }
    let fmts = [Format::Jpeg, Format::Png, Format::Exr, Format::Hdr];
    let format = fmts
        .into_iter()
        .filter(|f| f.is_srgb() == srgb)
        .max_by_key(|f| fmt_counts[*f as usize])
        .unwrap_or(Format::Png);
    for (name, _, f, w, h) in &ok {
        if (*w, *h) != (width, height) {
            problems.push(Problem {
                file: name.clone(),
                message: format!("image is {w}×{h}, the others are {width}×{height}"),
            });
        }
        if f.is_srgb() != srgb {
            problems.push(Problem {
                file: name.clone(),
                message: format!(
                    "{f:?} mixes {} values with the other images' {} values",
                    if f.is_srgb() { "sRGB" } else { "linear" },
                    if srgb { "sRGB" } else { "linear" }
                ),
            });
        }
    }

    // Direction sets from the names.
    let mut views: Vec<Direction> = Vec::new();
    let mut lights: Vec<Direction> = Vec::new();
    for (_, a, ..) in &ok {
        let (v, l) = (a.view(), a.light());
        if !views.iter().any(|d| same(*d, v)) {
            views.push(v);
        }
        if !lights.iter().any(|d| same(*d, l)) {
            lights.push(l);
        }
    }
    let order =
        |a: &Direction, b: &Direction| a.theta.total_cmp(&b.theta).then(a.phi.total_cmp(&b.phi));
    views.sort_by(order);
    lights.sort_by(order);
    for v in &views {
        if v.theta >= 89.0 {
            problems.push(Problem {
                file: ubo_view_name(*v),
                message: "view at θ ≥ 89° cannot be converted".into(),
            });
        }
    }
    let (nv, nl) = (views.len(), lights.len());
    let mut table: Vec<Option<usize>> = vec![None; nv * nl];
    let mut names = Vec::with_capacity(ok.len());
    for (k, (name, a, ..)) in ok.iter().enumerate() {
        names.push(name.clone());
        let v = views.iter().position(|d| same(*d, a.view()));
        let l = lights.iter().position(|d| same(*d, a.light()));
        let (Some(v), Some(l)) = (v, l) else { continue };
        let slot = &mut table[v * nl + l];
        if let Some(prev) = *slot {
            problems.push(Problem {
                file: name.clone(),
                message: format!("duplicate of {} (same view and light)", ok[prev].0),
            });
        } else {
            *slot = Some(k);
        }
    }
    if ok.is_empty() && problems.is_empty() {
        problems.push(Problem {
            file: source_name.clone(),
            message: "no image named by its angles (e.g. `tl015 pl060 tv030 pv090.jpg`) was found"
                .into(),
        });
    }

    let mut filled = Vec::new();
    let ext = format.extension();
    for v in 0..nv {
        let have: Vec<usize> = (0..nl).filter(|&l| table[v * nl + l].is_some()).collect();
        for l in 0..nl {
            if table[v * nl + l].is_some() {
                continue;
            }
            let expected = format!("{}.{ext}", ubo_name(lights[l], views[v]));
            if opts.allow_missing && !have.is_empty() {
                let p = disc(lights[l]);
                let from = *have
                    .iter()
                    .min_by(|&&a, &&b| {
                        let d = |k: usize| {
                            let q = disc(lights[k]);
                            (q[0] - p[0]).hypot(q[1] - p[1])
                        };
                        d(a).total_cmp(&d(b))
                    })
                    .expect("non-empty");
                table[v * nl + l] = table[v * nl + from];
                filled.push(Filled {
                    view: v,
                    light: l,
                    from_light: from,
                });
            } else {
                problems.push(Problem {
                    file: expected,
                    message: format!(
                        "missing: no image for view ({}°, {}°) and light ({}°, {}°){}",
                        views[v].theta,
                        views[v].phi,
                        lights[l].theta,
                        lights[l].phi,
                        if opts.allow_missing {
                            ""
                        } else {
                            " (--allow-missing fills it from the nearest light)"
                        }
                    ),
                });
            }
        }
    }
    if !problems.is_empty() {
        problems.sort_by(|a, b| a.file.cmp(&b.file));
        return Err(ImportError { problems });
    }
    Ok(Catalog {
        container,
        source_name,
        names,
        views,
        lights,
        table: table.into_iter().map(|e| e.unwrap_or(0)).collect(),
        filled,
        width,
        height,
        format,
        ignored,
    })
}

impl Catalog {
    /// A catalogue of decoded `.btf` images (built by [`crate::ubo_source::scan_btf`]).
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn from_ubo(
        source: crate::ubo_source::UboSource,
        source_name: String,
        views: Vec<Direction>,
        lights: Vec<Direction>,
        width: usize,
        height: usize,
    ) -> Self {
        let mut names = Vec::with_capacity(views.len() * lights.len());
        for v in &views {
            for l in &lights {
                names.push(ubo_name(*l, *v));
            }
        }
        Catalog {
            container: Container::Ubo(Box::new(source)),
            source_name,
            table: (0..names.len()).collect(),
            names,
            views,
            lights,
            filled: Vec::new(),
            width,
            height,
            format: Format::Exr,
            ignored: Vec::new(),
        }
    }

    /// The `.btf` file behind the catalogue, if it is one.
    pub fn ubo(&self) -> Option<&crate::ubo_source::UboSource> {
        match &self.container {
            Container::Ubo(u) => Some(u),
            _ => None,
        }
    }

    /// Number of views.
    pub fn view_count(&self) -> usize {
        self.views.len()
    }

    /// Number of lights.
    pub fn light_count(&self) -> usize {
        self.lights.len()
    }

    /// The file name of image `(v, l)`.
    pub fn name(&self, v: usize, l: usize) -> &str {
        &self.names[self.table[v * self.lights.len() + l]]
    }

    /// Reads and decodes the images of view `v` for every light, in light order, in parallel
    /// (texel order, linear RGB). Errors name the file.
    pub fn read_view(&self, v: usize) -> Result<Vec<Image>, Error> {
        if let Container::Ubo(u) = &self.container {
            return u.read_view(v, self.width, self.height);
        }
        let nl = self.lights.len();
        let idx: Vec<usize> = (0..nl).map(|l| self.table[v * nl + l]).collect();
        // Each file once, even when filled pairs share it.
        let mut unique = idx.clone();
        unique.sort_unstable();
        unique.dedup();
        let decoded: Vec<Result<Image, Error>> =
            unique.par_iter().map(|&k| self.decode_entry(k)).collect();
        let mut slots: Vec<Option<Image>> = Vec::with_capacity(unique.len());
        for r in decoded {
            slots.push(Some(r?));
        }
        // Uses left of each entry: its image moves out at the last one and is cloned before.
        let mut left = vec![0usize; unique.len()];
        let at: Vec<usize> = idx
            .iter()
            .map(|k| unique.binary_search(k).unwrap_or(0))
            .collect();
        for &a in &at {
            left[a] += 1;
        }
        let mut out = Vec::with_capacity(nl);
        for &a in &at {
            left[a] -= 1;
            let img = if left[a] == 0 {
                slots[a].take()
            } else {
                slots[a].clone()
            };
            out.push(img.ok_or_else(|| Error::Image {
                file: self.names[unique[a]].clone(),
                source: ImageError::Content("image taken twice".into()),
            })?);
        }
        Ok(out)
    }

    /// Reads and decodes the image of view `v` and light `l` (texel order, linear RGB): one
    /// file, nothing else. Errors name the file, or the pair when it is outside the catalogue.
    pub fn read_image(&self, v: usize, l: usize) -> Result<Image, Error> {
        let (nv, nl) = (self.views.len(), self.lights.len());
        if v >= nv || l >= nl {
            return Err(Error::Image {
                file: format!("(view {v}, light {l})"),
                source: ImageError::Content(format!(
                    "outside the catalogue's {nv} views x {nl} lights"
                )),
            });
        }
        if let Container::Ubo(u) = &self.container {
            return u.read_image(v, l, self.width, self.height);
        }
        self.decode_entry(self.table[v * nl + l])
    }

    /// Reads and decodes entry `k`, checking its size against the scan's.
    fn decode_entry(&self, k: usize) -> Result<Image, Error> {
        let name = &self.names[k];
        self.container
            .read(name)
            .map_err(|source| Error::Read {
                file: name.clone(),
                source,
            })
            .and_then(|b| {
                let (_, img) = image_io::decode(&b).map_err(|source| Error::Image {
                    file: name.clone(),
                    source,
                })?;
                if (img.width, img.height) == (self.width, self.height) {
                    Ok(img)
                } else {
                    Err(Error::Image {
                        file: name.clone(),
                        source: ImageError::Content("image size changed since the scan".into()),
                    })
                }
            })
    }
}
