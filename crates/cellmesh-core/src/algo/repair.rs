//! Repair operations that make a mesh usable by the conditioning algorithms.
//!
//! [`orient`] makes the orientation of every edge-connected piece consistent, and outward for
//! closed pieces. (Welding, degenerate and duplicate faces, non-manifold splitting and
//! self-intersection removal join this module with the repair pipeline.)

use super::validate::orient_pieces;
use crate::error::Result;
use crate::geometry::{cross, dot, sub};
use crate::mesh::{EdgeTable, SurfaceMesh};

/// Options of [`orient`].
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct OrientOptions {
    /// Turn closed pieces so that their normals point out of the enclosed volume (positive signed
    /// volume). Default true. Open pieces keep the orientation most of their faces had.
    pub outward: bool,
}

impl Default for OrientOptions {
    fn default() -> Self {
        OrientOptions { outward: true }
    }
}

/// What [`orient`] did.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct OrientReport {
    /// Faces whose vertex order was reversed.
    pub faces_flipped: usize,
    /// Edge-connected pieces (connected through edges with exactly two faces).
    pub pieces: usize,
    /// Pieces that cannot be oriented (Möbius-like); their faces are left as they were.
    pub non_orientable_pieces: usize,
}

/// Orient every edge-connected piece consistently; closed pieces outward (see [`OrientOptions`]).
///
/// Pieces are connected through edges with exactly two faces, so a non-manifold edge separates
/// pieces. Markers and the marker table are kept; vertices are untouched.
///
/// # Errors
/// [`crate::Error::IndexOutOfRange`] / [`crate::Error::InvalidMesh`] from
/// [`SurfaceMesh::check_indices`].
///
/// # Examples
/// ```
/// use cellmesh_core::algo::repair::{orient, OrientOptions};
/// let mut m = cellmesh_core::shapes::icosphere(1.0, 1);
/// for f in &mut m.faces { f.swap(1, 2); } // inside out
/// let (out, report) = orient(&m, &OrientOptions::default()).unwrap();
/// assert_eq!(report.faces_flipped, 80);
/// assert_eq!(out, cellmesh_core::shapes::icosphere(1.0, 1));
/// ```
pub fn orient(mesh: &SurfaceMesh, options: &OrientOptions) -> Result<(SurfaceMesh, OrientReport)> {
    mesh.check_indices()?;
    let edges = EdgeTable::of(mesh);
    let (mut flip, piece, orientable, _) = orient_pieces(&mesh.faces, &edges);
    let n_pieces = orientable.len();
    // closed pieces: every edge of the piece has exactly two faces
    let mut closed = vec![true; n_pieces];
    for e in 0..edges.n_edges() {
        if edges.valence(e) != 2 {
            for &f in edges.faces_of(e) {
                closed[piece[f as usize] as usize] = false;
            }
        }
    }
    let centre = mesh
        .bounding_box()
        .map(|(lo, hi)| [(lo[0] + hi[0]) / 2.0, (lo[1] + hi[1]) / 2.0, (lo[2] + hi[2]) / 2.0])
        .unwrap_or([0.0; 3]);
    let mut volume = vec![0.0f64; n_pieces];
    let mut flipped_count = vec![0usize; n_pieces];
    let mut size = vec![0usize; n_pieces];
    for (fi, f) in mesh.faces.iter().enumerate() {
        let p = piece[fi] as usize;
        let [a, b, c] = [0, 1, 2].map(|k| sub(mesh.positions[f[k] as usize], centre));
        let v = dot(a, cross(b, c)) / 6.0;
        volume[p] += if flip[fi] { -v } else { v };
        flipped_count[p] += flip[fi] as usize;
        size[p] += 1;
    }
    // per piece, whether to reverse the whole propagated orientation
    let reverse: Vec<bool> = (0..n_pieces)
        .map(|p| {
            if !orientable[p] {
                false
            } else if options.outward && closed[p] {
                volume[p] < 0.0
            } else {
                2 * flipped_count[p] > size[p]
            }
        })
        .collect();
    let mut out = mesh.clone();
    let mut report = OrientReport {
        pieces: n_pieces,
        non_orientable_pieces: orientable.iter().filter(|o| !**o).count(),
        ..Default::default()
    };
    for (fi, f) in out.faces.iter_mut().enumerate() {
        let p = piece[fi] as usize;
        if !orientable[p] {
            flip[fi] = false;
        }
        if flip[fi] ^ reverse[p] && orientable[p] {
            f.swap(1, 2);
            report.faces_flipped += 1;
        }
    }
    Ok((out, report))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::algo::validate::analyze;
    use crate::shapes;

    #[test]
    fn scrambled_torus_becomes_consistent_and_outward() {
        let t = shapes::torus(2.0, 0.5, 24, 12);
        let mut m = t.clone();
        for (i, f) in m.faces.iter_mut().enumerate() {
            if i % 3 == 0 {
                f.swap(0, 1);
            }
        }
        assert!(analyze(&m).unwrap().n_inconsistently_oriented_edges > 0);
        let (out, r) = orient(&m, &OrientOptions::default()).unwrap();
        let same_up_to_rotation = |a: [u32; 3], b: [u32; 3]| {
            (0..3).any(|k| a == [b[k], b[(k + 1) % 3], b[(k + 2) % 3]])
        };
        assert!(out.faces.iter().zip(&t.faces).all(|(a, b)| same_up_to_rotation(*a, *b)));
        assert_eq!(r.faces_flipped, t.n_faces().div_ceil(3));
        assert_eq!(analyze(&out).unwrap().n_inconsistently_oriented_edges, 0);
    }

    #[test]
    fn open_piece_keeps_majority_orientation() {
        let c = shapes::open_cone(1.0, 1.0, 10);
        let mut m = c.clone();
        m.faces[3].swap(1, 2);
        let (out, r) = orient(&m, &OrientOptions::default()).unwrap();
        assert_eq!(out, c);
        assert_eq!(r.faces_flipped, 1);
    }
}
