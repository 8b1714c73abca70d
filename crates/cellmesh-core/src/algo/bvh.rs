//! Bounding-volume hierarchy over axis-aligned boxes.
//!
//! One [`Bvh`] answers every "which boxes are near" question the algorithms ask:
//!
//! - [`Bvh::self_overlaps`]: every pair of overlapping boxes within one set, each pair once;
//! - [`Bvh::overlaps_with`]: overlapping pairs between two sets;
//! - [`Bvh::query_box`]: the boxes overlapping a query box;
//! - [`Bvh::nearest`] and [`Bvh::closest_point_on_mesh`]: the item nearest to a point (closest
//!   point on a triangle mesh, used for point-to-surface and Hausdorff distances).
//!
//! # Conventions
//! - Boxes are closed: two boxes *overlap* when they share at least one point, so boxes that only
//!   touch along a face, an edge or a corner overlap. Pair queries report exactly the pairs whose
//!   boxes overlap; callers decide what to do with touching boxes (see [`Aabb::overlaps_interior`]).
//! - Item ids are the positions in the slice handed to [`Bvh::build`], as `u32`.
//! - Every query result is sorted, so results do not depend on the tree layout or on the number
//!   of threads that computed them.
//! - A box with a NaN coordinate overlaps nothing.
//!
//! # Layout
//! Items are sorted once (in parallel) along a Z-order (Morton) curve of their box centres and
//! split where the highest differing bit of their codes changes, as in a linear BVH: the nodes
//! follow octree cells. Nodes live in one flat array in depth-first order: the left child of an
//! internal node is the next node, the right child's index is stored in the node.

use rayon::prelude::*;

use crate::geometry::{dot, sub, Vec3};
use crate::mesh::SurfaceMesh;

/// Axis-aligned box `[min, max]` (closed).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Aabb {
    pub min: Vec3,
    pub max: Vec3,
}

impl Aabb {
    /// The empty box: the neutral element of [`Aabb::union`]; it overlaps nothing.
    pub const EMPTY: Aabb = Aabb {
        min: [f64::INFINITY; 3],
        max: [f64::NEG_INFINITY; 3],
    };

    /// The box of a single point.
    #[inline]
    pub fn from_point(p: Vec3) -> Self {
        Aabb { min: p, max: p }
    }

    /// The smallest box holding every point (the empty box for no points).
    pub fn from_points(points: &[Vec3]) -> Self {
        let mut b = Aabb::EMPTY;
        for &p in points {
            b.grow(p);
        }
        b
    }

    /// The box of a triangle.
    #[inline]
    pub fn of_triangle(t: &[Vec3; 3]) -> Self {
        let mut b = Aabb::from_point(t[0]);
        b.grow(t[1]);
        b.grow(t[2]);
        b
    }

    /// Enlarge the box to hold `p`.
    #[inline]
    pub fn grow(&mut self, p: Vec3) {
        for k in 0..3 {
            self.min[k] = self.min[k].min(p[k]);
            self.max[k] = self.max[k].max(p[k]);
        }
    }

    /// The smallest box holding both boxes.
    #[inline]
    pub fn union(&self, other: &Aabb) -> Aabb {
        let mut b = *self;
        for k in 0..3 {
            b.min[k] = b.min[k].min(other.min[k]);
            b.max[k] = b.max[k].max(other.max[k]);
        }
        b
    }

    /// True when the box holds no point (some `min > max`, or a NaN bound).
    #[inline]
    pub fn is_empty(&self) -> bool {
        !(0..3).all(|k| self.min[k] <= self.max[k])
    }

    /// Centre of the box.
    #[inline]
    pub fn center(&self) -> Vec3 {
        [
            0.5 * (self.min[0] + self.max[0]),
            0.5 * (self.min[1] + self.max[1]),
            0.5 * (self.min[2] + self.max[2]),
        ]
    }

    /// True when the closed boxes share a point (touching counts).
    #[inline]
    pub fn overlaps(&self, other: &Aabb) -> bool {
        self.min[0] <= other.max[0]
            && other.min[0] <= self.max[0]
            && self.min[1] <= other.max[1]
            && other.min[1] <= self.max[1]
            && self.min[2] <= other.max[2]
            && other.min[2] <= self.max[2]
    }

    /// True when the open intervals of the boxes overlap on every axis: boxes that only touch
    /// do not count, and neither does a flat box (zero extent along an axis) lying in the
    /// boundary plane of the other box or coinciding with another flat box.
    ///
    /// This is the box test VCG/MeshLab use to select candidate face pairs.
    #[inline]
    pub fn overlaps_interior(&self, other: &Aabb) -> bool {
        self.min[0] < other.max[0]
            && other.min[0] < self.max[0]
            && self.min[1] < other.max[1]
            && other.min[1] < self.max[1]
            && self.min[2] < other.max[2]
            && other.min[2] < self.max[2]
    }

