//! A halfedge mesh for local edits: the internal engine of mesh conditioning (flips, splits,
//! vertex removal).
//!
//! # Conventions
//! - Arrays in the style of PMP: per halfedge its target vertex, next and previous halfedge and
//!   face ([`FaceId::NONE`] on a boundary halfedge); halfedges are allocated in pairs, so the
//!   twin of `h` is `h ^ 1` and edge `e` owns halfedges `2e` and `2e + 1`.
//! - Every face is a triangle whose halfedges run counter-clockwise seen from outside, as in
//!   [`SurfaceMesh`].
//! - The outgoing halfedge of a boundary vertex is a boundary halfedge, so
//!   [`HalfedgeMesh::is_boundary_vertex`] is O(1) and one-ring traversal from it covers the whole fan.
//! - Removed elements are flagged deleted and never reused; [`HalfedgeMesh::to_surface`] compacts:
//!   survivors keep their relative order, elements created by edits come after the original ones.
//! - The mesh is always edge- and vertex-manifold and consistently oriented: every edit checks its
//!   preconditions first and changes nothing when it refuses. [`HalfedgeMesh::check`] verifies
//!   all invariants.
//!
//! # References
//! M. Botsch et al., *Polygon Mesh Processing* (2010), ch. 2 (halfedge data structures).

use rayon::prelude::*;

use crate::error::{Error, Result};
use crate::geometry::{cross, norm, sub, Vec3};
use crate::mesh::{EdgeTable, MarkerTable, SurfaceMesh};

