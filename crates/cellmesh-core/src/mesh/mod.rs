//! Mesh data structures and their topology.

pub mod halfedge;
pub mod markers;
pub mod surface;
pub mod tet;
pub mod topology;
pub mod weld;

pub use halfedge::{EdgeId, FaceId, HalfedgeId, HalfedgeMesh, SplitCheckpoint, VertexId};
pub use markers::{Marker, MarkerTable};
pub use surface::SurfaceMesh;
pub use tet::TetMesh;
pub use topology::{EdgeTable, VertexFaces};
