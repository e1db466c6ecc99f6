//! Reading an input file (particles, an environment map, a scene file): once, as a stream,
//! within the memory budget.
//!
//! Every reader takes its bytes from `read_input`. A regular file is read whole after its size
//! is checked against the budget. Anything else (a FIFO, `/dev/stdin`, a process substitution,
//! a character device) is read once to its end and kept for the process, so that a second look
//! at the same path (the frame scan, then the frame) sees the same bytes rather than an emptied
//! pipe. The read stops with this file's error as soon as it passes the budget, a text line
//! passes [`MAX_LINE_BYTES`], a text holds a NUL byte, or the first bytes cannot start the
//! format: `/dev/zero` and `/dev/urandom` are refused after their first bytes, and an endless
//! FIFO after the budget, never after the machine's memory.

use crate::error::{Error, Result};
use std::collections::HashMap;
use std::io::Read;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex, OnceLock};

/// The longest line a text format may have (PDB lines are 80 bytes, CSV and XYZ rows rarely
/// 200; an extended XYZ comment line with a long `Properties=` list stays far below this).
pub const MAX_LINE_BYTES: usize = 1 << 20;

/// What kind of file is read: it names the file in errors and picks the error's kind.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum InputKind {
    /// A particle file (any of the readers in `particles`).
    Particles,
    /// An environment map (OpenEXR or Radiance HDR).
    EnvironmentMap,
    /// A TOML scene file.
    SceneFile,
}

impl InputKind {
    /// What the file is called in a message ("is a directory, not a particle file").
    fn noun(self) -> &'static str {
        match self {
            InputKind::Particles => "particle file",
            InputKind::EnvironmentMap => "environment map",
            InputKind::SceneFile => "scene file",
        }
    }

    /// The error for the whole file `path`.
    pub(crate) fn error(self, path: &Path, reason: impl Into<String>) -> Error {
        let (path, reason) = (path.to_path_buf(), reason.into());
        match self {
            InputKind::Particles => Error::Particles { path, reason },
            InputKind::EnvironmentMap | InputKind::SceneFile => Error::Input { path, reason },
        }
    }
}

/// What the first bytes of a file must be for its format.
#[derive(Clone, Copy, Debug)]
pub(crate) enum Expect {
    /// Text: no NUL byte, no line longer than [`MAX_LINE_BYTES`].
    Text,
    /// Text, or gzip data (a `.pdb.gz`), whose decompressed text the reader checks.
    TextOrGzip,
    /// One of these prefixes (after leading white space and a byte-order mark when `trim`).
    Prefix {
        /// The accepted starts.
        starts: &'static [&'static [u8]],
        /// White space and a UTF-8 byte-order mark may come first (XML).
        trim: bool,
        /// What the format is called, for the error.
        format: &'static str,
    },
}

/// A legacy VTK file starts `# vtk DataFile Version`.
pub(crate) const LEGACY_VTK: Expect = Expect::Prefix {
    starts: &[b"# vtk"],
    trim: false,
    format: "legacy VTK",
};
/// A VTK XML file starts with its declaration or its root element.
pub(crate) const VTK_XML: Expect = Expect::Prefix {
    starts: &[b"<?xml", b"<VTKFile"],
    trim: true,
    format: "VTK XML",
};
/// Either kind of VTK file.
pub(crate) const ANY_VTK: Expect = Expect::Prefix {
    starts: &[b"<?xml", b"<VTKFile", b"# vtk"],
    trim: true,
    format: "VTK",
};
/// BGEO, plain or gzip'd.
pub(crate) const BGEO: Expect = Expect::Prefix {
    starts: &[b"Bgeo", &[0x1f, 0x8b]],
    trim: false,
    format: "BGEO",
};
/// PLY, ASCII or binary.
pub(crate) const PLY: Expect = Expect::Prefix {
    starts: &[b"ply"],
    trim: false,
    format: "PLY",
};

pub use crate::budget::{memory_budget, with_memory_budget};

/// Bytes a particle costs from its file to its ball, whatever the format: its position (12), its
/// ball (32) and an attribute or two (8). A declared count is checked against the budget with
/// this before any particle is read.
pub const BYTES_PER_PARTICLE: u64 = 52;

