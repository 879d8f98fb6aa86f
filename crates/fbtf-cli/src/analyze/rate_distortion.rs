//! `fbtf analyze rate-distortion`: stored bytes against the error of the rebuilt classic images,
//! flat space vs classic space, at several component counts.

use std::path::PathBuf;
use std::process::ExitCode;

use fbtf_analyze::rate_distortion::{Family, RdOptions, rate_distortion_with};
use fbtf_analyze::source::Classic;
use fbtf_compress::Space;

use crate::CliResult;

#[derive(clap::Args)]
#[command(after_help = "Examples:\n  \
  fbtf analyze rate-distortion bouton/bouton.fbtf\n  \
  fbtf analyze rate-distortion bouton/bouton.fbtf --classic bouton/classic --components 8,16,32 \
--plot rd.png --json\n\n\
Each point is a file written by 'fbtf compress' (everything a renderer needs counts: factors,\n\
VDIM, masks, the mesostructure a cast reads; --all-layers keeps the geometry images too; flat\n\
space casts its offsets where the file allows, see --vdim) and the mean and 95th percentile ΔE76 of all its rebuilt classic images\n\
against the reference images. Flat space factorizes the Flat-BTF (masked); classic space the\n\
classic BTF the lossless file rebuilds through its VDIM, with the same code and options. Without\n\
--classic, a classic/ folder beside the file (the layout 'fbtf synth' writes) is the reference.")]
pub struct Args {
    /// The lossless .fbtf file (with a VDIM)
    file: PathBuf,
    /// The reference classic BTF (folder, zip or manifest)
    #[arg(long)]
    classic: Option<PathBuf>,
    /// Luminance component counts (chroma: a quarter, at least 2)
    #[arg(long, value_delimiter = ',', default_value = "4,8,16,32,64")]
    components: Vec<usize>,
    /// Spaces: flat, classic or both
    #[arg(long, value_delimiter = ',', default_value = "flat,classic")]
    space: Vec<String>,
    /// Families: global (the format's factorization, spec §9.11), local-pca, or both
    #[arg(long, value_delimiter = ',', default_value = "global")]
    family: Vec<String>,
    /// Cluster counts of the local-pca family (one curve each)
    #[arg(long, value_delimiter = ',', default_value = "4")]
    clusters: Vec<usize>,
    /// Luminance component counts per cluster of the local-pca family (default: --components)
    #[arg(long, value_delimiter = ',')]
    local_components: Option<Vec<usize>>,
    /// Reassignments of the texels to their best cluster in the local-pca fit
    #[arg(long, default_value_t = 1)]
    reassignments: usize,
    /// Flat space's VDIM offsets: cast (left out and cast by readers where the file's
    /// mesostructure reproduces them, stored otherwise; spec §9.12) or stored
    #[arg(long, default_value = "cast", value_name = "cast|stored")]
    vdim: String,
    /// Keep every layer (geometry images, mesostructure) instead of only those a renderer reads
    #[arg(long)]
    all_layers: bool,
    /// Write the curve as a PNG
    #[arg(long)]
    plot: Option<PathBuf>,
    /// Print one JSON object on stdout
    #[arg(long)]
    json: bool,
}

pub fn run(a: Args) -> CliResult {
    let reference_path = super::reference_path(&a.file, a.classic.as_deref(), a.json)?;
    let spaces = a
        .space
        .iter()
        .map(|s| match s.as_str() {
            "flat" => Ok(Space::Flat),
            "classic" => Ok(Space::Classic),
            s => Err(format!("--space {s:?}: expected flat or classic")),
        })
        .collect::<Result<Vec<_>, _>>()?;
    let families = a
        .family
        .iter()
        .map(|s| match s.as_str() {
            "global" => Ok(Family::Global),
            "local-pca" => Ok(Family::LocalPca),
            s => Err(format!("--family {s:?}: expected global or local-pca")),
        })
        .collect::<Result<Vec<_>, _>>()?;
    let vdim_cast = match a.vdim.as_str() {
        "cast" => true,
        "stored" => false,
        v => return Err(format!("--vdim {v:?}: expected cast or stored").into()),
    };
    let reference = Classic::open(&reference_path)?;
    let quiet = a.json;
    let opts = RdOptions {
        spaces,
        components: a.components.clone(),
        families,
        clusters: a.clusters.clone(),
        local_components: a.local_components.clone(),
        reassignments: a.reassignments,
        vdim_cast,
        render_layers_only: !a.all_layers,
    };
    let rd = rate_distortion_with(&a.file, &reference, &opts, &|what| {
        if !quiet {
            eprintln!("  {what}");
        }
    })?;
    if let Some(p) = &a.plot {
        let title = a
            .file
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default();
        rd.plot(&title)
            .render()
            .save(p)
            .map_err(|e| format!("{}: {e}", p.display()))?;
    }
    if a.json {
        outln!("{}", serde_json::to_string_pretty(&rd)?);
    } else {
        out!("{}", rd.to_text());
    }
    Ok(ExitCode::SUCCESS)
}
