//! Mesh repair: meshes built in code with known defects come out closed, manifold and outward
//! with exact counts; markers are kept; the result does not depend on the thread count; real
//! meshes (when /work/shared/data or ../shared/data is present) become closed oriented manifolds.

use std::path::PathBuf;

use cellmesh_core::algo::intersection::self_intersecting_faces;
use cellmesh_core::algo::repair::{repair, OpenSheets, RepairOptions, RepairReport};
use cellmesh_core::algo::validate::analyze;
use cellmesh_core::geometry::{cross, dot, triangle_area};
use cellmesh_core::{shapes, Error, SurfaceMesh};

/// Default options without the self-intersection removal (none of the meshes built here
/// intersects itself; tests of that step live with it).
fn options() -> RepairOptions {
    RepairOptions {
        remove_self_intersections: false,
        ..Default::default()
    }
}

fn run(m: &SurfaceMesh) -> (SurfaceMesh, RepairReport) {
    repair(m, &options()).expect("repair succeeds")
}

/// Every face with its own three vertices (a triangle soup).
fn soup(m: &SurfaceMesh) -> SurfaceMesh {
    let mut positions = Vec::new();
    let mut faces = Vec::new();
    for f in 0..m.n_faces() {
        let n = positions.len() as u32;
        positions.extend(m.triangle(f));
        faces.push([n, n + 1, n + 2]);
    }
    SurfaceMesh {
        positions,
        faces,
        markers: m.markers.clone(),
        marker_table: m.marker_table.clone(),
    }
}

/// Signed volume enclosed by the faces (positive for outward closed surfaces).
fn signed_volume(m: &SurfaceMesh) -> f64 {
    (0..m.n_faces())
        .map(|f| {
            let [a, b, c] = m.triangle(f);
            dot(a, cross(b, c)) / 6.0
        })
        .sum()
}

fn area(m: &SurfaceMesh) -> f64 {
    (0..m.n_faces())
        .map(|f| {
            let [a, b, c] = m.triangle(f);
            triangle_area(a, b, c)
        })
        .sum()
}

/// The faces of each vertex-connected component, as separate meshes sharing the positions.
fn components(m: &SurfaceMesh) -> Vec<SurfaceMesh> {
    let a = analyze(m).unwrap();
    (0..a.n_components as u32)
        .map(|c| {
            let faces: Vec<[u32; 3]> = (0..m.n_faces())
                .filter(|&f| a.face_component[f] == c)
                .map(|f| m.faces[f])
                .collect();
            let n = faces.len();
            SurfaceMesh {
                positions: m.positions.clone(),
                faces,
                markers: vec![0; n],
                marker_table: Default::default(),
            }
        })
        .collect()
}

fn assert_closed_outward(m: &SurfaceMesh, betti: [usize; 3]) {
    let a = analyze(m).unwrap();
    assert!(
        a.is_closed_oriented_manifold(),
        "not a closed oriented manifold: {a:?}"
    );
    assert_eq!(a.betti, Ok(betti));
    assert_eq!(a.n_unreferenced_vertices, 0);
    for c in components(m) {
        assert!(signed_volume(&c) > 0.0, "a component is inside out");
    }
}

#[test]
fn split_vertex_icosphere_welds_back_to_42_vertices() {
    let sphere = shapes::icosphere(1.0, 1);
    let s = soup(&sphere);
    assert_eq!(s.n_vertices(), 240);
    let (out, r) = run(&s);
    assert_eq!(out.n_vertices(), 42);
    assert_eq!(out.n_faces(), 80);
    assert_eq!(r.vertices_welded, 240 - 42);
    assert_eq!(r.before.n_components, 80);
    assert_eq!(r.after.n_components, 1);
    assert_closed_outward(&out, [1, 0, 1]);
    assert!((signed_volume(&out) - signed_volume(&sphere)).abs() < 1e-12);
}

