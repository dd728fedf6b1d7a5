//! The wgpu instance, adapter, device and the scene-independent pipelines.

use super::{Backend, RenderError};

pub(crate) const COLOR_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8UnormSrgb;
/// Planar depth as `bitcast<u32>(f32)`: R32Float is not renderable on GL.
pub(crate) const LINEAR_DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::R32Uint;
pub(crate) const INSTANCE_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::R32Uint;
pub(crate) const DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;

/// Render vertex: position, normal, uv, sRGB colour, instance id (40 bytes).
#[repr(C)]
#[derive(Clone, Copy, Debug, bytemuck::Pod, bytemuck::Zeroable)]
pub(crate) struct Vertex {
    pub pos: [f32; 3],
    pub normal: [f32; 3],
    pub uv: [f32; 2],
    pub color: [u8; 4],
    pub instance: u32,
}

/// Semantic vertex: position, uv, instance id (24 bytes).
#[repr(C)]
#[derive(Clone, Copy, Debug, bytemuck::Pod, bytemuck::Zeroable)]
pub(crate) struct SemanticVertex {
    pub pos: [f32; 3],
    pub uv: [f32; 2],
    pub instance: u32,
}

/// Per-frame uniforms (group 0), matching `Camera` in `common.wgsl`.
#[repr(C)]
#[derive(Clone, Copy, Debug, bytemuck::Pod, bytemuck::Zeroable)]
pub(crate) struct CameraUniform {
    pub view_proj: [[f32; 4]; 4],
    pub view: [[f32; 4]; 4],
    pub eye: [f32; 3],
    pub shading: f32,
    pub vertex_ids: u32,
    pub semantic_scale: f32,
    pub _pad: [u32; 2],
}

/// Per-material uniforms, matching `Material` in `mesh.wgsl`.
#[repr(C)]
#[derive(Clone, Copy, Debug, bytemuck::Pod, bytemuck::Zeroable)]
pub(crate) struct MaterialUniform {
    pub base_color: [f32; 4],
}

/// Per-semantic-group uniforms, matching `SemanticParams` in `semantic.wgsl`.
#[repr(C)]
#[derive(Clone, Copy, Debug, bytemuck::Pod, bytemuck::Zeroable)]
pub(crate) struct SemanticUniform {
    pub use_texture: u32,
    pub _pad: [u32; 3],
}

/// Index into [`Pipelines::mesh`]: back-face culling unless double-sided; texture sampling only when textured.
pub(crate) fn mesh_pipeline_index(double_sided: bool, textured: bool) -> usize {
    (double_sided as usize) * 2 + textured as usize
}

pub(crate) struct Pipelines {
    pub camera_layout: wgpu::BindGroupLayout,
    pub material_layout: wgpu::BindGroupLayout,
    pub semantic_layout: wgpu::BindGroupLayout,
    /// Render-mesh pipelines, indexed by [`mesh_pipeline_index`].
    pub mesh: [wgpu::RenderPipeline; 4],
    pub semantic: wgpu::RenderPipeline,
    pub sampler: wgpu::Sampler,
}

/// The GPU connection, created once per process and shared by all scenes and sensors.
pub struct RenderContext {
    #[allow(dead_code)]
    instance: wgpu::Instance,
    adapter: wgpu::Adapter,
    pub(crate) device: wgpu::Device,
    pub(crate) queue: wgpu::Queue,
    info: wgpu::AdapterInfo,
    requested: Backend,
    pub(crate) pipelines: Pipelines,
    /// `draw_indexed` with a non-zero base vertex works (GL may lack it).
    pub(crate) base_vertex: bool,
    pub(crate) max_texture_dim: u32,
    pub(crate) max_buffer_size: u64,
}

impl std::fmt::Debug for RenderContext {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RenderContext").field("adapter", &self.describe()).finish()
    }
}

fn device_type_rank(t: wgpu::DeviceType) -> u8 {
    match t {
        wgpu::DeviceType::DiscreteGpu => 0,
        wgpu::DeviceType::IntegratedGpu => 1,
        wgpu::DeviceType::VirtualGpu => 2,
        wgpu::DeviceType::Other => 3,
        wgpu::DeviceType::Cpu => 4,
    }
}

