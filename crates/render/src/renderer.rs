//! The wgpu renderer: offscreen, 4× MSAA, depth buffer, read back as RGBA8; from one frame to
//! the next it redraws only the part that can have changed (the private `region` module).

use std::time::{Duration, Instant};

use nalgebra::{Matrix3, Matrix4, Point3, Vector3};
use wgpu::util::DeviceExt;

use crate::camera::Camera;
pub use crate::error::RenderError;
use crate::mesh::Mesh;
use crate::passes;
use crate::readback::{Pixels, Readback};
use crate::region::{Rect, screen_rect};
use crate::scene::{Scene, Snapshot, arrow_pose};

/// Where a renderer's time went, summed over the frames since the last
/// [`Renderer::take_times`].
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct StageTimes {
    /// Frames received.
    pub frames: u32,
    /// Building the draw list, writing the uniforms, encoding and submitting the draw.
    pub draw: Duration,
    /// Submitting the copy of a drawn frame into a staging buffer and waiting for it to be
    /// mapped. On lavapipe the copy waits for the draw to finish, so this holds the part of
    /// the draw that the caller's work between frames did not hide.
    pub readback: Duration,
    /// Copying the mapped frame out (row by row, RGBA or RGB).
    pub copy: Duration,
    /// Pixels redrawn (cleared and resolved anew; on GL the resolve is of the whole frame,
    /// the clear of these): the whole frame for the first one and after the camera or a still
    /// object moved, else the rectangle around the moving objects now and in the frame before.
    pub redrawn: u64,
}

/// Plain UNORM targets holding sRGB-encoded colour: the fragment shaders encode (`srgb` in
/// [`SHADER`]), so the GPU neither decodes nor encodes when it resolves the MSAA samples or
/// blends. On llvmpipe an `Rgba8UnormSrgb` target's resolve cost ~5 ms a 1280×720 frame more.
/// Edge pixels differ from a linear-space resolve by a few levels (within the golden test's
/// tolerance).
const COLOR_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8Unorm;
/// The background, linear RGB.
const CLEAR: [f64; 3] = [0.93, 0.94, 0.96];
const DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;
const SAMPLES: u32 = 4;
/// Stride of the per-object uniforms (the minimum dynamic-offset alignment everywhere).
const OBJECT_STRIDE: u64 = 256;

const SHADER: &str = r#"
struct Globals { view_proj: mat4x4<f32>, light_dir: vec4<f32>, eye: vec4<f32> };
struct Object { model: mat4x4<f32>, normal: mat4x4<f32>, color: vec4<f32> };
@group(0) @binding(0) var<uniform> g: Globals;
@group(1) @binding(0) var<uniform> o: Object;
struct VOut { @builtin(position) pos: vec4<f32>, @location(0) n: vec3<f32>, @location(1) w: vec3<f32> };
@vertex fn vs(@location(0) p: vec3<f32>, @location(1) n: vec3<f32>) -> VOut {
    let wp = o.model * vec4<f32>(p, 1.0);
    var out: VOut;
    out.pos = g.view_proj * wp;
    out.n = (o.normal * vec4<f32>(n, 0.0)).xyz;
    out.w = wp.xyz;
    return out;
}
fn srgb(c: vec3<f32>) -> vec3<f32> {
    let x = clamp(c, vec3<f32>(0.0), vec3<f32>(1.0));
    return select(1.055 * pow(x, vec3<f32>(1.0 / 2.4)) - 0.055, x * 12.92, x <= vec3<f32>(0.0031308));
}
@fragment fn fs_lit(v: VOut) -> @location(0) vec4<f32> {
    var n = normalize(v.n);
    let view = normalize(g.eye.xyz - v.w);
    if (dot(n, view) < 0.0) { n = -n; }
    let l = normalize(-g.light_dir.xyz);
    let diffuse = max(dot(n, l), 0.0);
    let fill = max(dot(n, normalize(vec3<f32>(0.3, 0.5, 0.6))), 0.0);
    let h = normalize(l + view);
    let spec = pow(max(dot(n, h), 0.0), 40.0) * 0.25;
    let c = o.color.rgb * (0.18 + 0.65 * diffuse + 0.2 * fill) + vec3<f32>(spec);
    return vec4<f32>(srgb(c), o.color.a);
}
@fragment fn fs_flat(v: VOut) -> @location(0) vec4<f32> {
    return vec4<f32>(srgb(o.color.rgb), o.color.a);
}
"#;

