//! STL (to be implemented).

use std::io::Write;
use std::path::Path;

use crate::error::{Error, Location, Result};
use crate::mesh::SurfaceMesh;

/// STL encodings.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StlEncoding {
    Ascii,
    Binary,
}

/// Parse an STL file held in memory.
pub fn read(bytes: &[u8], path: &Path) -> Result<SurfaceMesh> {
    let _ = bytes;
    Err(Error::parse(path, Location::File, "not implemented"))
}

/// Write an STL file.
pub fn write(mesh: &SurfaceMesh, w: &mut dyn Write, encoding: StlEncoding) -> std::io::Result<()> {
    let _ = (mesh, w, encoding);
    Ok(())
}
