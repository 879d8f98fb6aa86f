//! The thesis's Chapter 7 on our synthetic materials: synthesize each material (ground-truth
//! Flat-BTF + classic images, undefined samples filled from their other views), measure
//! coherence, reconstruction error, ABRDF image sizes and whole-material storage, optionally
//! convert the classic images back to a Flat-BTF through the material's own mesh (what a user
//! gets from measured images), and set our numbers beside the thesis's (digest §6).

use std::path::{Path, PathBuf};
use std::time::Instant;

use fbtf_classic::ImportOptions;
use fbtf_convert::{ConvertOptions, Meso};
use fbtf_synth::{ImageFormat, Material, MaterialKind, SynthOptions, write_material};
use serde::Serialize;

use crate::Error;
use crate::abrdf::{classic_abrdfs, flat_abrdf, flat_texel_of, side_by_side};
use crate::coherence::{Coherence, coherence};
use crate::reconstruction::{Reconstruction, reconstruction};
use crate::source::{Classic, Flat};
use crate::storage::{Storage, storage};

/// The thesis's figures for one material (digest §6).
#[derive(Clone, Copy, Debug, Serialize)]
pub struct Thesis {
    /// Table 7.1, mean: BTF, FBTF (1) filled, FBTF (2) ignored.
    pub coherence_mean: [f64; 3],
    /// Table 7.1, max: BTF, FBTF (1), FBTF (2).
    pub coherence_max: [f64; 3],
    /// Table 7.3: mean, max, variance.
    pub reconstruction: [f64; 3],
    /// Table 7.2 PNG kB `(flat, classic)` for its texels 1 and 2.
    pub abrdf_png_kb: [(f64, f64); 2],
    /// Table 7.2 JPEG kB `(flat, classic)` for texels 1 and 2.
    pub abrdf_jpeg_kb: [(f64, f64); 2],
}

/// The thesis's figures for a material.
pub fn thesis(kind: MaterialKind) -> Thesis {
    match kind {
        MaterialKind::Bouton => Thesis {
            coherence_mean: [35.38, 16.87, 7.14],
            coherence_max: [41.93, 32.92, 18.89],
            reconstruction: [3.0, 8.17, 0.46],
            abrdf_png_kb: [(3.3, 3.4), (3.2, 5.2)],
            abrdf_jpeg_kb: [(10.6, 12.6), (10.6, 14.1)],
        },
        MaterialKind::Isba => Thesis {
            coherence_mean: [14.29, 8.75, 5.12],
            coherence_max: [33.14, 29.65, 9.96],
            reconstruction: [2.91, 9.56, 2.41],
            abrdf_png_kb: [(2.1, 4.8), (2.5, 5.7)],
            abrdf_jpeg_kb: [(5.3, 6.5), (7.9, 11.2)],
        },
        MaterialKind::Tricot => Thesis {
            coherence_mean: [23.20, 7.83, 1.38],
            coherence_max: [26.85, 19.46, 10.01],
            reconstruction: [5.46, 9.12, 0.30],
            abrdf_png_kb: [(3.8, 5.6), (1.4, 5.8)],
            abrdf_jpeg_kb: [(8.9, 12.9), (3.7, 12.8)],
        },
        MaterialKind::Eponge => Thesis {
            coherence_mean: [39.82, 18.95, 5.19],
            coherence_max: [41.57, 30.32, 24.8],
            reconstruction: [10.23, 15.10, 0.63],
            abrdf_png_kb: [(3.5, 5.6), (1.1, 5.9)],
            abrdf_jpeg_kb: [(9.2, 14.7), (3.4, 14.8)],
        },
    }
}

/// What to run.
#[derive(Clone, Debug)]
pub struct ReportOptions {
    /// Texels per side (the thesis: 256).
    pub size: usize,
    /// Materials, in order.
    pub materials: Vec<MaterialKind>,
    /// Where the materials are synthesized (one folder each).
    pub work_dir: PathBuf,
    /// Also convert the classic images to a Flat-BTF with the material's mesh and measure it.
    pub convert: bool,
    /// The two ABRDF texels as fractions of the tile `(x, y)`.
    pub abrdf_texels: [(f64, f64); 2],
    /// Random seed of the synthesis.
    pub seed: u64,
    /// Luminance component counts of the rate–distortion curve of the ground truth, flat and
    /// classic space (empty: not measured).
    pub rate_distortion: Vec<usize>,
}

