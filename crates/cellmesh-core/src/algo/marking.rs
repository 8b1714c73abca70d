//! Marking helpers: proximity of points to a traced patch mesh (for marking the faces of a
//! surface near it), the size of marked regions ([`region_measures`]) and the relabelling of
//! marker slivers narrower than the mesh can resolve ([`open_marker_slivers`]).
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

use crate::algo::bvh::{closest_point_on_segment, closest_point_on_triangle, Aabb, Bvh};
use crate::error::Error;
use crate::geometry::{add, cross, dist, norm, scale, sub, Vec3};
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

/// Component of every face through edges shared by two faces, named by its smallest face id.
pub(crate) fn edge_components(table: &EdgeTable, nf: usize) -> Vec<u32> {
    let mut parent: Vec<u32> = (0..nf as u32).collect();
    fn find(p: &mut [u32], mut x: u32) -> u32 {
        while p[x as usize] != x {
            p[x as usize] = p[p[x as usize] as usize];
            x = p[x as usize];
        }
        x
    }
    for e in 0..table.n_edges() {
        let fs = table.faces_of(e);
        if fs.len() == 2 {
            let (a, b) = (find(&mut parent, fs[0]), find(&mut parent, fs[1]));
            if a != b {
                parent[a.max(b) as usize] = a.min(b);
            }
        }
    }
    (0..nf as u32).map(|f| find(&mut parent, f)).collect()
}

/// What [`open_marker_slivers`] relabelled.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct SliverRelabelling {
    /// Faces whose marker changed.
    pub faces: usize,
    /// Their total area.
    pub area: f64,
}

