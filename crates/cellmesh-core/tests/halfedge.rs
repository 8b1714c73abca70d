//! The halfedge mesh: exact round trips, refusal of non-manifold input, and local edits that keep
//! every invariant (checked with `HalfedgeMesh::check`) and the Euler characteristic.

use cellmesh_core::algo::validate::analyze;
use cellmesh_core::mesh::{EdgeId, FaceId, HalfedgeMesh, VertexId};
use cellmesh_core::{shapes, Error, SurfaceMesh};
use proptest::prelude::*;

fn closed_shapes() -> Vec<SurfaceMesh> {
    vec![
        shapes::tetrahedron(),
        shapes::icosphere(1.0, 2),
        shapes::torus(2.0, 0.5, 16, 8),
    ]
}

fn euler(m: &HalfedgeMesh) -> i64 {
    m.n_vertices() as i64 - m.n_edges() as i64 + m.n_faces() as i64
}

#[test]
fn round_trip_is_exact() {
    let mut all = closed_shapes();
    all.push(shapes::open_cone(1.0, 1.0, 9));
    let mut marked = shapes::icosphere(1.0, 1);
    for (i, m) in marked.markers.iter_mut().enumerate() {
        *m = (i % 3) as i32;
    }
    marked.marker_table.insert(2, "PSD", None);
    all.push(marked);
    for m in all {
        let h = HalfedgeMesh::from_surface(&m).unwrap();
        h.check().unwrap();
        assert_eq!(h.to_surface(), m);
        let a = analyze(&m).unwrap();
        assert_eq!(h.n_edges(), a.n_edges);
        assert_eq!(euler(&h), a.euler_characteristic);
    }
}

#[test]
fn counts_and_valences_of_icosphere() {
    let m = shapes::icosphere(1.0, 2);
    let h = HalfedgeMesh::from_surface(&m).unwrap();
    assert_eq!((h.n_vertices(), h.n_edges(), h.n_faces()), (162, 480, 320));
    let total: usize = (0..162).map(|v| h.valence(VertexId(v))).sum();
    assert_eq!(total, 2 * 480);
    // the 12 original icosahedron vertices keep valence 5
    assert_eq!(
        (0..162).filter(|&v| h.valence(VertexId(v)) == 5).count(),
        12
    );
    assert!((0..162).all(|v| !h.is_boundary_vertex(VertexId(v))));
}

#[test]
fn one_ring_is_ordered_with_the_gap_last() {
    let m = shapes::one_ring(6);
    let h = HalfedgeMesh::from_surface(&m).unwrap();
    let centre = VertexId(0);
    assert!(!h.is_boundary_vertex(centre));
    let ring = h.vertices_around(centre);
    assert_eq!(ring.len(), 6);
    // consecutive ring vertices are joined by an edge
    for i in 0..6 {
        assert!(h.find_edge(ring[i], ring[(i + 1) % 6]).is_some());
    }
    // a rim vertex: neighbours rim-prev, centre, rim-next; the gap between last and first
    let v = VertexId(1);
    assert!(h.is_boundary_vertex(v));
    let r = h.vertices_around(v);
    assert_eq!(r.len(), 3);
    assert_eq!(r[1], centre);
    assert!(h.face(h.outgoing(v)).is_none());
    assert_eq!(h.faces_around(v).len(), 2);
    let e = h.find_edge(VertexId(1), VertexId(2)).unwrap();
    assert!(h.is_boundary_edge(e));
    assert!(!h.is_boundary_edge(h.find_edge(centre, v).unwrap()));
    // face normal of the flat ring is +z, area of one of six unit-radius sectors
    let f = h.faces_around(centre)[0];
    let n = h.face_normal(f);
    assert!((n[2] - 1.0).abs() < 1e-12);
    let sector = 0.5 * (std::f64::consts::PI / 3.0).sin();
    assert!((h.face_area(f) - sector).abs() < 1e-12);
}

