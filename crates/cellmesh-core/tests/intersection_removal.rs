//! Tests of `algo::intersection_removal`: meshes built in code with exact expectations.

use std::collections::HashMap;

use cellmesh_core::algo::intersection::self_intersecting_pairs;
use cellmesh_core::algo::intersection_removal::{
    remove_self_intersections, ComponentContacts, Detection, IntersectionRemovalOptions,
    IntersectionRemovalReport, UnresolvedReason,
};
use cellmesh_core::algo::validate::{analyze, Analysis};
use cellmesh_core::mesh::SurfaceMesh;
use cellmesh_core::shapes::{icosphere, torus};
use cellmesh_core::Error;

/// `b` appended to `a` as one mesh (separate vertex arrays), `b` translated by `shift`.
fn union(a: &SurfaceMesh, b: &SurfaceMesh, shift: [f64; 3]) -> SurfaceMesh {
    let n = a.positions.len() as u32;
    let positions = a
        .positions
        .iter()
        .copied()
        .chain(
            b.positions
                .iter()
                .map(|p| [p[0] + shift[0], p[1] + shift[1], p[2] + shift[2]]),
        )
        .collect();
    let faces = a
        .faces
        .iter()
        .copied()
        .chain(b.faces.iter().map(|f| [f[0] + n, f[1] + n, f[2] + n]))
        .collect();
    let markers = a.markers.iter().chain(&b.markers).copied().collect();
    SurfaceMesh::with_markers(positions, faces, markers).unwrap()
}

/// A unit icosphere whose top vertex is pushed through the bottom of the sphere.
fn spiked_sphere() -> SurfaceMesh {
    let mut m = icosphere(1.0, 3);
    let top = (0..m.positions.len())
        .max_by(|&a, &b| m.positions[a][2].total_cmp(&m.positions[b][2]))
        .unwrap();
    m.positions[top] = [0.0, 0.0, -1.3];
    m
}

fn is_closed_manifold(m: &SurfaceMesh) -> bool {
    analyze(m).unwrap().is_closed_oriented_manifold()
}

/// The centroid of face `f`.
fn centroid(m: &SurfaceMesh, f: usize) -> [f64; 3] {
    let t = m.triangle(f);
    [0, 1, 2].map(|k| (t[0][k] + t[1][k] + t[2][k]) / 3.0)
}

/// `remove_self_intersections` with the default options.
fn remove(mesh: &SurfaceMesh) -> (SurfaceMesh, IntersectionRemovalReport) {
    remove_self_intersections(mesh, &IntersectionRemovalOptions::default()).unwrap()
}

/// [`remove`], asserting that no intersecting pair is left (by the report and by the exact
/// test); with the analysis of the result.
fn remove_all(mesh: &SurfaceMesh) -> (SurfaceMesh, IntersectionRemovalReport, Analysis) {
    let (out, report) = remove(mesh);
    assert_eq!(report.pairs_after, 0);
    assert!(self_intersecting_pairs(&out).is_empty());
    let a = analyze(&out).unwrap();
    (out, report, a)
}

#[test]
fn interpenetrating_spheres_are_separated() {
    let mesh = union(&icosphere(1.0, 3), &icosphere(0.8, 3), [1.2, 0.3, 0.1]);
    assert!(!self_intersecting_pairs(&mesh).is_empty());
    let (_, report, a) = remove_all(&mesh);
    assert!(report.unresolved.is_empty());
    assert!(a.is_closed_oriented_manifold());
    assert_eq!(a.n_components, 2);
    assert_eq!(a.n_closed_components, 2);
    assert_eq!(a.betti, Ok([2, 0, 2]));
    assert_eq!(report.separations.len(), 1);
    let s = &report.separations[0];
    // The smaller sphere (component 1) moved; it is mostly outside the other.
    assert_eq!((s.moved, s.other, s.nested), (1, 0, false));
    assert!(s.vertices_moved > 0 && s.max_displacement > 0.0);
    assert_eq!(
        report.vertices_moved,
        s.vertices_moved.max(report.vertices_moved)
    );
    assert!(report.max_displacement < 1.0, "{}", report.max_displacement);
}

