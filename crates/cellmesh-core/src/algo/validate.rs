//! Validation: defects, topology (components, Euler characteristic, Betti numbers, orientation)
//! and enclosed volume of a surface mesh as it is, without changing it.
//!
//! # Conventions
//! - Vertices are compared by id only; weld first ([`crate::mesh::weld`]) to compare positions.
//! - Components are vertex-connected components of the faces (a vertex no face uses is in none).
//! - The Euler characteristic is `V − E + F` of the surface the faces form: `V` the vertices some
//!   face uses (unreferenced vertices are counted apart), `E` the unique undirected edges between
//!   distinct vertex ids, `F` every face.
//! - Betti numbers (β0, β1, β2) are those of the surface the faces form. They are given only for a
//!   mesh that is an orientable 2-manifold (possibly with boundary): every edge has one or two faces,
//!   every vertex has one fan of faces, no face repeats a vertex id, and every component can be
//!   oriented. Otherwise the reason is returned instead of a number that would be wrong.
//! - A component is closed when every edge in it has exactly two faces and it is orientable; its
//!   volume is the sum over its edge-connected pieces of |signed volume| after orienting each piece.

use rayon::prelude::*;

use crate::geometry::signed_volume_about;
use crate::mesh::topology::NO_EDGE;
use crate::mesh::{EdgeTable, SurfaceMesh, VertexFaces};

/// Why Betti numbers are not given.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum BettiUndefined {
    NonManifoldEdges(usize),
    NonManifoldVertices(usize),
    DegenerateFaces(usize),
    NonOrientable,
}

impl std::fmt::Display for BettiUndefined {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            BettiUndefined::NonManifoldEdges(n) => {
                write!(f, "not defined: non-manifold ({n} edges with more than two faces)")
            }
            BettiUndefined::NonManifoldVertices(n) => {
                write!(f, "not defined: non-manifold ({n} vertices with more than one fan of faces)")
            }
            BettiUndefined::DegenerateFaces(n) => {
                write!(f, "not defined: {n} faces repeat a vertex")
            }
            BettiUndefined::NonOrientable => write!(f, "not defined: non-orientable"),
        }
    }
}

/// Everything [`analyze`] finds.
#[derive(Debug, Clone)]
pub struct Analysis {
    pub n_vertices: usize,
    pub n_faces: usize,
    pub n_edges: usize,
    pub n_boundary_edges: usize,
    pub n_nonmanifold_edges: usize,
    pub n_nonmanifold_vertices: usize,
    /// Vertices no face uses.
    pub n_unreferenced_vertices: usize,
    /// Vertices with a NaN or infinite coordinate.
    pub n_nonfinite_vertices: usize,
    /// Faces that repeat a vertex id.
    pub n_degenerate_faces: usize,
    /// Faces of zero area with three distinct vertex ids (collinear or coincident corners).
    pub n_zero_area_faces: usize,
    /// Faces beyond the first with the same vertex set.
    pub n_duplicate_faces: usize,
    /// Connected components of the graph of boundary edges.
    pub n_boundary_loops: usize,
    /// Manifold edges whose two faces traverse it in the same direction.
    pub n_inconsistently_oriented_edges: usize,
    /// Every edge-connected piece can be oriented consistently.
    pub is_orientable: bool,
    pub n_components: usize,
    pub euler_characteristic: i64,
    pub betti: Result<[usize; 3], BettiUndefined>,
    /// Components that are closed (see the module conventions).
    pub n_closed_components: usize,
    /// |Enclosed volume| of each closed component, in component order.
    pub component_volumes: Vec<f64>,
    /// Component of every vertex (`u32::MAX` for unreferenced vertices), numbered by first face.
    pub vertex_component: Vec<u32>,
    /// Component of every face.
    pub face_component: Vec<u32>,
    /// Ids of the non-manifold vertices, ascending.
    pub nonmanifold_vertices: Vec<u32>,
    /// Ids of the non-manifold edges as `[a, b]`, ascending.
    pub nonmanifold_edges: Vec<[u32; 2]>,
    pub area: f64,
}

impl Analysis {
    /// Sum of the closed components' volumes, `None` when no component is closed.
    pub fn volume(&self) -> Option<f64> {
        if self.component_volumes.is_empty() {
            None
        } else {
            Some(self.component_volumes.iter().sum())
        }
    }

