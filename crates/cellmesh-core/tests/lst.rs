//! Local structure tensor: eigenvalues on analytic shapes.

use cellmesh_core::algo::lst::{
    classify, local_structure_tensors, vertex_normals, ClassifyOptions, VertexClass,
};
use cellmesh_core::geometry::{dot, norm};
use cellmesh_core::{shapes, SurfaceMesh};

/// Flat `n × n` grid of squares split into triangles, in z = 0, counter-clockwise from +z.
fn grid(n: u32) -> SurfaceMesh {
    let mut p = Vec::new();
    for j in 0..=n {
        for i in 0..=n {
            p.push([i as f64, j as f64, 0.0]);
        }
    }
    let id = |i: u32, j: u32| j * (n + 1) + i;
    let mut f = Vec::new();
    for j in 0..n {
        for i in 0..n {
            f.push([id(i, j), id(i + 1, j), id(i + 1, j + 1)]);
            f.push([id(i, j), id(i + 1, j + 1), id(i, j + 1)]);
        }
    }
    SurfaceMesh::new(p, f).unwrap()
}

#[test]
fn vertex_normals_are_unit_and_outward_on_a_sphere() {
    let m = shapes::icosphere(2.0, 3);
    let n = vertex_normals(&m);
    for (p, q) in m.positions.iter().zip(&n) {
        assert!((norm(*q) - 1.0).abs() < 1e-12);
        assert!(dot(*p, *q) / norm(*p) > 0.999);
    }
}

#[test]
fn isolated_vertex_has_zero_normal_and_tensor() {
    let mut m = shapes::one_ring(5);
    m.positions.push([5.0, 5.0, 5.0]);
    let n = vertex_normals(&m);
    assert_eq!(n[6], [0.0; 3]);
    let t = local_structure_tensors(&m, 2);
    assert_eq!(t[6].eigenvalues, [0.0; 3]);
    assert_eq!(classify(&t[6], &ClassifyOptions::default()), VertexClass::Plane);
}

#[test]
fn plane_has_one_dominant_direction() {
    let m = grid(8);
    let t = local_structure_tensors(&m, 2);
    for l in &t {
        assert!(l.eigenvalues[0] >= 4.0);
        assert!(l.eigenvalues[1].abs() < 1e-9 && l.eigenvalues[2].abs() < 1e-9);
        assert!((l.eigenvectors[0][2].abs() - 1.0).abs() < 1e-9);
        assert_eq!(classify(l, &ClassifyOptions::default()), VertexClass::Plane);
    }
    // interior vertex, 2-ring of the diagonal grid: itself + 6 + 12 = 19 vertices
    let centre = (4 * 9 + 4) as usize;
    assert!((t[centre].eigenvalues[0] - 19.0).abs() < 1e-9);
}

#[test]
fn cylinder_has_two_directions_and_the_axis_as_e3() {
    // thin torus with a square cross-section: locally a cylinder whose 2-ring normals cover
    // the whole cross-section (±radial, ±z); its axis is the major circle's tangent
    let m = shapes::torus(10.0, 1.0, 400, 4);
    let t = local_structure_tensors(&m, 2);
    for (v, l) in t.iter().enumerate() {
        let [l1, l2, l3] = l.eigenvalues;
        assert!(l2 / l1 > 0.5, "vertex {v}: {:?}", l.eigenvalues);
        assert!(l3 / l1 < 1e-3, "vertex {v}: {:?}", l.eigenvalues);
        let p = m.positions[v];
        let r = (p[0] * p[0] + p[1] * p[1]).sqrt();
        let tangent = [-p[1] / r, p[0] / r, 0.0];
        assert!(dot(l.eigenvectors[2], tangent).abs() > 0.999);
        assert_eq!(classify(l, &ClassifyOptions::default()), VertexClass::RidgeValley);
    }
}

#[test]
fn sphere_has_three_similar_eigenvalues() {
    // icosahedron: the 3-ring is all 12 vertices, Σ n⊗n = 4 I
    let m = shapes::icosphere(1.0, 0);
    for l in local_structure_tensors(&m, 3) {
        for k in 0..3 {
            assert!((l.eigenvalues[k] - 4.0).abs() < 1e-9, "{:?}", l.eigenvalues);
        }
    }
    // 2-ring: all but the antipode, 4 I − n⊗n: eigenvalues 4, 4, 3 with E3 the normal
    let n = vertex_normals(&m);
    for (v, l) in local_structure_tensors(&m, 2).iter().enumerate() {
        assert!((l.eigenvalues[0] - 4.0).abs() < 1e-9);
        assert!((l.eigenvalues[1] - 4.0).abs() < 1e-9);
        assert!((l.eigenvalues[2] - 3.0).abs() < 1e-9);
        assert!(dot(l.eigenvectors[2], n[v]).abs() > 1.0 - 1e-9);
        assert_eq!(classify(l, &ClassifyOptions::default()), VertexClass::SphereSaddle);
    }
}

#[test]
fn ring_zero_is_the_vertex_alone() {
    let m = shapes::icosphere(1.0, 2);
    for l in local_structure_tensors(&m, 0) {
        assert!((l.eigenvalues[0] - 1.0).abs() < 1e-12);
        assert!(l.eigenvalues[1].abs() < 1e-12);
    }
}

#[test]
fn deterministic_across_thread_counts() {
    let m = shapes::icosphere(1.0, 4);
    let run = |threads| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| local_structure_tensors(&m, 2))
    };
    assert_eq!(run(1), run(2));
}
