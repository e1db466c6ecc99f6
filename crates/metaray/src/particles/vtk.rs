//! VTK particle files, legacy (`.vtk`, [`super::vtk_legacy`]) or XML PolyData and
//! UnstructuredGrid (`.vtp`, `.vtu`, [`super::vtk_xml`]), told apart by their first bytes rather
//! than their extension (SPlisHSPlasH writes legacy files as `.vtk`, ParaView XML ones as either).
//! Our readers, not vtkio's: vtkio cannot read raw appended XML data (VTK's default) nor legacy
//! 5.1, and aborts on huge legacy counts; it stays as the tests' independent reference
//! ([`super::vtkio_reference`]).

use super::{read_bytes, FormatSpec, Particles};
use crate::error::Result;
use std::path::Path;

/// The registration of VTK files.
pub const FORMAT: FormatSpec = FormatSpec {
    name: "vtk",
    extensions: &["vtk", "vtp", "vtu"],
    description: "VTK legacy 2–5.1 (ASCII or binary) or XML PolyData/UnstructuredGrid (inline or appended, raw or base64, zlib/LZ4/LZMA, as VTK 9 and ParaView write them)",
    read,
    frames: None,
};

/// Reads a VTK file's points and point data, legacy or XML.
pub fn read(path: &Path) -> Result<Particles> {
    let bytes = read_bytes(path, super::input::ANY_VTK)?;
    let start = bytes.strip_prefix("\u{feff}".as_bytes()).unwrap_or(&bytes);
    let blank = start.iter().take_while(|b| b.is_ascii_whitespace()).count();
    let start = &start[blank..];
    if start.starts_with(b"<?xml") || start.starts_with(b"<VTKFile") {
        super::vtk_xml::parse_bytes(path, &bytes)
    } else {
        super::vtk_legacy::parse_bytes(path, &bytes)
    }
}