macro_rules! id_type {
    ($(#[$doc:meta])* $name:ident) => {
        $(#[$doc])*
        #[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
        pub struct $name(pub u32);
        impl $name {
            /// The "no element" value.
            pub const NONE: $name = $name(u32::MAX);
            /// The id as an array index.
            #[inline]
            pub fn idx(self) -> usize {
                self.0 as usize
            }
            /// True for [`Self::NONE`].
            #[inline]
            pub fn is_none(self) -> bool {
                self.0 == u32::MAX
            }
        }
    };
}

id_type!(
    /// A vertex of a [`HalfedgeMesh`].
    VertexId
);
id_type!(
    /// A directed halfedge of a [`HalfedgeMesh`]; its twin is `HalfedgeId(h ^ 1)`.
    HalfedgeId
);
id_type!(
    /// An undirected edge of a [`HalfedgeMesh`]: the halfedges `2e` and `2e + 1`.
    EdgeId
);
id_type!(
    /// A triangle of a [`HalfedgeMesh`].
    FaceId
);

impl HalfedgeId {
    /// The opposite halfedge of the same edge.
    #[inline]
    pub fn twin(self) -> HalfedgeId {
        HalfedgeId(self.0 ^ 1)
    }
    /// The edge this halfedge belongs to.
    #[inline]
    pub fn edge(self) -> EdgeId {
        EdgeId(self.0 >> 1)
    }
}

impl EdgeId {
    /// One of the two halfedges of the edge (`i` is 0 or 1).
    #[inline]
    pub fn halfedge(self, i: u32) -> HalfedgeId {
        HalfedgeId((self.0 << 1) | (i & 1))
    }
}

const NONE: u32 = u32::MAX;

/// A manifold, oriented triangle mesh with halfedge connectivity. See the module documentation.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct HalfedgeMesh {
    positions: Vec<Vec3>,
    vertex_outgoing: Vec<u32>,
    vertex_deleted: Vec<bool>,
    halfedge_to: Vec<u32>,
    halfedge_next: Vec<u32>,
    halfedge_prev: Vec<u32>,
    halfedge_face: Vec<u32>,
    edge_deleted: Vec<bool>,
    face_halfedge: Vec<u32>,
    face_marker: Vec<i32>,
    face_deleted: Vec<bool>,
    marker_table: MarkerTable,
    n_original_vertices: usize,
    n_deleted_vertices: usize,
    n_deleted_edges: usize,
    n_deleted_faces: usize,
}

impl HalfedgeMesh {
    /// Build halfedge connectivity for `mesh`.
    ///
    /// Vertices no face uses are kept as isolated vertices.
    ///
    /// # Errors
    /// [`Error::InvalidMesh`] naming the first face that repeats a vertex id, the first edge with
    /// more than two faces or whose two faces traverse it in the same direction, or the first
    /// vertex with more than one fan of faces; [`Error::IndexOutOfRange`] for a bad index.
    ///
    /// # Examples
    /// ```
    /// use cellmesh_core::mesh::{HalfedgeMesh, VertexId};
    /// use cellmesh_core::shapes;
    /// let sphere = shapes::icosphere(1.0, 1);
    /// let mut mesh = HalfedgeMesh::from_surface(&sphere).unwrap();
    /// assert_eq!((mesh.n_vertices(), mesh.n_edges(), mesh.n_faces()), (42, 120, 80));
    /// assert_eq!(mesh.valence(VertexId(0)), 5);
    /// // flip the first edge whose flip is allowed; the Euler characteristic stays 2
    /// let e = (0..120).map(cellmesh_core::mesh::EdgeId).find(|&e| mesh.flip_obstacle(e).is_none()).unwrap();
    /// mesh.flip(e).unwrap();
    /// mesh.check().unwrap();
    /// assert_eq!(mesh.to_surface().n_faces(), 80);
    /// assert!(HalfedgeMesh::from_surface(&shapes::bowtie_tetrahedra()).is_err());
    /// ```
    pub fn from_surface(mesh: &SurfaceMesh) -> Result<Self> {
        Self::from_surface_with(mesh, None)
    }

    /// [`Self::from_surface`] given the mesh's [`EdgeTable`] when the caller has built it
    /// already (it must be `EdgeTable::of(mesh)`).
    pub(crate) fn from_surface_with(mesh: &SurfaceMesh, edges: Option<&EdgeTable>) -> Result<Self> {
        mesh.check_indices()?;
        let nv = mesh.n_vertices();
        let nf = mesh.n_faces();
        if let Some(fi) = mesh
            .faces
            .iter()
            .position(|f| f[0] == f[1] || f[1] == f[2] || f[0] == f[2])
        {
            return Err(Error::InvalidMesh(format!(
                "face {fi} {:?} repeats a vertex id; run repair first",
                mesh.faces[fi]
            )));
        }
        if nv >= NONE as usize / 2 || nf >= NONE as usize / 4 {
            return Err(Error::InvalidMesh(
                "mesh too large for 32-bit halfedge ids".into(),
            ));
        }
        let owned;
        let table = match edges {
            Some(t) => t,
            None => {
                owned = EdgeTable::of(mesh);
                &owned
            }
        };
        let ne = table.n_edges();
        if let Some(e) = (0..ne).find(|&e| table.valence(e) > 2) {
            return Err(Error::InvalidMesh(format!(
                "edge {:?} has {} faces (non-manifold); run repair first",
                table.edges[e],
                table.valence(e)
            )));
        }
        let mut m = HalfedgeMesh {
            positions: mesh.positions.clone(),
            vertex_outgoing: vec![NONE; nv],
            vertex_deleted: vec![false; nv],
            halfedge_to: vec![NONE; 2 * ne],
            halfedge_next: vec![NONE; 2 * ne],
            halfedge_prev: vec![NONE; 2 * ne],
            halfedge_face: vec![NONE; 2 * ne],
            edge_deleted: vec![false; ne],
            face_halfedge: vec![NONE; nf],
            face_marker: mesh.markers.clone(),
            face_deleted: vec![false; nf],
            marker_table: mesh.marker_table.clone(),
            n_original_vertices: nv,
            n_deleted_vertices: 0,
            n_deleted_edges: 0,
            n_deleted_faces: 0,
        };
        for (e, &[a, b]) in table.edges.iter().enumerate() {
            m.halfedge_to[2 * e] = b;
            m.halfedge_to[2 * e + 1] = a;
        }
        for (fi, f) in mesh.faces.iter().enumerate() {
            let mut hs = [0u32; 3];
            for c in 0..3 {
                let (a, b) = (f[c], f[(c + 1) % 3]);
                let e = table.face_edges[fi][c];
                let h = 2 * e + u32::from(a > b);
                if m.halfedge_face[h as usize] != NONE {
                    return Err(Error::InvalidMesh(format!(
                        "edge [{}, {}] is traversed in the same direction by faces {} and {fi} \
                         (inconsistent orientation); run repair first",
                        a.min(b),
                        a.max(b),
                        m.halfedge_face[h as usize]
                    )));
                }
                m.halfedge_face[h as usize] = fi as u32;
                hs[c] = h;
            }
            for c in 0..3 {
                m.link(hs[c], hs[(c + 1) % 3]);
            }
            m.face_halfedge[fi] = hs[0];
        }
        // outgoing halfedges: a boundary one where there is one; two boundary ones → non-manifold
        for h in 0..2 * ne as u32 {
            let from = m.halfedge_to[(h ^ 1) as usize] as usize;
            let is_b = m.halfedge_face[h as usize] == NONE;
            let cur = m.vertex_outgoing[from];
            if cur == NONE {
                m.vertex_outgoing[from] = h;
            } else if is_b {
                if m.halfedge_face[cur as usize] == NONE {
                    return Err(Error::InvalidMesh(format!(
                        "vertex {from} has more than one fan of faces (non-manifold); run repair first"
                    )));
                }
                m.vertex_outgoing[from] = h;
            }
        }
        // link boundary halfedges: the next of a boundary halfedge is the boundary halfedge
        // leaving its target
        for h in 0..2 * ne as u32 {
            if m.halfedge_face[h as usize] == NONE {
                let to = m.halfedge_to[h as usize] as usize;
                let n = m.vertex_outgoing[to];
                m.link(h, n);
            }
        }
        // every outgoing halfedge must be reached by rotating around the vertex
        let mut n_out = vec![0u32; nv];
        for h in 0..2 * ne {
            n_out[m.halfedge_to[h ^ 1] as usize] += 1;
        }
        for v in 0..nv {
            let start = m.vertex_outgoing[v];
            if start == NONE {
                continue;
            }
            let mut h = start;
            let mut count = 0u32;
            loop {
                count += 1;
                h = m.halfedge_prev[h as usize] ^ 1;
                if h == start || count > n_out[v] {
                    break;
                }
            }
            if count != n_out[v] {
                return Err(Error::InvalidMesh(format!(
                    "vertex {v} has more than one fan of faces (non-manifold); run repair first"
                )));
            }
        }
        debug_assert!(m.check().is_ok(), "{:?}", m.check());
        Ok(m)
    }

    /// Compact to a [`SurfaceMesh`]: surviving vertices and faces in id order (original elements
    /// first, then those created by edits), markers and the marker table kept.
    pub fn to_surface(&self) -> SurfaceMesh {
        let mut map = vec![NONE; self.positions.len()];
        let mut positions = Vec::with_capacity(self.n_vertices());
        for v in 0..self.positions.len() {
            if !self.vertex_deleted[v] {
                map[v] = positions.len() as u32;
                positions.push(self.positions[v]);
            }
        }
        let mut faces = Vec::with_capacity(self.n_faces());
        let mut markers = Vec::with_capacity(self.n_faces());
        for f in 0..self.face_halfedge.len() {
            if !self.face_deleted[f] {
                let [a, b, c] = self.face_vertices(FaceId(f as u32));
                faces.push([map[a.idx()], map[b.idx()], map[c.idx()]]);
                markers.push(self.face_marker[f]);
            }
        }
        SurfaceMesh {
            positions,
            faces,
            markers,
            marker_table: self.marker_table.clone(),
        }
    }

    /// Compact the arrays, dropping deleted elements (ids change as in [`Self::to_surface`]).
    pub fn collect_garbage(&mut self) {
        if self.n_deleted_vertices + self.n_deleted_edges + self.n_deleted_faces == 0 {
            return;
        }
        let vertices: Vec<u32> = (0..self.positions.len() as u32)
            .filter(|&v| !self.vertex_deleted[v as usize])
            .collect();
        let faces: Vec<u32> = (0..self.face_halfedge.len() as u32)
            .filter(|&f| !self.face_deleted[f as usize])
            .collect();
        *self = self.renumbered(&vertices, &faces).0;
    }

    /// The mesh with its live vertices renumbered in `vertex_order` (new vertex `k` is old
    /// vertex `vertex_order[k]`) and its live faces in `face_order`; returns it and, for each
    /// new edge, its old edge. It is the mesh [`Self::from_surface`] builds from the surface
    /// with those vertices and faces (each face's corners listed as [`Self::face_vertices`]
    /// lists them): edges in the order of their (smaller, larger) new end ids, each edge's first
    /// halfedge leaving its smaller end, every face's halfedge leaving its first corner, every
    /// vertex's outgoing halfedge its boundary one or else its smallest; but it is built in
    /// parallel from this mesh's connectivity instead of from a face list.
    ///
    /// # Panics
    /// When the orders are not permutations of the live vertices and faces (debug builds check
    /// the result).
    pub fn renumbered(&self, vertex_order: &[u32], face_order: &[u32]) -> (HalfedgeMesh, Vec<u32>) {
        let mut vmap = vec![NONE; self.positions.len()];
        for (k, &v) in vertex_order.iter().enumerate() {
            vmap[v as usize] = k as u32;
        }
        let mut fmap = vec![NONE; self.face_halfedge.len()];
        for (k, &f) in face_order.iter().enumerate() {
            fmap[f as usize] = k as u32;
        }
        // live edges by their new (smaller, larger) end ids
        let mut keyed: Vec<(u32, u32, u32)> = (0..self.edge_deleted.len() as u32)
            .into_par_iter()
            .filter(|&e| !self.edge_deleted[e as usize])
            .map(|e| {
                let a = vmap[self.halfedge_to[(2 * e) as usize] as usize];
                let b = vmap[self.halfedge_to[(2 * e + 1) as usize] as usize];
                (a.min(b), a.max(b), e)
            })
            .collect();
        keyed.par_sort_unstable();
        let old_edge: Vec<u32> = keyed.par_iter().map(|k| k.2).collect();
        let ne = old_edge.len();
        // the old halfedge of each new halfedge: new 2e' leaves the smaller end (new 2e' + 1 is
        // its twin), and the inverse map
        let old_of: Vec<u32> = (0..2 * ne)
            .into_par_iter()
            .map(|h| {
                let h0 = 2 * old_edge[h / 2];
                // old halfedge 2e points at halfedge_to[2e] and leaves halfedge_to[2e + 1]
                let from = vmap[self.halfedge_to[(h0 + 1) as usize] as usize];
                let to = vmap[self.halfedge_to[h0 as usize] as usize];
                let first = if from < to { h0 } else { h0 ^ 1 };
                first ^ (h as u32 & 1)
            })
            .collect();
        let mut hmap = vec![NONE; self.halfedge_to.len()];
        for (h, &o) in old_of.iter().enumerate() {
            hmap[o as usize] = h as u32;
        }
        let map_h = |h: u32| if h == NONE { NONE } else { hmap[h as usize] };
        let halfedge_to: Vec<u32> = old_of
            .par_iter()
            .map(|&o| vmap[self.halfedge_to[o as usize] as usize])
            .collect();
        let halfedge_next: Vec<u32> = old_of
            .par_iter()
            .map(|&o| map_h(self.halfedge_next[o as usize]))
            .collect();
        let halfedge_prev: Vec<u32> = old_of
            .par_iter()
            .map(|&o| map_h(self.halfedge_prev[o as usize]))
            .collect();
        let halfedge_face: Vec<u32> = old_of
            .par_iter()
            .map(|&o| {
                let f = self.halfedge_face[o as usize];
                if f == NONE {
                    NONE
                } else {
                    fmap[f as usize]
                }
            })
            .collect();
        // outgoing: the boundary halfedge leaving the vertex, else the smallest one
        let vertex_outgoing: Vec<u32> = vertex_order
            .par_iter()
            .map(|&v| {
                let start = map_h(self.vertex_outgoing[v as usize]);
                if start == NONE {
                    return NONE;
                }
                let (mut h, mut best, mut boundary) = (start, start, NONE);
                loop {
                    best = best.min(h);
                    if halfedge_face[h as usize] == NONE {
                        boundary = h;
                    }
                    h = halfedge_prev[h as usize] ^ 1;
                    if h == start {
                        break;
                    }
                }
                if boundary != NONE {
                    boundary
                } else {
                    best
                }
            })
            .collect();
        let nv = vertex_order.len();
        let nf = face_order.len();
        let m = HalfedgeMesh {
            positions: vertex_order
                .par_iter()
                .map(|&v| self.positions[v as usize])
                .collect(),
            vertex_outgoing,
            vertex_deleted: vec![false; nv],
            halfedge_to,
            halfedge_next,
            halfedge_prev,
            halfedge_face,
            edge_deleted: vec![false; ne],
            face_halfedge: face_order
                .par_iter()
                .map(|&f| hmap[self.face_halfedge[f as usize] as usize])
                .collect(),
            face_marker: face_order
                .par_iter()
                .map(|&f| self.face_marker[f as usize])
                .collect(),
            face_deleted: vec![false; nf],
            marker_table: self.marker_table.clone(),
            n_original_vertices: nv,
            n_deleted_vertices: 0,
            n_deleted_edges: 0,
            n_deleted_faces: 0,
        };
        debug_assert!(m.check().is_ok(), "{:?}", m.check());
        (m, old_edge)
    }

    // ---- sizes -------------------------------------------------------------------------------

    /// Number of live vertices.
    pub fn n_vertices(&self) -> usize {
        self.positions.len() - self.n_deleted_vertices
    }
    /// Number of live edges.
    pub fn n_edges(&self) -> usize {
        self.edge_deleted.len() - self.n_deleted_edges
    }
    /// Number of live faces.
    pub fn n_faces(&self) -> usize {
        self.face_halfedge.len() - self.n_deleted_faces
    }
    /// Size of the vertex arrays (live and deleted); ids are below this.
    pub fn vertex_capacity(&self) -> usize {
        self.positions.len()
    }
    /// Size of the edge arrays (live and deleted).
    pub fn edge_capacity(&self) -> usize {
        self.edge_deleted.len()
    }
    /// Size of the face arrays (live and deleted).
    pub fn face_capacity(&self) -> usize {
        self.face_halfedge.len()
    }
    /// Number of vertices the mesh was built with (ids below are original).
    pub fn n_original_vertices(&self) -> usize {
        self.n_original_vertices
    }

    // ---- element access ----------------------------------------------------------------------

    #[inline]
    pub fn is_vertex_deleted(&self, v: VertexId) -> bool {
        self.vertex_deleted[v.idx()]
    }
    #[inline]
    pub fn is_edge_deleted(&self, e: EdgeId) -> bool {
        self.edge_deleted[e.idx()]
    }
    #[inline]
    pub fn is_face_deleted(&self, f: FaceId) -> bool {
        self.face_deleted[f.idx()]
    }
    #[inline]
    pub fn position(&self, v: VertexId) -> Vec3 {
        self.positions[v.idx()]
    }
    /// Move a vertex (no connectivity change).
    #[inline]
    pub fn set_position(&mut self, v: VertexId, p: Vec3) {
        self.positions[v.idx()] = p;
    }
    /// All positions, indexed by vertex id (deleted vertices included).
    pub fn positions(&self) -> &[Vec3] {
        &self.positions
    }
    /// Replace all positions (no connectivity change), e.g. to follow a smoothing of the
    /// [`SurfaceMesh`] this mesh was built from.
    ///
    /// # Panics
    /// When `positions` does not have [`Self::vertex_capacity`] entries.
    pub fn set_positions(&mut self, positions: &[Vec3]) {
        assert_eq!(
            positions.len(),
            self.positions.len(),
            "one position per vertex id"
        );
        // in parallel blocks: a large mesh's positions are tens of megabytes
        self.positions
            .par_chunks_mut(1 << 14)
            .zip(positions.par_chunks(1 << 14))
            .for_each(|(to, from)| to.copy_from_slice(from));
    }
    #[inline]
    pub fn marker(&self, f: FaceId) -> i32 {
        self.face_marker[f.idx()]
    }
    pub fn marker_table(&self) -> &MarkerTable {
        &self.marker_table
    }
    /// Target vertex of `h`.
    #[inline]
    pub fn to_vertex(&self, h: HalfedgeId) -> VertexId {
        VertexId(self.halfedge_to[h.idx()])
    }
    /// Source vertex of `h`.
    #[inline]
    pub fn from_vertex(&self, h: HalfedgeId) -> VertexId {
        VertexId(self.halfedge_to[h.idx() ^ 1])
    }
    #[inline]
    pub fn next(&self, h: HalfedgeId) -> HalfedgeId {
        HalfedgeId(self.halfedge_next[h.idx()])
    }
    #[inline]
    pub fn prev(&self, h: HalfedgeId) -> HalfedgeId {
        HalfedgeId(self.halfedge_prev[h.idx()])
    }
    /// Face of `h`, [`FaceId::NONE`] on a boundary halfedge.
    #[inline]
    pub fn face(&self, h: HalfedgeId) -> FaceId {
        FaceId(self.halfedge_face[h.idx()])
    }
    /// One halfedge of face `f`.
    #[inline]
    pub fn face_halfedge(&self, f: FaceId) -> HalfedgeId {
        HalfedgeId(self.face_halfedge[f.idx()])
    }
    /// The outgoing halfedge of `v` (a boundary one on the boundary; NONE when isolated).
    #[inline]
    pub fn outgoing(&self, v: VertexId) -> HalfedgeId {
        HalfedgeId(self.vertex_outgoing[v.idx()])
    }
    /// The two vertices of edge `e`, `[from(2e), to(2e)]`.
    #[inline]
    pub fn edge_vertices(&self, e: EdgeId) -> [VertexId; 2] {
        let h = e.halfedge(0);
        [self.from_vertex(h), self.to_vertex(h)]
    }
    /// The three vertices of `f`, counter-clockwise, starting at the source of its halfedge
    /// (for a face from [`Self::from_surface`], in the order of the input face).
    #[inline]
    pub fn face_vertices(&self, f: FaceId) -> [VertexId; 3] {
        let h = self.face_halfedge(f);
        [
            self.from_vertex(h),
            self.to_vertex(h),
            self.to_vertex(self.next(h)),
        ]
    }
    /// Corner positions of `f` in the order of [`Self::face_vertices`].
    #[inline]
    pub fn face_triangle(&self, f: FaceId) -> [Vec3; 3] {
        let [a, b, c] = self.face_vertices(f);
        [self.position(a), self.position(b), self.position(c)]
    }
    /// `(b − a) × (c − a)`: twice the area times the unit normal.
    #[inline]
    pub fn face_area_normal(&self, f: FaceId) -> Vec3 {
        let [a, b, c] = self.face_triangle(f);
        cross(sub(b, a), sub(c, a))
    }
    /// Unit normal of `f` (zero vector for a zero-area face).
    pub fn face_normal(&self, f: FaceId) -> Vec3 {
        let n = self.face_area_normal(f);
        let l = norm(n);
        if l > 0.0 {
            [n[0] / l, n[1] / l, n[2] / l]
        } else {
            [0.0; 3]
        }
    }
    /// Area of `f`.
    pub fn face_area(&self, f: FaceId) -> f64 {
        0.5 * norm(self.face_area_normal(f))
    }

    // ---- queries -----------------------------------------------------------------------------

    /// True for a vertex on the boundary or one no face uses.
    #[inline]
    pub fn is_boundary_vertex(&self, v: VertexId) -> bool {
        let h = self.vertex_outgoing[v.idx()];
        h == NONE || self.halfedge_face[h as usize] == NONE
    }
    /// True when `v` has no edges.
    #[inline]
    pub fn is_isolated(&self, v: VertexId) -> bool {
        self.vertex_outgoing[v.idx()] == NONE
    }
    /// True when one side of `e` has no face.
    #[inline]
    pub fn is_boundary_edge(&self, e: EdgeId) -> bool {
        self.halfedge_face[2 * e.idx()] == NONE || self.halfedge_face[2 * e.idx() + 1] == NONE
    }
    /// Halfedges leaving `v`, in order around it: clockwise seen from outside, starting at
    /// [`Self::outgoing`]. For a boundary vertex the boundary halfedge comes first and the gap
    /// without a face lies between the last and the first.
    pub fn outgoing_halfedges(&self, v: VertexId) -> OutgoingHalfedges<'_> {
        let start = self.vertex_outgoing[v.idx()];
        OutgoingHalfedges {
            mesh: self,
            start,
            current: start,
            done: start == NONE,
        }
    }
    /// The one-ring neighbours of `v`, in order around it.
    pub fn vertices_around(&self, v: VertexId) -> Vec<VertexId> {
        self.outgoing_halfedges(v)
            .map(|h| self.to_vertex(h))
            .collect()
    }
    /// The faces around `v`, in order.
    pub fn faces_around(&self, v: VertexId) -> Vec<FaceId> {
        self.outgoing_halfedges(v)
            .map(|h| self.face(h))
            .filter(|f| !f.is_none())
            .collect()
    }
    /// Number of edges at `v`.
    pub fn valence(&self, v: VertexId) -> usize {
        self.outgoing_halfedges(v).count()
    }
    /// The halfedge from `u` to `v`, if they are connected.
    pub fn find_halfedge(&self, u: VertexId, v: VertexId) -> Option<HalfedgeId> {
        self.outgoing_halfedges(u).find(|&h| self.to_vertex(h) == v)
    }
    /// The edge between `u` and `v`, if any.
    pub fn find_edge(&self, u: VertexId, v: VertexId) -> Option<EdgeId> {
        self.find_halfedge(u, v).map(|h| h.edge())
    }

    // ---- edits -------------------------------------------------------------------------------

    #[inline]
    fn link(&mut self, a: u32, b: u32) {
        self.halfedge_next[a as usize] = b;
        self.halfedge_prev[b as usize] = a;
    }

    fn new_edge(&mut self, from: u32, to: u32) -> u32 {
        let h = self.halfedge_to.len() as u32;
        self.halfedge_to.extend([to, from]);
        self.halfedge_next.extend([NONE, NONE]);
        self.halfedge_prev.extend([NONE, NONE]);
        self.halfedge_face.extend([NONE, NONE]);
        self.edge_deleted.push(false);
        h
    }

    fn new_face(&mut self, h: u32, marker: i32) -> u32 {
        let f = self.face_halfedge.len() as u32;
        self.face_halfedge.push(h);
        self.face_marker.push(marker);
        self.face_deleted.push(false);
        f
    }

    /// Set the halfedges `hs` as the triangle of face `f`.
    fn set_triangle(&mut self, f: u32, hs: [u32; 3]) {
        for c in 0..3 {
            self.link(hs[c], hs[(c + 1) % 3]);
            self.halfedge_face[hs[c] as usize] = f;
        }
        self.face_halfedge[f as usize] = hs[0];
    }

    fn check_edge(&self, e: EdgeId) -> Result<()> {
        if e.idx() >= self.edge_deleted.len() || self.edge_deleted[e.idx()] {
            return Err(Error::InvalidArgument(format!(
                "edge {} does not exist",
                e.0
            )));
        }
        Ok(())
    }

    /// Why [`Self::flip`] refuses `e`, or `None` when the flip is allowed.
    pub fn flip_obstacle(&self, e: EdgeId) -> Option<FlipObstacle> {
        if e.idx() >= self.edge_deleted.len() || self.edge_deleted[e.idx()] {
            return Some(FlipObstacle::Deleted);
        }
        if self.is_boundary_edge(e) {
            return Some(FlipObstacle::Boundary);
        }
        let h = e.halfedge(0);
        let t = e.halfedge(1);
        let (a, b) = (self.from_vertex(h), self.to_vertex(h));
        let c = self.to_vertex(self.next(h));
        let d = self.to_vertex(self.next(t));
        if c == d || self.find_halfedge(c, d).is_some() {
            return Some(FlipObstacle::EdgeExists);
        }
        // valence ≤ 3, counting no further than 4 edges
        if self.outgoing_halfedges(a).nth(3).is_none()
            || self.outgoing_halfedges(b).nth(3).is_none()
        {
            return Some(FlipObstacle::LowValence);
        }
        None
    }

    /// Flip edge `e`: in the two triangles `(a, b, c)` and `(b, a, d)` on it, replace `a–b` by
    /// `c–d`. The edge keeps its id; the faces keep their ids and markers.
    ///
    /// # Errors
    /// [`Error::InvalidArgument`] when the edge does not exist, is a boundary edge, `c` and `d`
    /// are already connected (the flip would duplicate an edge), or `a` or `b` would drop below
    /// valence 3. The mesh is unchanged then.
    pub fn flip(&mut self, e: EdgeId) -> Result<()> {
        if let Some(why) = self.flip_obstacle(e) {
            return Err(Error::InvalidArgument(format!(
                "cannot flip edge {}: {why}",
                e.0
            )));
        }
        let h = e.halfedge(0).0;
        let t = e.halfedge(1).0;
        let (h1, h2) = (
            self.halfedge_next[h as usize],
            self.halfedge_prev[h as usize],
        );
        let (t1, t2) = (
            self.halfedge_next[t as usize],
            self.halfedge_prev[t as usize],
        );
        let (a, b) = (self.halfedge_to[t as usize], self.halfedge_to[h as usize]);
        let c = self.halfedge_to[h1 as usize];
        let d = self.halfedge_to[t1 as usize];
        let (f0, f1) = (
            self.halfedge_face[h as usize],
            self.halfedge_face[t as usize],
        );
        // f0 = (c, a, d) with h: d → c; f1 = (d, b, c) with t: c → d
        self.halfedge_to[h as usize] = c;
        self.halfedge_to[t as usize] = d;
        self.set_triangle(f0, [h, h2, t1]);
        self.set_triangle(f1, [t, t2, h1]);
        if self.vertex_outgoing[a as usize] == h {
            self.vertex_outgoing[a as usize] = t1;
        }
        if self.vertex_outgoing[b as usize] == t {
            self.vertex_outgoing[b as usize] = h1;
        }
        debug_assert!(self.check_local(&[a, b, c, d]).is_ok());
        Ok(())
    }

    /// What a [`Self::split_edge`] of `e` will change, to undo it exactly with
    /// [`Self::undo_split`] (instead of cloning the whole mesh to try a split). `None` when the
    /// edge does not exist.
    pub fn split_checkpoint(&self, e: EdgeId) -> Option<SplitCheckpoint> {
        if e.idx() >= self.edge_deleted.len() || self.edge_deleted[e.idx()] {
            return None;
        }
        let (h, t) = (e.halfedge(0).0, e.halfedge(1).0);
        let hs = [
            h,
            t,
            self.halfedge_next[h as usize],
            self.halfedge_prev[h as usize],
            self.halfedge_next[t as usize],
            self.halfedge_prev[t as usize],
        ];
        let halfedges = hs.map(|x| {
            if x == NONE {
                return (NONE, [NONE; 4]);
            }
            let i = x as usize;
            (
                x,
                [
                    self.halfedge_to[i],
                    self.halfedge_next[i],
                    self.halfedge_prev[i],
                    self.halfedge_face[i],
                ],
            )
        });
        let faces = [h, t].map(|x| {
            let f = self.halfedge_face[x as usize];
            (
                f,
                if f == NONE {
                    NONE
                } else {
                    self.face_halfedge[f as usize]
                },
            )
        });
        let b = self.halfedge_to[h as usize];
        Some(SplitCheckpoint {
            n_vertices: self.positions.len(),
            n_halfedges: self.halfedge_to.len(),
            n_faces: self.face_halfedge.len(),
            halfedges,
            faces,
            outgoing: (b, self.vertex_outgoing[b as usize]),
        })
    }

    /// Put the mesh back as it was when `checkpoint` was taken, which must be just before one
    /// [`Self::split_edge`] of its edge (moving the new vertex in between is allowed; any other
    /// edit is not).
    pub fn undo_split(&mut self, checkpoint: SplitCheckpoint) {
        let c = checkpoint;
        self.positions.truncate(c.n_vertices);
        self.vertex_deleted.truncate(c.n_vertices);
        self.vertex_outgoing.truncate(c.n_vertices);
        self.halfedge_to.truncate(c.n_halfedges);
        self.halfedge_next.truncate(c.n_halfedges);
        self.halfedge_prev.truncate(c.n_halfedges);
        self.halfedge_face.truncate(c.n_halfedges);
        self.edge_deleted.truncate(c.n_halfedges / 2);
        self.face_halfedge.truncate(c.n_faces);
        self.face_marker.truncate(c.n_faces);
        self.face_deleted.truncate(c.n_faces);
        // every record holds the value from before the split, so duplicates restore alike
        for &(x, [to, next, prev, face]) in &c.halfedges {
            if x == NONE {
                continue;
            }
            let i = x as usize;
            self.halfedge_to[i] = to;
            self.halfedge_next[i] = next;
            self.halfedge_prev[i] = prev;
            self.halfedge_face[i] = face;
        }
        for &(f, h) in &c.faces {
            if f != NONE {
                self.face_halfedge[f as usize] = h;
            }
        }
        self.vertex_outgoing[c.outgoing.0 as usize] = c.outgoing.1;
    }

    /// Split edge `e` at `position` with a new vertex joined to the opposite vertex of each face
    /// on the edge. Each new face takes the marker of the face it was cut from. Returns the new
    /// vertex.
    ///
    /// # Errors
    /// [`Error::InvalidArgument`] when the edge does not exist or `position` is not finite.
    pub fn split_edge(&mut self, e: EdgeId, position: Vec3) -> Result<VertexId> {
        self.check_edge(e)?;
        if position.iter().any(|x| !x.is_finite()) {
            return Err(Error::InvalidArgument(format!(
                "split position {position:?} is not finite"
            )));
        }
        let h = e.halfedge(0).0;
        let t = e.halfedge(1).0;
        let (a, b) = (self.halfedge_to[t as usize], self.halfedge_to[h as usize]);
        let m = self.positions.len() as u32;
        self.positions.push(position);
        self.vertex_deleted.push(false);
        self.vertex_outgoing.push(NONE);
        let (hn, hp) = (
            self.halfedge_next[h as usize],
            self.halfedge_prev[h as usize],
        );
        let (tn, tp) = (
            self.halfedge_next[t as usize],
            self.halfedge_prev[t as usize],
        );
        let (f0, f1) = (
            self.halfedge_face[h as usize],
            self.halfedge_face[t as usize],
        );
        // h: a → m, t: m → a, g: m → b, gt: b → m
        let g = self.new_edge(m, b);
        let gt = g ^ 1;
        self.halfedge_to[h as usize] = m;
        if f0 == NONE {
            self.link(h, g);
            self.link(g, hn);
            self.link(hp, h);
        } else {
            // f0 = (a, b, c) becomes (a, m, c); new (m, b, c)
            let (h1, h2) = (hn, hp);
            let c = self.halfedge_to[h1 as usize];
            let x = self.new_edge(m, c);
            let fnew = self.new_face(g, self.face_marker[f0 as usize]);
            self.set_triangle(f0, [h, x, h2]);
            self.set_triangle(fnew, [g, h1, x ^ 1]);
        }
        if f1 == NONE {
            self.link(tp, gt);
            self.link(gt, t);
            self.link(t, tn);
        } else {
            // f1 = (b, a, d) becomes (m, a, d); new (b, m, d)
            let (t1, t2) = (tn, tp);
            let d = self.halfedge_to[t1 as usize];
            let y = self.new_edge(m, d);
            let fnew = self.new_face(gt, self.face_marker[f1 as usize]);
            self.set_triangle(f1, [t, t1, y ^ 1]);
            self.set_triangle(fnew, [gt, y, t2]);
        }
        self.vertex_outgoing[m as usize] = if f0 == NONE {
            g
        } else if f1 == NONE {
            t
        } else {
            g
        };
        if self.vertex_outgoing[b as usize] == t {
            self.vertex_outgoing[b as usize] = gt;
        }
        debug_assert!(self.check_local(&[a, b, m]).is_ok());
        Ok(VertexId(m))
    }

    /// Why [`Self::collapse`] refuses halfedge `h`, or `None` when the collapse is allowed.
    ///
    /// The test is the link condition of Dey et al. for triangle meshes: the vertices adjacent to
    /// both ends must be exactly the vertices opposite the edge, an interior edge must not join two
    /// boundary vertices, and no opposite vertex may drop below valence 3 (interior) or 2
    /// (boundary). Together they keep the mesh a manifold with the same Euler characteristic and
    /// never merge or empty a component (a tetrahedron cannot collapse).
    pub fn collapse_obstacle(&self, h: HalfedgeId) -> Option<CollapseObstacle> {
        if h.idx() >= self.halfedge_to.len() || self.edge_deleted[h.idx() >> 1] {
            return Some(CollapseObstacle::Deleted);
        }
        let o = h.twin();
        let (v0, v1) = (self.from_vertex(h), self.to_vertex(h));
        let (fh, fo) = (self.face(h), self.face(o));
        if !fh.is_none()
            && !fo.is_none()
            && self.is_boundary_vertex(v0)
            && self.is_boundary_vertex(v1)
        {
            return Some(CollapseObstacle::BoundaryPinch);
        }
        let c = (!fh.is_none()).then(|| self.to_vertex(self.next(h)));
        let d = (!fo.is_none()).then(|| self.to_vertex(self.next(o)));
        for x in [c, d].into_iter().flatten() {
            let need = if self.is_boundary_vertex(x) { 3 } else { 4 };
            if self.valence(x) < need {
                return Some(CollapseObstacle::LowValence);
            }
        }
        // common neighbours of v0 and v1 other than c and d break the link condition (v1's ring
        // is listed once in a fixed buffer instead of walking every neighbour's ring)
        const RING: usize = 64;
        let mut ring1 = [VertexId::NONE; RING];
        let mut n1 = 0;
        for h1 in self.outgoing_halfedges(v1) {
            if n1 == RING {
                n1 = usize::MAX;
                break;
            }
            ring1[n1] = self.to_vertex(h1);
            n1 += 1;
        }
        for h0 in self.outgoing_halfedges(v0) {
            let w = self.to_vertex(h0);
            if w == v1 || Some(w) == c || Some(w) == d {
                continue;
            }
            let common = if n1 == usize::MAX {
                self.outgoing_halfedges(w)
                    .any(|hw| self.to_vertex(hw) == v1)
            } else {
                ring1[..n1].contains(&w)
            };
            if common {
                return Some(CollapseObstacle::LinkCondition);
            }
        }
        None
    }

    /// Collapse halfedge `h` (from `v0` to `v1`): `v0` is removed, its edges are reattached to
    /// `v1`, which moves to `position`; the one or two faces on the edge disappear and in each of
    /// them the two remaining edges merge into one. Surviving faces keep their ids and markers.
    ///
    /// # Errors
    /// [`Error::InvalidArgument`] when [`Self::collapse_obstacle`] refuses the collapse or
    /// `position` is not finite. The mesh is unchanged then.
    pub fn collapse(&mut self, h: HalfedgeId, position: Vec3) -> Result<Collapse> {
        if let Some(why) = self.collapse_obstacle(h) {
            return Err(Error::InvalidArgument(format!(
                "cannot collapse halfedge {}: {why}",
                h.0
            )));
        }
        if position.iter().any(|x| !x.is_finite()) {
            return Err(Error::InvalidArgument(format!(
                "collapse position {position:?} is not finite"
            )));
        }
        let h = h.0;
        let o = h ^ 1;
        let v0 = self.halfedge_to[o as usize];
        let v1 = self.halfedge_to[h as usize];
        let out0: Vec<u32> = self.outgoing_halfedges(VertexId(v0)).map(|x| x.0).collect();
        for &x in &out0 {
            self.halfedge_to[(x ^ 1) as usize] = v1;
        }
        let mut merged = [None, None];
        let mut v1_out = NONE;
        // the face (v0, v1, c): edge c–v0 merges into v1–c
        let fh = self.halfedge_face[h as usize];
        if fh == NONE {
            let (p, n) = (
                self.halfedge_prev[h as usize],
                self.halfedge_next[h as usize],
            );
            self.link(p, n);
            v1_out = n;
        } else {
            let h1 = self.halfedge_next[h as usize]; // v1 → c
            let h2 = self.halfedge_next[h1 as usize]; // c → v0 (now c → v1)
            let t2 = h2 ^ 1; // v0 → c, to be replaced by h1
            let c = self.halfedge_to[h1 as usize];
            self.replace_halfedge(t2, h1);
            if self.vertex_outgoing[c as usize] == h2 {
                self.vertex_outgoing[c as usize] = h1 ^ 1;
            }
            self.delete_face(fh);
            self.delete_edge(h2 >> 1);
            merged[0] = Some((EdgeId(h2 >> 1), EdgeId(h1 >> 1)));
            if v1_out == NONE {
                v1_out = h1;
            }
        }
        // the face (v1, v0, d): edge v0–d merges into d–v1
        let fo = self.halfedge_face[o as usize];
        if fo == NONE {
            let (p, n) = (
                self.halfedge_prev[o as usize],
                self.halfedge_next[o as usize],
            );
            self.link(p, n);
            v1_out = n;
        } else {
            let o1 = self.halfedge_next[o as usize]; // v0 → d (now v1 → d)
            let o2 = self.halfedge_next[o1 as usize]; // d → v1
            let t1 = o1 ^ 1; // d → v0, to be replaced by o2
            let d = self.halfedge_to[o1 as usize];
            self.replace_halfedge(t1, o2);
            if self.vertex_outgoing[d as usize] == t1 {
                self.vertex_outgoing[d as usize] = o2;
            }
            self.delete_face(fo);
            self.delete_edge(o1 >> 1);
            merged[1] = Some((EdgeId(o1 >> 1), EdgeId(o2 >> 1)));
            if v1_out == NONE {
                v1_out = o2 ^ 1;
            }
        }
        self.delete_edge(h >> 1);
        self.vertex_deleted[v0 as usize] = true;
        self.vertex_outgoing[v0 as usize] = NONE;
        self.n_deleted_vertices += 1;
        self.positions[v1 as usize] = position;
        // a boundary vertex keeps a boundary outgoing halfedge
        self.vertex_outgoing[v1 as usize] = v1_out;
        if let Some(b) = self
            .outgoing_halfedges(VertexId(v1))
            .find(|&x| self.face(x).is_none())
        {
            self.vertex_outgoing[v1 as usize] = b.0;
        }
        debug_assert!(
            self.check_local(&[v1]).is_ok(),
            "{:?}",
            self.check_local(&[v1])
        );
        Ok(Collapse {
            removed: VertexId(v0),
            kept: VertexId(v1),
            merged,
        })
    }

    /// Put halfedge `by` where `old` is in its face (or boundary loop); `old` is left dangling.
    fn replace_halfedge(&mut self, old: u32, by: u32) {
        let (p, n) = (
            self.halfedge_prev[old as usize],
            self.halfedge_next[old as usize],
        );
        let f = self.halfedge_face[old as usize];
        self.link(p, by);
        self.link(by, n);
        self.halfedge_face[by as usize] = f;
        if f != NONE && self.face_halfedge[f as usize] == old {
            self.face_halfedge[f as usize] = by;
        }
    }

    fn delete_face(&mut self, f: u32) {
        self.face_deleted[f as usize] = true;
        self.n_deleted_faces += 1;
    }

    fn delete_edge(&mut self, e: u32) {
        self.edge_deleted[e as usize] = true;
        self.n_deleted_edges += 1;
    }

    /// Remove interior vertex `v` with its edges and faces, leaving a hole. Returns the hole's
    /// boundary loop: the former neighbours of `v` in order, such that the boundary halfedge
    /// `loop[i] → loop[i + 1]` is the side a face filling the hole must use (fill with
    /// triangles counter-clockwise in loop order, see [`Self::fill_loop`]).
    ///
    /// # Errors
    /// [`Error::InvalidArgument`] when `v` is deleted, isolated, on the boundary, or a neighbour
    /// is on the boundary (the hole would touch the boundary at a vertex: non-manifold).
    pub fn remove_vertex(&mut self, v: VertexId) -> Result<Vec<VertexId>> {
        if v.idx() >= self.positions.len() || self.vertex_deleted[v.idx()] {
            return Err(Error::InvalidArgument(format!(
                "vertex {} does not exist",
                v.0
            )));
        }
        if self.is_boundary_vertex(v) {
            return Err(Error::InvalidArgument(format!(
                "vertex {} is on the boundary or isolated; only interior vertices can be removed",
                v.0
            )));
        }
        let out: Vec<u32> = self.outgoing_halfedges(v).map(|h| h.0).collect();
        if let Some(&h) = out
            .iter()
            .find(|&&h| self.is_boundary_vertex(VertexId(self.halfedge_to[h as usize])))
        {
            return Err(Error::InvalidArgument(format!(
                "vertex {} has the boundary vertex {} as neighbour; removing it would make a \
                 non-manifold vertex",
                v.0, self.halfedge_to[h as usize]
            )));
        }
        // outgoing halfedges come clockwise; the outer halfedges run counter-clockwise: reverse
        let ring: Vec<u32> = out
            .iter()
            .rev()
            .map(|&h| self.halfedge_to[h as usize])
            .collect();
        let n = ring.len();
        // outer halfedges: in the face of outgoing h (v → w), next(h) is w → w'
        let mut outer = vec![0u32; n];
        for &h in &out {
            let o = self.halfedge_next[h as usize];
            let w = self.halfedge_to[h as usize];
            let i = ring.iter().position(|&r| r == w).expect("ring vertex");
            outer[i] = o;
        }
        for &h in &out {
            let f = self.halfedge_face[h as usize];
            self.face_deleted[f as usize] = true;
            self.n_deleted_faces += 1;
            self.edge_deleted[(h >> 1) as usize] = true;
            self.n_deleted_edges += 1;
        }
        for i in 0..n {
            let o = outer[i];
            self.halfedge_face[o as usize] = NONE;
            self.link(o, outer[(i + 1) % n]);
            self.vertex_outgoing[ring[i] as usize] = o;
        }
        self.vertex_deleted[v.idx()] = true;
        self.vertex_outgoing[v.idx()] = NONE;
        self.n_deleted_vertices += 1;
        Ok(ring.into_iter().map(VertexId).collect())
    }

    /// Fill a hole whose boundary loop is `hole` (as returned by [`Self::remove_vertex`]) with
    /// `triangles`, given as indices into `hole` and counter-clockwise in loop order. New faces get
    /// `marker`. Returns the new faces.
    ///
    /// # Errors
    /// [`Error::InvalidArgument`] when `hole` is not a boundary loop of the mesh, when the
    /// triangles do not triangulate the polygon (every loop side used once, every diagonal twice
    /// in opposite directions, `n − 2` triangles), or when a diagonal joins vertices that are
    /// already connected. The mesh is unchanged then.
    pub fn fill_loop(
        &mut self,
        hole: &[VertexId],
        triangles: &[[usize; 3]],
        marker: i32,
    ) -> Result<Vec<FaceId>> {
        let n = hole.len();
        let bad = |msg: String| Err(Error::InvalidArgument(format!("cannot fill hole: {msg}")));
        if n < 3 || triangles.len() != n - 2 {
            return bad(format!("{} triangles for a loop of {n}", triangles.len()));
        }
        let mut sides = Vec::with_capacity(n);
        for i in 0..n {
            let (p, q) = (hole[i], hole[(i + 1) % n]);
            // after remove_vertex the outgoing halfedge of a loop vertex is its loop side
            let o = self.outgoing(p);
            if !o.is_none() && self.face(o).is_none() && self.to_vertex(o) == q {
                sides.push(o.0);
                continue;
            }
            match self.find_halfedge(p, q) {
                Some(h) if self.face(h).is_none() => sides.push(h.0),
                _ => return bad(format!("{} → {} is not a boundary side", p.0, q.0)),
            }
        }
        // classify directed edges of the triangles
        let mut side_used = vec![false; n];
        let mut diagonals: Vec<(usize, usize, u8)> = Vec::new(); // (i, j) i<j, directions seen
        for t in triangles {
            if t.iter().any(|&i| i >= n) || t[0] == t[1] || t[1] == t[2] || t[0] == t[2] {
                return bad(format!("bad triangle {t:?}"));
            }
            for c in 0..3 {
                let (i, j) = (t[c], t[(c + 1) % 3]);
                if j == (i + 1) % n {
                    if side_used[i] {
                        return bad(format!("side {i} used twice"));
                    }
                    side_used[i] = true;
                } else if i == (j + 1) % n {
                    return bad(format!("side {j} used against the loop direction"));
                } else {
                    let key = (i.min(j), i.max(j));
                    let dir = if i < j { 1u8 } else { 2u8 };
                    match diagonals.iter_mut().find(|d| (d.0, d.1) == key) {
                        Some(d) => {
                            if d.2 & dir != 0 {
                                return bad(format!(
                                    "diagonal {key:?} used twice in one direction"
                                ));
                            }
                            d.2 |= dir;
                        }
                        None => diagonals.push((key.0, key.1, dir)),
                    }
                }
            }
        }
        if side_used.iter().any(|&u| !u) || diagonals.iter().any(|d| d.2 != 3) {
            return bad("the triangles do not triangulate the loop".into());
        }
        for d in &diagonals {
            if self.find_halfedge(hole[d.0], hole[d.1]).is_some() {
                return bad(format!(
                    "vertices {} and {} are already connected",
                    hole[d.0].0, hole[d.1].0
                ));
            }
        }
        if n == 3 {
            // the loop sides' twins must not already bound the triangle (a closed pillow)
            let h = HalfedgeId(sides[0]).twin();
            let f = self.face(h);
            if !f.is_none() {
                let third = self.to_vertex(self.next(h));
                if third == hole[2] {
                    return bad("the loop already bounds a face on its other side".into());
                }
            }
        }
        // commit
        let diag_h: Vec<u32> = diagonals
            .iter()
            .map(|d| self.new_edge(hole[d.0].0, hole[d.1].0))
            .collect();
        let mut out = Vec::with_capacity(triangles.len());
        for t in triangles {
            let mut hs = [0u32; 3];
            for c in 0..3 {
                let (i, j) = (t[c], t[(c + 1) % 3]);
                hs[c] = if j == (i + 1) % n {
                    sides[i]
                } else {
                    let k = diagonals
                        .iter()
                        .position(|d| (d.0, d.1) == (i.min(j), i.max(j)))
                        .expect("diagonal");
                    diag_h[k] + u32::from(i > j)
                };
            }
            let f = self.new_face(hs[0], marker);
            self.set_triangle(f, hs);
            out.push(FaceId(f));
        }
        for i in 0..n {
            // prefer a boundary halfedge if the vertex still has one (it had none before the hole)
            let v = hole[i];
            let start = sides[i];
            self.vertex_outgoing[v.idx()] = start;
            if let Some(b) = self.outgoing_halfedges(v).find(|&h| self.face(h).is_none()) {
                self.vertex_outgoing[v.idx()] = b.0;
            }
        }
        debug_assert!(self
            .check_local(&hole.iter().map(|v| v.0).collect::<Vec<_>>())
            .is_ok());
        Ok(out)
    }

    // ---- invariants --------------------------------------------------------------------------

    /// Verify every invariant of the structure.
    ///
    /// # Errors
    /// [`Error::InvalidMesh`] describing the first violation.
    pub fn check(&self) -> Result<()> {
        let nh = self.halfedge_to.len();
        let nv = self.positions.len();
        let err = |m: String| Err(Error::InvalidMesh(format!("halfedge mesh: {m}")));
        if nh % 2 != 0 || self.edge_deleted.len() * 2 != nh {
            return err("halfedge arrays out of step".into());
        }
        let mut n_out = vec![0u32; nv];
        for h in 0..nh {
            if self.edge_deleted[h / 2] {
                continue;
            }
            let to = self.halfedge_to[h];
            if to as usize >= nv || self.vertex_deleted[to as usize] {
                return err(format!("halfedge {h} points to a missing vertex"));
            }
            let (n, p) = (self.halfedge_next[h], self.halfedge_prev[h]);
            if n == NONE || p == NONE || self.edge_deleted[n as usize / 2] {
                return err(format!("halfedge {h} has a missing next/prev"));
            }
            if self.halfedge_prev[n as usize] != h as u32
                || self.halfedge_next[p as usize] != h as u32
            {
                return err(format!("next/prev of halfedge {h} are not inverse"));
            }
            if self.halfedge_to[n as usize ^ 1] != to {
                return err(format!("next of halfedge {h} does not start at its target"));
            }
            if self.halfedge_face[n as usize] != self.halfedge_face[h] {
                return err(format!("next of halfedge {h} is in another face"));
            }
            if self.halfedge_to[h ^ 1] == to {
                return err(format!("halfedge {h} is a loop"));
            }
            let f = self.halfedge_face[h];
            if f != NONE {
                if self.face_deleted[f as usize] {
                    return err(format!("halfedge {h} is in deleted face {f}"));
                }
                if self.halfedge_next[self.halfedge_next[n as usize] as usize] != h as u32 {
                    return err(format!("face {f} is not a triangle"));
                }
            } else if self.halfedge_face[h ^ 1] == NONE {
                return err(format!("edge {} has no face", h / 2));
            }
            n_out[self.halfedge_to[h ^ 1] as usize] += 1;
        }
        for f in 0..self.face_halfedge.len() {
            if self.face_deleted[f] {
                continue;
            }
            let h = self.face_halfedge[f] as usize;
            if self.edge_deleted[h / 2] || self.halfedge_face[h] != f as u32 {
                return err(format!("face {f} has a wrong halfedge"));
            }
            let [a, b, c] = self.face_vertices(FaceId(f as u32));
            if a == b || b == c || a == c {
                return err(format!("face {f} repeats a vertex"));
            }
        }
        for v in 0..nv {
            if self.vertex_deleted[v] {
                continue;
            }
            let start = self.vertex_outgoing[v];
            if start == NONE {
                if n_out[v] != 0 {
                    return err(format!("vertex {v} has edges but no outgoing halfedge"));
                }
                continue;
            }
            if self.edge_deleted[start as usize / 2]
                || self.halfedge_to[start as usize ^ 1] != v as u32
            {
                return err(format!(
                    "outgoing halfedge of vertex {v} does not start there"
                ));
            }
            let mut count = 0u32;
            let mut n_boundary = 0;
            let mut h = start;
            let mut seen = Vec::new();
            loop {
                count += 1;
                if self.halfedge_face[h as usize] == NONE {
                    n_boundary += 1;
                }
                seen.push(self.halfedge_to[h as usize]);
                h = self.halfedge_prev[h as usize] ^ 1;
                if h == start || count > n_out[v] {
                    break;
                }
            }
            if count != n_out[v] {
                return err(format!("vertex {v} is not one fan (non-manifold)"));
            }
            if n_boundary > 1 {
                return err(format!(
                    "vertex {v} has {n_boundary} boundary gaps (non-manifold)"
                ));
            }
            if n_boundary == 1 && self.halfedge_face[start as usize] != NONE {
                return err(format!(
                    "boundary vertex {v} has an interior outgoing halfedge"
                ));
            }
            seen.sort_unstable();
            if seen.windows(2).any(|w| w[0] == w[1]) {
                return err(format!("vertex {v} has two edges to the same neighbour"));
            }
        }
        Ok(())
    }

    /// Cheap local invariant check around some vertices (debug builds).
    fn check_local(&self, vertices: &[u32]) -> Result<()> {
        for &v in vertices {
            let v = VertexId(v);
            if self.vertex_deleted[v.idx()] {
                continue;
            }
            let mut ring = Vec::new();
            let mut n_boundary = 0;
            for h in self.outgoing_halfedges(v) {
                if self.from_vertex(h) != v {
                    return Err(Error::InvalidMesh(format!("ring of {} broken", v.0)));
                }
                if self.face(h).is_none() {
                    n_boundary += 1;
                }
                ring.push(self.to_vertex(h));
                if ring.len() > self.halfedge_to.len() {
                    return Err(Error::InvalidMesh(format!(
                        "ring of {} does not close",
                        v.0
                    )));
                }
            }
            ring.sort_unstable();
            if ring.windows(2).any(|w| w[0] == w[1]) || n_boundary > 1 {
                return Err(Error::InvalidMesh(format!("vertex {} non-manifold", v.0)));
            }
            if n_boundary == 1 && !self.is_boundary_vertex(v) {
                return Err(Error::InvalidMesh(format!(
                    "vertex {} outgoing not boundary",
                    v.0
                )));
            }
        }
        Ok(())
    }
}

