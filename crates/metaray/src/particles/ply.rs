//! Stanford PLY particles, ASCII or binary, through `ply-rs-bw`: the `vertex` element's `x, y, z`
//! are the centers; every other scalar property is kept by name (`radius`, `scale`, `density`,
//! …); `red, green, blue` become the `color` attribute (8-bit values divided by 255).

use super::{bad_file, Attribute, Particles};
use crate::error::Result;
use glam::Vec3;
use ply_rs_bw::ply::{Property, PropertyAccess, PropertyAccessResult};
use std::path::Path;

fn number(p: &Property) -> Option<f32> {
    Some(match *p {
        Property::Char(v) => v as f32,
        Property::UChar(v) => v as f32,
        Property::Short(v) => v as f32,
        Property::UShort(v) => v as f32,
        Property::Int(v) => v as f32,
        Property::UInt(v) => v as f32,
        Property::Float(v) => v,
        Property::Double(v) => v as f32,
        _ => return None,
    })
}

/// Most scalar vertex properties read (x, y, z and 29 more).
const MAX_PROPERTIES: usize = 32;

thread_local! {
    /// Property names in the order the parser first hands them over, and whether each came as
    /// an 8-bit integer: the rows below store values by position in this list.
    static PROPERTY_NAMES: std::cell::RefCell<Vec<(String, bool)>> = const { std::cell::RefCell::new(Vec::new()) };
}

/// One vertex as a fixed row of numbers, so that a million vertices cost no map or string per
/// vertex (ply-rs-bw's `DefaultElement` takes 1.7 s for 1M here; this, a fraction of that).
#[derive(Clone)]
struct VertexRow {
    values: [f32; MAX_PROPERTIES],
    overflow: bool,
}

impl PropertyAccess for VertexRow {
    fn new() -> Self {
        VertexRow {
            values: [f32::NAN; MAX_PROPERTIES],
            overflow: false,
        }
    }

    fn set_property(&mut self, name: &str, property: Property) -> PropertyAccessResult {
        let Some(value) = number(&property) else {
            return PropertyAccessResult::Ignored;
        };
        let eight_bit = matches!(property, Property::UChar(_));
        let slot = PROPERTY_NAMES.with(|names| {
            let mut names = names.borrow_mut();
            match names.iter().position(|(n, _)| n == name) {
                Some(i) => Some(i),
                None if names.len() < MAX_PROPERTIES => {
                    names.push((name.to_string(), eight_bit));
                    Some(names.len() - 1)
                }
                None => None,
            }
        });
        match slot {
            Some(i) => {
                self.values[i] = value;
                PropertyAccessResult::Set
            }
            None => {
                self.overflow = true;
                PropertyAccessResult::Ignored
            }
        }
    }
}

/// Refuses element counts that the file cannot hold before the parser allocates for them: an
/// element takes at least one byte (ASCII: its line; binary: its scalars and list counts).
fn check_counts(path: &Path, header: &ply_rs_bw::ply::Header, file_bytes: u64) -> Result<()> {
    use ply_rs_bw::ply::{Encoding, PropertyType, ScalarType};
    let size = |t: &ScalarType| -> u64 {
        match t {
            ScalarType::Char | ScalarType::UChar => 1,
            ScalarType::Short | ScalarType::UShort => 2,
            ScalarType::Int | ScalarType::UInt | ScalarType::Float => 4,
            ScalarType::Double => 8,
        }
    };
    let ascii = header.encoding == Encoding::Ascii;
    let mut needed: u64 = 0;
    for (name, element) in &header.elements {
        let per_element: u64 = element
            .properties
            .values()
            .map(|p| match (&p.data_type, ascii) {
                (_, true) => 1,
                (PropertyType::Scalar(t), false) => size(t),
                (PropertyType::List(count, _), false) => size(count),
            })
            .sum::<u64>()
            .max(1);
        needed = (element.count as u64)
            .checked_mul(per_element)
            .and_then(|n| n.checked_add(needed))
            .ok_or_else(|| bad_file(path, format!("element '{name}': count too large")))?;
        if needed > file_bytes {
            return Err(bad_file(
                path,
                format!(
                    "the header declares {} '{name}' elements of at least {per_element} bytes, more than the file's {file_bytes} bytes",
                    element.count
                ),
            ));
        }
    }
    // Within the file, the vertices must also fit the budget once read and made into balls.
    if let Some(vertices) = header.elements.get("vertex") {
        super::input::check_declared_count(path, vertices.count as u64, "vertices")?;
    }
    Ok(())
}

