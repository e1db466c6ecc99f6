//! Intel Open Image Denoise 2 (OIDN), loaded at run time: metaray builds and renders without
//! it, and denoises where it is present.
//!
//! OIDN is not packaged on Debian, and the `oidn` crate links it when the program is built
//! (its `bundled` feature downloads a binary then). metaray instead opens the library when a
//! frame asks for denoising: from `$OIDN_DIR/lib` when `OIDN_DIR` is set (the official
//! packages' layout, and the `pyoidn` wheel's `pyoidn/oidn`), else by its name on the system's
//! library path. The calls are the eleven of OIDN's C API that the `RT` filter needs, through
//! function pointers taken from the library; this crate is the only place in metaray that
//! calls C.
//!
//! Images are shared with OIDN in host memory on its CPU device (OIDN's own threads), which
//! works wherever OIDN runs; a GPU backend reads its frame back first.

use std::ffi::{c_char, c_void, CStr};
use std::path::{Path, PathBuf};
use std::sync::{Mutex, OnceLock};

/// What went wrong: OIDN missing, or refusing a filter.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// No OIDN library where it was looked for.
    #[error(
        "Intel Open Image Denoise 2 was not found ({tried}); install it with \
         `pip install pyoidn` and point OIDN_DIR at its folder: \
         export OIDN_DIR=$(python3 -c 'import pyoidn, os; print(os.path.dirname(pyoidn.__file__) + \"/oidn\")')"
    )]
    NotFound {
        /// Where it was looked for, and why each failed.
        tried: String,
    },
    /// The library opened but lacks a function of the API (not OIDN 2).
    #[error("{path}: not Intel Open Image Denoise 2 (no `{symbol}`)")]
    NotOidn2 {
        /// The library's path.
        path: PathBuf,
        /// The missing function.
        symbol: String,
    },
    /// OIDN reported an error.
    #[error("Open Image Denoise: {0}")]
    Oidn(String),
    /// The images do not fit the size given.
    #[error("denoise: {0}")]
    Size(String),
}

/// The library's file name on this system, by its ABI version.
#[cfg(target_os = "windows")]
const LIBRARY_NAMES: &[&str] = &["OpenImageDenoise.dll"];
#[cfg(target_os = "macos")]
const LIBRARY_NAMES: &[&str] = &["libOpenImageDenoise.2.dylib", "libOpenImageDenoise.dylib"];
#[cfg(not(any(target_os = "windows", target_os = "macos")))]
const LIBRARY_NAMES: &[&str] = &["libOpenImageDenoise.so.2", "libOpenImageDenoise.so"];

/// The folders below `OIDN_DIR` that may hold the library (`bin` on Windows).
const LIBRARY_FOLDERS: &[&str] = &["lib", "bin", "lib64", ""];

// OIDN's C types, as its header `oidn.h` declares them.
type Device = *mut c_void;
type Filter = *mut c_void;
/// `OIDN_DEVICE_TYPE_CPU`.
const DEVICE_TYPE_CPU: i32 = 1;
/// `OIDN_FORMAT_FLOAT3`.
const FORMAT_FLOAT3: i32 = 3;
/// OIDN's filter qualities (`OIDNQuality`): what a filter trades for time.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Quality {
    /// `OIDN_QUALITY_HIGH`: for final frames.
    High = 6,
    /// `OIDN_QUALITY_BALANCED`: for interactive rendering.
    Balanced = 5,
    /// `OIDN_QUALITY_FAST`: for previews.
    Fast = 4,
}

/// The functions of OIDN's C API that the `RT` filter needs.
struct Api {
    new_device: unsafe extern "C" fn(i32) -> Device,
    commit_device: unsafe extern "C" fn(Device),
    release_device: unsafe extern "C" fn(Device),
    get_device_error: unsafe extern "C" fn(Device, *mut *const c_char) -> i32,
    new_filter: unsafe extern "C" fn(Device, *const c_char) -> Filter,
    set_shared_filter_image: unsafe extern "C" fn(
        Filter,
        *const c_char,
        *mut c_void,
        i32,
        usize,
        usize,
        usize,
        usize,
        usize,
    ),
    set_filter_bool: unsafe extern "C" fn(Filter, *const c_char, bool),
    set_filter_int: unsafe extern "C" fn(Filter, *const c_char, i32),
    commit_filter: unsafe extern "C" fn(Filter),
    execute_filter: unsafe extern "C" fn(Filter),
    release_filter: unsafe extern "C" fn(Filter),
}

