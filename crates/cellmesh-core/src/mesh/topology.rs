//! Adjacency built on demand: an edge table and vertex → face incidence.
//!
//! # Conventions
//! cellmesh stores no adjacency inside [`SurfaceMesh`]; algorithms build what they need from the
//! face array, which keeps every mesh (also non-manifold ones, soups and meshes with repeated
//! indices) representable and the arrays the single source of truth.
//!
//! - Corner `i` of face `f` owns the *directed* edge `faces[f][i] → faces[f][(i + 1) % 3]`.
//! - [`EdgeTable`] lists each undirected edge once as `[a, b]` with `a < b`, in ascending order, with
//!   a compressed (CSR) list of the faces that use it. An edge used by one face is a boundary edge,
//!   by two a manifold edge, by more a non-manifold edge. A corner whose two vertices are the same
//!   id (a collapsed face) owns no edge: its entry is [`NO_EDGE`].
//! - [`VertexFaces`] is the CSR list of faces around each vertex, in ascending face order.

use rayon::prelude::*;

use super::surface::SurfaceMesh;

/// Marks a corner that owns no edge because both its vertices are the same id.
pub const NO_EDGE: u32 = u32::MAX;

/// Undirected edges of a face array and their incident faces.
#[derive(Debug, Clone, Default)]
pub struct EdgeTable {
    /// Unique undirected edges `[a, b]`, `a < b`, sorted ascending.
    pub edges: Vec<[u32; 2]>,
    /// `face_edges[f][i]` is the edge owned by corner `i` of face `f`, or [`NO_EDGE`].
    pub face_edges: Vec<[u32; 3]>,
    /// CSR offsets into `edge_faces`: faces of edge `e` are `edge_faces[offsets[e]..offsets[e+1]]`.
    pub offsets: Vec<u32>,
    /// Incident faces of every edge, each listed once per corner that owns the edge.
    pub edge_faces: Vec<u32>,
}

impl EdgeTable {
    /// Build the edge table of `faces` (any triangle array, including non-manifold ones).
    ///
    /// Linear time: corners are bucketed by their lower vertex id (counting sort), and each
    /// bucket, a handful of corners, is sorted by the upper id, which yields the edges in
    /// ascending `(a, b)` order without a global sort.
    pub fn build(faces: &[[u32; 3]]) -> Self {
        let n_vertices = faces
            .iter()
            .flat_map(|f| f.iter())
            .max()
            .map_or(0, |&m| m as usize + 1);
        // bucket corners by lower vertex
        let mut start = vec![0u32; n_vertices + 1];
        for f in faces {
            for i in 0..3 {
                let (a, b) = (f[i], f[(i + 1) % 3]);
                if a != b {
                    start[a.min(b) as usize + 1] += 1;
                }
            }
        }
        for v in 0..n_vertices {
            start[v + 1] += start[v];
        }
        let n_corners = start[n_vertices] as usize;
        let mut cursor = start.clone();
        // (upper vertex, corner = face << 2 | i)
        let mut bucket: Vec<(u32, u32)> = vec![(0, 0); n_corners];
        for (fi, f) in faces.iter().enumerate() {
            for i in 0..3 {
                let (a, b) = (f[i], f[(i + 1) % 3]);
                if a != b {
                    let lo = a.min(b) as usize;
                    bucket[cursor[lo] as usize] = (a.max(b), ((fi as u32) << 2) | i as u32);
                    cursor[lo] += 1;
                }
            }
        }
        drop(cursor);
        // sort each bucket by (upper, corner): buckets are tiny, so insertion sort
        {
            let mut rest: &mut [(u32, u32)] = &mut bucket;
            let mut chunks = Vec::with_capacity(n_vertices);
            for v in 0..n_vertices {
                let len = (start[v + 1] - start[v]) as usize;
                let (head, tail) = rest.split_at_mut(len);
                chunks.push(head);
                rest = tail;
            }
            chunks.par_iter_mut().for_each(|c| c.sort_unstable());
        }
        let mut edges = Vec::with_capacity(n_corners / 2 + 1);
        let mut offsets = Vec::with_capacity(n_corners / 2 + 2);
        let mut edge_faces = Vec::with_capacity(n_corners);
        let mut face_edges = vec![[NO_EDGE; 3]; faces.len()];
        for lo in 0..n_vertices {
            let mut last = u32::MAX;
            for &(hi, corner) in &bucket[start[lo] as usize..start[lo + 1] as usize] {
                if hi != last {
                    offsets.push(edge_faces.len() as u32);
                    edges.push([lo as u32, hi]);
                    last = hi;
                }
                let e = (edges.len() - 1) as u32;
                face_edges[(corner >> 2) as usize][(corner & 3) as usize] = e;
                edge_faces.push(corner >> 2);
            }
        }
        offsets.push(edge_faces.len() as u32);
        EdgeTable {
            edges,
            face_edges,
            offsets,
            edge_faces,
        }
    }

