//! Native mesh file formats: OFF, OBJ, PLY, STL.
//!
//! [`read`] and [`write`] pick the format from the file extension. Writes are atomic: the data go
//! to a temporary file in the same folder, which is renamed over the target only when complete,
//! so a failed or interrupted write never leaves a partial file. Readers never panic on malformed
//! input; every error names the file and the line (text) or byte offset (binary).
//!
//! Markers: OBJ groups (`o`/`g`/`usemtl`), a PLY face property `marker`, an OFF colour index after
//! the face's vertex list, and ASCII STL `solid` names (binary STL: the attribute word) carry the
//! face markers; see each module for the details.

pub mod obj;
pub mod off;
pub mod ply;
pub mod stl;

mod groups;
mod text;

use std::fs;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use crate::error::{Error, Result};
use crate::mesh::SurfaceMesh;

pub use ply::PlyEncoding;
pub use stl::StlEncoding;

/// A natively supported file format.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    Off,
    Obj,
    Ply,
    Stl,
}

impl Format {
    /// The format of a path, from its extension (case-insensitive).
    ///
    /// # Errors
    /// [`Error::UnsupportedFormat`] for any other extension.
    pub fn from_path(path: &Path) -> Result<Self> {
        let ext = path
            .extension()
            .and_then(|e| e.to_str())
            .unwrap_or("")
            .to_ascii_lowercase();
        match ext.as_str() {
            "off" => Ok(Format::Off),
            "obj" => Ok(Format::Obj),
            "ply" => Ok(Format::Ply),
            "stl" => Ok(Format::Stl),
            _ => Err(Error::UnsupportedFormat {
                path: path.to_path_buf(),
                extension: ext,
            }),
        }
    }
}

/// Options for [`write`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct WriteOptions {
    /// PLY encoding (default: binary little-endian, which round-trips bit-exactly).
    pub ply: PlyEncoding,
    /// STL encoding (default: binary).
    pub stl: StlEncoding,
}

impl Default for WriteOptions {
    fn default() -> Self {
        WriteOptions {
            ply: PlyEncoding::BinaryLittleEndian,
            stl: StlEncoding::Binary,
        }
    }
}

/// Read a surface mesh; the format comes from the extension.
///
/// # Errors
/// [`Error::Io`] when the file cannot be read, [`Error::UnsupportedFormat`], or [`Error::Parse`]
/// naming the line or byte offset of the first problem.
pub fn read(path: &Path) -> Result<SurfaceMesh> {
    let format = Format::from_path(path)?;
    let bytes = fs::read(path).map_err(|e| Error::io(path, e))?;
    read_bytes(&bytes, format, path)
}

/// Parse a mesh held in memory; `path` is only used in error messages.
pub fn read_bytes(bytes: &[u8], format: Format, path: &Path) -> Result<SurfaceMesh> {
    match format {
        Format::Off => off::read(bytes, path),
        Format::Obj => obj::read(bytes, path),
        Format::Ply => ply::read(bytes, path),
        Format::Stl => stl::read(bytes, path),
    }
}

/// Write a surface mesh atomically; the format comes from the extension.
///
/// # Errors
/// [`Error::UnsupportedFormat`], [`Error::InvalidMesh`] for inconsistent arrays, or
/// [`Error::Io`]; on error the target file is untouched.
pub fn write(mesh: &SurfaceMesh, path: &Path, options: &WriteOptions) -> Result<()> {
    let format = Format::from_path(path)?;
    mesh.check_indices()?;
    write_atomic(path, |w| match format {
        Format::Off => off::write(mesh, w),
        Format::Obj => obj::write(mesh, w),
        Format::Ply => ply::write(mesh, w, options.ply),
        Format::Stl => stl::write(mesh, w, options.stl),
    })
}

/// Serialise a mesh into memory in `format`.
pub fn write_bytes(mesh: &SurfaceMesh, format: Format, options: &WriteOptions) -> Result<Vec<u8>> {
    mesh.check_indices()?;
    let mut out = Vec::new();
    let r = match format {
        Format::Off => off::write(mesh, &mut out),
        Format::Obj => obj::write(mesh, &mut out),
        Format::Ply => ply::write(mesh, &mut out, options.ply),
        Format::Stl => stl::write(mesh, &mut out, options.stl),
    };
    r.map_err(|e| Error::io(Path::new("<memory>"), e))?;
    Ok(out)
}

/// Run `body` on a buffered temporary file beside `path`, then rename it over `path`.
///
/// The temporary file is removed when `body` or the flush fails.
///
/// # Errors
/// [`Error::Io`] naming `path`.
pub fn write_atomic<F>(path: &Path, body: F) -> Result<()>
where
    F: FnOnce(&mut dyn Write) -> std::io::Result<()>,
{
    let tmp = temp_path_beside(path);
    let result = (|| -> std::io::Result<()> {
        let file = fs::File::create(&tmp)?;
        let mut w = BufWriter::with_capacity(1 << 20, file);
        body(&mut w)?;
        let file = w.into_inner().map_err(|e| e.into_error())?;
        file.sync_all()?;
        drop(file);
        fs::rename(&tmp, path)
    })();
    if let Err(e) = result {
        let _ = fs::remove_file(&tmp);
        return Err(Error::io(path, e));
    }
    Ok(())
}

fn temp_path_beside(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "mesh".into());
    let unique = format!(
        ".{}.{}.{}.tmp",
        name,
        std::process::id(),
        std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.subsec_nanos())
            .unwrap_or(0)
    );
    match path.parent() {
        Some(dir) if !dir.as_os_str().is_empty() => dir.join(unique),
        _ => PathBuf::from(unique),
    }
}
