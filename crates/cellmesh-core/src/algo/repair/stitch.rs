//! Flat (zero-area) faces and T-junctions.
//!
//! A face is *flat* when the distance of its corner opposite the longest edge from that edge is at
//! most the weld tolerance. Such a face covers no area: removing it opens a slit whose two sides
//! are the long edge and the two short ones, with the middle vertex lying on the long edge. That
//! is exactly a T-junction, which [`stitch_t_junctions`] closes by splitting the face on the other
//! side of the long edge at the vertex (the edge flip of the classical sliver removal, without a
//! special case). Panels of a soup meeting along edges with vertices on each other's edges are
//! stitched the same way.

use super::Work;
use crate::algo::bvh::{Aabb, Bvh};
use crate::geometry::{add, cross, dist, dot, norm, scale, sub, Vec3};
use crate::mesh::EdgeTable;

/// True when the triangle's corner opposite its longest edge is within `tolerance` of that edge's
/// line (the triangle covers no area at that resolution), or when a coordinate is not finite.
pub(super) fn is_flat(t: [Vec3; 3], tolerance: f64) -> bool {
    if t.iter().flatten().any(|x| !x.is_finite()) {
        return true;
    }
    let longest = (0..3)
        .map(|i| dist(t[i], t[(i + 1) % 3]))
        .fold(0.0f64, f64::max);
    if longest == 0.0 {
        return true;
    }
    let twice_area = norm(cross(sub(t[1], t[0]), sub(t[2], t[0])));
    twice_area / longest <= tolerance
}

/// Split every boundary edge at the boundary vertices that lie on it (closer than `tolerance` to
/// the segment and farther than `tolerance` from both ends). Returns (vertex–edge insertions,
/// faces split).
///
/// A face with splits on one edge becomes a fan from its opposite corner; a face with splits on
/// several edges gets a vertex at its centroid and a fan from it. New faces keep the face's marker
/// and orientation; the first takes the face's slot, the others are appended.
pub(super) fn stitch_t_junctions(w: &mut Work, tolerance: f64) -> (usize, usize) {
    let edges = EdgeTable::build(&w.faces);
    let boundary: Vec<u32> = (0..edges.n_edges() as u32)
        .filter(|&e| edges.is_boundary(e as usize))
        .collect();
    if boundary.is_empty() || tolerance.is_nan() || tolerance <= 0.0 {
        return (0, 0);
    }
    let mut is_boundary_vertex = vec![false; w.positions.len()];
    for &e in &boundary {
        for v in edges.edges[e as usize] {
            is_boundary_vertex[v as usize] = true;
        }
    }
    let p = &w.positions;
    let boxes: Vec<Aabb> = boundary
        .iter()
        .map(|&e| {
            let [a, b] = edges.edges[e as usize];
            let bx = Aabb::from_points(&[p[a as usize], p[b as usize]]);
            Aabb {
                min: sub(bx.min, [tolerance; 3]),
                max: add(bx.max, [tolerance; 3]),
            }
        })
        .collect();
    let bvh = Bvh::build(&boxes);
    // (boundary edge index, parameter from the lower id, vertex)
    let mut hits: Vec<(u32, f64, u32)> = Vec::new();
    for v in 0..p.len() as u32 {
        if !is_boundary_vertex[v as usize] {
            continue;
        }
        let q = p[v as usize];
        if q.iter().any(|x| !x.is_finite()) {
            continue;
        }
        bvh.for_each_in_box(&Aabb::from_point(q), |i| {
            let [a, b] = edges.edges[boundary[i as usize] as usize];
            if a == v || b == v {
                return;
            }
            let (pa, pb) = (p[a as usize], p[b as usize]);
            let ab = sub(pb, pa);
            let len2 = dot(ab, ab);
            if len2.is_nan() || len2 <= 0.0 {
                return;
            }
            let t = dot(sub(q, pa), ab) / len2;
            let len = len2.sqrt();
            if t * len <= tolerance || (1.0 - t) * len <= tolerance {
                return;
            }
            let foot = add(pa, scale(ab, t));
            if dist(foot, q) <= tolerance {
                hits.push((i, t, v));
            }
        });
    }
    if hits.is_empty() {
        return (0, 0);
    }
    hits.sort_by(|x, y| x.0.cmp(&y.0).then(x.1.total_cmp(&y.1)).then(x.2.cmp(&y.2)));
    hits.dedup_by(|x, y| x.0 == y.0 && x.2 == y.2);
    let n_insertions = hits.len();
    // splits per face corner: (face, corner) -> vertices ordered from faces[f][c] to the next
    let mut per_face: Vec<(u32, usize, Vec<u32>)> = Vec::new();
    let mut i = 0;
    while i < hits.len() {
        let edge_index = hits[i].0;
        let mut j = i;
        while j < hits.len() && hits[j].0 == edge_index {
            j += 1;
        }
        let e = boundary[edge_index as usize] as usize;
        let f = edges.faces_of(e)[0];
        let c = (0..3)
            .find(|&c| edges.face_edges[f as usize][c] == e as u32)
            .unwrap_or(0);
        let mut vs: Vec<u32> = hits[i..j].iter().map(|h| h.2).collect();
        if w.faces[f as usize][c] != edges.edges[e][0] {
            vs.reverse();
        }
        per_face.push((f, c, vs));
        i = j;
    }
    per_face.sort_by_key(|x| (x.0, x.1));
    let mut n_split = 0;
    let mut k = 0;
    while k < per_face.len() {
        let f = per_face[k].0 as usize;
        let mut inserted: [Vec<u32>; 3] = Default::default();
        while k < per_face.len() && per_face[k].0 as usize == f {
            inserted[per_face[k].1] = std::mem::take(&mut per_face[k].2);
            k += 1;
        }
        let face = w.faces[f];
        let with_splits: Vec<usize> = (0..3).filter(|&c| !inserted[c].is_empty()).collect();
        let mut triangles = Vec::new();
        if with_splits.len() == 1 {
            let c = with_splits[0];
            let apex = face[(c + 2) % 3];
            let mut chain = vec![face[c]];
            chain.extend_from_slice(&inserted[c]);
            chain.push(face[(c + 1) % 3]);
            for s in chain.windows(2) {
                triangles.push([s[0], s[1], apex]);
            }
        } else {
            let mut polygon = Vec::new();
            for c in 0..3 {
                polygon.push(face[c]);
                polygon.extend_from_slice(&inserted[c]);
            }
            let t = [0, 1, 2].map(|c| w.positions[face[c] as usize]);
            let centre = scale(add(add(t[0], t[1]), t[2]), 1.0 / 3.0);
            let centre_id = w.positions.len() as u32;
            w.positions.push(centre);
            for s in 0..polygon.len() {
                triangles.push([polygon[s], polygon[(s + 1) % polygon.len()], centre_id]);
            }
        }
        n_split += 1;
        w.faces[f] = triangles[0];
        for t in &triangles[1..] {
            w.push_like(f, *t);
        }
    }
    (n_insertions, n_split)
}
