//! Stanford PLY particles, ASCII or binary, through `ply-rs-bw`: the `vertex` element's `x, y, z`
//! are the centers; every other scalar property is kept by name (`radius`, `scale`, `density`,
//! …); `red, green, blue` become the `color` attribute (8-bit values divided by 255).

use super::{bad_file, Attribute, Particles};
use crate::error::{Error, Result};
use glam::Vec3;
use ply_rs_bw::ply::{DefaultElement, Property};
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

/// Reads a PLY file's vertices as particles.
pub fn read(path: &Path) -> Result<Particles> {
    let file = std::fs::File::open(path).map_err(|source| Error::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let mut reader = std::io::BufReader::new(file);
    let ply = ply_rs_bw::parser::Parser::<DefaultElement>::new()
        .read_ply(&mut reader)
        .map_err(|e| bad_file(path, format!("not a readable PLY file: {e}")))?;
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
    let Some(first) = vertices.first() else {
        return Ok(Particles {
            default_radius_scale: 1.0,
            ..Particles::default()
        });
    };
    // Scalar properties in the file's order; lists (faces, …) are not particle data.
    let names: Vec<String> = first
        .iter()
        .filter(|(_, p)| number(p).is_some())
        .map(|(n, _)| n.clone())
        .collect();
    let mut columns: Vec<Vec<f32>> = vec![Vec::with_capacity(vertices.len()); names.len()];
    for (i, vertex) in vertices.iter().enumerate() {
        for (name, column) in names.iter().zip(columns.iter_mut()) {
            let value = vertex
                .get(name)
                .and_then(number)
                .ok_or_else(|| bad_file(path, format!("vertex {i} has no number '{name}'")))?;
            column.push(value);
        }
    }
    let column = |name: &str| names.iter().position(|n| n == name);
    let (Some(x), Some(y), Some(z)) = (column("x"), column("y"), column("z")) else {
        return Err(bad_file(
            path,
            "the vertex element needs x, y and z properties",
        ));
    };
    let positions = (0..vertices.len())
        .map(|i| Vec3::new(columns[x][i], columns[y][i], columns[z][i]))
        .collect();
    let mut attributes: Vec<Attribute> = names
        .iter()
        .zip(&columns)
        .filter(|(n, _)| !matches!(n.as_str(), "x" | "y" | "z"))
        .map(|(n, c)| Attribute::scalar(n.clone(), c.clone()))
        .collect();
    if let (Some(r), Some(g), Some(b)) = (column("red"), column("green"), column("blue")) {
        let eight_bit = matches!(first.get("red"), Some(Property::UChar(_)));
        let scale = if eight_bit { 1.0 / 255.0 } else { 1.0 };
        let values = (0..vertices.len())
            .flat_map(|i| {
                [
                    columns[r][i] * scale,
                    columns[g][i] * scale,
                    columns[b][i] * scale,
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
    if !names.iter().any(|n| n == "radius") {
        if let Some(s) = column("scale") {
            attributes.push(Attribute::scalar("radius", columns[s].clone()));
        }
    }
    Ok(Particles {
        positions,
        attributes,
        default_radius_scale: 1.0,
    })
}
