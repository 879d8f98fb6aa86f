//! JPEG decoders side by side on the same images, one core, printed as a table: the converter's
//! path (`fbtf_classic::image_io::decode`: 8-bit RGB to linear `f32` in texel order), the `image`
//! crate's decoder to 8-bit RGB, zune-jpeg called directly, libjpeg-turbo through the `turbojpeg`
//! crate (with `--features turbojpeg`), and Pillow (with `--pil PYTHON`, running
//! `benches/pil_jpeg.py` on the same input). Then the converter's path on all threads over the
//! whole input: the bare-decode baseline of `fbtf convert`.
//!
//! ```sh
//! cargo bench -p fbtf-classic --bench jpeg -- BTF.zip --pil .venv/bin/python
//! cargo bench -p fbtf-classic --bench jpeg --features turbojpeg -- BTF.zip --pil python3
//! cargo bench -p fbtf-classic --bench jpeg        # 324 generated 256² JPEGs (quality 95)
//! ```
//!
//! `INPUT` is a zip or folder of JPEG files (e.g. `fbtf synth tricot --size 256 --format jpg`,
//! zipped); `--repeat N` (default 3) runs each decoder N times over all images and keeps the best
//! run. The decoders must agree: each one's 8-bit output is compared with zune-jpeg's and the
//! largest difference is printed (decoders may round the IDCT and colour conversion differently).

use std::io::Read;
use std::path::Path;
use std::process::Command;
use std::time::Instant;

use rayon::prelude::*;
use zune_core::bytestream::ZCursor;
use zune_core::colorspace::ColorSpace;
use zune_core::options::DecoderOptions;

/// Every `.jpg`/`.jpeg` of a zip or folder, in name order.
fn load(path: &Path) -> Vec<Vec<u8>> {
    let is_jpeg = |n: &str| {
        let n = n.to_ascii_lowercase();
        n.ends_with(".jpg") || n.ends_with(".jpeg")
    };
    let mut out: Vec<(String, Vec<u8>)> = Vec::new();
    if path.is_dir() {
        let mut stack = vec![path.to_path_buf()];
        while let Some(d) = stack.pop() {
            for e in std::fs::read_dir(&d).expect("readable folder").flatten() {
                let p = e.path();
                if p.is_dir() {
                    stack.push(p);
                } else if is_jpeg(&p.to_string_lossy()) {
                    out.push((
                        p.to_string_lossy().into(),
                        std::fs::read(&p).expect("readable file"),
                    ));
                }
            }
        }
    } else {
        let f = std::fs::File::open(path).expect("readable zip");
        let mut z = zip::ZipArchive::new(f).expect("a zip");
        for k in 0..z.len() {
            let mut e = z.by_index(k).expect("zip entry");
            if is_jpeg(e.name()) {
                let mut b = Vec::new();
                e.read_to_end(&mut b).expect("readable entry");
                out.push((e.name().into(), b));
            }
        }
    }
    out.sort();
    out.into_iter().map(|(_, b)| b).collect()
}

/// 324 generated 256² JPEGs at quality 95 (the quality of `fbtf synth --format jpg`): smooth
/// shading, a weave-like pattern and noise, so that the entropy decoder has work to do.
fn generated() -> Vec<Vec<u8>> {
    let n = 256u32;
    let mut state = 7u32;
    (0..324)
        .map(|k| {
            let img = image::RgbImage::from_fn(n, n, |x, y| {
                state = state.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
                let noise = (state >> 27) as f32;
                let (fx, fy) = (x as f32 / n as f32, y as f32 / n as f32);
                let weave = ((fx * 40.0 + k as f32 * 0.1).sin() * (fy * 36.0).cos()).abs();
                let shade = 0.3 + 0.7 * (1.0 - (fx - 0.5).powi(2) - (fy - 0.5).powi(2));
                let v = |c: f32| (c * shade * weave * 230.0 + noise).clamp(0.0, 255.0) as u8;
                image::Rgb([v(1.0), v(0.8), v(0.6)])
            });
            let mut out = Vec::new();
            image::codecs::jpeg::JpegEncoder::new_with_quality(&mut out, 95)
                .encode_image(&img)
                .expect("encodable");
            out
        })
        .collect()
}