    /// Closed (no boundary edge), edge-manifold, vertex-manifold, oriented, no degenerate faces.
    pub fn is_closed_oriented_manifold(&self) -> bool {
        self.n_faces > 0
            && self.n_boundary_edges == 0
            && self.n_nonmanifold_edges == 0
            && self.n_nonmanifold_vertices == 0
            && self.n_degenerate_faces == 0
            && self.n_inconsistently_oriented_edges == 0
            && self.is_orientable
    }
}

struct UnionFind {
    parent: Vec<u32>,
}

impl UnionFind {
    fn new(n: usize) -> Self {
        UnionFind {
            parent: (0..n as u32).collect(),
        }
    }
    fn find(&mut self, mut x: u32) -> u32 {
        while self.parent[x as usize] != x {
            let p = self.parent[x as usize];
            self.parent[x as usize] = self.parent[p as usize];
            x = p;
        }
        x
    }
    fn union(&mut self, a: u32, b: u32) {
        let (ra, rb) = (self.find(a), self.find(b));
        if ra != rb {
            // smaller root wins: deterministic
            if ra < rb {
                self.parent[rb as usize] = ra;
            } else {
                self.parent[ra as usize] = rb;
            }
        }
    }
}

/// Analyse a mesh. The mesh must pass [`SurfaceMesh::check_indices`].
///
/// # Errors
/// [`crate::Error::IndexOutOfRange`] / [`crate::Error::InvalidMesh`] from `check_indices`.
pub fn analyze(mesh: &SurfaceMesh) -> crate::Result<Analysis> {
    mesh.check_indices()?;
    analyze_with_edges(mesh, &EdgeTable::of(mesh))
}

