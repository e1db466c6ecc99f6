//! Molecules through `pdbtbx`: PDB and mmCIF files (a PDB of several models is a trajectory,
//! [`models`]; otherwise the first model is read), each atom a ball whose
//! radius is its element's van der Waals radius (Å) times `--radius-scale` (2 by default, so that
//! a lone atom's surface lies near its van der Waals sphere with the default kernel and
//! threshold), colored by element (CPK). Attributes: `radius`, `color`, `b_factor`,
//! `occupancy`.

use super::{bad_file, Attribute, Particles};
use crate::error::Result;
use glam::Vec3;
use std::path::Path;

/// Radius for elements without a tabulated van der Waals radius (Å).
const FALLBACK_RADIUS: f32 = 1.8;

/// CPK colors (sRGB, as linear is close enough for identification) by element symbol.
pub(crate) fn cpk(symbol: &str) -> [f32; 3] {
    match symbol {
        "H" => [0.95, 0.95, 0.95],
        "C" => [0.35, 0.35, 0.35],
        "N" => [0.19, 0.31, 0.97],
        "O" => [0.9, 0.1, 0.1],
        "S" => [0.95, 0.8, 0.2],
        "P" => [1.0, 0.5, 0.0],
        "FE" | "Fe" => [0.88, 0.4, 0.2],
        "CL" | "Cl" => [0.12, 0.94, 0.12],
        _ => [0.87, 0.45, 0.87],
    }
}

/// Most decompressed bytes per compressed byte of a `.pdb.gz` / `.cif.gz`.
const MAX_TEXT_RATIO: u64 = 100;

/// Reads the first model's atoms.
pub fn read(path: &Path) -> Result<Particles> {
    let name = path
        .to_str()
        .ok_or_else(|| bad_file(path, "the path is not UTF-8 (pdbtbx needs a UTF-8 path)"))?;
    let mut options = pdbtbx::ReadOptions::default();
    options
        .set_level(pdbtbx::StrictnessLevel::Loose)
        .set_only_first_model(true);
    // pdbtbx panics on some malformed files (`?` coordinates in mmCIF, a bad CRYST1, non-ASCII
    // atom names, truncations).
    let read = if name.ends_with(".gz") {
        // pdbtbx would decompress without a bound; a bomb must be this file's error instead.
        let raw = super::read_bytes(path)?;
        let limit = (raw.len() as u64)
            .saturating_mul(MAX_TEXT_RATIO)
            .saturating_add(1 << 20)
            .min(super::decompression_cap());
        let text = super::gunzip_bounded(
            path,
            &raw,
            limit,
            "structure files compress about 5 to 10 times, not 100",
        )?;
        let inner = name.trim_end_matches(".gz").to_ascii_lowercase();
        let format = if inner.ends_with(".cif") || inner.ends_with(".mmcif") {
            pdbtbx::Format::Mmcif
        } else {
            pdbtbx::Format::Pdb
        };
        options.set_format(format);
        super::without_panics(
            path,
            "not a readable PDB/mmCIF file: the parser failed on malformed records",
            || options.read_raw(std::io::BufReader::new(std::io::Cursor::new(text))),
        )?
    } else {
        super::without_panics(
            path,
            "not a readable PDB/mmCIF file: the parser failed on malformed records",
            || options.read(name),
        )?
    };
    atoms_of(path, read)
}

/// Where each model of a multi-model PDB file (NMR ensembles, MD snapshots) starts:
/// `(byte offset, line number, model index)` of every `MODEL` record.
pub fn models(text: &str) -> Vec<(usize, usize, f32)> {
    let mut starts = Vec::new();
    for (offset, number, line) in super::lines_with_offsets(text) {
        if line.starts_with("MODEL ") || line.trim_end() == "MODEL" {
            starts.push((offset, number, starts.len() as f32));
        }
    }
    starts
}

/// One model's records (from its `MODEL` record on) as a PDB file of their own.
pub fn parse_model(path: &Path, text: &[u8]) -> Result<Particles> {
    let mut options = pdbtbx::ReadOptions::default();
    options
        .set_level(pdbtbx::StrictnessLevel::Loose)
        .set_only_first_model(true)
        .set_format(pdbtbx::Format::Pdb);
    let read = super::without_panics(
        path,
        "not a readable PDB model: the parser failed on malformed records",
        || options.read_raw(std::io::BufReader::new(text)),
    )?;
    atoms_of(path, read)
}

/// The atoms pdbtbx read, as balls' particles; its first breaking error otherwise.
fn atoms_of(
    path: &Path,
    read: std::result::Result<(pdbtbx::PDB, Vec<pdbtbx::PDBError>), Vec<pdbtbx::PDBError>>,
) -> Result<Particles> {
    let (pdb, _warnings) = read.map_err(|errors| {
        let first = errors
            .iter()
            .find(|e| {
                e.level() == pdbtbx::ErrorLevel::BreakingError
                    || e.level() == pdbtbx::ErrorLevel::InvalidatingError
            })
            .or(errors.first())
            .map_or("unreadable".to_string(), |e| {
                e.short_description().to_string()
            });
        bad_file(path, format!("not a readable PDB/mmCIF file: {first}"))
    })?;
    let atoms: Vec<&pdbtbx::Atom> = pdb.atoms().collect();
    if atoms.is_empty() {
        return Err(bad_file(path, "no atoms"));
    }
    let mut positions = Vec::with_capacity(atoms.len());
    let mut radius = Vec::with_capacity(atoms.len());
    let mut color = Vec::with_capacity(3 * atoms.len());
    let mut b_factor = Vec::with_capacity(atoms.len());
    let mut occupancy = Vec::with_capacity(atoms.len());
    for atom in atoms {
        let (x, y, z) = atom.pos();
        positions.push(Vec3::new(x as f32, y as f32, z as f32));
        let (r, c) = match atom.element() {
            Some(e) => (
                e.atomic_radius()
                    .van_der_waals
                    .map_or(FALLBACK_RADIUS, |r| r as f32),
                cpk(e.symbol()),
            ),
            None => (FALLBACK_RADIUS, cpk("")),
        };
        radius.push(r);
        color.extend(c);
        b_factor.push(atom.b_factor() as f32);
        occupancy.push(atom.occupancy() as f32);
    }
    Ok(Particles {
        positions,
        attributes: vec![
            Attribute::scalar("radius", radius),
            Attribute {
                name: "color".into(),
                components: 3,
                values: color,
            },
            Attribute::scalar("b_factor", b_factor),
            Attribute::scalar("occupancy", occupancy),
        ],
        default_radius_scale: 2.0,
    })
}