struct GpuMesh {
    vertices: wgpu::Buffer,
    indices: wgpu::Buffer,
    count: u32,
    /// The bounding box of the positions, in the mesh's frame.
    lo: [f32; 3],
    hi: [f32; 3],
}

/// One mesh to draw: at `model`, in `color` (linear RGB, alpha); `moving` for those that move
/// with the snapshot (the arm's links, the markers, the arrow), not the still walls.
struct Draw {
    mesh: usize,
    model: Matrix4<f64>,
    color: [f32; 4],
    moving: bool,
}

/// What the resolved frame shows, to find the part of the next frame that can differ.
struct Shown {
    view_proj: [f32; 16],
    /// The still draws (mesh, model matrix, colour) as drawn.
    still: Vec<(usize, [f32; 16], [f32; 4])>,
    /// Where the moving draws were (the whole frame when that was not bounded).
    moving: Rect,
}

/// An offscreen renderer of one size.
pub struct Renderer {
    device: wgpu::Device,
    queue: wgpu::Queue,
    width: u32,
    height: u32,
    /// Lit triangles blended by their alpha, for translucent objects.
    lit: wgpu::RenderPipeline,
    /// Lit triangles written as they are, for opaque objects (the same bytes as blending at
    /// alpha 1, without reading the target: about 6 % of a frame on lavapipe).
    opaque: wgpu::RenderPipeline,
    lines: wgpu::RenderPipeline,
    clear: wgpu::RenderPipeline,
    /// The shader resolve, scissored to the redrawn part; `None` on GL, where the draw
    /// pass resolves the whole frame itself (why: in [`Renderer::new`]).
    resolver: Option<(wgpu::RenderPipeline, wgpu::BindGroup)>,
    globals: wgpu::Buffer,
    globals_group: wgpu::BindGroup,
    objects: wgpu::Buffer,
    objects_group: wgpu::BindGroup,
    object_layout: wgpu::BindGroupLayout,
    capacity: u64,
    msaa: wgpu::TextureView,
    resolve: wgpu::Texture,
    resolve_view: wgpu::TextureView,
    depth: wgpu::TextureView,
    readback: Readback,
    /// The resolve texture holds a frame not yet copied into a staging buffer.
    drawn: bool,
    shown: Option<Shown>,
    times: StageTimes,
    meshes: Vec<GpuMesh>,
    builtin: [usize; 3],
    grid: (wgpu::Buffer, u32),
    adapter: String,
}

impl std::fmt::Debug for Renderer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Renderer")
            .field("adapter", &self.adapter)
            .field("size", &(self.width, self.height))
            .finish()
    }
}

fn vertex_bytes(m: &Mesh) -> Vec<f32> {
    m.positions
        .iter()
        .zip(&m.normals)
        .flat_map(|(p, n)| [p[0], p[1], p[2], n[0], n[1], n[2]])
        .collect()
}

/// The ground grid as line vertices (position, normal): 0.1 m squares over 3 m × 3 m around
/// the origin, at z = 0.
fn grid_vertices() -> Vec<f32> {
    let mut grid = Vec::new();
    for k in -15..=15 {
        let v = f64::from(k) * 0.1;
        for (a, b) in [([v, -1.5], [v, 1.5]), ([-1.5, v], [1.5, v])] {
            grid.extend([
                a[0] as f32,
                a[1] as f32,
                0.0,
                0.0,
                0.0,
                1.0,
                b[0] as f32,
                b[1] as f32,
                0.0,
                0.0,
                0.0,
                1.0,
            ]);
        }
    }
    grid
}

/// Linear → sRGB-encoded, as the shader's `srgb`.
fn srgb_encode(c: f64) -> f64 {
    if c <= 0.003_130_8 {
        c * 12.92
    } else {
        1.055 * c.powf(1.0 / 2.4) - 0.055
    }
}

fn mat4(m: &Matrix4<f64>) -> [f32; 16] {
    let mut a = [0f32; 16];
    for (i, v) in m.iter().enumerate() {
        a[i] = *v as f32;
    }
    a
}

