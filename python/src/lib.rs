//! `metaray._metaray`: the Python package's native half, a thin layer over the library's render
//! job (`metaray::job`), like the CLI. Keywords become `Settings` through the settings table; the job resolves and checks
//! them; the frame loop runs with the GIL released, on the backend `backend` names. The Python
//! half (`python/metaray/__init__.py`) turns array-likes into contiguous float32 arrays.

mod arrays;

use arrays::{balls_from_arrays, shapes_from_arrays};
use glam::Vec3;
use metaray::backend::{FnSink, FrameSink};
use metaray::frame::{Frame, FrameImage};
use metaray::job::RenderJob;
use metaray::settings::{self, Settings, Value};
use metaray::Error;
use metaray_gpu::{BackendChoice, OpenedBackend};
use numpy::{PyArray1, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::exceptions::{
    PyFileNotFoundError, PyKeyboardInterrupt, PyRuntimeError, PyTypeError, PyValueError,
};
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyInt, PyTuple};
use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::Duration;

/// A library error as the Python exception a user expects: bad input is `ValueError` with the
/// CLI's message, a missing file `FileNotFoundError`, a cancel `KeyboardInterrupt`.
fn to_py_err(e: Error) -> PyErr {
    match &e {
        Error::Io { source, .. } if source.kind() == std::io::ErrorKind::NotFound => {
            PyFileNotFoundError::new_err(e.to_string())
        }
        Error::Cancelled => PyKeyboardInterrupt::new_err("render cancelled"),
        _ if e.is_bad_input() => PyValueError::new_err(e.to_string()),
        _ => PyRuntimeError::new_err(e.to_string()),
    }
}

fn bad(message: impl Into<String>) -> PyErr {
    PyValueError::new_err(message.into())
}

/// A Python value in TOML's data model, which the settings table deserializes into each
/// setting's type: bools, whole and real numbers, strings and paths, sequences of them.
fn to_value(key: &str, value: &Bound<'_, PyAny>) -> PyResult<Value> {
    if let Ok(b) = value.cast::<PyBool>() {
        return Ok(Value::Boolean(b.is_true()));
    }
    if value.is_instance_of::<PyInt>() {
        if let Ok(i) = value.extract::<i64>() {
            return Ok(Value::Integer(i));
        }
    }
    if let Ok(s) = value.extract::<String>() {
        return Ok(Value::String(s));
    }
    if let Ok(f) = value.extract::<f64>() {
        return Ok(Value::Float(f));
    }
    if let Ok(p) = value.extract::<PathBuf>() {
        return Ok(Value::String(p.to_string_lossy().into_owned()));
    }
    if let Ok(items) = value.try_iter() {
        let items = items
            .map(|item| to_value(key, &item?))
            .collect::<PyResult<Vec<_>>>()?;
        return Ok(Value::Array(items));
    }
    Err(PyTypeError::new_err(format!(
        "{key} = {}: not a number, string, path or sequence",
        repr(value)
    )))
}

fn repr(value: &Bound<'_, PyAny>) -> String {
    value.repr().map_or("?".into(), |r| r.to_string())
}