/// Refuses a file that declares more particles than the memory budget can read and turn into
/// balls, before anything is allocated for them.
pub(crate) fn check_declared_count(path: &Path, count: u64, what: &str) -> Result<()> {
    match over_declared_count(count, what) {
        Some(reason) => Err(InputKind::Particles.error(path, reason)),
        None => Ok(()),
    }
}

/// Why `count` declared `what` pass the memory budget, if they do (see
/// [`check_declared_count`]).
pub(crate) fn over_declared_count(count: u64, what: &str) -> Option<String> {
    let needed = count.saturating_mul(BYTES_PER_PARTICLE);
    let budget = memory_budget();
    (needed > budget).then(|| {
        format!(
            "declares {count} {what}, about {needed} bytes to read and make balls of, more than \
             the memory budget of {budget} bytes (--memory-budget MIB raises it)"
        )
    })
}

fn streams() -> &'static Mutex<HashMap<PathBuf, Arc<[u8]>>> {
    static STREAMS: OnceLock<Mutex<HashMap<PathBuf, Arc<[u8]>>>> = OnceLock::new();
    STREAMS.get_or_init(Default::default)
}

/// The bytes of `path`, a file of this `kind`, read once (see the module's doc), checked as
/// `expect` says.
pub(crate) fn read_input(path: &Path, expect: Expect, kind: InputKind) -> Result<Arc<[u8]>> {
    let io = |source| Error::Io {
        path: path.to_path_buf(),
        source,
    };
    if path.as_os_str().is_empty() {
        return Err(kind.error(path, "an empty file name"));
    }
    let metadata = std::fs::metadata(path).map_err(io)?;
    if metadata.is_dir() {
        return Err(kind.error(
            path,
            format!("is a directory, not {}", with_article(kind.noun())),
        ));
    }
    let budget = memory_budget();
    if metadata.is_file() {
        if metadata.len() > budget {
            return Err(over_budget(path, budget, metadata.len(), kind));
        }
        let file = std::fs::File::open(path).map_err(io)?;
        return read_checked(path, file, budget, expect, kind).map(Arc::from);
    }
    let key = std::fs::canonicalize(path).unwrap_or_else(|_| path.to_path_buf());
    if let Some(bytes) = streams().lock().expect("not poisoned").get(&key) {
        return Ok(bytes.clone());
    }
    let file = std::fs::File::open(path).map_err(io)?;
    let bytes: Arc<[u8]> = read_checked(path, file, budget, expect, kind)?.into();
    streams()
        .lock()
        .expect("not poisoned")
        .insert(key, bytes.clone());
    Ok(bytes)
}

/// "a particle file", "an environment map".
fn with_article(noun: &str) -> String {
    let article = if noun.starts_with(['a', 'e', 'i', 'o', 'u']) {
        "an"
    } else {
        "a"
    };
    format!("{article} {noun}")
}

fn over_budget(path: &Path, budget: u64, size: u64, kind: InputKind) -> Error {
    let size = if size < u64::MAX {
        format!(" ({size} bytes)")
    } else {
        String::new()
    };
    // A scene file is read under a share of the budget (its parse takes many times its size).
    let limit = match kind {
        InputKind::SceneFile => format!(
            "{budget} bytes, the share of the memory budget a scene file may have (parsed, it \
             takes many times its size)"
        ),
        _ => format!("the memory budget of {budget} bytes"),
    };
    kind.error(
        path,
        format!("holds more than {limit}{size} (--memory-budget MIB raises it)"),
    )
}

