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
    let bits = |x: f64| if x == 0.0 { 0u64 } else { x.to_bits() };
    // keys computed once; NaN coordinates get a unique tie-breaker so they never weld
    let mut keyed: Vec<([u64; 3], u32, u32)> = positions
        .par_iter()
        .enumerate()
        .map(|(i, p)| {
            let nan = p.iter().any(|x| x.is_nan());
            ([bits(p[0]), bits(p[1]), bits(p[2])], if nan { i as u32 } else { 0 }, i as u32)
        })
        .collect();
    keyed.par_sort_unstable();
    // representative of each class: its smallest original index (first after sorting)
    let mut rep = vec![0u32; positions.len()];
    let mut i = 0;
    while i < keyed.len() {
        let (k, tie, first) = keyed[i];
        let mut j = i;
        while j < keyed.len() && keyed[j].0 == k && keyed[j].1 == tie {
            rep[keyed[j].2 as usize] = first;
            j += 1;
        }
        i = j;
    }
    drop(keyed);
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