fn zune_rgb8(b: &[u8]) -> Vec<u8> {
    let opts = DecoderOptions::default().jpeg_set_out_colorspace(ColorSpace::RGB);
    zune_jpeg::JpegDecoder::new_with_options(ZCursor::new(b), opts)
        .decode()
        .expect("decodable")
}

fn image_rgb8(b: &[u8]) -> Vec<u8> {
    image::load_from_memory_with_format(b, image::ImageFormat::Jpeg)
        .expect("decodable")
        .into_rgb8()
        .into_raw()
}

#[cfg(feature = "turbojpeg")]
fn turbo_rgb8(b: &[u8]) -> Vec<u8> {
    turbojpeg::decompress(b, turbojpeg::PixelFormat::RGB)
        .expect("decodable")
        .pixels
}

struct Row {
    name: String,
    ms: f64,
    /// Largest difference in 8-bit levels from zune-jpeg's output (`None`: not comparable).
    diff: Option<u8>,
}

/// Best of `repeat` runs of `f` over every image, in ms per image.
fn time_each(blobs: &[Vec<u8>], repeat: usize, mut f: impl FnMut(&[u8])) -> f64 {
    (0..repeat)
        .map(|_| {
            let t = Instant::now();
            for b in blobs {
                f(b);
            }
            t.elapsed().as_secs_f64() * 1e3 / blobs.len() as f64
        })
        .fold(f64::INFINITY, f64::min)
}

fn max_diff(a: &[u8], b: &[u8]) -> u8 {
    assert_eq!(a.len(), b.len(), "decoders disagree on the size");
    a.iter()
        .zip(b)
        .map(|(x, y)| x.abs_diff(*y))
        .max()
        .unwrap_or(0)
}

/// The largest difference of `f`'s output from zune-jpeg's over a sample of the images.
fn diff_of(blobs: &[Vec<u8>], f: impl Fn(&[u8]) -> Vec<u8>) -> u8 {
    let step = (blobs.len() / 16).max(1);
    blobs
        .iter()
        .step_by(step)
        .map(|b| max_diff(&f(b), &zune_rgb8(b)))
        .max()
        .unwrap_or(0)
}

