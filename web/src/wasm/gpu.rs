//! The 3D view on wgpu: every box of the scene is one instance of a unit
//! cube, lit by one directional light. WebGPU where the browser gives an
//! adapter, WebGL2 otherwise (wgpu's detection asks for an adapter first,
//! since `navigator.gpu` can exist without one).

use dqrm_shared::render::RenderBox;
use nalgebra::Matrix4;
use web_sys::HtmlCanvasElement;
use wgpu::util::DeviceExt;

const SHADER: &str = r#"
struct Uniforms { view_proj: mat4x4<f32>, light: vec4<f32>, eye: vec4<f32> };
@group(0) @binding(0) var<uniform> u: Uniforms;

struct VIn {
  @location(0) pos: vec3<f32>, @location(1) normal: vec3<f32>,
  @location(2) ax: vec4<f32>, @location(3) ay: vec4<f32>, @location(4) az: vec4<f32>,
  @location(5) centre: vec4<f32>, @location(6) colour: vec4<f32>,
};
struct VOut {
  @builtin(position) clip: vec4<f32>, @location(0) normal: vec3<f32>, @location(1) colour: vec3<f32>,
  @location(2) world: vec3<f32>,
};

@vertex fn vs(v: VIn) -> VOut {
  let world = v.centre.xyz + v.ax.xyz * v.pos.x + v.ay.xyz * v.pos.y + v.az.xyz * v.pos.z;
  let n = normalize(normalize(v.ax.xyz) * v.normal.x + normalize(v.ay.xyz) * v.normal.y + normalize(v.az.xyz) * v.normal.z);
  var o: VOut;
  o.clip = u.view_proj * vec4<f32>(world, 1.0);
  o.normal = n;
  o.colour = v.colour.rgb;
  o.world = world;
  return o;
}

@fragment fn fs(i: VOut) -> @location(0) vec4<f32> {
  let n = normalize(i.normal);
  let l = normalize(u.light.xyz);
  let diffuse = max(dot(n, l), 0.0);
  let h = normalize(l + normalize(u.eye.xyz - i.world));
  let specular = 0.15 * pow(max(dot(n, h), 0.0), 24.0);
  let lit = i.colour * (0.42 + 0.58 * diffuse) + vec3<f32>(specular);
  // Distance fog towards the background, so depth reads at a glance.
  let fog = clamp((distance(u.eye.xyz, i.world) - 0.8) / 3.0, 0.0, 0.6);
  return vec4<f32>(mix(lit, vec3<f32>(0.05, 0.055, 0.065), fog), 1.0);
}
"#;

/// Floats per instance: three scaled axes, the centre, the colour (vec4s).
const INSTANCE_FLOATS: usize = 20;
const DEPTH: wgpu::TextureFormat = wgpu::TextureFormat::Depth24Plus;
const CLEAR: wgpu::Color = wgpu::Color { r: 0.05, g: 0.055, b: 0.065, a: 1.0 };
const LIGHT: [f32; 4] = [0.4, 0.25, 1.0, 0.0];

pub struct Gpu {
    surface: wgpu::Surface<'static>,
    device: wgpu::Device,
    queue: wgpu::Queue,
    config: wgpu::SurfaceConfiguration,
    pipeline: wgpu::RenderPipeline,
    cube: wgpu::Buffer,
    cube_vertices: u32,
    uniforms: wgpu::Buffer,
    bind_group: wgpu::BindGroup,
    instances: wgpu::Buffer,
    capacity: usize,
    depth: wgpu::TextureView,
    /// "webgpu" or "webgl2".
    pub backend: &'static str,
}

fn bytes(v: &[f32]) -> Vec<u8> {
    v.iter().flat_map(|f| f.to_le_bytes()).collect()
}