fn backend_rank(b: wgpu::Backend) -> u8 {
    match b {
        wgpu::Backend::Vulkan => 0,
        wgpu::Backend::Gl => 1,
        _ => 2,
    }
}

impl RenderContext {
    /// Open a device on `backend`: a hardware GPU when there is one, else whatever adapter exists (llvmpipe).
    /// Runs without validation layers even in debug builds (`WGPU_VALIDATION=1` turns them on).
    pub fn new(backend: Backend) -> Result<RenderContext, RenderError> {
        let backends = backend.wgpu_backends();
        let mut desc = wgpu::InstanceDescriptor::new_without_display_handle();
        desc.backends = backends;
        desc.flags = wgpu::InstanceFlags::empty().with_env();
        let instance = wgpu::Instance::new(desc);
        let mut adapters = pollster::block_on(instance.enumerate_adapters(backends));
        adapters.retain(|a| backends.contains(wgpu::Backends::from(a.get_info().backend)));
        adapters.sort_by_key(|a| {
            let i = a.get_info();
            (device_type_rank(i.device_type), backend_rank(i.backend))
        });
        let Some(adapter) = adapters.into_iter().next() else {
            return Err(RenderError::NoAdapter { backend, hint: backend.install_hint() });
        };
        let info = adapter.get_info();
        let adapter_limits = adapter.limits();
        let mut limits = wgpu::Limits::downlevel_defaults().using_resolution(adapter_limits.clone());
        limits.max_buffer_size = limits.max_buffer_size.max(adapter_limits.max_buffer_size);
        let name = describe_info(&info);
        for (format, what) in [(COLOR_FORMAT, "Rgba8UnormSrgb"), (LINEAR_DEPTH_FORMAT, "R32Uint"), (DEPTH_FORMAT, "Depth32Float")] {
            let usages = adapter.get_texture_format_features(format).allowed_usages;
            if !usages.contains(wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC) && format != DEPTH_FORMAT {
                return Err(RenderError::Unsupported { adapter: name, what: format!("{what} render targets") });
            }
        }
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("sim render device"),
            required_features: wgpu::Features::empty(),
            required_limits: limits.clone(),
            experimental_features: wgpu::ExperimentalFeatures::disabled(),
            memory_hints: wgpu::MemoryHints::Performance,
            trace: wgpu::Trace::Off,
        }))
        .map_err(|e| RenderError::Device { adapter: name.clone(), message: e.to_string() })?;

        let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
        let pipelines = create_pipelines(&device);
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(RenderError::Gpu { stage: "creating pipelines", message: e.to_string() });
        }
        let base_vertex = adapter.get_downlevel_capabilities().flags.contains(wgpu::DownlevelFlags::BASE_VERTEX);
        log::info!("render context: {name} (requested {backend})");
        Ok(RenderContext {
            instance,
            adapter,
            device,
            queue,
            info,
            requested: backend,
            pipelines,
            base_vertex,
            max_texture_dim: limits.max_texture_dimension_2d,
            max_buffer_size: limits.max_buffer_size,
        })
    }

    pub fn adapter_info(&self) -> &wgpu::AdapterInfo {
        &self.info
    }
    pub fn adapter(&self) -> &wgpu::Adapter {
        &self.adapter
    }
    pub fn device(&self) -> &wgpu::Device {
        &self.device
    }
    pub fn queue(&self) -> &wgpu::Queue {
        &self.queue
    }
    /// The backend that was asked for (may be [`Backend::Auto`]).
    pub fn requested_backend(&self) -> Backend {
        self.requested
    }
    /// The backend actually in use ([`Backend::Vulkan`] or [`Backend::Gl`]).
    pub fn backend(&self) -> Backend {
        match self.info.backend {
            wgpu::Backend::Gl => Backend::Gl,
            _ => Backend::Vulkan,
        }
    }
    /// One line for run records, e.g. `vulkan: llvmpipe (LLVM 15.0.6, 256 bits) [Cpu; llvmpipe Mesa 22.3.6]`.
    /// Whether the adapter is a software rasteriser (lavapipe, llvmpipe) rather than a GPU.
    pub fn is_cpu(&self) -> bool {
        self.info.device_type == wgpu::DeviceType::Cpu
    }

    pub fn describe(&self) -> String {
        describe_info(&self.info)
    }
}