fn main() {
    let mut args: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| a != "--bench")
        .collect();
    let mut take = |flag: &str| {
        let k = args.iter().position(|a| a == flag)?;
        let v = args.get(k + 1).cloned();
        args.drain(k..(k + 2).min(args.len()));
        v
    };
    let python = take("--pil");
    let repeat: usize = take("--repeat").and_then(|s| s.parse().ok()).unwrap_or(3);
    let input = args.first().cloned();
    let blobs = match &input {
        Some(p) => load(Path::new(p)),
        None => generated(),
    };
    assert!(!blobs.is_empty(), "no JPEG files in the input");
    let (w, h) = {
        let d = image::load_from_memory(&blobs[0]).expect("decodable");
        (d.width() as usize, d.height() as usize)
    };
    let bytes: usize = blobs.iter().map(Vec::len).sum();
    println!(
        "{} JPEG images of {w}×{h} ({:.1} kB each on average) from {}, best of {repeat} runs, one core",
        blobs.len(),
        bytes as f64 / blobs.len() as f64 / 1e3,
        input.as_deref().unwrap_or("the generated set"),
    );

    let mut rows = Vec::new();
    let ms = time_each(&blobs, repeat, |b| {
        std::hint::black_box(fbtf_classic::image_io::decode(b).expect("decodable"));
    });
    rows.push(Row {
        name: "fbtf-classic image_io::decode (linear f32, texel order)".into(),
        ms,
        diff: None,
    });
    let ms = time_each(&blobs, repeat, |b| {
        std::hint::black_box(image_rgb8(b));
    });
    rows.push(Row {
        name: "image 0.25 → RGB8 (zune-jpeg inside)".into(),
        ms,
        diff: Some(diff_of(&blobs, image_rgb8)),
    });
    let ms = time_each(&blobs, repeat, |b| {
        std::hint::black_box(zune_rgb8(b));
    });
    rows.push(Row {
        name: "zune-jpeg 0.5 direct → RGB8".into(),
        ms,
        diff: Some(0),
    });
    #[cfg(feature = "turbojpeg")]
    {
        let ms = time_each(&blobs, repeat, |b| {
            std::hint::black_box(turbo_rgb8(b));
        });
        rows.push(Row {
            name: "libjpeg-turbo 3.1 (turbojpeg crate) → RGB8".into(),
            ms,
            diff: Some(diff_of(&blobs, turbo_rgb8)),
        });
    }
    if let Some(py) = &python {
        match run_pil(py, input.as_deref(), &blobs, repeat) {
            Ok((name, ms)) => rows.push(Row {
                name,
                ms,
                diff: None,
            }),
            Err(e) => eprintln!("PIL not measured: {e}"),
        }
    }

    let reference = rows
        .iter()
        .find(|r| r.name.starts_with("Pillow"))
        .map(|r| r.ms);
    println!();
    println!("| decoder | ms / image | Mpixel/s | vs Pillow | max diff from zune-jpeg (levels) |");
    println!("|---|---:|---:|---:|---:|");
    for r in &rows {
        println!(
            "| {} | {:.3} | {:.1} | {} | {} |",
            r.name,
            r.ms,
            (w * h) as f64 / r.ms / 1e3,
            reference.map_or("–".into(), |p| format!("{:.2}×", r.ms / p)),
            r.diff.map_or("–".into(), |d| d.to_string()),
        );
    }

    // The bare-decode baseline: every image through the converter's path, on all threads.
    let t = Instant::now();
    blobs.par_iter().for_each(|b| {
        std::hint::black_box(fbtf_classic::image_io::decode(b).expect("decodable"));
    });
    println!(
        "\nall {} images through image_io::decode on {} threads: {:.2} s",
        blobs.len(),
        rayon::current_num_threads(),
        t.elapsed().as_secs_f64()
    );
}

/// Pillow on the same images: `benches/pil_jpeg.py` on the input (or, for the generated set, on a
/// temporary folder of it). Its last line is `pil V libjpeg-turbo V images N ms_per_image M`.
fn run_pil(
    python: &str,
    input: Option<&str>,
    blobs: &[Vec<u8>],
    repeat: usize,
) -> Result<(String, f64), String> {
    let tmp;
    let path = match input {
        Some(p) => p.to_string(),
        None => {
            tmp = tempfile::tempdir().map_err(|e| e.to_string())?;
            for (k, b) in blobs.iter().enumerate() {
                std::fs::write(tmp.path().join(format!("{k:04}.jpg")), b)
                    .map_err(|e| e.to_string())?;
            }
            tmp.path().to_string_lossy().into_owned()
        }
    };
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("benches/pil_jpeg.py");
    let out = Command::new(python)
        .arg(&script)
        .arg(&path)
        .args(["--repeat", &repeat.to_string()])
        .output()
        .map_err(|e| format!("{python}: {e}"))?;
    if !out.status.success() {
        return Err(String::from_utf8_lossy(&out.stderr).into_owned());
    }
    let text = String::from_utf8_lossy(&out.stdout);
    let line = text.lines().last().ok_or("no output")?;
    let f: Vec<&str> = line.split_whitespace().collect();
    match f.as_slice() {
        [
            "pil",
            pv,
            "libjpeg-turbo",
            tv,
            "images",
            n,
            "ms_per_image",
            ms,
        ] => {
            if n.parse::<usize>().ok() != Some(blobs.len()) {
                return Err(format!(
                    "Pillow decoded {n} images, expected {}",
                    blobs.len()
                ));
            }
            let ms: f64 = ms.parse().map_err(|_| format!("bad line {line:?}"))?;
            Ok((format!("Pillow {pv} (libjpeg-turbo {tv}) → RGB"), ms))
        }
        _ => Err(format!("unexpected output {line:?}")),
    }
}
