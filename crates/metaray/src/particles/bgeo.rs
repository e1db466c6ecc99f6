//! partio's BGEO particle format, the `BGEOV` variant that SPlisHSPlasH (through partio) writes,
//! plain or gzip-compressed. A small reader of our own; no C++ dependency.
//!
//! Layout (all numbers big-endian):
//!
//! | field | type |
//! |---|---|
//! | magic `Bgeo` | 4 bytes |
//! | version tag `V` | 1 byte |
//! | version (5) | i32 |
//! | points, primitives, point groups, primitive groups | 4 × i32 |
//! | point, vertex, primitive and detail attribute counts | 4 × i32 |
//! | per point attribute: name length, name, components, type, defaults | u16, bytes, u16, i32, … |
//! | per point: x, y, z, w, then each attribute's components | f32 × 4, f32/i32 … |
//! | primitives, detail data, footer | (not read) |
//!
//! Attribute types: 0 float, 1 int, 2 string (an index into a table that follows the type), 5
//! vector (floats). Integer attributes are read as numbers; string attributes are skipped.

use super::{bad_file, read_bytes, Attribute, Particles};
use crate::error::Result;
use glam::Vec3;
use std::path::Path;

const MAGIC: &[u8; 4] = b"Bgeo";
const TYPE_FLOAT: i32 = 0;
const TYPE_INT: i32 = 1;
const TYPE_STRING: i32 = 2;
const TYPE_VECTOR: i32 = 5;

/// Decompressed bytes read first from a `.bgeo.gz`: enough for any header we accept.
const HEADER_PREFIX: u64 = 1 << 20;

/// The registration of BGEO files (`.bgeo` and `.bgeo.gz`: the `.gz` is dropped before the
/// extension is looked up).
pub const FORMAT: super::FormatSpec = super::FormatSpec {
    name: "bgeo",
    extensions: &["bgeo"],
    description: "partio BGEO (`BGEOV`, plain or gzip: `.bgeo.gz`), as SPlisHSPlasH writes it",
    read,
    frames: None,
};

/// Reads a BGEO file (gzip-compressed or not).
///
/// Compressed data is decompressed in two steps so that its size is bounded by what its header
/// announces: first a prefix holding the header, then at most the bytes that header accounts for.
pub fn read(path: &Path) -> Result<Particles> {
    let raw = read_bytes(path, super::input::BGEO)?;
    let bytes = if super::is_gzip(&raw) {
        let prefix = super::gunzip_prefix(path, &raw, HEADER_PREFIX)?;
        let announced = announced_size(&prefix).map_err(|reason| bad_file(path, reason))?;
        if let Ok(header) = parse_header(&prefix) {
            super::input::check_declared_count(path, header.points as u64, "points")?;
        }
        let limit = announced.min(super::decompression_cap());
        super::gunzip_bounded(
            path,
            &raw,
            limit,
            "more than its header's points and primitives can fill",
        )?
    } else {
        raw.to_vec()
    };
    parse(&bytes).map_err(|reason| bad_file(path, reason))
}

/// The most bytes a BGEO file with this header can hold: the header and attribute definitions,
/// the points, a particle-system primitive listing every point per primitive, the footer, and
/// 64 KiB for groups and details.
fn announced_size(bytes: &[u8]) -> Result<u64, String> {
    let header = parse_header(bytes)?;
    let points = header.points as u64;
    let per_point = header.per_point() as u64;
    let primitives = header.primitives as u64;
    Ok((header.length as u64)
        .saturating_add(points.saturating_mul(per_point))
        .saturating_add(primitives.saturating_mul(points.saturating_mul(4).saturating_add(8)))
        .saturating_add(2 + (64 << 10)))
}

/// A cursor over big-endian fields that names what it was reading when the data ran out.
struct Cursor<'a> {
    bytes: &'a [u8],
    at: usize,
}

