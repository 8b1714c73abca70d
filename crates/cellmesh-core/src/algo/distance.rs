//! Distances between surfaces: one-sided and two-sided (Hausdorff) point-to-surface distances.
//!
//! # Conventions
//! - The one-sided distance from `a` to `b` is measured from sample points of `a` to the closest
//!   point of `b`'s triangles (exact point–triangle distance through a BVH). The samples are every
//!   vertex used by a face, every face centroid and every edge midpoint of `a` (as in Metro-style
//!   tools, a dense deterministic sampling; the true supremum over the surface can exceed the
//!   sampled maximum by at most half the longest edge of `a` times the angle between the surfaces,
//!   which vanishes for surfaces that follow each other).
//! - The Hausdorff distance is the larger of the two one-sided maxima.
//! - Distances are in the mesh's length unit; [`bounding_box_diagonal`] gives the usual scale for
//!   relative figures.
//! - Results do not depend on the number of threads.
//!
//! # References
//! - P. Cignoni, C. Rocchini, R. Scopigno, "Metro: measuring error on simplified surfaces",
//!   Computer Graphics Forum 17(2), 1998.

use std::sync::atomic::{AtomicU64, Ordering};

use rayon::prelude::*;

use crate::algo::bvh::{squared_distance_to_triangle, Bvh};
use crate::error::{Error, Result};
use crate::geometry::{add, scale, Vec3};
use crate::mesh::topology::NO_EDGE;
use crate::mesh::{EdgeTable, SurfaceMesh, VertexFaces};

/// Statistics of a one-sided distance (see the module documentation).
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
pub struct OneSidedDistance {
    /// Largest sampled distance.
    pub max: f64,
    /// Mean over the samples.
    pub mean: f64,
    /// Root mean square over the samples.
    pub rms: f64,
    /// The sample point of the source mesh where the maximum is reached.
    pub argmax: Vec3,
    /// Number of samples.
    pub n_samples: usize,
}

/// Both one-sided distances between two surfaces.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
pub struct SurfaceDistance {
    /// From the first mesh's samples to the second mesh.
    pub a_to_b: OneSidedDistance,
    /// From the second mesh's samples to the first mesh.
    pub b_to_a: OneSidedDistance,
}

impl SurfaceDistance {
    /// The (sampled) Hausdorff distance: the larger one-sided maximum.
    pub fn hausdorff(&self) -> f64 {
        self.a_to_b.max.max(self.b_to_a.max)
    }
}

/// Length of the diagonal of the axis-aligned bounding box of the vertices used by faces (0 for
/// a mesh without faces).
pub fn bounding_box_diagonal(mesh: &SurfaceMesh) -> f64 {
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for f in &mesh.faces {
        for &v in f {
            if let Some(p) = mesh.positions.get(v as usize) {
                for k in 0..3 {
                    lo[k] = lo[k].min(p[k]);
                    hi[k] = hi[k].max(p[k]);
                }
            }
        }
    }
    if lo[0] > hi[0] {
        return 0.0;
    }
    ((hi[0] - lo[0]).powi(2) + (hi[1] - lo[1]).powi(2) + (hi[2] - lo[2]).powi(2)).sqrt()
}

/// The sample points of `mesh`: used vertices (in id order), face centroids, then the midpoint of
/// each face's three edges (edges shared by two faces appear twice; that does not change the
/// maximum and weights the mean by area-like density).
pub fn sample_points(mesh: &SurfaceMesh) -> Vec<Vec3> {
    let mut used = vec![false; mesh.positions.len()];
    for f in &mesh.faces {
        for &v in f {
            used[v as usize] = true;
        }
    }
    let mut out: Vec<Vec3> = mesh
        .positions
        .iter()
        .zip(&used)
        .filter(|(_, &u)| u)
        .map(|(p, _)| *p)
        .collect();
    out.reserve(mesh.faces.len() * 4);
    for f in &mesh.faces {
        let [a, b, c] = f.map(|v| mesh.positions[v as usize]);
        out.push(scale(add(add(a, b), c), 1.0 / 3.0));
    }
    for f in &mesh.faces {
        let [a, b, c] = f.map(|v| mesh.positions[v as usize]);
        out.push(scale(add(a, b), 0.5));
        out.push(scale(add(b, c), 0.5));
        out.push(scale(add(c, a), 0.5));
    }
    out
}

