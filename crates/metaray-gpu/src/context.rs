//! The device: adapter choice, limits, pipelines, and error capture.

use metaray::{Error, Result};
use std::sync::{Arc, Mutex};

/// The trace shader: the shared declarations, then the twins of trace.rs, integrator/whitted.rs and render.rs.
pub const TRACE_SHADER: &str = concat!(
    include_str!("../shaders/common.wgsl"),
    include_str!("../shaders/trace.wgsl"),
    include_str!("../shaders/shade.wgsl"),
    include_str!("../shaders/render.wgsl"),
);

/// The path integrator's shader: the trace shader's functions and `path_pixels`, compiled on
/// the first path-traced frame (llvmpipe takes long over a cold compile, and most devices never
/// path-trace).
pub const PATH_SHADER: &str = concat!(
    include_str!("../shaders/common.wgsl"),
    include_str!("../shaders/trace.wgsl"),
    include_str!("../shaders/shade.wgsl"),
    include_str!("../shaders/render.wgsl"),
    include_str!("../shaders/fresnel.wgsl"),
    include_str!("../shaders/microfacet.wgsl"),
    include_str!("../shaders/bsdf.wgsl"),
    include_str!("../shaders/environment.wgsl"),
    include_str!("../shaders/light.wgsl"),
    include_str!("../shaders/path.wgsl"),
);

/// The demo motion shader.
pub const ANIMATE_SHADER: &str = include_str!("../shaders/animate.wgsl");

/// Usage of the buffers compute passes share: bound as storage, written from the host, copied.
pub const STORAGE_BUFFER: wgpu::BufferUsages = wgpu::BufferUsages::STORAGE
    .union(wgpu::BufferUsages::COPY_SRC)
    .union(wgpu::BufferUsages::COPY_DST);

/// Bytes of the trace's `TreeState` (shaders/common.wgsl, [`crate::layout::TreeState`]).
pub const TREE_STATE_BYTES: u64 = 32;

/// Which adapters may be used.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum AdapterChoice {
    /// The best adapter there is, software ones (llvmpipe, WARP, SwiftShader) included.
    Any,
    /// Only a hardware adapter (`--backend auto`: a software one is slower than the CPU backend).
    Hardware,
}

/// A device with the metaray pipelines, shared by every frame.
pub struct GpuContext {
    pub(crate) device: wgpu::Device,
    pub(crate) queue: wgpu::Queue,
    pub(crate) info: wgpu::AdapterInfo,
    pub(crate) limits: wgpu::Limits,
    pub(crate) trace_layout: wgpu::BindGroupLayout,
    /// `frame_state` of the trace shader: the tree state of a tree built on the device.
    pub(crate) frame_state_pipeline: wgpu::ComputePipeline,
    pub(crate) animate_layout: wgpu::BindGroupLayout,
    pub(crate) animate_pipeline: wgpu::ComputePipeline,
    /// The entry points of [`crate::integrators::DEVICE_INTEGRATORS`], each compiled on its
    /// first frame.
    integrator_pipelines:
        [std::sync::OnceLock<wgpu::ComputePipeline>; crate::integrators::DEVICE_INTEGRATORS.len()],
    errors: Arc<Mutex<Vec<String>>>,
    lost: Arc<Mutex<Option<String>>>,
}

/// True for adapters that run on the CPU.
pub fn is_software(info: &wgpu::AdapterInfo) -> bool {
    let name = info.name.to_lowercase();
    info.device_type == wgpu::DeviceType::Cpu
        || ["llvmpipe", "lavapipe", "swiftshader", "warp", "softpipe"]
            .iter()
            .any(|s| name.contains(s))
}

fn preference(info: &wgpu::AdapterInfo) -> u32 {
    match info.device_type {
        wgpu::DeviceType::DiscreteGpu => 0,
        wgpu::DeviceType::IntegratedGpu => 1,
        wgpu::DeviceType::VirtualGpu => 2,
        wgpu::DeviceType::Other => 3,
        wgpu::DeviceType::Cpu => 4,
    }
}