    /// True when the closed box holds `p`.
    #[inline]
    pub fn contains_point(&self, p: Vec3) -> bool {
        (0..3).all(|k| self.min[k] <= p[k] && p[k] <= self.max[k])
    }

    /// Squared Euclidean distance from `p` to the closed box (0 inside).
    #[inline]
    pub fn squared_distance_to_point(&self, p: Vec3) -> f64 {
        let mut d2 = 0.0;
        for k in 0..3 {
            let d = if p[k] < self.min[k] {
                self.min[k] - p[k]
            } else if p[k] > self.max[k] {
                p[k] - self.max[k]
            } else {
                0.0
            };
            d2 += d * d;
        }
        d2
    }
}

/// Most items in one leaf.
const LEAF_SIZE: usize = 4;
/// Capacity of the fixed traversal stacks of the point and box queries. A depth-first walk
/// holds at most one pending sibling per level plus the current node, and the tree is at most
/// 64 (one level per Morton code bit) + 32 (halving runs of equal codes, at most 2^32 items)
/// levels deep, so 128 entries always suffice and queries never allocate.
const STACK: usize = 128;

/// A fixed-capacity stack for tree walks (see [`STACK`]).
struct Stack<T: Copy> {
    items: [T; STACK],
    len: usize,
}

impl<T: Copy> Stack<T> {
    #[inline]
    fn new(first: T) -> Self {
        Stack {
            items: [first; STACK],
            len: 1,
        }
    }

    #[inline]
    fn push(&mut self, x: T) {
        self.items[self.len] = x;
        self.len += 1;
    }

    #[inline]
    fn pop(&mut self) -> Option<T> {
        if self.len == 0 {
            return None;
        }
        self.len -= 1;
        Some(self.items[self.len])
    }
}
/// Pair queries are cut into about this many independent tasks for the thread pool.
const PARALLEL_TASKS: usize = 256;

#[derive(Debug, Clone, Copy)]
struct Node {
    bounds: Aabb,
    /// Leaf: index of the first item in `Bvh::items`. Internal: index of the right child.
    index: u32,
    /// Number of items of a leaf; 0 for an internal node (whose left child is the next node).
    count: u32,
}

impl Node {
    #[inline]
    fn is_leaf(&self) -> bool {
        self.count > 0
    }
}

/// Bounding-volume hierarchy over a fixed set of boxes.
///
/// # Examples
/// ```
/// use cellmesh_core::algo::bvh::{Aabb, Bvh};
/// let boxes = vec![
///     Aabb { min: [0.0, 0.0, 0.0], max: [1.0, 1.0, 1.0] },
///     Aabb { min: [0.5, 0.5, 0.5], max: [2.0, 2.0, 2.0] },
///     Aabb { min: [5.0, 5.0, 5.0], max: [6.0, 6.0, 6.0] },
/// ];
/// let bvh = Bvh::build(&boxes);
/// assert_eq!(bvh.self_overlapping_pairs(), vec![[0, 1]]);
/// let probe = Aabb { min: [1.5, 1.5, 1.5], max: [5.5, 5.5, 5.5] };
/// assert_eq!(bvh.query_box(&probe), vec![1, 2]);
/// ```
#[derive(Debug, Clone, Default)]
pub struct Bvh {
    nodes: Vec<Node>,
    /// Item ids in leaf order.
    items: Vec<u32>,
    /// Item boxes in leaf order (`boxes[i]` is the box of `items[i]`), stored for locality.
    boxes: Vec<Aabb>,
}

/// Spread the low 21 bits of `x` to every third bit.
#[inline]
fn spread_bits(x: u64) -> u64 {
    let mut x = x & 0x1f_ffff;
    x = (x | x << 32) & 0x001f_0000_0000_ffff;
    x = (x | x << 16) & 0x001f_0000_ff00_00ff;
    x = (x | x << 8) & 0x100f_00f0_0f00_f00f;
    x = (x | x << 4) & 0x10c3_0c30_c30c_30c3;
    x = (x | x << 2) & 0x1249_2492_4924_9249;
    x
}

/// Morton (Z-order) code of `p` quantised to 21 bits per axis inside `bounds`.
#[inline]
pub(crate) fn morton_code(p: Vec3, bounds: &Aabb) -> u64 {
    let mut code = 0;
    for k in 0..3 {
        let ext = bounds.max[k] - bounds.min[k];
        let t = if ext > 0.0 {
            (p[k] - bounds.min[k]) / ext
        } else {
            0.0
        };
        // NaN and out-of-range values clamp to the ends.
        let q = if t >= 0.0 {
            (t.min(1.0) * 2_097_151.0) as u64
        } else {
            0
        };
        code |= spread_bits(q) << k;
    }
    code
}