/// Why an edge cannot be flipped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FlipObstacle {
    /// The edge id is deleted or out of range.
    Deleted,
    /// A side of the edge has no face.
    Boundary,
    /// The two opposite vertices are already connected (or equal).
    EdgeExists,
    /// An end vertex has valence 3 and would drop to 2.
    LowValence,
}

impl std::fmt::Display for FlipObstacle {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            FlipObstacle::Deleted => "the edge does not exist",
            FlipObstacle::Boundary => "it is a boundary edge",
            FlipObstacle::EdgeExists => "the opposite vertices are already connected",
            FlipObstacle::LowValence => "an end vertex would drop below valence 3",
        })
    }
}

/// The state a [`HalfedgeMesh::split_edge`] changes (see [`HalfedgeMesh::split_checkpoint`]).
#[derive(Debug, Clone, Copy)]
pub struct SplitCheckpoint {
    n_vertices: usize,
    n_halfedges: usize,
    n_faces: usize,
    /// (halfedge, [to, next, prev, face]) of the edge's halfedges and their neighbours.
    halfedges: [(u32, [u32; 4]); 6],
    /// (face, its halfedge) of the faces on the edge (NONE on a boundary).
    faces: [(u32, u32); 2],
    /// (vertex, outgoing halfedge) of the edge's head.
    outgoing: (u32, u32),
}