impl ReportOptions {
    /// The thesis's setting: 256×256, 81×81 directions, the four materials, with conversion.
    pub fn new(work_dir: &Path) -> Self {
        ReportOptions {
            size: 256,
            materials: MaterialKind::ALL.to_vec(),
            work_dir: work_dir.to_path_buf(),
            convert: true,
            abrdf_texels: [(0.3, 0.3), (0.6, 0.55)],
            seed: 1,
            rate_distortion: vec![8, 32],
        }
    }
}

/// PNG and JPEG sizes (bytes) of one texel's ABRDF images.
#[derive(Clone, Debug, Serialize)]
pub struct AbrdfSizes {
    /// Reference texel `(i, j)`.
    pub texel: (usize, usize),
    /// Its flat texel.
    pub flat_texel: (usize, usize),
    /// Classic `(png, jpeg)`.
    pub classic: (usize, usize),
    /// Flat `(png, jpeg)`.
    pub flat: (usize, usize),
    /// Undefined rows of the flat ABRDF.
    pub undefined_rows: usize,
}

/// Measurements of a Flat-BTF converted from the classic images.
#[derive(Clone, Debug, Serialize)]
pub struct Converted {
    /// The file.
    pub file: PathBuf,
    /// Conversion seconds.
    pub seconds: f64,
    /// Coherence (classic = the synthesized images).
    pub coherence: Coherence,
    /// Classic images rebuilt from the converted file vs the synthesized ones.
    pub reconstruction: Reconstruction,
    /// Stored sizes.
    pub storage: Storage,
}

/// Everything measured on one material.
#[derive(Clone, Debug, Serialize)]
pub struct MaterialReport {
    /// Material name.
    pub material: String,
    /// Texels per side.
    pub size: usize,
    /// Views × lights.
    pub directions: (usize, usize),
    /// Folder of the synthesized material (pictures in `pictures/`: σ images, ABRDF images).
    pub dir: PathBuf,
    /// Synthesis seconds.
    pub synth_seconds: f64,
    /// Coherence of the classic images and the ground-truth Flat-BTF.
    pub coherence: Coherence,
    /// Classic images rebuilt from the ground truth vs the synthesized ones.
    pub reconstruction: Reconstruction,
    /// ABRDF image sizes at two texels (ground truth vs classic images).
    pub abrdf: Vec<AbrdfSizes>,
    /// Stored sizes, ground truth vs classic images.
    pub storage: Storage,
    /// The converted Flat-BTF, when asked.
    pub converted: Option<Converted>,
    /// Mean ambient-occlusion estimate (eq. 4.3) of the classic images per view elevation
    /// `(θ, mean A)`; the images are in `pictures/ao/`.
    pub ao_per_theta: Vec<(f64, f64)>,
    /// The VDIM-grid sampling experiment (Fig. 8.4) on the material's mesostructure; the plot is
    /// `pictures/vdim-sampling.png`.
    pub vdim_sampling: crate::vdim_sampling::SamplingReport,
    /// The factorized codec on the ground truth, flat vs classic space (`rate_distortion`).
    pub rate_distortion: Option<crate::rate_distortion::RateDistortion>,
    /// The thesis's figures.
    pub thesis: Thesis,
    /// Analysis seconds (everything but synthesis and conversion).
    pub analysis_seconds: f64,
}

