//! ParaView collections (`.pvd`): the datasets of a time series, each a file with its timestep,
//! as ParaView, pyevtk and SPH codes write them. Frames are the datasets in timestep order.

use super::bad_file;
use crate::error::Result;
use std::path::{Path, PathBuf};

/// The collection's (time, file) pairs in timestep order; files relative to the `.pvd`'s folder.
/// A timestep with several parts takes part 0 (the others are other blocks of the same time).
pub fn read(path: &Path) -> Result<Vec<(f32, PathBuf)>> {
    let bytes = super::read_bytes(path, super::input::Expect::Text)?;
    let text = std::str::from_utf8(&bytes).map_err(|e| bad_file(path, format!("not text: {e}")))?;
    if !text.contains("<Collection") {
        return Err(bad_file(
            path,
            "not a ParaView collection (no <Collection>)",
        ));
    }
    let folder = path.parent().unwrap_or(Path::new(""));
    let mut entries = Vec::new();
    for (k, chunk) in text.split("<DataSet").skip(1).enumerate() {
        let tag = &chunk[..chunk
            .find('>')
            .ok_or_else(|| bad_file(path, format!("DataSet {k}: unclosed tag")))?];
        let attribute = |name: &str| -> Option<String> {
            let at = tag.find(&format!("{name}="))? + name.len() + 1;
            // XML quotes its attributes with ' or "; anything else (a multibyte character
            // included) is no attribute value.
            let quote = tag[at..]
                .chars()
                .next()
                .filter(|c| *c == '"' || *c == '\'')?;
            let rest = &tag[at + 1..];
            Some(rest[..rest.find(quote)?].to_string())
        };
        let file =
            attribute("file").ok_or_else(|| bad_file(path, format!("DataSet {k} has no file")))?;
        let time = match attribute("timestep") {
            Some(t) => t
                .trim()
                .parse::<f32>()
                .ok()
                .filter(|t| t.is_finite())
                .ok_or_else(|| {
                    bad_file(path, format!("DataSet {k}: timestep '{t}' is not a number"))
                })?,
            None => k as f32,
        };
        let part = attribute("part")
            .and_then(|p| p.trim().parse::<u32>().ok())
            .unwrap_or(0);
        if part == 0 {
            entries.push((time, folder.join(file)));
        }
    }
    if entries.is_empty() {
        return Err(bad_file(path, "the collection lists no DataSet"));
    }
    entries.sort_by(|a, b| a.0.total_cmp(&b.0));
    Ok(entries)
}
