//! Triangle surface meshes with one integer marker per face.

use super::markers::MarkerTable;
use crate::error::{Error, Result};

/// A triangle surface mesh.
///
/// # Conventions
/// - `positions[v]` is the position of vertex `v` (f64, in the file's length unit).
/// - `faces[f] = [a, b, c]` lists vertex ids counter-clockwise seen from outside: the normal is
///   `(b − a) × (c − a)` and points out of the enclosed volume when the mesh is oriented outward.
/// - `markers[f]` is the boundary marker of face `f`; 0 means unmarked. `markers.len() == faces.len()`.
/// - `marker_table` names some of the marker ids (e.g. `11 ↔ PSD`).
///
/// Fields are public so algorithms can work on the arrays directly; [`SurfaceMesh::check_indices`]
/// re-establishes the invariants (lengths match, indices in range) after outside edits, and every
/// public algorithm calls it before trusting the arrays.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SurfaceMesh {
    pub positions: Vec<[f64; 3]>,
    pub faces: Vec<[u32; 3]>,
    pub markers: Vec<i32>,
    pub marker_table: MarkerTable,
}

impl SurfaceMesh {
    /// A mesh with every face marked 0. Fails when a face refers to a missing vertex.
    ///
    /// # Errors
    /// [`Error::IndexOutOfRange`] naming the first bad face.
    ///
    /// # Examples
    /// ```
    /// use cellmesh_core::mesh::SurfaceMesh;
    /// let m = SurfaceMesh::new(
    ///     vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
    ///     vec![[0, 1, 2]],
    /// ).unwrap();
    /// assert_eq!(m.n_faces(), 1);
    /// assert!(SurfaceMesh::new(vec![[0.0; 3]], vec![[0, 1, 2]]).is_err());
    /// ```
    pub fn new(positions: Vec<[f64; 3]>, faces: Vec<[u32; 3]>) -> Result<Self> {
        let markers = vec![0; faces.len()];
        Self::with_markers(positions, faces, markers)
    }

    /// A mesh with given face markers.
    ///
    /// # Errors
    /// [`Error::InvalidMesh`] when `markers.len() != faces.len()`, [`Error::IndexOutOfRange`] for
    /// a face that refers to a missing vertex.
    pub fn with_markers(
        positions: Vec<[f64; 3]>,
        faces: Vec<[u32; 3]>,
        markers: Vec<i32>,
    ) -> Result<Self> {
        let mesh = SurfaceMesh {
            positions,
            faces,
            markers,
            marker_table: MarkerTable::new(),
        };
        mesh.check_indices()?;
        Ok(mesh)
    }

    /// Number of vertices (including any that no face uses).
    pub fn n_vertices(&self) -> usize {
        self.positions.len()
    }

    /// Number of faces.
    pub fn n_faces(&self) -> usize {
        self.faces.len()
    }

    /// Check that the arrays fit together: one marker per face, every index in range.
    ///
    /// # Errors
    /// [`Error::InvalidMesh`] or [`Error::IndexOutOfRange`] naming the first problem.
    pub fn check_indices(&self) -> Result<()> {
        if self.markers.len() != self.faces.len() {
            return Err(Error::InvalidMesh(format!(
                "{} markers for {} faces: give one marker per face",
                self.markers.len(),
                self.faces.len()
            )));
        }
        let n = self.positions.len();
        for (fi, f) in self.faces.iter().enumerate() {
            for &v in f {
                if v as usize >= n {
                    return Err(Error::IndexOutOfRange {
                        face: fi,
                        vertex: v as u64,
                        n_vertices: n,
                    });
                }
            }
        }
        Ok(())
    }

    /// The three corner positions of face `f`.
    #[inline]
    pub fn triangle(&self, f: usize) -> [[f64; 3]; 3] {
        let [a, b, c] = self.faces[f];
        [
            self.positions[a as usize],
            self.positions[b as usize],
            self.positions[c as usize],
        ]
    }

    /// Axis-aligned bounding box `(min, max)` of all vertices; `None` for an empty mesh.
    pub fn bounding_box(&self) -> Option<([f64; 3], [f64; 3])> {
        let first = *self.positions.first()?;
        let mut lo = first;
        let mut hi = first;
        for p in &self.positions {
            for k in 0..3 {
                lo[k] = lo[k].min(p[k]);
                hi[k] = hi[k].max(p[k]);
            }
        }
        Some((lo, hi))
    }

    /// Centre of [`Self::bounding_box`] (the origin for an empty mesh): a reference point near
    /// the surface for sums such as enclosed volumes, whose terms it keeps small when the
    /// coordinates are far from the origin.
    pub fn bounding_box_centre(&self) -> [f64; 3] {
        self.bounding_box()
            .map(|(lo, hi)| [0, 1, 2].map(|k| (lo[k] + hi[k]) / 2.0))
            .unwrap_or([0.0; 3])
    }
}