#[test]
fn jittered_soup_welds_within_the_tolerance_only() {
    let sphere = shapes::icosphere(1.0, 1);
    let mut s = soup(&sphere);
    // copies moved by 1e-6 (far below 1e-3 mean edge lengths) weld; the mesh closes
    for (i, p) in s.positions.iter_mut().enumerate() {
        p[i % 3] += 1e-6 * ((i % 7) as f64 - 3.0) / 3.0;
    }
    let (out, r) = run(&s);
    assert_eq!(out.n_vertices(), 42);
    assert_eq!(r.vertices_welded, 198);
    assert_closed_outward(&out, [1, 0, 1]);
    // with welding off, nothing closes: exact copies no longer coincide
    let off = RepairOptions {
        weld_tolerance: 0.0,
        fill_holes: false,
        min_component_area: 0.0,
        ..options()
    };
    let (apart, r0) = repair(&s, &off).unwrap();
    assert!(r0.vertices_welded < 198);
    assert!(analyze(&apart).unwrap().n_boundary_edges > 0);
}

#[test]
fn duplicated_and_repeated_vertex_faces_are_removed() {
    let mut m = shapes::icosphere(1.0, 1);
    let f0 = m.faces[0];
    m.faces.push([f0[1], f0[2], f0[0]]); // same orientation: an extra copy
    m.faces.push([f0[0], f0[0], f0[1]]); // repeats a vertex id
    m.markers.resize(m.faces.len(), 0);
    let (out, r) = run(&m);
    assert_eq!(r.duplicate_faces_removed, 1);
    assert_eq!(r.internal_wall_pairs_removed, 0);
    assert_eq!(r.repeated_vertex_faces_removed, 1);
    assert_eq!(out.n_faces(), 80);
    assert_eq!(analyze(&out).unwrap().euler_characteristic, 2);
    assert_closed_outward(&out, [1, 0, 1]);
}

#[test]
fn flat_face_is_removed_without_opening_a_hole() {
    // split face [a, b, c] at the midpoint m of a–b into [a, m, c], [m, b, c] and fill the slit
    // with the zero-area face [a, b, m]: closed and manifold, but with a flat face
    let mut s = shapes::icosphere(1.0, 1);
    let [a, b, c] = s.faces[0];
    let (pa, pb) = (s.positions[a as usize], s.positions[b as usize]);
    let mid = s.positions.len() as u32;
    s.positions.push([0, 1, 2].map(|k| (pa[k] + pb[k]) / 2.0));
    s.faces[0] = [a, mid, c];
    s.faces.push([mid, b, c]);
    s.faces.push([a, b, mid]);
    s.markers.resize(s.faces.len(), 0);
    let input = analyze(&s).unwrap();
    let [p, q, r] = s.triangle(s.n_faces() - 1);
    assert!(triangle_area(p, q, r) < 1e-15);
    assert_eq!(input.n_boundary_edges, 0);
    let (out, r) = run(&s);
    assert_eq!(r.flat_faces_removed, 1);
    assert_eq!(r.t_junctions_stitched, 1);
    assert_eq!(r.faces_split, 1);
    assert_eq!(out.n_vertices(), 43);
    assert_eq!(out.n_faces(), 82);
    assert_eq!(analyze(&out).unwrap().n_zero_area_faces, 0);
    assert_eq!(r.holes.as_ref().unwrap().holes_found, 0);
    assert_closed_outward(&out, [1, 0, 1]);
}

#[test]
fn hole_is_filled() {
    let mut m = shapes::icosphere(1.0, 2);
    m.faces.remove(7);
    m.markers.remove(7);
    let (out, r) = run(&m);
    let holes = r.holes.unwrap();
    assert_eq!(holes.holes_filled, 1);
    assert!(holes.holes_skipped.is_empty());
    assert_eq!(r.before.n_boundary_edges, 3);
    assert_eq!(r.after.n_boundary_edges, 0);
    assert_eq!(analyze(&out).unwrap().euler_characteristic, 2);
    assert_closed_outward(&out, [1, 0, 1]);
    assert!(r.open_sheets.is_empty());
}

