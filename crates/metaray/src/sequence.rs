//! Frame sequences: which frames (`A..B`, `A..B:STEP`, `N`) and where each goes
//! (`frames/f_{:04}.png`).

use crate::error::{Error, Result};
use std::path::PathBuf;

/// The most frames one job lists (a million: 11.6 hours at 24 fps); a longer range is split
/// into jobs (`--frames 0..1000000`, `--frames 1000000..2000000`, …).
pub const MAX_FRAMES: u64 = 1_000_000;

/// A half-open range of frame numbers with a step, as `--frames A..B[:STEP]` gives it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FrameRange {
    /// First frame.
    pub start: u32,
    /// One past the last frame.
    pub end: u32,
    /// Distance between frames (≥ 1).
    pub step: u32,
}

impl FrameRange {
    /// Parses `A..B`, `A..B:STEP` or a single frame `N`.
    pub fn parse(text: &str) -> Result<FrameRange> {
        let bad = |reason: &str| Error::InvalidParameter {
            name: "frames".into(),
            value: text.into(),
            reason: reason.into(),
        };
        let number = |s: &str| {
            s.trim()
                .parse::<u32>()
                .map_err(|_| bad("expected A..B, A..B:STEP or N with whole numbers ≥ 0"))
        };
        let (range, step) = match text.split_once(':') {
            Some((range, step)) => (range, number(step)?),
            None => (text, 1),
        };
        if step == 0 {
            return Err(bad("the step must be at least 1"));
        }
        let (start, end) = match range.split_once("..") {
            Some((a, b)) => (number(a)?, number(b)?),
            None => {
                let n = number(range)?;
                (
                    n,
                    n.checked_add(1)
                        .ok_or_else(|| bad("frame number too large"))?,
                )
            }
        };
        if end <= start {
            return Err(bad(
                "the range is empty (the end is exclusive: 0..240 is 240 frames)",
            ));
        }
        Ok(FrameRange { start, end, step })
    }

    /// How many frames the range holds (without listing them).
    pub fn count(&self) -> u64 {
        (self.end - self.start).div_ceil(self.step) as u64
    }

    /// The frame numbers, in order (see [`MAX_FRAMES`]: a job checks the count first).
    pub fn frames(&self) -> Vec<u32> {
        (self.start..self.end).step_by(self.step as usize).collect()
    }
}

/// An output path with one `{}` or `{:0N}` placeholder for the frame number.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct OutputPattern {
    prefix: String,
    suffix: String,
    /// Zero-padded width; `None` when the pattern has no placeholder (a single frame).
    width: Option<usize>,
}

impl OutputPattern {
    /// Parses a pattern; `{}` writes the number as is, `{:04}` pads it to 4 digits.
    pub fn parse(pattern: &str) -> Result<OutputPattern> {
        let bad = |reason: &str| Error::InvalidParameter {
            name: "output".into(),
            value: pattern.into(),
            reason: reason.into(),
        };
        let Some(open) = pattern.find('{') else {
            return Ok(OutputPattern {
                prefix: pattern.into(),
                suffix: String::new(),
                width: None,
            });
        };
        let close = pattern[open..]
            .find('}')
            .map(|c| open + c)
            .ok_or_else(|| bad("an unclosed '{' (use {} or {:04} for the frame number)"))?;
        let spec = &pattern[open + 1..close];
        let width = match spec {
            "" => 0,
            _ => spec
                .strip_prefix(":0")
                .and_then(|w| w.parse::<usize>().ok())
                .filter(|w| *w <= 12)
                .ok_or_else(|| bad("the placeholder must be {} or {:0N} with N ≤ 12"))?,
        };
        let suffix = &pattern[close + 1..];
        if suffix.contains('{') || suffix.contains('}') {
            return Err(bad("only one {} placeholder is allowed"));
        }
        Ok(OutputPattern {
            prefix: pattern[..open].into(),
            suffix: suffix.into(),
            width: Some(width),
        })
    }

    /// True when the pattern numbers its frames.
    pub fn is_numbered(&self) -> bool {
        self.width.is_some()
    }

    /// The path of frame `frame`.
    pub fn path(&self, frame: u32) -> PathBuf {
        match self.width {
            None => PathBuf::from(&self.prefix),
            Some(width) => PathBuf::from(format!("{}{frame:0width$}{}", self.prefix, self.suffix)),
        }
    }
}