/// Reads `source` to its end in chunks, checking each as it comes.
fn read_checked(
    path: &Path,
    mut source: impl Read,
    budget: u64,
    expect: Expect,
    kind: InputKind,
) -> Result<Vec<u8>> {
    const CHUNK: usize = 1 << 16;
    let mut out = Vec::new();
    let mut checked_start = false;
    let mut line_start = 0usize;
    let mut line = 1usize;
    let mut is_text = matches!(expect, Expect::Text);
    loop {
        let at = out.len();
        out.resize(at + CHUNK, 0);
        let n = loop {
            match source.read(&mut out[at..]) {
                Ok(n) => break n,
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
                Err(e) => {
                    return Err(Error::Io {
                        path: path.to_path_buf(),
                        source: e,
                    })
                }
            }
        };
        out.truncate(at + n);
        if out.len() as u64 > budget {
            return Err(over_budget(path, budget, u64::MAX, kind));
        }
        if !checked_start && (out.len() >= 1024 || n == 0) {
            checked_start = true;
            match expect {
                Expect::Text => {}
                Expect::TextOrGzip => is_text = !is_gzip(&out),
                Expect::Prefix {
                    starts,
                    trim,
                    format,
                } => {
                    let mut start = &out[..];
                    if trim {
                        start = start.strip_prefix("\u{feff}".as_bytes()).unwrap_or(start);
                        let blank = start.iter().take_while(|b| b.is_ascii_whitespace()).count();
                        start = &start[blank..];
                    }
                    if !starts.iter().any(|s| start.starts_with(s)) {
                        return Err(kind.error(
                            path,
                            format!("not a {format} file: it starts {}", quote_bytes(start)),
                        ));
                    }
                }
            }
        }
        if is_text {
            for (i, &b) in out[at..].iter().enumerate() {
                match b {
                    b'\n' => {
                        line += 1;
                        line_start = at + i + 1;
                    }
                    0 => {
                        return Err(Error::Parse {
                            path: path.to_path_buf(),
                            line,
                            reason: "a NUL byte: not a text file".into(),
                        })
                    }
                    _ => {}
                }
            }
            if out.len() - line_start > MAX_LINE_BYTES {
                return Err(Error::Parse {
                    path: path.to_path_buf(),
                    line,
                    reason: format!("a line longer than {MAX_LINE_BYTES} bytes"),
                });
            }
        }
        if n == 0 {
            return Ok(out);
        }
    }
}

/// True when `bytes` start like gzip data.
pub(crate) fn is_gzip(bytes: &[u8]) -> bool {
    bytes.starts_with(&[0x1f, 0x8b])
}

/// The start of a file as an error shows it: its first characters, quoted, when they are text;
/// else its first bytes in hex (`00 00 00 00 …`), so that a binary file gives a short line.
pub(crate) fn quote_bytes(bytes: &[u8]) -> String {
    let start = &bytes[..bytes.len().min(16)];
    if !start.is_empty() && start.iter().all(|b| b.is_ascii_graphic() || *b == b' ') {
        format!(
            "'{}'",
            crate::error::quoted(&String::from_utf8_lossy(start))
        )
    } else {
        let hex: Vec<String> = start.iter().take(8).map(|b| format!("{b:02x}")).collect();
        format!("with the bytes {} …", hex.join(" "))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn declared_counts_past_the_budget_are_refused_before_reading() {
        let path = Path::new("bomb.vtu");
        with_memory_budget(100 << 20, || {
            assert!(check_declared_count(path, 1_000_000, "points").is_ok());
            let err = check_declared_count(path, 150_000_000, "points").unwrap_err();
            assert!(err.to_string().contains("150000000 points"), "{err}");
            assert!(err.to_string().contains("--memory-budget"), "{err}");
        });
    }

    #[test]
    fn streams_stop_at_their_first_bad_bytes() {
        let path = Path::new("/dev/zero");
        let endless = std::io::repeat(0);
        let err =
            read_checked(path, endless, 1 << 30, Expect::Text, InputKind::Particles).unwrap_err();
        assert!(err.to_string().contains("NUL"), "{err}");
        let long_line = std::io::repeat(b'x');
        let err =
            read_checked(path, long_line, 1 << 30, Expect::Text, InputKind::Particles).unwrap_err();
        assert!(err.to_string().contains("longer than"), "{err}");
        let ply = Expect::Prefix {
            starts: &[b"ply"],
            trim: false,
            format: "PLY",
        };
        let err =
            read_checked(path, std::io::repeat(0), 1 << 30, ply, InputKind::Particles).unwrap_err();
        assert!(err.to_string().contains("not a PLY file"), "{err}");
        let lines = std::io::repeat(b'\n');
        let err =
            read_checked(path, lines, 1 << 20, Expect::Text, InputKind::Particles).unwrap_err();
        assert!(err.to_string().contains("memory budget"), "{err}");
    }
}