impl Cursor<'_> {
    fn take(&mut self, n: usize, what: &str) -> Result<&[u8], String> {
        let end = self.at.checked_add(n).filter(|&e| e <= self.bytes.len());
        let Some(end) = end else {
            return Err(format!(
                "truncated: the file ends inside {what} (at byte {})",
                self.at
            ));
        };
        let slice = &self.bytes[self.at..end];
        self.at = end;
        Ok(slice)
    }
    fn i32(&mut self, what: &str) -> Result<i32, String> {
        let b = self.take(4, what)?;
        Ok(i32::from_be_bytes([b[0], b[1], b[2], b[3]]))
    }
    fn f32(&mut self, what: &str) -> Result<f32, String> {
        let b = self.take(4, what)?;
        Ok(f32::from_be_bytes([b[0], b[1], b[2], b[3]]))
    }
    fn u16(&mut self, what: &str) -> Result<u16, String> {
        let b = self.take(2, what)?;
        Ok(u16::from_be_bytes([b[0], b[1]]))
    }
    fn count(&mut self, what: &str) -> Result<usize, String> {
        let n = self.i32(what)?;
        usize::try_from(n).map_err(|_| format!("{what} is negative ({n})"))
    }
}

struct AttributeDefinition {
    name: String,
    components: usize,
    kind: i32,
}

/// What a BGEO header says, and where the point data starts.
struct Header {
    points: usize,
    primitives: usize,
    definitions: Vec<AttributeDefinition>,
    /// Bytes of the header and attribute definitions.
    length: usize,
}

impl Header {
    /// Bytes per point: its position and weight, then 4 per attribute component.
    fn per_point(&self) -> usize {
        16 + 4 * self.definitions.iter().map(|d| d.components).sum::<usize>()
    }
}

fn parse_header(bytes: &[u8]) -> Result<Header, String> {
    let mut c = Cursor { bytes, at: 0 };
    if c.take(4, "the magic number")? != MAGIC {
        return Err("not a BGEO file (no 'Bgeo' magic number)".into());
    }
    let tag = c.take(1, "the version tag")?[0];
    if tag != b'V' {
        return Err(format!(
            "unsupported BGEO variant '{}' (only BGEOV is read)",
            (tag as char).escape_default()
        ));
    }
    let version = c.i32("the version")?;
    if version != 5 {
        return Err(format!(
            "unsupported BGEO version {version} (only 5 is read)"
        ));
    }
    let points = c.count("the point count")?;
    let primitives = c.count("the primitive count")?;
    let _point_groups = c.count("the point group count")?;
    let _primitive_groups = c.count("the primitive group count")?;
    let point_attributes = c.count("the point attribute count")?;
    let _vertex_attributes = c.count("the vertex attribute count")?;
    let _primitive_attributes = c.count("the primitive attribute count")?;
    let _detail_attributes = c.count("the detail attribute count")?;
    let mut definitions = Vec::with_capacity(point_attributes.min(1024));
    for k in 0..point_attributes {
        let what = format!("point attribute {k}'s definition");
        let name_length = c.u16(&what)? as usize;
        let name_bytes = c.take(name_length, &what)?.to_vec();
        let name = String::from_utf8_lossy(&name_bytes).into_owned();
        // An error quotes a name briefly: a corrupt file's "name" can be 64 KiB of binary.
        let shown = || {
            let printable = name_bytes.iter().all(|b| b.is_ascii_graphic());
            if printable && name_bytes.len() <= 64 {
                format!("'{name}'")
            } else {
                let start = crate::input::quote_bytes(&name_bytes);
                format!("named {start} ({} bytes)", name_bytes.len())
            }
        };
        let components = c.u16(&what)? as usize;
        let kind = c.i32(&what)?;
        match kind {
            TYPE_FLOAT | TYPE_VECTOR | TYPE_INT => {
                c.take(4 * components, &what)?; // defaults
            }
            TYPE_STRING => {
                let strings = c.count(&what)?;
                for _ in 0..strings {
                    let length = c.u16(&what)? as usize;
                    c.take(length, &what)?;
                }
            }
            other => return Err(format!("attribute {} has unknown type {other}", shown())),
        }
        if components == 0 {
            return Err(format!("attribute {} has no components", shown()));
        }
        definitions.push(AttributeDefinition {
            name,
            components,
            kind,
        });
    }
    Ok(Header {
        points,
        primitives,
        definitions,
        length: c.at,
    })
}