/// Keywords into job settings through the settings table ([`metaray::settings`]); `None`
/// leaves a value unset.
fn overrides_from(keywords: Option<&Bound<'_, PyDict>>) -> PyResult<Settings> {
    let mut o = Settings::default();
    let Some(keywords) = keywords else {
        return Ok(o);
    };
    for (key, value) in keywords.iter() {
        let key: String = key.extract()?;
        let Some(spec) = settings::by_keyword(&key) else {
            return Err(PyTypeError::new_err(format!("unknown keyword '{key}'")));
        };
        // "auto": the source's ground (under the balls); None or False: none; a number: its
        // height.
        if spec.name == "ground" {
            if value.is_none() || value.extract::<bool>().is_ok_and(|b| !b) {
                o.no_ground = Some(true);
                continue;
            }
            if value.extract::<String>().is_ok_and(|s| s == "auto")
                || value.extract::<bool>().is_ok_and(|b| b)
            {
                continue;
            }
            if value.extract::<f32>().is_err() {
                return Err(bad("ground: expected \"auto\", None/False or a height"));
            }
        }
        if value.is_none() {
            continue;
        }
        // A constant environment as a triple, as `background` takes one (the setting itself is
        // text: a colour or a map's path).
        if spec.name == "environment" {
            if let Ok([r, g, b]) = value.extract::<[f32; 3]>() {
                o.set_from(spec.name, Value::String(format!("{r},{g},{b}")))
                    .map_err(|e| bad(format!("{key}: {}", e.message().trim())))?;
                continue;
            }
        }
        let converted = to_value(&key, &value)?;
        o.set_from(spec.name, converted)
            .map_err(|e| bad(format!("{key} = {}: {}", repr(&value), e.message().trim())))?;
    }
    Ok(o)
}

/// The settings table's keywords: `(keyword, doc, default)` for each, in the table's order, and
/// the `.pyi` lines that declare them (`metaray.settings()`, and the test of the stub).
#[pyfunction]
fn settings_table() -> (Vec<(&'static str, String, &'static str)>, String) {
    let rows = settings::all()
        .iter()
        .filter(|s| !s.keyword.is_empty())
        .map(|s| (s.keyword, s.doc.trim().to_string(), s.default))
        .collect();
    (rows, settings::python_keywords())
}

/// Opened backends, kept for the process: a GPU device takes long to open.
static BACKENDS: Mutex<Vec<(BackendChoice, Arc<OpenedBackend>)>> = Mutex::new(Vec::new());

fn backend(name: &str) -> PyResult<Arc<OpenedBackend>> {
    let choice = BackendChoice::from_name(name).ok_or_else(|| {
        bad(format!(
            "backend = {name}: unknown backend (expected {})",
            metaray::one_of(&BackendChoice::NAMES)
        ))
    })?;
    let mut opened = BACKENDS.lock().unwrap_or_else(|p| p.into_inner());
    if let Some((_, b)) = opened.iter().find(|(c, _)| *c == choice) {
        return Ok(b.clone());
    }
    let (b, _) = metaray_gpu::open_backend(choice, Box::new(|_| {})).map_err(to_py_err)?;
    let b = Arc::new(b);
    opened.push((choice, b.clone()));
    Ok(b)
}

/// Runs `job` into `sink` with the GIL released, on `threads` worker threads (default: all
/// cores); checks for Ctrl-C every 50 ms and then cancels the job (it stops within a row) and
/// raises KeyboardInterrupt.
fn run_job_into(
    py: Python<'_>,
    job: &RenderJob,
    backend_name: &str,
    threads: Option<i64>,
    sink: &mut (dyn FrameSink + Send),
) -> PyResult<()> {
    let backend = backend(backend_name)?;
    // (A Python int: a negative count is this keyword's ValueError, not an OverflowError.)
    let threads = threads
        .map(|n| usize::try_from(n).map_err(|_| bad(format!("threads = {n}: must be at least 1"))))
        .transpose()?;
    let pool = match threads {
        Some(n) if metaray::threads_problem(n).is_some() => {
            let problem = metaray::threads_problem(n).unwrap_or_default();
            return Err(bad(format!("threads = {n}: {problem}")));
        }
        Some(n) => Some(
            rayon::ThreadPoolBuilder::new()
                .num_threads(n)
                .build()
                .map_err(|e| PyRuntimeError::new_err(e.to_string()))?,
        ),
        None => None,
    };
    let mut interrupt: Option<PyErr> = None;
    let result = py.detach(|| {
        std::thread::scope(|scope| {
            let worker = scope.spawn(|| {
                let mut run = move || backend.render_frames(job, sink);
                match &pool {
                    Some(pool) => pool.install(run),
                    None => run(),
                }
            });
            while !worker.is_finished() {
                std::thread::sleep(Duration::from_millis(50));
                if interrupt.is_none() {
                    if let Err(e) = Python::attach(|py| py.check_signals()) {
                        job.cancel.store(true, std::sync::atomic::Ordering::SeqCst);
                        interrupt = Some(e);
                    }
                }
            }
            worker.join().unwrap_or_else(|_| {
                Err(Error::Device {
                    reason: "the render thread panicked".into(),
                })
            })
        })
    });
    if let Some(e) = interrupt {
        return Err(e);
    }
    result.map(drop).map_err(to_py_err)
}