impl Bvh {
    /// Build the hierarchy over `boxes`; item `i` is `boxes[i]`.
    ///
    /// # Panics
    /// Never for valid input sizes; more than `u32::MAX` boxes is not supported (debug assert).
    pub fn build(boxes: &[Aabb]) -> Bvh {
        debug_assert!(boxes.len() < u32::MAX as usize);
        if boxes.is_empty() {
            return Bvh::default();
        }
        // Sort the items along a Z-order curve of their box centres, then split every range
        // where the codes' highest differing bit changes (a binary radix tree over the codes):
        // nodes follow the cells of an octree, so their boxes stay compact.
        let mut centers = Aabb::EMPTY;
        for b in boxes {
            let c = b.center();
            if c.iter().all(|x| x.is_finite()) {
                centers.grow(c);
            }
        }
        let mut prims: Vec<Prim> = boxes
            .par_iter()
            .enumerate()
            .map(|(i, b)| Prim {
                code: morton_code(b.center(), &centers),
                id: i as u32,
            })
            .collect();
        prims.par_sort_unstable_by_key(|p| (p.code, p.id));
        let mut nodes = Vec::with_capacity(2 * boxes.len() / LEAF_SIZE + 1);
        build_node(boxes, &prims, 0, &mut nodes);
        let items: Vec<u32> = prims.iter().map(|p| p.id).collect();
        let leaf_boxes = items.iter().map(|&i| boxes[i as usize]).collect();
        Bvh {
            nodes,
            items,
            boxes: leaf_boxes,
        }
    }

    /// The hierarchy over the boxes of the faces of `mesh` (item `f` is face `f`). A face
    /// referring to a missing vertex gets the empty box and so is never reported.
    pub fn of_faces(mesh: &SurfaceMesh) -> Bvh {
        Bvh::build(&face_boxes(mesh))
    }

    /// Number of items.
    pub fn len(&self) -> usize {
        self.items.len()
    }

    /// True for a hierarchy over no boxes.
    pub fn is_empty(&self) -> bool {
        self.items.is_empty()
    }

    /// Box of everything (the empty box for no items).
    pub fn bounds(&self) -> Aabb {
        self.nodes.first().map_or(Aabb::EMPTY, |n| n.bounds)
    }

    #[inline]
    fn left(&self, n: usize) -> usize {
        n + 1
    }

    #[inline]
    fn right(&self, n: usize) -> usize {
        self.nodes[n].index as usize
    }

    #[inline]
    fn leaf_range(&self, n: usize) -> std::ops::Range<usize> {
        let node = &self.nodes[n];
        node.index as usize..(node.index + node.count) as usize
    }

    /// Every pair of overlapping boxes `[i, j]` with `i < j`, sorted.
    pub fn self_overlapping_pairs(&self) -> Vec<[u32; 2]> {
        self.self_overlaps(|i, j| Some([i, j]))
    }

    /// Apply `f(i, j)` (with `i < j`) to every pair of overlapping boxes and return the sorted
    /// values it keeps. Runs on the rayon thread pool; `f` sees every pair exactly once, in no
    /// particular order.
    pub fn self_overlaps<T, F>(&self, f: F) -> Vec<T>
    where
        T: Send + Ord,
        F: Fn(u32, u32) -> Option<T> + Sync,
    {
        if self.nodes.is_empty() {
            return Vec::new();
        }
        let tasks = self.split_tasks(vec![Task::Within(0)], self);
        let mut out: Vec<T> = tasks
            .into_par_iter()
            .flat_map_iter(|task| {
                let mut local = Vec::new();
                let mut emit = |i: u32, j: u32| {
                    let (i, j) = if i < j { (i, j) } else { (j, i) };
                    if let Some(v) = f(i, j) {
                        local.push(v);
                    }
                };
                match task {
                    Task::Within(n) => self.within(n, &mut emit),
                    Task::Between(a, b) => self.between(self, a, b, &mut emit),
                }
                local
            })
            .collect();
        out.par_sort_unstable();
        out
    }

    /// Every pair `[i, j]` of an item `i` of `self` and an item `j` of `other` whose boxes
    /// overlap, sorted.
    pub fn overlapping_pairs_with(&self, other: &Bvh) -> Vec<[u32; 2]> {
        self.overlaps_with(other, |i, j| Some([i, j]))
    }