/// One-sided distance from the samples of `from` to the surface `to`.
///
/// # Errors
/// [`Error::IndexOutOfRange`] for a face referring to a missing vertex in either mesh;
/// [`Error::InvalidArgument`] when `to` has no faces.
pub fn one_sided_distance(from: &SurfaceMesh, to: &SurfaceMesh) -> Result<OneSidedDistance> {
    check_distance_pair(from, to)?;
    let bvh = Bvh::of_faces(to);
    let d2 = sample_squared_distances(from, to, &bvh);
    let mut out = OneSidedDistance {
        n_samples: d2.len(),
        ..Default::default()
    };
    if d2.is_empty() {
        return Ok(out);
    }
    let (mut sum, mut sum2) = (0.0, 0.0);
    let mut best = 0usize;
    for (i, &q) in d2.iter().enumerate() {
        let d = q.sqrt();
        sum += d;
        sum2 += q;
        if q > d2[best] {
            best = i;
        }
    }
    let n = d2.len() as f64;
    out.max = d2[best].sqrt();
    out.mean = sum / n;
    out.rms = (sum2 / n).sqrt();
    out.argmax = sample_point(from, best);
    Ok(out)
}

/// The errors of a distance from `from` to `to`: indices out of range in either mesh, or `to`
/// without faces.
fn check_distance_pair(from: &SurfaceMesh, to: &SurfaceMesh) -> Result<()> {
    from.check_indices()?;
    to.check_indices()?;
    if to.faces.is_empty() {
        return Err(Error::InvalidArgument(
            "distance to a mesh without faces is undefined".into(),
        ));
    }
    Ok(())
}

/// Both one-sided maxima of [`surface_distance`] (`a_to_b.max`, `b_to_a.max`, the same values
/// to the bit), without the means: most samples are not searched (see
/// [`max_squared_distance`]), which is what a check against a bound needs.
///
/// # Errors
/// As [`surface_distance`].
///
/// # Examples
/// ```
/// use cellmesh_core::algo::distance::{hausdorff_distance, surface_distance};
/// use cellmesh_core::shapes::icosphere;
/// let a = icosphere(1.0, 3);
/// let b = icosphere(1.0, 2);
/// let (ab, ba) = hausdorff_distance(&a, &b).unwrap();
/// let d = surface_distance(&a, &b).unwrap();
/// assert_eq!((ab, ba), (d.a_to_b.max, d.b_to_a.max));
/// ```
pub fn hausdorff_distance(a: &SurfaceMesh, b: &SurfaceMesh) -> Result<(f64, f64)> {
    check_distance_pair(a, b)?;
    check_distance_pair(b, a)?;
    Ok((
        max_squared_distance(a, b).sqrt(),
        max_squared_distance(b, a).sqrt(),
    ))
}

