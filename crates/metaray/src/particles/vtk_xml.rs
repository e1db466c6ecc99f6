//! VTK XML files (`.vtu`, `.vtp`) as VTK 9, ParaView and pyevtk write them: points and point-data
//! arrays inline (`ascii`, `binary` = base64) or appended (`raw` or `base64`), uncompressed or
//! compressed by zlib, LZ4 or LZMA blocks, with `UInt32` or `UInt64` headers, over several pieces.
//!
//! vtkio cannot read raw appended data (it parses the binary tail as XML text), which is what
//! VTK's writers produce by default, so the XML part up to `<AppendedData` is tokenized here and
//! the rest read as bytes. Every size read from the file is checked against the bytes that are
//! there before anything is allocated, and decompression is bounded by the declared block sizes.

use super::{bad_file, Attribute, Particles};
use crate::error::Result;
use base64::Engine as _;
use glam::Vec3;
use std::collections::HashMap;
use std::io::Read as _;
use std::path::Path;

/// A start tag: its name, attributes, and whether it closes itself.
struct Tag {
    name: String,
    attributes: HashMap<String, String>,
    empty: bool,
}

/// One `<DataArray>`: where its values are and how they are stored.
struct ArrayRef {
    name: String,
    kind: String,
    components: usize,
    format: String,
    /// Inline text (ascii or base64).
    text: String,
    /// Offset into the appended data.
    offset: Option<usize>,
}

#[derive(Default)]
struct PieceRefs {
    points: usize,
    positions: Option<ArrayRef>,
    point_data: Vec<ArrayRef>,
}

/// The file-wide settings of `<VTKFile>`.
struct Layout {
    big_endian: bool,
    header_64: bool,
    compressor: Option<String>,
}

/// Reads a VTK XML file's points and point data.
pub fn read(path: &Path) -> Result<Particles> {
    let bytes = super::read_bytes(path, super::input::VTK_XML)?;
    parse_bytes(path, &bytes)
}

/// Parses a VTK XML file's bytes, read from `path`.
pub(crate) fn parse_bytes(path: &Path, bytes: &[u8]) -> Result<Particles> {
    parse(bytes).map_err(|reason| bad_file(path, format!("not a readable VTK XML file: {reason}")))
}

fn find(haystack: &[u8], needle: &[u8]) -> Option<usize> {
    haystack.windows(needle.len()).position(|w| w == needle)
}