/// [`analyze`] with an edge table the caller already built for `mesh`.
///
/// # Errors
/// As [`analyze`]; also [`crate::Error::InvalidArgument`] when `edges` is not of `mesh`.
pub fn analyze_with_edges(mesh: &SurfaceMesh, edges: &EdgeTable) -> crate::Result<Analysis> {
    mesh.check_indices()?;
    if edges.face_edges.len() != mesh.n_faces() {
        return Err(crate::Error::InvalidArgument(
            "the edge table was built for another mesh".into(),
        ));
    }
    let nv = mesh.n_vertices();
    let nf = mesh.n_faces();
    let faces = &mesh.faces;
    let vf = VertexFaces::build(nv, faces);

    let n_nonfinite_vertices = mesh
        .positions
        .par_iter()
        .filter(|p| p.iter().any(|x| !x.is_finite()))
        .count();
    let degenerate: Vec<bool> = faces
        .par_iter()
        .map(|f| f[0] == f[1] || f[1] == f[2] || f[0] == f[2])
        .collect();
    let n_degenerate_faces = degenerate.iter().filter(|&&d| d).count();
    let areas = super::quality::face_areas(mesh);
    let n_zero_area_faces = areas
        .iter()
        .zip(&degenerate)
        .filter(|(a, d)| **a == 0.0 && !**d)
        .count();
    let area: f64 = areas.iter().filter(|a| a.is_finite()).sum();

    let n_duplicate_faces = count_duplicate_faces(faces, &edges);

    // edges
    let n_edges = edges.n_edges();
    let mut n_boundary_edges = 0;
    let mut nonmanifold_edges = Vec::new();
    for e in 0..n_edges {
        match edges.valence(e) {
            1 => n_boundary_edges += 1,
            2 => {}
            _ => nonmanifold_edges.push(edges.edges[e]),
        }
    }

    // boundary loops: components of the boundary-edge graph
    let n_boundary_loops = {
        let mut uf = UnionFind::new(nv);
        let mut used = vec![false; nv];
        for e in 0..n_edges {
            if edges.is_boundary(e) {
                let [a, b] = edges.edges[e];
                uf.union(a, b);
                used[a as usize] = true;
                used[b as usize] = true;
            }
        }
        (0..nv as u32)
            .filter(|&v| used[v as usize] && uf.find(v) == v)
            .count()
    };

    // non-manifold vertices: more than one fan around the vertex
    let nonmanifold_vertices: Vec<u32> = (0..nv as u32)
        .into_par_iter()
        .filter(|&v| fan_count(v, faces, &edges, &vf) > 1)
        .collect();

    // components (vertex-connected)
    let mut uf = UnionFind::new(nv);
    for f in faces {
        uf.union(f[0], f[1]);
        uf.union(f[1], f[2]);
    }
    let mut root_id = vec![u32::MAX; nv];
    let mut vertex_component = vec![u32::MAX; nv];
    let mut face_component = vec![0u32; nf];
    let mut n_components = 0u32;
    for (fi, f) in faces.iter().enumerate() {
        let r = uf.find(f[0]) as usize;
        if root_id[r] == u32::MAX {
            root_id[r] = n_components;
            n_components += 1;
        }
        face_component[fi] = root_id[r];
    }
    for f in faces {
        for &v in f {
            vertex_component[v as usize] = root_id[uf.find(v) as usize];
        }
    }
    let n_unreferenced_vertices = vertex_component.iter().filter(|&&c| c == u32::MAX).count();

    // orientation: propagate flips over edges with exactly two faces
    let (orient, piece, is_orientable_piece, n_inconsistent) = orient_pieces(faces, &edges);
    let n_pieces = is_orientable_piece.len();
    let is_orientable = is_orientable_piece.iter().all(|&o| o);

    // per-component closedness and orientability
    let nc = n_components as usize;
    let mut comp_closed = vec![true; nc];
    for e in 0..n_edges {
        if edges.valence(e) != 2 {
            let f = edges.faces_of(e)[0] as usize;
            comp_closed[face_component[f] as usize] = false;
        }
    }
    for (fi, d) in degenerate.iter().enumerate() {
        if *d {
            comp_closed[face_component[fi] as usize] = false;
        }
    }
    for fi in 0..nf {
        if !is_orientable_piece[piece[fi] as usize] {
            comp_closed[face_component[fi] as usize] = false;
        }
    }
    // signed volume per piece, about the bounding-box centre for accuracy
    let centre = mesh.bounding_box_centre();
    let mut piece_volume = vec![0.0f64; n_pieces];
    for (fi, f) in faces.iter().enumerate() {
        let [a, b, c] = f.map(|k| mesh.positions[k as usize]);
        let v = signed_volume_about(centre, a, b, c);
        piece_volume[piece[fi] as usize] += if orient[fi] { -v } else { v };
    }
    let mut comp_volume = vec![0.0f64; nc];
    let mut piece_seen = vec![false; n_pieces];
    for fi in 0..nf {
        let p = piece[fi] as usize;
        if !piece_seen[p] {
            piece_seen[p] = true;
            comp_volume[face_component[fi] as usize] += piece_volume[p].abs();
        }
    }
    let component_volumes: Vec<f64> = (0..nc)
        .filter(|&c| comp_closed[c])
        .map(|c| comp_volume[c])
        .collect();
    let n_closed_components = component_volumes.len();

    let euler_characteristic =
        (nv - n_unreferenced_vertices) as i64 - n_edges as i64 + nf as i64;

    let betti = if !nonmanifold_edges.is_empty() {
        Err(BettiUndefined::NonManifoldEdges(nonmanifold_edges.len()))
    } else if n_degenerate_faces > 0 {
        Err(BettiUndefined::DegenerateFaces(n_degenerate_faces))
    } else if !nonmanifold_vertices.is_empty() {
        Err(BettiUndefined::NonManifoldVertices(nonmanifold_vertices.len()))
    } else if !is_orientable {
        Err(BettiUndefined::NonOrientable)
    } else {
        // χ = β0 − β1 + β2
        let chi = euler_characteristic;
        let b0 = nc as i64;
        let b2 = (0..nc).filter(|&c| comp_closed[c]).count() as i64;
        let b1 = b0 + b2 - chi;
        debug_assert!(b1 >= 0);
        Ok([b0 as usize, b1.max(0) as usize, b2 as usize])
    };

    Ok(Analysis {
        n_vertices: nv,
        n_faces: nf,
        n_edges,
        n_boundary_edges,
        n_nonmanifold_edges: nonmanifold_edges.len(),
        n_nonmanifold_vertices: nonmanifold_vertices.len(),
        n_unreferenced_vertices,
        n_nonfinite_vertices,
        n_degenerate_faces,
        n_zero_area_faces,
        n_duplicate_faces,
        n_boundary_loops,
        n_inconsistently_oriented_edges: n_inconsistent,
        is_orientable,
        n_components: nc,
        euler_characteristic,
        betti,
        n_closed_components,
        component_volumes,
        vertex_component,
        face_component,
        nonmanifold_vertices,
        nonmanifold_edges,
        area,
    })
}

