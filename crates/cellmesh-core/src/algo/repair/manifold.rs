//! Splitting of non-manifold edges and vertices by duplicating vertices.
//!
//! # Method
//! 1. Every edge with more than two faces is resolved by pairing its faces. Seen along the edge
//!    `a → b` (lower id first), each face is a half-plane at the angle of its third corner. A face
//!    that traverses `a → b` has its normal turned counter-clockwise from its half-plane, so with
//!    outward normals the solid behind it lies clockwise, up to the previous face, which must then
//!    traverse `b → a`. Faces are therefore sorted by angle and each face traversing `b → a` is
//!    paired with the next face counter-clockwise when that one traverses `a → b`: every pair
//!    bounds one wedge of solid. Faces left over (inconsistent orientation) are paired in angular
//!    order; an odd one out stays alone (its edge becomes a boundary edge).
//! 2. Around every vertex, its faces are grouped into fans: two faces are in one fan when they
//!    share an edge at the vertex and are neighbours across it (the two faces of a manifold edge,
//!    or a pair of step 1). The fan with the smallest face keeps the vertex; every other fan gets
//!    a copy of it (appended, same position).
//!
//! Afterwards every edge has at most two faces and every vertex one fan, unless a fan meets the
//! same edge twice (a surface pinched onto itself along the edge at both ends), which is left and
//! shows in the final analysis.

use crate::geometry::{cross, dot, norm, scale, sub};
use crate::mesh::topology::NO_EDGE;
use crate::mesh::{EdgeTable, VertexFaces};

const NONE: u32 = u32::MAX;

/// Split non-manifold edges and vertices. Returns (non-manifold edges, non-manifold vertices)
/// found: the number of edges with more than two faces and of vertices with more than one fan.
///
/// With `cut`, the faces of an edge with more than two faces are not paired but all separated
/// there (each becomes a boundary edge of its own piece once the vertices are split): the
/// fallback for edges that pairing leaves non-manifold.
pub(super) fn split_nonmanifold(
    positions: &mut Vec<[f64; 3]>,
    faces: &mut [[u32; 3]],
    cut: bool,
) -> (usize, usize) {
    let edges = EdgeTable::build(faces);
    // neighbour across each corner's edge
    let mut across = vec![[NONE; 3]; faces.len()];
    let corner_of = |f: u32, e: usize| -> Option<usize> {
        (0..3).find(|&c| edges.face_edges[f as usize][c] == e as u32)
    };
    let mut n_edges_split = 0;
    for e in 0..edges.n_edges() {
        let inc = edges.faces_of(e);
        if inc.len() == 2 && inc[0] != inc[1] {
            for (f, g) in [(inc[0], inc[1]), (inc[1], inc[0])] {
                if let Some(c) = corner_of(f, e) {
                    across[f as usize][c] = g;
                }
            }
        } else if inc.len() > 2 {
            n_edges_split += 1;
            if cut {
                continue;
            }
            for [f, g] in pair_around_edge(positions, faces, edges.edges[e], inc) {
                if let (Some(cf), Some(cg)) = (corner_of(f, e), corner_of(g, e)) {
                    across[f as usize][cf] = g;
                    across[g as usize][cg] = f;
                }
            }
        }
    }
    let n_vertices = positions.len();
    let vf = VertexFaces::build(n_vertices, faces);
    let mut n_vertices_split = 0;
    let mut parent: Vec<usize> = Vec::new();
    for v in 0..n_vertices as u32 {
        let around = vf.of(v as usize);
        if around.len() <= 1 {
            continue;
        }
        parent.clear();
        parent.extend(0..around.len());
        for (i, &f) in around.iter().enumerate() {
            for (&e, &g) in edges.face_edges[f as usize].iter().zip(&across[f as usize]) {
                if e == NO_EDGE || g == NONE {
                    continue;
                }
                // faces are renamed as vertices split: test incidence on the original ids
                let [a, b] = edges.edges[e as usize];
                if a != v && b != v {
                    continue;
                }
                if let Ok(j) = around.binary_search(&g) {
                    let (ri, rj) = (find(&mut parent, i), find(&mut parent, j));
                    if ri != rj {
                        parent[ri.max(rj)] = ri.min(rj);
                    }
                }
            }
        }
        // roots in order of their smallest face; root 0 keeps v
        let mut copy_of_root: Vec<u32> = vec![NONE; around.len()];
        let mut n_fans = 0;
        for i in 0..around.len() {
            let r = find(&mut parent, i);
            if copy_of_root[r] == NONE {
                copy_of_root[r] = if n_fans == 0 {
                    v
                } else {
                    positions.push(positions[v as usize]);
                    (positions.len() - 1) as u32
                };
                n_fans += 1;
            }
            let id = copy_of_root[r];
            if id != v {
                for x in faces[around[i] as usize].iter_mut() {
                    if *x == v {
                        *x = id;
                    }
                }
            }
        }
        if n_fans > 1 {
            n_vertices_split += 1;
        }
    }
    (n_edges_split, n_vertices_split)
}