#[test]
fn vertex_pushed_through_the_sphere_is_fixed() {
    let mesh = spiked_sphere();
    let before = self_intersecting_pairs(&mesh).len();
    assert!(before > 0);
    let (out, report, a) = remove_all(&mesh);
    assert!(a.is_closed_oriented_manifold());
    assert_eq!(a.euler_characteristic, 2);
    assert_eq!(report.betti_before, Some([1, 0, 1]));
    assert_eq!(report.betti_after, Some([1, 0, 1]));
    assert!(
        report.regions_retriangulated >= 1 && report.faces_removed > 0 && report.faces_added > 0
    );
    assert!(report.separations.is_empty());
    // Shape kept: every vertex stays near the unit sphere (patches are faired over small holes).
    for p in &out.positions {
        let r = (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt();
        assert!((0.8..1.05).contains(&r), "vertex at radius {r}");
    }
    let v_sphere = 4.0 / 3.0 * std::f64::consts::PI;
    let v = report.volume_after.unwrap();
    assert!((v - v_sphere).abs() / v_sphere < 0.05, "volume {v}");
}

#[test]
fn crossing_small_sphere_is_separated_nested_one_untouched() {
    let big = icosphere(1.0, 3);
    let small = icosphere(0.3, 2);
    // Crossing the big surface, centre inside: pushed inside.
    let crossing = union(&big, &small, [0.85, 0.0, 0.0]);
    assert!(!self_intersecting_pairs(&crossing).is_empty());
    let (out, report, a) = remove_all(&crossing);
    assert!(a.is_closed_oriented_manifold());
    assert_eq!(a.betti, Ok([2, 0, 2]));
    assert_eq!(report.separations.len(), 1);
    assert_eq!(
        (report.separations[0].moved, report.separations[0].nested),
        (1, true)
    );
    // The small sphere now lies inside the big one: every one of its vertices within radius 1.
    let comp1: Vec<usize> = (0..out.positions.len())
        .filter(|&v| a.vertex_component[v] == 1)
        .collect();
    assert!(!comp1.is_empty());
    for v in comp1 {
        let p = out.positions[v];
        assert!(p[0] * p[0] + p[1] * p[1] + p[2] * p[2] < 1.0);
    }

    // Nested well inside: nothing to do, nothing done.
    let nested = union(&big, &small, [0.3, 0.0, 0.0]);
    let (out, report) = remove(&nested);
    assert_eq!(out, nested);
    assert_eq!(report.pairs_before, 0);
    assert_eq!(report.rounds, 0);
    assert_eq!(
        (
            report.faces_removed,
            report.faces_added,
            report.vertices_moved
        ),
        (0, 0, 0)
    );
    assert!(report.separations.is_empty());
}

#[test]
fn clean_mesh_is_returned_unchanged() {
    let mesh = torus(1.0, 0.3, 24, 12);
    let (out, report) = remove(&mesh);
    assert_eq!(out, mesh);
    assert_eq!(report.pairs_before, 0);
    assert_eq!(report.pairs_after, 0);
    assert_eq!(report.full_checks, 1);
    assert_eq!(report.betti_before, Some([1, 2, 1]));
    assert_eq!(report.betti_after, report.betti_before);
    assert_eq!(
        report.faces_removed + report.faces_added + report.vertices_moved,
        0
    );
}

#[test]
fn markers_of_surviving_faces_are_kept_patches_take_neighbours() {
    let mut mesh = spiked_sphere();
    // Marker by the side of the centroid's x coordinate: 1 or 2; patches must take one of them.
    mesh.markers = (0..mesh.n_faces())
        .map(|f| if centroid(&mesh, f)[0] > 0.0 { 1 } else { 2 })
        .collect();
    let key = |t: [[f64; 3]; 3]| {
        let mut k: Vec<[u64; 3]> = t
            .iter()
            .map(|p| [p[0].to_bits(), p[1].to_bits(), p[2].to_bits()])
            .collect();
        k.sort_unstable();
        k
    };
    let input: HashMap<Vec<[u64; 3]>, i32> = (0..mesh.n_faces())
        .map(|f| (key(mesh.triangle(f)), mesh.markers[f]))
        .collect();
    let (out, report, _) = remove_all(&mesh);
    let mut survivors = 0;
    for f in 0..out.n_faces() {
        match input.get(&key(out.triangle(f))) {
            Some(&m) => {
                survivors += 1;
                assert_eq!(out.markers[f], m);
            }
            None => assert!(out.markers[f] == 1 || out.markers[f] == 2),
        }
    }
    assert_eq!(survivors, mesh.n_faces() - report.faces_removed);
    assert_eq!(out.n_faces() - survivors, report.faces_added);
}

#[test]
fn same_result_for_one_and_two_threads() {
    let mesh = union(&spiked_sphere(), &icosphere(0.5, 2), [0.0, 0.0, 1.2]);
    let run = |threads| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| remove(&mesh))
    };
    let (m1, r1) = run(1);
    let (m2, r2) = run(2);
    assert_eq!(r1.pairs_after, 0);
    assert!(r1.regions_retriangulated > 0 && !r1.separations.is_empty());
    assert_eq!(m1, m2);
    assert_eq!(r1, r2);
}