#[test]
fn non_manifold_input_is_refused_with_the_element() {
    // bow-tie: non-manifold vertex 0
    let e = HalfedgeMesh::from_surface(&shapes::bowtie_tetrahedra()).unwrap_err();
    assert!(
        matches!(&e, Error::InvalidMesh(s) if s.contains("vertex 0") && s.contains("repair")),
        "{e}"
    );
    // three faces on edge [0, 1]
    let m = SurfaceMesh::new(
        vec![
            [0.0; 3],
            [1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [0.0, -1.0, 0.0],
            [0.0, 0.0, 1.0],
        ],
        vec![[0, 1, 2], [1, 0, 3], [0, 1, 4]],
    )
    .unwrap();
    let e = HalfedgeMesh::from_surface(&m).unwrap_err();
    assert!(
        matches!(&e, Error::InvalidMesh(s) if s.contains("[0, 1]")),
        "{e}"
    );
    // repeated index
    let m = SurfaceMesh::new(vec![[0.0; 3], [1.0, 0.0, 0.0]], vec![[0, 1, 1]]).unwrap();
    let e = HalfedgeMesh::from_surface(&m).unwrap_err();
    assert!(
        matches!(&e, Error::InvalidMesh(s) if s.contains("face 0")),
        "{e}"
    );
    // a flipped face: inconsistent orientation
    let mut m = shapes::icosphere(1.0, 1);
    m.faces[3].swap(1, 2);
    let e = HalfedgeMesh::from_surface(&m).unwrap_err();
    assert!(
        matches!(&e, Error::InvalidMesh(s) if s.contains("orientation")),
        "{e}"
    );
    // two cones touching at their apex (boundary fans): non-manifold vertex
    let mut m = shapes::open_cone(1.0, 1.0, 5);
    let n = m.positions.len() as u32;
    let mut p2: Vec<[f64; 3]> = m.positions[1..]
        .iter()
        .map(|p| [p[0], p[1], 2.0 - p[2]])
        .collect();
    m.positions.append(&mut p2);
    let extra: Vec<[u32; 3]> = m
        .faces
        .iter()
        .map(|f| [0, f[2] + n - 1, f[1] + n - 1])
        .collect();
    m.faces.extend(extra);
    m.markers.resize(m.faces.len(), 0);
    let e = HalfedgeMesh::from_surface(&m).unwrap_err();
    assert!(
        matches!(&e, Error::InvalidMesh(s) if s.contains("vertex 0")),
        "{e}"
    );
}

#[test]
fn isolated_vertices_survive() {
    let mut m = shapes::tetrahedron();
    m.positions.push([5.0, 5.0, 5.0]);
    let h = HalfedgeMesh::from_surface(&m).unwrap();
    h.check().unwrap();
    assert!(h.is_isolated(VertexId(4)));
    assert_eq!(h.to_surface(), m);
}

#[test]
fn flip_refusals() {
    // tetrahedron: every vertex has valence 3 and opposite vertices are connected
    let mut t = HalfedgeMesh::from_surface(&shapes::tetrahedron()).unwrap();
    for e in 0..6 {
        assert!(t.flip(EdgeId(e)).is_err());
    }
    t.check().unwrap();
    // open cone: boundary edges refuse, interior spokes have rim valence 3 → refuse
    let mut c = HalfedgeMesh::from_surface(&shapes::open_cone(1.0, 1.0, 6)).unwrap();
    for e in 0..c.edge_capacity() as u32 {
        assert!(c.flip(EdgeId(e)).is_err());
    }
    assert!(c.flip(EdgeId(999)).is_err());
    c.check().unwrap();
}

#[test]
fn flip_moves_the_edge_and_keeps_invariants() {
    let m = shapes::icosphere(1.0, 2);
    let mut h = HalfedgeMesh::from_surface(&m).unwrap();
    let e = EdgeId(7);
    let [a, b] = h.edge_vertices(e);
    let (va, vb) = (h.valence(a), h.valence(b));
    let hh = e.halfedge(0);
    let c = h.to_vertex(h.next(hh));
    let d = h.to_vertex(h.next(hh.twin()));
    h.flip(e).unwrap();
    h.check().unwrap();
    assert!(h.find_edge(a, b).is_none());
    assert_eq!(h.find_edge(c, d), Some(e));
    assert_eq!((h.valence(a), h.valence(b)), (va - 1, vb - 1));
    // flipping back restores the connectivity (as a set of faces)
    h.flip(e).unwrap();
    let mut back = h.to_surface().faces;
    let mut orig = m.faces.clone();
    let canon = |f: &mut [u32; 3]| {
        let k = (0..3).min_by_key(|&i| f[i]).unwrap();
        f.rotate_left(k);
    };
    back.iter_mut().for_each(canon);
    orig.iter_mut().for_each(canon);
    back.sort_unstable();
    orig.sort_unstable();
    assert_eq!(back, orig);
}

#[test]
fn split_interior_and_boundary_edges() {
    let mut m = shapes::icosphere(1.0, 1);
    for (i, k) in m.markers.iter_mut().enumerate() {
        *k = i as i32;
    }
    let mut h = HalfedgeMesh::from_surface(&m).unwrap();
    let e = EdgeId(0);
    let [a, b] = h.edge_vertices(e);
    let f0 = h.face(e.halfedge(0));
    let f1 = h.face(e.halfedge(1));
    let (m0, m1) = (h.marker(f0), h.marker(f1));
    let mid = {
        let (p, q) = (h.position(a), h.position(b));
        [
            (p[0] + q[0]) / 2.0,
            (p[1] + q[1]) / 2.0,
            (p[2] + q[2]) / 2.0,
        ]
    };
    let v = h.split_edge(e, mid).unwrap();
    h.check().unwrap();
    assert_eq!(v.idx(), m.n_vertices());
    assert_eq!(h.valence(v), 4);
    assert_eq!((h.n_faces(), h.n_edges()), (m.n_faces() + 2, 120 + 3));
    let mut around: Vec<i32> = h.faces_around(v).iter().map(|&f| h.marker(f)).collect();
    around.sort_unstable();
    let mut want = vec![m0, m0, m1, m1];
    want.sort_unstable();
    assert_eq!(around, want);
    assert_eq!(euler(&h), 2);
    let s = h.to_surface();
    assert_eq!(s.positions[v.idx()], mid);
    assert_eq!(analyze(&s).unwrap().betti, Ok([1, 0, 1]));

    let mut c = HalfedgeMesh::from_surface(&shapes::open_cone(1.0, 1.0, 5)).unwrap();
    let rim = c.find_edge(VertexId(1), VertexId(2)).unwrap();
    let w = c.split_edge(rim, [0.5, 0.5, 0.0]).unwrap();
    c.check().unwrap();
    assert!(c.is_boundary_vertex(w));
    assert_eq!(c.valence(w), 3);
    assert_eq!(c.n_faces(), 6);
    let a = analyze(&c.to_surface()).unwrap();
    assert_eq!((a.n_boundary_edges, a.betti), (6, Ok([1, 0, 0])));
    assert!(c.split_edge(rim, [f64::NAN, 0.0, 0.0]).is_err());
}

#[test]
fn remove_vertex_and_fill_loop() {
    let m = shapes::icosphere(1.0, 1);
    let mut h = HalfedgeMesh::from_surface(&m).unwrap();
    let v = VertexId(0);
    let ring = h.vertices_around(v);
    let n = ring.len();
    let hole = h.remove_vertex(v).unwrap();
    assert_eq!(hole.len(), n);
    h.check().unwrap();
    assert_eq!(h.n_faces(), m.n_faces() - n);
    // an invalid triangulation is refused and changes nothing
    let before = h.to_surface();
    assert!(h
        .fill_loop(&hole, &[[0, 1, 2], [0, 1, 3], [0, 3, 4]], 7)
        .is_err());
    assert!(h
        .fill_loop(&hole, &[[0, 2, 1], [0, 3, 2], [0, 4, 3]], 7)
        .is_err());
    assert_eq!(h.to_surface(), before);
    // fan from hole[0]
    let tris: Vec<[usize; 3]> = (1..n - 1).map(|i| [0, i, i + 1]).collect();
    let new = h.fill_loop(&hole, &tris, 7).unwrap();
    assert_eq!(new.len(), n - 2);
    h.check().unwrap();
    let s = h.to_surface();
    assert_eq!(s.n_vertices(), m.n_vertices() - 1);
    assert_eq!(s.n_faces(), m.n_faces() - 2);
    assert_eq!(s.markers.iter().filter(|&&k| k == 7).count(), n - 2);
    let a = analyze(&s).unwrap();
    assert!(a.is_closed_oriented_manifold());
    assert_eq!(a.betti, Ok([1, 0, 1]));
    // garbage collection compacts to the same surface
    h.collect_garbage();
    h.check().unwrap();
    assert_eq!(h.to_surface(), s);
    // boundary vertices cannot be removed
    let mut c = HalfedgeMesh::from_surface(&shapes::open_cone(1.0, 1.0, 5)).unwrap();
    assert!(c.remove_vertex(VertexId(1)).is_err());
    // the apex neighbours the boundary
    assert!(c.remove_vertex(VertexId(0)).is_err());
    c.check().unwrap();
}

#[test]
fn filling_a_three_loop_that_bounds_a_face_is_refused() {
    let mut h = HalfedgeMesh::from_surface(&shapes::tetrahedron()).unwrap();
    let hole = h.remove_vertex(VertexId(0)).unwrap();
    assert!(h.fill_loop(&hole, &[[0, 1, 2]], 0).is_err());
    h.check().unwrap();
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(32))]
    #[test]
    fn random_edits_keep_invariants(ops in proptest::collection::vec((0u8..3, 0u32..10_000), 1..60)) {
        let mut h = HalfedgeMesh::from_surface(&shapes::torus(2.0, 0.7, 10, 6)).unwrap();
        for (op, k) in ops {
            match op {
                0 => {
                    let e = EdgeId(k % h.edge_capacity() as u32);
                    let _ = h.flip(e);
                }
                1 => {
                    let e = EdgeId(k % h.edge_capacity() as u32);
                    if !h.is_edge_deleted(e) {
                        let [a, b] = h.edge_vertices(e);
                        let (p, q) = (h.position(a), h.position(b));
                        h.split_edge(e, [(p[0] + q[0]) / 2.0, (p[1] + q[1]) / 2.0, (p[2] + q[2]) / 2.0]).unwrap();
                    }
                }
                _ => {
                    let v = VertexId(k % h.vertex_capacity() as u32);
                    if !h.is_vertex_deleted(v) && !h.is_boundary_vertex(v) {
                        let n = h.valence(v);
                        if let Ok(hole) = h.remove_vertex(v) {
                            let tris: Vec<[usize; 3]> = (1..n - 1).map(|i| [0, i, i + 1]).collect();
                            if h.fill_loop(&hole, &tris, 0).is_err() {
                                // a fan diagonal already existed: close with another fan or leave the hole
                                let tris: Vec<[usize; 3]> = (2..n).map(|i| [1, i, (i + 1) % n]).collect();
                                let _ = h.fill_loop(&hole, &tris, 0);
                            }
                        }
                    }
                }
            }
            prop_assert!(h.check().is_ok(), "{:?}", h.check());
        }
        let a = analyze(&h.to_surface()).unwrap();
        prop_assert_eq!(a.n_nonmanifold_edges, 0);
        prop_assert_eq!(a.n_nonmanifold_vertices, 0);
        prop_assert_eq!(a.n_inconsistently_oriented_edges, 0);
    }
}

