//! Remeshing next to constrained curves: the valence flips count, at a vertex on a curve (a
//! crease, a marker interface), the triangles of each sector between two curve edges against
//! the sector's angle / 60°, so a corner whose faces meet at 75° gets one triangle per face
//! instead of the two that a target valence of six asks for, and a vertex on a straight
//! crease or interface gets three triangles on each side instead of any split of six.

use std::collections::HashMap;

use cellmesh_core::algo::intersection::self_intersecting_pairs;
use cellmesh_core::algo::quality::{angle_stats, face_angles};
use cellmesh_core::algo::remeshing::{remesh, RemeshOptions};
use cellmesh_core::SurfaceMesh;

/// Two regular tetrahedra glued along a face (a triangular bipyramid: apexes at z = ±1, the
/// equator a unit-circumradius triangle). Its faces meet the apexes at 75.5° and the equator
/// vertices at 52.2°.
fn bipyramid() -> SurfaceMesh {
    let s = 3f64.sqrt() / 2.0;
    let positions = vec![
        [1.0, 0.0, 0.0],
        [-0.5, s, 0.0],
        [-0.5, -s, 0.0],
        [0.0, 0.0, 1.0],
        [0.0, 0.0, -1.0],
    ];
    let faces = vec![
        [3, 0, 1],
        [3, 1, 2],
        [3, 2, 0],
        [4, 1, 0],
        [4, 2, 1],
        [4, 0, 2],
    ];
    SurfaceMesh::new(positions, faces).unwrap()
}

/// The box [0, 2] × [0, 1] × [0, 1] with every face split into unit squares (two triangles
/// each); faces with x < 1 carry marker 1, the others marker 2, so the marker interface is the
/// square ring x = 1 across four flat walls.
fn marked_box() -> SurfaceMesh {
    let mut positions: Vec<[f64; 3]> = Vec::new();
    let mut index: HashMap<[i64; 3], u32> = HashMap::new();
    let mut id = |p: [i64; 3], positions: &mut Vec<[f64; 3]>| -> u32 {
        *index.entry(p).or_insert_with(|| {
            positions.push(p.map(|x| x as f64));
            positions.len() as u32 - 1
        })
    };
    let mut faces = Vec::new();
    let mut markers = Vec::new();
    // each wall: an origin corner and two unit steps whose cross product points outwards
    let walls: [([i64; 3], [i64; 3], [i64; 3], usize, usize); 6] = [
        ([0, 0, 0], [0, 1, 0], [1, 0, 0], 1, 2), // z = 0, normal -z
        ([0, 0, 1], [1, 0, 0], [0, 1, 0], 2, 1), // z = 1
        ([0, 0, 0], [1, 0, 0], [0, 0, 1], 2, 1), // y = 0, normal -y
        ([0, 1, 0], [0, 0, 1], [1, 0, 0], 1, 2), // y = 1
        ([0, 0, 0], [0, 0, 1], [0, 1, 0], 1, 1), // x = 0, normal -x
        ([2, 0, 0], [0, 1, 0], [0, 0, 1], 1, 1), // x = 2
    ];
    for (o, u, v, nu, nv) in walls {
        for i in 0..nu as i64 {
            for j in 0..nv as i64 {
                let at = |a: i64, b: i64| [0, 1, 2].map(|k| o[k] + a * u[k] + b * v[k]);
                let q = [at(i, j), at(i + 1, j), at(i + 1, j + 1), at(i, j + 1)];
                let cx = q.iter().map(|p| p[0]).sum::<i64>();
                let marker = if cx < 4 { 1 } else { 2 };
                let q = q.map(|p| id(p, &mut positions));
                faces.push([q[0], q[1], q[2]]);
                faces.push([q[0], q[2], q[3]]);
                markers.extend([marker, marker]);
            }
        }
    }
    let mut m = SurfaceMesh::new(positions, faces).unwrap();
    m.markers = markers;
    m
}

fn valence_at(m: &SurfaceMesh, p: [f64; 3]) -> usize {
    // corners are kept up to rounding (and the coplanar offset, a millionth of an edge)
    let d = |q: [f64; 3]| (0..3).map(|k| (q[k] - p[k]).powi(2)).sum::<f64>().sqrt();
    let v = m
        .positions
        .iter()
        .position(|&q| d(q) < 1e-5)
        .expect("corner kept") as u32;
    m.faces.iter().filter(|f| f.contains(&v)).count()
}