/// Synthesizes and measures one material. `log` gets a line per stage.
pub fn material_report(
    kind: MaterialKind,
    opts: &ReportOptions,
    log: &(dyn Fn(&str) + Sync),
) -> Result<MaterialReport, Error> {
    let name = kind.name();
    let dir = opts.work_dir.join(name);
    let mut so = SynthOptions::new(opts.size);
    so.push_pull = true;
    so.seed = opts.seed;
    log(&format!(
        "{name}: synthesizing {}x{}, {}x{} directions",
        opts.size,
        opts.size,
        so.views.len(),
        so.lights.len()
    ));
    let t = Instant::now();
    let material = Material::new(kind, so.relief(), so.seed);
    let synth = write_material(
        &material,
        &so,
        ImageFormat::Png,
        &dir,
        &format!(
            "fbtf analyze report --size {} (fbtf synth {name} --push-pull)",
            opts.size
        ),
        &|_: &str, _: usize, _: usize| {},
    )
    .map_err(|e| Error::context(format!("synthesizing {name}"), Error::Synth(e)))?;
    let synth_seconds = t.elapsed().as_secs_f64();
    let t_an = Instant::now();
    let quiet = |_: usize, _: usize| {};
    let classic = Classic::open(&synth.classic_dir)?;
    let flat = Flat::open(&synth.fbtf)?;
    log(&format!("{name}: coherence"));
    let (coh, maps) = coherence(&classic, &flat, &quiet)?;
    let pictures = dir.join("pictures");
    maps.write_pngs(&pictures)?;
    log(&format!("{name}: reconstruction"));
    let rebuilt = Classic::rebuilt(crate::source::open_fbtf(&synth.fbtf)?, &synth.fbtf)?;
    let rec = reconstruction(&classic, &rebuilt, &quiet)?;
    log(&format!("{name}: ABRDF images"));
    let texels: Vec<(usize, usize)> = opts
        .abrdf_texels
        .iter()
        .map(|&(fx, fy)| {
            let at = |f: f64| ((f * opts.size as f64) as usize).min(opts.size - 1);
            (at(fx), at(fy))
        })
        .collect();
    let classic_abrdfs = classic_abrdfs(&classic, &flat.views(), &flat.lights(), &texels)?;
    let mut abrdf = Vec::new();
    for (k, (&(i, j), c)) in texels.iter().zip(&classic_abrdfs).enumerate() {
        let (a, b) = flat_texel_of(&flat.reader, i, j)?;
        let f = flat_abrdf(&flat, a, b)?;
        let p = pictures.join(format!("abrdf-texel{}-{i}-{j}.png", k + 1));
        side_by_side(c, &f, 4)
            .save(&p)
            .map_err(|source| Error::Image {
                what: p.display().to_string(),
                source,
            })?;
        abrdf.push(AbrdfSizes {
            texel: (i, j),
            flat_texel: (a, b),
            classic: (c.png()?.len(), c.jpeg()?.len()),
            flat: (f.png()?.len(), f.jpeg()?.len()),
            undefined_rows: f.defined.iter().filter(|d| !**d).count(),
        });
    }
    log(&format!("{name}: storage"));
    let sto = storage(&classic, &flat, &quiet)?;
    log(&format!("{name}: ambient occlusion"));
    let ao_input = crate::ao::AoInput::open(&synth.classic_dir)?;
    let ao = crate::ao::write_ao(
        &ao_input,
        &[],
        &pictures.join("ao"),
        &crate::ao::AoOptions {
            stretch: true,
            ..crate::ao::AoOptions::default()
        },
    )?;
    let ao_per_theta = ao.rings.iter().map(|r| (r.theta, r.mean)).collect();
    log(&format!("{name}: VDIM grid sampling"));
    let surface = crate::vdim_sampling::file_surface(&synth.fbtf)?;
    let mut sopts = crate::vdim_sampling::SamplingOptions::new(opts.size);
    sopts.vdim.reference_z = surface.reference_z;
    sopts.flat_size = surface.flat;
    let vs = crate::vdim_sampling::vdim_sampling(&surface.tracer, &sopts)?;
    let plot = pictures.join("vdim-sampling.png");
    std::fs::write(&plot, crate::vdim_sampling::plot(&vs).to_png()?)
        .map_err(|e| Error::io(&plot, e))?;
    let mut analysis_seconds = t_an.elapsed().as_secs_f64();
    let converted = if opts.convert {
        log(&format!(
            "{name}: converting the classic images with {name}.obj"
        ));
        let obj = synth
            .mesh_obj
            .clone()
            .ok_or_else(|| Error::input(format!("{name}: synth wrote no mesh")))?;
        let t = Instant::now();
        let catalog = fbtf_classic::scan(&synth.classic_dir, &ImportOptions::default())
            .map_err(|e| Error::in_file(&synth.classic_dir, Error::classic(e)))?;
        let bytes = std::fs::read(&obj).map_err(|e| Error::io(&obj, e))?;
        let (mesh, uv) = fbtf_convert::meso::parse_obj(&bytes)
            .map_err(|e| Error::in_file(&obj, Error::classic(e)))?;
        let file = dir.join(format!("{name}-converted.fbtf"));
        fbtf_convert::convert(
            &catalog,
            &Meso::Mesh(mesh, uv),
            &file,
            &ConvertOptions {
                material: name.to_string(),
                command: format!("fbtf convert classic --mesh {name}.obj"),
                meso_note: format!("mesh {name}.obj"),
                ..ConvertOptions::default()
            },
            &|_, _, _| {},
        )
        .map_err(Error::classic)?;
        let seconds = t.elapsed().as_secs_f64();
        let t = Instant::now();
        let cflat = Flat::open(&file)?;
        log(&format!("{name}: measuring the converted file"));
        let (ccoh, _) = coherence(&classic, &cflat, &quiet)?;
        let crebuilt = Classic::rebuilt(crate::source::open_fbtf(&file)?, &file)?;
        let crec = reconstruction(&classic, &crebuilt, &quiet)?;
        let csto = storage(&classic, &cflat, &quiet)?;
        analysis_seconds += t.elapsed().as_secs_f64();
        Some(Converted {
            file,
            seconds,
            coherence: ccoh,
            reconstruction: crec,
            storage: csto,
        })
    } else {
        None
    };
    let rate_distortion = if opts.rate_distortion.is_empty() {
        None
    } else {
        log(&format!("{name}: rate-distortion of the factorized codec"));
        let t = Instant::now();
        let rd = crate::rate_distortion::rate_distortion(
            &synth.fbtf,
            &classic,
            &[fbtf_compress::Space::Flat, fbtf_compress::Space::Classic],
            &opts.rate_distortion,
            &|_| {},
        )?;
        analysis_seconds += t.elapsed().as_secs_f64();
        Some(rd)
    };
    Ok(MaterialReport {
        rate_distortion,
        material: name.to_string(),
        size: opts.size,
        directions: (so.views.len(), so.lights.len()),
        dir,
        synth_seconds,
        coherence: coh,
        reconstruction: rec,
        abrdf,
        storage: sto,
        converted,
        thesis: thesis(kind),
        analysis_seconds,
        ao_per_theta,
        vdim_sampling: vs,
    })
}

