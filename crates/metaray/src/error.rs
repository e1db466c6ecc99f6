//! The library's error type. Each variant names what was wrong, so the CLI can print it as one line.

use std::path::PathBuf;

/// Everything the library can refuse or fail at.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A ball with a non-finite coordinate, a radius ≤ 0, or a non-finite strength or color.
    #[error("ball {index}: {reason}")]
    InvalidBall {
        /// Position of the ball in the input.
        index: usize,
        /// What is wrong with it.
        reason: String,
    },
    /// A scene parameter (threshold, camera, light…) that cannot be rendered.
    #[error("{name} = {value}: {reason}")]
    InvalidParameter {
        /// The parameter's name as the user spelt it (a flag or a key).
        name: String,
        /// The offending value.
        value: String,
        /// Why it is refused.
        reason: String,
    },
    /// A setting of a render job that cannot be used, with where it came from.
    #[error("{}", describe_setting(name, origin, value, reason))]
    Setting {
        /// The setting's name (`radius`, `max_depth`).
        name: String,
        /// Where the value came from.
        origin: SettingOrigin,
        /// The offending value.
        value: String,
        /// Why it is refused.
        reason: String,
    },
    /// A frame of a sequence without a file.
    #[error("frame {number}: no file {expected} for it")]
    MissingFrame {
        /// The frame's number.
        number: u32,
        /// The file it would be.
        expected: String,
    },
    /// A malformed input file; `line` is 1-based.
    #[error("{}:{line}: {}", path.display(), printable(reason))]
    Parse {
        /// The file.
        path: PathBuf,
        /// 1-based line number.
        line: usize,
        /// What is wrong on that line.
        reason: String,
    },
    /// A file that could not be read or written.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// The build would need more memory than the budget allows.
    #[error(
        "{balls} balls need about {needed_bytes} bytes to build and render, more than the memory budget of \
         {budget_bytes} bytes; raise the budget or render fewer balls"
    )]
    MemoryBudget {
        /// The budget in force.
        budget_bytes: u64,
        /// The estimate for this frame.
        needed_bytes: u64,
        /// Balls in the frame.
        balls: u64,
    },
    /// A particle file that cannot be read as a whole (bad header, wrong counts, truncated).
    #[error("{}: {}", path.display(), printable(reason))]
    Particles {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// An input file other than particles (an environment map, a scene file) that cannot be
    /// read as a whole: unreadable, over the budget, not its format, corrupt.
    #[error("{}: {}", path.display(), printable(reason))]
    Input {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// One particle of a file is unusable (NaN position, radius ≤ 0, …).
    #[error("{}: particle {index}: {}", path.display(), printable(reason))]
    Particle {
        /// The file.
        path: PathBuf,
        /// The particle's index in the file (from 0).
        index: usize,
        /// What is wrong.
        reason: String,
    },
    /// The GPU could not be used: no adapter, a failed device request, a lost device, a shader
    /// or validation error.
    #[error("GPU: {reason}")]
    Device {
        /// What failed, with the adapter's name where known.
        reason: String,
    },
    /// A buffer of the scene exceeds what the device can bind.
    #[error(
        "GPU: the scene's {buffer} needs {bytes} bytes but {adapter} binds at most {limit} bytes \
         per storage buffer; use the CPU backend or {}",
        device_limit_remedy(buffer)
    )]
    DeviceLimit {
        /// Which array (nodes, balls, image).
        buffer: String,
        /// Its size.
        bytes: u64,
        /// The device's `max_storage_buffer_binding_size` (or `max_buffer_size`).
        limit: u64,
        /// The adapter's name.
        adapter: String,
    },
    /// Denoising failed, or OIDN is missing (`missing`: bad input, as an unknown flag is).
    #[error("denoise: {reason}")]
    Denoiser {
        /// What went wrong, and for a missing OIDN how to get it.
        reason: String,
        /// OIDN could not be opened.
        missing: bool,
    },
    /// The caller asked the render to stop (Ctrl-C in Python).
    #[error("cancelled")]
    Cancelled,
    /// A failure writing an image.
    #[error("{}: {reason}", path.display())]
    Image {
        /// The file.
        path: PathBuf,
        /// What went wrong.
        reason: String,
    },
}

/// What makes a buffer too big for the device smaller: its own remedy, not always "fewer balls".
fn device_limit_remedy(buffer: &str) -> &'static str {
    if buffer.contains("environment") {
        "a smaller map"
    } else if buffer.contains("image") {
        "a smaller image"
    } else {
        "fewer balls"
    }
}

