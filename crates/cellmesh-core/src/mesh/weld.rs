//! Welding of exactly coincident vertices.

use rayon::prelude::*;

/// Merge vertices whose coordinates are bit-for-bit equal (after mapping `-0.0` to `0.0`).
///
/// Returns the welded positions, in order of first appearance, and for every input vertex its new
/// id. Nothing but the three coordinates is compared; NaN coordinates never weld.
///
/// # Examples
/// ```
/// use cellmesh_core::mesh::weld::weld_exact;
/// let (p, map) = weld_exact(&[[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 0.0]]);
/// assert_eq!(p.len(), 2);
/// assert_eq!(map, vec![0, 1, 0]);
/// ```
pub fn weld_exact(positions: &[[f64; 3]]) -> (Vec<[f64; 3]>, Vec<u32>) {
    let key = |p: &[f64; 3]| {
        let k = |x: f64| if x == 0.0 { 0u64 } else { x.to_bits() };
        (k(p[0]), k(p[1]), k(p[2]))
    };
    let mut order: Vec<u32> = (0..positions.len() as u32).collect();
    order.par_sort_unstable_by(|&a, &b| {
        key(&positions[a as usize])
            .cmp(&key(&positions[b as usize]))
            .then(a.cmp(&b))
    });
    // representative (smallest original index) of each class
    let mut rep = vec![0u32; positions.len()];
    let mut i = 0;
    while i < order.len() {
        let first = order[i];
        let kf = key(&positions[first as usize]);
        let nan = positions[first as usize].iter().any(|x| x.is_nan());
        let mut j = i;
        while j < order.len() && key(&positions[order[j] as usize]) == kf {
            rep[order[j] as usize] = if nan { order[j] } else { first };
            j += 1;
        }
        i = j;
    }
    let mut new_id = vec![u32::MAX; positions.len()];
    let mut out = Vec::new();
    let mut map = vec![0u32; positions.len()];
    for v in 0..positions.len() {
        let r = rep[v] as usize;
        if new_id[r] == u32::MAX {
            new_id[r] = out.len() as u32;
            out.push(positions[r]);
        }
        map[v] = new_id[r];
    }
    (out, map)
}

/// Weld a face array in place with the map from [`weld_exact`].
pub fn remap_faces(faces: &mut [[u32; 3]], map: &[u32]) {
    faces.par_iter_mut().for_each(|f| {
        for v in f.iter_mut() {
            *v = map[*v as usize];
        }
    });
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn signed_zero_welds_nan_does_not() {
        let (p, map) = weld_exact(&[
            [0.0, 1.0, 2.0],
            [-0.0, 1.0, 2.0],
            [f64::NAN, 0.0, 0.0],
            [f64::NAN, 0.0, 0.0],
        ]);
        assert_eq!(map[0], map[1]);
        assert_ne!(map[2], map[3]);
        assert_eq!(p.len(), 3);
    }
}