#[test]
fn undo_split_restores_the_mesh_exactly() {
    // on closed and open meshes, also after edits that leave deleted elements behind
    let mut all = closed_shapes();
    all.push(shapes::open_cone(1.0, 1.0, 9));
    for s in all {
        let mut m = HalfedgeMesh::from_surface(&s).unwrap();
        let _ = m.flip(EdgeId(3));
        let h = EdgeId(5).halfedge(0);
        if m.collapse_obstacle(h).is_none() {
            m.collapse(h, m.position(m.to_vertex(h))).unwrap();
        }
        for e in 0..m.edge_capacity() as u32 {
            let e = EdgeId(e);
            if m.is_edge_deleted(e) {
                assert!(m.split_checkpoint(e).is_none());
                continue;
            }
            let before = format!("{m:?}");
            let checkpoint = m.split_checkpoint(e).unwrap();
            let [a, b] = m.edge_vertices(e);
            let mid = [0, 1, 2].map(|k| 0.5 * (m.position(a)[k] + m.position(b)[k]));
            let v = m.split_edge(e, mid).unwrap();
            m.set_position(v, [mid[0] + 0.01, mid[1], mid[2]]);
            m.undo_split(checkpoint);
            assert_eq!(format!("{m:?}"), before, "edge {}", e.0);
        }
    }
}

