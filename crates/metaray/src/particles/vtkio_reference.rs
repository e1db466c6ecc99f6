//! VTK particles through `vtkio`: legacy `.vtk` and XML `.vtp` / `.vtu`, PolyData or
//! UnstructuredGrid (as SPlisHSPlasH, DualSPHysics and PySPH write them). The points are the
//! centers; every point-data array (scalars, vectors, field arrays) is kept by name.

use super::{bad_file, Attribute, Particles};
use crate::error::Result;
use glam::Vec3;
use std::path::Path;
use vtkio::model::{Attribute as VtkAttribute, DataSet, IOBuffer, Piece};

/// Reads a VTK file's points and point data.
pub fn read(path: &Path) -> Result<Particles> {
    // vtkio indexes into some malformed XML without checking (an empty ASCII array panics).
    let imported = super::without_panics(
        path,
        "not a readable VTK file: malformed XML data array",
        || vtkio::Vtk::import(path),
    )?;
    let vtk = imported.map_err(|e| bad_file(path, format!("not a readable VTK file: {e}")))?;
    let mut pieces: Vec<(IOBuffer, Vec<VtkAttribute>)> = Vec::new();
    let load = |what: &str| bad_file(path, format!("cannot load a {what} piece"));
    match vtk.data {
        DataSet::PolyData { pieces: ps, .. } => {
            for p in ps {
                let piece = match p {
                    Piece::Inline(b) => *b,
                    other => other.into_loaded_piece_data(Some(path)).map_err(|_| load("PolyData"))?,
                };
                pieces.push((piece.points, piece.data.point));
            }
        }
        DataSet::UnstructuredGrid { pieces: ps, .. } => {
            for p in ps {
                let piece = match p {
                    Piece::Inline(b) => *b,
                    other => other
                        .into_loaded_piece_data(Some(path))
                        .map_err(|_| load("UnstructuredGrid"))?,
                };
                pieces.push((piece.points, piece.data.point));
            }
        }
        _ => {
            return Err(bad_file(
                path,
                "holds no PolyData or UnstructuredGrid points (image and structured grids are not particles)",
            ))
        }
    }
    // vtkio drops a legacy file's whole POINT_DATA section when it is malformed or truncated
    // (measured with vtkio 0.6.3): a file that has one but yields no arrays is refused rather
    // than rendered without its data.
    let legacy = path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("vtk"));
    if legacy && pieces.iter().all(|(_, data)| data.is_empty()) {
        let bytes = super::read_bytes(path, super::input::LEGACY_VTK)?;
        if bytes.windows(10).any(|w| w == b"POINT_DATA") {
            return Err(bad_file(
                path,
                "its POINT_DATA section could not be read (truncated, or counts that do not match POINTS)",
            ));
        }
    }
    let mut particles = Particles {
        default_radius_scale: 1.0,
        ..Particles::default()
    };
    for (k, (points, point_data)) in pieces.into_iter().enumerate() {
        let coordinates: Vec<f32> = points.cast_into().ok_or_else(|| {
            bad_file(
                path,
                format!("piece {k}: point coordinates are not numbers"),
            )
        })?;
        if coordinates.len() % 3 != 0 {
            return Err(bad_file(
                path,
                format!(
                    "piece {k}: {} coordinates are not a multiple of 3",
                    coordinates.len()
                ),
            ));
        }
        let count = coordinates.len() / 3;
        let offset = particles.positions.len();
        particles.positions.extend(
            coordinates
                .chunks_exact(3)
                .map(|c| Vec3::new(c[0], c[1], c[2])),
        );
        let mut arrays: Vec<(String, usize, IOBuffer)> = Vec::new();
        for attribute in point_data {
            match attribute {
                VtkAttribute::DataArray(a) => {
                    let components = a.num_comp();
                    arrays.push((a.name, components, a.data));
                }
                VtkAttribute::Field { data_array, .. } => {
                    for a in data_array {
                        let components = a.num_comp();
                        arrays.push((a.name, components, a.data));
                    }
                }
            }
        }
        for (name, components, data) in arrays {
            let Some(values) = data.cast_into::<f32>() else {
                continue; // bit arrays and the like carry nothing to render
            };
            if components == 0 || values.len() != count * components {
                return Err(bad_file(
                    path,
                    format!(
                        "piece {k}: point array '{name}' has {} values for {count} points × {components} components",
                        values.len()
                    ),
                ));
            }
            match particles.attributes.iter_mut().find(|a| a.name == name) {
                Some(existing) if existing.components == components => {
                    existing.values.extend(values)
                }
                Some(_) => {
                    return Err(bad_file(
                        path,
                        format!("point array '{name}' changes its components between pieces"),
                    ))
                }
                None if offset == 0 => particles.attributes.push(Attribute {
                    name,
                    components,
                    values,
                }),
                None => {
                    return Err(bad_file(
                        path,
                        format!("point array '{name}' is missing from earlier pieces"),
                    ))
                }
            }
        }
    }
    Ok(particles)
}