/// Runs `job` and returns its frames.
fn run_job(
    py: Python<'_>,
    job: RenderJob,
    backend_name: &str,
    threads: Option<i64>,
) -> PyResult<Vec<(u32, Frame)>> {
    let frames = Mutex::new(Vec::new());
    let mut sink = FnSink(|n, f| {
        frames
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .push((n, f));
        Ok(())
    });
    run_job_into(py, &job, backend_name, threads, &mut sink)?;
    Ok(frames.into_inner().unwrap_or_else(|p| p.into_inner()))
}

/// A frame as numpy: shaded (H, W, 4) float32 linear RGBA (alpha 1), depth and ao (H, W)
/// float32, mask (H, W) bool, normal and albedo (H, W, 3) float32.
fn frame_to_numpy<'py>(py: Python<'py>, frame: Frame) -> PyResult<Bound<'py, PyAny>> {
    let (h, w) = (frame.height as usize, frame.width as usize);
    Ok(match frame.image {
        FrameImage::Shaded(pixels) => {
            let flat: Vec<f32> = pixels.iter().flat_map(|p| [p.x, p.y, p.z, 1.0]).collect();
            PyArray1::from_vec(py, flat).reshape([h, w, 4])?.into_any()
        }
        FrameImage::Depth(depth) => PyArray1::from_vec(py, depth).reshape([h, w])?.into_any(),
        FrameImage::Mask(mask) => {
            let flat: Vec<bool> = mask.iter().map(|&m| m != 0).collect();
            PyArray1::from_vec(py, flat).reshape([h, w])?.into_any()
        }
        FrameImage::Normal(normals) | FrameImage::Albedo(normals) => {
            let flat: Vec<f32> = normals.iter().flat_map(|n| n.to_array()).collect();
            PyArray1::from_vec(py, flat).reshape([h, w, 3])?.into_any()
        }
        FrameImage::Ao(ao) => PyArray1::from_vec(py, ao).reshape([h, w])?.into_any(),
    })
}

/// Renders balls given as arrays with the keywords of `metaray.render`.
#[pyfunction]
#[pyo3(signature = (positions, radii, strength, colors, scales, rotations, velocities, keywords, backend, threads))]
#[expect(
    clippy::too_many_arguments,
    reason = "one argument per array and option of metaray.render, as Python calls it"
)]
fn render_arrays<'py>(
    py: Python<'py>,
    positions: PyReadonlyArray2<'py, f32>,
    radii: PyReadonlyArray1<'py, f32>,
    strength: Option<PyReadonlyArray1<'py, f32>>,
    colors: Option<PyReadonlyArray2<'py, f32>>,
    scales: Option<PyReadonlyArray2<'py, f32>>,
    rotations: Option<PyReadonlyArray2<'py, f32>>,
    velocities: Option<PyReadonlyArray2<'py, f32>>,
    keywords: Option<&Bound<'py, PyDict>>,
    backend: &str,
    threads: Option<i64>,
) -> PyResult<Bound<'py, PyAny>> {
    let balls = balls_from_arrays(positions, radii, strength, colors)?;
    let mut balls = shapes_from_arrays(balls, scales, rotations)?;
    if let Some(velocities) = velocities {
        balls.velocities = arrays::velocities_from_array(velocities, balls.balls.len())?;
    }
    let overrides = Settings {
        balls: Some(balls),
        ..overrides_from(keywords)?
    };
    let job = RenderJob::resolve(None, &overrides).map_err(to_py_err)?;
    let mut frames = run_job(py, job, backend, threads)?;
    let (_, frame) = frames
        .pop()
        .ok_or_else(|| PyRuntimeError::new_err("no frame rendered"))?;
    frame_to_numpy(py, frame)
}