/// On Linux, why no hardware adapter can exist without asking Vulkan: every hardware driver
/// opens a device node (`/dev/dri/renderD*` for Mesa's AMD and Intel drivers, `/dev/nvidia*`
/// for NVIDIA's, `/dev/dxg` under WSL), and enumerating the adapters costs about 45 ms, which
/// `--backend auto` then pays for nothing on a machine without a GPU. `None` elsewhere, or
/// where a node exists.
fn no_gpu_device_node() -> Option<String> {
    if !cfg!(target_os = "linux") {
        return None;
    }
    let exists = |path: &str| std::path::Path::new(path).exists();
    let render_node = std::fs::read_dir("/dev/dri").is_ok_and(|entries| {
        entries
            .flatten()
            .any(|e| e.file_name().to_string_lossy().starts_with("renderD"))
    });
    let present =
        render_node || exists("/dev/nvidia0") || exists("/dev/nvidiactl") || exists("/dev/dxg");
    (!present).then(|| "no GPU device node: /dev/dri/renderD*, /dev/nvidia*, /dev/dxg".to_string())
}

fn device_error(reason: impl Into<String>) -> Error {
    Error::Device {
        reason: reason.into(),
    }
}

impl GpuContext {
    /// Opens the best adapter allowed by `choice` and compiles the pipelines.
    pub fn new(choice: AdapterChoice) -> Result<GpuContext> {
        pollster::block_on(Self::open(choice))
    }

    async fn open(choice: AdapterChoice) -> Result<GpuContext> {
        if choice == AdapterChoice::Hardware {
            if let Some(why) = no_gpu_device_node() {
                return Err(device_error(format!("no hardware GPU adapter ({why})")));
            }
        }
        let instance =
            wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle_from_env());
        let mut adapters = instance.enumerate_adapters(wgpu::Backends::all()).await;
        let found: Vec<String> = adapters.iter().map(|a| describe(&a.get_info())).collect();
        adapters.retain(|a| {
            let info = a.get_info();
            choice == AdapterChoice::Any || !is_software(&info)
        });
        adapters.sort_by_key(|a| preference(&a.get_info()));
        let Some(adapter) = adapters.into_iter().next() else {
            return Err(device_error(if found.is_empty() {
                "no GPU adapter found (on Debian, `apt-get install mesa-vulkan-drivers libvulkan1` \
                 provides the software one)"
                    .to_string()
            } else {
                format!("no hardware GPU adapter (found only {})", found.join(", "))
            }));
        };
        let info = adapter.get_info();
        let limits = adapter.limits();
        let (device, queue) = adapter
            .request_device(&wgpu::DeviceDescriptor {
                label: Some("metaray device"),
                required_features: wgpu::Features::empty(),
                // The adapter's own limits: large scenes need its largest storage bindings.
                required_limits: limits.clone(),
                experimental_features: wgpu::ExperimentalFeatures::disabled(),
                memory_hints: wgpu::MemoryHints::Performance,
                trace: wgpu::Trace::Off,
            })
            .await
            .map_err(|e| {
                device_error(format!(
                    "{}: requesting a device failed: {e}",
                    describe(&info)
                ))
            })?;
        let errors: Arc<Mutex<Vec<String>>> = Arc::default();
        let sink = errors.clone();
        device.on_uncaptured_error(Arc::new(move |e: wgpu::Error| {
            if let Ok(mut list) = sink.lock() {
                list.push(e.to_string());
            }
        }));
        let lost: Arc<Mutex<Option<String>>> = Arc::default();
        let lost_sink = lost.clone();
        device.set_device_lost_callback(move |reason, message| {
            if let Ok(mut slot) = lost_sink.lock() {
                *slot = Some(format!("{reason:?}: {message}"));
            }
        });