/// The registration of PLY files.
pub const FORMAT: super::FormatSpec = super::FormatSpec {
    name: "ply",
    extensions: &["ply"],
    description: "PLY, ASCII or binary: `x,y,z`, any scalars, `red,green,blue`",
    read,
    frames: None,
};

/// Reads a PLY file's vertices as particles.
pub fn read(path: &Path) -> Result<Particles> {
    let bytes = super::read_bytes(path, super::input::PLY)?;
    // The header is text lines that ply-rs reads whole: it must end within its first MiB.
    let header_window = &bytes[..bytes.len().min(super::input::MAX_LINE_BYTES)];
    if !header_window.windows(10).any(|w| w == b"end_header") {
        return Err(bad_file(
            path,
            format!(
                "not a readable PLY file: no end_header in its first {} bytes",
                super::input::MAX_LINE_BYTES
            ),
        ));
    }
    let file_bytes = bytes.len() as u64;
    let mut reader = ply_rs_bw::parser::Reader::new(std::io::Cursor::new(&bytes[..]));
    PROPERTY_NAMES.with(|names| names.borrow_mut().clear());
    let unreadable =
        |e: ply_rs_bw::parser::ParseError| bad_file(path, format!("not a readable PLY file: {e}"));
    let parser = ply_rs_bw::parser::Parser::<VertexRow>::new();
    let header = parser.read_header(&mut reader).map_err(unreadable)?;
    check_counts(path, &header, file_bytes)?;
    let payload = parser
        .read_payload(&mut reader, &header)
        .map_err(unreadable)?;
    let ply = ply_rs_bw::ply::Ply { header, payload };
    let names = PROPERTY_NAMES.with(|names| std::mem::take(&mut *names.borrow_mut()));
    let vertices = ply
        .payload
        .get("vertex")
        .ok_or_else(|| bad_file(path, "no 'vertex' element"))?;
    let declared = ply
        .header
        .elements
        .get("vertex")
        .map_or(vertices.len(), |e| e.count);
    if declared != vertices.len() {
        return Err(bad_file(
            path,
            format!(
                "the header declares {declared} vertices but {} were read",
                vertices.len()
            ),
        ));
    }
    if vertices.iter().any(|v| v.overflow) {
        return Err(bad_file(
            path,
            format!("more than {MAX_PROPERTIES} scalar vertex properties"),
        ));
    }
    if vertices.is_empty() {
        return Ok(Particles {
            default_radius_scale: 1.0,
            ..Particles::default()
        });
    }
    let column = |name: &str| names.iter().position(|(n, _)| n == name);
    let (Some(x), Some(y), Some(z)) = (column("x"), column("y"), column("z")) else {
        return Err(bad_file(
            path,
            "the vertex element needs x, y and z properties",
        ));
    };
    let values = |c: usize| -> Vec<f32> { vertices.iter().map(|v| v.values[c]).collect() };
    let positions = vertices
        .iter()
        .map(|v| Vec3::new(v.values[x], v.values[y], v.values[z]))
        .collect();
    let mut attributes: Vec<Attribute> = names
        .iter()
        .enumerate()
        .filter(|(_, (n, _))| !matches!(n.as_str(), "x" | "y" | "z"))
        .map(|(c, (n, _))| Attribute::scalar(n.clone(), values(c)))
        .collect();
    if let (Some(r), Some(g), Some(b)) = (column("red"), column("green"), column("blue")) {
        let scale = if names[r].1 { 1.0 / 255.0 } else { 1.0 };
        let values = vertices
            .iter()
            .flat_map(|v| {
                [
                    v.values[r] * scale,
                    v.values[g] * scale,
                    v.values[b] * scale,
                ]
            })
            .collect();
        attributes.push(Attribute {
            name: "color".into(),
            components: 3,
            values,
        });
    }
    // PLY point clouds often call the radius `scale`.
    if column("radius").is_none() {
        if let Some(s) = column("scale") {
            attributes.push(Attribute::scalar("radius", values(s)));
        }
    }
    Ok(Particles {
        positions,
        attributes,
        default_radius_scale: 1.0,
    })
}