/// Parses the file's bytes.
pub fn parse(bytes: &[u8]) -> std::result::Result<Particles, String> {
    // The XML text ends where the appended data starts (its bytes are not text).
    let appended_at = find(bytes, b"<AppendedData");
    let text_end = appended_at.unwrap_or(bytes.len());
    let text = std::str::from_utf8(&bytes[..text_end])
        .map_err(|e| format!("the XML part is not UTF-8 ({e})"))?;
    let mut layout = None;
    let mut pieces: Vec<PieceRefs> = Vec::new();
    let mut section = String::new();
    let mut array: Option<ArrayRef> = None;
    let mut depth_in_array = 0usize;
    let mut rest = text;
    while let Some(open) = rest.find('<') {
        let content = &rest[..open];
        if let Some(a) = array.as_mut() {
            if depth_in_array == 0 {
                a.text.push_str(content);
            }
        }
        rest = &rest[open..];
        if rest.starts_with("<!--") {
            let end = rest.find("-->").ok_or("an unclosed comment")?;
            rest = &rest[end + 3..];
            continue;
        }
        if rest.starts_with("<?") {
            let end = rest.find("?>").ok_or("an unclosed declaration")?;
            rest = &rest[end + 2..];
            continue;
        }
        let close = rest.find('>').ok_or("an unclosed tag")?;
        let tag_text = &rest[1..close];
        rest = &rest[close + 1..];
        if let Some(name) = tag_text.strip_prefix('/') {
            let name = name.trim();
            if array.is_some() {
                if name == "DataArray" && depth_in_array == 0 {
                    let done = array.take().expect("inside an array");
                    let piece = pieces.last_mut().ok_or("a DataArray outside a Piece")?;
                    match section.as_str() {
                        "Points" if piece.positions.is_none() => piece.positions = Some(done),
                        "PointData" => piece.point_data.push(done),
                        _ => {}
                    }
                } else {
                    depth_in_array = depth_in_array.saturating_sub(1);
                }
            } else if name == section {
                section.clear();
            }
            continue;
        }
        let tag = parse_tag(tag_text)?;
        if array.is_some() {
            if !tag.empty {
                depth_in_array += 1;
            }
            continue;
        }
        let attribute = |key: &str| tag.attributes.get(key).cloned();
        match tag.name.as_str() {
            "VTKFile" => {
                let kind = attribute("type").unwrap_or_default();
                if kind != "UnstructuredGrid" && kind != "PolyData" {
                    return Err(format!(
                        "holds {kind:?}, not PolyData or UnstructuredGrid points (image and structured grids are not particles)"
                    ));
                }
                layout = Some(Layout {
                    big_endian: attribute("byte_order").as_deref() == Some("BigEndian"),
                    header_64: attribute("header_type").as_deref() == Some("UInt64"),
                    compressor: attribute("compressor"),
                });
            }
            "Piece" => {
                let points = attribute("NumberOfPoints")
                    .ok_or("a Piece without NumberOfPoints")?
                    .trim()
                    .parse::<usize>()
                    .map_err(|_| "NumberOfPoints is not a count".to_string())?;
                pieces.push(PieceRefs {
                    points,
                    ..PieceRefs::default()
                });
            }
            "Points" | "PointData" | "CellData" | "Cells" | "Verts" | "Lines" | "Strips"
            | "Polys" | "FieldData"
                if !tag.empty =>
            {
                section = tag.name.clone();
            }
            "DataArray" => {
                let reference = ArrayRef {
                    name: attribute("Name").unwrap_or_default(),
                    kind: attribute("type").ok_or("a DataArray without a type")?,
                    components: attribute("NumberOfComponents")
                        .map_or(Ok(1), |c| c.trim().parse::<usize>())
                        .map_err(|_| "NumberOfComponents is not a count".to_string())?,
                    format: attribute("format").unwrap_or_else(|| "ascii".into()),
                    text: String::new(),
                    offset: match attribute("offset") {
                        Some(o) => Some(
                            o.trim()
                                .parse::<usize>()
                                .map_err(|_| "a DataArray offset is not a number".to_string())?,
                        ),
                        None => None,
                    },
                };
                if reference.components == 0 || reference.components > 1024 {
                    return Err(format!(
                        "array '{}' has {} components",
                        reference.name, reference.components
                    ));
                }
                if tag.empty {
                    let piece = pieces.last_mut().ok_or("a DataArray outside a Piece")?;
                    match section.as_str() {
                        "Points" if piece.positions.is_none() => piece.positions = Some(reference),
                        "PointData" => piece.point_data.push(reference),
                        _ => {}
                    }
                } else {
                    array = Some(reference);
                    depth_in_array = 0;
                }
            }
            _ => {}
        }
    }
    let layout = layout.ok_or("no <VTKFile> element")?;
    if pieces.is_empty() {
        return Err("no Piece".into());
    }
    // Appended data: after the start tag, an underscore, then the arrays at their offsets.
    let appended = match appended_at {
        Some(at) => {
            let tag_end = at + find(&bytes[at..], b">").ok_or("an unclosed AppendedData tag")?;
            let tag = parse_tag(
                std::str::from_utf8(&bytes[at + 1..tag_end])
                    .map_err(|_| "the AppendedData tag is not text")?,
            )?;
            let start = tag_end
                + 1
                + find(&bytes[tag_end + 1..], b"_").ok_or("AppendedData without its '_' marker")?
                + 1;
            let encoding = tag
                .attributes
                .get("encoding")
                .cloned()
                .unwrap_or_else(|| "raw".into());
            Some((encoding, &bytes[start..]))
        }
        None => None,
    };
    // The pieces' declared points against the budget before any array is decoded or
    // decompressed (a bomb's arrays can each fit the budget while its points do not).
    let declared = pieces
        .iter()
        .fold(0u64, |sum, piece| sum.saturating_add(piece.points as u64));
    if let Some(reason) = super::input::over_declared_count(declared, "points in its pieces") {
        return Err(reason);
    }
    let mut positions = Vec::new();
    let mut attributes: Vec<Attribute> = Vec::new();
    for (k, piece) in pieces.iter().enumerate() {
        let points = piece.points;
        let Some(p) = &piece.positions else {
            if points == 0 {
                continue;
            }
            return Err(format!("piece {k} has no Points array"));
        };
        let values = array_values(
            p,
            points,
            &layout,
            appended.as_ref().map(|(e, d)| (e.as_str(), *d)),
        )?;
        if p.components != 3 {
            return Err(format!(
                "piece {k}: points have {} components, not 3",
                p.components
            ));
        }
        positions.extend(values.chunks_exact(3).map(|c| Vec3::new(c[0], c[1], c[2])));
        for a in &piece.point_data {
            let values = array_values(
                a,
                points,
                &layout,
                appended.as_ref().map(|(e, d)| (e.as_str(), *d)),
            )?;
            match attributes.iter_mut().find(|b| b.name == a.name) {
                Some(b) if b.components == a.components => b.values.extend(values),
                Some(_) => {
                    return Err(format!(
                        "array '{}' has different component counts in different pieces",
                        a.name
                    ))
                }
                None if k == 0 => attributes.push(Attribute {
                    name: a.name.clone(),
                    components: a.components,
                    values,
                }),
                None => return Err(format!("array '{}' is missing from piece 0", a.name)),
            }
        }
    }
    // An array that some piece lacks would misalign the particles' values: refused.
    if let Some(a) = attributes
        .iter()
        .find(|a| a.values.len() != positions.len() * a.components)
    {
        return Err(format!("array '{}' is missing from some pieces", a.name));
    }
    Ok(Particles {
        positions,
        attributes,
        default_radius_scale: 1.0,
    })
}