impl Gpu {
    pub async fn new(canvas: HtmlCanvasElement) -> Result<Self, String> {
        let (w, h) = (canvas.width().max(1), canvas.height().max(1));
        let mut desc = wgpu::InstanceDescriptor::new_without_display_handle();
        desc.backends = wgpu::Backends::BROWSER_WEBGPU | wgpu::Backends::GL;
        let instance = wgpu::util::new_instance_with_webgpu_detection(desc).await;
        let surface = instance
            .create_surface(wgpu::SurfaceTarget::Canvas(canvas))
            .map_err(|e| format!("the 3D view cannot use this canvas: {e}"))?;
        let options = wgpu::RequestAdapterOptions { compatible_surface: Some(&surface), ..Default::default() };
        let adapter = instance
            .request_adapter(&options)
            .await
            .map_err(|e| format!("no WebGPU or WebGL2 adapter for the 3D view ({e}); enable hardware acceleration"))?;
        let backend = if adapter.get_info().backend == wgpu::Backend::BrowserWebGpu { "webgpu" } else { "webgl2" };
        let limits = wgpu::Limits::downlevel_webgl2_defaults().using_resolution(adapter.limits());
        let (device, queue) = adapter
            .request_device(&wgpu::DeviceDescriptor { required_limits: limits, ..Default::default() })
            .await
            .map_err(|e| format!("the {backend} device failed: {e}"))?;
        let mut config =
            surface.get_default_config(&adapter, w, h).ok_or("the canvas does not support this adapter")?;
        // Colours as the agent's camera has them: prefer a non-sRGB format.
        let caps = surface.get_capabilities(&adapter);
        if let Some(&f) = caps.formats.iter().find(|f| !f.is_srgb()) {
            config.format = f;
        }
        surface.configure(&device, &config);
        let pipeline = pipeline(&device, config.format);
        let cube_data = cube();
        let cube = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("cube"),
            contents: &bytes(&cube_data),
            usage: wgpu::BufferUsages::VERTEX,
        });
        let uniforms = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("uniforms"),
            size: 96,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("uniforms"),
            layout: &pipeline.get_bind_group_layout(0),
            entries: &[wgpu::BindGroupEntry { binding: 0, resource: uniforms.as_entire_binding() }],
        });
        let capacity = 64;
        let instances = instance_buffer(&device, capacity);
        let depth = depth_view(&device, w, h);
        Ok(Self {
            surface,
            device,
            queue,
            config,
            pipeline,
            cube,
            cube_vertices: (cube_data.len() / 6) as u32,
            uniforms,
            bind_group,
            instances,
            capacity,
            depth,
            backend,
        })
    }

    pub fn size(&self) -> (u32, u32) {
        (self.config.width, self.config.height)
    }

    pub fn resize(&mut self, w: u32, h: u32) {
        let (w, h) = (w.max(1), h.max(1));
        if (w, h) != self.size() {
            self.config.width = w;
            self.config.height = h;
            self.surface.configure(&self.device, &self.config);
            self.depth = depth_view(&self.device, w, h);
        }
    }

    /// Draws `boxes` seen through `view_proj`.
    pub fn render(&mut self, boxes: &[RenderBox], view_proj: &Matrix4<f32>, eye: [f32; 3]) -> Result<(), String> {
        if boxes.len() > self.capacity {
            self.capacity = boxes.len().next_power_of_two();
            self.instances = instance_buffer(&self.device, self.capacity);
        }
        let mut u: Vec<f32> = view_proj.as_slice().to_vec();
        u.extend(LIGHT);
        u.extend([eye[0], eye[1], eye[2], 1.0]);
        self.queue.write_buffer(&self.uniforms, 0, &bytes(&u));
        self.queue.write_buffer(&self.instances, 0, &bytes(&instance_data(boxes)));
        let frame = match self.surface.get_current_texture() {
            wgpu::CurrentSurfaceTexture::Success(t) | wgpu::CurrentSurfaceTexture::Suboptimal(t) => t,
            wgpu::CurrentSurfaceTexture::Outdated | wgpu::CurrentSurfaceTexture::Lost => {
                self.surface.configure(&self.device, &self.config);
                return Ok(());
            }
            other => return Err(format!("the 3D view could not get a frame: {other:?}")),
        };
        let view = frame.texture.create_view(&Default::default());
        let mut encoder = self.device.create_command_encoder(&Default::default());
        {
            let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("scene"),
                color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                    view: &view,
                    depth_slice: None,
                    resolve_target: None,
                    ops: wgpu::Operations { load: wgpu::LoadOp::Clear(CLEAR), store: wgpu::StoreOp::Store },
                })],
                depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                    view: &self.depth,
                    depth_ops: Some(wgpu::Operations { load: wgpu::LoadOp::Clear(1.0), store: wgpu::StoreOp::Store }),
                    stencil_ops: None,
                }),
                ..Default::default()
            });
            pass.set_pipeline(&self.pipeline);
            pass.set_bind_group(0, &self.bind_group, &[]);
            pass.set_vertex_buffer(0, self.cube.slice(..));
            pass.set_vertex_buffer(1, self.instances.slice(..));
            pass.draw(0..self.cube_vertices, 0..boxes.len() as u32);
        }
        self.queue.submit([encoder.finish()]);
        self.queue.present(frame);
        Ok(())
    }
}