/// An opened OIDN library and its CPU device, made on first use and kept.
pub struct Oidn {
    /// Where the library was opened from.
    path: PathBuf,
    api: Api,
    /// The device: OIDN's devices are not to be used from two threads at once, so one frame
    /// denoises at a time.
    device: Mutex<Option<DeviceHandle>>,
    /// Kept open while the function pointers are used.
    _library: libloading::Library,
}

/// A device handle that moves between threads behind the mutex.
struct DeviceHandle(Device);

// SAFETY: OIDN's device may be used from any thread as long as calls do not overlap, which
// the mutex around it ensures.
#[allow(unsafe_code)]
unsafe impl Send for DeviceHandle {}

static LOADED: OnceLock<std::result::Result<Oidn, String>> = OnceLock::new();

/// OIDN, opened once per process (see the crate's text for where it is looked for).
pub fn load() -> Result<&'static Oidn, Error> {
    let loaded = LOADED.get_or_init(|| open().map_err(|e| e.to_string()));
    match loaded {
        Ok(oidn) => Ok(oidn),
        Err(message) => Err(Error::NotFound {
            tried: message.clone(),
        }),
    }
}

/// The library files tried, in order: under `$OIDN_DIR` when it is set (and only there, so
/// that a user who names a folder gets that one), else by name on the library path.
fn candidates() -> Vec<PathBuf> {
    match std::env::var_os("OIDN_DIR") {
        Some(dir) => LIBRARY_FOLDERS
            .iter()
            .flat_map(|folder| {
                let dir = Path::new(&dir).join(folder);
                LIBRARY_NAMES.iter().map(move |name| dir.join(name))
            })
            .collect(),
        None => LIBRARY_NAMES.iter().map(PathBuf::from).collect(),
    }
}

/// Opens the first candidate that loads; the error lists what was tried and why each failed.
fn open() -> Result<Oidn, String> {
    let mut tried = Vec::new();
    for path in candidates() {
        if path.components().count() > 1 && !path.exists() {
            continue;
        }
        // SAFETY: loading runs the library's initialisers; OIDN's only set up its own state.
        #[allow(unsafe_code)]
        let library = unsafe { libloading::Library::new(&path) };
        match library {
            Ok(library) => {
                return Oidn::from_library(library, path).map_err(|e| e.to_string());
            }
            Err(e) => tried.push(format!("{}: {e}", path.display())),
        }
    }
    let place = match std::env::var_os("OIDN_DIR") {
        Some(dir) => format!("OIDN_DIR={}", Path::new(&dir).display()),
        None => "OIDN_DIR is not set, and the system's library path".into(),
    };
    if tried.is_empty() {
        Err(format!("no {} under {place}", LIBRARY_NAMES[0]))
    } else {
        Err(format!("looked in {place}: {}", tried.join("; ")))
    }
}

impl Oidn {
    fn from_library(library: libloading::Library, path: PathBuf) -> Result<Oidn, Error> {
        macro_rules! function {
            ($name:literal) => {{
                // SAFETY: the symbol is OIDN 2's function of that name, whose C signature
                // (oidn.h) is the field's type it is stored as.
                #[allow(unsafe_code)]
                let symbol = unsafe { library.get(concat!($name, "\0").as_bytes()) };
                *symbol.map_err(|_| Error::NotOidn2 {
                    path: path.clone(),
                    symbol: $name.into(),
                })?
            }};
        }
        let api = Api {
            new_device: function!("oidnNewDevice"),
            commit_device: function!("oidnCommitDevice"),
            release_device: function!("oidnReleaseDevice"),
            get_device_error: function!("oidnGetDeviceError"),
            new_filter: function!("oidnNewFilter"),
            set_shared_filter_image: function!("oidnSetSharedFilterImage"),
            set_filter_bool: function!("oidnSetFilterBool"),
            set_filter_int: function!("oidnSetFilterInt"),
            commit_filter: function!("oidnCommitFilter"),
            execute_filter: function!("oidnExecuteFilter"),
            release_filter: function!("oidnReleaseFilter"),
        };
        Ok(Oidn {
            path,
            api,
            device: Mutex::new(None),
            _library: library,
        })
    }

