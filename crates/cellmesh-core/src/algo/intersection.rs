//! Self-intersection detection (to be implemented).

use crate::mesh::SurfaceMesh;

/// Faces that intersect a face they are not adjacent to, ascending.
pub fn self_intersecting_faces(mesh: &SurfaceMesh) -> Vec<u32> {
    let _ = mesh;
    Vec::new()
}
