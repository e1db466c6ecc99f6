//! Where `metaray render` puts frames: checks of the output paths before any rendering, the file
//! sink (a writer thread, atomic writes, `--skip-existing`), progress, and ffmpeg for `--video`.

use crate::{bad_input, Failure};
use anyhow::Context as _;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use metaray::backend::FrameSink;
use metaray::frame::{Aov, Frame};
use metaray::sequence::OutputPattern;
use metaray::settings::Settings;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// Frames go to a writer thread through a short queue, so that encoding and writing overlap the
/// next frame's work; each file is written to a temporary name and renamed. With
/// `skip_existing`, a frame whose file exists is not rendered again.
pub struct FileSink {
    pattern: OutputPattern,
    bar: ProgressBar,
    skip_existing: bool,
    /// Whether the bar counts frames (else the rows of the one frame).
    counts_frames: bool,
    sender: Option<std::sync::mpsc::SyncSender<(PathBuf, Frame)>>,
    thread: Option<std::thread::JoinHandle<Result<(), metaray::Error>>>,
    sent: Vec<u32>,
    /// Lines told once the first frame is built (so that bad input stays a one-line error).
    announce: Option<String>,
}

impl FileSink {
    pub fn start(
        pattern: OutputPattern,
        bar: ProgressBar,
        skip_existing: bool,
        counts_frames: bool,
        announce: Option<String>,
    ) -> FileSink {
        let (sender, receiver) = std::sync::mpsc::sync_channel::<(PathBuf, Frame)>(2);
        let writer_bar = bar.clone();
        let thread = std::thread::spawn(move || {
            for (path, frame) in receiver {
                // A pattern may number the folder (`run_{:02}/frame.png`): each frame's folder
                // is made as the first one was ([`create_output_folder`]).
                if let Some(folder) = path.parent().filter(|f| !f.as_os_str().is_empty()) {
                    if !folder.is_dir() {
                        std::fs::create_dir_all(folder).map_err(|source| metaray::Error::Io {
                            path: folder.to_path_buf(),
                            source,
                        })?;
                    }
                }
                metaray::image::write_frame(&path, &frame)?;
                if counts_frames {
                    writer_bar.inc(1);
                }
            }
            Ok(())
        });
        FileSink {
            pattern,
            bar,
            skip_existing,
            counts_frames,
            sender: Some(sender),
            thread: Some(thread),
            sent: Vec::new(),
            announce,
        }
    }

    /// Waits for the queue to drain: the frames written, or the first write error.
    pub fn finish(&mut self) -> Result<Vec<u32>, Failure> {
        drop(self.sender.take());
        match self.thread.take().map(|t| t.join()) {
            Some(Ok(result)) => result.map(|()| self.sent.clone()).map_err(Failure::from),
            Some(Err(_)) => Err(Failure {
                code: 1,
                message: "the frame writer panicked".into(),
            }),
            None => Ok(self.sent.clone()),
        }
    }
}

impl FrameSink for FileSink {
    fn exists(&self, number: u32) -> bool {
        let exists =
            self.skip_existing && metaray::image::is_complete_frame(&self.pattern.path(number));
        if exists && self.counts_frames {
            self.bar.inc(1);
        }
        exists
    }

    fn starting(&mut self, _number: u32) {
        if let Some(lines) = self.announce.take() {
            self.bar.suspend(|| eprintln!("{lines}"));
        }
    }

    fn rows_done(&self, rows: u32) {
        if !self.counts_frames {
            self.bar.set_position(rows as u64);
        }
    }

    fn frame(&mut self, number: u32, frame: Frame) -> metaray::Result<()> {
        let path = self.pattern.path(number);
        let sender = self.sender.as_ref().expect("the sender lives until finish");
        sender
            .send((path.clone(), frame))
            .map_err(|_| metaray::Error::Image {
                path,
                reason: "the frame writer stopped after an earlier error".into(),
            })?;
        self.sent.push(number);
        Ok(())
    }

