//! Remeshed flat walls in planes that are not axis-aligned are left decidable for
//! floating-point intersection tests (no face pair coplanar within rounding).

use cellmesh_core::algo::coplanar::coplanar_pairs;
use cellmesh_core::algo::intersection::self_intersecting_pairs;
use cellmesh_core::algo::remeshing::{remesh, RemeshOptions};
use cellmesh_core::SurfaceMesh;

#[test]
fn remeshed_diagonal_walls_have_no_coplanar_pairs_left() {
    // a box whose four side walls lie in the planes x ± y = const, off the origin
    let c = 5.0;
    let mut positions = Vec::new();
    for z in [0.0, 4.0] {
        for (x, y) in [(c, 0.0), (0.0, c), (-c, 0.0), (0.0, -c)] {
            positions.push([x + 3.3, y + 3.3, z]);
        }
    }
    let mut faces = vec![[0, 2, 1], [0, 3, 2], [4, 5, 6], [4, 6, 7]];
    for i in 0..4u32 {
        let j = (i + 1) % 4;
        faces.push([i, j, 4 + j]);
        faces.push([i, 4 + j, 4 + i]);
    }
    let input = SurfaceMesh::new(positions, faces).unwrap();
    let options = RemeshOptions {
        target_edge_length: Some(0.5),
        feature_angle: Some(60.0),
        ..Default::default()
    };
    let (out, report) = remesh(&input, &options).unwrap();
    assert!(report.coplanar_pairs_separated > 0);
    assert!(report.coplanar_vertices_moved > 0);
    assert!(coplanar_pairs(&out, 1e-10).is_empty());
    assert!(self_intersecting_pairs(&out).is_empty());
    // the moves are far below anything the tolerance sees
    assert!(report.max_deviation <= report.tolerance);
}
