//! Welding of vertices closer than a tolerance (spatial hash on a grid of the tolerance's size).

use crate::mesh::weld::weld_exact;

/// For every vertex, the smallest id of the vertices it is welded to (itself when none).
///
/// Only vertices with `used[v]` and finite coordinates take part. Two vertices weld when their
/// distance is at most `tolerance`; welding is transitive (clusters are the connected components
/// of the "closer than the tolerance" graph). Exactly coincident vertices are merged first, so a
/// soup with many copies of one point costs no quadratic work. Deterministic: the representative
/// of a cluster is its smallest id.
pub(super) fn weld_map(positions: &[[f64; 3]], used: &[bool], tolerance: f64) -> Vec<u32> {
    let n = positions.len();
    let finite = |p: &[f64; 3]| p.iter().all(|x| x.is_finite());
    // exact classes: unique[u] is the smallest original vertex of class u
    let (_, class) = weld_exact(positions);
    let n_unique = class.iter().map(|&c| c as usize + 1).max().unwrap_or(0);
    let mut first = vec![u32::MAX; n_unique];
    let mut unique_used = vec![false; n_unique];
    for v in 0..n {
        let c = class[v] as usize;
        if first[c] == u32::MAX {
            first[c] = v as u32;
        }
        if used[v] && finite(&positions[v]) {
            unique_used[c] = true;
        }
    }
    // representative (unique class) of each unique class after the tolerance weld
    let mut parent: Vec<u32> = (0..n_unique as u32).collect();
    if tolerance > 0.0 && tolerance.is_finite() {
        let h = tolerance;
        let cell = |p: &[f64; 3]| -> [i64; 3] { [0, 1, 2].map(|k| (p[k] / h).floor() as i64) };
        let mut keyed: Vec<([i64; 3], u32)> = (0..n_unique)
            .filter(|&u| unique_used[u])
            .map(|u| (cell(&positions[first[u] as usize]), u as u32))
            .collect();
        keyed.sort_unstable();
        let t2 = tolerance * tolerance;
        for i in 0..keyed.len() {
            let (k, u) = keyed[i];
            let pu = positions[first[u as usize] as usize];
            for dx in -1..=1i64 {
                for dy in -1..=1i64 {
                    for dz in -1..=1i64 {
                        let q = [
                            k[0].saturating_add(dx),
                            k[1].saturating_add(dy),
                            k[2].saturating_add(dz),
                        ];
                        let lo = keyed.partition_point(|e| e.0 < q);
                        for &(kq, w) in &keyed[lo..] {
                            if kq != q {
                                break;
                            }
                            if w <= u {
                                continue;
                            }
                            let pw = positions[first[w as usize] as usize];
                            let d2 = (0..3).map(|c| (pu[c] - pw[c]).powi(2)).sum::<f64>();
                            if d2 <= t2 {
                                union(&mut parent, u, w);
                            }
                        }
                    }
                }
            }
        }
    }
    (0..n)
        .map(|v| {
            if !(used[v] && finite(&positions[v])) {
                return v as u32;
            }
            let r = find(&mut parent, class[v]);
            first[r as usize]
        })
        .collect()
}

fn find(parent: &mut [u32], mut x: u32) -> u32 {
    while parent[x as usize] != x {
        let p = parent[x as usize];
        parent[x as usize] = parent[p as usize];
        x = p;
    }
    x
}

fn union(parent: &mut [u32], a: u32, b: u32) {
    let (ra, rb) = (find(parent, a), find(parent, b));
    if ra != rb {
        // the smaller root wins: the representative is the smallest id, whatever the order
        parent[ra.max(rb) as usize] = ra.min(rb);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn chains_weld_to_the_smallest_id_and_far_points_stay() {
        let p = [
            [0.0, 0.0, 0.0],
            [5.0, 0.0, 0.0],
            [0.0009, 0.0, 0.0],
            [0.0018, 0.0, 0.0],
            [5.0, 0.0, 0.0],
            [f64::NAN, 0.0, 0.0],
        ];
        let map = weld_map(&p, &[true; 6], 0.001);
        assert_eq!(map, vec![0, 1, 0, 0, 1, 5]);
        let unused = weld_map(&p, &[true, true, false, true, true, true], 0.001);
        assert_eq!(unused, vec![0, 1, 2, 3, 1, 5]);
    }
}