/// Pairs of faces around the non-manifold edge `[a, b]` (see the module documentation).
fn pair_around_edge(
    positions: &[[f64; 3]],
    faces: &[[u32; 3]],
    [a, b]: [u32; 2],
    incident: &[u32],
) -> Vec<[u32; 2]> {
    let pa = positions[a as usize];
    let axis = sub(positions[b as usize], pa);
    let l = norm(axis);
    let z = if l > 0.0 {
        scale(axis, 1.0 / l)
    } else {
        [0.0, 0.0, 1.0]
    };
    let mut list: Vec<u32> = incident.to_vec();
    list.sort_unstable();
    list.dedup();
    // (angle, face, traverses a -> b)
    let mut around: Vec<(f64, u32, bool)> = Vec::with_capacity(list.len());
    let mut x_axis: Option<[f64; 3]> = None;
    for &f in &list {
        let t = faces[f as usize];
        let Some(c) =
            (0..3).find(|&c| t[c] == a && t[(c + 1) % 3] == b || t[c] == b && t[(c + 1) % 3] == a)
        else {
            continue;
        };
        let forward = t[c] == a;
        let opposite = t[(c + 2) % 3];
        let u = sub(positions[opposite as usize], pa);
        let u = sub(u, scale(z, dot(u, z)));
        let x = *x_axis.get_or_insert_with(|| {
            let n = norm(u);
            if n > 0.0 {
                scale(u, 1.0 / n)
            } else {
                any_perpendicular(z)
            }
        });
        let y = cross(z, x);
        let angle = dot(u, y).atan2(dot(u, x));
        let angle = if angle.is_finite() { angle } else { 0.0 };
        around.push((angle, f, forward));
    }
    around.sort_by(|p, q| p.0.total_cmp(&q.0).then(p.1.cmp(&q.1)));
    let k = around.len();
    let mut paired = vec![false; k];
    let mut pairs = Vec::new();
    if k < 2 {
        return pairs;
    }
    for i in 0..k {
        let j = (i + 1) % k;
        if !paired[i] && !paired[j] && i != j && !around[i].2 && around[j].2 {
            paired[i] = true;
            paired[j] = true;
            pairs.push([around[i].1, around[j].1]);
        }
    }
    let rest: Vec<usize> = (0..k).filter(|&i| !paired[i]).collect();
    for two in rest.chunks_exact(2) {
        pairs.push([around[two[0]].1, around[two[1]].1]);
    }
    pairs
}

fn any_perpendicular(z: [f64; 3]) -> [f64; 3] {
    let helper = if z[0].abs() < 0.9 {
        [1.0, 0.0, 0.0]
    } else {
        [0.0, 1.0, 0.0]
    };
    let p = cross(z, helper);
    let n = norm(p);
    if n > 0.0 {
        scale(p, 1.0 / n)
    } else {
        [1.0, 0.0, 0.0]
    }
}

fn find(p: &mut [usize], mut x: usize) -> usize {
    while p[x] != x {
        p[x] = p[p[x]];
        x = p[x];
    }
    x
}