fn instance_data(boxes: &[RenderBox]) -> Vec<f32> {
    let mut out = Vec::with_capacity(boxes.len() * INSTANCE_FLOATS);
    for b in boxes {
        for i in 0..3 {
            let a = b.axes[i];
            out.extend([a[0] * b.half[i], a[1] * b.half[i], a[2] * b.half[i], 0.0]);
        }
        out.extend([b.centre[0], b.centre[1], b.centre[2], 1.0]);
        out.extend([b.rgb[0], b.rgb[1], b.rgb[2], 1.0]);
    }
    out
}

fn instance_buffer(device: &wgpu::Device, capacity: usize) -> wgpu::Buffer {
    device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("instances"),
        size: (capacity * INSTANCE_FLOATS * 4) as u64,
        usage: wgpu::BufferUsages::VERTEX | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    })
}

fn depth_view(device: &wgpu::Device, w: u32, h: u32) -> wgpu::TextureView {
    device
        .create_texture(&wgpu::TextureDescriptor {
            label: Some("depth"),
            size: wgpu::Extent3d { width: w, height: h, depth_or_array_layers: 1 },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: DEPTH,
            usage: wgpu::TextureUsages::RENDER_ATTACHMENT,
            view_formats: &[],
        })
        .create_view(&Default::default())
}

/// The unit cube `[-1, 1]³` as 36 vertices of (position, normal).
fn cube() -> Vec<f32> {
    let mut v = Vec::with_capacity(36 * 6);
    for axis in 0..3 {
        for sign in [-1.0f32, 1.0] {
            let (a, b) = ((axis + 1) % 3, (axis + 2) % 3);
            let corner = |s: f32, t: f32| {
                let mut p = [0.0f32; 3];
                p[axis] = sign;
                p[a] = s;
                p[b] = t;
                p
            };
            let quad = [corner(-1.0, -1.0), corner(1.0, -1.0), corner(1.0, 1.0), corner(-1.0, 1.0)];
            let mut n = [0.0f32; 3];
            n[axis] = sign;
            for i in [0, 1, 2, 0, 2, 3] {
                v.extend(quad[i]);
                v.extend(n);
            }
        }
    }
    v
}

fn pipeline(device: &wgpu::Device, format: wgpu::TextureFormat) -> wgpu::RenderPipeline {
    let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some("scene"),
        source: wgpu::ShaderSource::Wgsl(SHADER.into()),
    });
    let vec = |location: u32, offset: u64, format| wgpu::VertexAttribute { format, offset, shader_location: location };
    let cube_attrs = [vec(0, 0, wgpu::VertexFormat::Float32x3), vec(1, 12, wgpu::VertexFormat::Float32x3)];
    let instance_attrs: Vec<_> = (0..5).map(|i| vec(2 + i, 16 * u64::from(i), wgpu::VertexFormat::Float32x4)).collect();
    let buffers = [
        Some(wgpu::VertexBufferLayout {
            array_stride: 24,
            step_mode: wgpu::VertexStepMode::Vertex,
            attributes: &cube_attrs,
        }),
        Some(wgpu::VertexBufferLayout {
            array_stride: (INSTANCE_FLOATS * 4) as u64,
            step_mode: wgpu::VertexStepMode::Instance,
            attributes: &instance_attrs,
        }),
    ];
    device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
        label: Some("scene"),
        layout: None,
        vertex: wgpu::VertexState {
            module: &module,
            entry_point: Some("vs"),
            compilation_options: Default::default(),
            buffers: &buffers,
        },
        primitive: wgpu::PrimitiveState { cull_mode: None, ..Default::default() },
        depth_stencil: Some(wgpu::DepthStencilState {
            format: DEPTH,
            depth_write_enabled: Some(true),
            depth_compare: Some(wgpu::CompareFunction::Less),
            stencil: Default::default(),
            bias: Default::default(),
        }),
        multisample: Default::default(),
        fragment: Some(wgpu::FragmentState {
            module: &module,
            entry_point: Some("fs"),
            compilation_options: Default::default(),
            targets: &[Some(format.into())],
        }),
        multiview_mask: None,
        cache: None,
    })
}
