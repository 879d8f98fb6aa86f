//! Writing a synthesized material: the `.fbtf` ground truth, the classic images with UBO2003
//! names, the height map and a README.

use std::fs;
use std::path::{Path, PathBuf};
use std::time::Instant;

use fbtf::{
    ArrayId, ArraySpec, DType, DirectionSet, Metadata, Provenance, Resolution, SampleEncoding,
    Samples, Writer, layers,
};
use fbtf_meso::{Direction, SubTexel, Vdim, VdimGrid, VdimOptions, build_vdim, build_vdim_grid};
use rayon::prelude::*;

use crate::material::Material;
use fbtf::colour::linear_to_srgb8;

use crate::render::{Scene, SceneError, SynthOptions};

/// Image file format of the classic BTF.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ImageFormat {
    /// 8-bit sRGB PNG.
    Png,
    /// 8-bit sRGB JPEG (quality 95).
    Jpg,
    /// Linear 32-bit float OpenEXR.
    Exr,
}

impl ImageFormat {
    /// The file extension.
    pub fn extension(self) -> &'static str {
        match self {
            ImageFormat::Png => "png",
            ImageFormat::Jpg => "jpg",
            ImageFormat::Exr => "exr",
        }
    }
}

impl std::str::FromStr for ImageFormat {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s.to_ascii_lowercase().as_str() {
            "png" => Ok(ImageFormat::Png),
            "jpg" | "jpeg" => Ok(ImageFormat::Jpg),
            "exr" => Ok(ImageFormat::Exr),
            _ => Err(format!("unknown image format '{s}' (png, jpg, exr)")),
        }
    }
}

/// The UBO2003 file name of the image for a light and a view: `tl015 pl060 tv030 pv090.EXT`
/// ([`fbtf_classic::ubo_name`]: whole degrees in 3 digits, decimals kept, single spaces).
pub fn ubo_name(light: Direction, view: Direction, ext: &str) -> String {
    format!("{}.{ext}", fbtf_classic::ubo_name(light, view))
}

/// Where things went and what it cost.
#[derive(Clone, Debug, Default)]
pub struct Report {
    /// The `.fbtf` file.
    pub fbtf: PathBuf,
    /// The folder of classic images.
    pub classic_dir: PathBuf,
    /// Height map files (16-bit PNG, EXR, sidecar JSON), for heightfield materials.
    pub height_files: Vec<PathBuf>,
    /// The tile mesh as OBJ with its flat coordinates (the ground truth's parameterization):
    /// for every material, so `fbtf convert --mesh` can reproduce the ground truth's flat space.
    pub mesh_obj: Option<PathBuf>,
    /// The README.
    pub readme: PathBuf,
    /// Scale of the 16-bit height map: height = value / 65535 · scale (tile widths).
    pub height_scale: Option<f64>,
    /// Number of classic images written.
    pub images: usize,
    /// Primary rays of the classic render that hit nothing.
    pub misses: u64,
    /// (hit, light) pairs of the classic render whose shadowing was decided (see
    /// [`crate::Scene::render_classic_prepared`]).
    pub shadow_tests: u64,
    /// Of those, the ones decided by a shadow ray rather than by the Flat-BTF's samples.
    pub shadow_rays: u64,
    /// Fraction of (view, flat texel) pairs masked undefined.
    pub masked_fraction: f64,
    /// Seconds per stage: setup, VDIM, rendering and writing.
    pub seconds: [f64; 3],
}

/// Progress of a synthesis: a stage name, steps done and steps in all.
pub type Progress<'a> = &'a (dyn Fn(&str, usize, usize) + Sync);

