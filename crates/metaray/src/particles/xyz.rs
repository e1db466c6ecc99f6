//! XYZ and extended XYZ files (`.xyz`, `.extxyz`: ASE, OVITO, LAMMPS `dump xyz`); a file of
//! several frames is a trajectory ([`frames`]).
//! Plain XYZ lines are `element x y z [more numbers]`; extended XYZ names its columns on the
//! comment line (`Properties=species:S:1:pos:R:3:radius:R:1`). Atoms without a radius column get
//! their element's van der Waals radius (Å) with the molecular default scale of 2, as PDB atoms
//! do, and CPK colors; every numeric column is kept by name.

use super::{bad_file, Attribute, Particles};
use crate::error::{Error, Result};
use glam::Vec3;
use std::path::Path;

/// A column group of `Properties=`: name, type letter (S, R, I, L), width.
struct Property {
    name: String,
    kind: char,
    width: usize,
}

/// The registration of XYZ files; a file of several frames is a trajectory.
pub const FORMAT: super::FormatSpec = super::FormatSpec {
    name: "xyz",
    extensions: &["xyz", "extxyz"],
    description: "XYZ / extended XYZ: `Properties=` columns; several frames make a trajectory",
    read,
    frames: Some(super::Frames {
        scan: |_, text| (0, frames(text), text.len()),
        read_part: |path, text, part| parse_from(text, path, part.first_line),
    }),
};

/// Reads an XYZ file's first frame.
pub fn read(path: &Path) -> Result<Particles> {
    let bytes = super::read_bytes(path, super::input::Expect::Text)?;
    let text = std::str::from_utf8(&bytes).map_err(|e| bad_file(path, format!("not text: {e}")))?;
    parse(text, path)
}

fn properties(comment: &str) -> Option<Vec<Property>> {
    let start = comment.find("Properties=")? + "Properties=".len();
    let spec = comment[start..].split_ascii_whitespace().next()?;
    let parts: Vec<&str> = spec.split(':').collect();
    if parts.len() % 3 != 0 {
        return None;
    }
    parts
        .chunks(3)
        .map(|c| {
            Some(Property {
                name: c[0].to_string(),
                kind: c[1].chars().next()?.to_ascii_uppercase(),
                width: c[2].parse().ok().filter(|w| (1..=64).contains(w))?,
            })
        })
        .collect()
}

/// Where each frame of an XYZ trajectory starts: `(byte offset, line number, frame index)`. A
/// frame is a count line, a comment line and that many atom lines; the scan stops at the first
/// line that is not a count (the frame there then fails to parse with the reason).
pub fn frames(text: &str) -> Vec<(usize, usize, f32)> {
    let mut starts = Vec::new();
    let mut lines = super::lines_with_offsets(text);
    while let Some((offset, number, line)) = lines.next() {
        if line.trim().is_empty() {
            continue;
        }
        starts.push((offset, number, starts.len() as f32));
        let Ok(count) = line.trim().parse::<usize>() else {
            break;
        };
        // The comment line and the atoms.
        if lines.nth(count).is_none() {
            break;
        }
    }
    starts
}

/// Parses XYZ text; `path` names it in errors.
pub fn parse(text: &str, path: &Path) -> Result<Particles> {
    parse_from(text, path, 1)
}