/// Faces beyond the first with the same vertex set. Two such faces share every edge, so only
/// the faces on one edge of each face need comparing; faces with no edge at all (`[a, a, a]`) are
/// compared among themselves.
fn count_duplicate_faces(faces: &[[u32; 3]], edges: &EdgeTable) -> usize {
    let key = |f: &[u32; 3]| {
        let mut k = *f;
        k.sort_unstable();
        k
    };
    let on_edges: usize = (0..faces.len())
        .into_par_iter()
        .filter(|&f| {
            let Some(&e) = edges.face_edges[f].iter().find(|&&e| e != NO_EDGE) else {
                return false;
            };
            let kf = key(&faces[f]);
            edges
                .faces_of(e as usize)
                .iter()
                .any(|&g| (g as usize) < f && key(&faces[g as usize]) == kf)
        })
        .count();
    let mut points: Vec<u32> = faces
        .iter()
        .filter(|f| f[0] == f[1] && f[1] == f[2])
        .map(|f| f[0])
        .collect();
    let n_points = points.len();
    points.sort_unstable();
    points.dedup();
    on_edges + (n_points - points.len())
}

/// Number of fans of faces around `v`: groups of its faces connected through edges at `v` that
/// have exactly two faces.
fn fan_count(v: u32, faces: &[[u32; 3]], edges: &EdgeTable, vf: &VertexFaces) -> usize {
    let around = vf.of(v as usize);
    if around.len() <= 1 {
        return around.len();
    }
    // tiny local union-find over the faces around v
    let mut parent: Vec<usize> = (0..around.len()).collect();
    fn find(p: &mut [usize], mut x: usize) -> usize {
        while p[x] != x {
            p[x] = p[p[x]];
            x = p[x];
        }
        x
    }
    for (i, &f) in around.iter().enumerate() {
        let fv = faces[f as usize];
        for c in 0..3 {
            let e = edges.face_edges[f as usize][c];
            if e == NO_EDGE {
                continue;
            }
            let (a, b) = (fv[c], fv[(c + 1) % 3]);
            if a != v && b != v {
                continue;
            }
            let inc = edges.faces_of(e as usize);
            if inc.len() != 2 || inc[0] == inc[1] {
                continue;
            }
            let other = if inc[0] == f { inc[1] } else { inc[0] };
            if let Ok(j) = around.binary_search(&other) {
                let (ri, rj) = (find(&mut parent, i), find(&mut parent, j));
                if ri != rj {
                    parent[ri.max(rj)] = ri.min(rj);
                }
            }
        }
    }
    (0..around.len()).filter(|&i| find(&mut parent, i) == i).count()
}