#[test]
fn bowtie_tetrahedra_split_into_two_closed_tetrahedra() {
    let m = shapes::bowtie_tetrahedra();
    let (out, r) = run(&m);
    assert_eq!(r.nonmanifold_vertices_split, 1);
    assert_eq!(r.nonmanifold_edges_split, 0);
    assert_eq!(out.n_vertices(), 8);
    assert_eq!(out.n_faces(), 8);
    assert_closed_outward(&out, [2, 0, 2]);
    let one = signed_volume(&shapes::tetrahedron());
    for c in components(&out) {
        assert!((signed_volume(&c) - one).abs() < 1e-12);
    }
}

/// A tetrahedron on the edge (0,0,0)–(1,0,0), oriented outward, and its copy turned by π about
/// the x axis (which keeps orientation): four faces on the shared edge.
fn tetrahedra_sharing_an_edge() -> SurfaceMesh {
    let mut p = vec![
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [0.5, 1.0, 0.2],
        [0.4, 0.3, 1.0],
    ];
    let mut f = vec![[0, 1, 2], [0, 3, 1], [0, 2, 3], [1, 3, 2]];
    let t = SurfaceMesh::new(p.clone(), f.clone()).unwrap();
    if signed_volume(&t) < 0.0 {
        for x in &mut f {
            x.swap(1, 2);
        }
    }
    p.push([0.5, -1.0, -0.2]);
    p.push([0.4, -0.3, -1.0]);
    let turned = |v: u32| if v < 2 { v } else { v + 2 };
    for x in f.clone() {
        f.push(x.map(turned));
    }
    SurfaceMesh::new(p, f).unwrap()
}

#[test]
fn tetrahedra_sharing_an_edge_split_into_two_closed_tetrahedra() {
    let m = tetrahedra_sharing_an_edge();
    assert_eq!(analyze(&m).unwrap().n_nonmanifold_edges, 1);
    let (out, r) = run(&m);
    assert_eq!(r.nonmanifold_edges_split, 1);
    assert_eq!(r.nonmanifold_edges_cut, 0);
    assert_eq!(r.nonmanifold_vertices_split, 2);
    assert_eq!(out.n_vertices(), 8);
    assert_eq!(out.n_faces(), 8);
    assert_closed_outward(&out, [2, 0, 2]);
    let whole = signed_volume(&m);
    assert!((signed_volume(&out) - whole).abs() < 1e-12);
}

#[test]
fn oppositely_oriented_copies_are_an_internal_wall() {
    // two tetrahedra glued on a face, each closed: the shared face appears twice, oppositely
    // oriented; removing both copies leaves the closed bipyramid
    let t = shapes::tetrahedron();
    let mut p = t.positions.clone();
    let [a, b, c] = t.faces[3];
    let centre = [0, 1, 2].map(|k| {
        (t.positions[a as usize][k] + t.positions[b as usize][k] + t.positions[c as usize][k]) / 3.0
    });
    let apex = t.positions[0];
    p.push([0, 1, 2].map(|k| 2.0 * centre[k] - apex[k]));
    let mut f = t.faces.clone();
    f.extend([[a, c, b], [a, b, 4], [b, c, 4], [c, a, 4]]);
    let m = SurfaceMesh::new(p, f).unwrap();
    let (out, r) = run(&m);
    assert_eq!(r.internal_wall_pairs_removed, 1);
    assert_eq!(out.n_faces(), 6);
    assert_eq!(out.n_vertices(), 5);
    assert_closed_outward(&out, [1, 0, 1]);
}