/// An error of a synthesis. The variants keep their sources, so that a caller can walk
/// [`std::error::Error::source`] down to, e.g., the [`fbtf::Error`] of a failed write.
#[derive(Debug, thiserror::Error)]
pub enum SynthError {
    /// The options cannot be synthesized (empty sets, a view at or below the horizon, names that
    /// collide, a bad file stem).
    #[error("{0}")]
    Options(String),
    /// The scene cannot be built.
    #[error(transparent)]
    Scene(#[from] SceneError),
    /// Writing the `.fbtf`.
    #[error(transparent)]
    File(#[from] fbtf::Error),
    /// File system.
    #[error(transparent)]
    Io(#[from] std::io::Error),
    /// Encoding a PNG or JPEG.
    #[error(transparent)]
    Image(#[from] image::ImageError),
    /// Encoding an OpenEXR file.
    #[error(transparent)]
    Exr(#[from] exr::error::Error),
    /// Writing `height.json`.
    #[error(transparent)]
    Json(#[from] serde_json::Error),
    /// Formatting the OBJ text.
    #[error(transparent)]
    Fmt(#[from] std::fmt::Error),
}

/// Directions as stored in `.fbtf` metadata (the Bonn preset named when they are it).
fn direction_set(dirs: &[Direction]) -> DirectionSet {
    DirectionSet::from_list(dirs.to_vec())
}

fn f32_bytes(v: impl IntoIterator<Item = f32>) -> Vec<u8> {
    v.into_iter().flat_map(f32::to_le_bytes).collect()
}

/// The VDIM options a synthesis uses: `size²` texels with the classic render's `s×s` rays.
pub fn vdim_options(opts: &SynthOptions) -> VdimOptions {
    VdimOptions {
        samples: SubTexel::Stratified(opts.supersample.max(1)),
        ..VdimOptions::new(opts.size, opts.size)
    }
}

/// Synthesizes `material` and writes everything into `dir` (created): `NAME.fbtf` (or
/// [`SynthOptions::file_stem`]`.fbtf`), the classic
/// images in `dir/classic/`, the height map or mesh, and `README.txt`. `command` is recorded as
/// the provenance.
pub fn write_material(
    material: &Material,
    opts: &SynthOptions,
    format: ImageFormat,
    dir: &Path,
    command: &str,
    progress: Progress<'_>,
) -> Result<Report, SynthError> {
    let t0 = Instant::now();
    check_options(opts, format)?;
    let classic_dir = dir.join("classic");
    fs::create_dir_all(&classic_dir)?;
    let name = material.kind.name();
    let stem = opts.file_stem.as_deref().unwrap_or(name);
    if stem.is_empty() || stem.contains(['/', '\\']) {
        return Err(SynthError::Options(format!(
            "file stem '{stem}' is not a plain file name"
        )));
    }
    let fbtf_path = dir.join(format!("{stem}.fbtf"));
    progress("parameterizing", 0, 1);
    let scene = Scene::new(material, opts)?;
    let mut w = Writer::create(&fbtf_path, metadata(material, opts, command))?;
    let ids = add_core_arrays(&mut w, opts)?;

    // VDIM, per view and on the grid
    let t1 = Instant::now();
    progress("VDIM", 0, 1);
    write_vdim(&mut w, &scene, opts, &ids)?;
    // mesostructure and geometry images
    let meso = write_mesostructure(&mut w, material, &scene, opts, dir)?;

    // rendering, a batch of views (one chunk of the reflectance's view axis) at a time
    let t2 = Instant::now();
    progress("shadows", 0, 1);
    let r = render_views(&mut w, &scene, opts, &ids, format, &classic_dir, progress)?;
    let masked = r.masks.iter().filter(|&&m| m == 0).count();
    w.write_array(ids.mask, &r.masks)?;
    progress("finishing", 0, 1);
    w.finish()?;
    let readme = dir.join("README.txt");
    let report = Report {
        fbtf: fbtf_path,
        classic_dir,
        height_files: meso.height_files,
        mesh_obj: Some(meso.mesh_obj),
        readme: readme.clone(),
        height_scale: meso.height_scale,
        images: opts.views.len() * opts.lights.len(),
        misses: r.misses,
        shadow_tests: r.shadow_tests,
        shadow_rays: r.shadow_rays,
        masked_fraction: masked as f64 / r.masks.len().max(1) as f64,
        seconds: [
            (t1 - t0).as_secs_f64(),
            (t2 - t1).as_secs_f64(),
            t2.elapsed().as_secs_f64(),
        ],
    };
    fs::write(&readme, readme_text(material, opts, format, &report))?;
    Ok(report)
}

/// Sizes, view angles and image names the options must allow.
fn check_options(opts: &SynthOptions, format: ImageFormat) -> Result<(), SynthError> {
    let n = opts.size;
    if n == 0 || opts.views.is_empty() || opts.lights.is_empty() {
        return Err(SynthError::Options(
            "size, views and lights must not be empty".into(),
        ));
    }
    if let Some(v) = opts.views.iter().find(|v| !(0.0..90.0).contains(&v.theta)) {
        return Err(SynthError::Options(format!(
            "view θ = {}° is not below 90°",
            v.theta
        )));
    }
    let mut names = std::collections::HashSet::new();
    for v in &opts.views {
        for l in &opts.lights {
            if !names.insert(ubo_name(*l, *v, "")) {
                return Err(SynthError::Options(format!(
                    "two directions share the whole-degree image name '{}'",
                    ubo_name(*l, *v, format.extension())
                )));
            }
        }
    }
    Ok(())
}

/// The file's metadata: sizes, directions, sample encoding, description and mesostructure.
fn metadata(material: &Material, opts: &SynthOptions, command: &str) -> Metadata {
    let n = opts.size;
    let name = material.kind.name();
    let s = opts.supersample.max(1) as u64;
    let mut meta = Metadata::new(
        name,
        Resolution {
            width: n as u64,
            height: n as u64,
        },
        Resolution {
            width: n as u64,
            height: n as u64,
        },
        direction_set(&opts.views),
        direction_set(&opts.lights),
        Samples::rgb(SampleEncoding::U8Srgb),
        Provenance::this_tool(command, vec![]),
    );
    meta.material.description = Some(format!(
        "synthetic {name}: {}; modified Phong, white directional light, hard shadows{}; \
         mean value parameterization; {s}x{s} samples per texel",
        material.kind.description(),
        if opts.indirect_samples > 0 {
            format!(
                ", one bounce of indirect light ({} rays)",
                opts.indirect_samples
            )
        } else {
            String::new()
        }
    ));
    meta.mesostructure = Some(fbtf::Mesostructure {
        units: "tile_width".into(),
        max_height: Some(material.max_height),
        tile_size_mm: None,
        reference_plane: None,
        extra: Default::default(),
    });
    meta
}

/// The arrays every synthesized file has, declared before anything is written.
struct CoreArrays {
    refl: ArrayId,
    mask: ArrayId,
    vref: ArrayId,
    voff: ArrayId,
    chunks: [u64; 5],
}

fn add_core_arrays(w: &mut Writer, opts: &SynthOptions) -> Result<CoreArrays, SynthError> {
    let (nv, nl, n) = (opts.views.len(), opts.lights.len(), opts.size);
    let (vn, ln, nn) = (nv as u64, nl as u64, n as u64);
    let c64 = nn.min(64);
    let shape = [vn, ln, nn, nn, 3];
    let chunks = layers::default_reflectance_chunks(shape);
    let refl = w.add_array(ArraySpec::new(
        layers::REFLECTANCE,
        0,
        DType::U8,
        &shape,
        &chunks,
    ))?;
    let mask = w.add_array(ArraySpec::new(
        layers::MASK,
        0,
        DType::Bit,
        &[vn, nn, nn],
        &[1, c64, c64],
    ))?;
    let vref = w.add_array(ArraySpec::new(
        layers::VDIM_REF,
        0,
        DType::F32,
        &[nn, nn, 2],
        &[c64, c64, 2],
    ))?;
    let voff = w.add_array(ArraySpec::new(
        layers::VDIM_OFFSET,
        0,
        DType::F32,
        &[vn, nn, nn, 2],
        &[1, c64, c64, 2],
    ))?;

    Ok(CoreArrays {
        refl,
        mask,
        vref,
        voff,
        chunks,
    })
}

/// `vdim_ref`, `vdim_offset` and, if asked, `vdim_grid` (spec §9.3, §9.4).
fn write_vdim(
    w: &mut Writer,
    scene: &Scene,
    opts: &SynthOptions,
    ids: &CoreArrays,
) -> Result<(), SynthError> {
    let nn = opts.size as u64;
    let c64 = nn.min(64);
    let vopts = vdim_options(opts);
    let vdim: Vdim = build_vdim(&scene.tracer, &opts.views, &vopts);
    w.write_array(
        ids.vref,
        &f32_bytes(vdim.reference.iter().flatten().copied()),
    )?;
    w.write_array(ids.voff, &f32_bytes(vdim.offsets.iter().flatten().copied()))?;
    if let Some(spec) = opts.vdim_grid {
        let grid: VdimGrid = build_vdim_grid(&scene.tracer, spec, &vopts);
        let (gt, gp) = (spec.n_theta as u64, spec.n_phi as u64);
        let id = w.add_array(
            ArraySpec::new(
                layers::VDIM_GRID,
                0,
                DType::F32,
                &[gt, gp, nn, nn, 3],
                &[1, 1, c64, c64, 3],
            )
            .with_attr("theta_max_deg", spec.theta_max_deg),
        )?;
        w.write_array(id, &f32_bytes(grid.data.iter().flatten().copied()))?;
    }
    Ok(())
}

/// What [`write_mesostructure`] wrote beside the file.
struct MesoFiles {
    height_files: Vec<PathBuf>,
    height_scale: Option<f64>,
    mesh_obj: PathBuf,
}

/// The height map (heightfields), the mesh and its flat coordinates, and the geometry images
/// (spec §9.5, §9.6), in the file and as files beside it.
fn write_mesostructure(
    w: &mut Writer,
    material: &Material,
    scene: &Scene,
    opts: &SynthOptions,
    dir: &Path,
) -> Result<MesoFiles, SynthError> {
    let name = material.kind.name();
    let s = opts.supersample.max(1) as u64;
    let mesh = &material.mesh;
    let mut height_files = Vec::new();
    let mut height_scale = None;
    if let Some(hf) = material.heightfield() {
        let (hw, hh) = (hf.width() as u64, hf.height() as u64);
        let id = w.add_array(ArraySpec::new(
            layers::MESO_HEIGHT,
            0,
            DType::F32,
            &[hh, hw],
            &[hh.min(64), hw.min(64)],
        ))?;
        w.write_array(id, &f32_bytes(hf.heights().iter().map(|&h| h as f32)))?;
        let scale = material.max_height.max(1e-9);
        height_scale = Some(scale);
        height_files = write_height_map(hf, scale, dir)?;
    }
    let obj = dir.join(format!("{name}.obj"));
    write_obj(material, &scene.uvs, &obj)?;
    let f32x = |v: f64| v as f32;
    w.write_mesh(&layers::Mesh {
        positions: mesh
            .positions
            .iter()
            .map(|p| p.to_array().map(f32x))
            .collect(),
        uv: scene.uvs.iter().map(|p| p.to_array().map(f32x)).collect(),
        triangles: mesh.triangles.clone(),
    })?;
    let g = &scene.geometry;
    let (gw, gh) = (g.width as u64, g.height as u64);
    let gc = [gh.min(64), gw.min(64)];
    for (lname, data) in [
        (layers::GEOM_POSITION, &g.positions),
        (layers::GEOM_NORMAL, &g.normals),
    ] {
        let id = w.add_array(
            ArraySpec::new(lname, 0, DType::F32, &[gh, gw, 3], &[gc[0], gc[1], 3])
                .with_attr("supersampling", s),
        )?;
        w.write_array(id, &f32_bytes(data.iter().flatten().copied()))?;
    }
    let id = w.add_array(
        ArraySpec::new(layers::GEOM_FACE, 0, DType::U32, &[gh, gw], &gc)
            .with_attr("supersampling", s),
    )?;
    w.write_array(
        id,
        &g.faces
            .iter()
            .flat_map(|f| f.to_le_bytes())
            .collect::<Vec<u8>>(),
    )?;

    Ok(MesoFiles {
        height_files,
        height_scale,
        mesh_obj: obj,
    })
}

/// What rendering found.
struct Rendered {
    masks: Vec<u8>,
    misses: u64,
    shadow_tests: u64,
    shadow_rays: u64,
}

/// Renders every view: the flat images (filled where undefined if asked) into `reflectance`, a
/// batch of views at a time, and the classic images into `classic_dir`.
fn render_views(
    w: &mut Writer,
    scene: &Scene,
    opts: &SynthOptions,
    ids: &CoreArrays,
    format: ImageFormat,
    classic_dir: &Path,
    progress: Progress<'_>,
) -> Result<Rendered, SynthError> {
    let (nv, nl, n) = (opts.views.len(), opts.lights.len(), opts.size);
    let chunks = ids.chunks;
    let points = scene.flat_points();
    let prep = scene.prepare_flat(&points, &opts.lights);
    let mut masks = Vec::with_capacity(nv * n * n);
    let (mut misses, mut shadow_tests, mut shadow_rays) = (0, 0, 0);
    let cv = chunks[0] as usize;
    let ext = format.extension();
    // The filler (`fbtf::fill::ViewFill`) needs every view's defined samples first: a pass that
    // renders the flat images only.
    let filler = if opts.push_pull {
        let mut f = fbtf::fill::ViewFill::new(n * n, nl, 3);
        for (k, view) in opts.views.iter().enumerate() {
            let (flat, mask) = scene.render_flat(*view, &points, &prep, n);
            f.add_view(flat.chunks(n * n * 3), &mask);
            progress("gathering views for the fill", k + 1, nv);
        }
        f.finish(n, n);
        Some(f)
    } else {
        None
    };
    let mut done = 0;
    for v0 in (0..nv).step_by(cv) {
        let v1 = (v0 + cv).min(nv);
        let mut batch = Vec::with_capacity((v1 - v0) * nl * n * n * 3);
        for view in &opts.views[v0..v1] {
            let (mut flat, mask) = scene.render_flat(*view, &points, &prep, n);
            if let Some(f) = &filler {
                f.fill_view(flat.chunks_mut(n * n * 3), &mask);
            }
            batch.par_extend(flat.par_iter().map(|&x| linear_to_srgb8(f64::from(x))));
            masks.extend_from_slice(&mask);
            let (classic, st) = scene.render_classic_prepared(*view, &prep, n);
            misses += st.misses;
            shadow_tests += st.shadow_tests;
            shadow_rays += st.shadow_rays;
            let per = n * n * 3;
            opts.lights
                .par_iter()
                .enumerate()
                .try_for_each(|(l, light)| {
                    let path = classic_dir.join(ubo_name(*light, *view, ext));
                    write_image(&classic[l * per..(l + 1) * per], n, n, format, &path)
                })?;
            done += 1;
            progress("rendering views", done, nv);
        }
        write_view_batch(w, ids.refl, &chunks, v0, v1 - v0, nl, n, &batch)?;
    }
    Ok(Rendered {
        masks,
        misses,
        shadow_tests,
        shadow_rays,
    })
}

/// Writes views `v0..v0+count` of the reflectance (`batch` = `[count, L, H, W, 3]`) tile by tile.
#[allow(clippy::too_many_arguments)]
fn write_view_batch(
    w: &mut Writer<fbtf::AtomicFile>,
    id: fbtf::ArrayId,
    chunks: &[u64; 5],
    v0: usize,
    count: usize,
    nl: usize,
    n: usize,
    batch: &[u8],
) -> Result<(), SynthError> {
    let [cv, cl, ch, cw, _] = chunks.map(|c| c as usize);
    debug_assert_eq!(v0 % cv, 0);
    let tv = v0 / cv;
    for tl in 0..nl.div_ceil(cl) {
        for tb in 0..n.div_ceil(ch) {
            for ta in 0..n.div_ceil(cw) {
                let mut raw = Vec::with_capacity(cv * cl * ch * cw * 3);
                for v in 0..count {
                    for l in tl * cl..((tl + 1) * cl).min(nl) {
                        for b in tb * ch..((tb + 1) * ch).min(n) {
                            let a0 = ta * cw;
                            let a1 = ((ta + 1) * cw).min(n);
                            let o = ((v * nl + l) * n + b) * n * 3;
                            raw.extend_from_slice(&batch[o + a0 * 3..o + a1 * 3]);
                        }
                    }
                }
                w.write_tile(id, &[tv as u64, tl as u64, tb as u64, ta as u64, 0], &raw)?;
            }
        }
    }
    Ok(())
}

/// Writes one classic image (`[H, W, 3]` linear, row `j = 0` first) with image row `r` = texel
/// row `H−1−r`.
fn write_image(
    lin: &[f32],
    w: usize,
    h: usize,
    format: ImageFormat,
    path: &Path,
) -> Result<(), SynthError> {
    match format {
        ImageFormat::Exr => {
            exr::prelude::write_rgb_file(path, w, h, |x, r| {
                let o = ((h - 1 - r) * w + x) * 3;
                (lin[o], lin[o + 1], lin[o + 2])
            })?;
        }
        ImageFormat::Png | ImageFormat::Jpg => {
            let mut img = image::RgbImage::new(w as u32, h as u32);
            for (x, r, p) in img.enumerate_pixels_mut() {
                let o = ((h - 1 - r as usize) * w + x as usize) * 3;
                *p = image::Rgb([0, 1, 2].map(|c| linear_to_srgb8(f64::from(lin[o + c]))));
            }
            if format == ImageFormat::Png {
                // fast deflate and one adaptive filter: thousands of images are written
                use image::ImageEncoder as _;
                use image::codecs::png::{CompressionType, FilterType, PngEncoder};
                let f = std::io::BufWriter::new(fs::File::create(path)?);
                PngEncoder::new_with_quality(f, CompressionType::Fast, FilterType::Adaptive)
                    .write_image(
                        img.as_raw(),
                        w as u32,
                        h as u32,
                        image::ExtendedColorType::Rgb8,
                    )?;
            } else {
                let f = fs::File::create(path)?;
                let mut enc = image::codecs::jpeg::JpegEncoder::new_with_quality(
                    std::io::BufWriter::new(f),
                    95,
                );
                enc.encode_image(&img)?;
            }
        }
    }
    Ok(())
}

/// `height.png` (16-bit grey, value = round(h / scale · 65535)), `height.exr` (one float channel
/// `Y`, heights in tile widths) and `height.json` (the scale and conventions).
fn write_height_map(
    hf: &fbtf_meso::Heightfield,
    scale: f64,
    dir: &Path,
) -> Result<Vec<PathBuf>, SynthError> {
    let (w, h) = (hf.width(), hf.height());
    let at = |x: usize, r: usize| hf.heights()[(h - 1 - r) * w + x];
    let mut img = image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::new(w as u32, h as u32);
    for (x, r, p) in img.enumerate_pixels_mut() {
        *p = image::Luma([
            ((at(x as usize, r as usize) / scale).clamp(0.0, 1.0) * 65535.0).round() as u16,
        ]);
    }
    let png = dir.join("height.png");
    img.save_with_format(&png, image::ImageFormat::Png)?;
    let exr_path = dir.join("height.exr");
    {
        use exr::prelude::*;
        let channel = SpecificChannels::build()
            .with_channel("Y")
            .with_pixel_fn(|p: Vec2<usize>| (at(p.x(), p.y()) as f32,));
        Image::from_channels((w, h), channel)
            .write()
            .to_file(&exr_path)?;
    }
    let json = dir.join("height.json");
    let doc = serde_json::json!({
        "width": w,
        "height": h,
        "units": "tile_width",
        "png_scale": scale,
        "png": "height.png: 16-bit grey, height = value / 65535 * png_scale",
        "exr": "height.exr: channel Y, height in tile widths",
        "rows": "top image row first: image row r is texel row j = height - 1 - r",
        "sampling": "heights at texel centres ((i+0.5)/width, (j+0.5)/height), periodic, reference plane z = 0",
    });
    fs::write(&json, serde_json::to_string_pretty(&doc)? + "\n")?;
    Ok(vec![png, exr_path, json])
}

/// The tile mesh as OBJ: `v x y z`, `vt u v` (the flat coordinates), `vn` smooth normals, faces.
fn write_obj(material: &Material, uvs: &[glam::DVec2], path: &Path) -> Result<(), SynthError> {
    use std::fmt::Write as _;
    let m = &material.mesh;
    let mut s = String::new();
    writeln!(
        s,
        "# {} tile mesh, one period (tile widths); vt = flat coordinates",
        material.kind
    )?;
    for p in &m.positions {
        writeln!(s, "v {:.7} {:.7} {:.7}", p.x, p.y, p.z)?;
    }
    for t in uvs {
        writeln!(s, "vt {:.7} {:.7}", t.x, t.y)?;
    }
    for n in &material.vertex_normals {
        writeln!(s, "vn {:.6} {:.6} {:.6}", n.x, n.y, n.z)?;
    }
    for t in &m.triangles {
        let [a, b, c] = t.map(|v| v + 1);
        writeln!(s, "f {a}/{a}/{a} {b}/{b}/{b} {c}/{c}/{c}")?;
    }
    fs::write(path, s)?;
    Ok(())
}

fn readme_text(
    material: &Material,
    opts: &SynthOptions,
    format: ImageFormat,
    r: &Report,
) -> String {
    let name = material.kind.name();
    let n = opts.size;
    let file = |p: &Path| {
        p.file_name()
            .map(|f| f.to_string_lossy().into_owned())
            .unwrap_or_default()
    };
    let mut s = format!(
        "Synthetic material '{name}': {}.\n\
         {n}x{n} texels, {} views x {} lights, {s}x{s} samples per texel, seed {}.\n\n",
        material.kind.description(),
        opts.views.len(),
        opts.lights.len(),
        opts.seed,
        s = opts.supersample.max(1),
    );
    s += &format!(
        "classic/      the classic BTF, {} images rendered from the reference plane z = 0, named\n\
         \x20             'tlTTT plPPP tvTTT pvPPP.{}' (light theta, light phi, view theta, view phi,\n\
         \x20             whole degrees). {}. The top image row is texel row j = H-1\n\
         \x20             (y up, x right, seen from above); phi turns from +x towards +y.\n",
        r.images,
        format.extension(),
        match format {
            ImageFormat::Exr => "Linear RGB floats",
            _ => "8-bit sRGB",
        }
    );
    s += &format!(
        "{:<13} the ground truth: Flat-BTF (reflectance, u8 sRGB), masks (undefined samples{}),\n\
         \x20             VDIM (vdim_ref + unwrapped vdim_offset per view{}), mesostructure\n\
         \x20             (meso_vertices/uv/triangles{}) and geometry images (geom_*).\n\
         \x20             Inspect it with 'fbtf info {}'.\n",
        file(&r.fbtf),
        if opts.push_pull {
            " filled from the texel's other views"
        } else {
            " black"
        },
        match opts.vdim_grid {
            Some(g) => format!(", vdim_grid {}x{}", g.n_theta, g.n_phi),
            None => String::new(),
        },
        if material.heightfield().is_some() {
            ", meso_height"
        } else {
            ""
        },
        file(&r.fbtf),
    );
    if let Some(scale) = r.height_scale {
        s += &format!(
            "height.png    the height map, 16-bit grey: height = value / 65535 * {scale:.6} tile widths.\n\
             height.exr    the same heights as floats (channel Y), in tile widths.\n\
             height.json   the scale and sampling conventions of both.\n"
        );
    }
    if let Some(obj) = &r.mesh_obj {
        s += &format!(
            "{:<13} the tile mesh (tile widths), vt = its flat coordinates (the ground truth's\n\
             \x20             parameterization: 'fbtf convert classic --mesh {}' works in the same flat\n\
             \x20             space), vn = smooth normals.\n",
            file(obj),
            file(obj)
        );
    }
    s += "\nUnits: x and y in tile widths (the tile is the unit square), z up from the sample's base.\n";
    s
}