    fn skipped(&mut self, number: u32, error: &metaray::Error) {
        self.bar
            .suspend(|| eprintln!("skipped frame {number}: {error}"));
        self.bar.inc(1);
    }
}

/// Refuses an output path whose folder is missing or whose extension does not fit the buffer,
/// before any time is spent rendering.
pub fn check_output(path: &Path, aov: Option<Aov>, flag: &str) -> Result<(), Failure> {
    let extension = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    let allowed: &[&str] = match aov {
        None => &["png", "exr"],
        // PFM for the distances, PNG (normalized 16-bit) to look at.
        Some(Aov::Depth) => &["pfm", "png"],
        Some(_) => &["png"],
    };
    if !extension.as_deref().is_some_and(|e| allowed.contains(&e)) {
        return Err(bad_input(format!(
            "{flag} {}: this buffer is written as .{}",
            path.display(),
            allowed.join(" or .")
        )));
    }
    if path.is_dir() {
        return Err(bad_input(format!(
            "{flag} {}: is a folder; name the file to write",
            path.display()
        )));
    }
    let parent = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    if !parent.is_dir() {
        return Err(bad_input(format!(
            "{flag} {}: folder {} does not exist",
            path.display(),
            parent.display()
        )));
    }
    metaray::image::check_writable(path)
        .map_err(|e| bad_input(format!("{flag} {}: cannot be written: {e}", path.display())))
}

pub fn is_exr(path: &Path) -> bool {
    path.extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| e.eq_ignore_ascii_case("exr"))
}

pub fn progress_bar(len: u64, unit: &str, visible: bool) -> ProgressBar {
    let bar = ProgressBar::with_draw_target(
        Some(len),
        if visible {
            ProgressDrawTarget::stderr()
        } else {
            ProgressDrawTarget::hidden()
        },
    );
    bar.set_style(
        ProgressStyle::with_template(&format!(
            "{{elapsed_precise}} [{{bar:40}}] {{pos}}/{{len}} {unit}, {{eta}} left{{msg}}"
        ))
        .expect("static template")
        .progress_chars("=> "),
    );
    bar
}