#[test]
fn inside_out_component_is_flipped_outward() {
    let a = shapes::icosphere(1.0, 1);
    let mut m = a.clone();
    let n = m.n_vertices() as u32;
    m.positions
        .extend(a.positions.iter().map(|p| [p[0] + 5.0, p[1], p[2]]));
    m.faces
        .extend(a.faces.iter().map(|f| [f[0] + n, f[2] + n, f[1] + n]));
    m.markers.resize(m.faces.len(), 0);
    let (out, r) = run(&m);
    assert_eq!(r.faces_flipped, 80);
    assert_eq!(out.faces[..80], a.faces[..]);
    assert_closed_outward(&out, [2, 0, 2]);
}

/// A unit cube of separate square panels; the top panel is a 2 × 2 grid whose edge midpoints lie
/// on the side panels' top edges: four T-junctions.
fn t_junction_box() -> SurfaceMesh {
    t_junction_box_with(1)
}

/// A unit cube of separate square panels of `n` × `n` cells, the top one of `2n` × `2n`.
fn t_junction_box_with(n: usize) -> SurfaceMesh {
    let mut p: Vec<[f64; 3]> = Vec::new();
    let mut f: Vec<[u32; 3]> = Vec::new();
    // a square panel from corner o along u and v, normal u × v, split into n × n cells
    let mut panel = |o: [f64; 3], u: [f64; 3], v: [f64; 3], n: usize| {
        let base = p.len() as u32;
        for j in 0..=n {
            for i in 0..=n {
                let (s, t) = (i as f64 / n as f64, j as f64 / n as f64);
                p.push([0, 1, 2].map(|k| o[k] + s * u[k] + t * v[k]));
            }
        }
        let id = |i: usize, j: usize| base + (j * (n + 1) + i) as u32;
        for j in 0..n {
            for i in 0..n {
                f.push([id(i, j), id(i + 1, j), id(i + 1, j + 1)]);
                f.push([id(i, j), id(i + 1, j + 1), id(i, j + 1)]);
            }
        }
    };
    panel([0.0, 0.0, 0.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0], n); // bottom, normal −z
    panel([0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], 2 * n); // top, normal +z
    panel([0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0], n); // y = 0, normal −y
    panel([0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0], n); // y = 1, normal +y
    panel([0.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, 1.0, 0.0], n); // x = 0, normal −x
    panel([1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0], n); // x = 1, normal +x
    SurfaceMesh::new(p, f).unwrap()
}

#[test]
fn t_junction_panel_box_is_stitched_closed() {
    let m = t_junction_box();
    assert_eq!(analyze(&m).unwrap().n_components, 6);
    let (out, r) = run(&m);
    assert_eq!(r.t_junctions_stitched, 4);
    assert_eq!(r.faces_split, 4);
    assert_eq!(r.holes.as_ref().unwrap().holes_found, 0);
    // 8 corners, the top's 4 edge midpoints and centre
    assert_eq!(out.n_vertices(), 13);
    assert_eq!(out.n_faces(), 5 * 2 + 8 + 4);
    assert_closed_outward(&out, [1, 0, 1]);
    assert!((signed_volume(&out) - 1.0).abs() < 1e-12);
}

#[test]
fn tiny_component_is_dropped_and_its_area_reported() {
    let sphere = shapes::icosphere(1.0, 2);
    let mut m = sphere.clone();
    let tet = shapes::tetrahedron();
    let n = m.n_vertices() as u32;
    m.positions.extend(
        tet.positions
            .iter()
            .map(|p| [p[0] * 0.01 + 3.0, p[1] * 0.01, p[2] * 0.01]),
    );
    m.faces.extend(tet.faces.iter().map(|f| f.map(|v| v + n)));
    m.markers.resize(m.faces.len(), 0);
    let (out, r) = run(&m);
    assert_eq!(r.components_dropped, 1);
    let tet_area = area(&tet) * 1e-4;
    assert!((r.area_dropped - tet_area).abs() < 1e-15);
    assert_eq!(out.n_faces(), sphere.n_faces());
    assert_eq!(out.n_vertices(), sphere.n_vertices());
    // kept when the threshold is below its share
    let keep = RepairOptions {
        min_component_area: tet_area / area(&sphere) / 2.0,
        ..options()
    };
    let (both, r2) = repair(&m, &keep).unwrap();
    assert_eq!(r2.components_dropped, 0);
    assert_closed_outward(&both, [2, 0, 2]);
}