/// The largest squared distance from the samples of `from` ([`sample_points`]: used vertices,
/// face centroids, edge midpoints) to `to` (valid indices, at least one face): the square of
/// [`one_sided_distance`]'s maximum, to the bit.
///
/// The faces of `from` are walked in runs of consecutive faces, each sample starting from the
/// face of `to` nearest to the sample before it. A sample is searched (through the BVH) only when
/// its squared distance to that face, and to each face around that face's corners, is above the
/// largest squared distance found so far: those faces' distances
/// ([`squared_distance_to_triangle`], which the search minimises) bound its own from above, so a
/// sample left out cannot exceed the maximum. A sparse set of centroids, searched first, gives the
/// maximum a start, and the runs whose centroids came nearest to it are walked first, so that it
/// is near its end early. Which samples are searched depends on the threads' timing; the maximum
/// does not.
fn max_squared_distance(from: &SurfaceMesh, to: &SurfaceMesh) -> f64 {
    const NONE: u32 = u32::MAX;
    const RUN: usize = 256;
    const SEED_STRIDE: usize = 64;
    let nf = from.faces.len();
    if nf == 0 {
        return 0.0;
    }
    let bvh = Bvh::of_faces(to);
    let around = VertexFaces::build(to.positions.len(), &to.faces);
    let to_face = |p: Vec3, g: u32| squared_distance_to_triangle(p, &to.triangle(g as usize));
    let search = |p: Vec3, hint: u32| {
        bvh.closest_point_on_mesh_from(to, p, (hint != NONE).then_some(hint))
            .map_or((f64::INFINITY, NONE), |c| (c.squared_distance, c.face))
    };
    let mut first_face = vec![NONE; from.positions.len()];
    for (f, face) in from.faces.iter().enumerate().rev() {
        for &v in face {
            first_face[v as usize] = f as u32;
        }
    }
    let corners = |f: usize| from.faces[f].map(|v| from.positions[v as usize]);
    let centroid = |[a, b, c]: [Vec3; 3]| scale(add(add(a, b), c), 1.0 / 3.0);
    // (squared distances are at least 0, whose bits order as the values do)
    let largest = AtomicU64::new(0f64.to_bits());
    let raise = |d: f64| {
        largest.fetch_max(d.to_bits(), Ordering::Relaxed);
    };
    let n_runs = nf.div_ceil(RUN);
    let mut run_seed = vec![0.0f64; n_runs];
    let seeds: Vec<(usize, f64)> = (0..nf.div_ceil(SEED_STRIDE))
        .into_par_iter()
        .map(|k| {
            let f = k * SEED_STRIDE;
            (f / RUN, search(centroid(corners(f)), NONE).0)
        })
        .collect();
    for (run, d) in seeds {
        run_seed[run] = run_seed[run].max(d);
        raise(d);
    }
    let walk = |run: usize| {
        let mut hint = NONE;
        for f in run * RUN..nf.min((run + 1) * RUN) {
            let t = corners(f);
            let mid = |i: usize, j: usize| scale(add(t[i], t[j]), 0.5);
            // (a vertex is sampled with its first face only)
            let own = from.faces[f].map(|v| first_face[v as usize] == f as u32);
            let samples = [
                centroid(t),
                mid(0, 1),
                mid(1, 2),
                mid(2, 0),
                t[0],
                t[1],
                t[2],
            ];
            let wanted = [true, true, true, true, own[0], own[1], own[2]];
            for (p, _) in samples.into_iter().zip(wanted).filter(|x| x.1) {
                let bound = f64::from_bits(largest.load(Ordering::Relaxed));
                if hint != NONE {
                    // the hint face, else the first face around its corners, within the bound
                    let within = if to_face(p, hint) <= bound {
                        Some(hint)
                    } else {
                        to.faces[hint as usize].iter().find_map(|&v| {
                            around
                                .of(v as usize)
                                .iter()
                                .copied()
                                .find(|&g| to_face(p, g) <= bound)
                        })
                    };
                    if let Some(g) = within {
                        hint = g;
                        continue;
                    }
                }
                let (d, g) = search(p, hint);
                raise(d);
                if g != NONE {
                    hint = g;
                }
            }
        }
    };
    // the runs whose centroids came within 0.8 of the largest seed distance first (squared:
    // 0.64), then the others
    let top = 0.64 * f64::from_bits(largest.load(Ordering::Relaxed));
    let (first, rest): (Vec<usize>, Vec<usize>) = (0..n_runs).partition(|&r| run_seed[r] >= top);
    first.into_par_iter().for_each(walk);
    rest.into_par_iter().for_each(walk);
    f64::from_bits(largest.load(Ordering::Relaxed))
}

/// Sample `i` of [`sample_points`] (`i` below their number), without building them all.
fn sample_point(mesh: &SurfaceMesh, i: usize) -> Vec3 {
    let mut used = vec![false; mesh.positions.len()];
    for f in &mesh.faces {
        for &v in f {
            used[v as usize] = true;
        }
    }
    let n_used = used.iter().filter(|&&u| u).count();
    if i < n_used {
        let v = used
            .iter()
            .enumerate()
            .filter(|(_, &u)| u)
            .nth(i)
            .expect("a used vertex")
            .0;
        return mesh.positions[v];
    }
    let nf = mesh.faces.len();
    let t = |f: usize| mesh.faces[f].map(|v| mesh.positions[v as usize]);
    if i < n_used + nf {
        let [a, b, c] = t(i - n_used);
        return scale(add(add(a, b), c), 1.0 / 3.0);
    }
    let j = i - n_used - nf;
    let p = t(j / 3);
    let k = j % 3;
    scale(add(p[k], p[(k + 1) % 3]), 0.5)
}

