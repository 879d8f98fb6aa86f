//! GPU decoding and rendering of Flat-BTFs with wgpu and WGSL compute shaders (thesis ch. 8).
//!
//! A [`Material`] is one resolution level of a `.fbtf` file (or a subset of its views when the
//! whole level does not fit the device's buffer limits) decoded into flat arrays; a
//! [`GpuContext`] uploads it into storage buffers and runs four kernels, each with a CPU twin in
//! [`cpu`] written with the same operations in the same order:
//!
//! 1. [`GpuContext::reconstruct`] / [`cpu::reconstruct`]: the classic image of a `(view, light)`
//!    from the Flat-BTF and the VDIM, bilinear in flat space with periodic wrap (eq. 5.1);
//! 2. [`GpuContext::vdim_grid`] / [`cpu::grid_offset`]: the VDIM for any view from `vdim_grid`
//!    (spec §9.4): either one filtered fetch in an `Rgba32Float` texture packed as the spec's
//!    informative GPU layout (where the device filters 32-bit floats), or the same packing in a
//!    storage buffer with a manual bilinear lookup;
//! 3. [`GpuContext::dequantize`] / [`cpu::dequantize`]: `appearance_q` words to normal and colour,
//!    bit-exact against `fbtf-quant` (the shader reads the same `f32` tables);
//! 4. [`GpuContext::btf_sample`] / [`cpu::btf_sample`]: the BTF for any view and light, the three
//!    neighbour views × three neighbour lights of a Delaunay triangulation in projected-disc
//!    coordinates ([`fbtf::directions`]) with barycentric weights, each view through its own VDIM.
//!
//! [`GpuContext::render`] and [`render_cpu`] draw a plane or a sphere with Phong on the
//! quantized appearance or with full BTF sampling.
//!
//! ```no_run
//! use fbtf_gpu::{GpuContext, LoadOptions, Material, Mode, RenderParams, Shape};
//! let gpu = GpuContext::new()?;
//! let reader = fbtf::Reader::open("material.fbtf")?;
//! let opts = LoadOptions { max_bytes: Some(gpu.max_binding_bytes()), ..Default::default() };
//! let material = Material::load(&reader, &opts)?;
//! let on_device = gpu.upload(&material)?;
//! let p = RenderParams {
//!     width: 800, height: 800, shape: Shape::Sphere, mode: Mode::Btf,
//!     view: fbtf::Direction::new(30.0, 0.0), light: fbtf::Direction::new(45.0, 90.0), tiles: 4.0,
//! };
//! let pixels = gpu.render(&on_device, &p)?;
//! fbtf_gpu::write_png("out.png".as_ref(), 800, 800, &pixels)?;
//! # Ok::<(), fbtf_gpu::Error>(())
//! ```

#![forbid(unsafe_code)]

pub mod cpu;
mod gpu;
mod material;
mod render;

pub use gpu::{GpuContext, GpuMaterial};
pub use material::{
    AppearanceSource, FactorTexels, LoadOptions, Material, TexelFormat, VdimGridData, spread_views,
};
pub use render::{BACKGROUND, Mode, RenderParams, Shape, read_png, render_cpu, write_png};

/// Errors of this crate.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// No adapter that can run the kernels.
    #[error("no usable GPU adapter: {0}")]
    NoAdapter(String),
    /// A device operation failed.
    #[error("GPU: {0}")]
    Gpu(String),
    /// A buffer or dispatch over the device's limits.
    #[error("{what} needs {bytes} but the device allows {limit}")]
    TooLarge {
        /// What was too large.
        what: String,
        /// Its size.
        bytes: u64,
        /// The device limit.
        limit: u64,
    },
    /// The material cannot be loaded or sampled as asked.
    #[error("{0}")]
    Material(String),
    /// Reading the file.
    #[error(transparent)]
    File(#[from] fbtf::Error),
    /// Appearance words.
    #[error(transparent)]
    Quant(#[from] fbtf_quant::Error),
    /// Writing the image.
    #[error("PNG: {0}")]
    Png(String),
    /// I/O.
    #[error(transparent)]
    Io(#[from] std::io::Error),
}