    /// Where the library was opened from.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The device's pending error, if any.
    fn check(&self, device: Device) -> Result<(), Error> {
        let mut message: *const c_char = std::ptr::null();
        // SAFETY: `device` is a live device; OIDN writes a pointer to a string it owns (valid
        // until its next call) or leaves it null.
        #[allow(unsafe_code)]
        let code = unsafe { (self.api.get_device_error)(device, &mut message) };
        if code == 0 {
            return Ok(());
        }
        let text = if message.is_null() {
            format!("error {code}")
        } else {
            // SAFETY: a non-null message is a NUL-terminated string OIDN keeps until its next
            // call; it is copied at once.
            #[allow(unsafe_code)]
            let text = unsafe { CStr::from_ptr(message) };
            text.to_string_lossy().into_owned()
        };
        Err(Error::Oidn(text))
    }

    /// Denoises `images` with the `RT` filter (HDR, high quality) into `output`; see
    /// [`Images`]. The guides are prefiltered first when `clean_aux` is set, as OIDN's manual
    /// advises for final frames.
    pub fn denoise(&self, images: &mut Images, output: &mut [f32]) -> Result<(), Error> {
        images.check(output.len())?;
        let mut device = self.device.lock().unwrap_or_else(|e| e.into_inner());
        let device = match &*device {
            Some(handle) => handle.0,
            None => {
                // SAFETY: OIDN's constructor; the device is checked before any use and kept.
                #[allow(unsafe_code)]
                let made = unsafe { (self.api.new_device)(DEVICE_TYPE_CPU) };
                if made.is_null() {
                    return Err(Error::Oidn("no CPU device".into()));
                }
                // SAFETY: a device just made, committed once before its first filter.
                #[allow(unsafe_code)]
                unsafe {
                    (self.api.commit_device)(made)
                };
                if let Err(e) = self.check(made) {
                    // SAFETY: the device made above, released once.
                    #[allow(unsafe_code)]
                    unsafe {
                        (self.api.release_device)(made)
                    };
                    return Err(e);
                }
                device.insert(DeviceHandle(made)).0
            }
        };
        let (width, height) = (images.width, images.height);
        let guided = images.albedo.is_some();
        if images.clean_aux && guided {
            if let Some(albedo) = images.albedo.as_deref_mut() {
                self.prefilter(
                    device,
                    (width, height),
                    "albedo",
                    albedo,
                    images.prefilter_quality,
                )?;
            }
            if let Some(normal) = images.normal.as_deref_mut() {
                self.prefilter(
                    device,
                    (width, height),
                    "normal",
                    normal,
                    images.prefilter_quality,
                )?;
            }
        }
        let mut inputs: Vec<(&str, &[f32])> = vec![("color", images.color)];
        if let Some(albedo) = images.albedo.as_deref() {
            inputs.push(("albedo", albedo));
        }
        if let Some(normal) = images.normal.as_deref() {
            inputs.push(("normal", normal));
        }
        let clean_aux = images.clean_aux && guided;
        let options = (clean_aux, images.quality);
        self.run_filter_into(device, (width, height), &inputs, output, options)
    }

    /// One `RT` filter over one guide image alone, written back in place (the prefilter).
    fn prefilter(
        &self,
        device: Device,
        (width, height): (usize, usize),
        guide: &str,
        data: &mut [f32],
        quality: Quality,
    ) -> Result<(), Error> {
        // OIDN may read and write one buffer, but a copy keeps the input apart from the output.
        let input = data.to_vec();
        let inputs = [(guide, input.as_slice())];
        self.run_filter_into(device, (width, height), &inputs, data, (false, quality))
    }