#[test]
fn kept_contacts_are_reported_not_moved() {
    let mesh = union(&icosphere(1.0, 2), &icosphere(1.0, 2), [1.5, 0.0, 0.0]);
    let options = IntersectionRemovalOptions {
        contacts: ComponentContacts::Keep,
        ..Default::default()
    };
    let (out, report) = remove_self_intersections(&mesh, &options).unwrap();
    assert_eq!(out.positions, mesh.positions);
    assert_eq!(out.faces, mesh.faces);
    assert_eq!(report.pairs_after, report.pairs_before);
    assert!(report.pairs_after > 0);
    assert!(report
        .unresolved
        .iter()
        .all(|u| u.reason == UnresolvedReason::ContactsKept && u.components == [0, 1]));
    assert_eq!(report.unresolved.len(), report.pairs_after);
}

#[test]
fn strict_detection_finds_coplanar_faces_in_an_axis_plane() {
    // Two unit cubes' worth of faces: a square in z = 0 and an overlapping square in z = 0
    // belonging to a tetrahedron-like closed piece would be contrived; use two flat squares of
    // two disjoint closed boxes that share the plane z = 0 (box A below, box B above, overlapping).
    let cube = |o: [f64; 3], s: f64| {
        let p: Vec<[f64; 3]> = (0..8)
            .map(|i| {
                [
                    o[0] + s * (i & 1) as f64,
                    o[1] + s * ((i >> 1) & 1) as f64,
                    o[2] + s * ((i >> 2) & 1) as f64,
                ]
            })
            .collect();
        let f = vec![
            [0, 2, 1],
            [1, 2, 3],
            [4, 5, 6],
            [5, 7, 6],
            [0, 1, 4],
            [1, 5, 4],
            [2, 6, 3],
            [3, 6, 7],
            [0, 4, 2],
            [2, 4, 6],
            [1, 3, 5],
            [3, 7, 5],
        ];
        SurfaceMesh::new(p, f).unwrap()
    };
    let a = cube([0.0, 0.0, -1.0], 1.0);
    let b = cube([0.0, 0.0, 0.0], 1.0);
    let mesh = union(&a, &b, [0.25, 0.25, 0.0]);
    assert!(is_closed_manifold(&mesh));
    // MeshLab's box rule misses the touching squares (flat boxes); the strict rule does not.
    assert!(self_intersecting_pairs(&mesh).is_empty());
    let meshlab = IntersectionRemovalOptions {
        detection: Detection::MeshLab,
        ..Default::default()
    };
    let (_, r) = remove_self_intersections(&mesh, &meshlab).unwrap();
    assert_eq!(r.pairs_before, 0);
    let (out, r, _) = remove_all(&mesh);
    assert!(r.pairs_before > 0);
    assert_eq!(r.separations.len(), 1);
    assert!(is_closed_manifold(&out));
}