impl Renderer {
    /// A renderer of `width`×`height` pixels on the first adapter found (Vulkan, then GL; the
    /// environment variable `FORCETRACK_BACKEND=vulkan|gl` restricts the choice).
    pub fn new(width: u32, height: u32) -> Result<Self, RenderError> {
        if width == 0 || height == 0 || width > 8192 || height > 8192 {
            return Err(RenderError::Output(format!(
                "image size {width}×{height} must be between 1 and 8192"
            )));
        }
        let adapter = Self::first_adapter()?;
        let info = adapter.get_info();
        let adapter_name = format!("{} ({:?}, {:?})", info.name, info.backend, info.device_type);
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("forcetrack"),
            required_features: wgpu::Features::empty(),
            required_limits: wgpu::Limits::downlevel_defaults().using_resolution(adapter.limits()),
            ..Default::default()
        }))
        .map_err(|e| RenderError::Device(e.to_string()))?;
        let shader = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("forcetrack shader"),
            source: wgpu::ShaderSource::Wgsl(SHADER.into()),
        });
        let (global_layout, object_layout, [lit, opaque, lines]) =
            Self::pipelines(&device, &shader);
        let globals = device.create_buffer(&wgpu::BufferDescriptor {
            label: None,
            size: 96,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let globals_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: None,
            layout: &global_layout,
            entries: &[wgpu::BindGroupEntry {
                binding: 0,
                resource: globals.as_entire_binding(),
            }],
        });
        let capacity = 256;
        let (objects, objects_group) = Self::object_buffer(&device, &object_layout, capacity);
        // wgpu 30's GL backend attaches a multisampled *texture* (one the resolve shader can
        // read) through the multisampled-render-to-texture extension's call, which is meant
        // for single-sample textures, and on llvmpipe nothing reaches it (cleared, resolved
        // and read back, it is all zeros: frames came back black). On GL the multisampled
        // target is a renderbuffer, as before the partial redraw, resolved by the draw pass.
        let shader_resolve = info.backend != wgpu::Backend::Gl;
        let (msaa, resolve, resolve_view, depth) =
            Self::targets(&device, width, height, shader_resolve);
        let clear = passes::clear_pipeline(
            &device,
            COLOR_FORMAT,
            DEPTH_FORMAT,
            SAMPLES,
            Self::clear_color().map(|c| c as f32),
        );
        let resolver =
            shader_resolve.then(|| passes::resolve_pipeline(&device, COLOR_FORMAT, &msaa));
        // One staging buffer: the other frame in flight is the one in the render targets.
        let readback = Readback::new(&device, width, height, Self::MAX_IN_FLIGHT - 1);
        let grid = grid_vertices();
        let grid_buffer = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: None,
            contents: bytemuck::cast_slice(&grid),
            usage: wgpu::BufferUsages::VERTEX,
        });
        let mut r = Self {
            device,
            queue,
            width,
            height,
            lit,
            opaque,
            lines,
            clear,
            resolver,
            globals,
            globals_group,
            objects,
            objects_group,
            object_layout,
            capacity,
            msaa,
            resolve,
            resolve_view,
            depth,
            readback,
            drawn: false,
            shown: None,
            times: StageTimes::default(),
            meshes: Vec::new(),
            builtin: [0; 3],
            grid: (grid_buffer, (grid.len() / 6) as u32),
            adapter: adapter_name,
        };
        // Built-in overlay meshes: unit sphere (markers), arrow shaft and head along +z.
        let shaft = {
            let mut m = Mesh::cylinder(1.0, 1.0, 16);
            for p in &mut m.positions {
                p[2] += 0.5;
            }
            m
        };
        r.builtin = [
            r.upload(&Mesh::sphere(1.0, 12, 16)),
            r.upload(&shaft),
            r.upload(&Mesh::cone(1.0, 1.0, 16)),
        ];
        Ok(r)
    }

    /// The first adapter found: Vulkan first (lavapipe on headless machines), then GL
    /// (llvmpipe through EGL); `FORCETRACK_BACKEND=vulkan|gl` picks one.
    fn first_adapter() -> Result<wgpu::Adapter, RenderError> {
        // Vulkan first (lavapipe on headless machines), then GL (llvmpipe through EGL);
        // FORCETRACK_BACKEND=vulkan|gl picks one.
        let mut adapter = Err(RenderError::NoAdapter("no backend tried".into()));
        let order = match std::env::var("FORCETRACK_BACKEND").as_deref() {
            Ok("vulkan") => vec![wgpu::Backends::VULKAN],
            Ok("gl") => vec![wgpu::Backends::GL],
            _ => vec![wgpu::Backends::VULKAN, wgpu::Backends::GL],
        };
        for backends in order {
            let mut desc = wgpu::InstanceDescriptor::new_without_display_handle();
            desc.backends = backends;
            let instance = wgpu::Instance::new(desc);
            adapter = pollster::block_on(instance.request_adapter(&wgpu::RequestAdapterOptions {
                power_preference: wgpu::PowerPreference::default(),
                force_fallback_adapter: false,
                compatible_surface: None,
                ..Default::default()
            }))
            .map_err(|e| RenderError::NoAdapter(e.to_string()));
            if adapter.is_ok() {
                break;
            }
        }
        adapter
    }

    /// The bind group layouts (globals, per-object with a dynamic offset) and the three
    /// pipelines: lit triangles blended, lit triangles opaque, and flat lines.
    fn pipelines(
        device: &wgpu::Device,
        shader: &wgpu::ShaderModule,
    ) -> (
        wgpu::BindGroupLayout,
        wgpu::BindGroupLayout,
        [wgpu::RenderPipeline; 3],
    ) {
        let uniform_layout = |dynamic: bool| {
            device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
                label: None,
                entries: &[wgpu::BindGroupLayoutEntry {
                    binding: 0,
                    visibility: wgpu::ShaderStages::VERTEX_FRAGMENT,
                    ty: wgpu::BindingType::Buffer {
                        ty: wgpu::BufferBindingType::Uniform,
                        has_dynamic_offset: dynamic,
                        min_binding_size: None,
                    },
                    count: None,
                }],
            })
        };
        let global_layout = uniform_layout(false);
        let object_layout = uniform_layout(true);
        let layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: None,
            bind_group_layouts: &[Some(&global_layout), Some(&object_layout)],
            immediate_size: 0,
        });
        let attributes = wgpu::vertex_attr_array![0 => Float32x3, 1 => Float32x3];
        let buffers = [Some(wgpu::VertexBufferLayout {
            array_stride: 24,
            step_mode: wgpu::VertexStepMode::Vertex,
            attributes: &attributes,
        })];
        let pipeline = |topology: wgpu::PrimitiveTopology, fs: &str, blend: bool| {
            device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
                label: None,
                layout: Some(&layout),
                vertex: wgpu::VertexState {
                    module: shader,
                    entry_point: Some("vs"),
                    compilation_options: Default::default(),
                    buffers: &buffers,
                },
                primitive: wgpu::PrimitiveState {
                    topology,
                    ..Default::default()
                },
                depth_stencil: Some(wgpu::DepthStencilState {
                    format: DEPTH_FORMAT,
                    depth_write_enabled: Some(true),
                    depth_compare: Some(wgpu::CompareFunction::LessEqual),
                    stencil: Default::default(),
                    bias: Default::default(),
                }),
                multisample: wgpu::MultisampleState {
                    count: SAMPLES,
                    ..Default::default()
                },
                fragment: Some(wgpu::FragmentState {
                    module: shader,
                    entry_point: Some(fs),
                    compilation_options: Default::default(),
                    targets: &[Some(wgpu::ColorTargetState {
                        format: COLOR_FORMAT,
                        blend: blend.then_some(wgpu::BlendState::ALPHA_BLENDING),
                        write_mask: wgpu::ColorWrites::ALL,
                    })],
                }),
                multiview_mask: None,
                cache: None,
            })
        };
        let lit = pipeline(wgpu::PrimitiveTopology::TriangleList, "fs_lit", true);
        let opaque = pipeline(wgpu::PrimitiveTopology::TriangleList, "fs_lit", false);
        let lines = pipeline(wgpu::PrimitiveTopology::LineList, "fs_flat", true);
        (global_layout, object_layout, [lit, opaque, lines])
    }

    /// The render targets of a `width`×`height` frame: the multisampled colour view (read by
    /// the resolve pass where `sampled`), the resolved texture and its view, and the depth
    /// view.
    fn targets(
        device: &wgpu::Device,
        width: u32,
        height: u32,
        sampled: bool,
    ) -> (
        wgpu::TextureView,
        wgpu::Texture,
        wgpu::TextureView,
        wgpu::TextureView,
    ) {
        let target = |samples: u32, format: wgpu::TextureFormat, usage: wgpu::TextureUsages| {
            device.create_texture(&wgpu::TextureDescriptor {
                label: None,
                size: wgpu::Extent3d {
                    width,
                    height,
                    depth_or_array_layers: 1,
                },
                mip_level_count: 1,
                sample_count: samples,
                dimension: wgpu::TextureDimension::D2,
                format,
                usage,
                view_formats: &[],
            })
        };
        let msaa_usage = if sampled {
            wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::TEXTURE_BINDING
        } else {
            wgpu::TextureUsages::RENDER_ATTACHMENT
        };
        let msaa = target(SAMPLES, COLOR_FORMAT, msaa_usage).create_view(&Default::default());
        let resolve = target(
            1,
            COLOR_FORMAT,
            wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC,
        );
        let resolve_view = resolve.create_view(&Default::default());
        let depth = target(
            SAMPLES,
            DEPTH_FORMAT,
            wgpu::TextureUsages::RENDER_ATTACHMENT,
        )
        .create_view(&Default::default());
        (msaa, resolve, resolve_view, depth)
    }

    fn object_buffer(
        device: &wgpu::Device,
        layout: &wgpu::BindGroupLayout,
        capacity: u64,
    ) -> (wgpu::Buffer, wgpu::BindGroup) {
        let buffer = device.create_buffer(&wgpu::BufferDescriptor {
            label: None,
            size: capacity * OBJECT_STRIDE,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: None,
            layout,
            entries: &[wgpu::BindGroupEntry {
                binding: 0,
                resource: wgpu::BindingResource::Buffer(wgpu::BufferBinding {
                    buffer: &buffer,
                    offset: 0,
                    size: wgpu::BufferSize::new(144),
                }),
            }],
        });
        (buffer, group)
    }

    /// The adapter in use, e.g. `llvmpipe (LLVM 15.0.6, 256 bits) (Vulkan, Cpu)`.
    pub fn adapter(&self) -> &str {
        &self.adapter
    }

    /// Image size.
    pub fn size(&self) -> (u32, u32) {
        (self.width, self.height)
    }

    fn upload(&mut self, m: &Mesh) -> usize {
        let v = vertex_bytes(m);
        let vertices = self
            .device
            .create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: None,
                contents: bytemuck::cast_slice(&v),
                usage: wgpu::BufferUsages::VERTEX,
            });
        let indices = self
            .device
            .create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: None,
                contents: bytemuck::cast_slice(&m.indices),
                usage: wgpu::BufferUsages::INDEX,
            });
        let (mut lo, mut hi) = ([f32::INFINITY; 3], [f32::NEG_INFINITY; 3]);
        for p in &m.positions {
            for k in 0..3 {
                lo[k] = lo[k].min(p[k]);
                hi[k] = hi[k].max(p[k]);
            }
        }
        self.meshes.push(GpuMesh {
            vertices,
            indices,
            count: m.indices.len() as u32,
            lo,
            hi,
        });
        self.meshes.len() - 1
    }

    /// Uploads a scene's meshes; returns the index of its first mesh (pass it to `render`).
    pub fn load_scene(&mut self, scene: &Scene) -> usize {
        let first = self.meshes.len();
        for m in &scene.meshes {
            self.upload(m);
        }
        first
    }

    /// Renders `scene` (loaded at `first_mesh`) at `snapshot` seen by `camera`; returns the
    /// image as RGBA8, rows top to bottom. `force_scale` is the arrow length per newton \[m/N\]
    /// and `error_scale` the force error \[N\] that turns the arrow fully red. Frames
    /// [`submit`](Self::submit)ted before and not yet received are received (and dropped) first.
    pub fn render(
        &mut self,
        scene: &Scene,
        first_mesh: usize,
        snapshot: &Snapshot,
        camera: &Camera,
        force_scale: f64,
        error_scale: f64,
    ) -> Result<Vec<u8>, RenderError> {
        let mut out = Vec::new();
        while self.receive(&mut out, Pixels::Rgba)? {}
        self.submit(
            scene,
            first_mesh,
            snapshot,
            camera,
            force_scale,
            error_scale,
        )?;
        self.receive(&mut out, Pixels::Rgba)?;
        Ok(out)
    }

    /// Starts rendering a frame (arguments as for [`render`](Self::render)) and returns
    /// without waiting for it: the GPU draws it while the caller works on the frame before.
    /// The frame drawn before is first queued for reading back (its copy goes before this
    /// draw, which reuses the render targets). At most
    /// [`MAX_IN_FLIGHT`](Self::MAX_IN_FLIGHT) frames are in flight ([`RenderError::InFlight`]
    /// past that); [`receive`](Self::receive) gets them, oldest first.
    pub fn submit(
        &mut self,
        scene: &Scene,
        first_mesh: usize,
        snapshot: &Snapshot,
        camera: &Camera,
        force_scale: f64,
        error_scale: f64,
    ) -> Result<(), RenderError> {
        if self.in_flight() >= Self::MAX_IN_FLIGHT {
            return Err(RenderError::InFlight(self.in_flight()));
        }
        self.stage_drawn()?;
        let clock = Instant::now();
        let mut draws = self.draw_list(scene, first_mesh, snapshot);
        self.push_arrow(&mut draws, snapshot, camera, force_scale, error_scale);
        let view_proj = camera.view_projection(f64::from(self.width) / f64::from(self.height));
        let region = self.redraw_region(&draws, &view_proj);
        self.write_uniforms(&draws, &view_proj, camera);
        let mut encoder = self.device.create_command_encoder(&Default::default());
        let rect = region.unwrap_or(Rect::full(self.width, self.height));
        if !rect.is_empty() {
            self.encode_pass(&mut encoder, &draws, region);
            if let Some(resolver) = &self.resolver {
                Self::encode_resolve(&mut encoder, resolver, &self.resolve_view, rect);
            }
        }
        self.queue.submit([encoder.finish()]);
        self.times.redrawn += rect.area();
        self.drawn = true;
        self.times.draw += clock.elapsed();
        Ok(())
    }

    /// Submits the copy of the frame in the resolve texture (if it holds one not copied yet)
    /// into a free staging buffer, to be mapped when done.
    fn stage_drawn(&mut self) -> Result<(), RenderError> {
        if !self.drawn {
            return Ok(());
        }
        let clock = Instant::now();
        let slot = self
            .readback
            .free_slot()
            .ok_or(RenderError::InFlight(self.in_flight()))?;
        let mut encoder = self.device.create_command_encoder(&Default::default());
        self.readback.record_copy(&mut encoder, &self.resolve, slot);
        let submission = self.queue.submit([encoder.finish()]);
        self.readback.submitted(slot, submission);
        self.drawn = false;
        self.times.readback += clock.elapsed();
        Ok(())
    }

    /// Waits for the oldest frame in flight and writes it into `out` (resized to fit) as
    /// `pixels`, rows top to bottom. False, `out` untouched, when no frame is in flight.
    pub fn receive(&mut self, out: &mut Vec<u8>, pixels: Pixels) -> Result<bool, RenderError> {
        if self.readback.in_flight() == 0 {
            self.stage_drawn()?;
        }
        let Some((wait, copy)) = self.readback.receive(&self.device, out, pixels)? else {
            return Ok(false);
        };
        self.times.frames += 1;
        self.times.readback += wait;
        self.times.copy += copy;
        Ok(true)
    }

    /// Frames in flight at most: one drawn (or being drawn) and one being read back, so that
    /// frame i+1 draws while the caller works on frame i. A [`submit`](Self::submit) past it
    /// fails; [`receive`](Self::receive) one first.
    pub const MAX_IN_FLIGHT: usize = 2;

    /// The number of frames submitted and not yet received.
    pub fn in_flight(&self) -> usize {
        self.readback.in_flight() + usize::from(self.drawn)
    }

    /// The time spent in each stage since the last call (or since the renderer was made).
    pub fn take_times(&mut self) -> StageTimes {
        std::mem::take(&mut self.times)
    }

    /// What to draw: each scene object at its body's pose and the three position markers.
    fn draw_list(&self, scene: &Scene, first_mesh: usize, snapshot: &Snapshot) -> Vec<Draw> {
        let mut draws = Vec::new();
        for o in &scene.objects {
            let pose = match o.body {
                Some(b) => snapshot.body_poses.get(b).copied().unwrap_or_default() * o.pose,
                None => o.pose,
            };
            draws.push(Draw {
                mesh: first_mesh + o.mesh,
                model: pose.to_homogeneous(),
                color: o.color,
                moving: o.body.is_some(),
            });
        }
        let scaled = |p: &Point3<f64>, s: Vector3<f64>| {
            Matrix4::new_translation(&p.coords) * Matrix4::new_nonuniform_scaling(&s)
        };
        for (p, c) in [
            (snapshot.desired, [0.45, 0.45, 0.45, 1.0]),
            (snapshot.compliant, [0.10, 0.30, 0.85, 1.0]),
            (snapshot.tool_tip, [0.85, 0.10, 0.10, 1.0]),
        ] {
            draws.push(Draw {
                mesh: self.builtin[0],
                model: scaled(&p, Vector3::repeat(0.004)),
                color: c,
                moving: true,
            });
        }
        draws
    }

    /// The background as a render pass clears to: sRGB-encoded, opaque.
    fn clear_color() -> [f64; 4] {
        [
            srgb_encode(CLEAR[0]),
            srgb_encode(CLEAR[1]),
            srgb_encode(CLEAR[2]),
            1.0,
        ]
    }

    /// The part of this frame that can differ from the resolved frame before it (see
    /// [`crate::region`]): `None` for the whole frame (the first one, or the camera or a still
    /// draw changed, or a moving draw has a corner behind the eye), else the rectangle around
    /// the moving draws now and then (empty when there are none). Remembers this frame.
    fn redraw_region(&mut self, draws: &[Draw], view_proj: &Matrix4<f64>) -> Option<Rect> {
        let (w, h) = (self.width, self.height);
        let still: Vec<_> = draws
            .iter()
            .filter(|d| !d.moving)
            .map(|d| (d.mesh, mat4(&d.model), d.color))
            .collect();
        let moving = draws
            .iter()
            .filter(|d| d.moving)
            .try_fold(Rect::default(), |r, d| {
                let m = &self.meshes[d.mesh];
                screen_rect(view_proj, &d.model, m.lo, m.hi, w, h).map(|s| r.union(s))
            });
        let view_proj = mat4(view_proj);
        // Exact equality on purpose: any change to the camera or a still draw, however small,
        // can change pixels anywhere.
        #[allow(clippy::float_cmp)]
        let before = self
            .shown
            .take()
            .filter(|s| s.view_proj == view_proj && s.still == still);
        let region = match (moving, before) {
            (Some(now), Some(before)) => Some(now.union(before.moving)),
            _ => None,
        };
        self.shown = Some(Shown {
            view_proj,
            still,
            moving: moving.unwrap_or(Rect::full(w, h)),
        });
        region
    }

    /// The force on the tool as an arrow (shaft and head), drawn beside the tool (offset
    /// across the view) so that the tool does not hide it.
    fn push_arrow(
        &self,
        draws: &mut Vec<Draw>,
        snapshot: &Snapshot,
        camera: &Camera,
        force_scale: f64,
        error_scale: f64,
    ) {
        let f = snapshot.force;
        let length = f.norm() * force_scale;
        if length > 1e-4 {
            let err = ((snapshot.desired_force - snapshot.measured_force).abs() / error_scale)
                .min(1.0) as f32;
            let color = [0.1 + 0.85 * err, 0.75 * (1.0 - err) + 0.1, 0.1, 1.0];
            let to_eye = (camera.eye - snapshot.tool_tip).normalize();
            let side = f.cross(&to_eye);
            let side = if side.norm() > 1e-9 {
                side.normalize() * 0.03
            } else {
                Vector3::zeros()
            };
            let pose = arrow_pose(&(snapshot.tool_tip + side), &f).to_homogeneous();
            let head = (0.25 * length).min(0.03);
            draws.push(Draw {
                mesh: self.builtin[1],
                model: pose
                    * Matrix4::new_nonuniform_scaling(&Vector3::new(0.005, 0.005, length - head)),
                color,
                moving: true,
            });
            draws.push(Draw {
                mesh: self.builtin[2],
                model: pose
                    * Matrix4::new_translation(&Vector3::new(0.0, 0.0, length - head))
                    * Matrix4::new_nonuniform_scaling(&Vector3::new(0.012, 0.012, head)),
                color,
                moving: true,
            });
        }
    }

    /// The per-object uniforms (model and normal matrices, colour; the grid's last) and the
    /// globals (view-projection, light, eye), written to their buffers.
    fn write_uniforms(&mut self, draws: &[Draw], view_proj: &Matrix4<f64>, camera: &Camera) {
        let count = draws.len() as u64 + 1;
        if count > self.capacity {
            self.capacity = count.next_power_of_two();
            let (b, g) = Self::object_buffer(&self.device, &self.object_layout, self.capacity);
            self.objects = b;
            self.objects_group = g;
        }
        let mut data = vec![0u8; (count * OBJECT_STRIDE) as usize];
        let mut put = |i: usize, model: &Matrix4<f64>, color: [f32; 4]| {
            let lin: Matrix3<f64> = model.fixed_view::<3, 3>(0, 0).into_owned();
            let normal = lin
                .try_inverse()
                .map_or(Matrix4::identity(), |inv| inv.transpose().to_homogeneous());
            let mut v = Vec::with_capacity(36);
            v.extend(mat4(model));
            v.extend(mat4(&normal));
            v.extend(color);
            let bytes: &[u8] = bytemuck::cast_slice(&v);
            let at = i * OBJECT_STRIDE as usize;
            data[at..at + bytes.len()].copy_from_slice(bytes);
        };
        for (i, d) in draws.iter().enumerate() {
            put(i, &d.model, d.color);
        }
        put(draws.len(), &Matrix4::identity(), [0.62, 0.62, 0.62, 1.0]);
        self.queue.write_buffer(&self.objects, 0, &data);
        let mut g = Vec::with_capacity(24);
        g.extend(mat4(view_proj));
        g.extend([0.55f32, 0.45, -0.7, 0.0]);
        g.extend([
            camera.eye.x as f32,
            camera.eye.y as f32,
            camera.eye.z as f32,
            1.0,
        ]);
        self.queue
            .write_buffer(&self.globals, 0, bytemuck::cast_slice(&g));
    }

    /// The render pass into the multisampled targets: cleared whole when `region` is `None`,
    /// else loaded and cleared inside the `region` scissor (by a full-screen triangle); then
    /// the grid's lines and every draw lit. Both targets are stored for the next partial
    /// redraw. Without a shader resolve (GL) the pass resolves the whole frame at its end:
    /// outside the region the samples are those of the frame before, so are their means.
    fn encode_pass(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        draws: &[Draw],
        region: Option<Rect>,
    ) {
        let [r, g, b, a] = Self::clear_color();
        let (color_load, depth_load) = match region {
            None => (
                wgpu::LoadOp::Clear(wgpu::Color { r, g, b, a }),
                wgpu::LoadOp::Clear(1.0),
            ),
            Some(_) => (wgpu::LoadOp::Load, wgpu::LoadOp::Load),
        };
        let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: None,
            color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                view: &self.msaa,
                depth_slice: None,
                resolve_target: self.resolver.is_none().then_some(&self.resolve_view),
                ops: wgpu::Operations {
                    load: color_load,
                    store: wgpu::StoreOp::Store,
                },
            })],
            depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                view: &self.depth,
                depth_ops: Some(wgpu::Operations {
                    load: depth_load,
                    store: wgpu::StoreOp::Store,
                }),
                stencil_ops: None,
            }),
            timestamp_writes: None,
            occlusion_query_set: None,
            multiview_mask: None,
        });
        if let Some(rect) = region {
            pass.set_scissor_rect(rect.x0, rect.y0, rect.x1 - rect.x0, rect.y1 - rect.y0);
            pass.set_pipeline(&self.clear);
            pass.draw(0..3, 0..1);
            // The draws unscissored: on llvmpipe a scissor edge changes which samples a line
            // or triangle crossing it covers in the pixels along that edge.
            pass.set_scissor_rect(0, 0, self.width, self.height);
        }
        pass.set_bind_group(0, &self.globals_group, &[]);
        pass.set_pipeline(&self.lines);
        pass.set_bind_group(
            1,
            &self.objects_group,
            &[(draws.len() as u64 * OBJECT_STRIDE) as u32],
        );
        pass.set_vertex_buffer(0, self.grid.0.slice(..));
        pass.draw(0..self.grid.1, 0..1);
        let mut blended = None;
        for (i, d) in draws.iter().enumerate() {
            let blend = d.color[3] < 1.0;
            if blended != Some(blend) {
                pass.set_pipeline(if blend { &self.lit } else { &self.opaque });
                blended = Some(blend);
            }
            let m = &self.meshes[d.mesh];
            pass.set_bind_group(1, &self.objects_group, &[(i as u64 * OBJECT_STRIDE) as u32]);
            pass.set_vertex_buffer(0, m.vertices.slice(..));
            pass.set_index_buffer(m.indices.slice(..), wgpu::IndexFormat::Uint32);
            pass.draw_indexed(0..m.count, 0, 0..1);
        }
    }

    /// The resolve pass: the mean of each pixel's samples into the resolved frame, inside
    /// `rect`; the pixels outside keep the frame before.
    fn encode_resolve(
        encoder: &mut wgpu::CommandEncoder,
        (pipeline, group): &(wgpu::RenderPipeline, wgpu::BindGroup),
        target: &wgpu::TextureView,
        rect: Rect,
    ) {
        let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: None,
            color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                view: target,
                depth_slice: None,
                resolve_target: None,
                ops: wgpu::Operations {
                    load: wgpu::LoadOp::Load,
                    store: wgpu::StoreOp::Store,
                },
            })],
            depth_stencil_attachment: None,
            timestamp_writes: None,
            occlusion_query_set: None,
            multiview_mask: None,
        });
        pass.set_scissor_rect(rect.x0, rect.y0, rect.x1 - rect.x0, rect.y1 - rect.y0);
        pass.set_pipeline(pipeline);
        pass.set_bind_group(0, group, &[]);
        pass.draw(0..3, 0..1);
    }
}