/// What [`HalfedgeMesh::collapse`] did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Collapse {
    /// The vertex that was removed (the source of the halfedge).
    pub removed: VertexId,
    /// The vertex that stays (the target of the halfedge), now at the requested position.
    pub kept: VertexId,
    /// For each face on the edge, `(deleted edge, edge it merged into)`.
    pub merged: [Option<(EdgeId, EdgeId)>; 2],
}

/// Why an edge cannot be collapsed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CollapseObstacle {
    /// The halfedge id is deleted or out of range.
    Deleted,
    /// An interior edge joins two boundary vertices: the collapse would pinch the surface.
    BoundaryPinch,
    /// A vertex opposite the edge would drop below valence 3 (2 on the boundary).
    LowValence,
    /// The ends share a neighbour that is not opposite the edge (the link condition fails).
    LinkCondition,
}

impl std::fmt::Display for CollapseObstacle {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            CollapseObstacle::Deleted => "the edge does not exist",
            CollapseObstacle::BoundaryPinch => "an interior edge joins two boundary vertices",
            CollapseObstacle::LowValence => "an opposite vertex would drop below valence 3",
            CollapseObstacle::LinkCondition => {
                "the end vertices share a neighbour off the edge (link condition)"
            }
        })
    }
}

/// Iterator over the outgoing halfedges of a vertex, see [`HalfedgeMesh::outgoing_halfedges`].
pub struct OutgoingHalfedges<'a> {
    mesh: &'a HalfedgeMesh,
    start: u32,
    current: u32,
    done: bool,
}

impl Iterator for OutgoingHalfedges<'_> {
    type Item = HalfedgeId;
    #[inline]
    fn next(&mut self) -> Option<HalfedgeId> {
        if self.done {
            return None;
        }
        let h = self.current;
        // clockwise: the next outgoing halfedge after the twin's face
        self.current = self.mesh.halfedge_next[(h ^ 1) as usize];
        if self.current == self.start {
            self.done = true;
        }
        Some(HalfedgeId(h))
    }
}
