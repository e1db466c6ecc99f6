//! Molecules through `pdbtbx`: PDB and mmCIF files (a file of several models is a trajectory,
//! [`models`] and [`mmcif_models`]; otherwise the first model is read), each atom a ball whose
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

/// The registration of PDB and mmCIF files; a file of several models is a trajectory.
pub const FORMAT: super::FormatSpec = super::FormatSpec {
    name: "pdb",
    extensions: &["pdb", "ent", "cif", "mmcif"],
    description: "PDB/mmCIF: atoms, van der Waals radii, CPK colors; several models make a trajectory; `.gz` structures give their first model",
    read,
    frames: Some(super::Frames {
        scan: scan_models,
        read_part: |path, text, part| {
            if part.header.is_empty() {
                parse_model(path, text.as_bytes())
            } else {
                parse_mmcif_model(path, text.as_bytes())
            }
        },
    }),
};

/// The models of a PDB or mmCIF text (a gzip'd file is read whole, as one frame).
fn scan_models(path: &Path, text: &str) -> super::FrameLayout {
    let name = path.to_string_lossy().to_ascii_lowercase();
    if name.ends_with(".pdb") || name.ends_with(".ent") {
        (0, models(text), text.len())
    } else if name.ends_with(".cif") || name.ends_with(".mmcif") {
        match mmcif_models(text) {
            Some(models) => (models.rows_start, models.starts, models.rows_end),
            None => (0, Vec::new(), text.len()),
        }
    } else {
        (0, Vec::new(), text.len())
    }
}

/// Reads the first model's atoms.
pub fn read(path: &Path) -> Result<Particles> {
    let name = path.to_string_lossy().to_ascii_lowercase();
    let raw = super::read_bytes(path, super::input::Expect::TextOrGzip)?;
    let text = if name.ends_with(".gz") {
        // pdbtbx would decompress without a bound; a bomb must be this file's error instead.
        let limit = (raw.len() as u64)
            .saturating_mul(MAX_TEXT_RATIO)
            .saturating_add(1 << 20)
            .min(super::decompression_cap());
        super::gunzip_bounded(
            path,
            &raw,
            limit,
            "structure files compress about 5 to 10 times, not 100",
        )?
    } else {
        raw.to_vec()
    };
    let inner = name.trim_end_matches(".gz");
    if inner.ends_with(".cif") || inner.ends_with(".mmcif") {
        parse_text(path, &text, pdbtbx::Format::Mmcif)
    } else {
        parse_model(path, &text)
    }
}