    /// Apply `f(i, j)` to every item `i` of `self` and item `j` of `other` whose boxes overlap;
    /// return the sorted values it keeps.
    pub fn overlaps_with<T, F>(&self, other: &Bvh, f: F) -> Vec<T>
    where
        T: Send + Ord,
        F: Fn(u32, u32) -> Option<T> + Sync,
    {
        if self.nodes.is_empty() || other.nodes.is_empty() {
            return Vec::new();
        }
        let tasks = self.split_tasks(vec![Task::Between(0, 0)], other);
        let mut out: Vec<T> = tasks
            .into_par_iter()
            .flat_map_iter(|task| {
                let mut local = Vec::new();
                let mut emit = |i: u32, j: u32| {
                    if let Some(v) = f(i, j) {
                        local.push(v);
                    }
                };
                if let Task::Between(a, b) = task {
                    self.between(other, a, b, &mut emit);
                }
                local
            })
            .collect();
        out.par_sort_unstable();
        out
    }

    /// Items whose boxes overlap `query`, sorted.
    pub fn query_box(&self, query: &Aabb) -> Vec<u32> {
        let mut out = Vec::new();
        self.for_each_in_box(query, |i| out.push(i));
        out.sort_unstable();
        out
    }

    /// Call `f(i)` for every item whose box overlaps `query`, in tree order.
    pub fn for_each_in_box<F: FnMut(u32)>(&self, query: &Aabb, mut f: F) {
        if self.nodes.is_empty() {
            return;
        }
        let mut stack = Stack::new(0usize);
        while let Some(n) = stack.pop() {
            let node = &self.nodes[n];
            if !node.bounds.overlaps(query) {
                continue;
            }
            if node.is_leaf() {
                for k in self.leaf_range(n) {
                    if self.boxes[k].overlaps(query) {
                        f(self.items[k]);
                    }
                }
            } else {
                stack.push(self.right(n));
                stack.push(self.left(n));
            }
        }
    }

    /// The item nearest to `point`: `item_squared_distance(i)` gives the squared distance from
    /// `point` to item `i`, which must be at least the squared distance to its box. Returns
    /// `(item, squared distance)`; among items at the same distance the smallest id wins.
    /// `None` when there are no items or every distance is NaN.
    pub fn nearest<F>(&self, point: Vec3, item_squared_distance: F) -> Option<(u32, f64)>
    where
        F: FnMut(u32) -> f64,
    {
        self.nearest_from(point, None, item_squared_distance)
    }

    /// [`Bvh::nearest`] starting from the bound given by the item `hint` (an item believed to be
    /// near `point`, e.g. the answer for a neighbouring point): the same answer, found faster
    /// when the hint is close, since farther subtrees are pruned from the start.
    pub fn nearest_from<F>(
        &self,
        point: Vec3,
        hint: Option<u32>,
        mut item_squared_distance: F,
    ) -> Option<(u32, f64)>
    where
        F: FnMut(u32) -> f64,
    {
        if self.nodes.is_empty() {
            return None;
        }
        let best: Option<(u32, f64)> = hint
            .filter(|&h| (h as usize) < self.items.len())
            .map(|h| (h, item_squared_distance(h)))
            .filter(|x| !x.1.is_nan());
        self.nearest_seeded(point, best, item_squared_distance)
    }

    /// [`Bvh::nearest`] among the items within `max_squared_distance` of `point` (an item at
    /// exactly that distance counts): the same answer as `nearest` when that one is so near,
    /// `None` otherwise; subtrees beyond the bound are never visited.
    pub fn nearest_within<F>(
        &self,
        point: Vec3,
        max_squared_distance: f64,
        item_squared_distance: F,
    ) -> Option<(u32, f64)>
    where
        F: FnMut(u32) -> f64,
    {
        if self.nodes.is_empty() {
            return None;
        }
        // a sentinel at the bound, with an id above every item's: an item at the bound wins
        // the tie, one beyond it never replaces the sentinel
        let seed = Some((u32::MAX, max_squared_distance));
        self.nearest_seeded(point, seed, item_squared_distance)
            .filter(|&(id, _)| id != u32::MAX)
    }