#[test]
fn renumbering_gives_the_mesh_built_from_the_renumbered_faces() {
    let mut marked = shapes::icosphere(1.0, 2);
    for (i, m) in marked.markers.iter_mut().enumerate() {
        *m = (i % 3) as i32;
    }
    for m in [marked, shapes::torus(2.0, 0.5, 16, 8), shapes::open_cone(1.0, 1.0, 40)] {
        let mut h = HalfedgeMesh::from_surface(&m).unwrap();
        // edits that leave deleted elements and new ones behind: flips, splits, collapses
        let mut n_edits = 0;
        for e in (0..h.edge_capacity() as u32).step_by(5) {
            let e = EdgeId(e);
            if h.is_edge_deleted(e) {
                continue;
            }
            let [a, b] = h.edge_vertices(e).map(|v| h.position(v));
            let mid = [0.0, 1.0, 2.0].map(|k: f64| 0.5 * (a[k as usize] + b[k as usize]));
            let done = match e.0 % 3 {
                0 => h.flip(e).is_ok(),
                1 => h.split_edge(e, mid).is_ok(),
                _ => h.collapse(e.halfedge(0), mid).is_ok(),
            };
            n_edits += usize::from(done);
        }
        assert!(n_edits > 5, "{n_edits} edits");
        h.check().unwrap();
        // new orders: live vertices by decreasing x (ties by id), live faces from last to first
        let mut vertex_order: Vec<u32> = (0..h.vertex_capacity() as u32)
            .filter(|&v| !h.is_vertex_deleted(VertexId(v)))
            .collect();
        vertex_order.sort_by(|&a, &b| {
            let (pa, pb) = (h.position(VertexId(a)), h.position(VertexId(b)));
            pb[0].total_cmp(&pa[0]).then(a.cmp(&b))
        });
        let face_order: Vec<u32> = (0..h.face_capacity() as u32)
            .rev()
            .filter(|&f| !h.is_face_deleted(FaceId(f)))
            .collect();
        let (r, old_edge) = h.renumbered(&vertex_order, &face_order);
        let mut map = vec![u32::MAX; h.vertex_capacity()];
        for (k, &v) in vertex_order.iter().enumerate() {
            map[v as usize] = k as u32;
        }
        let surface = SurfaceMesh {
            positions: vertex_order.iter().map(|&v| h.position(VertexId(v))).collect(),
            faces: face_order
                .iter()
                .map(|&f| h.face_vertices(FaceId(f)).map(|v| map[v.idx()]))
                .collect(),
            markers: face_order.iter().map(|&f| h.marker(FaceId(f))).collect(),
            marker_table: h.marker_table().clone(),
        };
        assert_eq!(r, HalfedgeMesh::from_surface(&surface).unwrap());
        assert_eq!(old_edge.len(), r.n_edges());
        for (e, &o) in old_edge.iter().enumerate() {
            let mut now = r.edge_vertices(EdgeId(e as u32)).map(|v| v.0);
            let mut was = h.edge_vertices(EdgeId(o)).map(|v| map[v.idx()]);
            now.sort_unstable();
            was.sort_unstable();
            assert_eq!(now, was);
        }
    }
}