/// Parses `Name key="value" …` (the text between `<` and `>`).
fn parse_tag(text: &str) -> std::result::Result<Tag, String> {
    let (text, empty) = match text.trim_end().strip_suffix('/') {
        Some(t) => (t, true),
        None => (text, false),
    };
    let text = text.trim();
    let name_end = text.find(char::is_whitespace).unwrap_or(text.len());
    let name = text[..name_end].to_string();
    let mut attributes = HashMap::new();
    let mut rest = text[name_end..].trim_start();
    while !rest.is_empty() {
        let eq = rest
            .find('=')
            .ok_or_else(|| format!("a malformed attribute in <{name}>"))?;
        let key = rest[..eq].trim().to_string();
        let after = rest[eq + 1..].trim_start();
        let quote = after
            .chars()
            .next()
            .filter(|c| *c == '"' || *c == '\'')
            .ok_or_else(|| format!("an unquoted attribute in <{name}>"))?;
        let end = after[1..]
            .find(quote)
            .ok_or_else(|| format!("an unclosed attribute in <{name}>"))?;
        attributes.insert(key, after[1..1 + end].to_string());
        rest = after[end + 2..].trim_start();
    }
    Ok(Tag {
        name,
        attributes,
        empty,
    })
}

/// Bytes per value of a VTK type name.
fn type_size(kind: &str) -> std::result::Result<usize, String> {
    Ok(match kind {
        "Int8" | "UInt8" | "Char" => 1,
        "Int16" | "UInt16" => 2,
        "Int32" | "UInt32" | "Float32" => 4,
        "Int64" | "UInt64" | "Float64" => 8,
        other => return Err(format!("unknown DataArray type {other}")),
    })
}