fn parse(bytes: &[u8]) -> Result<Particles, String> {
    let header = parse_header(bytes)?;
    let per_point = header.per_point();
    let Header {
        points,
        primitives,
        definitions,
        length,
    } = header;
    let mut c = Cursor { bytes, at: length };
    // Each point takes 16 bytes and 4 per component: the count is checked against the bytes
    // left before anything is allocated for it.
    let left = bytes.len().saturating_sub(c.at);
    if points.checked_mul(per_point).is_none_or(|need| need > left) {
        return Err(format!(
            "truncated: the header announces {points} points of {per_point} bytes but only {left} bytes follow"
        ));
    }
    let mut positions = Vec::with_capacity(points);
    let mut values: Vec<Vec<f32>> = definitions
        .iter()
        .map(|d| Vec::with_capacity(points * d.components))
        .collect();
    for p in 0..points {
        let what = format!("point {p}");
        let (x, y, z) = (c.f32(&what)?, c.f32(&what)?, c.f32(&what)?);
        let _w = c.f32(&what)?;
        positions.push(Vec3::new(x, y, z));
        for (d, out) in definitions.iter().zip(values.iter_mut()) {
            for _ in 0..d.components {
                match d.kind {
                    TYPE_INT | TYPE_STRING => out.push(c.i32(&what)? as f32),
                    _ => out.push(c.f32(&what)?),
                }
            }
        }
    }
    check_tail(&mut c, points, primitives)?;
    let attributes = definitions
        .into_iter()
        .zip(values)
        .filter(|(d, _)| d.kind != TYPE_STRING)
        .map(|(d, values)| Attribute {
            name: d.name,
            components: d.components,
            values,
        })
        .collect();
    Ok(Particles {
        positions,
        attributes,
        default_radius_scale: 1.0,
    })
}

/// After the points: the particle-system primitives partio writes (type 0x8000, a count of at
/// most the points, the vertex indices), then the two-byte footer, then nothing. Bytes past
/// that are an error (a file with more data than its header accounts for is damaged); other
/// primitive types, which Houdini writes and metaray does not interpret, end the check.
fn check_tail(c: &mut Cursor, points: usize, primitives: usize) -> Result<(), String> {
    const PARTICLE_SYSTEM: i32 = 0x8000;
    for k in 0..primitives {
        if c.bytes.len() - c.at < 4 {
            break;
        }
        let what = format!("primitive {k}");
        let kind = c.i32(&what)?;
        if kind != PARTICLE_SYSTEM {
            return Ok(());
        }
        let count = c.count(&what)?;
        if count > points {
            return Err(format!(
                "primitive {k} lists {count} vertices of {points} points"
            ));
        }
        c.take(4 * count, &what)?;
    }
    let rest = &c.bytes[c.at..];
    if rest.is_empty() || rest == [0x00, 0xff] {
        Ok(())
    } else {
        Err(format!(
            "{} bytes of trailing data after the points and primitives",
            rest.len()
        ))
    }
}

