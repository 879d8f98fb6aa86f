//! The wgpu side: one long-lived context, a material uploaded into storage buffers (and the VDIM
//! grid into a filterable texture where the device allows it), and the kernels as compute
//! pipelines of one WGSL module.

use std::sync::mpsc;

use bytemuck::{Pod, Zeroable};
use fbtf_quant::{ColourDecode, NormalScheme};
use wgpu::util::DeviceExt;

use crate::Error;
use crate::cpu;
use crate::material::Material;

const SHADER: &str = include_str!("shaders/kernels.wgsl");

/// A direction mesh packed as 32-bit words for the kernels: `[n_points, n_triangles, points (2
/// f32 each), triangles (3 u32 each), cell_start, cell_list]`, floats as their bits.
fn pack_mesh(m: &fbtf::directions::DirectionMesh) -> Vec<u32> {
    let mut v = vec![m.points.len() as u32, m.triangles.len() as u32];
    for p in &m.points {
        v.push(p[0].to_bits());
        v.push(p[1].to_bits());
    }
    for t in &m.triangles {
        v.extend_from_slice(t);
    }
    v.extend_from_slice(&m.cell_start);
    v.extend_from_slice(&m.cell_list);
    v
}

/// The uniform block of every dispatch (mirrors `Params` in the shader).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, Pod, Zeroable)]
pub(crate) struct Params {
    pub w: u32,
    pub h: u32,
    pub fw: u32,
    pub fh: u32,
    pub nv: u32,
    pub nl: u32,
    pub format: u32,
    pub count: u32,
    pub gt: u32,
    pub gp: u32,
    pub has_grid: u32,
    pub has_vdim: u32,
    pub normal_scheme: u32,
    pub colour_rule: u32,
    pub view: u32,
    pub light: u32,
    pub theta_max: f32,
    pub out_w: u32,
    pub out_h: u32,
    pub shape: u32,
    pub mode: u32,
    pub tiles: f32,
    pub light_mesh: u32,
    pub normal_off: u32,
    pub cam: [f32; 4],
    pub light_dir: [f32; 4],
    pub right: [f32; 4],
    pub up: [f32; 4],
    /// Factors (annex FZ): `N`, word offset of the spatial factors, flags (1 YCoCg, 2 sRGB,
    /// 16 `factor_visibility`), channels (at most 3).
    pub fac: [u32; 4],
    /// Components per channel, then the word offset of the packed `factor_visibility` codes
    /// (flag 16 of `fac[2]`; 0 without).
    pub fac_comps: [u32; 4],
}

/// A device, its queue and the compiled kernels.
pub struct GpuContext {
    device: wgpu::Device,
    queue: wgpu::Queue,
    info: wgpu::AdapterInfo,
    limits: wgpu::Limits,
    float32_filterable: bool,
    material_layout: wgpu::BindGroupLayout,
    dispatch_layout: wgpu::BindGroupLayout,
    pipelines: Pipelines,
}

struct Pipelines {
    reconstruct: wgpu::ComputePipeline,
    grid_buffer: wgpu::ComputePipeline,
    grid_texture: wgpu::ComputePipeline,
    dequantize: wgpu::ComputePipeline,
    btf_sample: wgpu::ComputePipeline,
    render: wgpu::ComputePipeline,
}

/// A material on the device.
pub struct GpuMaterial {
    group: wgpu::BindGroup,
    base: Params,
    /// Whether kernel 2 can use the filtered texture fetch.
    pub grid_texture: bool,
    /// Bytes uploaded.
    pub bytes: u64,
}

fn storage_entry(binding: u32, read_only: bool) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::COMPUTE,
        ty: wgpu::BindingType::Buffer {
            ty: wgpu::BufferBindingType::Storage { read_only },
            has_dynamic_offset: false,
            min_binding_size: None,
        },
        count: None,
    }
}