fn describe_info(info: &wgpu::AdapterInfo) -> String {
    let backend = match info.backend {
        wgpu::Backend::Vulkan => "vulkan".to_string(),
        wgpu::Backend::Gl => "gl".to_string(),
        other => format!("{other:?}").to_lowercase(),
    };
    let driver = [info.driver.as_str(), info.driver_info.as_str()].iter().filter(|s| !s.is_empty()).copied().collect::<Vec<_>>().join(" ");
    if driver.is_empty() {
        format!("{backend}: {} [{:?}]", info.name, info.device_type)
    } else {
        format!("{backend}: {} [{:?}; {driver}]", info.name, info.device_type)
    }
}

fn uniform_entry(binding: u32, visibility: wgpu::ShaderStages) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility,
        ty: wgpu::BindingType::Buffer { ty: wgpu::BufferBindingType::Uniform, has_dynamic_offset: false, min_binding_size: None },
        count: None,
    }
}

fn texture_entry(binding: u32, sample_type: wgpu::TextureSampleType) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::FRAGMENT,
        ty: wgpu::BindingType::Texture { sample_type, view_dimension: wgpu::TextureViewDimension::D2, multisampled: false },
        count: None,
    }
}

fn create_pipelines(device: &wgpu::Device) -> Pipelines {
    let common = include_str!("shaders/common.wgsl");
    let mesh_module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some("mesh.wgsl"),
        source: wgpu::ShaderSource::Wgsl(format!("{common}\n{}", include_str!("shaders/mesh.wgsl")).into()),
    });
    let semantic_module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some("semantic.wgsl"),
        source: wgpu::ShaderSource::Wgsl(format!("{common}\n{}", include_str!("shaders/semantic.wgsl")).into()),
    });

    let camera_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
        label: Some("camera"),
        entries: &[uniform_entry(0, wgpu::ShaderStages::VERTEX_FRAGMENT)],
    });
    let material_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
        label: Some("material"),
        entries: &[
            uniform_entry(0, wgpu::ShaderStages::VERTEX_FRAGMENT),
            texture_entry(1, wgpu::TextureSampleType::Float { filterable: true }),
            wgpu::BindGroupLayoutEntry {
                binding: 2,
                visibility: wgpu::ShaderStages::FRAGMENT,
                ty: wgpu::BindingType::Sampler(wgpu::SamplerBindingType::Filtering),
                count: None,
            },
        ],
    });
    let semantic_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
        label: Some("semantic"),
        entries: &[uniform_entry(0, wgpu::ShaderStages::FRAGMENT), texture_entry(1, wgpu::TextureSampleType::Uint)],
    });
    let mesh_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
        label: Some("mesh"),
        bind_group_layouts: &[Some(&camera_layout), Some(&material_layout)],
        immediate_size: 0,
    });
    let semantic_pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
        label: Some("semantic"),
        bind_group_layouts: &[Some(&camera_layout), Some(&semantic_layout)],
        immediate_size: 0,
    });

    let mesh_attrs = wgpu::vertex_attr_array![
        0 => Float32x3, 1 => Float32x3, 2 => Float32x2, 3 => Unorm8x4, 4 => Uint32
    ];
    let mesh_buffers = [Some(wgpu::VertexBufferLayout {
        array_stride: std::mem::size_of::<Vertex>() as u64,
        step_mode: wgpu::VertexStepMode::Vertex,
        attributes: &mesh_attrs,
    })];
    let all_targets = [
        Some(wgpu::ColorTargetState { format: COLOR_FORMAT, blend: None, write_mask: wgpu::ColorWrites::ALL }),
        Some(wgpu::ColorTargetState { format: LINEAR_DEPTH_FORMAT, blend: None, write_mask: wgpu::ColorWrites::ALL }),
        Some(wgpu::ColorTargetState { format: INSTANCE_FORMAT, blend: None, write_mask: wgpu::ColorWrites::ALL }),
    ];
    let mesh_pipeline = |double_sided: bool, textured: bool| {
        let cull_mode = if double_sided { None } else { Some(wgpu::Face::Back) };
        let label = format!("mesh (double_sided {double_sided}, textured {textured})");
        device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some(&label),
            layout: Some(&mesh_layout),
            vertex: wgpu::VertexState { module: &mesh_module, entry_point: Some("vs_main"), compilation_options: Default::default(), buffers: &mesh_buffers },
            primitive: wgpu::PrimitiveState {
                topology: wgpu::PrimitiveTopology::TriangleList,
                front_face: wgpu::FrontFace::Ccw,
                cull_mode,
                ..Default::default()
            },
            depth_stencil: Some(wgpu::DepthStencilState {
                format: DEPTH_FORMAT,
                depth_write_enabled: Some(true),
                depth_compare: Some(wgpu::CompareFunction::Less),
                stencil: Default::default(),
                bias: Default::default(),
            }),
            multisample: Default::default(),
            fragment: Some(wgpu::FragmentState {
                module: &mesh_module,
                entry_point: Some(if textured { "fs_textured" } else { "fs_untextured" }),
                compilation_options: Default::default(),
                targets: &all_targets,
            }),
            multiview_mask: None,
            cache: None,
        })
    };
    let mesh = [(false, false), (false, true), (true, false), (true, true)].map(|(d, t)| mesh_pipeline(d, t));
    debug_assert!((0..4).all(|i| mesh_pipeline_index(i >= 2, i % 2 == 1) == i));

    let semantic_attrs = wgpu::vertex_attr_array![0 => Float32x3, 1 => Float32x2, 2 => Uint32];
    let semantic_buffers = [Some(wgpu::VertexBufferLayout {
        array_stride: std::mem::size_of::<SemanticVertex>() as u64,
        step_mode: wgpu::VertexStepMode::Vertex,
        attributes: &semantic_attrs,
    })];
    let id_only_targets = [
        Some(wgpu::ColorTargetState { format: COLOR_FORMAT, blend: None, write_mask: wgpu::ColorWrites::empty() }),
        Some(wgpu::ColorTargetState { format: LINEAR_DEPTH_FORMAT, blend: None, write_mask: wgpu::ColorWrites::empty() }),
        Some(wgpu::ColorTargetState { format: INSTANCE_FORMAT, blend: None, write_mask: wgpu::ColorWrites::ALL }),
    ];
    let semantic = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
        label: Some("semantic ids"),
        layout: Some(&semantic_pipeline_layout),
        vertex: wgpu::VertexState {
            module: &semantic_module,
            entry_point: Some("vs_semantic"),
            compilation_options: Default::default(),
            buffers: &semantic_buffers,
        },
        primitive: wgpu::PrimitiveState {
            topology: wgpu::PrimitiveTopology::TriangleList,
            front_face: wgpu::FrontFace::Ccw,
            cull_mode: None,
            ..Default::default()
        },
        // Depth write on: among semantic surfaces that pass (within tolerance of the rendered surface), the
        // nearest wins regardless of draw order.
        depth_stencil: Some(wgpu::DepthStencilState {
            format: DEPTH_FORMAT,
            depth_write_enabled: Some(true),
            depth_compare: Some(wgpu::CompareFunction::LessEqual),
            stencil: Default::default(),
            bias: Default::default(),
        }),
        multisample: Default::default(),
        fragment: Some(wgpu::FragmentState {
            module: &semantic_module,
            entry_point: Some("fs_semantic"),
            compilation_options: Default::default(),
            targets: &id_only_targets,
        }),
        multiview_mask: None,
        cache: None,
    });

    let sampler = device.create_sampler(&wgpu::SamplerDescriptor {
        label: Some("base colour"),
        address_mode_u: wgpu::AddressMode::Repeat,
        address_mode_v: wgpu::AddressMode::Repeat,
        address_mode_w: wgpu::AddressMode::Repeat,
        mag_filter: wgpu::FilterMode::Linear,
        min_filter: wgpu::FilterMode::Linear,
        mipmap_filter: wgpu::MipmapFilterMode::Nearest,
        ..Default::default()
    });

    Pipelines { camera_layout, material_layout, semantic_layout, mesh, semantic, sampler }
}