#[test]
fn invalid_inputs_are_errors() {
    // Three triangles on one edge.
    let m = SurfaceMesh::new(
        vec![
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [0.0, -1.0, 0.0],
            [0.0, 0.0, 1.0],
        ],
        vec![[0, 1, 2], [1, 0, 3], [0, 1, 4]],
    )
    .unwrap();
    let o = IntersectionRemovalOptions::default();
    assert!(matches!(
        remove_self_intersections(&m, &o),
        Err(Error::InvalidMesh(_))
    ));
    let mut flipped = icosphere(1.0, 1);
    flipped.faces[0].swap(1, 2);
    assert!(matches!(
        remove_self_intersections(&flipped, &o),
        Err(Error::InvalidMesh(_))
    ));
    let sphere = icosphere(1.0, 1);
    for bad in [
        IntersectionRemovalOptions {
            gap: -1.0,
            ..Default::default()
        },
        IntersectionRemovalOptions {
            gap: f64::NAN,
            ..Default::default()
        },
        IntersectionRemovalOptions {
            max_region_fraction: 0.0,
            ..Default::default()
        },
        IntersectionRemovalOptions {
            initial_ring: 5,
            max_ring: 2,
            ..Default::default()
        },
    ] {
        assert!(matches!(
            remove_self_intersections(&sphere, &bad),
            Err(Error::InvalidArgument(_))
        ));
    }
    let mut bad_index = icosphere(1.0, 1);
    bad_index.faces[3][0] = 1000;
    assert!(remove_self_intersections(&bad_index, &o).is_err());
}

#[test]
fn open_input_keeps_its_own_hole() {
    // The spiked sphere with a hole cut at +x, far from the spike and from the bottom.
    let mut mesh = spiked_sphere();
    let keep: Vec<bool> = (0..mesh.n_faces())
        .map(|f| centroid(&mesh, f)[0] < 0.9)
        .collect();
    mesh.faces = mesh
        .faces
        .iter()
        .zip(&keep)
        .filter(|(_, &k)| k)
        .map(|(f, _)| *f)
        .collect();
    mesh.markers = vec![0; mesh.faces.len()];
    let before = analyze(&mesh).unwrap();
    assert_eq!(before.n_boundary_loops, 1);
    let (_, report, after) = remove_all(&mesh);
    assert_eq!(after.n_boundary_loops, 1);
    assert_eq!(after.n_boundary_edges, before.n_boundary_edges);
    assert_eq!(after.n_nonmanifold_edges + after.n_nonmanifold_vertices, 0);
    assert_eq!(after.betti, Ok([1, 0, 0]));
    assert_eq!(report.holes_left_open, 0);
}

/// The MCell axon after meshheal (3 self-intersecting faces in MeshLab's count): fixed with a
/// small local change. Skipped when the shared data is absent.
#[test]
fn mcell_axon_healed_is_fixed() {
    let path = std::path::Path::new("/work/shared/data/mcellteam_mesh_tools/a001_axon_healed.obj");
    if !path.exists() {
        println!("skipped: {} is absent", path.display());
        return;
    }
    let raw = cellmesh_core::io::read(path).unwrap();
    let (positions, map) = cellmesh_core::mesh::weld::weld_exact(&raw.positions);
    let mut mesh = raw.clone();
    mesh.positions = positions;
    cellmesh_core::mesh::weld::remap_faces(&mut mesh.faces, &map);
    assert!(!self_intersecting_pairs(&mesh).is_empty());
    let (_, report, a) = remove_all(&mesh);
    assert!(a.is_closed_oriented_manifold());
    assert_eq!(a.betti, Ok([1, 0, 1]));
    let (v0, v1) = (report.volume_before.unwrap(), report.volume_after.unwrap());
    assert!(((v1 - v0) / v0).abs() < 0.01, "volume {v0} -> {v1}");
    assert!(report.faces_removed < 100);
}

/// A torus (24 × 12) whose cross-section ring 0 is turned past ring 1 about the torus axis:
/// the faces between rings 23, 0 and 1 fold over those of rings 1 and 2. Removing the fold
/// removes a band around the tube; two patches would cut the handle, a strip keeps it.
fn folded_torus() -> SurfaceMesh {
    let mut m = torus(2.0, 0.5, 24, 12);
    let turn = 1.5 * 2.0 * std::f64::consts::PI / 24.0;
    for j in 0..12 {
        let p = m.positions[j];
        let (c, s) = (turn.cos(), turn.sin());
        m.positions[j] = [c * p[0] - s * p[1], s * p[0] + c * p[1], p[2]];
    }
    m
}