    /// The best-first descent of [`Bvh::nearest_from`] from the best item `best` known so far.
    fn nearest_seeded<F>(
        &self,
        point: Vec3,
        mut best: Option<(u32, f64)>,
        mut item_squared_distance: F,
    ) -> Option<(u32, f64)>
    where
        F: FnMut(u32) -> f64,
    {
        let mut stack = Stack::new((
            0usize,
            self.nodes[0].bounds.squared_distance_to_point(point),
        ));
        while let Some((n, d2)) = stack.pop() {
            if let Some((_, bd)) = best {
                if d2 > bd {
                    continue;
                }
            }
            let node = &self.nodes[n];
            if node.is_leaf() {
                for k in self.leaf_range(n) {
                    if let Some((_, bd)) = best {
                        if self.boxes[k].squared_distance_to_point(point) > bd {
                            continue;
                        }
                    }
                    let id = self.items[k];
                    let d = item_squared_distance(id);
                    let better = match best {
                        None => !d.is_nan(),
                        Some((bi, bd)) => d < bd || (d == bd && id < bi),
                    };
                    if better {
                        best = Some((id, d));
                    }
                }
            } else {
                let (l, r) = (self.left(n), self.right(n));
                let dl = self.nodes[l].bounds.squared_distance_to_point(point);
                let dr = self.nodes[r].bounds.squared_distance_to_point(point);
                // Visit the nearer child first: push it last.
                if dl <= dr {
                    stack.push((r, dr));
                    stack.push((l, dl));
                } else {
                    stack.push((l, dl));
                    stack.push((r, dr));
                }
            }
        }
        best
    }

    /// Closest point of the triangle mesh `mesh` to `point`, where `self` was built over the
    /// face boxes of `mesh` ([`Bvh::of_faces`]). Ties go to the smallest face id. `None` for a
    /// mesh without (valid) faces.
    pub fn closest_point_on_mesh(&self, mesh: &SurfaceMesh, point: Vec3) -> Option<ClosestPoint> {
        self.closest_point_on_mesh_from(mesh, point, None)
    }

    /// [`Bvh::closest_point_on_mesh`] with a hint face (see [`Bvh::nearest_from`]): the same
    /// answer.
    pub fn closest_point_on_mesh_from(
        &self,
        mesh: &SurfaceMesh,
        point: Vec3,
        hint: Option<u32>,
    ) -> Option<ClosestPoint> {
        let n = mesh.positions.len();
        let (face, squared_distance) =
            self.nearest_from(point, hint, |f| match valid_triangle(mesh, f as usize, n) {
                Some(t) => squared_distance_to_triangle(point, &t),
                None => f64::INFINITY,
            })?;
        if !squared_distance.is_finite() {
            return None;
        }
        let t = valid_triangle(mesh, face as usize, n)?;
        Some(ClosestPoint {
            face,
            point: closest_point_on_triangle(point, &t),
            squared_distance,
        })
    }

    /// [`Bvh::closest_point_on_mesh`] for many points, in parallel; `out[i]` answers `points[i]`.
    pub fn closest_points_on_mesh(
        &self,
        mesh: &SurfaceMesh,
        points: &[Vec3],
    ) -> Vec<Option<ClosestPoint>> {
        points
            .par_iter()
            .map(|&p| self.closest_point_on_mesh(mesh, p))
            .collect()
    }

    /// All item pairs under node `n` (each pair once).
    fn within<F: FnMut(u32, u32)>(&self, n: usize, emit: &mut F) {
        let node = &self.nodes[n];
        if node.is_leaf() {
            let r = self.leaf_range(n);
            for a in r.clone() {
                for b in a + 1..r.end {
                    if self.boxes[a].overlaps(&self.boxes[b]) {
                        emit(self.items[a], self.items[b]);
                    }
                }
            }
        } else {
            let (l, r) = (self.left(n), self.right(n));
            self.within(l, emit);
            self.within(r, emit);
            self.between(self, l, r, emit);
        }
    }

    /// All pairs of an item under node `a` of `self` and an item under node `b` of `other`.
    fn between<F: FnMut(u32, u32)>(&self, other: &Bvh, a: usize, b: usize, emit: &mut F) {
        let (na, nb) = (&self.nodes[a], &other.nodes[b]);
        if !na.bounds.overlaps(&nb.bounds) {
            return;
        }
        match (na.is_leaf(), nb.is_leaf()) {
            (true, true) => {
                for i in self.leaf_range(a) {
                    let bi = &self.boxes[i];
                    if !bi.overlaps(&nb.bounds) {
                        continue;
                    }
                    for j in other.leaf_range(b) {
                        if bi.overlaps(&other.boxes[j]) {
                            emit(self.items[i], other.items[j]);
                        }
                    }
                }
            }
            (false, true) => {
                self.between(other, self.left(a), b, emit);
                self.between(other, self.right(a), b, emit);
            }
            (true, false) => {
                self.between(other, a, other.left(b), emit);
                self.between(other, a, other.right(b), emit);
            }
            (false, false) => {
                // Descend into the larger box so both sides shrink at a similar pace.
                if extent(&na.bounds) >= extent(&nb.bounds) {
                    self.between(other, self.left(a), b, emit);
                    self.between(other, self.right(a), b, emit);
                } else {
                    self.between(other, a, other.left(b), emit);
                    self.between(other, a, other.right(b), emit);
                }
            }
        }
    }