/// Markers of `mesh` with the parts of marked regions narrower than `width` given to their
/// neighbours: a morphological opening of every marker region on the surface at radius
/// `width / 2`, measured from face centroids.
///
/// A face is *eroded* when its centroid lies within `width / 2` of a marker-boundary edge of its
/// own region (an edge between a face of its marker and one of another, same component); it is
/// *restored* when its centroid lies within `width / 2` of a non-eroded face of its marker and
/// component. Faces neither kept nor restored (slivers, specks and thin spurs of a region, and
/// the tips of its sharp convex corners) take the marker of the nearest face that keeps its own
/// (nearest along the face adjacency, by centroid distance; ties to the smaller face index).
/// A marker whose faces would all go is kept as it is, so no marker id is ever lost. Open
/// boundaries and creases play no part. The result does not depend on the number of threads.
///
/// `table` is the edge table of `mesh`. `width <= 0` changes nothing.
pub fn open_marker_slivers(
    mesh: &SurfaceMesh,
    table: &EdgeTable,
    width: f64,
) -> (Vec<i32>, SliverRelabelling) {
    let markers = &mesh.markers;
    let nf = mesh.n_faces();
    let mut out = markers.clone();
    let r = 0.5 * width;
    let boundary: Vec<usize> = (0..table.n_edges())
        .filter(|&e| {
            let fs = table.faces_of(e);
            fs.len() == 2 && markers[fs[0] as usize] != markers[fs[1] as usize]
        })
        .collect();
    if !(r > 0.0) || boundary.is_empty() {
        return (out, SliverRelabelling::default());
    }
    let component = edge_components(table, nf);
    let centroid: Vec<Vec3> = (0..nf)
        .map(|f| {
            let t = mesh.triangle(f);
            scale(add(add(t[0], t[1]), t[2]), 1.0 / 3.0)
        })
        .collect();
    let around = |p: Vec3| Aabb {
        min: sub(p, [r; 3]),
        max: add(p, [r; 3]),
    };
    let seg = |e: usize| {
        let [a, b] = table.edges[e];
        (mesh.positions[a as usize], mesh.positions[b as usize])
    };
    let segment_bvh = Bvh::build(
        &boundary
            .iter()
            .map(|&e| {
                let (a, b) = seg(e);
                Aabb::from_points(&[a, b])
            })
            .collect::<Vec<_>>(),
    );
    let eroded: Vec<bool> = (0..nf)
        .into_par_iter()
        .map(|f| {
            let (m, c, p) = (markers[f], component[f], centroid[f]);
            let mut hit = false;
            segment_bvh.for_each_in_box(&around(p), |i| {
                if hit {
                    return;
                }
                let e = boundary[i as usize];
                let fs = table.faces_of(e);
                if component[fs[0] as usize] != c
                    || (markers[fs[0] as usize] != m && markers[fs[1] as usize] != m)
                {
                    return;
                }
                let (a, b) = seg(e);
                hit = dist(p, closest_point_on_segment(p, a, b)) < r;
            });
            hit
        })
        .collect();
    if !eroded.iter().any(|&x| x) {
        return (out, SliverRelabelling::default());
    }
    let face_bvh = Bvh::of_faces(mesh);
    let mut gone: Vec<bool> = (0..nf)
        .into_par_iter()
        .map(|f| {
            if !eroded[f] {
                return false;
            }
            let (m, c, p) = (markers[f], component[f], centroid[f]);
            let mut restored = false;
            face_bvh.for_each_in_box(&around(p), |g| {
                let g = g as usize;
                if restored || eroded[g] || markers[g] != m || component[g] != c {
                    return;
                }
                restored = dist(p, closest_point_on_triangle(p, &mesh.triangle(g))) <= r;
            });
            !restored
        })
        .collect();
    // never lose a marker id
    let mut kept: std::collections::BTreeMap<i32, bool> = Default::default();
    for f in 0..nf {
        *kept.entry(markers[f]).or_insert(false) |= !gone[f];
    }
    for f in 0..nf {
        if !kept[&markers[f]] {
            gone[f] = false;
        }
    }
    // nearest kept face along the adjacency (Dijkstra from every kept face next to a gone one)
    #[derive(PartialEq)]
    struct Item(f64, u32);
    impl Eq for Item {}
    impl PartialOrd for Item {
        fn partial_cmp(&self, o: &Self) -> Option<std::cmp::Ordering> {
            Some(self.cmp(o))
        }
    }
    impl Ord for Item {
        fn cmp(&self, o: &Self) -> std::cmp::Ordering {
            // min-heap on (distance, face)
            o.0.total_cmp(&self.0).then(o.1.cmp(&self.1))
        }
    }
    let neighbours = |f: usize| {
        table.face_edges[f]
            .into_iter()
            .filter(|&e| e != NO_EDGE)
            .flat_map(|e| table.faces_of(e as usize).iter().copied())
            .filter(move |&g| g as usize != f)
    };
    let mut best = vec![f64::INFINITY; nf];
    let mut heap = std::collections::BinaryHeap::new();
    for f in 0..nf {
        if !gone[f] && neighbours(f).any(|g| gone[g as usize]) {
            best[f] = 0.0;
            heap.push(Item(0.0, f as u32));
        }
    }
    let mut settled = vec![false; nf];
    while let Some(Item(d, f)) = heap.pop() {
        let f = f as usize;
        if settled[f] {
            continue;
        }
        settled[f] = true;
        for g in neighbours(f) {
            let g = g as usize;
            if !gone[g] || settled[g] {
                continue;
            }
            let nd = d + dist(centroid[f], centroid[g]);
            if nd < best[g] {
                best[g] = nd;
                out[g] = out[f];
                heap.push(Item(nd, g as u32));
            }
        }
    }
    let mut change = SliverRelabelling::default();
    for f in 0..nf {
        if out[f] != markers[f] {
            let t = mesh.triangle(f);
            change.faces += 1;
            change.area += 0.5 * norm(cross(sub(t[1], t[0]), sub(t[2], t[0])));
        }
    }
    (out, change)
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

    /// An n×n grid of unit squares (two triangles each) in the plane z = 0, with the marker
    /// `mark(x, y)` of the square whose lower-left corner is (x, y).
    fn grid(n: u32, mark: impl Fn(u32, u32) -> i32) -> SurfaceMesh {
        let id = |x: u32, y: u32| y * (n + 1) + x;
        let positions = (0..=n)
            .flat_map(|y| (0..=n).map(move |x| [x as f64, y as f64, 0.0]))
            .collect();
        let (mut faces, mut markers) = (Vec::new(), Vec::new());
        for y in 0..n {
            for x in 0..n {
                faces.push([id(x, y), id(x + 1, y), id(x + 1, y + 1)]);
                faces.push([id(x, y), id(x + 1, y + 1), id(x, y + 1)]);
                markers.extend([mark(x, y); 2]);
            }
        }
        SurfaceMesh {
            positions,
            faces,
            markers,
            marker_table: MarkerTable::new(),
        }
    }

    #[test]
    fn slivers_go_to_their_neighbours_and_wide_regions_stay() {
        // marker 2: a strip one square wide (y = 5) and a 10×10 block; marker 1 elsewhere
        let mesh = grid(30, |x, y| {
            if y == 5 || ((15..25).contains(&x) && (15..25).contains(&y)) {
                2
            } else {
                1
            }
        });
        let table = EdgeTable::of(&mesh);
        let (out, change) = open_marker_slivers(&mesh, &table, 3.0);
        let strip = |f: usize| {
            mesh.faces[f].iter().all(|&v| {
                let y = mesh.positions[v as usize][1];
                (5.0..=6.0).contains(&y)
            })
        };
        // every strip face joins the background
        for f in 0..mesh.n_faces() {
            if strip(f) {
                assert_eq!(out[f], 1, "strip face {f}");
            }
        }
        // the block keeps all but the tips of its four corners
        let block_before = mesh.markers.iter().filter(|&&m| m == 2).count() - 60;
        let block_after = out.iter().filter(|&&m| m == 2).count();
        assert!(block_after <= block_before && block_after + 16 >= block_before);
        assert_eq!(change.faces, 60 + block_before - block_after);
        let changed_area: f64 = (0..mesh.n_faces())
            .filter(|&f| out[f] != mesh.markers[f])
            .count() as f64
            * 0.5;
        assert!((change.area - changed_area).abs() < 1e-12);
        // nothing changes at width 0, or when every region is wide
        assert_eq!(open_marker_slivers(&mesh, &table, 0.0).0, mesh.markers);
        let (again, none) = open_marker_slivers(&mesh, &table, 0.5);
        assert_eq!((again, none.faces), (mesh.markers.clone(), 0));
    }

    #[test]
    fn a_marker_that_is_only_a_sliver_is_kept() {
        let mesh = grid(12, |_, y| if y == 6 { 7 } else { 1 });
        let table = EdgeTable::of(&mesh);
        let (out, change) = open_marker_slivers(&mesh, &table, 3.0);
        assert_eq!(out, mesh.markers);
        assert_eq!(change.faces, 0);
    }
}