/// The values of an array of `points` tuples, as f32.
fn array_values(
    a: &ArrayRef,
    points: usize,
    layout: &Layout,
    appended: Option<(&str, &[u8])>,
) -> std::result::Result<Vec<f32>, String> {
    let count = points
        .checked_mul(a.components)
        .ok_or_else(|| format!("array '{}' is too large", a.name))?;
    let size = type_size(&a.kind)?;
    let values = match a.format.as_str() {
        "ascii" => {
            let values: Vec<f32> = a
                .text
                .split_ascii_whitespace()
                .map(|t| t.parse::<f64>().map(|v| v as f32))
                .collect::<std::result::Result<_, _>>()
                .map_err(|_| format!("array '{}' holds a value that is not a number", a.name))?;
            values
        }
        "binary" => {
            let text: String = a.text.split_ascii_whitespace().collect();
            let raw = decode_base64_block(text.as_bytes(), layout, count * size)
                .map_err(|e| format!("array '{}': {e}", a.name))?;
            convert(&raw, &a.kind, layout.big_endian)?
        }
        "appended" => {
            let (encoding, data) = appended.ok_or_else(|| {
                format!(
                    "array '{}' is appended but there is no AppendedData",
                    a.name
                )
            })?;
            let offset = a
                .offset
                .ok_or_else(|| format!("appended array '{}' has no offset", a.name))?;
            let data = data
                .get(offset..)
                .ok_or_else(|| format!("array '{}' starts past the end of the file", a.name))?;
            let raw = match encoding {
                "raw" => read_block(data, layout, count * size),
                "base64" => decode_base64_block(data, layout, count * size),
                other => Err(format!("unknown AppendedData encoding {other}")),
            }
            .map_err(|e| format!("array '{}': {e}", a.name))?;
            convert(&raw, &a.kind, layout.big_endian)?
        }
        other => return Err(format!("array '{}' has unknown format {other}", a.name)),
    };
    if values.len() != count {
        return Err(format!(
            "array '{}' holds {} values where {points} points of {} components need {count}",
            a.name,
            values.len(),
            a.components
        ));
    }
    Ok(values)
}

/// Reads a header integer (UInt32 or UInt64) at `at`.
fn header_int(bytes: &[u8], at: usize, layout: &Layout) -> std::result::Result<usize, String> {
    let width = if layout.header_64 { 8 } else { 4 };
    let b = bytes
        .get(at..at + width)
        .ok_or("truncated: the data ends inside a block header")?;
    let v = match (layout.header_64, layout.big_endian) {
        (true, false) => u64::from_le_bytes(b.try_into().expect("8 bytes")),
        (true, true) => u64::from_be_bytes(b.try_into().expect("8 bytes")),
        (false, false) => u32::from_le_bytes(b.try_into().expect("4 bytes")) as u64,
        (false, true) => u32::from_be_bytes(b.try_into().expect("4 bytes")) as u64,
    };
    usize::try_from(v).map_err(|_| "a block size beyond this machine's".to_string())
}

/// A raw block: a header and the data, uncompressed or in compressed blocks. `expected` is the
/// byte count the array's declared shape needs: no more is decompressed.
fn read_block(
    data: &[u8],
    layout: &Layout,
    expected: usize,
) -> std::result::Result<Vec<u8>, String> {
    let width = if layout.header_64 { 8 } else { 4 };
    let Some(compressor) = &layout.compressor else {
        let n = header_int(data, 0, layout)?;
        if n != expected {
            return Err(format!("holds {n} bytes where its shape needs {expected}"));
        }
        return data
            .get(width..width + n)
            .map(<[u8]>::to_vec)
            .ok_or_else(|| {
                format!(
                    "truncated: {n} bytes announced, {} there",
                    data.len().saturating_sub(width)
                )
            });
    };
    let (blocks, sizes_at) = compressed_header(data, layout, expected, data.len())?;
    let mut at = sizes_at + width * blocks.len();
    let mut out = Vec::new();
    for (compressed, uncompressed) in blocks {
        let block = data
            .get(at..at + compressed)
            .ok_or("truncated: a compressed block runs past the end of the file")?;
        decompress(compressor, block, uncompressed, &mut out)?;
        at += compressed;
    }
    Ok(out)
}

