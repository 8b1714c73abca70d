//! PLY (to be implemented).

use std::io::Write;
use std::path::Path;

use crate::error::{Error, Location, Result};
use crate::mesh::SurfaceMesh;

/// PLY encodings.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PlyEncoding {
    Ascii,
    BinaryLittleEndian,
    BinaryBigEndian,
}

/// Parse a PLY file held in memory.
pub fn read(bytes: &[u8], path: &Path) -> Result<SurfaceMesh> {
    let _ = bytes;
    Err(Error::parse(path, Location::File, "not implemented"))
}

/// Write a PLY file.
pub fn write(mesh: &SurfaceMesh, w: &mut dyn Write, encoding: PlyEncoding) -> std::io::Result<()> {
    let _ = (mesh, w, encoding);
    Ok(())
}
