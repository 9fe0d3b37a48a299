//! The bind group layouts and the three pipelines (character, floor, shadow) of one colour
//! format, from `shader.wgsl`.

use super::{DEPTH, FRAME_STRIDE};

/// The bind group layouts: the globals alone (the shadow pass), the scene (globals, shadow map
/// and its comparison sampler), and the character's two textures with their sampler.
pub(super) struct Layouts {
    pub(super) globals: wgpu::BindGroupLayout,
    pub(super) scene: wgpu::BindGroupLayout,
    pub(super) texture: wgpu::BindGroupLayout,
}

impl Layouts {
    pub(super) fn new(device: &wgpu::Device) -> Layouts {
        let uniform = |binding| wgpu::BindGroupLayoutEntry {
            binding,
            visibility: wgpu::ShaderStages::VERTEX_FRAGMENT,
            ty: wgpu::BindingType::Buffer { ty: wgpu::BufferBindingType::Uniform, has_dynamic_offset: false, min_binding_size: None },
            count: None,
        };
        let globals_layout =
            device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor { label: Some("globals"), entries: &[uniform(0)] });
        let scene_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("scene"),
            entries: &[
                uniform(0),
                wgpu::BindGroupLayoutEntry {
                    binding: 1,
                    visibility: wgpu::ShaderStages::FRAGMENT,
                    ty: wgpu::BindingType::Texture {
                        sample_type: wgpu::TextureSampleType::Depth,
                        view_dimension: wgpu::TextureViewDimension::D2,
                        multisampled: false,
                    },
                    count: None,
                },
                wgpu::BindGroupLayoutEntry {
                    binding: 2,
                    visibility: wgpu::ShaderStages::FRAGMENT,
                    ty: wgpu::BindingType::Sampler(wgpu::SamplerBindingType::Comparison),
                    count: None,
                },
            ],
        });
        let texture_entry = |binding| wgpu::BindGroupLayoutEntry {
            binding,
            visibility: wgpu::ShaderStages::FRAGMENT,
            ty: wgpu::BindingType::Texture {
                sample_type: wgpu::TextureSampleType::Float { filterable: true },
                view_dimension: wgpu::TextureViewDimension::D2,
                multisampled: false,
            },
            count: None,
        };
        let texture_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("textures"),
            entries: &[
                texture_entry(0),
                texture_entry(1),
                wgpu::BindGroupLayoutEntry {
                    binding: 2,
                    visibility: wgpu::ShaderStages::FRAGMENT,
                    ty: wgpu::BindingType::Sampler(wgpu::SamplerBindingType::Filtering),
                    count: None,
                },
            ],
        });
        Layouts { globals: globals_layout, scene: scene_layout, texture: texture_layout }
    }
}

pub(super) struct Pipelines {
    pub(super) character: wgpu::RenderPipeline,
    pub(super) shadow: wgpu::RenderPipeline,
    pub(super) floor: wgpu::RenderPipeline,
}

impl Pipelines {
    pub(super) fn new(device: &wgpu::Device, format: wgpu::TextureFormat, layouts: &Layouts) -> Pipelines {
        let shader = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("surfcast"),
            source: wgpu::ShaderSource::Wgsl(include_str!("shader.wgsl").into()),
        });
        let (globals_layout, scene_layout, texture_layout) = (&layouts.globals, &layouts.scene, &layouts.texture);
        let layout = |groups: &[Option<&wgpu::BindGroupLayout>]| {
            device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor { label: None, bind_group_layouts: groups, immediate_size: 0 })
        };
        let scene_pipeline_layout = layout(&[Some(scene_layout), Some(texture_layout)]);
        let floor_pipeline_layout = layout(&[Some(scene_layout)]);
        let shadow_pipeline_layout = layout(&[Some(globals_layout)]);

        let f3 = wgpu::VertexFormat::Float32x3;
        let uv_attrs = [wgpu::VertexAttribute { format: wgpu::VertexFormat::Float32x2, offset: 0, shader_location: 0 }];
        let a_attrs = [
            wgpu::VertexAttribute { format: f3, offset: 0, shader_location: 1 },
            wgpu::VertexAttribute { format: f3, offset: 12, shader_location: 2 },
        ];
        let b_attrs = [
            wgpu::VertexAttribute { format: f3, offset: 0, shader_location: 3 },
            wgpu::VertexAttribute { format: f3, offset: 12, shader_location: 4 },
        ];
        let stride = (FRAME_STRIDE * 4) as u64;
        let character_buffers = [
            Some(wgpu::VertexBufferLayout { array_stride: 8, step_mode: wgpu::VertexStepMode::Vertex, attributes: &uv_attrs }),
            Some(wgpu::VertexBufferLayout { array_stride: stride, step_mode: wgpu::VertexStepMode::Vertex, attributes: &a_attrs }),
            Some(wgpu::VertexBufferLayout { array_stride: stride, step_mode: wgpu::VertexStepMode::Vertex, attributes: &b_attrs }),
        ];
        let floor_attrs = [wgpu::VertexAttribute { format: f3, offset: 0, shader_location: 0 }];
        let floor_buffers =
            [Some(wgpu::VertexBufferLayout { array_stride: 12, step_mode: wgpu::VertexStepMode::Vertex, attributes: &floor_attrs })];
        let depth_state = |bias: wgpu::DepthBiasState| {
            Some(wgpu::DepthStencilState {
                format: DEPTH,
                depth_write_enabled: Some(true),
                depth_compare: Some(wgpu::CompareFunction::LessEqual),
                stencil: wgpu::StencilState::default(),
                bias,
            })
        };
        let primitive = wgpu::PrimitiveState { cull_mode: None, ..wgpu::PrimitiveState::default() };
        let pipeline = |label: &str,
                        layout: &wgpu::PipelineLayout,
                        vs: &str,
                        fs: Option<&str>,
                        buffers: &[Option<wgpu::VertexBufferLayout<'_>>],
                        bias: wgpu::DepthBiasState| {
            let targets = [Some(wgpu::ColorTargetState { format, blend: None, write_mask: wgpu::ColorWrites::ALL })];
            device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
                label: Some(label),
                layout: Some(layout),
                vertex: wgpu::VertexState { module: &shader, entry_point: Some(vs), compilation_options: Default::default(), buffers },
                primitive,
                depth_stencil: depth_state(bias),
                multisample: wgpu::MultisampleState::default(),
                fragment: fs.map(|fs| wgpu::FragmentState {
                    module: &shader,
                    entry_point: Some(fs),
                    compilation_options: Default::default(),
                    targets: &targets,
                }),
                multiview_mask: None,
                cache: None,
            })
        };
        let character = pipeline(
            "character",
            &scene_pipeline_layout,
            "vs_character",
            Some("fs_character"),
            &character_buffers,
            wgpu::DepthBiasState::default(),
        );
        let floor =
            pipeline("floor", &floor_pipeline_layout, "vs_floor", Some("fs_floor"), &floor_buffers, wgpu::DepthBiasState::default());
        let shadow = pipeline(
            "shadow",
            &shadow_pipeline_layout,
            "vs_shadow",
            None,
            &character_buffers,
            wgpu::DepthBiasState { constant: 2, slope_scale: 2.0, clamp: 0.0 },
        );

        Pipelines { character, shadow, floor }
    }
}