/// The block list of a compressed array: (compressed, uncompressed) sizes, checked against the
/// declared shape, and where the compressed sizes start.
fn compressed_header(
    data: &[u8],
    layout: &Layout,
    expected: usize,
    available: usize,
) -> std::result::Result<(Vec<(usize, usize)>, usize), String> {
    let width = if layout.header_64 { 8 } else { 4 };
    let count = header_int(data, 0, layout)?;
    let block_size = header_int(data, width, layout)?;
    let last_size = header_int(data, 2 * width, layout)?;
    let total = match count {
        0 => 0,
        n => (n - 1)
            .checked_mul(block_size)
            .and_then(|t| {
                t.checked_add(if last_size == 0 {
                    block_size
                } else {
                    last_size
                })
            })
            .ok_or("absurd block sizes")?,
    };
    if total != expected {
        return Err(format!(
            "holds {total} bytes where its shape needs {expected}"
        ));
    }
    let budget = super::input::memory_budget();
    if expected as u64 > budget {
        return Err(format!(
            "announces {expected} bytes of data, more than the memory budget of {budget} bytes (--memory-budget MIB raises it)"
        ));
    }
    // No compressor VTK offers packs more than about 1 000 bytes into one (zlib's limit is
    // 1 032): a header that claims more is a bomb or a lie, refused before decompressing.
    if expected / 1100 > available {
        return Err(format!(
            "announces {expected} bytes from at most {available} compressed: not a real compression ratio"
        ));
    }
    if count > data.len() / width {
        return Err("truncated: more blocks announced than the file holds".into());
    }
    let mut blocks = Vec::with_capacity(count);
    for b in 0..count {
        let compressed = header_int(data, (3 + b) * width, layout)?;
        let uncompressed = if b + 1 == count && last_size != 0 {
            last_size
        } else {
            block_size
        };
        blocks.push((compressed, uncompressed));
    }
    Ok((blocks, 3 * width))
}

/// A writer that refuses to grow past `limit` bytes (a decompression bomb stops there).
struct LimitedWriter {
    out: Vec<u8>,
    limit: usize,
}

impl std::io::Write for LimitedWriter {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        if self.out.len() + buf.len() > self.limit {
            return Err(std::io::Error::other(
                "more data than the block header declares",
            ));
        }
        self.out.extend_from_slice(buf);
        Ok(buf.len())
    }

    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

/// Decompresses one block of exactly `size` bytes onto `out`.
fn decompress(
    compressor: &str,
    block: &[u8],
    size: usize,
    out: &mut Vec<u8>,
) -> std::result::Result<(), String> {
    let start = out.len();
    match compressor {
        "vtkZLibDataCompressor" => {
            flate2::read::ZlibDecoder::new(block)
                .take(size as u64 + 1)
                .read_to_end(out)
                .map_err(|e| format!("zlib data is corrupt: {e}"))?;
        }
        "vtkLZ4DataCompressor" => {
            let data = lz4_flex::block::decompress(block, size)
                .map_err(|e| format!("LZ4 data is corrupt: {e}"))?;
            out.extend_from_slice(&data);
        }
        "vtkLZMADataCompressor" => {
            let mut limited = LimitedWriter {
                out: Vec::new(),
                limit: size,
            };
            lzma_rs::xz_decompress(&mut std::io::BufReader::new(block), &mut limited)
                .map_err(|e| format!("LZMA data is corrupt or larger than declared: {e:?}"))?;
            out.extend_from_slice(&limited.out);
        }
        other => return Err(format!("unknown compressor {other}")),
    }
    if out.len() - start != size {
        return Err(format!(
            "a compressed block holds {} bytes where its header says {size}",
            out.len() - start
        ));
    }
    Ok(())
}

