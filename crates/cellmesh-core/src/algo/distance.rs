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

use rayon::prelude::*;

use crate::algo::bvh::Bvh;
use crate::error::{Error, Result};
use crate::geometry::{add, scale, Vec3};
use crate::mesh::SurfaceMesh;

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
    from.check_indices()?;
    to.check_indices()?;
    if to.faces.is_empty() {
        return Err(Error::InvalidArgument(
            "distance to a mesh without faces is undefined".into(),
        ));
    }
    let samples = sample_points(from);
    let bvh = Bvh::of_faces(to);
    let d2: Vec<f64> = samples
        .par_iter()
        .map(|&p| {
            bvh.closest_point_on_mesh(to, p)
                .map_or(f64::INFINITY, |c| c.squared_distance)
        })
        .collect();
    let mut out = OneSidedDistance {
        n_samples: samples.len(),
        ..Default::default()
    };
    if samples.is_empty() {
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
    let n = samples.len() as f64;
    out.max = d2[best].sqrt();
    out.mean = sum / n;
    out.rms = (sum2 / n).sqrt();
    out.argmax = samples[best];
    Ok(out)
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
    fn empty_target_is_an_error() {
        let a = icosphere(1.0, 0);
        let empty = SurfaceMesh::default();
        assert!(matches!(
            one_sided_distance(&a, &empty),
            Err(Error::InvalidArgument(_))
        ));
    }
}
