//! Image output: sRGB PNG, gray PNG masks, normal PNGs and PFM depth, all written atomically
//! (to a temporary file in the same folder, then renamed) so that a file on disk is never
//! half-written.

use crate::error::{Error, Result};
use crate::frame::{Frame, FrameImage};
use glam::Vec3;
use std::io::Write;
use std::path::{Path, PathBuf};

/// Linear radiance to an 8-bit sRGB value (clamped).
pub fn linear_to_srgb8(v: f32) -> u8 {
    let v = if v.is_finite() {
        v.clamp(0.0, 1.0)
    } else {
        0.0
    };
    let s = if v <= 0.003_130_8 {
        12.92 * v
    } else {
        1.055 * v.powf(1.0 / 2.4) - 0.055
    };
    (s * 255.0 + 0.5) as u8
}

/// The temporary name a file is written under before being renamed into place: in the same
/// folder, short whatever the file's name (a legal name of 255 bytes still has a temporary), and
/// unique to the file and the process: `.metaray-<hash of the name>-<pid>.partial`.
fn temporary_path(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map(|n| n.as_encoded_bytes())
        .unwrap_or_default();
    // FNV-1a: stable across runs and builds, unlike the standard library's hasher.
    let hash = name.iter().fold(0xcbf2_9ce4_8422_2325u64, |h, &b| {
        (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
    });
    path.with_file_name(format!(
        "{TEMPORARY_PREFIX}{hash:016x}-{}{TEMPORARY_SUFFIX}",
        std::process::id()
    ))
}

const TEMPORARY_PREFIX: &str = ".metaray-";
const TEMPORARY_SUFFIX: &str = ".partial";

/// Writes `path` through `write_to_temp`, renaming only on success and removing the temporary
/// otherwise. The first write into a folder in this process also removes the temporaries that
/// killed writers left there.
pub fn write_atomically(
    path: &Path,
    write_to_temp: impl FnOnce(&Path) -> Result<()>,
) -> Result<()> {
    let temp = temporary_path(path);
    let result = write_to_temp(&temp).and_then(|()| {
        std::fs::rename(&temp, path).map_err(|source| Error::Io {
            path: path.to_path_buf(),
            source,
        })
    });
    if result.is_err() {
        let _ = std::fs::remove_file(&temp);
    } else {
        remove_stale_temporaries_once(path);
    }
    result
}

/// Refuses, before any rendering, an output that cannot be written: a folder that is not
/// writable (`/proc`, `/sys`, an immutable folder), or a name the file system does not allow.
/// It creates the file's temporary and, when the file does not exist yet, the file itself, and
/// removes what it created; an existing file is left as it is.
pub fn check_writable(path: &Path) -> std::io::Result<()> {
    let temp = temporary_path(path);
    std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(&temp)?;
    let _ = std::fs::remove_file(&temp);
    match std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(path)
    {
        Ok(_) => {
            let _ = std::fs::remove_file(path);
            Ok(())
        }
        // Replaced by a rename, which its folder allows (the temporary was created there).
        Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => Ok(()),
        Err(e) => Err(e),
    }
}

/// True when `path` holds a whole image that decodes (a PNG, EXR or PFM that `--skip-existing`
/// may keep): an empty or truncated file, as a killed copy or a full disk leaves, is not done.
pub fn is_complete_frame(path: &Path) -> bool {
    match std::fs::metadata(path) {
        Ok(m) if m.is_file() && m.len() > 0 => {}
        _ => return false,
    }
    let extension = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    match extension.as_deref() {
        Some("exr") => read_exr_channels(path).is_ok(),
        Some("pfm") => read_pfm(path).is_ok(),
        _ => image::ImageReader::open(path)
            .and_then(|r| r.with_guessed_format())
            .is_ok_and(|r| r.decode().is_ok()),
    }
}

/// How often this process listed `folder` to remove stale temporaries (tests count them).
pub fn stale_temporary_scans(folder: &Path) -> usize {
    let folder = std::fs::canonicalize(folder).unwrap_or_else(|_| folder.to_path_buf());
    stale_scans()
        .lock()
        .expect("not poisoned")
        .get(&folder)
        .copied()
        .unwrap_or(0)
}

fn stale_scans() -> &'static std::sync::Mutex<std::collections::HashMap<PathBuf, usize>> {
    static SCANS: std::sync::OnceLock<std::sync::Mutex<std::collections::HashMap<PathBuf, usize>>> =
        std::sync::OnceLock::new();
    SCANS.get_or_init(Default::default)
}