/// Renders a scene file (`.toml`) or a particle file or sequence through the same job as the
/// CLI: one frame as an array, several as a dict of frame number → array.
#[pyfunction]
#[pyo3(signature = (path, keywords, backend, threads))]
fn render_file<'py>(
    py: Python<'py>,
    path: PathBuf,
    keywords: Option<&Bound<'py, PyDict>>,
    backend: &str,
    threads: Option<i64>,
) -> PyResult<Bound<'py, PyAny>> {
    let job = job_of_path(path, keywords)?;
    let many = job.is_series();
    let frames = run_job(py, job, backend, threads)?;
    if !many {
        let (_, frame) = frames
            .into_iter()
            .next()
            .ok_or_else(|| PyRuntimeError::new_err("no frame rendered"))?;
        return frame_to_numpy(py, frame);
    }
    let out = PyDict::new(py);
    for (n, frame) in frames {
        out.set_item(n, frame_to_numpy(py, frame)?)?;
    }
    Ok(out.into_any())
}

/// The job of a scene file (`.toml`) or a particle file or sequence, with keywords over it.
fn job_of_path(path: PathBuf, keywords: Option<&Bound<'_, PyDict>>) -> PyResult<RenderJob> {
    let mut overrides = overrides_from(keywords)?;
    let is_scene = path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("toml"));
    let file = if is_scene {
        Some(metaray::scene_file::SceneFile::read(&path).map_err(to_py_err)?)
    } else {
        overrides.particles = Some(path);
        None
    };
    RenderJob::resolve(file.as_ref(), &overrides).map_err(to_py_err)
}

/// True when `path` holds a whole image (what `skip_existing` keeps): not empty, not truncated.
#[pyfunction]
fn is_complete_frame(path: PathBuf) -> bool {
    metaray::image::is_complete_frame(&path)
}

/// The frame numbers of a job (checks it, reads nothing but a sequence's folder).
#[pyfunction]
#[pyo3(signature = (path, keywords))]
fn job_frames(path: PathBuf, keywords: Option<&Bound<'_, PyDict>>) -> PyResult<Vec<u32>> {
    Ok(job_of_path(path, keywords)?
        .frames
        .iter()
        .map(|f| f.number)
        .collect())
}

/// Writes frames straight to files (each to a temporary name, renamed).
struct DirectFileSink {
    pattern: metaray::sequence::OutputPattern,
    skip_existing: bool,
    written: Vec<u32>,
}

impl FrameSink for DirectFileSink {
    fn exists(&self, number: u32) -> bool {
        self.skip_existing && metaray::image::is_complete_frame(&self.pattern.path(number))
    }

    fn frame(&mut self, number: u32, frame: Frame) -> metaray::Result<()> {
        let path = self.pattern.path(number);
        // A worker writes into the folder the pattern names, made if missing (as the CLI does).
        if let Some(folder) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
            std::fs::create_dir_all(folder).map_err(|source| metaray::Error::Io {
                path: folder.to_path_buf(),
                source,
            })?;
        }
        metaray::image::write_frame(&path, &frame)?;
        self.written.push(number);
        Ok(())
    }
}