/// [`parse`] of text that starts at line `first_line` of its file (a trajectory's frame).
pub fn parse_from(text: &str, path: &Path, first_line: usize) -> Result<Particles> {
    let error = |line: usize, reason: String| Error::Parse {
        path: path.to_path_buf(),
        line,
        reason,
    };
    let mut lines = text.lines().enumerate().map(|(i, l)| (i + first_line, l));
    let (n, count_line) = lines
        .find(|(_, l)| !l.trim().is_empty())
        .ok_or_else(|| error(1, "empty file: expected the atom count".into()))?;
    let count: usize = count_line.trim().parse().map_err(|_| {
        error(
            n,
            format!(
                "'{}' is not an atom count",
                crate::error::quoted(count_line.trim())
            ),
        )
    })?;
    // An atom's line takes at least 8 bytes ("H 0 0 0\n").
    let room = text.len() / 8 + 1;
    if count > room {
        return Err(error(
            n,
            format!("{count} atoms announced, the file has room for at most {room}"),
        ));
    }
    let (_, comment) = lines
        .next()
        .ok_or_else(|| error(n + 1, "no comment line".into()))?;
    let columns = properties(comment).unwrap_or_else(|| {
        vec![
            Property {
                name: "species".into(),
                kind: 'S',
                width: 1,
            },
            Property {
                name: "pos".into(),
                kind: 'R',
                width: 3,
            },
        ]
    });
    let extended = comment.contains("Properties=");
    let total: usize = columns.iter().map(|c| c.width).sum();
    let pos_at = {
        let mut at = 0;
        let mut found = None;
        for c in &columns {
            if c.name.eq_ignore_ascii_case("pos") && c.width == 3 {
                found = Some(at);
            }
            at += c.width;
        }
        found.ok_or_else(|| error(n + 1, "Properties= names no pos:R:3 column".into()))?
    };
    let species_at = {
        let mut at = 0;
        let mut found = None;
        for c in &columns {
            if c.kind == 'S' && (c.name == "species" || c.name == "element") {
                found = Some(at);
            }
            at += c.width;
        }
        found
    };
    let mut positions = Vec::with_capacity(count);
    let mut species: Vec<String> = Vec::with_capacity(count);
    let numeric: Vec<(usize, &Property)> = {
        let mut at = 0;
        let mut out = Vec::new();
        for c in &columns {
            if c.kind != 'S' && !(c.name.eq_ignore_ascii_case("pos") && c.width == 3) {
                out.push((at, c));
            }
            at += c.width;
        }
        out
    };
    let mut values: Vec<Vec<f32>> = numeric
        .iter()
        .map(|(_, c)| Vec::with_capacity(count * c.width))
        .collect();
    for k in 0..count {
        let (m, line) = lines
            .next()
            .ok_or_else(|| error(n + 2 + k, format!("truncated: {k} of {count} atoms")))?;
        let fields: Vec<&str> = line.split_ascii_whitespace().collect();
        // Plain XYZ lines may carry more numbers than the four columns (velocities, charges).
        if fields.len() < total || (extended && fields.len() != total) {
            return Err(error(
                m,
                format!("{} fields where {total} are needed", fields.len()),
            ));
        }
        let number = |i: usize| -> Result<f32> {
            fields[i].parse::<f32>().map_err(|_| {
                error(
                    m,
                    format!("'{}' is not a number", crate::error::quoted(fields[i])),
                )
            })
        };
        positions.push(Vec3::new(
            number(pos_at)?,
            number(pos_at + 1)?,
            number(pos_at + 2)?,
        ));
        species.push(species_at.map_or(String::new(), |s| fields[s].to_string()));
        for ((at, c), v) in numeric.iter().zip(values.iter_mut()) {
            for j in 0..c.width {
                v.push(number(at + j)?);
            }
        }
    }
    let mut attributes: Vec<Attribute> = numeric
        .iter()
        .zip(values)
        .map(|((_, c), values)| Attribute {
            name: c.name.clone(),
            components: c.width,
            values,
        })
        .collect();
    let has_radius = attributes
        .iter()
        .any(|a| a.name.eq_ignore_ascii_case("radius") && a.components == 1);
    let mut default_radius_scale = 1.0;
    if !has_radius && species_at.is_some() {
        let radius = species
            .iter()
            .map(|s| {
                pdbtbx::Element::from_symbol(s)
                    .and_then(|e| e.atomic_radius().van_der_waals)
                    .map_or(1.8, |r| r as f32)
            })
            .collect();
        attributes.push(Attribute::scalar("radius", radius));
        default_radius_scale = 2.0;
    }
    if species_at.is_some() && !attributes.iter().any(|a| a.name == "color") {
        attributes.push(Attribute {
            name: "color".into(),
            components: 3,
            values: species
                .iter()
                .flat_map(|s| super::pdb::cpk(&s.to_ascii_uppercase()))
                .collect(),
        });
    }
    Ok(Particles {
        positions,
        attributes,
        default_radius_scale,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plain_and_extended_xyz() {
        let plain = "3\nwater\nO 0 0 0\nH 0.96 0 0\nH -0.24 0.93 0\n";
        let p = parse(plain, Path::new("w.xyz")).unwrap();
        assert_eq!(p.positions[1], Vec3::new(0.96, 0.0, 0.0));
        let r = &p.attribute("radius").unwrap().values;
        assert!(r[0] > r[1], "O is larger than H: {r:?}");
        assert_eq!(p.default_radius_scale, 2.0);
        let ext = "2\nLattice=\"10 0 0 0 10 0 0 0 10\" Properties=species:S:1:pos:R:3:radius:R:1:vel:R:3 Time=0.5\n\
                   Ar 1 2 3 0.7 0.1 0.2 0.3\nAr 4 5 6 0.8 0 0 0\n";
        let p = parse(ext, Path::new("a.extxyz")).unwrap();
        assert_eq!(p.positions[1], Vec3::new(4.0, 5.0, 6.0));
        assert_eq!(p.attribute("radius").unwrap().values, vec![0.7, 0.8]);
        assert_eq!(p.attribute("vel").unwrap().components, 3);
        assert_eq!(p.default_radius_scale, 1.0);
    }

    #[test]
    fn malformed_xyz_names_its_line() {
        let path = Path::new("bad.xyz");
        for (text, needle) in [
            ("2\nc\nO 0 0 0\n", "truncated: 1 of 2"),
            ("1\nc\nO 0 x 0\n", "bad.xyz:3: 'x' is not a number"),
            ("4000000000\nc\nO 0 0 0\n", "room for at most"),
            ("many\n", "not an atom count"),
            (
                "1\nProperties=species:S:1:pos:R:3\nO 0 0\n",
                "3 fields where 4",
            ),
        ] {
            let err = parse(text, path).unwrap_err().to_string();
            assert!(err.contains(needle), "{err} lacks {needle}");
        }
    }
}
