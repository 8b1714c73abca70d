//! Marking helpers: proximity of points to a traced patch mesh (for marking the faces of a
//! surface near it) and the size of marked regions ([`region_measures`]).
//!
//! A post-synaptic density (PSD) is often traced as its own small, open patch mesh next to the
//! plasma membrane. The membrane's faces "under" the patch are those whose centroid lies close to
//! the patch *and* whose closest point on the patch is not on the patch's border: points beyond
//! the rim project onto the border curve, so testing the closest feature (not a distance band)
//! keeps the marked region from spilling into a rim band around the patch.
//!
//! # Conventions
//! - The border of the patch is the set of its edges used by exactly one face, and their vertices.
//! - A closest point is *on the border* when it lies on a border edge or is a border vertex. The
//!   closest feature is found exactly (Voronoi regions of the triangle's corners, edges and
//!   face); "lies on" allows a relative rounding slack of `1e-9` of the edge length.

use rayon::prelude::*;
use serde::Serialize;

use crate::algo::bvh::{closest_point_on_segment, Bvh};
use crate::error::Error;
use crate::geometry::{dist, Vec3};
use crate::mesh::surface::SurfaceMesh;
use crate::mesh::topology::{EdgeTable, NO_EDGE};

/// The closest point of a patch to one query point.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PatchProximity {
    /// Distance from the query point to the patch.
    pub distance: f64,
    /// The patch face holding the closest point.
    pub face: u32,
    /// The closest point.
    pub point: Vec3,
    /// True when the closest point lies on the patch's border (an edge used by one face, or a
    /// vertex of such an edge).
    pub on_border: bool,
}

/// Relative slack for "the closest point lies on this edge / is this vertex".
const ON_FEATURE_SLACK: f64 = 1e-9;

/// Closest point on `patch` to every point of `points`, with a flag telling whether it lies on
/// the patch's border (see the module documentation). `out[i]` answers `points[i]`; the order
/// and the values do not depend on the number of threads.
///
/// # Errors
/// [`Error::InvalidArgument`] when the patch has no face, and [`Error::IndexOutOfRange`] when a
/// patch face refers to a missing vertex.
pub fn closest_points_on_patch(
    patch: &SurfaceMesh,
    points: &[Vec3],
) -> Result<Vec<PatchProximity>, Error> {
    patch.check_indices()?;
    if patch.faces.is_empty() {
        return Err(Error::InvalidArgument(
            "the patch mesh has no faces".to_string(),
        ));
    }
    let edges = EdgeTable::of(patch);
    let border_edge: Vec<bool> = (0..edges.n_edges()).map(|e| edges.is_boundary(e)).collect();
    let mut border_vertex = vec![false; patch.positions.len()];
    for (e, &[a, b]) in edges.edges.iter().enumerate() {
        if border_edge[e] {
            border_vertex[a as usize] = true;
            border_vertex[b as usize] = true;
        }
    }
    let bvh = Bvh::of_faces(patch);
    let answers: Vec<Option<PatchProximity>> = points
        .par_iter()
        .map(|&p| {
            let c = bvh.closest_point_on_mesh(patch, p)?;
            let f = c.face as usize;
            let tri = patch.faces[f];
            let corners = tri.map(|v| patch.positions[v as usize]);
            let mut on_border = false;
            for i in 0..3 {
                let (a, b) = (corners[i], corners[(i + 1) % 3]);
                let slack = ON_FEATURE_SLACK * dist(a, b).max(f64::MIN_POSITIVE);
                if border_vertex[tri[i] as usize] && dist(c.point, a) <= slack {
                    on_border = true;
                }
                let e = edges.face_edges[f][i];
                if e != NO_EDGE
                    && border_edge[e as usize]
                    && dist(c.point, closest_point_on_segment(c.point, a, b)) <= slack
                {
                    on_border = true;
                }
            }
            Some(PatchProximity {
                distance: c.squared_distance.sqrt(),
                face: c.face,
                point: c.point,
                on_border,
            })
        })
        .collect();
    answers
        .into_iter()
        .enumerate()
        .map(|(i, a)| {
            a.ok_or_else(|| {
                Error::InvalidArgument(format!(
                    "query point {i} has no closest point on the patch (non-finite coordinates?)"
                ))
            })
        })
        .collect()
}

/// Size of one marked region: faces, area and boundary length (mesh units).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct RegionMeasure {
    /// The marker id.
    pub id: i32,
    /// Number of faces carrying it.
    pub faces: usize,
    /// Their summed area.
    pub area: f64,
    /// Length of the region's border: every edge with a face of the region on one side and a
    /// face of another marker, or no face, on the other.
    pub boundary_length: f64,
}