/// Renders the frames `numbers` of the job of `path` into `output` (a `{}` pattern), as the
/// CLI's frames of the same job (a sequence's template comes from its first file, whichever
/// frames a task renders). Returns the frames written.
#[pyfunction]
#[pyo3(signature = (path, numbers, output, keywords, backend, threads, skip_existing))]
#[expect(
    clippy::too_many_arguments,
    reason = "one argument per option of metaray.render_sequence, as Python calls it"
)]
fn render_to_files(
    py: Python<'_>,
    path: PathBuf,
    numbers: Vec<u32>,
    output: String,
    keywords: Option<&Bound<'_, PyDict>>,
    backend: &str,
    threads: Option<i64>,
    skip_existing: bool,
) -> PyResult<Vec<u32>> {
    let pattern = metaray::sequence::OutputPattern::parse(&output).map_err(to_py_err)?;
    let mut job = job_of_path(path, keywords)?.with_frames(|f| numbers.contains(&f.number));
    job.exr_layers = output.to_ascii_lowercase().ends_with(".exr");
    let mut sink = DirectFileSink {
        pattern,
        skip_existing,
        written: Vec::new(),
    };
    run_job_into(py, &job, backend, threads, &mut sink)?;
    Ok(sink.written)
}

/// The paths of frames `numbers` under `output_pattern`, as the CLI's `-o` numbers them;
/// ValueError naming the keyword for a pattern the CLI refuses, before any work.
#[pyfunction]
fn output_paths(output_pattern: &str, numbers: Vec<u32>) -> PyResult<Vec<String>> {
    let pattern = metaray::sequence::OutputPattern::parse(output_pattern).map_err(|e| {
        bad(format!(
            "output_pattern = {output_pattern}: {}",
            reason_of(&e)
        ))
    })?;
    Ok(numbers
        .into_iter()
        .map(|n| pattern.path(n).to_string_lossy().into_owned())
        .collect())
}

/// What an error says is wrong, without the name and value it repeats.
fn reason_of(e: &Error) -> String {
    match e {
        Error::InvalidParameter { reason, .. } => reason.clone(),
        other => other.to_string(),
    }
}

/// The particle formats as the library registers them: (name, extensions, what it reads).
#[pyfunction]
fn particle_formats() -> Vec<(&'static str, Vec<&'static str>, &'static str)> {
    metaray::particles::FORMATS
        .iter()
        .map(|f| (f.name, f.extensions.to_vec(), f.description))
        .collect()
}

/// Reads a particle file: (positions (N, 3), radii (N,), colors (N, 3) or None, attributes).
#[pyfunction]
#[pyo3(signature = (path, format=None, radius=None, radius_attr=None, radius_scale=None))]
fn read_particles<'py>(
    py: Python<'py>,
    path: PathBuf,
    format: Option<String>,
    radius: Option<f32>,
    radius_attr: Option<String>,
    radius_scale: Option<f32>,
) -> PyResult<Bound<'py, PyTuple>> {
    use metaray::particles::{format_named, to_balls, BallOptions, FORMAT_NAMES};
    let format = format
        .map(|name| {
            format_named(&name).ok_or_else(|| {
                bad(format!(
                    "format = {name}: unknown format (expected {})",
                    metaray::one_of(&FORMAT_NAMES)
                ))
            })
        })
        .transpose()?;
    for (name, v) in [("radius", radius), ("radius_scale", radius_scale)] {
        if let Some(v) = v.filter(|v| !(v.is_finite() && *v > 0.0)) {
            return Err(bad(format!("{name} = {v}: must be a finite number > 0")));
        }
    }
    let (particles, balls) = py
        .detach(|| {
            let particles = metaray::particles::read_particles(&path, format)?;
            let options = BallOptions {
                radius,
                radius_attr,
                radius_scale,
                ..BallOptions::default()
            };
            let balls = to_balls(&path, &particles, &options)?;
            Ok((particles, balls))
        })
        .map_err(to_py_err)?;
    let n = balls.len();
    let positions: Vec<f32> = balls.iter().flat_map(|b| b.center).collect();
    let radii: Vec<f32> = balls.iter().map(|b| b.support_radius).collect();
    let has_color = ["color", "cd", "rgb"]
        .iter()
        .any(|c| particles.attribute(c).is_some_and(|a| a.components == 3));
    let colors = if has_color {
        let flat: Vec<f32> = balls.iter().flat_map(|b| b.color).collect();
        PyArray1::from_vec(py, flat).reshape([n, 3])?.into_any()
    } else {
        py.None().into_bound(py)
    };
    let attributes = PyDict::new(py);
    for a in &particles.attributes {
        let values = PyArray1::from_vec(py, a.values.clone());
        let array = if a.components == 1 {
            values.into_any()
        } else {
            values.reshape([n, a.components])?.into_any()
        };
        attributes.set_item(&a.name, array)?;
    }
    PyTuple::new(
        py,
        [
            PyArray1::from_vec(py, positions)
                .reshape([n, 3])?
                .into_any(),
            PyArray1::from_vec(py, radii).into_any(),
            colors,
            attributes.into_any(),
        ],
    )
}

