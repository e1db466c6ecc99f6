//! LAMMPS text dumps (`dump atom` / `dump custom`, `.lammpstrj`, `.dump`): the first timestep's
//! atoms, positions from `x y z`, unwrapped `xu yu zu` or scaled `xs ys zs` / `xsu ysu zsu`
//! (orthogonal boxes; a triclinic box with scaled coordinates is refused rather than guessed),
//! every other column kept by name (`id`, `type`, `vx`, `radius`, …). A file with several
//! timesteps is a trajectory ([`timesteps`]: one frame each); a run that writes one file per
//! timestep (`dump.*.lammpstrj`) is a sequence: `dump.{}.lammpstrj`.

use super::{bad_file, Attribute, Particles};
use crate::error::{Error, Result};
use glam::Vec3;
use std::path::Path;

/// The registration of LAMMPS dumps; a dump of several timesteps is a trajectory.
pub const FORMAT: super::FormatSpec = super::FormatSpec {
    name: "lammps",
    extensions: &["lammpstrj", "dump"],
    description:
        "LAMMPS text dumps: `x y z`, `xu`, scaled `xs`; several timesteps make a trajectory",
    read,
    frames: Some(super::Frames {
        scan: |_, text| (0, timesteps(text), text.len()),
        read_part: |path, text, part| parse_from(text, path, part.first_line),
    }),
};

/// Reads a LAMMPS dump's first timestep.
pub fn read(path: &Path) -> Result<Particles> {
    let bytes = super::read_bytes(path, super::input::Expect::Text)?;
    let text = std::str::from_utf8(&bytes).map_err(|e| bad_file(path, format!("not text: {e}")))?;
    parse(text, path)
}

/// Where each timestep of a dump starts: `(byte offset, line number, timestep)` of every
/// `ITEM: TIMESTEP` line, in file order.
pub fn timesteps(text: &str) -> Vec<(usize, usize, f32)> {
    let mut starts = Vec::new();
    let mut lines = super::lines_with_offsets(text).peekable();
    while let Some((offset, number, line)) = lines.next() {
        if line.trim().starts_with("ITEM: TIMESTEP") {
            let step = lines
                .peek()
                .and_then(|(_, _, next)| next.trim().parse::<f32>().ok())
                .unwrap_or(starts.len() as f32);
            starts.push((offset, number, step));
        }
    }
    starts
}

/// Parses dump text; `path` names it in errors.
pub fn parse(text: &str, path: &Path) -> Result<Particles> {
    parse_from(text, path, 1)
}

/// [`parse`] of text that starts at line `first_line` of its file (a trajectory's timestep).
pub fn parse_from(text: &str, path: &Path, first_line: usize) -> Result<Particles> {
    let error = |line: usize, reason: String| Error::Parse {
        path: path.to_path_buf(),
        line,
        reason,
    };
    let mut lines = text
        .lines()
        .enumerate()
        .map(|(i, l)| (i + first_line, l.trim()));
    let mut atoms: Option<usize> = None;
    let mut bounds: Vec<[f32; 2]> = Vec::new();
    let mut triclinic = false;
    let mut last_line = 0;
    while let Some((n, line)) = lines.next() {
        last_line = n;
        let Some(item) = line.strip_prefix("ITEM:") else {
            if line.is_empty() {
                continue;
            }
            return Err(error(
                n,
                format!(
                    "expected an ITEM: line, found '{}'",
                    crate::error::quoted(line)
                ),
            ));
        };
        let item = item.trim();
        if item.starts_with("TIMESTEP") || item.starts_with("TIME") || item.starts_with("UNITS") {
            lines.next();
        } else if item.starts_with("NUMBER OF ATOMS") {
            let (m, count) = lines
                .next()
                .ok_or_else(|| error(n, "no atom count".into()))?;
            let count: usize = count.parse().map_err(|_| {
                error(
                    m,
                    format!("'{}' is not an atom count", crate::error::quoted(count)),
                )
            })?;
            // Each atom's line takes at least 6 bytes ("1 1 0 0 0\n" has more): refuse counts the
            // file cannot hold before allocating for them.
            if count > text.len() / 6 {
                return Err(error(
                    m,
                    format!(
                        "{count} atoms announced, the file has room for at most {}",
                        text.len() / 6
                    ),
                ));
            }
            atoms = Some(count);
        } else if let Some(rest) = item.strip_prefix("BOX BOUNDS") {
            triclinic = rest.contains("xy");
            for _ in 0..3 {
                let (m, l) = lines
                    .next()
                    .ok_or_else(|| error(n, "truncated box bounds".into()))?;
                let v: Vec<f32> = l
                    .split_ascii_whitespace()
                    .map(|t| t.parse::<f32>())
                    .collect::<std::result::Result<_, _>>()
                    .map_err(|_| {
                        error(
                            m,
                            format!("'{}' are not box bounds", crate::error::quoted(l)),
                        )
                    })?;
                if v.len() < 2 {
                    return Err(error(
                        m,
                        format!("'{}' are not box bounds", crate::error::quoted(l)),
                    ));
                }
                bounds.push([v[0], v[1]]);
            }
        } else if let Some(columns) = item.strip_prefix("ATOMS") {
            let names: Vec<&str> = columns.split_ascii_whitespace().collect();
            let count = atoms.ok_or_else(|| error(n, "ATOMS before NUMBER OF ATOMS".into()))?;
            return read_atoms(&names, count, &bounds, triclinic, &mut lines, n, &error);
        }
        // Other items (a user's own) are skipped with their first line.
    }
    Err(error(last_line.max(1), "no ITEM: ATOMS section".into()))
}