/// A unit cube of separate 4 × 4 panels (welded by repair) without its top panel: a hole
/// whose rim is a planar square at z = 1.
fn open_box() -> SurfaceMesh {
    let mut m = t_junction_box_with(4);
    let top: Vec<usize> = (0..m.n_faces())
        .filter(|&f| m.triangle(f).iter().all(|p| p[2] == 1.0))
        .collect();
    assert_eq!(top.len(), 2 * 8 * 8);
    let keep: Vec<usize> = (0..m.n_faces()).filter(|f| !top.contains(f)).collect();
    m.faces = keep.iter().map(|&f| m.faces[f]).collect();
    m.markers = vec![0; m.faces.len()];
    m
}

#[test]
fn planar_hole_is_filled_flat() {
    let m = open_box();
    let (out, r) = run(&m);
    assert_eq!(r.planar_holes_filled_flat, 1);
    assert_eq!(r.holes.as_ref().unwrap().holes_filled, 1);
    assert_closed_outward(&out, [1, 0, 1]);
    let top: Vec<[f64; 3]> = out
        .positions
        .iter()
        .filter(|p| p[2] > 0.99)
        .cloned()
        .collect();
    assert!(
        top.len() > 16,
        "the patch is refined (16 rim vertices): {} vertices on top",
        top.len()
    );
    assert!(top.iter().all(|p| (p[2] - 1.0).abs() < 1e-12));
    assert!((signed_volume(&out) - 1.0).abs() < 1e-12);
    // a faired patch bulges out of the cut plane
    let faired = RepairOptions {
        flat_planar_holes: false,
        ..options()
    };
    let (bulged, r2) = repair(&m, &faired).unwrap();
    assert_eq!(r2.planar_holes_filled_flat, 0);
    assert!(bulged.positions.iter().any(|p| (p[2] - 1.0).abs() > 1e-3));
}

#[test]
fn kept_sheets_are_left_out_of_the_intersection_removal_and_come_last() {
    let sphere = shapes::icosphere(1.0, 2);
    let disk = shapes::one_ring(12);
    let mut m = sphere.clone();
    let n = m.n_vertices() as u32;
    m.positions
        .extend(disk.positions.iter().map(|p| [p[0] + 4.0, p[1], p[2]]));
    m.faces.extend(disk.faces.iter().map(|f| f.map(|v| v + n)));
    m.markers.resize(m.faces.len(), 5);
    let (out, r) = repair(&m, &RepairOptions::default()).unwrap();
    assert!(r.self_intersections.is_some());
    assert_eq!(r.open_sheets.len(), 1);
    let first = out.n_faces() as u32 - 12;
    assert_eq!(
        r.open_sheets[0].faces,
        (first..first + 12).collect::<Vec<u32>>()
    );
    for (k, f) in (first as usize..out.n_faces()).enumerate() {
        let moved = disk.triangle(k).map(|p| [p[0] + 4.0, p[1], p[2]]);
        assert_eq!(out.triangle(f), moved);
        assert_eq!(out.markers[f], 5);
    }
    assert_eq!(r.after.n_boundary_edges, 12);
    assert_eq!(r.after.n_components, 2);
}