    /// Expand the top of a traversal into about [`PARALLEL_TASKS`] independent tasks whose
    /// results together are exactly those of the initial tasks.
    fn split_tasks(&self, mut tasks: Vec<Task>, other: &Bvh) -> Vec<Task> {
        loop {
            if tasks.len() >= PARALLEL_TASKS {
                return tasks;
            }
            let mut next = Vec::with_capacity(tasks.len() * 4);
            let mut grew = false;
            for t in tasks {
                match t {
                    Task::Within(n) if !self.nodes[n].is_leaf() => {
                        let (l, r) = (self.left(n), self.right(n));
                        next.push(Task::Within(l));
                        next.push(Task::Within(r));
                        next.push(Task::Between(l, r));
                        grew = true;
                    }
                    Task::Between(a, b) => {
                        let (na, nb) = (&self.nodes[a], &other.nodes[b]);
                        if !na.bounds.overlaps(&nb.bounds) {
                            grew = true;
                            continue;
                        }
                        match (na.is_leaf(), nb.is_leaf()) {
                            (true, true) => next.push(t),
                            (false, true) => {
                                next.push(Task::Between(self.left(a), b));
                                next.push(Task::Between(self.right(a), b));
                                grew = true;
                            }
                            (true, false) => {
                                next.push(Task::Between(a, other.left(b)));
                                next.push(Task::Between(a, other.right(b)));
                                grew = true;
                            }
                            (false, false) => {
                                for x in [self.left(a), self.right(a)] {
                                    for y in [other.left(b), other.right(b)] {
                                        next.push(Task::Between(x, y));
                                    }
                                }
                                grew = true;
                            }
                        }
                    }
                    leaf => next.push(leaf),
                }
            }
            tasks = next;
            if !grew {
                return tasks;
            }
        }
    }
}

#[derive(Clone, Copy)]
struct Prim {
    code: u64,
    id: u32,
}

#[derive(Debug, Clone, Copy)]
enum Task {
    /// Pairs within the subtree of a node of `self`.
    Within(usize),
    /// Pairs between a node of `self` and a node of the other tree.
    Between(usize, usize),
}

#[inline]
fn extent(b: &Aabb) -> f64 {
    (b.max[0] - b.min[0]) + (b.max[1] - b.min[1]) + (b.max[2] - b.min[2])
}

/// Append the subtree over `prims` (sorted by code) to `nodes` in depth-first order; `first`
/// is the position of `prims[0]` in the item order. Returns the subtree's box.
fn build_node(boxes: &[Aabb], prims: &[Prim], first: usize, nodes: &mut Vec<Node>) -> Aabb {
    let n = prims.len();
    if n <= LEAF_SIZE {
        let mut b = Aabb::EMPTY;
        for p in prims {
            b = b.union(&boxes[p.id as usize]);
        }
        nodes.push(Node {
            bounds: b,
            index: first as u32,
            count: n as u32,
        });
        return b;
    }
    let (lo, hi) = (prims[0].code, prims[n - 1].code);
    let mid = if lo == hi {
        n / 2
    } else {
        // Codes in the range agree above their highest differing bit; split where it turns on.
        let bit = 63 - (lo ^ hi).leading_zeros();
        prims.partition_point(|p| p.code & (1u64 << bit) == 0)
    };
    let me = nodes.len();
    nodes.push(Node {
        bounds: Aabb::EMPTY,
        index: 0,
        count: 0,
    });
    let bl = build_node(boxes, &prims[..mid], first, nodes);
    let right = nodes.len();
    let br = build_node(boxes, &prims[mid..], first + mid, nodes);
    let b = bl.union(&br);
    nodes[me] = Node {
        bounds: b,
        index: right as u32,
        count: 0,
    };
    b
}

/// Boxes of the faces of `mesh`; a face referring to a missing vertex gets the empty box.
pub fn face_boxes(mesh: &SurfaceMesh) -> Vec<Aabb> {
    let n = mesh.positions.len();
    (0..mesh.faces.len())
        .into_par_iter()
        .map(|f| match valid_triangle(mesh, f, n) {
            Some(t) => Aabb::of_triangle(&t),
            None => Aabb::EMPTY,
        })
        .collect()
}

#[inline]
fn valid_triangle(mesh: &SurfaceMesh, f: usize, n_vertices: usize) -> Option<[Vec3; 3]> {
    let [a, b, c] = *mesh.faces.get(f)?;
    if (a as usize) < n_vertices && (b as usize) < n_vertices && (c as usize) < n_vertices {
        Some([
            mesh.positions[a as usize],
            mesh.positions[b as usize],
            mesh.positions[c as usize],
        ])
    } else {
        None
    }
}

