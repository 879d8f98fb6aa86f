//! The plain baseline of issue 14, item 4, beside `fbtf convert` on the same classic images and
//! height map: how well each rebuilds the classic images (mean over images of the per-image mean
//! ΔE76, as `fbtf analyze reconstruction` reports it).
//!
//! The baseline is a converter as simple as it can be: the identity (`xy`) parameterization, and
//! per view one ray per classic pixel centre through the heightfield (`fbtf::vdim_cast`, the
//! surface of spec §9.5). Each pixel's linear colour is splatted with bilinear weights onto the
//! four flat texels around its hit and normalized by the summed weights; flat texels no pixel
//! reaches are filled by push-pull (`fbtf::fill::push_pull`). The rebuild looks the flat image up
//! bilinearly at the same hit. `fbtf convert` runs with its defaults (docs/masks.md: one ray per
//! pixel centre, the linear interpolant, one-texel tents where they gather enough weight, one
//! pass of back-projection, the view-consistent fill) through the same height map, and its file
//! is rebuilt through its own VDIM. Both store their flat samples in the same encoding (`--encoding`,
//! default `u8`: 8-bit sRGB, what `convert` writes for PNG input; `f16`: linear half floats),
//! so the baseline's samples are rounded as the file's are.
//!
//! Options passed to `convert`: `--rays N` (rays per texel axis), `--min-pixels P`,
//! `--defined-weight W`, `--fill views|push-pull`.
//!
//! ```sh
//! fbtf synth tricot -o m/tricot --size 64 --push-pull
//! cargo run --release -p fbtf-analyze --example splat_baseline -- m/tricot [--out OUT.fbtf] \
//!     [--encoding u8|f16] [--rays 2] [--min-pixels 0.13] [--fill views]
//! ```
//!
//! Prints one JSON line: both means, their ratio and the times.

use std::path::PathBuf;

