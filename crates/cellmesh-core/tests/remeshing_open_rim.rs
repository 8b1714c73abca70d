//! Remeshing an open sheet with a jagged rim: the rim is a constrained curve (output rim
//! vertices stay on the input rim polyline) and the repair rounds slide output rim vertices onto
//! the rim's outer turns that the coarser chords cut off, so the deviation meets the tolerance.

use cellmesh_core::algo::remeshing::{remesh, RemeshOptions};
use cellmesh_core::mesh::EdgeTable;
use cellmesh_core::{shapes, SurfaceMesh};

fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

fn point_segment(p: [f64; 3], a: [f64; 3], b: [f64; 3]) -> f64 {
    let ab = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
    let ap = [p[0] - a[0], p[1] - a[1], p[2] - a[2]];
    let l2 = ab[0] * ab[0] + ab[1] * ab[1] + ab[2] * ab[2];
    let t = ((ap[0] * ab[0] + ap[1] * ab[1] + ap[2] * ab[2]) / l2).clamp(0.0, 1.0);
    dist(p, [a[0] + t * ab[0], a[1] + t * ab[1], a[2] + t * ab[2]])
}

/// The faces of a level-4 icosphere whose centroid has z > 0.3: an open cap whose rim follows
/// the icosphere's edges (a zig-zag).
fn jagged_cap() -> SurfaceMesh {
    let s = shapes::icosphere(1.0, 4);
    let faces: Vec<[u32; 3]> = s
        .faces
        .iter()
        .copied()
        .filter(|f| f.iter().map(|&v| s.positions[v as usize][2]).sum::<f64>() / 3.0 > 0.3)
        .collect();
    let mut id = vec![u32::MAX; s.positions.len()];
    let mut positions = Vec::new();
    let faces = faces
        .iter()
        .map(|f| {
            f.map(|v| {
                if id[v as usize] == u32::MAX {
                    id[v as usize] = positions.len() as u32;
                    positions.push(s.positions[v as usize]);
                }
                id[v as usize]
            })
        })
        .collect();
    SurfaceMesh::new(positions, faces).expect("valid cap")
}

/// Boundary edges as position pairs, and the boundary vertices.
fn rim(m: &SurfaceMesh) -> (Vec<[[f64; 3]; 2]>, Vec<u32>) {
    let t = EdgeTable::of(m);
    let mut segs = Vec::new();
    let mut verts = Vec::new();
    for e in 0..t.n_edges() {
        if t.valence(e) == 1 {
            let [a, b] = t.edges[e];
            segs.push([m.positions[a as usize], m.positions[b as usize]]);
            verts.extend([a, b]);
        }
    }
    verts.sort_unstable();
    verts.dedup();
    (segs, verts)
}

fn mean_edge(m: &SurfaceMesh) -> f64 {
    let t = EdgeTable::of(m);
    t.edges
        .iter()
        .map(|&[a, b]| dist(m.positions[a as usize], m.positions[b as usize]))
        .sum::<f64>()
        / t.n_edges() as f64
}

#[test]
fn jagged_open_rim_meets_the_tolerance_by_pinning_its_turns() {
    let cap = jagged_cap();
    let (input_rim, _) = rim(&cap);
    let tolerance = 0.05;
    let options = RemeshOptions {
        target_edge_length: Some(2.0 * mean_edge(&cap)),
        tolerance: Some(tolerance),
        ..RemeshOptions::default()
    };
    // without repair rounds the chords cut the rim's outer turns off
    let (_, plain) = remesh(
        &cap,
        &RemeshOptions {
            repair_rounds: 0,
            ..options.clone()
        },
    )
    .unwrap();
    assert!(plain.max_deviation > tolerance, "{}", plain.max_deviation);
    let (out, report) = remesh(&cap, &options).unwrap();
    assert!(report.n_pinned > 0);
    assert!(
        report.max_deviation <= tolerance && report.tolerance_met,
        "deviation {} over {tolerance}",
        report.max_deviation
    );
    // the output rim lies on the input rim polyline
    let (_, out_rim) = rim(&out);
    assert!(!out_rim.is_empty());
    for v in out_rim {
        let p = out.positions[v as usize];
        let d = input_rim
            .iter()
            .map(|s| point_segment(p, s[0], s[1]))
            .fold(f64::INFINITY, f64::min);
        assert!(d < 1e-9, "rim vertex {v} is {d} off the input rim");
    }
}