/// Input files numbered by a `{}` in their name (`out/fluid_{}.vtk`): the frames of a particle
/// sequence, found on disk and sorted by their number (so `fluid_10` follows `fluid_9`).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct InputSequence {
    folder: PathBuf,
    prefix: String,
    suffix: String,
}

impl InputSequence {
    /// The sequence a path names, if its file name holds `{}`.
    pub fn from_path(path: &std::path::Path) -> Option<InputSequence> {
        let name = path.file_name()?.to_str()?;
        let (prefix, suffix) = name.split_once("{}")?;
        let folder = path
            .parent()
            .filter(|p| !p.as_os_str().is_empty())
            .map_or_else(|| PathBuf::from("."), PathBuf::from);
        Some(InputSequence {
            folder,
            prefix: prefix.into(),
            suffix: suffix.into(),
        })
    }

    /// The pattern as given, for messages.
    pub fn display(&self) -> String {
        self.folder
            .join(format!("{}{{}}{}", self.prefix, self.suffix))
            .display()
            .to_string()
    }

    /// The numbered files there are, sorted by number.
    pub fn find(&self) -> Result<Vec<(u32, PathBuf)>> {
        let entries = std::fs::read_dir(&self.folder).map_err(|source| Error::Io {
            path: self.folder.clone(),
            source,
        })?;
        let mut frames: Vec<(u32, PathBuf)> = entries
            .filter_map(|e| e.ok())
            .filter_map(|e| {
                let name = e.file_name().into_string().ok()?;
                let digits = name
                    .strip_prefix(&self.prefix)?
                    .strip_suffix(&self.suffix)?;
                if digits.is_empty() || !digits.bytes().all(|b| b.is_ascii_digit()) {
                    return None;
                }
                Some((digits.parse().ok()?, e.path()))
            })
            .collect();
        frames.sort();
        if frames.is_empty() {
            return Err(Error::InvalidParameter {
                name: "particles".into(),
                value: self.display(),
                reason: "no file matches (the {} stands for the frame number)".into(),
            });
        }
        if let Some(w) = frames.windows(2).find(|w| w[0].0 == w[1].0) {
            return Err(Error::InvalidParameter {
                name: "particles".into(),
                value: self.display(),
                reason: format!(
                    "{} and {} both number frame {}",
                    w[0].1.display(),
                    w[1].1.display(),
                    w[0].0
                ),
            });
        }
        Ok(frames)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ranges_parse_with_exclusive_ends_and_steps() {
        assert_eq!(FrameRange::parse("0..240").unwrap().frames().len(), 240);
        assert_eq!(
            FrameRange::parse("10..20:5").unwrap().frames(),
            vec![10, 15]
        );
        assert_eq!(FrameRange::parse("7").unwrap().frames(), vec![7]);
        for bad in ["", "5..5", "3..1", "a..b", "0..10:0", "-1..3", "1..2:x"] {
            assert!(FrameRange::parse(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn input_sequences_sort_numerically() {
        let dir = tempfile::tempdir().unwrap();
        for name in [
            "fluid_9.vtk",
            "fluid_10.vtk",
            "fluid_2.vtk",
            "fluid_x.vtk",
            "other_1.vtk",
            "fluid_3.vtk.bak",
        ] {
            std::fs::write(dir.path().join(name), "").unwrap();
        }
        let sequence = InputSequence::from_path(&dir.path().join("fluid_{}.vtk")).unwrap();
        let numbers: Vec<u32> = sequence.find().unwrap().iter().map(|f| f.0).collect();
        assert_eq!(numbers, vec![2, 9, 10]);
        assert!(InputSequence::from_path(&dir.path().join("none_{}.vtk"))
            .unwrap()
            .find()
            .is_err());
        std::fs::write(dir.path().join("fluid_02.vtk"), "").unwrap();
        assert!(sequence
            .find()
            .unwrap_err()
            .to_string()
            .contains("both number frame 2"));
        assert!(InputSequence::from_path(std::path::Path::new("plain.vtk")).is_none());
    }

    #[test]
    fn patterns_number_frames() {
        let p = OutputPattern::parse("frames/f_{:04}.png").unwrap();
        assert_eq!(p.path(7), PathBuf::from("frames/f_0007.png"));
        assert_eq!(
            OutputPattern::parse("f{}.png").unwrap().path(12),
            PathBuf::from("f12.png")
        );
        assert!(!OutputPattern::parse("out.png").unwrap().is_numbered());
        for bad in ["f{.png", "f{:4}.png", "f{}{}.png", "f{x}.png"] {
            assert!(OutputPattern::parse(bad).is_err(), "{bad}");
        }
    }
}