/// Removes, once per folder in this process, the temporaries left there by writers that were
/// killed (their process is gone). Linux only: elsewhere there is no `/proc` to ask.
fn remove_stale_temporaries_once(path: &Path) {
    use std::collections::HashSet;
    use std::sync::{Mutex, OnceLock};
    static SWEPT: OnceLock<Mutex<HashSet<PathBuf>>> = OnceLock::new();
    if !cfg!(target_os = "linux") {
        return;
    }
    let folder = match path.parent().filter(|p| !p.as_os_str().is_empty()) {
        Some(p) => p.to_path_buf(),
        None => PathBuf::from("."),
    };
    let folder = std::fs::canonicalize(&folder).unwrap_or(folder);
    if !SWEPT
        .get_or_init(Default::default)
        .lock()
        .expect("not poisoned")
        .insert(folder.clone())
    {
        return;
    }
    *stale_scans()
        .lock()
        .expect("not poisoned")
        .entry(folder.clone())
        .or_default() += 1;
    let Ok(entries) = std::fs::read_dir(&folder) else {
        return;
    };
    for entry in entries.flatten() {
        let file = entry.file_name().to_string_lossy().into_owned();
        let Some(pid) = file
            .strip_prefix(TEMPORARY_PREFIX)
            .and_then(|rest| rest.strip_suffix(TEMPORARY_SUFFIX))
            .and_then(|rest| rest.rsplit_once('-'))
            .and_then(|(_, pid)| pid.parse::<u32>().ok())
        else {
            continue;
        };
        if pid != std::process::id() && !Path::new(&format!("/proc/{pid}")).exists() {
            let _ = std::fs::remove_file(entry.path());
        }
    }
}

fn save_png(
    path: &Path,
    width: u32,
    height: u32,
    color: image::ExtendedColorType,
    bytes: &[u8],
) -> Result<()> {
    write_atomically(path, |temp| {
        image::save_buffer_with_format(temp, bytes, width, height, color, image::ImageFormat::Png)
            .map_err(|e| crate::error::Error::Image {
                path: path.to_path_buf(),
                reason: e.to_string(),
            })
    })
}

/// Linear RGB pixels as an 8-bit sRGB PNG.
pub fn write_srgb_png(path: &Path, width: u32, height: u32, pixels: &[Vec3]) -> Result<()> {
    let bytes: Vec<u8> = pixels
        .iter()
        .flat_map(|p| p.to_array().map(linear_to_srgb8))
        .collect();
    save_png(path, width, height, image::ExtendedColorType::Rgb8, &bytes)
}

/// An 8-bit gray PNG.
pub fn write_gray_png(path: &Path, width: u32, height: u32, pixels: &[u8]) -> Result<()> {
    save_png(path, width, height, image::ExtendedColorType::L8, pixels)
}

/// Unit normals as an RGB PNG of `(n + 1) / 2` (stored linearly, as normal maps are).
pub fn write_normal_png(path: &Path, width: u32, height: u32, normals: &[Vec3]) -> Result<()> {
    let bytes: Vec<u8> = normals
        .iter()
        .flat_map(|n| {
            if *n == Vec3::ZERO {
                [0, 0, 0]
            } else {
                ((*n + 1.0) * 0.5)
                    .to_array()
                    .map(|c| (c.clamp(0.0, 1.0) * 255.0 + 0.5) as u8)
            }
        })
        .collect();
    save_png(path, width, height, image::ExtendedColorType::Rgb8, &bytes)
}

/// Depth as a 16-bit gray PNG for looking at: the nearest hit white (65 535), the farthest
/// dark gray (4 096), misses black; linear in distance between the two. The PFM keeps the
/// distances themselves.
pub fn write_depth_png(path: &Path, width: u32, height: u32, depth: &[f32]) -> Result<()> {
    let hits = depth.iter().copied().filter(|d| d.is_finite());
    let (near, far) = hits.fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), d| {
        (lo.min(d), hi.max(d))
    });
    let span = (far - near).max(f32::MIN_POSITIVE);
    let bytes: Vec<u8> = depth
        .iter()
        .flat_map(|&d| {
            let level = if d.is_finite() {
                (65535.0 - (d - near) / span * (65535.0 - 4096.0)).round() as u16
            } else {
                0
            };
            // The encoder takes native-endian samples.
            level.to_ne_bytes()
        })
        .collect();
    save_png(path, width, height, image::ExtendedColorType::L16, &bytes)
}