/// Answer of a closest-point query on a triangle mesh.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClosestPoint {
    /// The face holding the closest point.
    pub face: u32,
    /// The closest point itself.
    pub point: Vec3,
    /// Squared distance from the query point to `point`.
    pub squared_distance: f64,
}

/// Squared distance from `p` to the closed triangle `t` (through [`closest_point_on_triangle`]):
/// the value [`Bvh::closest_point_on_mesh`] minimises, so the value of any one face bounds its
/// answer from above.
#[inline]
pub fn squared_distance_to_triangle(p: Vec3, t: &[Vec3; 3]) -> f64 {
    let d = sub(closest_point_on_triangle(p, t), p);
    dot(d, d)
}

/// Closest point of the closed triangle `t` to `p`.
///
/// Classifies `p` against the Voronoi regions of the corners, the edges and the face of the
/// triangle using dot products of the edge vectors, then projects onto the feature found.
/// Degenerate (zero-area) triangles are handled as the union of their three edges.
pub fn closest_point_on_triangle(p: Vec3, t: &[Vec3; 3]) -> Vec3 {
    let [a, b, c] = *t;
    let ab = sub(b, a);
    let ac = sub(c, a);
    let ap = sub(p, a);
    let d1 = dot(ab, ap);
    let d2 = dot(ac, ap);
    if d1 <= 0.0 && d2 <= 0.0 {
        return a;
    }
    let bp = sub(p, b);
    let d3 = dot(ab, bp);
    let d4 = dot(ac, bp);
    if d3 >= 0.0 && d4 <= d3 {
        return b;
    }
    let cp = sub(p, c);
    let d5 = dot(ab, cp);
    let d6 = dot(ac, cp);
    if d6 >= 0.0 && d5 <= d6 {
        return c;
    }
    // Barycentric-like areas: vc for the edge ab, vb for ac, va for bc.
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        let s = d1 / (d1 - d3);
        if s.is_finite() {
            return lerp(a, b, s);
        }
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        let s = d2 / (d2 - d6);
        if s.is_finite() {
            return lerp(a, c, s);
        }
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        let s = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        if s.is_finite() {
            return lerp(b, c, s);
        }
    }
    let denom = va + vb + vc;
    if denom > 0.0 && denom.is_finite() {
        let v = vb / denom;
        let w = vc / denom;
        let q = [
            a[0] + ab[0] * v + ac[0] * w,
            a[1] + ab[1] * v + ac[1] * w,
            a[2] + ab[2] * v + ac[2] * w,
        ];
        if q.iter().all(|x| x.is_finite()) {
            return q;
        }
    }
    // Degenerate triangle: the best of the three edges.
    let mut best = a;
    let mut best_d2 = f64::INFINITY;
    for (u, w) in [(a, b), (b, c), (c, a)] {
        let q = closest_point_on_segment(p, u, w);
        let d = sub(q, p);
        let d2 = dot(d, d);
        if d2 < best_d2 {
            best_d2 = d2;
            best = q;
        }
    }
    best
}

/// Closest point of the closed segment `[a, b]` to `p`.
pub fn closest_point_on_segment(p: Vec3, a: Vec3, b: Vec3) -> Vec3 {
    let ab = sub(b, a);
    let l2 = dot(ab, ab);
    if l2 <= 0.0 || !l2.is_finite() {
        return a;
    }
    let s = (dot(sub(p, a), ab) / l2).clamp(0.0, 1.0);
    lerp(a, b, s)
}