fn holds(ok: bool) -> &'static str {
    if ok { "holds" } else { "**does not hold**" }
}

/// The claims the issue asks us to check, per material: `(claim, holds, detail)`.
pub fn claims(r: &MaterialReport) -> Vec<(String, bool, String)> {
    let c = &r.coherence;
    let mut out = vec![
        (
            "mean coherence σ reduced by ≥ 50% (filled)".to_string(),
            c.ratio_mean_filled <= 0.5,
            format!("Flat/classic {:.2}", c.ratio_mean_filled),
        ),
        (
            "mean coherence σ reduced by ≥ 66% (ignored)".to_string(),
            c.ratio_mean_ignored <= 0.34,
            format!("Flat/classic {:.2}", c.ratio_mean_ignored),
        ),
        (
            "mean reconstruction error ≤ the thesis's".to_string(),
            r.reconstruction.per_image.mean <= r.thesis.reconstruction[0],
            format!(
                "{:.2} vs {:.2}",
                r.reconstruction.per_image.mean, r.thesis.reconstruction[0]
            ),
        ),
    ];
    if let Some(cv) = &r.converted {
        let c = &cv.coherence;
        out.push((
            "converted: mean σ reduced by ≥ 50% (filled)".to_string(),
            c.ratio_mean_filled <= 0.5,
            format!("Flat/classic {:.2}", c.ratio_mean_filled),
        ));
        out.push((
            "converted: mean σ reduced by ≥ 66% (ignored)".to_string(),
            c.ratio_mean_ignored <= 0.34,
            format!("Flat/classic {:.2}", c.ratio_mean_ignored),
        ));
        out.push((
            "converted: mean reconstruction error ≤ the thesis's".to_string(),
            cv.reconstruction.per_image.mean <= r.thesis.reconstruction[0],
            format!(
                "{:.2} vs {:.2}",
                cv.reconstruction.per_image.mean, r.thesis.reconstruction[0]
            ),
        ));
    }
    // The codec's targets (issue 13), where the curve measured them.
    if let Some(t) = r.rate_distortion.as_ref().map(|d| &d.targets) {
        if t.classic32_mean.is_some() {
            out.push((
                "codec: flat space ≤ 0.5× classic space's bytes at classic-32's error".to_string(),
                t.flat_over_classic_at_equal_error.is_some_and(|x| x <= 0.5),
                t.flat_over_classic_at_equal_error
                    .map_or("no flat point reaches that error".into(), |x| {
                        format!("{x:.2}×")
                    }),
            ));
        }
        out.push((
            "codec: ≥ 100:1 within 1.0 ΔE of the lossless rebuild".to_string(),
            t.ratio_within_1_of_lossless.is_some_and(|x| x >= 100.0),
            t.ratio_within_1_of_lossless
                .map_or("no flat point within it".into(), |x| format!("{x:.0}:1")),
        ));
    }
    out
}