/// A one-channel float image as PFM (`Pf`, little-endian, rows stored bottom to top).
pub fn write_pfm(path: &Path, width: u32, height: u32, values: &[f32]) -> Result<()> {
    write_atomically(path, |temp| {
        // A write failure is the machine's (disk full, permissions), exit 1 as for PNG and EXR.
        let io = |e: std::io::Error| Error::Image {
            path: path.to_path_buf(),
            reason: e.to_string(),
        };
        let mut out = std::io::BufWriter::new(std::fs::File::create(temp).map_err(io)?);
        write!(out, "Pf\n{width} {height}\n-1.0\n").map_err(io)?;
        for row in (0..height as usize).rev() {
            for v in &values[row * width as usize..(row + 1) * width as usize] {
                out.write_all(&v.to_le_bytes()).map_err(io)?;
            }
        }
        out.flush().map_err(io)
    })
}

/// Reads a one-channel PFM written by [`write_pfm`] (or any `Pf` file), top row first.
pub fn read_pfm(path: &Path) -> Result<(u32, u32, Vec<f32>)> {
    let bytes = std::fs::read(path).map_err(|source| Error::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let bad = |reason: &str| Error::Image {
        path: path.to_path_buf(),
        reason: reason.into(),
    };
    let mut fields = Vec::new();
    let mut position = 0;
    while fields.len() < 4 {
        while position < bytes.len() && bytes[position].is_ascii_whitespace() {
            position += 1;
        }
        let start = position;
        while position < bytes.len() && !bytes[position].is_ascii_whitespace() {
            position += 1;
        }
        if start == position {
            return Err(bad("truncated PFM header"));
        }
        fields.push(String::from_utf8_lossy(&bytes[start..position]).into_owned());
    }
    position += 1;
    if fields[0] != "Pf" {
        return Err(bad("not a one-channel PFM (Pf)"));
    }
    let width: u32 = fields[1].parse().map_err(|_| bad("bad PFM width"))?;
    let height: u32 = fields[2].parse().map_err(|_| bad("bad PFM height"))?;
    let scale: f32 = fields[3].parse().map_err(|_| bad("bad PFM scale"))?;
    let count = width as usize * height as usize;
    let data = bytes
        .get(position..position + 4 * count)
        .ok_or_else(|| bad("truncated PFM data"))?;
    let mut values = vec![0.0; count];
    for (i, chunk) in data.chunks_exact(4).enumerate() {
        let raw = [chunk[0], chunk[1], chunk[2], chunk[3]];
        let v = if scale < 0.0 {
            f32::from_le_bytes(raw)
        } else {
            f32::from_be_bytes(raw)
        };
        let (row, column) = (i / width as usize, i % width as usize);
        values[(height as usize - 1 - row) * width as usize + column] = v;
    }
    Ok((width, height, values))
}

/// A frame's layers for OpenEXR: the shaded image and, from the first hits of the pixel centers,
/// depth and normals.
#[derive(Clone, Debug)]
pub struct ExrLayers<'a> {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Linear RGB, row after row from the top.
    pub color: &'a [Vec3],
    /// Distance along the primary ray (+inf where it misses the metaballs).
    pub depth: &'a [f32],
    /// Unit outward normals (0 where the ray misses).
    pub normal: &'a [Vec3],
    /// Ambient occlusion (1 where the ray misses).
    pub ao: &'a [f32],
    /// The first hits' albedo (linear RGB).
    pub albedo: &'a [Vec3],
    /// A denoised frame's raw radiance (`color` is then the denoised one), as `noisy.R/G/B`,
    /// and the denoiser's guides it was denoised with, as `guide.albedo.R/G/B` and
    /// `guide.normal.X/Y/Z` (for denoising again in a compositor).
    pub noisy: Option<&'a crate::frame::Noisy>,
}

