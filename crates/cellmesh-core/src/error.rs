//! The one error type of the core.
//!
//! Every variant carries the data a user needs to find the problem: the file, the line or byte
//! offset, the face or vertex. The Python layer maps each variant to one exception class
//! (see `crates/cellmesh-py/src/error.rs`); nothing here ever panics on user input.

use std::fmt;
use std::path::PathBuf;

/// Where in a file a problem was found.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Location {
    /// No finer position is known than the file.
    File,
    /// A 1-based line number in a text file.
    Line(usize),
    /// A 0-based byte offset in a binary file.
    Byte(u64),
}

impl fmt::Display for Location {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Location::File => Ok(()),
            Location::Line(n) => write!(f, ", line {n}"),
            Location::Byte(n) => write!(f, ", byte {n}"),
        }
    }
}

/// Everything that can go wrong in cellmesh-core.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// The operating system refused to read or write a file.
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },

    /// A file is not valid in its format.
    #[error("{}{location}: {message}", path.display())]
    Parse {
        path: PathBuf,
        location: Location,
        message: String,
    },

    /// The file extension names no format this build can read or write.
    #[error("{}: unknown mesh format '{extension}' (native: .off .obj .ply .stl; others go through meshio in Python)", path.display())]
    UnsupportedFormat { path: PathBuf, extension: String },

    /// A face refers to a vertex that does not exist.
    #[error("face {face} refers to vertex {vertex} but the mesh has {n_vertices} vertices")]
    IndexOutOfRange {
        face: usize,
        vertex: u64,
        n_vertices: usize,
    },

    /// Arrays handed in do not fit together (wrong lengths, NaN coordinates where forbidden, ...).
    #[error("invalid mesh: {0}")]
    InvalidMesh(String),

    /// An option is out of its documented range.
    #[error("invalid argument: {0}")]
    InvalidArgument(String),
}

impl Error {
    /// A parse error at a position of a file.
    pub fn parse(path: &std::path::Path, location: Location, message: impl Into<String>) -> Self {
        Error::Parse {
            path: path.to_path_buf(),
            location,
            message: message.into(),
        }
    }

    /// An I/O error on a file.
    pub fn io(path: &std::path::Path, source: std::io::Error) -> Self {
        Error::Io {
            path: path.to_path_buf(),
            source,
        }
    }
}

/// The result type of cellmesh-core.
pub type Result<T, E = Error> = std::result::Result<T, E>;
