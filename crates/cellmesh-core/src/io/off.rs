//! off format (to be implemented).

use std::io::Write;
use std::path::Path;

use crate::error::{Error, Location, Result};
use crate::mesh::SurfaceMesh;

/// Parse a off file held in memory.
pub fn read(bytes: &[u8], path: &Path) -> Result<SurfaceMesh> {
    let _ = bytes;
    Err(Error::parse(path, Location::File, "not implemented"))
}

/// Write a off file.
pub fn write(mesh: &SurfaceMesh, w: &mut dyn Write) -> std::io::Result<()> {
    let _ = (mesh, w);
    Ok(())
}