/// Writes linear float RGBA (A = 1) with a `Z` depth channel, `N.X`, `N.Y`, `N.Z` normal
/// channels, an `AO` channel, `albedo.R/G/B` and, for a denoised frame, its raw radiance as
/// `noisy.R/G/B` and its guides as `guide.albedo.R/G/B` and `guide.normal.X/Y/Z`, as one
/// OpenEXR file (zip-compressed), through a temporary file.
pub fn write_exr(path: &Path, layers: &ExrLayers) -> crate::error::Result<()> {
    use exr::prelude::*;
    let n = layers.width as usize * layers.height as usize;
    if layers.color.len() != n
        || layers.depth.len() != n
        || layers.normal.len() != n
        || layers.ao.len() != n
        || layers.albedo.len() != n
        || layers.noisy.is_some_and(|noisy| {
            noisy.radiance.len() != n || noisy.albedo.len() != n || noisy.normal.len() != n
        })
    {
        return Err(crate::error::Error::Image {
            path: path.to_path_buf(),
            reason: "the layers do not match the image size".into(),
        });
    }
    let channel = |name: &str, values: Vec<f32>| AnyChannel::new(name, FlatSamples::F32(values));
    let component = |v: &[Vec3], k: usize| v.iter().map(|c| c[k]).collect::<Vec<f32>>();
    let mut list = vec![
        channel("R", component(layers.color, 0)),
        channel("G", component(layers.color, 1)),
        channel("B", component(layers.color, 2)),
        channel("A", vec![1.0; n]),
        channel("Z", layers.depth.to_vec()),
        channel("N.X", component(layers.normal, 0)),
        channel("N.Y", component(layers.normal, 1)),
        channel("N.Z", component(layers.normal, 2)),
        channel("AO", layers.ao.to_vec()),
        channel("albedo.R", component(layers.albedo, 0)),
        channel("albedo.G", component(layers.albedo, 1)),
        channel("albedo.B", component(layers.albedo, 2)),
    ];
    if let Some(noisy) = layers.noisy {
        for (image, names) in [
            (&noisy.radiance, ["noisy.R", "noisy.G", "noisy.B"]),
            (
                &noisy.albedo,
                ["guide.albedo.R", "guide.albedo.G", "guide.albedo.B"],
            ),
            (
                &noisy.normal,
                ["guide.normal.X", "guide.normal.Y", "guide.normal.Z"],
            ),
        ] {
            for (k, name) in names.into_iter().enumerate() {
                list.push(channel(name, component(image, k)));
            }
        }
    }
    let channels = AnyChannels::sort(SmallVec::from_vec(list));
    let layer = Layer::new(
        (layers.width as usize, layers.height as usize),
        LayerAttributes::named("metaray"),
        Encoding::SMALL_LOSSLESS,
        channels,
    );
    write_atomically(path, |temp| {
        Image::from_layer(layer)
            .write()
            .to_file(temp)
            .map_err(|e| crate::error::Error::Image {
                path: path.to_path_buf(),
                reason: format!("writing OpenEXR failed: {e}"),
            })
    })
}

/// Reads the channels of an OpenEXR file written by [`write_exr`] (for tests): name → values.
pub fn read_exr_channels(path: &Path) -> crate::error::Result<Vec<(String, Vec<f32>)>> {
    use exr::prelude::*;
    let image = read()
        .no_deep_data()
        .largest_resolution_level()
        .all_channels()
        .first_valid_layer()
        .all_attributes()
        .from_file(path)
        .map_err(|e| crate::error::Error::Image {
            path: path.to_path_buf(),
            reason: format!("reading OpenEXR failed: {e}"),
        })?;
    Ok(image
        .layer_data
        .channel_data
        .list
        .iter()
        .map(|c| {
            let values = c.sample_data.values_as_f32().collect();
            (c.name.to_string(), values)
        })
        .collect())
}

fn has_extension(path: &Path, wanted: &str) -> bool {
    path.extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| e.eq_ignore_ascii_case(wanted))
}