/// `remove_self_intersections` with `bridge_handles`, checked to leave a closed oriented
/// manifold that crosses nowhere; the output, its analysis and the report.
fn remove_keeping_handles(m: &SurfaceMesh) -> (SurfaceMesh, Analysis, IntersectionRemovalReport) {
    let keep = IntersectionRemovalOptions {
        bridge_handles: true,
        ..IntersectionRemovalOptions::default()
    };
    let (out, report) = remove_self_intersections(m, &keep).unwrap();
    assert_eq!(report.pairs_after, 0);
    assert!(self_intersecting_pairs(&out).is_empty());
    let a = analyze(&out).unwrap();
    assert!(a.is_closed_oriented_manifold());
    (out, a, report)
}

#[test]
fn a_fold_across_a_handle_is_refilled_as_a_strip_when_handles_are_kept() {
    let m = folded_torus();
    assert!(!self_intersecting_pairs(&m).is_empty());
    let before = analyze(&m).unwrap().betti;
    assert_eq!(before, Ok([1, 2, 1]));
    let (_, a, report) = remove_keeping_handles(&m);
    assert_eq!(a.betti, before, "the handle is kept");
    assert_eq!(report.betti_after, report.betti_before);
    // the default refills the band with two patches, which cut the handle
    let (_, default) = remove(&m);
    assert_eq!(default.pairs_after, 0);
    assert_ne!(default.betti_after, default.betti_before);
}

/// A closed tube along x (radius 0.5, 6 vertices around, 21 rings 0.5 apart, a cone cap at each
/// end) whose ring 17 is pushed past ring 18 and turned by half a sector: the bands on both sides
/// of ring 17 fold over those of rings 18 and 19, three rings from the tip at x = 10.25.
fn folded_tube() -> SurfaceMesh {
    let (rings, around) = (21usize, 6usize);
    let step = std::f64::consts::TAU / around as f64;
    let mut positions = Vec::new();
    for i in 0..rings {
        let (x, turn) = if i == 17 {
            (9.3, 0.5 * step)
        } else {
            (0.5 * i as f64, 0.0)
        };
        for j in 0..around {
            let a = j as f64 * step + turn;
            positions.push([x, 0.5 * a.cos(), 0.5 * a.sin()]);
        }
    }
    let at = |i: usize, j: usize| (i * around + j % around) as u32;
    let (start, end) = (positions.len() as u32, positions.len() as u32 + 1);
    positions.push([-0.25, 0.0, 0.0]);
    positions.push([0.5 * (rings - 1) as f64 + 0.25, 0.0, 0.0]);
    let mut faces = Vec::new();
    for i in 0..rings - 1 {
        for j in 0..around {
            faces.push([at(i, j), at(i, j + 1), at(i + 1, j)]);
            faces.push([at(i, j + 1), at(i + 1, j + 1), at(i + 1, j)]);
        }
    }
    for j in 0..around {
        faces.push([start, at(0, j + 1), at(0, j)]);
        faces.push([end, at(rings - 1, j), at(rings - 1, j + 1)]);
    }
    SurfaceMesh::new(positions, faces).unwrap()
}

#[test]
fn a_fold_near_the_tip_of_a_tube_keeps_the_tip_when_handles_are_kept() {
    let m = folded_tube();
    let a = analyze(&m).unwrap();
    let v0 = a.volume().unwrap();
    assert!(a.is_closed_oriented_manifold() && v0 > 0.0);
    assert!(!self_intersecting_pairs(&m).is_empty());
    let tip = |m: &SurfaceMesh| m.positions.iter().map(|p| p[0]).fold(f64::MIN, f64::max);
    let (out, b, _) = remove_keeping_handles(&m);
    assert_eq!(b.betti, Ok([1, 0, 1]));
    // the tip beyond the fold is kept (the strip refilling the band around the tube keeps it
    // attached), so is the volume
    assert_eq!(tip(&out), tip(&m), "the tip was cut off");
    let v1 = b.volume().unwrap();
    assert!(((v1 - v0) / v0).abs() < 0.05, "volume {v0} -> {v1}");
    // the default removes the tip with the band (two patches would cut it off) and closes the
    // tube at the fold
    let (cut, default) = remove(&m);
    assert_eq!(default.pairs_after, 0);
    assert!(tip(&cut) < 9.5, "{}", tip(&cut));
}