fn moebius(n: u32) -> SurfaceMesh {
    let mut p = Vec::new();
    for i in 0..n {
        let t = i as f64 / n as f64 * std::f64::consts::TAU;
        for s in [-0.3, 0.3] {
            let r = 1.0 + s * (t / 2.0).cos();
            p.push([r * t.cos(), r * t.sin(), s * (t / 2.0).sin()]);
        }
    }
    let mut f = Vec::new();
    for i in 0..n {
        let (a, b) = (2 * i, 2 * i + 1);
        // the last quad joins the first one with its sides swapped
        let (c, d) = if i + 1 == n {
            (1, 0)
        } else {
            (2 * i + 2, 2 * i + 3)
        };
        f.push([a, c, d]);
        f.push([a, d, b]);
    }
    SurfaceMesh::new(p, f).unwrap()
}

#[test]
fn moebius_strip_is_refused() {
    let m = moebius(24);
    assert!(!analyze(&m).unwrap().is_orientable);
    match repair(&m, &options()) {
        Err(Error::InvalidMesh(message)) => {
            assert!(message.contains("not orientable"), "{message}");
            assert!(
                message.contains("cannot become a closed oriented surface"),
                "{message}"
            );
            assert!(!message.contains('\n'));
        }
        other => panic!("expected InvalidMesh, got {other:?}"),
    }
}

#[test]
fn flat_disk_is_an_open_sheet_kept_open_or_dropped() {
    let disk = shapes::one_ring(12);
    let (out, r) = run(&disk);
    assert_eq!(r.open_sheets.len(), 1);
    let sheet = &r.open_sheets[0];
    assert_eq!(sheet.n_faces, 12);
    assert_eq!(sheet.n_boundary_edges, 12);
    assert!(sheet.thickness < 1e-9);
    assert!(!sheet.dropped);
    assert_eq!(sheet.faces, (0..12).collect::<Vec<u32>>());
    assert_eq!(out.n_faces(), 12);
    assert_eq!(r.after.n_boundary_edges, 12);
    let drop = RepairOptions {
        open_sheets: OpenSheets::Drop,
        ..options()
    };
    let (gone, r2) = repair(&disk, &drop).unwrap();
    assert_eq!(gone.n_faces(), 0);
    assert!(r2.open_sheets[0].dropped);
    // a cone encloses a volume once closed: not a sheet
    let cone = shapes::open_cone(1.0, 1.0, 12);
    let (closed, r3) = run(&cone);
    assert!(r3.open_sheets.is_empty());
    assert_closed_outward(&closed, [1, 0, 1]);
}

fn marked_defective_mesh() -> SurfaceMesh {
    // soup of a marked icosphere with a hole, an extra copy of a face, a bow-tie pair of
    // tetrahedra and an inside-out sphere
    let mut s = shapes::icosphere(1.0, 2);
    s.markers = (0..s.n_faces() as i32).map(|f| f % 3 + 1).collect();
    s.marker_table.insert(2, "PSD", None);
    s.faces.remove(11);
    s.markers.remove(11);
    let mut m = soup(&s);
    let f0 = m.faces[0];
    m.faces.push(f0);
    m.markers.push(m.markers[0]);
    let b = shapes::bowtie_tetrahedra();
    let n = m.n_vertices() as u32;
    m.positions
        .extend(b.positions.iter().map(|p| [p[0] + 3.0, p[1], p[2]]));
    m.faces.extend(b.faces.iter().map(|f| f.map(|v| v + n)));
    m.markers.resize(m.faces.len(), 7);
    let inner = shapes::icosphere(0.5, 1);
    let n = m.n_vertices() as u32;
    m.positions
        .extend(inner.positions.iter().map(|p| [p[0], p[1] - 3.0, p[2]]));
    m.faces
        .extend(inner.faces.iter().map(|f| [f[0] + n, f[2] + n, f[1] + n]));
    m.markers.resize(m.faces.len(), 9);
    m
}