        let storage = |binding: u32, read_only: bool| wgpu::BindGroupLayoutEntry {
            binding,
            visibility: wgpu::ShaderStages::COMPUTE,
            ty: wgpu::BindingType::Buffer {
                ty: wgpu::BufferBindingType::Storage { read_only },
                has_dynamic_offset: false,
                min_binding_size: None,
            },
            count: None,
        };
        // Parameters: read-only storage (see PARAMS).
        let params = |binding: u32, has_dynamic_offset: bool| wgpu::BindGroupLayoutEntry {
            binding,
            visibility: wgpu::ShaderStages::COMPUTE,
            ty: wgpu::BindingType::Buffer {
                ty: PARAMS,
                has_dynamic_offset,
                min_binding_size: None,
            },
            count: None,
        };
        let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
        let trace_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("metaray trace bindings"),
            entries: &[
                params(0, true),
                storage(1, true),
                storage(4, true),
                storage(5, true),
                storage(6, false),
                storage(7, false),
                storage(8, false),
                storage(9, true),
                // The path integrator's environment map (path.wgsl).
                storage(10, true),
                // A moving frame's boxes and displacements (common.wgsl).
                storage(11, true),
            ],
        });
        let frame_state_pipeline = compute_pipeline(
            &device,
            "metaray frame state",
            TRACE_SHADER,
            "frame_state",
            &trace_layout,
        );
        let animate_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("metaray animate bindings"),
            entries: &[params(0, false), storage(1, true), storage(2, false)],
        });
        let animate_pipeline = compute_pipeline(
            &device,
            "metaray animate",
            ANIMATE_SHADER,
            "animate",
            &animate_layout,
        );
        if let Some(e) = scope.pop().await {
            return Err(device_error(format!(
                "{}: building the pipelines failed: {e}",
                describe(&info)
            )));
        }
        Ok(GpuContext {
            device,
            queue,
            info,
            limits,
            trace_layout,
            frame_state_pipeline,
            animate_layout,
            animate_pipeline,
            integrator_pipelines: Default::default(),
            errors,
            lost,
        })
    }

    /// The pipeline of [`crate::integrators::DEVICE_INTEGRATORS`]`[index]`, compiled on its
    /// first call (validation errors surface through the frame's error scope like any other).
    pub(crate) fn integrator_pipeline(&self, index: usize) -> &wgpu::ComputePipeline {
        self.integrator_pipelines[index].get_or_init(|| {
            let twin = &crate::integrators::DEVICE_INTEGRATORS[index];
            compute_pipeline(
                &self.device,
                &format!("metaray {}", twin.name),
                twin.shader,
                twin.entry_point,
                &self.trace_layout,
            )
        })
    }

    /// "name (backend, device type)", as the CLI reports it.
    pub fn adapter_description(&self) -> String {
        describe(&self.info)
    }

    /// The device (for tests that run one shader function alone).
    pub fn device(&self) -> &wgpu::Device {
        &self.device
    }

    /// The device's queue.
    pub fn queue(&self) -> &wgpu::Queue {
        &self.queue
    }

    /// True when the adapter runs on the CPU (llvmpipe and the like).
    pub fn is_software(&self) -> bool {
        is_software(&self.info)
    }

    /// The device's limits (the adapter's own: large scenes need its largest bindings).
    pub fn limits(&self) -> &wgpu::Limits {
        &self.limits
    }

    /// The largest storage buffer the device binds, in bytes.
    pub fn max_binding_bytes(&self) -> u64 {
        self.limits
            .max_storage_buffer_binding_size
            .min(self.limits.max_buffer_size)
    }

    /// Fails with the first error the device reported since the last check (validation errors,
    /// out-of-memory, a lost device).
    pub fn check(&self) -> Result<()> {
        if let Some(reason) = self.lost.lock().ok().and_then(|l| l.clone()) {
            return Err(device_error(format!(
                "{}: device lost ({reason})",
                describe(&self.info)
            )));
        }
        let first = self.errors.lock().ok().and_then(|mut list| {
            let first = list.first().cloned();
            list.clear();
            first
        });
        match first {
            Some(e) => Err(device_error(format!("{}: {e}", describe(&self.info)))),
            None => Ok(()),
        }
    }

    /// Blocks until the submission has finished.
    pub(crate) fn wait(&self, submission: wgpu::SubmissionIndex) -> Result<()> {
        self.device
            .poll(wgpu::PollType::Wait {
                submission_index: Some(submission),
                timeout: None,
            })
            .map_err(|e| {
                device_error(format!(
                    "{}: waiting for the GPU failed: {e}",
                    describe(&self.info)
                ))
            })?;
        self.check()
    }
}