use fbtf::vdim_cast::{CastGrid, CastSurface, cast_map};
use fbtf_analyze::lab::{delta_e, lab};
use fbtf_analyze::reconstruction::reconstruction;
use fbtf_analyze::source::{Classic, open_fbtf};
use fbtf_convert::{ConvertOptions, Meso, Relief};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let Some(dir) = args.first().map(PathBuf::from) else {
        return Err(
            "usage: splat_baseline MATERIAL_DIR [OUT.fbtf] (MATERIAL_DIR holds \
                    classic/ and height.exr, as fbtf synth writes them)"
                .into(),
        );
    };
    let tmp = tempfile::tempdir()?;
    let mut out = tmp.path().join("converted.fbtf");
    let mut opts = ConvertOptions {
        material: "baseline-comparison".into(),
        ..ConvertOptions::default()
    };
    let mut k = 1;
    while k < args.len() {
        let v = args.get(k + 1).ok_or("option without a value")?;
        match args[k].as_str() {
            "--out" => out = PathBuf::from(v),
            "--encoding" => {
                opts.encoding = match v.as_str() {
                    "u8" => fbtf::SampleEncoding::U8Srgb,
                    "f16" => fbtf::SampleEncoding::F16Linear,
                    _ => return Err(format!("--encoding {v}: expected u8 or f16").into()),
                }
            }
            "--rays" => opts.rays_per_axis = v.parse()?,
            "--min-pixels" => opts.min_pixels = Some(v.parse()?),
            "--defined-weight" => opts.defined_weight = v.parse()?,
            "--fill" => {
                opts.fill = match v.as_str() {
                    "views" => fbtf_convert::Fill::Views,
                    "push-pull" => fbtf_convert::Fill::PushPull,
                    _ => return Err(format!("--fill {v}: expected views or push-pull").into()),
                }
            }
            a => return Err(format!("unknown option {a}").into()),
        }
        k += 2;
    }
    let classic_dir = dir.join("classic");
    let catalog = fbtf_classic::scan(&classic_dir, &fbtf_classic::ImportOptions::default())?;
    let relief = Relief::HeightMap {
        path: dir.join("height.exr"),
        scale: None,
    };
    let chosen = relief.build(&catalog)?;
    let Meso::Height(hf) = &chosen.meso else {
        return Err("the height map did not give a heightfield".into());
    };
    let (w, h) = (catalog.width, catalog.height);

    // fbtf convert, defaults, the same height map
    let t = std::time::Instant::now();
    opts.meso_note = chosen.note.clone();
    fbtf_convert::convert(&catalog, &chosen.meso, &out, &opts, &|_, _, _| {})?;
    let convert_s = t.elapsed().as_secs_f64();
    let quiet = |_: usize, _: usize| {};
    let classic = Classic::open(&classic_dir)?;
    let rebuilt = Classic::rebuilt(open_fbtf(&out)?, &out)?;
    let rec = reconstruction(&classic, &rebuilt, &quiet)?;

    // the baseline
    let t = std::time::Instant::now();
    let layer = fbtf::layers::Heightfield {
        width: hf.width(),
        height: hf.height(),
        values: hf.heights().iter().map(|&z| z as f32).collect(),
    };
    let surface = CastSurface::new(&layer, None)?;
    let grid = CastGrid {
        width: w,
        height: h,
        rays: 1,
        reference_z: 0.0,
        steps: [1.0, 1.0],
    };
    let nl = catalog.light_count();
    let (mut sum, mut images) = (0.0f64, 0usize);
    for v in 0..catalog.view_count() {
        let hits = cast_map(&surface, catalog.views[v], &grid)?;
        // the four flat texels around each hit and their bilinear weights
        let corners: Vec<[(usize, f32); 4]> = hits
            .iter()
            .map(|p| {
                let fx = p[0] * w as f64 - 0.5;
                let fy = p[1] * h as f64 - 0.5;
                let (x0, y0) = (fx.floor(), fy.floor());
                let (tx, ty) = ((fx - x0) as f32, (fy - y0) as f32);
                let at = |dx: f64, dy: f64| {
                    let a = (x0 + dx).rem_euclid(w as f64) as usize;
                    let b = (y0 + dy).rem_euclid(h as f64) as usize;
                    b * w + a
                };
                [
                    (at(0.0, 0.0), (1.0 - tx) * (1.0 - ty)),
                    (at(1.0, 0.0), tx * (1.0 - ty)),
                    (at(0.0, 1.0), (1.0 - tx) * ty),
                    (at(1.0, 1.0), tx * ty),
                ]
            })
            .collect();
        let view = catalog.read_view(v)?;
        let mut weight = vec![0.0f32; w * h];
        for c in &corners {
            for &(k, wt) in c {
                weight[k] += wt;
            }
        }
        let mask: Vec<u8> = weight.iter().map(|&x| u8::from(x > 1e-6)).collect();
        let mut flat = vec![0.0f32; nl * w * h * 3];
        for (l, img) in view.iter().enumerate() {
            let f = &mut flat[l * w * h * 3..(l + 1) * w * h * 3];
            for (px, c) in img.rgb.chunks_exact(3).zip(&corners) {
                for &(k, wt) in c {
                    for ch in 0..3 {
                        f[k * 3 + ch] += wt * px[ch];
                    }
                }
            }
            for (k, &wt) in weight.iter().enumerate() {
                if wt > 1e-6 {
                    for ch in 0..3 {
                        f[k * 3 + ch] /= wt;
                    }
                }
            }
        }
        fbtf::fill::push_pull(&mut flat, &mask, w, h, 3);
        // stored as the file stores its samples (spec §7.4)
        let codes = opts.encoding.encode_linear(&flat);
        match opts.encoding {
            fbtf::SampleEncoding::U8Srgb => {
                let table = fbtf::colour::srgb8_table();
                for (x, &c) in flat.iter_mut().zip(&codes) {
                    *x = table[c as usize];
                }
            }
            _ => flat = fbtf::to_f32(fbtf::DType::F16, &codes),
        }
        for (l, img) in view.iter().enumerate() {
            let f = &flat[l * w * h * 3..(l + 1) * w * h * 3];
            let mut e = 0.0f64;
            for (px, c) in img.rgb.chunks_exact(3).zip(&corners) {
                let mut rgb = [0.0f32; 3];
                for &(k, wt) in c {
                    for ch in 0..3 {
                        rgb[ch] += wt * f[k * 3 + ch];
                    }
                }
                e += delta_e(lab(rgb), lab([px[0], px[1], px[2]]));
            }
            sum += e / (w * h) as f64;
            images += 1;
        }
    }
    let baseline = sum / images.max(1) as f64;
    let baseline_s = t.elapsed().as_secs_f64();
    println!(
        "{}",
        serde_json::json!({
            "material": dir.file_name().map(|n| n.to_string_lossy().to_string()),
            "size": [w, h],
            "images": images,
            "convert_mean": rec.per_image.mean,
            "baseline_mean": baseline,
            "convert_over_baseline": rec.per_image.mean / baseline,
            "encoding": format!("{:?}", opts.encoding),
            "rays": opts.rays_per_axis,
            "min_pixels": opts.min_pixels,
            "fill": format!("{:?}", opts.fill),
            "convert_s": convert_s,
            "baseline_s": baseline_s,
        })
    );
    Ok(())
}