#[test]
fn markers_of_surviving_faces_are_kept() {
    let m = marked_defective_mesh();
    let (out, r) = run(&m);
    assert_eq!(out.marker_table, m.marker_table);
    let (with_removal, _) = repair(&m, &RepairOptions::default()).unwrap();
    assert_eq!(with_removal.marker_table, m.marker_table);
    assert_eq!(r.holes.as_ref().unwrap().holes_filled, 1);
    assert_closed_outward(&out, [4, 0, 4]);
    // every output face that is an input face (same corner positions) has the input's marker;
    // the patch takes the most common marker around the hole
    let key = |t: [[f64; 3]; 3]| {
        let mut k: Vec<[u64; 3]> = t.iter().map(|p| p.map(f64::to_bits)).collect();
        k.sort_unstable();
        k
    };
    let input: std::collections::HashMap<Vec<[u64; 3]>, i32> = (0..m.n_faces())
        .map(|f| (key(m.triangle(f)), m.markers[f]))
        .collect();
    let mut matched = 0;
    for f in 0..out.n_faces() {
        if let Some(&marker) = input.get(&key(out.triangle(f))) {
            assert_eq!(out.markers[f], marker);
            matched += 1;
        } else {
            assert!(
                (1..=3).contains(&out.markers[f]),
                "patch marker {}",
                out.markers[f]
            );
        }
    }
    // all input faces but the duplicate survive
    assert_eq!(matched, m.n_faces() - 1);
}

#[test]
fn result_does_not_depend_on_the_thread_count() {
    let m = marked_defective_mesh();
    let with = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| repair(&m, &options()).unwrap())
    };
    let (one, r1) = with(1);
    let (two, r2) = with(2);
    assert_eq!(one, two);
    assert_eq!(r1, r2);
}

#[test]
fn options_out_of_range_are_refused() {
    let m = shapes::tetrahedron();
    for bad in [
        RepairOptions {
            weld_tolerance: -1.0,
            ..options()
        },
        RepairOptions {
            weld_tolerance: f64::NAN,
            ..options()
        },
        RepairOptions {
            min_component_area: 2.0,
            ..options()
        },
        RepairOptions {
            open_sheet_thickness: f64::INFINITY,
            ..options()
        },
        RepairOptions {
            open_sheet_sphericity: -1.0,
            ..options()
        },
    ] {
        assert!(matches!(repair(&m, &bad), Err(Error::InvalidArgument(_))));
    }
}

#[test]
fn nonfinite_vertices_and_empty_meshes_do_not_panic() {
    let mut m = shapes::icosphere(1.0, 1);
    m.positions[0] = [f64::NAN, 0.0, 0.0];
    let (out, r) = run(&m);
    assert_eq!(r.nonfinite_faces_removed, 5);
    assert!(out.positions.iter().flatten().all(|x| x.is_finite()));
    assert_closed_outward(&out, [1, 0, 1]);
    let (empty, _) = run(&SurfaceMesh::default());
    assert_eq!(empty.n_faces(), 0);
}

fn data_dir() -> Option<PathBuf> {
    ["/work/shared/data", "../../../shared/data"]
        .iter()
        .map(PathBuf::from)
        .find(|p| p.join("MANIFEST.tsv").exists())
}