fn describe(info: &wgpu::AdapterInfo) -> String {
    format!("{} ({:?}, {:?})", info.name, info.backend, info.device_type)
}

/// A bind group layout of buffers at bindings 0, 1, … of the compute stage, of the kinds given
/// (parameters, read-only or read-write storage), none with a dynamic offset.
pub(crate) fn buffer_layout(
    device: &wgpu::Device,
    label: &str,
    kinds: &[wgpu::BufferBindingType],
) -> wgpu::BindGroupLayout {
    let entries: Vec<wgpu::BindGroupLayoutEntry> = (0..)
        .zip(kinds)
        .map(|(binding, &ty)| wgpu::BindGroupLayoutEntry {
            binding,
            visibility: wgpu::ShaderStages::COMPUTE,
            ty: wgpu::BindingType::Buffer {
                ty,
                has_dynamic_offset: false,
                min_binding_size: None,
            },
            count: None,
        })
        .collect();
    device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
        label: Some(label),
        entries: &entries,
    })
}

/// A [`buffer_layout`] of `kinds` and one compute pipeline per entry point of `source` on it.
pub(crate) fn compute_pipelines<const N: usize>(
    device: &wgpu::Device,
    label: &str,
    source: &str,
    kinds: &[wgpu::BufferBindingType],
    entry_points: [&str; N],
) -> (wgpu::BindGroupLayout, [wgpu::ComputePipeline; N]) {
    let layout = buffer_layout(device, &format!("{label} bindings"), kinds);
    let pipelines =
        entry_points.map(|entry| compute_pipeline(device, label, source, entry, &layout));
    (layout, pipelines)
}

/// [`buffer_layout`]'s kinds: a stage's parameters. They are read-only storage, not uniform
/// buffers: Mesa's lavapipe compiles a new variant of a shader for each set of the uniform values
/// its branches and loops read (it inlines uniforms), so each dispatch band, sample range and
/// scene was a cold compile of its own on llvmpipe.
pub(crate) const PARAMS: wgpu::BufferBindingType =
    wgpu::BufferBindingType::Storage { read_only: true };
/// See [`PARAMS`].
pub(crate) const READ: wgpu::BufferBindingType =
    wgpu::BufferBindingType::Storage { read_only: true };
/// See [`PARAMS`].
pub(crate) const WRITE: wgpu::BufferBindingType =
    wgpu::BufferBindingType::Storage { read_only: false };

pub(crate) fn compute_pipeline(
    device: &wgpu::Device,
    label: &str,
    source: &str,
    entry_point: &str,
    layout: &wgpu::BindGroupLayout,
) -> wgpu::ComputePipeline {
    let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some(label),
        source: wgpu::ShaderSource::Wgsl(source.into()),
    });
    let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
        label: Some(label),
        bind_group_layouts: &[Some(layout)],
        immediate_size: 0,
    });
    device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
        label: Some(label),
        layout: Some(&pipeline_layout),
        module: &module,
        entry_point: Some(entry_point),
        compilation_options: Default::default(),
        cache: None,
    })
}