/// Writes a frame in the format its buffer calls for: PNG for shaded, mask and normal, PFM for
/// depth (or a normalized 16-bit PNG of it to look at); a shaded frame with its depth and normal layers goes to OpenEXR when `path` ends in
/// `.exr`.
pub fn write_frame(path: &Path, frame: &Frame) -> Result<()> {
    if has_extension(path, "exr") {
        let layers = frame
            .layers
            .as_deref()
            .map(|l| l.each_ref().map(|f| &f.image));
        let (FrameImage::Shaded(color), Some(layers)) = (&frame.image, layers) else {
            return Err(Error::Image {
                path: path.to_path_buf(),
                reason: "OpenEXR needs a shaded frame with its depth, normal, ao and albedo layers"
                    .into(),
            });
        };
        let [FrameImage::Depth(depth), FrameImage::Normal(normal), FrameImage::Ao(ao), FrameImage::Albedo(albedo)] =
            layers
        else {
            return Err(Error::Image {
                path: path.to_path_buf(),
                reason: "OpenEXR layers of the wrong kind".into(),
            });
        };
        return write_exr(
            path,
            &ExrLayers {
                width: frame.width,
                height: frame.height,
                color,
                depth,
                normal,
                ao,
                albedo,
                noisy: frame.noisy.as_ref(),
            },
        );
    }
    let (w, h) = (frame.width, frame.height);
    match &frame.image {
        FrameImage::Shaded(pixels) => write_srgb_png(path, w, h, pixels),
        FrameImage::Mask(mask) => write_gray_png(path, w, h, mask),
        FrameImage::Depth(depth) if has_extension(path, "png") => {
            write_depth_png(path, w, h, depth)
        }
        FrameImage::Depth(depth) => write_pfm(path, w, h, depth),
        FrameImage::Normal(normals) => write_normal_png(path, w, h, normals),
        // Occlusion as linear grey (a factor, not a colour); albedo as a colour.
        FrameImage::Ao(ao) => {
            let bytes: Vec<u8> = ao
                .iter()
                .map(|&a| (a.clamp(0.0, 1.0) * 255.0).round() as u8)
                .collect();
            write_gray_png(path, w, h, &bytes)
        }
        FrameImage::Albedo(albedo) => write_srgb_png(path, w, h, albedo),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pfm_round_trips_and_srgb_is_standard() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("d.pfm");
        let values = vec![1.0, 2.0, f32::INFINITY, 4.5, 5.0, 6.0];
        write_pfm(&path, 3, 2, &values).unwrap();
        let (w, h, back) = read_pfm(&path).unwrap();
        assert_eq!((w, h), (3, 2));
        assert_eq!(back, values);
        assert_eq!(linear_to_srgb8(0.0), 0);
        assert_eq!(linear_to_srgb8(1.0), 255);
        assert_eq!(linear_to_srgb8(0.5), 188);
        // Nothing but the final file is left behind.
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
    }

    /// A writer killed mid-frame leaves its temporary file; the first write into that folder
    /// removes it (its process is gone), leaves live writers' files alone, and lists the folder
    /// once however many frames follow.
    #[test]
    fn stale_temporaries_of_dead_writers_are_removed_once_per_folder() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("f_0001.png");
        let temporary = |pid: u32| {
            let own = temporary_path(&path).to_string_lossy().into_owned();
            let own_pid = format!("-{}{TEMPORARY_SUFFIX}", std::process::id());
            PathBuf::from(own.replace(&own_pid, &format!("-{pid}{TEMPORARY_SUFFIX}")))
        };
        // Above Linux's largest pid (2^22): never a live process.
        let dead = temporary(4_194_399);
        let alive = temporary(1);
        std::fs::write(&dead, "half").unwrap();
        std::fs::write(&alive, "half").unwrap();
        for n in 0..50 {
            let frame = dir.path().join(format!("f_{n:04}.png"));
            write_srgb_png(&frame, 1, 1, &[Vec3::ONE]).unwrap();
        }
        assert!(path.is_file());
        if cfg!(target_os = "linux") {
            assert!(!dead.exists(), "the dead writer's file stayed");
            assert!(alive.exists(), "a live process's file was removed");
            assert_eq!(
                stale_temporary_scans(dir.path()),
                1,
                "one listing for 50 frames"
            );
        }
    }

    #[test]
    fn temporaries_of_the_longest_legal_names_are_legal() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join(format!("{}.png", "f".repeat(251)));
        write_srgb_png(&path, 1, 1, &[Vec3::ONE]).unwrap();
        assert!(is_complete_frame(&path));
        assert!(check_writable(&path).is_ok());
        let too_long = dir.path().join(format!("{}.png", "f".repeat(252)));
        assert!(check_writable(&too_long).is_err());
    }

    #[test]
    fn empty_or_truncated_frames_are_not_complete() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("f.png");
        write_srgb_png(&path, 4, 4, &[Vec3::ONE; 16]).unwrap();
        assert!(is_complete_frame(&path));
        let bytes = std::fs::read(&path).unwrap();
        std::fs::write(&path, &bytes[..bytes.len() / 2]).unwrap();
        assert!(!is_complete_frame(&path));
        std::fs::write(&path, b"").unwrap();
        assert!(!is_complete_frame(&path));
        assert!(!is_complete_frame(&dir.path().join("missing.png")));
    }
}