/// Linear float RGB(A) (H, W, 3|4) to 8-bit sRGB, exactly as the CLI's PNG (alpha linear).
#[pyfunction]
fn to_srgb8<'py>(
    py: Python<'py>,
    image: numpy::PyReadonlyArray3<'py, f32>,
) -> PyResult<Bound<'py, PyAny>> {
    let shape = image.shape().to_vec();
    if shape[2] != 3 && shape[2] != 4 {
        return Err(bad(format!(
            "image: expected shape (H, W, 3) or (H, W, 4), got {shape:?}"
        )));
    }
    let view = image.as_array();
    let bytes: Vec<u8> = view
        .indexed_iter()
        .map(|((_, _, c), &v)| {
            if c < 3 {
                metaray::image::linear_to_srgb8(v)
            } else {
                (v.clamp(0.0, 1.0) * 255.0 + 0.5) as u8
            }
        })
        .collect();
    Ok(PyArray1::from_vec(py, bytes)
        .reshape([shape[0], shape[1], shape[2]])?
        .into_any())
}

/// Writes an image as the CLI does (atomically): shaded (H, W, 3|4) float to PNG or OpenEXR (with
/// `depth`, `normal`, `ao` and `albedo` layers when given), depth (H, W) float to PFM, mask or
/// ao (H, W) to PNG, normals or albedo (H, W, 3) to PNG with `aov="normal"` or `"albedo"`.
#[pyfunction]
#[pyo3(signature = (path, image, aov=None, depth=None, normal=None, ao=None, albedo=None))]
#[expect(
    clippy::too_many_arguments,
    reason = "one argument per layer of metaray.write_image, as Python calls it"
)]
fn write_image(
    py: Python<'_>,
    path: PathBuf,
    image: numpy::PyReadonlyArrayDyn<'_, f32>,
    aov: Option<String>,
    depth: Option<PyReadonlyArray2<'_, f32>>,
    normal: Option<numpy::PyReadonlyArray3<'_, f32>>,
    ao: Option<PyReadonlyArray2<'_, f32>>,
    albedo: Option<numpy::PyReadonlyArray3<'_, f32>>,
) -> PyResult<()> {
    let shape = image.shape().to_vec();
    let view = image.as_array();
    let values: Vec<f32> = view.iter().copied().collect();
    let (h, w) = match shape.as_slice() {
        [h, w] | [h, w, _] => (*h, *w),
        _ => {
            return Err(bad(format!(
                "image: expected 2 or 3 dimensions, got {shape:?}"
            )))
        }
    };
    let vectors = |values: &[f32], channels: usize| -> Vec<Vec3> {
        values
            .chunks(channels)
            .map(|c| Vec3::new(c[0], c[1], c[2]))
            .collect()
    };
    let kind = match (shape.len(), aov.as_deref()) {
        (2, Some("mask")) => FrameImage::Mask(values.iter().map(|&v| if v > 0.0 { 255 } else { 0 }).collect()),
        (2, None | Some("depth")) => FrameImage::Depth(values),
        (3, Some("normal")) if shape[2] == 3 => FrameImage::Normal(vectors(&values, 3)),
        (2, Some("ao")) => FrameImage::Ao(values),
        (3, Some("albedo")) if shape[2] == 3 => FrameImage::Albedo(vectors(&values, 3)),
        (3, None) if shape[2] == 3 || shape[2] == 4 => {
            FrameImage::Shaded(vectors(&values, shape[2]))
        }
        _ => {
            return Err(bad(format!(
                "image of shape {shape:?} with aov = {aov:?}: expected (H, W, 3|4) shaded, (H, W) depth, mask or ao, (H, W, 3) with aov=\"normal\" or \"albedo\""
            )))
        }
    };
    let frame_of = |image| Frame {
        width: w as u32,
        height: h as u32,
        image,
        rays: 0,
        counts: Default::default(),
        trace_ms: 0.0,
        layers: None,
        noisy: None,
    };
    let mut frame = frame_of(kind);
    let exr = path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("exr"));
    if exr {
        let depth = match depth {
            Some(d) if d.shape() == [h, w] => d.as_array().iter().copied().collect(),
            Some(d) => {
                return Err(bad(format!(
                    "depth: expected shape ({h}, {w}), got {:?}",
                    d.shape()
                )))
            }
            None => vec![f32::INFINITY; h * w],
        };
        let normal = match normal {
            Some(n) if n.shape() == [h, w, 3] => {
                vectors(&n.as_array().iter().copied().collect::<Vec<_>>(), 3)
            }
            Some(n) => {
                return Err(bad(format!(
                    "normal: expected shape ({h}, {w}, 3), got {:?}",
                    n.shape()
                )))
            }
            None => vec![Vec3::ZERO; h * w],
        };
        let ao = match ao {
            Some(a) if a.shape() == [h, w] => a.as_array().iter().copied().collect(),
            Some(a) => {
                return Err(bad(format!(
                    "ao: expected shape ({h}, {w}), got {:?}",
                    a.shape()
                )))
            }
            None => vec![1.0; h * w],
        };
        let albedo = match albedo {
            Some(a) if a.shape() == [h, w, 3] => {
                vectors(&a.as_array().iter().copied().collect::<Vec<_>>(), 3)
            }
            Some(a) => {
                return Err(bad(format!(
                    "albedo: expected shape ({h}, {w}, 3), got {:?}",
                    a.shape()
                )))
            }
            None => vec![Vec3::ZERO; h * w],
        };
        frame.layers = Some(Box::new([
            frame_of(FrameImage::Depth(depth)),
            frame_of(FrameImage::Normal(normal)),
            frame_of(FrameImage::Ao(ao)),
            frame_of(FrameImage::Albedo(albedo)),
        ]));
    }
    py.detach(|| metaray::image::write_frame(&path, &frame))
        .map_err(to_py_err)
}

/// The `metaray` command line (the console script): returns its exit code.
#[pyfunction]
fn cli_main(py: Python<'_>, argv: Vec<String>) -> u8 {
    py.detach(|| metaray_cli::run(argv))
}

#[pymodule]
fn _metaray(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(render_arrays, m)?)?;
    m.add_function(wrap_pyfunction!(render_file, m)?)?;
    m.add_function(wrap_pyfunction!(is_complete_frame, m)?)?;
    m.add_function(wrap_pyfunction!(read_particles, m)?)?;
    m.add_function(wrap_pyfunction!(to_srgb8, m)?)?;
    m.add_function(wrap_pyfunction!(write_image, m)?)?;
    m.add_function(wrap_pyfunction!(cli_main, m)?)?;
    m.add_function(wrap_pyfunction!(job_frames, m)?)?;
    m.add_function(wrap_pyfunction!(render_to_files, m)?)?;
    m.add_function(wrap_pyfunction!(output_paths, m)?)?;
    m.add_function(wrap_pyfunction!(settings_table, m)?)?;
    m.add_function(wrap_pyfunction!(particle_formats, m)?)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