/// Orient each edge-connected piece by breadth-first search over edges with exactly two faces.
///
/// Returns per face whether it must be flipped to agree with the first face of its piece, the
/// piece of every face, whether each piece is orientable, and the number of edges whose two faces
/// traverse them in the same direction as stored.
pub(crate) fn orient_pieces(
    faces: &[[u32; 3]],
    edges: &EdgeTable,
) -> (Vec<bool>, Vec<u32>, Vec<bool>, usize) {
    let nf = faces.len();
    let mut flip = vec![false; nf];
    let mut piece = vec![u32::MAX; nf];
    let mut orientable = Vec::new();
    let dir = |f: usize, e: u32| -> Option<bool> {
        // true when face f traverses edge e from lower to higher id
        for c in 0..3 {
            if edges.face_edges[f][c] == e {
                return Some(faces[f][c] < faces[f][(c + 1) % 3]);
            }
        }
        None
    };
    let mut n_inconsistent = 0;
    for e in 0..edges.n_edges() {
        let inc = edges.faces_of(e);
        if inc.len() == 2 && inc[0] != inc[1] {
            let (d0, d1) = (dir(inc[0] as usize, e as u32), dir(inc[1] as usize, e as u32));
            if d0 == d1 {
                n_inconsistent += 1;
            }
        }
    }
    let mut queue = std::collections::VecDeque::new();
    for start in 0..nf {
        if piece[start] != u32::MAX {
            continue;
        }
        let id = orientable.len() as u32;
        orientable.push(true);
        piece[start] = id;
        queue.push_back(start);
        while let Some(f) = queue.pop_front() {
            for c in 0..3 {
                let e = edges.face_edges[f][c];
                if e == NO_EDGE {
                    continue;
                }
                let inc = edges.faces_of(e as usize);
                if inc.len() != 2 || inc[0] == inc[1] {
                    continue;
                }
                let g = if inc[0] as usize == f { inc[1] } else { inc[0] } as usize;
                let df = dir(f, e).unwrap_or(false) ^ flip[f];
                let dg_stored = dir(g, e).unwrap_or(false);
                // consistent orientation: g traverses e opposite to f
                let want_flip = dg_stored == df;
                if piece[g] == u32::MAX {
                    piece[g] = id;
                    flip[g] = want_flip;
                    queue.push_back(g);
                } else if flip[g] != want_flip {
                    orientable[id as usize] = false;
                }
            }
        }
    }
    (flip, piece, orientable, n_inconsistent)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::shapes;

    #[test]
    fn closed_shapes_have_expected_topology() {
        let s = analyze(&shapes::icosphere(1.0, 4)).unwrap();
        assert_eq!(s.euler_characteristic, 2);
        assert_eq!(s.betti, Ok([1, 0, 1]));
        assert!(s.is_closed_oriented_manifold());
        let exact = 4.0 / 3.0 * std::f64::consts::PI;
        assert!((s.volume().unwrap() - exact).abs() / exact < 0.02);

        let t = analyze(&shapes::torus(2.0, 0.5, 32, 16)).unwrap();
        assert_eq!(t.euler_characteristic, 0);
        assert_eq!(t.betti, Ok([1, 2, 1]));
    }

    #[test]
    fn open_cone_is_a_disc() {
        let c = analyze(&shapes::open_cone(1.0, 1.0, 12)).unwrap();
        assert_eq!(c.n_boundary_edges, 12);
        assert_eq!(c.n_boundary_loops, 1);
        assert_eq!(c.betti, Ok([1, 0, 0]));
        assert_eq!(c.volume(), None);
    }

    #[test]
    fn bowtie_vertex_is_non_manifold() {
        let b = analyze(&shapes::bowtie_tetrahedra()).unwrap();
        assert_eq!(b.n_nonmanifold_vertices, 1);
        assert_eq!(b.n_nonmanifold_edges, 0);
        assert_eq!(b.n_components, 1);
        assert!(b.betti.is_err());
        // both tetrahedra are closed: one component with the volume of both
        assert_eq!(b.n_closed_components, 1);
        let one = analyze(&shapes::tetrahedron()).unwrap().volume().unwrap();
        assert!((b.volume().unwrap() - 2.0 * one).abs() < 1e-12);
    }

    #[test]
    fn duplicate_faces_are_counted_once_per_extra_copy() {
        let mut m = shapes::icosphere(1.0, 1);
        let f0 = m.faces[0];
        m.faces.push([f0[1], f0[2], f0[0]]); // same triangle, rotated
        m.faces.push([f0[2], f0[1], f0[0]]); // same triangle, flipped
        m.faces.push([3, 3, 5]);
        m.faces.push([3, 5, 3]);
        m.faces.push([7, 7, 7]);
        m.faces.push([7, 7, 7]);
        m.markers.resize(m.faces.len(), 0);
        let a = analyze(&m).unwrap();
        assert_eq!(a.n_duplicate_faces, 2 + 1 + 1);
        assert_eq!(a.n_degenerate_faces, 4);
    }

    #[test]
    fn flipped_face_is_inconsistent_but_orientable() {
        let mut m = shapes::icosphere(1.0, 1);
        m.faces[0].swap(1, 2);
        let a = analyze(&m).unwrap();
        assert_eq!(a.n_inconsistently_oriented_edges, 3);
        assert!(a.is_orientable);
        let exact = analyze(&shapes::icosphere(1.0, 1)).unwrap().volume().unwrap();
        assert!((a.volume().unwrap() - exact).abs() < 1e-12);
    }
}