/// Squared distances from the samples of `from` (in the order of [`sample_points`]) to `to`.
///
/// The same values as one closest-point query per sample, with less work: a midpoint shared by
/// two faces is measured once, and the searches for a face's midpoints and vertices start from
/// the face nearest to its centroid ([`Bvh::closest_point_on_mesh_from`], same answers).
fn sample_squared_distances(from: &SurfaceMesh, to: &SurfaceMesh, bvh: &Bvh) -> Vec<f64> {
    const NONE: u32 = u32::MAX;
    let measure = |p: Vec3, hint: Option<u32>| -> (f64, u32) {
        bvh.closest_point_on_mesh_from(to, p, hint)
            .map_or((f64::INFINITY, NONE), |c| (c.squared_distance, c.face))
    };
    let hint = |f: u32| (f != NONE).then_some(f);
    let centroids: Vec<(f64, u32)> = from
        .faces
        .par_iter()
        .map(|f| {
            let [a, b, c] = f.map(|v| from.positions[v as usize]);
            measure(scale(add(add(a, b), c), 1.0 / 3.0), None)
        })
        .collect();
    let table = EdgeTable::of(from);
    let edges: Vec<f64> = table
        .edges
        .par_iter()
        .enumerate()
        .map(|(e, &[a, b])| {
            let p = scale(
                add(from.positions[a as usize], from.positions[b as usize]),
                0.5,
            );
            let near = table
                .faces_of(e)
                .first()
                .and_then(|&f| hint(centroids[f as usize].1));
            measure(p, near).0
        })
        .collect();
    let mut vertex_face = vec![NONE; from.positions.len()];
    for (f, face) in from.faces.iter().enumerate() {
        for &v in face {
            vertex_face[v as usize] = f as u32;
        }
    }
    let mut out: Vec<f64> = vertex_face
        .par_iter()
        .enumerate()
        .filter(|(_, &f)| f != NONE)
        .map(|(v, &f)| measure(from.positions[v], hint(centroids[f as usize].1)).0)
        .collect();
    out.reserve(from.faces.len() * 4);
    out.extend(centroids.iter().map(|x| x.0));
    for (f, face) in from.faces.iter().enumerate() {
        for (k, &e) in table.face_edges[f].iter().enumerate() {
            out.push(if e == NO_EDGE {
                // both ends are the same vertex: the midpoint is that vertex
                let p = from.positions[face[k] as usize];
                measure(scale(add(p, p), 0.5), hint(centroids[f].1)).0
            } else {
                edges[e as usize]
            });
        }
    }
    out
}

