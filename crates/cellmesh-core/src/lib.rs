//! cellmesh-core: surface and tetrahedral meshes for cell biology, in pure Rust.
//!
//! - [`mesh`]: [`mesh::SurfaceMesh`] (per-face markers and a marker table), [`mesh::TetMesh`],
//!   adjacency built on demand, exact welding.
//! - [`io`]: native OFF, OBJ, PLY and STL readers and writers with errors that name the file and
//!   line or byte offset; atomic writes.
//! - [`algo`]: validation, quality metrics, self-intersection detection.
//! - [`shapes`]: analytic test meshes.
//!
//! The crate never prints and never panics on user input: every fallible call returns
//! [`Result`] with an [`Error`] that carries the element or file position.

pub mod algo;
pub mod error;
pub mod geometry;
pub mod io;
pub mod mesh;
pub mod shapes;

pub use error::{Error, Location, Result};
pub use mesh::{MarkerTable, SurfaceMesh, TetMesh};