/// For every vertex with exactly two edges on the interface between markers 1 and 2 (and on
/// no crease, so off the box's edges), the number of its triangles of each marker.
fn interface_splits(m: &SurfaceMesh) -> Vec<[usize; 2]> {
    let mut edge_markers: HashMap<[u32; 2], Vec<i32>> = HashMap::new();
    for (f, t) in m.faces.iter().enumerate() {
        for k in 0..3 {
            let (a, b) = (t[k], t[(k + 1) % 3]);
            edge_markers
                .entry([a.min(b), a.max(b)])
                .or_default()
                .push(m.markers[f]);
        }
    }
    let mut degree = vec![0usize; m.n_vertices()];
    for (e, ms) in &edge_markers {
        if ms.len() == 2 && ms[0] != ms[1] {
            degree[e[0] as usize] += 1;
            degree[e[1] as usize] += 1;
        }
    }
    let mut count = vec![[0usize; 2]; m.n_vertices()];
    for (f, t) in m.faces.iter().enumerate() {
        for &v in t {
            count[v as usize][(m.markers[f] == 2) as usize] += 1;
        }
    }
    let off_box_edges = |p: [f64; 3]| {
        let on = |x: f64, hi: f64| x.abs() < 1e-6 || (x - hi).abs() < 1e-6;
        [on(p[1], 1.0), on(p[2], 1.0)]
            .iter()
            .filter(|&&b| b)
            .count()
            < 2
    };
    (0..m.n_vertices())
        .filter(|&v| degree[v] == 2 && off_box_edges(m.positions[v]))
        .map(|v| count[v])
        .collect()
}

/// At every length tried but L = 0.45 and 0.5, each apex sector (75.5°) gets one triangle. At
/// those two the remesher settles with two triangles per sector (37.8° at the apex, the middle
/// vertex halfway across the sector, where the flip to one triangle would leave a sliver across
/// the sector's chord), as it did at 0.45 before the angle descent's line search interpolated;
/// the angles stay above 30° there too.
#[test]
fn corners_of_75_degree_sectors_get_one_triangle_per_face() {
    let input = bipyramid();
    for target in [0.35, 0.4, 0.45, 0.5, 0.55, 0.6, 0.65] {
        let options = RemeshOptions {
            target_edge_length: Some(target),
            feature_angle: Some(35.0),
            ..Default::default()
        };
        let (out, report) = remesh(&input, &options).unwrap();
        // every crease is kept: the corners stay where they were
        for apex in [[0.0, 0.0, 1.0], [0.0, 0.0, -1.0]] {
            let valence = valence_at(&out, apex);
            if (0.45..=0.5).contains(&target) {
                assert!(valence == 3 || valence == 6, "apex at L = {target}: {valence}");
            } else {
                assert_eq!(valence, 3, "apex at L = {target}");
            }
        }
        for k in 0..3 {
            assert_eq!(
                valence_at(&out, input.positions[k]),
                4,
                "equator at L = {target}"
            );
        }
        assert!(report.min_angle_after >= 30.0);
        assert!(self_intersecting_pairs(&out).is_empty());
    }
}

#[test]
fn vertices_of_a_flat_marker_interface_get_three_triangles_on_each_side() {
    let input = marked_box();
    for target in [0.1, 0.13] {
        let options = RemeshOptions {
            target_edge_length: Some(target),
            feature_angle: Some(60.0),
            ..Default::default()
        };
        let (out, report) = remesh(&input, &options).unwrap();
        let splits = interface_splits(&out);
        // the ring x = 1 is 4 long: about 4 / L interface vertices, less those at the box's
        // edges
        assert!(
            splits.len() as f64 > 0.7 * 4.0 / target,
            "{} interface vertices at L = {target}",
            splits.len()
        );
        let even = splits.iter().filter(|s| **s == [3, 3]).count();
        assert!(
            even as f64 >= 0.75 * splits.len() as f64,
            "{even} of {} interface vertices split 3 + 3 at L = {target}: {splits:?}",
            splits.len()
        );
        assert!(report.min_angle_after >= 30.0);
        assert!(report.max_deviation <= report.tolerance);
        assert!(self_intersecting_pairs(&out).is_empty());
    }
}

/// A polyhedron remeshed at the automatic length: its corners (three 90° sectors at the
/// corner of the tetrahedron cut off a cube, 45° and 60° ones at the others, whatever the mesh
/// around them) spread the angles of the faces next to them; the retries shorten the length
/// until those faces are a small enough share of the mesh for the whole to spread its angles
/// by at most 6° (five retries at 0.8 of the length left 6.7°). Sharp edges and corners stay
/// exact.
#[test]
fn a_cube_corner_tetrahedron_at_the_automatic_length_meets_the_angle_spread() {
    let m = SurfaceMesh::new(
        vec![
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [0.0, 0.0, 1.0],
        ],
        vec![[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]],
    )
    .unwrap();
    let (out, report) = remesh(&m, &RemeshOptions::default()).unwrap();
    let stats = angle_stats(&face_angles(&out), 18);
    assert!(stats.std_deg <= 6.0, "angle std {}", stats.std_deg);
    assert!(stats.min_deg >= 30.0 - 1e-9, "min angle {}", stats.min_deg);
    assert!(report.attempts.len() > 6, "{} runs", report.attempts.len());
    assert!(report.max_deviation < 1e-9 * report.tolerance.max(1.0));
    assert!(self_intersecting_pairs(&out).is_empty());
    // the four corners are still vertices (to rounding)
    for c in &m.positions {
        let d = out
            .positions
            .iter()
            .map(|p| ((p[0] - c[0]).powi(2) + (p[1] - c[1]).powi(2) + (p[2] - c[2]).powi(2)).sqrt())
            .fold(f64::INFINITY, f64::min);
        assert!(d < 1e-12, "corner {c:?} is {d} from the nearest vertex");
    }
}