impl GpuContext {
    /// Opens the first adapter of the environment's backends (`WGPU_BACKEND`, by default
    /// Vulkan) that can run compute shaders. Software adapters such as lavapipe are accepted.
    pub fn new() -> Result<Self, Error> {
        let mut desc = wgpu::InstanceDescriptor::new_without_display_handle_from_env();
        if std::env::var_os("WGPU_BACKEND").is_none() {
            desc.backends = wgpu::Backends::VULKAN;
        }
        let instance = wgpu::Instance::new(desc);
        let adapter = pollster::block_on(instance.request_adapter(&wgpu::RequestAdapterOptions {
            power_preference: wgpu::PowerPreference::HighPerformance,
            force_fallback_adapter: false,
            compatible_surface: None,
            ..Default::default()
        }))
        .map_err(|e| Error::NoAdapter(e.to_string()))?;
        let down = adapter.get_downlevel_capabilities();
        if !down.flags.contains(wgpu::DownlevelFlags::COMPUTE_SHADERS) {
            return Err(Error::NoAdapter(format!(
                "{} cannot run compute shaders",
                adapter.get_info().name
            )));
        }
        let al = adapter.limits();
        if al.max_storage_buffers_per_shader_stage < 8 {
            return Err(Error::NoAdapter(format!(
                "{} binds {} storage buffers per stage; the kernels need 8",
                adapter.get_info().name,
                al.max_storage_buffers_per_shader_stage
            )));
        }
        let limits = wgpu::Limits {
            max_buffer_size: al.max_buffer_size,
            max_storage_buffer_binding_size: al.max_storage_buffer_binding_size,
            max_storage_buffers_per_shader_stage: 8,
            max_texture_dimension_2d: al.max_texture_dimension_2d,
            max_compute_workgroups_per_dimension: al.max_compute_workgroups_per_dimension,
            ..wgpu::Limits::downlevel_defaults()
        };
        let float32_filterable = adapter
            .features()
            .contains(wgpu::Features::FLOAT32_FILTERABLE);
        let required_features = if float32_filterable {
            wgpu::Features::FLOAT32_FILTERABLE
        } else {
            wgpu::Features::empty()
        };
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("fbtf-gpu"),
            required_features,
            required_limits: limits.clone(),
            experimental_features: wgpu::ExperimentalFeatures::disabled(),
            memory_hints: wgpu::MemoryHints::Performance,
            trace: wgpu::Trace::Off,
        }))
        .map_err(|e| Error::NoAdapter(e.to_string()))?;
        let mut entries: Vec<wgpu::BindGroupLayoutEntry> =
            (0..6).map(|b| storage_entry(b, true)).collect();
        entries.push(wgpu::BindGroupLayoutEntry {
            binding: 6,
            visibility: wgpu::ShaderStages::COMPUTE,
            ty: wgpu::BindingType::Texture {
                sample_type: wgpu::TextureSampleType::Float {
                    filterable: float32_filterable,
                },
                view_dimension: wgpu::TextureViewDimension::D2,
                multisampled: false,
            },
            count: None,
        });
        entries.push(wgpu::BindGroupLayoutEntry {
            binding: 7,
            visibility: wgpu::ShaderStages::COMPUTE,
            ty: wgpu::BindingType::Sampler(if float32_filterable {
                wgpu::SamplerBindingType::Filtering
            } else {
                wgpu::SamplerBindingType::NonFiltering
            }),
            count: None,
        });
        let material_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("material"),
            entries: &entries,
        });
        let dispatch_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("dispatch"),
            entries: &[
                wgpu::BindGroupLayoutEntry {
                    binding: 0,
                    visibility: wgpu::ShaderStages::COMPUTE,
                    ty: wgpu::BindingType::Buffer {
                        ty: wgpu::BufferBindingType::Uniform,
                        has_dynamic_offset: false,
                        min_binding_size: None,
                    },
                    count: None,
                },
                storage_entry(1, true),
                storage_entry(2, false),
            ],
        });
        let layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("kernels"),
            bind_group_layouts: &[Some(&material_layout), Some(&dispatch_layout)],
            immediate_size: 0,
        });
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("kernels.wgsl"),
            source: wgpu::ShaderSource::Wgsl(SHADER.into()),
        });
        let pipe = |entry: &str| {
            device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                label: Some(entry),
                layout: Some(&layout),
                module: &module,
                entry_point: Some(entry),
                compilation_options: Default::default(),
                cache: None,
            })
        };
        let pipelines = Pipelines {
            reconstruct: pipe("reconstruct"),
            grid_buffer: pipe("vdim_grid_buffer"),
            grid_texture: pipe("vdim_grid_texture"),
            dequantize: pipe("dequantize"),
            btf_sample: pipe("btf_sample"),
            render: pipe("render"),
        };
        Ok(GpuContext {
            info: adapter.get_info(),
            device,
            queue,
            limits,
            float32_filterable,
            material_layout,
            dispatch_layout,
            pipelines,
        })
    }

    /// The adapter's name, backend and type, for reports.
    pub fn describe(&self) -> String {
        format!(
            "{} ({:?}, {:?})",
            self.info.name, self.info.backend, self.info.device_type
        )
    }

    /// Whether the adapter is a CPU implementation (lavapipe, SwiftShader).
    pub fn is_cpu(&self) -> bool {
        self.info.device_type == wgpu::DeviceType::Cpu
    }

    /// Largest storage buffer the kernels can bind, in bytes: the limit materials must fit
    /// ([`crate::LoadOptions::max_bytes`]).
    pub fn max_binding_bytes(&self) -> u64 {
        self.limits
            .max_buffer_size
            .min(self.limits.max_storage_buffer_binding_size)
    }

    fn storage(&self, label: &str, data: &[u8]) -> Result<wgpu::Buffer, Error> {
        let mut bytes = data.to_vec();
        bytes.resize(bytes.len().max(16).next_multiple_of(4), 0);
        if bytes.len() as u64 > self.max_binding_bytes() {
            return Err(Error::TooLarge {
                what: label.to_string(),
                bytes: bytes.len() as u64,
                limit: self.max_binding_bytes(),
            });
        }
        Ok(self
            .device
            .create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some(label),
                contents: &bytes,
                usage: wgpu::BufferUsages::STORAGE,
            }))
    }

    /// Uploads a material: reflectance, VDIM, VDIM grid (buffer, and texture when the device
    /// filters 32-bit floats and the packed grid fits its texture size), appearance words,
    /// decoding tables and direction meshes.
    pub fn upload(&self, m: &Material) -> Result<GpuMaterial, Error> {
        let mut vdim = m.vdim_ref.clone();
        vdim.extend_from_slice(&m.vdim_offset);
        let (packed, gt, gp, tmax) = match &m.vdim_grid {
            Some(g) => (
                cpu::pack_grid(g, m.width, m.height),
                g.n_theta,
                g.n_phi,
                g.theta_max_deg,
            ),
            None => (vec![[0.0f32; 4]], 2, 1, 80.0),
        };
        let (normal_scheme, table): (u32, &[[f32; 3]]) = match m.scheme.normal {
            NormalScheme::Cube17 => (0, fbtf_quant::normal::cube::lut()),
            NormalScheme::Oct17 => (1, fbtf_quant::normal::oct::table()),
            NormalScheme::Sf17 => (2, fbtf_quant::normal::sf::table()),
        };
        let mut tables: Vec<f32> = fbtf::colour::srgb8_table().to_vec();
        tables.extend(table.iter().flatten());
        let mut dirs = pack_mesh(&m.view_mesh);
        let light_mesh = dirs.len() as u32;
        dirs.extend(pack_mesh(&m.light_mesh));

        let refl = self.storage("reflectance", bytemuck::cast_slice(&m.reflectance))?;
        let vdim_b = self.storage("vdim", bytemuck::cast_slice(&vdim))?;
        let grid_b = self.storage("vdim_grid", bytemuck::cast_slice(&packed))?;
        let words = self.storage("appearance_q", bytemuck::cast_slice(&m.appearance))?;
        let tables_b = self.storage("tables", bytemuck::cast_slice(&tables))?;
        let dirs_b = self.storage("directions", bytemuck::cast_slice(&dirs))?;

        let (tw, th) = if m.vdim_grid.is_some() {
            ((m.width * gt) as u32, (m.height * (gp + 1)) as u32)
        } else {
            (1, 1)
        };
        let fits = tw <= self.limits.max_texture_dimension_2d
            && th <= self.limits.max_texture_dimension_2d;
        let grid_texture = self.float32_filterable && fits && m.vdim_grid.is_some();
        let (tw, th, texels) = if fits {
            (tw, th, packed.clone())
        } else {
            (1, 1, vec![[0.0f32; 4]])
        };
        let texture = self.device.create_texture_with_data(
            &self.queue,
            &wgpu::TextureDescriptor {
                label: Some("vdim_grid"),
                size: wgpu::Extent3d {
                    width: tw,
                    height: th,
                    depth_or_array_layers: 1,
                },
                mip_level_count: 1,
                sample_count: 1,
                dimension: wgpu::TextureDimension::D2,
                format: wgpu::TextureFormat::Rgba32Float,
                usage: wgpu::TextureUsages::TEXTURE_BINDING,
                view_formats: &[],
            },
            wgpu::util::TextureDataOrder::LayerMajor,
            bytemuck::cast_slice(&texels),
        );
        let view = texture.create_view(&Default::default());
        let filter = if self.float32_filterable {
            wgpu::FilterMode::Linear
        } else {
            wgpu::FilterMode::Nearest
        };
        let sampler = self.device.create_sampler(&wgpu::SamplerDescriptor {
            label: Some("vdim_grid"),
            address_mode_u: wgpu::AddressMode::ClampToEdge,
            address_mode_v: wgpu::AddressMode::ClampToEdge,
            mag_filter: filter,
            min_filter: filter,
            ..Default::default()
        });
        fn buf(b: u32, buffer: &wgpu::Buffer) -> wgpu::BindGroupEntry<'_> {
            wgpu::BindGroupEntry {
                binding: b,
                resource: buffer.as_entire_binding(),
            }
        }
        let group = self.device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("material"),
            layout: &self.material_layout,
            entries: &[
                buf(0, &refl),
                buf(1, &vdim_b),
                buf(2, &grid_b),
                buf(3, &words),
                buf(4, &tables_b),
                buf(5, &dirs_b),
                wgpu::BindGroupEntry {
                    binding: 6,
                    resource: wgpu::BindingResource::TextureView(&view),
                },
                wgpu::BindGroupEntry {
                    binding: 7,
                    resource: wgpu::BindingResource::Sampler(&sampler),
                },
            ],
        });
        let bytes =
            (m.reflectance.len() + vdim.len() + 4 * packed.len() + m.appearance.len()) as u64 * 4
                + (tables.len() + dirs.len()) as u64 * 4
                + if grid_texture {
                    packed.len() as u64 * 16
                } else {
                    0
                };
        let base = Params {
            w: m.width as u32,
            h: m.height as u32,
            fw: m.flat_width as u32,
            fh: m.flat_height as u32,
            nv: m.views.len() as u32,
            nl: m.lights.len() as u32,
            format: match m.format {
                crate::TexelFormat::Srgb8 => 0,
                crate::TexelFormat::Half => 1,
                crate::TexelFormat::Factors => 2,
            },
            fac: [
                m.factors.n as u32,
                m.factors.spatial_offset as u32,
                u32::from(m.factors.ycocg)
                    | u32::from(m.factors.srgb) << 1
                    | u32::from(m.factors.visibility_offset.is_some()) << 4,
                m.channels.min(3) as u32,
            ],
            fac_comps: [
                m.factors.components[0],
                m.factors.components[1],
                m.factors.components[2],
                m.factors.visibility_offset.unwrap_or(0) as u32,
            ],
            gt: gt as u32,
            gp: gp as u32,
            has_grid: u32::from(m.vdim_grid.is_some()),
            has_vdim: u32::from(m.has_vdim),
            normal_scheme,
            colour_rule: match m.scheme.colour {
                ColourDecode::Replicate => 0,
                ColourDecode::Shift => 1,
            },
            theta_max: tmax,
            light_mesh,
            normal_off: 256,
            ..Params::default()
        };
        Ok(GpuMaterial {
            group,
            base,
            grid_texture,
            bytes,
        })
    }

    /// Runs one kernel over `threads` invocations (or a 2D grid for the renderer) and reads back
    /// `out_words` 32-bit words.
    pub(crate) fn dispatch(
        &self,
        m: &GpuMaterial,
        kernel: Kernel,
        params: &Params,
        input: &[u32],
        out_words: usize,
        groups: (u32, u32),
    ) -> Result<Vec<u32>, Error> {
        let uniform = self
            .device
            .create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("params"),
                contents: bytemuck::bytes_of(params),
                usage: wgpu::BufferUsages::UNIFORM,
            });
        let input_b = self.storage("input", bytemuck::cast_slice(input))?;
        let out_bytes = (out_words.max(4) * 4) as u64;
        if out_bytes > self.max_binding_bytes() {
            return Err(Error::TooLarge {
                what: "output".into(),
                bytes: out_bytes,
                limit: self.max_binding_bytes(),
            });
        }
        let output = self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("output"),
            size: out_bytes,
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC,
            mapped_at_creation: false,
        });
        let staging = self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("staging"),
            size: out_bytes,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let group = self.device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("dispatch"),
            layout: &self.dispatch_layout,
            entries: &[
                wgpu::BindGroupEntry {
                    binding: 0,
                    resource: uniform.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 1,
                    resource: input_b.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 2,
                    resource: output.as_entire_binding(),
                },
            ],
        });
        let p = &self.pipelines;
        let pipeline = match kernel {
            Kernel::Reconstruct => &p.reconstruct,
            Kernel::GridBuffer => &p.grid_buffer,
            Kernel::GridTexture => &p.grid_texture,
            Kernel::Dequantize => &p.dequantize,
            Kernel::BtfSample => &p.btf_sample,
            Kernel::Render => &p.render,
        };
        let mut enc = self
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor { label: None });
        {
            let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: None,
                timestamp_writes: None,
            });
            pass.set_pipeline(pipeline);
            pass.set_bind_group(0, &m.group, &[]);
            pass.set_bind_group(1, &group, &[]);
            let max = self.limits.max_compute_workgroups_per_dimension;
            if groups.0 > max || groups.1 > max {
                return Err(Error::TooLarge {
                    what: "dispatch".into(),
                    bytes: u64::from(groups.0.max(groups.1)),
                    limit: u64::from(max),
                });
            }
            pass.dispatch_workgroups(groups.0, groups.1, 1);
        }
        enc.copy_buffer_to_buffer(&output, 0, &staging, 0, out_bytes);
        self.queue.submit([enc.finish()]);
        let (tx, rx) = mpsc::channel();
        staging.map_async(wgpu::MapMode::Read, .., move |r| {
            let _ = tx.send(r);
        });
        self.device
            .poll(wgpu::PollType::wait_indefinitely())
            .map_err(|e| Error::Gpu(e.to_string()))?;
        rx.recv()
            .map_err(|e| Error::Gpu(e.to_string()))?
            .map_err(|e| Error::Gpu(e.to_string()))?;
        let out = {
            let view = staging
                .get_mapped_range(..)
                .map_err(|e| Error::Gpu(format!("{e:?}")))?;
            bytemuck::cast_slice::<u8, u32>(&view)[..out_words].to_vec()
        };
        staging.unmap();
        Ok(out)
    }

    /// Kernel 1 on the device: the classic image of loaded view `v` under light `l`, `[H, W]`.
    pub fn reconstruct(&self, g: &GpuMaterial, v: usize, l: usize) -> Result<Vec<[f32; 3]>, Error> {
        let n = (g.base.w * g.base.h) as usize;
        check_index(v, g.base.nv as usize, "view")?;
        check_index(l, g.base.nl as usize, "light")?;
        let p = Params {
            view: v as u32,
            light: l as u32,
            ..g.base
        };
        let out = self.dispatch(g, Kernel::Reconstruct, &p, &[0], 4 * n, (groups(n), 1))?;
        Ok(out
            .chunks_exact(4)
            .map(|c| {
                [
                    f32::from_bits(c[0]),
                    f32::from_bits(c[1]),
                    f32::from_bits(c[2]),
                ]
            })
            .collect())
    }

    /// Kernel 2 on the device: `Δ` for each query `(i, j, θ, φ)` (reference texel, view in
    /// degrees) from the material's VDIM grid; `texture` picks the filtered texture fetch
    /// (only where [`GpuMaterial::grid_texture`]) over the manual bilinear lookup in a buffer.
    pub fn vdim_grid(
        &self,
        g: &GpuMaterial,
        queries: &[(u32, u32, f32, f32)],
        texture: bool,
    ) -> Result<Vec<[f32; 2]>, Error> {
        if g.base.has_grid == 0 {
            return Err(Error::Material("the material has no vdim_grid".into()));
        }
        if texture && !g.grid_texture {
            return Err(Error::Gpu(
                "the device cannot filter the VDIM grid texture".into(),
            ));
        }
        if let Some(q) = queries.iter().find(|q| q.0 >= g.base.w || q.1 >= g.base.h) {
            return Err(Error::Material(format!(
                "texel ({}, {}) outside the grid",
                q.0, q.1
            )));
        }
        let mut input = Vec::with_capacity(queries.len() * 4);
        for &(i, j, t, p) in queries {
            input.extend([
                (i as f32).to_bits(),
                (j as f32).to_bits(),
                t.to_bits(),
                p.to_bits(),
            ]);
        }
        let p = Params {
            count: queries.len() as u32,
            ..g.base
        };
        let k = if texture {
            Kernel::GridTexture
        } else {
            Kernel::GridBuffer
        };
        let out = self.dispatch(
            g,
            k,
            &p,
            &input,
            2 * queries.len(),
            (groups(queries.len()), 1),
        )?;
        Ok(out
            .chunks_exact(2)
            .map(|c| [f32::from_bits(c[0]), f32::from_bits(c[1])])
            .collect())
    }

    /// Kernel 3 on the device: decodes words under the material's scheme.
    pub fn dequantize(&self, g: &GpuMaterial, words: &[u32]) -> Result<Vec<cpu::Decoded>, Error> {
        let p = Params {
            count: words.len() as u32,
            ..g.base
        };
        let input = if words.is_empty() { &[0u32][..] } else { words };
        let out = self.dispatch(
            g,
            Kernel::Dequantize,
            &p,
            input,
            4 * words.len(),
            (groups(words.len()), 1),
        )?;
        Ok(out
            .chunks_exact(4)
            .map(|c| cpu::Decoded {
                normal: [
                    f32::from_bits(c[0]),
                    f32::from_bits(c[1]),
                    f32::from_bits(c[2]),
                ],
                rgb: [c[3] as u8, (c[3] >> 8) as u8, (c[3] >> 16) as u8],
                valid: c[3] >> 24 == 1,
            })
            .collect())
    }

    /// Kernel 4 on the device: the BTF for each query `(x, y, view, light)` (reference-plane
    /// point in tile units, local unit directions).
    pub fn btf_sample(
        &self,
        g: &GpuMaterial,
        queries: &[([f32; 2], [f32; 3], [f32; 3])],
    ) -> Result<Vec<[f32; 3]>, Error> {
        let mut input = Vec::with_capacity(queries.len() * 8);
        for (p, v, l) in queries {
            input.extend([p[0], p[1], v[0], v[1], v[2], l[0], l[1], l[2]].map(f32::to_bits));
        }
        if input.is_empty() {
            input.push(0);
        }
        let p = Params {
            count: queries.len() as u32,
            ..g.base
        };
        let out = self.dispatch(
            g,
            Kernel::BtfSample,
            &p,
            &input,
            4 * queries.len(),
            (groups(queries.len()), 1),
        )?;
        Ok(out
            .chunks_exact(4)
            .map(|c| {
                [
                    f32::from_bits(c[0]),
                    f32::from_bits(c[1]),
                    f32::from_bits(c[2]),
                ]
            })
            .collect())
    }

    pub(crate) fn base(g: &GpuMaterial) -> Params {
        g.base
    }
}

fn check_index(k: usize, n: usize, what: &str) -> Result<(), Error> {
    if k < n {
        Ok(())
    } else {
        Err(Error::Material(format!(
            "{what} {k} outside the {n} loaded"
        )))
    }
}

/// Workgroups of 64 for `n` invocations.
fn groups(n: usize) -> u32 {
    n.div_ceil(64).max(1) as u32
}

/// The kernels of the WGSL module.
#[derive(Clone, Copy, Debug)]
pub(crate) enum Kernel {
    Reconstruct,
    GridBuffer,
    GridTexture,
    Dequantize,
    BtfSample,
    Render,
}