/// Base64 as VTK writes it: uncompressed, the header and data encoded together; compressed, the
/// header encoded alone, then the blocks. Stops at the end of this array's characters.
fn decode_base64_block(
    text: &[u8],
    layout: &Layout,
    expected: usize,
) -> std::result::Result<Vec<u8>, String> {
    let engine = &base64::engine::general_purpose::STANDARD;
    let width = if layout.header_64 { 8 } else { 4 };
    let chars = |bytes: usize| bytes.div_ceil(3) * 4;
    let decode = |from: usize, bytes: usize| -> std::result::Result<Vec<u8>, String> {
        let part = text
            .get(from..from + chars(bytes))
            .ok_or("truncated: the base64 data ends early")?;
        engine
            .decode(part)
            .map_err(|e| format!("bad base64 data ({e})"))
    };
    let Some(compressor) = &layout.compressor else {
        let head = decode(0, width)?;
        let n = header_int(&head, 0, layout)?;
        if n != expected {
            return Err(format!("holds {n} bytes where its shape needs {expected}"));
        }
        let all = decode(0, width + n)?;
        return all
            .get(width..width + n)
            .map(<[u8]>::to_vec)
            .ok_or_else(|| "truncated base64 data".to_string());
    };
    // The three-integer start of the header tells how long the whole header is.
    let first = decode(0, 3 * width)?;
    let count = header_int(&first, 0, layout)?;
    if count > text.len() / width {
        return Err("truncated: more blocks announced than the file holds".into());
    }
    let header = decode(0, (3 + count) * width)?;
    let (blocks, _) = compressed_header(&header, layout, expected, text.len() / 4 * 3)?;
    let compressed_total: usize = blocks.iter().map(|b| b.0).sum();
    let body = decode(chars((3 + count) * width), compressed_total)?;
    let mut out = Vec::new();
    let mut at = 0;
    for (compressed, uncompressed) in blocks {
        let block = body
            .get(at..at + compressed)
            .ok_or("truncated: a compressed block runs past its data")?;
        decompress(compressor, block, uncompressed, &mut out)?;
        at += compressed;
    }
    Ok(out)
}

/// Raw values of VTK type `kind` to f32.
fn convert(raw: &[u8], kind: &str, big_endian: bool) -> std::result::Result<Vec<f32>, String> {
    let size = type_size(kind)?;
    macro_rules! each {
        ($t:ty) => {
            raw.chunks_exact(size)
                .map(|c| {
                    let b = c.try_into().expect("chunk of the type's size");
                    (if big_endian {
                        <$t>::from_be_bytes(b)
                    } else {
                        <$t>::from_le_bytes(b)
                    }) as f32
                })
                .collect()
        };
    }
    Ok(match kind {
        "Int8" | "Char" => raw.iter().map(|&b| b as i8 as f32).collect(),
        "UInt8" => raw.iter().map(|&b| b as f32).collect(),
        "Int16" => each!(i16),
        "UInt16" => each!(u16),
        "Int32" => each!(i32),
        "UInt32" => each!(u32),
        "Int64" => each!(i64),
        "UInt64" => each!(u64),
        "Float32" => each!(f32),
        "Float64" => each!(f64),
        other => return Err(format!("unknown DataArray type {other}")),
    })
}