    /// Build the edge table of a mesh.
    pub fn of(mesh: &SurfaceMesh) -> Self {
        Self::build(&mesh.faces)
    }

    /// Mean length of the edges at every vertex of `mesh` (whose faces built this table); 0 for
    /// a vertex without edges.
    pub fn mean_length_at_vertices(&self, mesh: &SurfaceMesh) -> Vec<f64> {
        let mut sum = vec![0.0; mesh.n_vertices()];
        let mut count = vec![0usize; mesh.n_vertices()];
        for &[a, b] in &self.edges {
            let l = crate::geometry::dist(mesh.positions[a as usize], mesh.positions[b as usize]);
            for v in [a, b] {
                sum[v as usize] += l;
                count[v as usize] += 1;
            }
        }
        sum.iter()
            .zip(&count)
            .map(|(s, &c)| if c == 0 { 0.0 } else { s / c as f64 })
            .collect()
    }

    /// Number of unique undirected edges.
    pub fn n_edges(&self) -> usize {
        self.edges.len()
    }

    /// Faces using edge `e` (with multiplicity).
    #[inline]
    pub fn faces_of(&self, e: usize) -> &[u32] {
        &self.edge_faces[self.offsets[e] as usize..self.offsets[e + 1] as usize]
    }

    /// Number of face corners using edge `e`.
    #[inline]
    pub fn valence(&self, e: usize) -> usize {
        (self.offsets[e + 1] - self.offsets[e]) as usize
    }

    /// True when exactly one face uses edge `e`.
    #[inline]
    pub fn is_boundary(&self, e: usize) -> bool {
        self.valence(e) == 1
    }
}

/// Faces around each vertex (CSR).
#[derive(Debug, Clone, Default)]
pub struct VertexFaces {
    /// Faces of vertex `v` are `faces[offsets[v]..offsets[v+1]]`.
    pub offsets: Vec<u32>,
    /// Incident faces, ascending per vertex; a face with a repeated vertex id is listed once.
    pub faces: Vec<u32>,
}

impl VertexFaces {
    /// Build vertex → face incidence for `n_vertices` vertices.
    pub fn build(n_vertices: usize, faces: &[[u32; 3]]) -> Self {
        let mut counts = vec![0u32; n_vertices + 1];
        let corners = |f: &[u32; 3]| {
            let mut out = [f[0], f[1], f[2]];
            let mut n = 1;
            if f[1] != f[0] {
                out[n] = f[1];
                n += 1;
            }
            if f[2] != f[0] && f[2] != f[1] {
                out[n] = f[2];
                n += 1;
            }
            (out, n)
        };
        for f in faces {
            let (c, n) = corners(f);
            for &v in &c[..n] {
                counts[v as usize + 1] += 1;
            }
        }
        for i in 0..n_vertices {
            counts[i + 1] += counts[i];
        }
        let offsets = counts;
        let mut cursor = offsets.clone();
        let mut out = vec![0u32; offsets[n_vertices] as usize];
        for (fi, f) in faces.iter().enumerate() {
            let (c, n) = corners(f);
            for &v in &c[..n] {
                out[cursor[v as usize] as usize] = fi as u32;
                cursor[v as usize] += 1;
            }
        }
        VertexFaces {
            offsets,
            faces: out,
        }
    }

    /// Faces around vertex `v`.
    #[inline]
    pub fn of(&self, v: usize) -> &[u32] {
        &self.faces[self.offsets[v] as usize..self.offsets[v + 1] as usize]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::shapes;

    #[test]
    fn tetrahedron_edges() {
        let m = shapes::tetrahedron();
        let t = EdgeTable::of(&m);
        assert_eq!(t.n_edges(), 6);
        assert!((0..6).all(|e| t.valence(e) == 2));
        let vf = VertexFaces::build(4, &m.faces);
        assert!((0..4).all(|v| vf.of(v).len() == 3));
    }

    #[test]
    fn collapsed_corner_owns_no_edge() {
        let t = EdgeTable::build(&[[0, 0, 1]]);
        assert_eq!(t.n_edges(), 1);
        assert_eq!(t.face_edges[0][0], NO_EDGE);
        assert_eq!(t.valence(0), 2);
    }
}