/// Writes particles as BGEOV version 5 the way partio does (one particle-system primitive
/// listing every point, then the footer); float attributes with three components are written
/// as vectors. Used by the tests and to make the committed fixture.
pub fn write(particles: &Particles) -> Vec<u8> {
    let mut out = Vec::new();
    let i32be = |out: &mut Vec<u8>, v: i32| out.extend_from_slice(&v.to_be_bytes());
    out.extend_from_slice(MAGIC);
    out.push(b'V');
    let n = particles.positions.len() as i32;
    for v in [5, n, 1, 0, 0, particles.attributes.len() as i32, 0, 0, 0] {
        i32be(&mut out, v);
    }
    for a in &particles.attributes {
        out.extend_from_slice(&(a.name.len() as u16).to_be_bytes());
        out.extend_from_slice(a.name.as_bytes());
        out.extend_from_slice(&(a.components as u16).to_be_bytes());
        i32be(
            &mut out,
            if a.components == 3 {
                TYPE_VECTOR
            } else {
                TYPE_FLOAT
            },
        );
        for _ in 0..a.components {
            out.extend_from_slice(&0f32.to_be_bytes());
        }
    }
    for (i, p) in particles.positions.iter().enumerate() {
        for v in [p.x, p.y, p.z, 1.0] {
            out.extend_from_slice(&v.to_be_bytes());
        }
        for a in &particles.attributes {
            for v in &a.values[i * a.components..(i + 1) * a.components] {
                out.extend_from_slice(&v.to_be_bytes());
            }
        }
    }
    // The particle-system primitive (type 0x8000) with its vertex list, then the footer.
    i32be(&mut out, 0x8000);
    i32be(&mut out, n);
    for i in 0..n {
        i32be(&mut out, i);
    }
    out.extend_from_slice(&[0x00, 0xff]);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> Particles {
        Particles {
            positions: vec![Vec3::new(1.0, 2.0, 3.0), Vec3::new(-1.0, 0.5, 0.0)],
            attributes: vec![
                Attribute::scalar("pscale", vec![0.5, 0.75]),
                Attribute {
                    name: "v".into(),
                    components: 3,
                    values: vec![1.0, 0.0, 0.0, 0.0, 2.0, 0.0],
                },
            ],
            default_radius_scale: 1.0,
        }
    }

    /// An attribute whose name is 1 000 bytes of binary and whose type is unknown: the error
    /// quotes the name's start in hex and its length (it echoed the whole name, escaped).
    #[test]
    fn a_binary_attribute_name_is_quoted_briefly() {
        let name: String = (0..1000)
            .map(|i| char::from(b"\x01\x7f\x02"[i % 3]))
            .collect();
        let particles = Particles {
            attributes: vec![Attribute::scalar(&name, vec![0.5, 0.75])],
            ..sample()
        };
        let mut bytes = write(&particles);
        let at = bytes
            .windows(name.len())
            .position(|w| w == name.as_bytes())
            .unwrap();
        // After the name: its components (u16), then its type (i32), made unknown.
        let kind = at + name.len() + 2;
        bytes[kind..kind + 4].copy_from_slice(&77i32.to_be_bytes());
        let err = parse(&bytes).unwrap_err();
        assert!(err.contains("unknown type 77"), "{err}");
        assert!(
            err.contains("(1000 bytes)") && err.contains("01 7f 02"),
            "{err}"
        );
        assert!(err.len() < 120, "{} bytes: {err}", err.len());
    }

    #[test]
    fn round_trips_plain_and_every_truncation_is_an_error() {
        let bytes = write(&sample());
        assert_eq!(parse(&bytes).unwrap(), sample());
        // The reader stops after the points: any cut before their end must fail cleanly.
        let points_end = bytes.len() - (4 + 4 + 2 * 4 + 2);
        for cut in 0..points_end {
            let err = parse(&bytes[..cut]).expect_err("truncated data must fail");
            assert!(!err.is_empty());
        }
        let mut wrong = bytes.clone();
        wrong[0] = b'X';
        assert!(parse(&wrong).unwrap_err().contains("magic"));
        let mut huge = bytes.clone();
        huge[9..13].copy_from_slice(&i32::MAX.to_be_bytes());
        assert!(parse(&huge).unwrap_err().contains("bytes follow"));
        // Data past the footer, or a primitive listing more vertices than there are points.
        let mut trailing = bytes.clone();
        trailing.extend_from_slice(&[0u8; 100]);
        assert!(parse(&trailing).unwrap_err().contains("trailing data"));
        let mut listing = bytes.clone();
        let at = bytes.len() - (4 + 2 * 4 + 2);
        listing[at..at + 4].copy_from_slice(&7i32.to_be_bytes());
        assert!(parse(&listing).unwrap_err().contains("vertices"));
    }

    /// Regression: a 3 MB BGEO.gz decompressed to 3.2 GB of trailing zeros and rendered. Now
    /// decompression stops at what the header accounts for.
    #[test]
    fn a_gzip_bomb_stops_at_the_size_its_header_announces() {
        use std::io::Write;
        let mut bomb = write(&sample());
        bomb.resize(bomb.len() + (200 << 20), 0);
        let mut gz = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::best());
        gz.write_all(&bomb).unwrap();
        let gz = gz.finish().unwrap();
        assert!(gz.len() < 1 << 20, "{} bytes", gz.len());
        let dir = std::env::temp_dir().join(format!("metaray-bgeo-bomb-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("bomb.bgeo.gz");
        std::fs::write(&path, &gz).unwrap();
        let err = read(&path).unwrap_err().to_string();
        std::fs::remove_dir_all(&dir).unwrap();
        assert!(err.contains("decompresses to more than"), "{err}");
    }

    /// Regression: a small file announcing 1 M points of a 65 535-component attribute passed
    /// the 16-bytes-a-point check and aborted allocating 1 M × 65 535 floats.
    #[test]
    fn a_count_beyond_the_bytes_left_is_refused_before_allocating() {
        let wide = Particles {
            positions: vec![Vec3::ZERO],
            attributes: vec![Attribute {
                name: "w".into(),
                components: 65_535,
                values: vec![0.0; 65_535],
            }],
            default_radius_scale: 1.0,
        };
        let mut bytes = write(&wide);
        bytes[9..13].copy_from_slice(&1_000_000i32.to_be_bytes());
        bytes.resize(17_000_000, 0);
        let err = parse(&bytes).unwrap_err();
        assert!(
            err.contains("only") && err.contains("bytes follow"),
            "{err}"
        );
    }
}