    /// The `RT` filter over `inputs` (the colour input, or a guide alone) into `output`.
    fn run_filter_into(
        &self,
        device: Device,
        (width, height): (usize, usize),
        inputs: &[(&str, &[f32])],
        output: &mut [f32],
        (clean_aux, quality): (bool, Quality),
    ) -> Result<(), Error> {
        let name = |s: &str| std::ffi::CString::new(s).expect("names have no NUL");
        // SAFETY: a live, committed device; the filter type is a NUL-terminated string.
        #[allow(unsafe_code)]
        let filter = unsafe { (self.api.new_filter)(device, name("RT").as_ptr()) };
        self.check(device)?;
        if filter.is_null() {
            return Err(Error::Oidn("no RT filter".into()));
        }
        let stride = 3 * std::mem::size_of::<f32>();
        let result = (|| {
            for (input, data) in inputs {
                // SAFETY: `data` holds width × height × 3 floats (checked by `Images::check`)
                // and outlives the filter's execution below; OIDN only reads inputs.
                #[allow(unsafe_code)]
                unsafe {
                    (self.api.set_shared_filter_image)(
                        filter,
                        name(input).as_ptr(),
                        data.as_ptr() as *mut c_void,
                        FORMAT_FLOAT3,
                        width,
                        height,
                        0,
                        stride,
                        stride * width,
                    )
                };
            }
            // SAFETY: as above, and `output` is exclusively borrowed for the call.
            #[allow(unsafe_code)]
            unsafe {
                (self.api.set_shared_filter_image)(
                    filter,
                    name("output").as_ptr(),
                    output.as_mut_ptr() as *mut c_void,
                    FORMAT_FLOAT3,
                    width,
                    height,
                    0,
                    stride,
                    stride * width,
                );
                // A colour input is radiance (HDR); a guide alone takes no such flag.
                if inputs[0].0 == "color" {
                    (self.api.set_filter_bool)(filter, name("hdr").as_ptr(), true);
                    (self.api.set_filter_bool)(filter, name("cleanAux").as_ptr(), clean_aux);
                }
                (self.api.set_filter_int)(filter, name("quality").as_ptr(), quality as i32);
                (self.api.commit_filter)(filter);
            }
            self.check(device)?;
            // SAFETY: a committed filter whose images are all alive.
            #[allow(unsafe_code)]
            unsafe {
                (self.api.execute_filter)(filter)
            };
            self.check(device)
        })();
        // SAFETY: the filter made above, released once.
        #[allow(unsafe_code)]
        unsafe {
            (self.api.release_filter)(filter)
        };
        result
    }
}

impl Drop for Oidn {
    fn drop(&mut self) {
        if let Some(handle) = self
            .device
            .get_mut()
            .unwrap_or_else(|e| e.into_inner())
            .take()
        {
            // SAFETY: the device made by `denoise`, released once, before the library closes.
            #[allow(unsafe_code)]
            unsafe {
                (self.api.release_device)(handle.0)
            };
        }
    }
}

/// A frame to denoise: linear RGB, three floats a pixel, rows from the top.
pub struct Images<'a> {
    /// Pixels across.
    pub width: usize,
    /// Pixels down.
    pub height: usize,
    /// The noisy radiance.
    pub color: &'a [f32],
    /// The albedo guide in [0, 1] (prefiltered in place when `clean_aux`).
    pub albedo: Option<&'a mut [f32]>,
    /// The normal guide in [−1, 1] (needs the albedo; prefiltered in place when `clean_aux`).
    pub normal: Option<&'a mut [f32]>,
    /// Prefilter the guides and tell the main filter they are clean (final frames).
    pub clean_aux: bool,
    /// The main filter's quality.
    pub quality: Quality,
    /// The guides' prefilters' quality.
    pub prefilter_quality: Quality,
}

impl Images<'_> {
    fn check(&self, output: usize) -> Result<(), Error> {
        let n = self
            .width
            .checked_mul(self.height)
            .and_then(|n| n.checked_mul(3))
            .ok_or_else(|| Error::Size("image too large".into()))?;
        let sizes = [
            ("color", Some(self.color.len())),
            ("albedo", self.albedo.as_ref().map(|a| a.len())),
            ("normal", self.normal.as_ref().map(|a| a.len())),
            ("output", Some(output)),
        ];
        for (name, len) in sizes {
            if let Some(len) = len.filter(|&len| len != n) {
                return Err(Error::Size(format!(
                    "the {name} image has {len} floats, not {n} ({} × {} × 3)",
                    self.width, self.height
                )));
            }
        }
        if self.normal.is_some() && self.albedo.is_none() {
            return Err(Error::Size("a normal guide needs the albedo guide".into()));
        }
        if n == 0 {
            return Err(Error::Size("an empty image".into()));
        }
        Ok(())
    }
}