/// The first model of a PDB or mmCIF text, through pdbtbx.
fn parse_text(path: &Path, text: &[u8], format: pdbtbx::Format) -> Result<Particles> {
    let mut options = pdbtbx::ReadOptions::default();
    options
        .set_level(pdbtbx::StrictnessLevel::Loose)
        .set_only_first_model(true)
        .set_format(format);
    // pdbtbx panics on some malformed files (`?` coordinates in mmCIF, a bad CRYST1, non-ASCII
    // atom names, truncations).
    let read = super::without_panics(
        path,
        "not a readable PDB/mmCIF file: the parser failed on malformed records",
        || options.read_raw(std::io::BufReader::new(text)),
    )?;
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

/// Where the models of a multi-model mmCIF file lie. mmCIF numbers models in the
/// `_atom_site.pdbx_PDB_model_num` column, and atom ids run on across models (pdbtbx refuses such
/// a file as a whole: its models' atoms do not correspond), so a model is read as the text
/// before the `_atom_site` rows (the other categories and the loop's column names) followed by
/// that model's rows alone.
#[derive(Debug, PartialEq)]
pub struct MmcifModels {
    /// Byte offset of the first `_atom_site` row: everything before it is every model's header.
    pub rows_start: usize,
    /// `(byte offset, line number, model index)` of each model's first row.
    pub starts: Vec<(usize, usize, f32)>,
    /// Byte offset just past the last row.
    pub rows_end: usize,
}

/// The models of an mmCIF text, or `None` when it has no `_atom_site` loop with a model column,
/// its rows hold multi-line text fields, or a model's rows do not lie together (then the file is
/// read whole, first model only).
pub fn mmcif_models(text: &str) -> Option<MmcifModels> {
    let mut lines = super::lines_with_offsets(text).peekable();
    // The `_atom_site` loop's column names.
    let mut columns = Vec::new();
    while let Some((_, _, line)) = lines.next() {
        if line.trim() != "loop_" {
            continue;
        }
        while let Some(&(_, _, name)) = lines.peek() {
            let name = name.trim();
            if !name.starts_with('_') {
                break;
            }
            columns.push(name.to_string());
            lines.next();
        }
        if columns
            .first()
            .is_some_and(|c| c.starts_with("_atom_site."))
        {
            break;
        }
        columns.clear();
    }
    let model_column = columns
        .iter()
        .position(|c| c == "_atom_site.pdbx_PDB_model_num")?;
    let mut rows_start = None;
    let mut rows_end = 0;
    let mut starts: Vec<(usize, usize, f32)> = Vec::new();
    let mut seen = std::collections::HashSet::new();
    let mut current: Option<String> = None;
    // Tokens of the row being read (a row may continue on the next line).
    let mut row = 0usize;
    let mut row_start = (0, 0);
    for (offset, number, line) in lines {
        let trimmed = line.trim_start();
        if row == 0 {
            let ends_loop = trimmed.starts_with('#')
                || trimmed.starts_with('_')
                || trimmed.starts_with("loop_")
                || trimmed.starts_with("data_");
            if ends_loop {
                break;
            }
        }
        if trimmed.starts_with(';') {
            return None;
        }
        for token in cif_tokens(line) {
            if row == 0 {
                row_start = (offset, number);
            }
            if row == model_column && current.as_deref() != Some(token) {
                if !seen.insert(token.to_string()) {
                    return None;
                }
                current = Some(token.to_string());
                starts.push((row_start.0, row_start.1, starts.len() as f32));
            }
            row = (row + 1) % columns.len();
        }
        rows_start.get_or_insert(offset);
        rows_end = offset + line.len();
    }
    Some(MmcifModels {
        rows_start: rows_start?,
        starts,
        rows_end,
    })
}

/// The values of one line of a CIF loop: bare words, or words quoted with `'` or `"` (a quote
/// closes only before white space, so `O5'` stays one bare word); a `#` starts a comment.
fn cif_tokens(line: &str) -> impl Iterator<Item = &str> {
    let bytes = line.as_bytes();
    let mut at = 0;
    std::iter::from_fn(move || {
        while at < bytes.len() && bytes[at].is_ascii_whitespace() {
            at += 1;
        }
        if at >= bytes.len() || bytes[at] == b'#' {
            return None;
        }
        let start = at;
        if bytes[at] == b'\'' || bytes[at] == b'"' {
            let quote = bytes[at];
            at += 1;
            while at < bytes.len()
                && !(bytes[at] == quote
                    && bytes.get(at + 1).is_none_or(|b| b.is_ascii_whitespace()))
            {
                at += 1;
            }
            let token = &line[start + 1..at.min(bytes.len())];
            at += 1;
            return Some(token);
        }
        while at < bytes.len() && !bytes[at].is_ascii_whitespace() {
            at += 1;
        }
        Some(&line[start..at])
    })
}

/// One model of an mmCIF file (its header and its `_atom_site` rows) as a file of its own.
pub fn parse_mmcif_model(path: &Path, text: &[u8]) -> Result<Particles> {
    parse_text(path, text, pdbtbx::Format::Mmcif)
}

/// The first model of a PDB text, from its coordinate records alone: `ATOM`, `HETATM`, `MODEL`,
/// `ENDMDL`, `TER` and `END`, up to the first `ENDMDL`. metaray uses nothing else, and pdbtbx
/// refuses files for records it does not need: a `DBREF` whose trailing blanks were stripped
/// ("Line too short"), a `MASTER` that counts every model of an ensemble, a malformed `CRYST1`.
pub fn parse_model(path: &Path, text: &[u8]) -> Result<Particles> {
    const KEPT: [&[u8]; 6] = [b"ATOM", b"HETATM", b"MODEL", b"ENDMDL", b"TER", b"END"];
    let mut records = Vec::with_capacity(text.len());
    for line in text.split_inclusive(|&b| b == b'\n') {
        // The record name is columns 1–6 (a serial number may follow without a blank).
        let word = line[..line.len().min(6)].trim_ascii_end();
        if KEPT.contains(&word) {
            records.extend_from_slice(line);
        }
        if word == b"ENDMDL" {
            break;
        }
    }
    parse_text(path, &records, pdbtbx::Format::Pdb)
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cif_values_split_on_white_space_outside_quotes() {
        let tokens: Vec<&str> =
            cif_tokens("ATOM 1 'C A' \"O5'\" O5' x'y  ? # a comment\n").collect();
        assert_eq!(tokens, ["ATOM", "1", "C A", "O5'", "O5'", "x'y", "?"]);
        assert_eq!(cif_tokens("   \n").count(), 0);
        // An unclosed quote runs to the end of the line.
        assert_eq!(cif_tokens("'open").collect::<Vec<_>>(), ["open"]);
    }

    #[test]
    fn an_atom_site_row_may_continue_on_the_next_line() {
        let text =
            "data_X\nloop_\n_atom_site.id\n_atom_site.Cartn_x\n_atom_site.pdbx_PDB_model_num\n\
                    1 0.5\n1\n2 1.5 2\n#\n";
        let models = mmcif_models(text).unwrap();
        assert_eq!(models.starts.len(), 2);
        assert_eq!(&text[models.starts[1].0..models.rows_end], "2 1.5 2\n");
        assert_eq!(&text[models.rows_start..models.starts[1].0], "1 0.5\n1\n");
        assert_eq!(models.starts[1].1, 8);
        assert_eq!(mmcif_models("data_X\nloop_\n_cell.a\n1\n"), None);
    }
}