/// The library's result type.
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// Where a setting's value came from, so that a message names it as the user wrote it.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum SettingOrigin {
    /// Given by the caller: a command-line flag, a Python keyword (each front end names it
    /// its own way).
    Caller,
    /// Read from a scene file, under this key (`[image] samples`).
    SceneFile {
        /// The scene file.
        path: PathBuf,
        /// The key as the file spells it.
        key: String,
    },
}

/// `radius = -1: must be > 0`, or for a scene file's value
/// `s.toml: [particles] radius = -1: must be > 0`.
fn describe_setting(name: &str, origin: &SettingOrigin, value: &str, reason: &str) -> String {
    match origin {
        SettingOrigin::Caller => format!("{name} = {value}: {reason}"),
        SettingOrigin::SceneFile { path, key } => {
            format!("{}: {key} = {value}: {reason}", path.display())
        }
    }
}

impl Error {
    /// True for errors after which a GPU backend should hand the work to the CPU: the device
    /// failed, or the scene exceeds its limits.
    pub fn is_device_failure(&self) -> bool {
        matches!(self, Error::Device { .. } | Error::DeviceLimit { .. })
    }

    /// True for errors caused by the user's input (the CLI maps them to exit code 2): bad
    /// values, malformed or unreadable files (the paths are the user's), an over-budget scene.
    pub fn is_bad_input(&self) -> bool {
        matches!(
            self,
            Error::InvalidBall { .. }
                | Error::InvalidParameter { .. }
                | Error::Setting { .. }
                | Error::MissingFrame { .. }
                | Error::Parse { .. }
                | Error::Particles { .. }
                | Error::Input { .. }
                | Error::Particle { .. }
                | Error::MemoryBudget { .. }
                | Error::DeviceLimit { .. }
                | Error::Io { .. }
                | Error::Denoiser { missing: true, .. }
        )
    }
}

/// Most characters of a reader's reason that an error prints: the net under [`quoted`], for a
/// reason that quotes more of a file than it should.
const REASON_CHARS: usize = 400;

/// A reason with its control characters escaped, cut to [`REASON_CHARS`].
fn printable(reason: &str) -> String {
    if reason.len() <= REASON_CHARS && !reason.chars().any(char::is_control) {
        return reason.to_string();
    }
    cut_and_escape(reason, REASON_CHARS)
}

/// Most characters of the user's input that an error quotes.
pub const QUOTE_CHARS: usize = 80;

/// `text` as an error quotes it: its first [`QUOTE_CHARS`] characters, control characters and
/// NULs escaped, and `…` where it was cut, so that a 10 MB line or a binary file gives one short,
/// printable line.
pub fn quoted(text: &str) -> String {
    cut_and_escape(text, QUOTE_CHARS)
}

fn cut_and_escape(text: &str, most: usize) -> String {
    let mut out = String::new();
    for (i, c) in text.chars().enumerate() {
        if i == most {
            out.push('…');
            break;
        }
        if c.is_control() {
            out.extend(c.escape_default());
        } else {
            out.push(c);
        }
    }
    out
}

/// A number as an error shows it: plainly, or in exponent form when it is very large or small
/// (`1e-40`, not forty zeros).
pub fn shown(value: f32) -> String {
    if value == 0.0 || (1e-4..1e7).contains(&value.abs()) || !value.is_finite() {
        value.to_string()
    } else {
        format!("{value:e}")
    }
}

/// `Err(Cancelled)` once `cancel` is set.
pub fn check_cancel(cancel: &std::sync::atomic::AtomicBool) -> Result<()> {
    if cancel.load(std::sync::atomic::Ordering::Relaxed) {
        Err(Error::Cancelled)
    } else {
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn quotes_are_short_and_printable() {
        let long = "x".repeat(10_000_000);
        assert_eq!(super::quoted(&long).chars().count(), super::QUOTE_CHARS + 1);
        assert_eq!(super::quoted("a\0b\n"), "a\\u{0}b\\n");
        assert_eq!(super::quoted("1.5e3"), "1.5e3");
    }

    /// A buffer too big for the device is told its own remedy.
    #[test]
    fn device_limits_name_their_remedy() {
        let limit = |buffer: &str| {
            super::Error::DeviceLimit {
                buffer: buffer.into(),
                bytes: 2,
                limit: 1,
                adapter: "llvmpipe".into(),
            }
            .to_string()
        };
        assert!(limit("environment map").ends_with("or a smaller map"));
        assert!(limit("image").ends_with("or a smaller image"));
        assert!(limit("balls").ends_with("or fewer balls"));
    }
}