/// Both one-sided distances between `a` and `b` (see the module documentation).
///
/// # Errors
/// As [`one_sided_distance`], for either direction.
///
/// # Examples
/// ```
/// use cellmesh_core::algo::distance::surface_distance;
/// use cellmesh_core::shapes::icosphere;
/// let a = icosphere(1.0, 3);
/// let mut b = a.clone();
/// for p in &mut b.positions { for x in p.iter_mut() { *x *= 1.01; } }
/// let d = surface_distance(&a, &b).unwrap();
/// assert!((d.b_to_a.max - 0.01).abs() < 1e-9); // b's vertices are 0.01 off a's vertices...
/// assert!(d.hausdorff() >= 0.01 - 1e-12 && d.hausdorff() < 0.011);
/// ```
pub fn surface_distance(a: &SurfaceMesh, b: &SurfaceMesh) -> Result<SurfaceDistance> {
    Ok(SurfaceDistance {
        a_to_b: one_sided_distance(a, b)?,
        b_to_a: one_sided_distance(b, a)?,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::shapes::icosphere;

    #[test]
    fn identical_meshes_are_at_distance_zero() {
        let a = icosphere(2.0, 2);
        let d = surface_distance(&a, &a).unwrap();
        assert!(d.hausdorff() < 1e-14, "{}", d.hausdorff());
        assert_eq!(d.a_to_b.n_samples, 162 + 320 * 4);
    }

    #[test]
    fn translated_plane_distance_is_the_offset() {
        // two unit squares, one lifted by 0.25: every sample is 0.25 away
        let sq = |z: f64| {
            SurfaceMesh::new(
                vec![[0.0, 0.0, z], [1.0, 0.0, z], [1.0, 1.0, z], [0.0, 1.0, z]],
                vec![[0, 1, 2], [0, 2, 3]],
            )
            .unwrap()
        };
        let d = surface_distance(&sq(0.0), &sq(0.25)).unwrap();
        assert!((d.a_to_b.max - 0.25).abs() < 1e-15);
        assert!((d.b_to_a.mean - 0.25).abs() < 1e-15);
        assert!((d.a_to_b.rms - 0.25).abs() < 1e-15);
        assert!((bounding_box_diagonal(&sq(0.0)) - 2f64.sqrt()).abs() < 1e-15);
    }

    #[test]
    fn inscribed_polyhedron_deviation_matches_the_sagitta() {
        // icosphere vertices lie on the unit sphere; a finer icosphere's vertices lie outside the
        // coarser one's faces by at most the sagitta of its largest face
        let coarse = icosphere(1.0, 1);
        let fine = icosphere(1.0, 4);
        let d = surface_distance(&fine, &coarse).unwrap();
        assert!(d.a_to_b.max > 0.01 && d.a_to_b.max < 0.1, "{:?}", d.a_to_b);
        // the coarse vertices are on the fine mesh's vertex set, centroids slightly inside
        assert!(d.b_to_a.max < d.a_to_b.max);
    }

    #[test]
    fn shared_and_hinted_queries_give_the_plain_answers() {
        // a noisy sphere (with an unreferenced vertex and a face repeating a vertex) against a
        // coarser one: every sample's value equals an independent query, every argmax a sample
        let mut a = icosphere(1.0, 3);
        for (i, p) in a.positions.iter_mut().enumerate() {
            let s = 1.0 + 0.02 * ((i * 7919 % 101) as f64 / 101.0 - 0.5);
            *p = p.map(|x| x * s);
        }
        a.positions.push([5.0, 5.0, 5.0]);
        a.faces.push([0, 0, 1]);
        a.markers.push(0);
        let b = icosphere(1.0, 2);
        let bvh = Bvh::of_faces(&b);
        let samples = sample_points(&a);
        let fast = sample_squared_distances(&a, &b, &bvh);
        assert_eq!(fast.len(), samples.len());
        for (i, p) in samples.iter().enumerate() {
            let plain = bvh.closest_point_on_mesh(&b, *p).unwrap().squared_distance;
            assert_eq!(fast[i].to_bits(), plain.to_bits(), "sample {i}");
            assert_eq!(sample_point(&a, i), *p);
        }
        let d = one_sided_distance(&a, &b).unwrap();
        assert_eq!(d.n_samples, samples.len());
        assert!(samples.contains(&d.argmax));
    }

    #[test]
    fn the_maxima_are_those_of_measuring_every_sample() {
        // noisy spheres of several sizes against each other, with an unreferenced vertex and a
        // face repeating a vertex: the maxima equal surface_distance's to the bit
        let noisy = |level: u32, amp: f64, seed: usize| {
            let mut a = icosphere(1.0, level);
            for (i, p) in a.positions.iter_mut().enumerate() {
                let s = 1.0 + amp * (((i + seed) * 7919 % 101) as f64 / 101.0 - 0.5);
                *p = p.map(|x| x * s);
            }
            a
        };
        let mut a = noisy(4, 0.03, 0);
        a.positions.push([5.0, 5.0, 5.0]);
        a.faces.push([0, 0, 1]);
        a.markers.push(0);
        for b in [noisy(2, 0.0, 0), noisy(3, 0.05, 7), noisy(5, 0.01, 3)] {
            let (ab, ba) = hausdorff_distance(&a, &b).unwrap();
            let d = surface_distance(&a, &b).unwrap();
            assert_eq!(ab.to_bits(), d.a_to_b.max.to_bits());
            assert_eq!(ba.to_bits(), d.b_to_a.max.to_bits());
            assert!(ab > 0.0 && ba > 0.0);
        }
        let sphere = noisy(3, 0.02, 1);
        let (x, y) = hausdorff_distance(&sphere, &sphere).unwrap();
        let d = surface_distance(&sphere, &sphere).unwrap();
        assert_eq!((x, y), (d.a_to_b.max, d.b_to_a.max));
        assert!(x < 1e-14, "{x}");
        let empty = SurfaceMesh::new(vec![[0.0; 3]], vec![]).unwrap();
        assert!(hausdorff_distance(&a, &empty).is_err());
    }

    #[test]
    fn empty_target_is_an_error() {
        let a = icosphere(1.0, 0);
        let empty = SurfaceMesh::default();
        assert!(matches!(
            one_sided_distance(&a, &empty),
            Err(Error::InvalidArgument(_))
        ));
    }
}
