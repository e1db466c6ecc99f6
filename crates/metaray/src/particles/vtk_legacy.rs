//! Legacy VTK files (`.vtk`), versions 2 to 5.1, ASCII or binary (big-endian), POLYDATA or
//! UNSTRUCTURED_GRID, as SPlisHSPlasH, DualSPHysics and VTK 9 write them: the points, and every
//! POINT_DATA array (SCALARS, VECTORS, NORMALS, COLOR_SCALARS, FIELD arrays) by name. Cells are
//! skipped, in the 4.x layout (`CELLS n size`) and the 5.1 one (`OFFSETS`, `CONNECTIVITY`).
//!
//! vtkio aborted on a header count such as `POINTS 4000000000` (it allocates from it) and failed
//! on 5.1's cell layout, so this reader checks every count against the bytes that remain before
//! allocating, and reads the 5.1 sections.

use super::{bad_file, Attribute, Particles};
use crate::error::Result;
use glam::Vec3;
use std::path::Path;

/// Reads a legacy VTK file's points and point data.
pub fn read(path: &Path) -> Result<Particles> {
    let bytes = super::read_bytes(path, super::input::LEGACY_VTK)?;
    parse_bytes(path, &bytes)
}

/// Parses a legacy VTK file's bytes, read from `path`.
pub(crate) fn parse_bytes(path: &Path, bytes: &[u8]) -> Result<Particles> {
    parse(bytes).map_err(|(line, reason)| {
        bad_file(
            path,
            format!("line {line}: not a readable legacy VTK file: {reason}"),
        )
    })
}

type Failure = (usize, String);

/// A cursor over the file that counts lines for messages.
struct Cursor<'a> {
    bytes: &'a [u8],
    at: usize,
    line: usize,
    binary: bool,
}

impl<'a> Cursor<'a> {
    fn fail<T>(&self, reason: impl Into<String>) -> std::result::Result<T, Failure> {
        Err((self.line, reason.into()))
    }

    /// The next non-empty line, trimmed; `None` at the end.
    fn line(&mut self) -> Option<&'a str> {
        loop {
            if self.at >= self.bytes.len() {
                return None;
            }
            let end = self.bytes[self.at..]
                .iter()
                .position(|&b| b == b'\n')
                .map_or(self.bytes.len(), |p| self.at + p);
            let raw = &self.bytes[self.at..end];
            self.at = (end + 1).min(self.bytes.len());
            self.line += 1;
            // Keyword lines are ASCII; a line that is not text cannot be one.
            let text = std::str::from_utf8(raw).map_or("\u{fffd}", str::trim);
            if !text.is_empty() {
                return Some(text);
            }
        }
    }

    /// `count` values of VTK type `kind`, as f32.
    fn values(&mut self, count: usize, kind: &str) -> std::result::Result<Vec<f32>, Failure> {
        let size = match kind {
            "bit" => return self.fail("bit arrays are not supported"),
            "char" | "unsigned_char" => 1,
            "short" | "unsigned_short" => 2,
            "int" | "unsigned_int" | "float" => 4,
            "long" | "unsigned_long" | "double" | "vtktypeint64" | "vtktypeuint64"
            | "vtkIdType" => 8,
            other => {
                return self.fail(format!(
                    "unknown data type '{}'",
                    crate::error::quoted(other)
                ))
            }
        };
        let left = self.bytes.len() - self.at;
        if self.binary {
            let need = count.checked_mul(size).filter(|&n| n <= left);
            let Some(need) = need else {
                return self.fail(format!(
                    "truncated: {count} values of {size} bytes announced, {left} bytes left"
                ));
            };
            let raw = &self.bytes[self.at..self.at + need];
            self.at += need;
            // The newline after binary data.
            if self.bytes.get(self.at) == Some(&b'\n') {
                self.at += 1;
            }
            macro_rules! each {
                ($t:ty) => {
                    raw.chunks_exact(size)
                        .map(|c| <$t>::from_be_bytes(c.try_into().expect("sized")) as f32)
                        .collect()
                };
            }
            return Ok(match kind {
                "char" => raw.iter().map(|&b| b as i8 as f32).collect(),
                "unsigned_char" => raw.iter().map(|&b| b as f32).collect(),
                "short" => each!(i16),
                "unsigned_short" => each!(u16),
                "int" => each!(i32),
                "unsigned_int" => each!(u32),
                "float" => each!(f32),
                "double" => each!(f64),
                "unsigned_long" | "vtktypeuint64" => each!(u64),
                _ => each!(i64),
            });
        }
        // ASCII: each value takes at least two bytes (a digit and a separator).
        if count > left / 2 + 1 {
            return self.fail(format!(
                "truncated: {count} values announced, room for at most {} in the {left} bytes left",
                left / 2 + 1
            ));
        }
        let mut out = Vec::with_capacity(count);
        while out.len() < count {
            let Some(line) = self.line() else {
                return self.fail(format!("truncated: {} of {count} values", out.len()));
            };
            for token in line.split_ascii_whitespace() {
                let Ok(v) = token.parse::<f64>() else {
                    if token.starts_with(|ch: char| ch.is_ascii_uppercase()) {
                        return self.fail(format!(
                            "truncated: {} of {count} values, then the next section ({}) starts",
                            out.len(),
                            crate::error::quoted(token)
                        ));
                    }
                    return self.fail(format!("'{}' is not a number", crate::error::quoted(token)));
                };
                out.push(v as f32);
            }
        }
        if out.len() != count {
            return self.fail(format!("{} values where {count} were announced", out.len()));
        }
        Ok(out)
    }
}