fn kb(b: usize) -> f64 {
    b as f64 / 1000.0
}

fn mib(b: u64) -> f64 {
    b as f64 / (1u64 << 20) as f64
}

/// The report as Markdown: our numbers beside the thesis's.
pub fn markdown(reports: &[MaterialReport]) -> String {
    use std::fmt::Write as _;
    let mut s = String::new();
    let names: Vec<&str> = reports.iter().map(|r| r.material.as_str()).collect();
    let head = |s: &mut String, first: &str| {
        let _ = writeln!(s, "| {first} | {} |", names.join(" | "));
        let _ = writeln!(s, "|---|{}", "---|".repeat(names.len()));
    };
    let row = |s: &mut String, label: &str, f: &dyn Fn(&MaterialReport) -> String| {
        let cells: Vec<String> = reports.iter().map(f).collect();
        let _ = writeln!(s, "| {label} | {} |", cells.join(" | "));
    };
    if let Some(r) = reports.first() {
        let _ = writeln!(
            s,
            "Materials synthesized at {}x{} texels, {}x{} directions, undefined samples filled \
             from their other views. Each cell: ours / thesis.\n",
            r.size, r.size, r.directions.0, r.directions.1
        );
    }
    let _ = writeln!(
        s,
        "### Table 7.1 — appearance coherence (σ, CIE76 ΔE; see `fbtf_analyze::coherence`)\n"
    );
    head(&mut s, "");
    let pair = |a: f64, b: f64| format!("{a:.2} / {b:.2}");
    row(&mut s, "mean, BTF", &|r| {
        pair(r.coherence.classic.mean, r.thesis.coherence_mean[0])
    });
    row(&mut s, "mean, FBTF (1) filled", &|r| {
        pair(r.coherence.flat_filled.mean, r.thesis.coherence_mean[1])
    });
    row(&mut s, "mean, FBTF (2) ignored", &|r| {
        pair(r.coherence.flat_ignored.mean, r.thesis.coherence_mean[2])
    });
    row(&mut s, "max, BTF", &|r| {
        pair(r.coherence.classic.max, r.thesis.coherence_max[0])
    });
    row(&mut s, "max, FBTF (1)", &|r| {
        pair(r.coherence.flat_filled.max, r.thesis.coherence_max[1])
    });
    row(&mut s, "max, FBTF (2)", &|r| {
        pair(r.coherence.flat_ignored.max, r.thesis.coherence_max[2])
    });
    let ratio = |r: &MaterialReport, k: usize| -> f64 {
        let t = &r.thesis;
        match k {
            0 => t.coherence_mean[1] / t.coherence_mean[0],
            1 => t.coherence_mean[2] / t.coherence_mean[0],
            2 => t.coherence_max[1] / t.coherence_max[0],
            _ => t.coherence_max[2] / t.coherence_max[0],
        }
    };
    row(&mut s, "ratio mean, filled", &|r| {
        pair(r.coherence.ratio_mean_filled, ratio(r, 0))
    });
    row(&mut s, "ratio mean, ignored", &|r| {
        pair(r.coherence.ratio_mean_ignored, ratio(r, 1))
    });
    row(&mut s, "ratio max, filled", &|r| {
        pair(r.coherence.ratio_max_filled, ratio(r, 2))
    });
    row(&mut s, "ratio max, ignored", &|r| {
        pair(r.coherence.ratio_max_ignored, ratio(r, 3))
    });
    if reports.iter().any(|r| r.converted.is_some()) {
        let conv = |r: &MaterialReport, f: &dyn Fn(&Coherence) -> f64| {
            r.converted
                .as_ref()
                .map_or("–".to_string(), |c| format!("{:.2}", f(&c.coherence)))
        };
        row(&mut s, "converted: mean FBTF (1)", &|r| {
            conv(r, &|c| c.flat_filled.mean)
        });
        row(&mut s, "converted: mean FBTF (2)", &|r| {
            conv(r, &|c| c.flat_ignored.mean)
        });
        row(&mut s, "converted: ratio mean filled", &|r| {
            conv(r, &|c| c.ratio_mean_filled)
        });
        row(&mut s, "converted: ratio mean ignored", &|r| {
            conv(r, &|c| c.ratio_mean_ignored)
        });
    }
    let _ = writeln!(
        s,
        "\n### Table 7.3 — reconstruction error (per-image mean ΔE76: mean, max, variance)\n"
    );
    head(&mut s, "");
    row(&mut s, "mean", &|r| {
        pair(r.reconstruction.per_image.mean, r.thesis.reconstruction[0])
    });
    row(&mut s, "max", &|r| {
        pair(r.reconstruction.per_image.max, r.thesis.reconstruction[1])
    });
    row(&mut s, "variance", &|r| {
        pair(
            r.reconstruction.per_image.variance,
            r.thesis.reconstruction[2],
        )
    });
    row(&mut s, "per sample: mean / max / p95", &|r| {
        let p = &r.reconstruction.samples;
        format!("{:.2} / {:.1} / {:.2}", p.mean, p.max, p.p95)
    });
    if reports.iter().any(|r| r.converted.is_some()) {
        row(&mut s, "converted: mean / max / variance", &|r| {
            r.converted.as_ref().map_or("–".to_string(), |c| {
                let p = &c.reconstruction.per_image;
                format!("{:.2} / {:.2} / {:.2}", p.mean, p.max, p.variance)
            })
        });
    }
    let _ = writeln!(
        s,
        "\n### Table 7.2 — ABRDF image sizes (kB), Flat-BTF < classic, ours / thesis\n"
    );
    head(&mut s, "");
    for k in 0..2 {
        row(&mut s, &format!("PNG, texel {}", k + 1), &|r| {
            let a = &r.abrdf[k];
            let t = r.thesis.abrdf_png_kb[k];
            format!(
                "{:.1} < {:.1} / {:.1} < {:.1}",
                kb(a.flat.0),
                kb(a.classic.0),
                t.0,
                t.1
            )
        });
    }
    for k in 0..2 {
        row(&mut s, &format!("JPEG q100, texel {}", k + 1), &|r| {
            let a = &r.abrdf[k];
            let t = r.thesis.abrdf_jpeg_kb[k];
            format!(
                "{:.1} < {:.1} / {:.1} < {:.1}",
                kb(a.flat.1),
                kb(a.classic.1),
                t.0,
                t.1
            )
        });
    }
    let _ = writeln!(
        s,
        "\n### Beyond the thesis — the whole material on disk (MiB, same codecs and chunk grid)\n"
    );
    head(&mut s, "");
    row(&mut s, "classic BTF", &|r| {
        format!("{:.2}", mib(r.storage.classic_reflectance))
    });
    row(&mut s, "Flat-BTF + VDIM + masks", &|r| {
        format!(
            "{:.2} ({:.2} + {:.2} + {:.3})",
            mib(r.storage.flat_total),
            mib(r.storage.flat_reflectance),
            mib(r.storage.flat_vdim),
            mib(r.storage.flat_masks)
        )
    });
    row(&mut s, "Flat / classic", &|r| {
        format!("{:.3}", r.storage.ratio)
    });
    if reports.iter().any(|r| r.converted.is_some()) {
        row(&mut s, "converted Flat / classic", &|r| {
            r.converted
                .as_ref()
                .map_or("–".to_string(), |c| format!("{:.3}", c.storage.ratio))
        });
    }
    if let Some(first) = reports.first() {
        let _ = writeln!(
            s,
            "\n### Fig. 8.4 — VDIM grid interpolation vs ray casting ({} random views, mean error in \
             flat texels; overall / θ 70–80°)\n",
            first.vdim_sampling.views.len()
        );
        head(&mut s, "grid");
        for (k, g) in first.vdim_sampling.grids.iter().enumerate() {
            row(&mut s, &g.grid, &|r| {
                r.vdim_sampling.grids.get(k).map_or("–".into(), |g| {
                    let last = g.bins.iter().rev().find(|b| b.views > 0);
                    format!(
                        "{:.3} / {}",
                        g.overall.mean,
                        last.map_or("–".into(), |b| format!("{:.3}", b.stats.mean))
                    )
                })
            });
        }
        let _ = writeln!(
            s,
            "\n### Fig. 4.3 — ambient-occlusion estimate (eq. 4.3), mean A of the classic images per θv\n"
        );
        head(&mut s, "θv");
        for (k, (theta, _)) in first.ao_per_theta.iter().enumerate() {
            row(&mut s, &format!("{theta}°"), &|r| {
                r.ao_per_theta
                    .get(k)
                    .map_or("–".into(), |(_, a)| format!("{a:.3}"))
            });
        }
    }
    if reports.iter().any(|r| r.rate_distortion.is_some()) {
        let _ = writeln!(
            s,
            "\n### Compression — the factorized codec in flat vs classic space (ground truth; \
             mean ΔE76 of the rebuilt classic images against the rendered ones / file MiB of \
             the layers a renderer reads, flat space's offsets cast from the mesostructure \
             where they can be; see `docs/compression.md`)\n"
        );
        head(&mut s, "");
        let mib = |b: u64| b as f64 / (1024.0 * 1024.0);
        row(&mut s, "lossless", &|r| {
            r.rate_distortion.as_ref().map_or("–".into(), |d| {
                format!("{:.2} / {:.1}", d.lossless_mean, mib(d.lossless_bytes))
            })
        });
        let counts: Vec<(fbtf_compress::Space, Vec<usize>)> = reports
            .iter()
            .find_map(|r| r.rate_distortion.as_ref())
            .map(|d| {
                d.points
                    .iter()
                    .map(|p| (p.space, p.components.clone()))
                    .collect()
            })
            .unwrap_or_default();
        for (space, comps) in counts {
            row(
                &mut s,
                &format!("{space:?} {comps:?}").to_lowercase(),
                &|r| {
                    r.rate_distortion
                        .as_ref()
                        .and_then(|d| {
                            d.points
                                .iter()
                                .find(|p| p.space == space && p.components == comps)
                        })
                        .map_or("–".into(), |p| {
                            format!(
                                "{:.2} / {:.2} ({:.0}:1)",
                                p.mean,
                                mib(p.bytes),
                                p.ratio_raw8
                            )
                        })
                },
            );
        }
    }
    let _ = writeln!(s, "\n### Claims\n");
    for r in reports {
        for (claim, ok, detail) in claims(r) {
            let _ = writeln!(s, "- {}: {claim}: {} ({detail})", r.material, holds(ok));
        }
    }
    s
}