fn read_atoms<'a>(
    names: &[&str],
    count: usize,
    bounds: &[[f32; 2]],
    triclinic: bool,
    lines: &mut impl Iterator<Item = (usize, &'a str)>,
    header_line: usize,
    error: &dyn Fn(usize, String) -> Error,
) -> Result<Particles> {
    let column = |n: &str| names.iter().position(|c| *c == n);
    let (x, y, z, scaled) =
        if let (Some(x), Some(y), Some(z)) = (column("x"), column("y"), column("z")) {
            (x, y, z, false)
        } else if let (Some(x), Some(y), Some(z)) = (column("xu"), column("yu"), column("zu")) {
            (x, y, z, false)
        } else if let (Some(x), Some(y), Some(z)) = (column("xs"), column("ys"), column("zs")) {
            (x, y, z, true)
        } else if let (Some(x), Some(y), Some(z)) = (column("xsu"), column("ysu"), column("zsu")) {
            (x, y, z, true)
        } else {
            return Err(error(
                header_line,
                format!(
                    "the ATOMS columns ({}) have no x y z, xu yu zu, xs ys zs or xsu ysu zsu",
                    names.join(" ")
                ),
            ));
        };
    if scaled && (triclinic || bounds.len() != 3) {
        return Err(error(
            header_line,
            if triclinic {
                "scaled coordinates in a triclinic box are not supported: dump x y z instead".into()
            } else {
                "scaled coordinates without BOX BOUNDS".into()
            },
        ));
    }
    let mut values: Vec<Vec<f32>> = vec![Vec::with_capacity(count); names.len()];
    for k in 0..count {
        let (n, line) = lines
            .next()
            .ok_or_else(|| error(header_line + k, format!("truncated: {k} of {count} atoms")))?;
        let fields: Vec<&str> = line.split_ascii_whitespace().collect();
        if fields.len() != names.len() {
            return Err(error(
                n,
                format!(
                    "{} fields where the ATOMS line names {}",
                    fields.len(),
                    names.len()
                ),
            ));
        }
        for (c, f) in fields.iter().enumerate() {
            let v: f32 = f.parse().map_err(|_| {
                error(
                    n,
                    format!(
                        "column '{}': '{}' is not a number",
                        crate::error::quoted(names[c]),
                        crate::error::quoted(f)
                    ),
                )
            })?;
            values[c].push(v);
        }
    }
    let axis = |a: usize, v: f32| {
        if scaled {
            bounds[a][0] + v * (bounds[a][1] - bounds[a][0])
        } else {
            v
        }
    };
    let positions = (0..count)
        .map(|i| {
            Vec3::new(
                axis(0, values[x][i]),
                axis(1, values[y][i]),
                axis(2, values[z][i]),
            )
        })
        .collect();
    let attributes = names
        .iter()
        .enumerate()
        .filter(|(c, _)| ![x, y, z].contains(c))
        .map(|(c, name)| Attribute::scalar(*name, std::mem::take(&mut values[c])))
        .collect();
    Ok(Particles {
        positions,
        attributes,
        default_radius_scale: 1.0,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    const DUMP: &str = "ITEM: TIMESTEP\n100\nITEM: NUMBER OF ATOMS\n3\nITEM: BOX BOUNDS pp pp pp\n0 10\n0 20\n-5 5\n\
                        ITEM: ATOMS id type xs ys zs vx radius\n1 1 0.5 0.5 0.5 1.0 0.4\n2 2 0 0.25 1 -1 0.5\n3 1 1 1 0 0 0.6\n\
                        ITEM: TIMESTEP\n200\nITEM: NUMBER OF ATOMS\n3\n";

    #[test]
    fn scaled_and_unscaled_coordinates_and_columns() {
        let p = parse(DUMP, Path::new("d.lammpstrj")).unwrap();
        assert_eq!(
            p.positions,
            vec![
                Vec3::new(5.0, 10.0, 0.0),
                Vec3::new(0.0, 5.0, 5.0),
                Vec3::new(10.0, 20.0, -5.0)
            ]
        );
        assert_eq!(p.attribute("radius").unwrap().values, vec![0.4, 0.5, 0.6]);
        assert_eq!(p.attribute("type").unwrap().values, vec![1.0, 2.0, 1.0]);
        let plain = DUMP.replace("xs ys zs", "x y z");
        let p = parse(&plain, Path::new("d.lammpstrj")).unwrap();
        assert_eq!(p.positions[0], Vec3::new(0.5, 0.5, 0.5));
    }

    #[test]
    fn malformed_dumps_name_their_line() {
        let path = Path::new("bad.dump");
        let cases = [
            (
                DUMP.replace("0.5 0.5 0.5 1.0", "0.5 nope 0.5 1.0"),
                "bad.dump:10: column 'ys'",
            ),
            (
                DUMP.replace(
                    "ITEM: NUMBER OF ATOMS\n3\n",
                    "ITEM: NUMBER OF ATOMS\n4000000000\n",
                ),
                "room for at most",
            ),
            (DUMP.replace("xs ys zs", "a b c"), "have no x y z"),
            (DUMP.replace("pp pp pp", "xy xz yz pp pp pp"), "triclinic"),
            (
                "ITEM: TIMESTEP\n1\nITEM: NUMBER OF ATOMS\n2\nITEM: ATOMS id x y z\n1 0 0 0\n"
                    .to_string(),
                "truncated: 1 of 2",
            ),
        ];
        for (text, needle) in cases {
            let err = parse(&text, path).unwrap_err().to_string();
            assert!(err.contains(needle), "{err} lacks {needle}");
        }
    }
}