fn count(c: &Cursor<'_>, text: Option<&str>, what: &str) -> std::result::Result<usize, Failure> {
    text.and_then(|t| t.parse::<usize>().ok())
        .map_or_else(|| c.fail(format!("{what} is not a count")), Ok)
}

/// Parses the file's bytes; errors carry their line.
pub fn parse(bytes: &[u8]) -> std::result::Result<Particles, Failure> {
    let mut c = Cursor {
        bytes,
        at: 0,
        line: 0,
        binary: false,
    };
    let version = c.line().unwrap_or("");
    if !version.starts_with("# vtk DataFile") {
        return c.fail("the first line must be '# vtk DataFile Version …'");
    }
    // The title may be empty: it is the second line whatever it holds.
    let title_end = bytes[c.at..]
        .iter()
        .position(|&b| b == b'\n')
        .map_or(bytes.len(), |p| c.at + p + 1);
    c.at = title_end;
    c.line += 1;
    match c.line() {
        Some(f) if f.eq_ignore_ascii_case("ascii") => c.binary = false,
        Some(f) if f.eq_ignore_ascii_case("binary") => c.binary = true,
        _ => return c.fail("the third line must be ASCII or BINARY"),
    }
    let dataset = c.line().unwrap_or("");
    let kind = dataset.strip_prefix("DATASET").map(str::trim);
    match kind {
        Some("POLYDATA") | Some("UNSTRUCTURED_GRID") => {}
        Some(other) => {
            return c.fail(format!(
                "holds {other}, not POLYDATA or UNSTRUCTURED_GRID points (image and structured grids are not particles)"
            ))
        }
        None => return c.fail("expected DATASET POLYDATA or DATASET UNSTRUCTURED_GRID"),
    }
    let mut positions: Vec<Vec3> = Vec::new();
    let mut attributes: Vec<Attribute> = Vec::new();
    let mut point_count: Option<usize> = None;
    let mut in_point_data = false;
    while let Some(line) = c.line() {
        let mut words = line.split_ascii_whitespace();
        let keyword = words.next().unwrap_or("").to_ascii_uppercase();
        match keyword.as_str() {
            "POINTS" => {
                let n = count(&c, words.next(), "the point count")?;
                let kind = words.next().unwrap_or("float").to_string();
                let values = c.values(
                    n.checked_mul(3)
                        .ok_or((c.line, "too many points".to_string()))?,
                    &kind,
                )?;
                positions = values
                    .chunks_exact(3)
                    .map(|v| Vec3::new(v[0], v[1], v[2]))
                    .collect();
                point_count = Some(n);
            }
            // 4.x cells: `CELLS n size` then `size` integers (VERTICES, LINES, … alike).
            "CELLS" | "VERTICES" | "LINES" | "POLYGONS" | "TRIANGLE_STRIPS" => {
                let first = count(&c, words.next(), "the cell count")?;
                let second = count(&c, words.next(), "the cell list size")?;
                // 5.1: `CELLS offsets connectivity`, then OFFSETS and CONNECTIVITY sections.
                let save = (c.at, c.line);
                match c.line() {
                    Some(next) if next.to_ascii_uppercase().starts_with("OFFSETS") => {
                        let kind = next
                            .split_ascii_whitespace()
                            .nth(1)
                            .unwrap_or("vtktypeint64")
                            .to_string();
                        c.values(first, &kind)?;
                        let conn = c.line().unwrap_or("");
                        if !conn.to_ascii_uppercase().starts_with("CONNECTIVITY") {
                            return c.fail("expected CONNECTIVITY after OFFSETS");
                        }
                        let kind = conn
                            .split_ascii_whitespace()
                            .nth(1)
                            .unwrap_or("vtktypeint64")
                            .to_string();
                        c.values(second, &kind)?;
                    }
                    _ => {
                        (c.at, c.line) = save;
                        c.values(second, "int")?;
                    }
                }
            }
            "CELL_TYPES" => {
                let n = count(&c, words.next(), "the cell type count")?;
                c.values(n, "int")?;
            }
            "POINT_DATA" => {
                let n = count(&c, words.next(), "the point data count")?;
                if Some(n) != point_count {
                    return c.fail(format!(
                        "POINT_DATA {n} for {} points",
                        point_count.unwrap_or(0)
                    ));
                }
                in_point_data = true;
            }
            // Cell data follows the point data; nothing after it is about points.
            "CELL_DATA" => break,
            "METADATA" => {
                // Its INFORMATION and NAME lines run to the next blank line.
                while c.at < c.bytes.len() {
                    let end = c.bytes[c.at..]
                        .iter()
                        .position(|&x| x == b'\n')
                        .map_or(c.bytes.len(), |p| c.at + p);
                    let blank = c.bytes[c.at..end].iter().all(u8::is_ascii_whitespace);
                    c.at = (end + 1).min(c.bytes.len());
                    c.line += 1;
                    if blank {
                        break;
                    }
                }
            }
            "SCALARS"
            | "VECTORS"
            | "NORMALS"
            | "COLOR_SCALARS"
            | "TENSORS"
            | "TEXTURE_COORDINATES"
                if in_point_data =>
            {
                let n = point_count.unwrap_or(0);
                let name = words
                    .next()
                    .ok_or((c.line, format!("{keyword} without a name")))?
                    .to_string();
                let (components, kind) = match keyword.as_str() {
                    "SCALARS" => {
                        let kind = words.next().unwrap_or("float").to_string();
                        let components = match words.next() {
                            Some(t) => count(&c, Some(t), "the component count")?,
                            None => 1,
                        };
                        // An optional LOOKUP_TABLE line.
                        let save = (c.at, c.line);
                        match c.line() {
                            Some(l) if l.to_ascii_uppercase().starts_with("LOOKUP_TABLE") => {}
                            _ => (c.at, c.line) = save,
                        }
                        (components, kind)
                    }
                    "COLOR_SCALARS" => {
                        let components = count(&c, words.next(), "the component count")?;
                        (
                            components,
                            if c.binary {
                                "unsigned_char".into()
                            } else {
                                "float".into()
                            },
                        )
                    }
                    "TENSORS" => (9, words.next().unwrap_or("float").to_string()),
                    "TEXTURE_COORDINATES" => {
                        let components = count(&c, words.next(), "the component count")?;
                        (components, words.next().unwrap_or("float").to_string())
                    }
                    _ => (3, words.next().unwrap_or("float").to_string()),
                };
                if components == 0 || components > 1024 {
                    return c.fail(format!(
                        "'{}' has {components} components",
                        crate::error::quoted(&name)
                    ));
                }
                let mut values = c.values(n * components, &kind)?;
                if keyword == "COLOR_SCALARS" && c.binary {
                    values.iter_mut().for_each(|v| *v /= 255.0);
                }
                attributes.push(Attribute {
                    name,
                    components,
                    values,
                });
            }
            "LOOKUP_TABLE" if in_point_data => {
                let n = count(&c, words.nth(1), "the lookup table size")?;
                c.values(n * 4, if c.binary { "unsigned_char" } else { "float" })?;
            }
            "FIELD" if in_point_data => {
                let arrays = count(&c, words.nth(1), "the field's array count")?;
                for _ in 0..arrays {
                    let line = c.line().ok_or((c.line, "truncated FIELD".to_string()))?;
                    let mut w = line.split_ascii_whitespace();
                    let name = w.next().unwrap_or("").to_string();
                    let components = count(&c, w.next(), "the component count")?;
                    let tuples = count(&c, w.next(), "the tuple count")?;
                    let kind = w.next().unwrap_or("float").to_string();
                    if components == 0 || components > 1024 {
                        return c.fail(format!(
                            "'{}' has {components} components",
                            crate::error::quoted(&name)
                        ));
                    }
                    let values = c.values(
                        tuples
                            .checked_mul(components)
                            .ok_or((c.line, "too many values".to_string()))?,
                        &kind,
                    )?;
                    if Some(tuples) != point_count {
                        // A field of another length is not per particle.
                        continue;
                    }
                    attributes.push(Attribute {
                        name,
                        components,
                        values,
                    });
                }
            }
            other => {
                return c.fail(format!("unexpected '{}'", crate::error::quoted(other)));
            }
        }
    }
    if point_count.is_none() {
        return c.fail("no POINTS section");
    }
    Ok(Particles {
        positions,
        attributes,
        default_radius_scale: 1.0,
    })
}