#[test]
fn real_meshes_become_closed_oriented_manifolds() {
    let Some(dir) = data_dir() else {
        eprintln!("skipped: shared data directory not found");
        return;
    };
    // small and medium meshes only (the rest are measured with examples/repair_file.rs)
    for name in [
        "trimesh/wallhole.obj",
        "trimesh/joined_tetrahedra.obj",
        "geometry-central/hourglass_ico.obj",
        "pmp-library/hole_capsule.off",
        "mcellteam_mesh_tools/d000_dendrite_soup.obj",
        "mcellteam_mesh_tools/a001_axon_raw.obj",
        "mcellteam_mesh_tools/bad_mesh_too.obj",
        "navis/hemibrain_722817260.ply",
    ] {
        let m = cellmesh_core::io::read(&dir.join(name)).unwrap();
        let (out, r) = run(&m);
        assert!(r.after.is_closed_oriented_manifold, "{name}: {:?}", r.after);
        assert!(r.after.betti.is_some(), "{name}");
        for c in components(&out) {
            assert!(signed_volume(&c) > 0.0, "{name}: a component is inside out");
        }
    }
    // with the self-intersection removal: no intersection left (MeshLab's rules), every piece
    // it cut off outward
    for name in [
        "mcellteam_mesh_tools/bad_mesh_too.obj",
        "navis/hemibrain_722817260.ply",
        "geometry-central/hourglass_ico.obj",
    ] {
        let m = cellmesh_core::io::read(&dir.join(name)).unwrap();
        let (out, r) = repair(&m, &RepairOptions::default()).unwrap();
        assert!(r.after.is_closed_oriented_manifold, "{name}: {:?}", r.after);
        assert!(self_intersecting_faces(&out).is_empty(), "{name}");
        for c in components(&out) {
            assert!(signed_volume(&c) > 0.0, "{name}: a component is inside out");
        }
    }
    let wall = cellmesh_core::io::read(&dir.join("trimesh/wallhole.obj")).unwrap();
    let (out, r) = run(&wall);
    assert_eq!(r.flat_faces_removed, 2);
    assert_eq!(r.after.n_components, 1);
    assert_eq!(r.after.betti, Some([1, 0, 1]));
    assert!(analyze(&out).unwrap().volume().unwrap() > 0.0);
    let hourglass =
        cellmesh_core::io::read(&dir.join("geometry-central/hourglass_ico.obj")).unwrap();
    assert_eq!(run(&hourglass).1.after.betti, Some([2, 0, 2]));
    let moebius = cellmesh_core::io::read(&dir.join("geometry-central/moebius.obj")).unwrap();
    assert!(matches!(
        repair(&moebius, &options()),
        Err(Error::InvalidMesh(_))
    ));
}

/// Random soups on a small integer grid (coincident, collinear and repeated vertices, duplicate
/// and repeated-id faces, non-manifold edges galore): repair never panics, and without the
/// self-intersection removal its output is always edge- and vertex-manifold and consistently
/// oriented (or the input was refused as non-orientable).
#[test]
fn random_soups_come_out_manifold_and_oriented() {
    let mut state = 0x2545_f491_4f6c_dd1du64;
    let mut next = |n: u64| {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        state % n
    };
    let (mut refused, mut repaired) = (0, 0);
    for _ in 0..300 {
        let n_vertices = 4 + next(12) as usize;
        let positions: Vec<[f64; 3]> = (0..n_vertices)
            .map(|_| [next(3) as f64, next(3) as f64, next(3) as f64])
            .collect();
        let faces: Vec<[u32; 3]> = (0..1 + next(20))
            .map(|_| [0, 1, 2].map(|_| next(n_vertices as u64) as u32))
            .collect();
        let m = SurfaceMesh::new(positions, faces).unwrap();
        match repair(&m, &options()) {
            Ok((out, r)) => {
                repaired += 1;
                let a = analyze(&out).unwrap();
                assert_eq!(a.n_nonmanifold_edges, 0, "{m:?}");
                assert_eq!(a.n_nonmanifold_vertices, 0, "{m:?}");
                assert_eq!(a.n_degenerate_faces, 0, "{m:?}");
                assert_eq!(a.n_inconsistently_oriented_edges, 0, "{m:?}");
                assert!(a.is_orientable);
                assert_eq!(r.after.n_faces, out.n_faces());
                // the default (with the removal) must not panic either
                let _ = repair(&m, &RepairOptions::default());
            }
            Err(Error::InvalidMesh(message)) => {
                assert!(message.contains("not orientable"), "{message}");
                refused += 1;
            }
            Err(e) => panic!("unexpected error {e}"),
        }
    }
    assert!(
        repaired > 100 && refused < 200,
        "{repaired} repaired, {refused} refused"
    );
}