/// [`RegionMeasure`] of every non-zero marker of `mesh`, by ascending id. Linear time (one edge
/// table); sums run in face and edge order, so the result does not depend on the thread count.
///
/// # Errors
/// [`Error::IndexOutOfRange`] when a face refers to a missing vertex.
pub fn region_measures(mesh: &SurfaceMesh) -> Result<Vec<RegionMeasure>, Error> {
    mesh.check_indices()?;
    let mut by_id: std::collections::BTreeMap<i32, RegionMeasure> = Default::default();
    for (f, &id) in mesh.faces.iter().zip(&mesh.markers) {
        if id == 0 {
            continue;
        }
        let [a, b, c] = f.map(|v| mesh.positions[v as usize]);
        let area = crate::geometry::triangle_area(a, b, c);
        let r = by_id.entry(id).or_insert(RegionMeasure {
            id,
            faces: 0,
            area: 0.0,
            boundary_length: 0.0,
        });
        r.faces += 1;
        r.area += area;
    }
    if by_id.is_empty() {
        return Ok(Vec::new());
    }
    let edges = EdgeTable::of(mesh);
    let mut distinct: Vec<i32> = Vec::with_capacity(4);
    for (e, &[a, b]) in edges.edges.iter().enumerate() {
        let faces = edges.faces_of(e);
        distinct.clear();
        for &f in faces {
            let m = mesh.markers[f as usize];
            if !distinct.contains(&m) {
                distinct.push(m);
            }
        }
        if faces.len() > 1 && distinct.len() == 1 {
            continue;
        }
        let length = dist(mesh.positions[a as usize], mesh.positions[b as usize]);
        for &m in &distinct {
            if let Some(r) = by_id.get_mut(&m) {
                r.boundary_length += length;
            }
        }
    }
    Ok(by_id.into_values().collect())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::MarkerTable;

    /// A flat square [0,2]² split into 8 triangles around the centre vertex (1, 1).
    fn square() -> SurfaceMesh {
        let positions = vec![
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [2.0, 0.0, 0.0],
            [2.0, 1.0, 0.0],
            [2.0, 2.0, 0.0],
            [1.0, 2.0, 0.0],
            [0.0, 2.0, 0.0],
            [0.0, 1.0, 0.0],
            [1.0, 1.0, 0.0],
        ];
        let faces = (0..8u32).map(|i| [i, (i + 1) % 8, 8]).collect::<Vec<_>>();
        SurfaceMesh {
            markers: vec![0; faces.len()],
            positions,
            faces,
            marker_table: MarkerTable::new(),
        }
    }

    #[test]
    fn above_the_interior_is_not_on_the_border() {
        let q = closest_points_on_patch(&square(), &[[0.7, 1.3, 0.5], [1.0, 1.0, -2.0]]).unwrap();
        assert!(q.iter().all(|a| !a.on_border));
        assert!((q[0].distance - 0.5).abs() < 1e-12);
        assert!((q[1].distance - 2.0).abs() < 1e-12);
    }

    #[test]
    fn beyond_the_rim_is_on_the_border() {
        // beside an edge, beyond a corner, and exactly above the border
        let pts = [[2.5, 1.2, 0.1], [-0.5, -0.5, 0.0], [1.3, 0.0, 0.4]];
        let q = closest_points_on_patch(&square(), &pts).unwrap();
        assert!(q.iter().all(|a| a.on_border), "{q:?}");
        assert!((q[0].distance - (0.25f64 + 0.01).sqrt()).abs() < 1e-12);
        assert_eq!(q[1].point, [0.0, 0.0, 0.0]);
    }

    #[test]
    fn closed_patch_has_no_border() {
        let sphere = crate::shapes::icosphere(1.0, 2);
        let q = closest_points_on_patch(&sphere, &[[3.0, 0.0, 0.0], [0.0, 0.1, 0.2]]).unwrap();
        assert!(q.iter().all(|a| !a.on_border));
    }

    #[test]
    fn region_of_half_the_square() {
        // the four faces with centroid y < 1 marked 5: area 2; border: 4 on the square's rim
        // and the two unit edges to the centre
        let mut sq = square();
        for f in 0..8 {
            let c = sq.faces[f].map(|v| sq.positions[v as usize][1]);
            if c.iter().sum::<f64>() / 3.0 < 1.0 {
                sq.markers[f] = 5;
            }
        }
        let r = region_measures(&sq).unwrap();
        assert_eq!(r.len(), 1);
        assert_eq!((r[0].id, r[0].faces), (5, 4));
        assert!((r[0].area - 2.0).abs() < 1e-12);
        assert!((r[0].boundary_length - 6.0).abs() < 1e-12, "{r:?}");
        assert!(region_measures(&square()).unwrap().is_empty());
    }

    #[test]
    fn empty_patch_is_an_error() {
        let mut p = square();
        p.faces.clear();
        p.markers.clear();
        assert!(matches!(
            closest_points_on_patch(&p, &[[0.0; 3]]),
            Err(Error::InvalidArgument(_))
        ));
    }
}