#[inline]
fn lerp(a: Vec3, b: Vec3, s: f64) -> Vec3 {
    [
        a[0] + (b[0] - a[0]) * s,
        a[1] + (b[1] - a[1]) * s,
        a[2] + (b[2] - a[2]) * s,
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    fn unit(x: f64, y: f64, z: f64) -> Aabb {
        Aabb {
            min: [x, y, z],
            max: [x + 1.0, y + 1.0, z + 1.0],
        }
    }

    #[test]
    fn node_indices_are_consistent() {
        for n in [1usize, 2, 4, 5, 7, 8, 9, 31, 100, 1000] {
            let boxes: Vec<Aabb> = (0..n).map(|i| unit(i as f64 * 0.7, 0.0, 0.0)).collect();
            let bvh = Bvh::build(&boxes);
            let mut seen = vec![false; n];
            for (i, node) in bvh.nodes.iter().enumerate() {
                if node.is_leaf() {
                    for k in bvh.leaf_range(i) {
                        seen[bvh.items[k] as usize] = true;
                    }
                } else {
                    let r = bvh.right(i);
                    assert!(r > i + 1 && r < bvh.nodes.len());
                }
            }
            assert!(seen.iter().all(|&s| s));
        }
    }

    #[test]
    fn touching_boxes_overlap_but_not_in_interior() {
        let a = unit(0.0, 0.0, 0.0);
        let b = unit(1.0, 0.0, 0.0);
        assert!(a.overlaps(&b));
        assert!(!a.overlaps_interior(&b));
        let flat = Aabb {
            min: [0.2, 0.2, 0.5],
            max: [0.8, 0.8, 0.5],
        };
        assert!(flat.overlaps_interior(&a));
        assert!(!flat.overlaps_interior(&flat));
    }

    #[test]
    fn a_hint_never_changes_the_nearest_face() {
        // points near the surface, at its vertices (where several faces tie: the smallest id
        // wins) and far away, each with hints near and far
        let m = crate::shapes::icosphere(1.0, 3);
        let bvh = Bvh::of_faces(&m);
        let mut points: Vec<Vec3> = m.positions.clone();
        for (i, p) in m.positions.iter().enumerate() {
            let s = 0.9 + 0.3 * ((i * 37 % 17) as f64 / 17.0);
            points.push(p.map(|x| x * s + 0.01 * (i % 5) as f64));
        }
        points.push([7.0, -3.0, 2.0]);
        for (i, &p) in points.iter().enumerate() {
            let plain = bvh.closest_point_on_mesh(&m, p).unwrap();
            for hint in [0u32, (i * 13 % m.n_faces()) as u32, plain.face, u32::MAX] {
                let hinted = bvh.closest_point_on_mesh_from(&m, p, Some(hint)).unwrap();
                assert_eq!(hinted, plain, "point {i}, hint {hint}");
            }
        }
    }

    #[test]
    fn a_bounded_search_is_the_nearest_within_the_bound() {
        // the answer of `nearest_within` is that of `nearest` when that one lies within the
        // bound (also at vertices, where faces tie, and at exactly the bound), `None` otherwise;
        // and the same for a filter that leaves some faces out (distance infinity)
        let m = crate::shapes::icosphere(1.0, 3);
        let bvh = Bvh::of_faces(&m);
        let d2 = |p: Vec3, f: u32| {
            let d = sub(closest_point_on_triangle(p, &m.triangle(f as usize)), p);
            dot(d, d)
        };
        let mut points: Vec<Vec3> = m.positions.clone();
        for (i, p) in m.positions.iter().enumerate() {
            let s = 0.8 + 0.4 * ((i * 37 % 17) as f64 / 17.0);
            points.push(p.map(|x| x * s));
        }
        let (mut inside, mut outside) = (0, 0);
        for (i, &p) in points.iter().enumerate() {
            for odd_only in [false, true] {
                let cost = |f: u32| {
                    if odd_only && f % 2 == 0 {
                        f64::INFINITY
                    } else {
                        d2(p, f)
                    }
                };
                let (f, best) = bvh.nearest(p, cost).unwrap();
                for bound in [0.0, 0.5 * best, best, 2.0 * best + 1e-3, 0.01] {
                    let got = bvh.nearest_within(p, bound, cost);
                    if best <= bound {
                        assert_eq!(got, Some((f, best)), "point {i}, bound {bound}");
                        inside += 1;
                    } else {
                        assert_eq!(got, None, "point {i}, bound {bound}");
                        outside += 1;
                    }
                }
            }
        }
        assert!(inside > 1000 && outside > 1000, "{inside} {outside}");
    }

    #[test]
    fn closest_point_regions() {
        let close = |p: Vec3, q: Vec3| (0..3).all(|k| (p[k] - q[k]).abs() < 1e-12);
        let t = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]];
        assert!(close(
            closest_point_on_triangle([0.2, 0.2, 3.0], &t),
            [0.2, 0.2, 0.0]
        ));
        assert!(close(
            closest_point_on_triangle([-1.0, -1.0, 0.0], &t),
            [0.0, 0.0, 0.0]
        ));
        assert!(close(
            closest_point_on_triangle([0.5, -2.0, 1.0], &t),
            [0.5, 0.0, 0.0]
        ));
        assert!(close(
            closest_point_on_triangle([1.0, 1.0, 0.0], &t),
            [0.5, 0.5, 0.0]
        ));
        let degenerate = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [2.0, 0.0, 0.0]];
        assert!(close(
            closest_point_on_triangle([1.5, 1.0, 0.0], &degenerate),
            [1.5, 0.0, 0.0]
        ));
    }
}