/// Shows a running neighbour pass's progress in the bar's message until dropped.
pub struct PassWatcher {
    stop: Arc<std::sync::atomic::AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Drop for PassWatcher {
    fn drop(&mut self) {
        self.stop.store(true, std::sync::atomic::Ordering::Relaxed);
        if let Some(thread) = self.thread.take() {
            let _ = thread.join();
        }
    }
}

/// Polls `progress` a few times a second into `bar`'s message ("; neighbours 40 %").
pub fn watch_pass(
    progress: Arc<metaray::model::anisotropy::PassProgress>,
    bar: ProgressBar,
) -> PassWatcher {
    let stop = Arc::new(std::sync::atomic::AtomicBool::new(false));
    let stopped = Arc::clone(&stop);
    let thread = std::thread::spawn(move || {
        let mut shown = None;
        while !stopped.load(std::sync::atomic::Ordering::Relaxed) {
            let now = progress.fraction().map(|f| (f * 100.0) as u32);
            if now != shown {
                bar.set_message(now.map_or(String::new(), |p| format!("; neighbours {p} %")));
                shown = now;
            }
            std::thread::sleep(std::time::Duration::from_millis(100));
        }
    });
    PassWatcher {
        stop,
        thread: Some(thread),
    }
}

/// Refuses `--video` before any rendering when ffmpeg is missing or the outputs are not PNG.
pub fn check_video(args: &Settings, pattern: &OutputPattern) -> Result<(), Failure> {
    let Some(video) = &args.video else {
        return Ok(());
    };
    if !pattern.is_numbered()
        || !pattern
            .path(0)
            .extension()
            .is_some_and(|e| e.eq_ignore_ascii_case("png"))
    {
        return Err(bad_input(format!(
            "--video {}: needs numbered PNG frames (-o 'frames/f_{{:04}}.png')",
            video.display()
        )));
    }
    let folder = video
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    if !folder.is_dir() {
        return Err(bad_input(format!(
            "--video {}: folder {} does not exist",
            video.display(),
            folder.display()
        )));
    }
    let found = std::process::Command::new("ffmpeg")
        .arg("-version")
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .status()
        .is_ok_and(|s| s.success());
    if !found {
        return Err(bad_input(format!(
            "--video {}: ffmpeg is not installed (on Debian: apt-get install ffmpeg); the frames alone can be rendered without --video",
            video.display()
        )));
    }
    Ok(())
}

/// Encodes the written frames, in order, into `--video` through ffmpeg's concat demuxer (which
/// takes any numbering, gaps and steps included); the video is written to a temporary name and
/// renamed.
pub fn encode_video(args: &Settings, fps: f32, frames: &[PathBuf]) -> Result<(), Failure> {
    let Some(video) = &args.video else {
        return Ok(());
    };
    // The frame list goes to a hidden name of this process (a user's `movie.frames.txt` stays).
    let list_path = video.with_file_name(format!(
        ".{}.frames-{}.txt",
        video
            .file_name()
            .map_or("video".into(), |n| n.to_string_lossy().into_owned()),
        std::process::id()
    ));
    let duration = 1.0 / fps as f64;
    let mut list = String::from("ffconcat version 1.0\n");
    for f in frames {
        let absolute = std::fs::canonicalize(f).context("finding a frame for the video")?;
        list += &format!(
            "file '{}'\nduration {duration}\n",
            absolute.display().to_string().replace('\'', "'\\''")
        );
    }
    std::fs::write(&list_path, list).context("writing the frame list for ffmpeg")?;
    let result = metaray::image::write_atomically(video, |temp| {
        let extension = video
            .extension()
            .and_then(|e| e.to_str())
            .unwrap_or("mp4")
            .to_ascii_lowercase();
        let codec: &[&str] = if extension == "webm" {
            &["-c:v", "libvpx-vp9", "-b:v", "0", "-crf", "32"]
        } else {
            &["-c:v", "libx264", "-pix_fmt", "yuv420p", "-crf", "18"]
        };
        let output = std::process::Command::new("ffmpeg")
            .args([
                "-y",
                "-loglevel",
                "error",
                "-f",
                "concat",
                "-safe",
                "0",
                "-i",
            ])
            .arg(&list_path)
            .args(["-r", &fps.to_string()])
            .args(codec)
            .args(["-f", if extension == "webm" { "webm" } else { "mp4" }])
            .arg(temp)
            .output()
            .map_err(|e| metaray::Error::Io {
                path: video.clone(),
                source: e,
            })?;
        if output.status.success() {
            Ok(())
        } else {
            Err(metaray::Error::Image {
                path: video.clone(),
                reason: format!(
                    "ffmpeg failed: {}",
                    String::from_utf8_lossy(&output.stderr)
                        .lines()
                        .next()
                        .unwrap_or("no message")
                ),
            })
        }
    });
    let _ = std::fs::remove_file(&list_path);
    result?;
    if args.quiet != Some(true) {
        eprintln!(
            "video: {} ({} frames at {} fps)",
            video.display(),
            frames.len(),
            fps
        );
    }
    Ok(())
}

/// Creates the folder of a sequence's outputs when only its last component is missing.
pub fn create_output_folder(output: &str, first: &Path) -> Result<(), Failure> {
    if let Some(folder) = first.parent().filter(|p| !p.as_os_str().is_empty()) {
        if !folder.is_dir()
            && folder
                .parent()
                .is_none_or(|p| p.as_os_str().is_empty() || p.is_dir())
        {
            std::fs::create_dir(folder).map_err(|e| {
                bad_input(format!(
                    "-o {}: cannot create folder {}: {e}",
                    output,
                    folder.display()
                ))
            })?;
        }
    }
    Ok(())
}