/// Writes particles as VTK 9 writes an UnstructuredGrid of vertices: appended data, `raw` or
/// `base64` encoded, optionally zlib-compressed in blocks of `block` bytes, UInt64 headers,
/// little-endian, Float32 points and point data (for fixtures and tests).
pub fn write(particles: &Particles, encoding: &str, zlib_block: Option<usize>) -> Vec<u8> {
    use std::io::Write as _;
    let n = particles.positions.len();
    let mut arrays: Vec<(String, usize, Vec<f32>)> = vec![(
        "Points".into(),
        3,
        particles
            .positions
            .iter()
            .flat_map(|p| p.to_array())
            .collect(),
    )];
    for a in &particles.attributes {
        arrays.push((a.name.clone(), a.components, a.values.clone()));
    }
    let mut appended: Vec<u8> = Vec::new();
    let mut offsets = Vec::new();
    for (_, _, values) in &arrays {
        offsets.push(appended.len());
        let data: Vec<u8> = values.iter().flat_map(|v| v.to_le_bytes()).collect();
        let mut header: Vec<u8> = Vec::new();
        let mut body: Vec<u8> = Vec::new();
        match zlib_block {
            None => {
                header.extend((data.len() as u64).to_le_bytes());
                body.extend(&data);
            }
            Some(block) => {
                let chunks: Vec<&[u8]> = data.chunks(block).collect();
                let last = chunks
                    .last()
                    .map_or(0, |c| if c.len() == block { 0 } else { c.len() });
                header.extend((chunks.len() as u64).to_le_bytes());
                header.extend((block as u64).to_le_bytes());
                header.extend((last as u64).to_le_bytes());
                let compressed: Vec<Vec<u8>> = chunks
                    .iter()
                    .map(|c| {
                        let mut e = flate2::write::ZlibEncoder::new(
                            Vec::new(),
                            flate2::Compression::default(),
                        );
                        e.write_all(c).expect("in memory");
                        e.finish().expect("in memory")
                    })
                    .collect();
                for c in &compressed {
                    header.extend((c.len() as u64).to_le_bytes());
                }
                for c in compressed {
                    body.extend(c);
                }
            }
        }
        let engine = &base64::engine::general_purpose::STANDARD;
        match (encoding, zlib_block) {
            ("base64", None) => {
                let mut all = header;
                all.extend(body);
                appended.extend(engine.encode(all).into_bytes());
            }
            ("base64", Some(_)) => {
                appended.extend(engine.encode(header).into_bytes());
                appended.extend(engine.encode(body).into_bytes());
            }
            _ => {
                appended.extend(header);
                appended.extend(body);
            }
        }
    }
    let compressor = if zlib_block.is_some() {
        " compressor=\"vtkZLibDataCompressor\""
    } else {
        ""
    };
    let mut xml = format!(
        "<?xml version=\"1.0\"?>\n<VTKFile type=\"UnstructuredGrid\" version=\"1.0\" byte_order=\"LittleEndian\" header_type=\"UInt64\"{compressor}>\n  <UnstructuredGrid>\n    <Piece NumberOfPoints=\"{n}\" NumberOfCells=\"0\">\n      <PointData>\n"
    );
    for (k, (name, components, _)) in arrays.iter().enumerate().skip(1) {
        xml += &format!(
            "        <DataArray type=\"Float32\" Name=\"{name}\" NumberOfComponents=\"{components}\" format=\"appended\" offset=\"{}\"/>\n",
            offsets[k]
        );
    }
    xml += &format!(
        "      </PointData>\n      <Points>\n        <DataArray type=\"Float32\" Name=\"Points\" NumberOfComponents=\"3\" format=\"appended\" offset=\"{}\"/>\n      </Points>\n      <Cells>\n        <DataArray type=\"Int64\" Name=\"connectivity\" format=\"ascii\"></DataArray>\n      </Cells>\n    </Piece>\n  </UnstructuredGrid>\n  <AppendedData encoding=\"{encoding}\">\n   _",
        offsets[0]
    );
    let mut out = xml.into_bytes();
    out.extend(appended);
    out.extend(b"\n  </AppendedData>\n</VTKFile>\n");
    out
}

#[cfg(test)]
mod tests;
