//! Tetrahedral meshes with region markers and marked boundary faces.

use super::markers::MarkerTable;
use crate::error::{Error, Result};

/// A tetrahedral mesh.
///
/// # Conventions
/// - `tets[t] = [a, b, c, d]` is positively oriented: `(b − a) · ((c − a) × (d − a)) > 0`.
/// - `regions[t]` is the region marker of tet `t` (by default 1 is the outermost region).
/// - `boundary_faces[i]` is a marked triangle of the mesh (outer boundary or an interface between
///   regions) with facet marker `boundary_markers[i]`.
/// - `region_table` and `boundary_table` name the ids.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TetMesh {
    pub positions: Vec<[f64; 3]>,
    pub tets: Vec<[u32; 4]>,
    pub regions: Vec<i32>,
    pub boundary_faces: Vec<[u32; 3]>,
    pub boundary_markers: Vec<i32>,
    pub region_table: MarkerTable,
    pub boundary_table: MarkerTable,
}

impl TetMesh {
    /// Number of vertices.
    pub fn n_vertices(&self) -> usize {
        self.positions.len()
    }

    /// Number of tetrahedra.
    pub fn n_tets(&self) -> usize {
        self.tets.len()
    }

    /// Check that the arrays fit together.
    ///
    /// # Errors
    /// [`Error::InvalidMesh`] naming the first mismatch or out-of-range index.
    pub fn check_indices(&self) -> Result<()> {
        if self.regions.len() != self.tets.len() {
            return Err(Error::InvalidMesh(format!(
                "{} region markers for {} tets",
                self.regions.len(),
                self.tets.len()
            )));
        }
        if self.boundary_markers.len() != self.boundary_faces.len() {
            return Err(Error::InvalidMesh(format!(
                "{} boundary markers for {} boundary faces",
                self.boundary_markers.len(),
                self.boundary_faces.len()
            )));
        }
        let n = self.positions.len();
        for (ti, t) in self.tets.iter().enumerate() {
            if let Some(&v) = t.iter().find(|&&v| v as usize >= n) {
                return Err(Error::InvalidMesh(format!(
                    "tet {ti} refers to vertex {v} but the mesh has {n} vertices"
                )));
            }
        }
        for (fi, f) in self.boundary_faces.iter().enumerate() {
            if let Some(&v) = f.iter().find(|&&v| v as usize >= n) {
                return Err(Error::InvalidMesh(format!(
                    "boundary face {fi} refers to vertex {v} but the mesh has {n} vertices"
                )));
            }
        }
        Ok(())
    }
}
