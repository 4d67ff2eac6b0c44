//! The two full-screen passes of a partial redraw: clearing the multisampled targets inside
//! the scissor (a render pass's clear always clears the whole target) and resolving them into
//! the single-sample frame inside the scissor (a render pass's resolve always resolves the
//! whole target).

/// The full-screen triangle, at depth `z`.
const FULL_SCREEN: &str = r#"
@vertex fn vs(@builtin(vertex_index) i: u32) -> @builtin(position) vec4<f32> {
    let x = f32((i << 1u) & 2u);
    let y = f32(i & 2u);
    return vec4<f32>(x * 2.0 - 1.0, 1.0 - y * 2.0, Z, 1.0);
}
"#;

/// The mean of the four samples, as the resolve of a render pass computes it on lavapipe
/// (same bytes, checked on every frame of a rendered scenario).
const RESOLVE: &str = r#"
@group(0) @binding(0) var samples: texture_multisampled_2d<f32>;
@fragment fn fs(@builtin(position) pos: vec4<f32>) -> @location(0) vec4<f32> {
    let p = vec2<i32>(pos.xy);
    return (textureLoad(samples, p, 0) + textureLoad(samples, p, 1)
        + textureLoad(samples, p, 2) + textureLoad(samples, p, 3)) * 0.25;
}
"#;

/// The pipeline that writes `color` and depth 1 into every sample it covers (a clear).
pub(crate) fn clear_pipeline(
    device: &wgpu::Device,
    format: wgpu::TextureFormat,
    depth: wgpu::TextureFormat,
    samples: u32,
    color: [f32; 4],
) -> wgpu::RenderPipeline {
    // `{:?}` prints an f32 so that it parses back to the same f32: the shader writes the
    // values a render pass's clear would.
    let source = format!(
        "{}\n@fragment fn fs() -> @location(0) vec4<f32> {{ return vec4<f32>({:?}, {:?}, {:?}, {:?}); }}",
        FULL_SCREEN.replace('Z', "1.0"),
        color[0],
        color[1],
        color[2],
        color[3]
    );
    let shader = device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some("forcetrack clear"),
        source: wgpu::ShaderSource::Wgsl(source.into()),
    });
    let layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
        label: None,
        bind_group_layouts: &[],
        immediate_size: 0,
    });
    full_screen_pipeline(
        device,
        &layout,
        &shader,
        format,
        Some(wgpu::DepthStencilState {
            format: depth,
            depth_write_enabled: Some(true),
            depth_compare: Some(wgpu::CompareFunction::Always),
            stencil: Default::default(),
            bias: Default::default(),
        }),
        samples,
    )
}

/// The resolve pipeline and its bind group, reading the multisampled `msaa` view.
pub(crate) fn resolve_pipeline(
    device: &wgpu::Device,
    format: wgpu::TextureFormat,
    msaa: &wgpu::TextureView,
) -> (wgpu::RenderPipeline, wgpu::BindGroup) {
    let shader = device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some("forcetrack resolve"),
        source: wgpu::ShaderSource::Wgsl(
            format!("{}{RESOLVE}", FULL_SCREEN.replace('Z', "0.0")).into(),
        ),
    });
    let group_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
        label: None,
        entries: &[wgpu::BindGroupLayoutEntry {
            binding: 0,
            visibility: wgpu::ShaderStages::FRAGMENT,
            ty: wgpu::BindingType::Texture {
                sample_type: wgpu::TextureSampleType::Float { filterable: false },
                view_dimension: wgpu::TextureViewDimension::D2,
                multisampled: true,
            },
            count: None,
        }],
    });
    let layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
        label: None,
        bind_group_layouts: &[Some(&group_layout)],
        immediate_size: 0,
    });
    let pipeline = full_screen_pipeline(device, &layout, &shader, format, None, 1);
    let group = device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: None,
        layout: &group_layout,
        entries: &[wgpu::BindGroupEntry {
            binding: 0,
            resource: wgpu::BindingResource::TextureView(msaa),
        }],
    });
    (pipeline, group)
}

fn full_screen_pipeline(
    device: &wgpu::Device,
    layout: &wgpu::PipelineLayout,
    shader: &wgpu::ShaderModule,
    format: wgpu::TextureFormat,
    depth_stencil: Option<wgpu::DepthStencilState>,
    samples: u32,
) -> wgpu::RenderPipeline {
    device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
        label: None,
        layout: Some(layout),
        vertex: wgpu::VertexState {
            module: shader,
            entry_point: Some("vs"),
            compilation_options: Default::default(),
            buffers: &[],
        },
        primitive: Default::default(),
        depth_stencil,
        multisample: wgpu::MultisampleState {
            count: samples,
            ..Default::default()
        },
        fragment: Some(wgpu::FragmentState {
            module: shader,
            entry_point: Some("fs"),
            compilation_options: Default::default(),
            targets: &[Some(wgpu::ColorTargetState {
                format,
                blend: None,
                write_mask: wgpu::ColorWrites::ALL,
            })],
        }),
        multiview_mask: None,
        cache: None,
    })
}
