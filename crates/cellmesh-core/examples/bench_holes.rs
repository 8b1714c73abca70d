//! Time `fill_holes` on a mesh file and check the patches.
//!
//! `cargo run --release -p cellmesh-core --example bench_holes -- IN [--runs N] [--refined|--triangulation] [--out OUT]`
//!
//! Prints the median time over the runs, the faces and vertices added, the boundary edges left,
//! the patch faces that fold (normal against the mean normal of their patch, for patches whose
//! rim is nearly planar) and the number of self-intersecting faces of the result.

mod common;

use std::path::Path;
use std::time::Instant;

use cellmesh_core::algo::holes::{fill_holes, FillHolesOptions, PatchShape};
use cellmesh_core::algo::intersection::self_intersecting_faces;
use cellmesh_core::algo::validate::analyze;
use cellmesh_core::geometry::{cross, dot, norm, sub};
use cellmesh_core::io;

fn main() {
    let args = common::args(
        1,
        "usage: bench_holes IN [--runs N] [--refined|--triangulation] [--out OUT]",
    );
    let mut runs = 3usize;
    let mut options = FillHolesOptions::default();
    let mut out_path = None;
    let mut i = 1;
    while i < args.len() {
        match args[i].as_str() {
            "--runs" => {
                runs = args.get(i + 1).and_then(|v| v.parse().ok()).unwrap_or(3);
                i += 1;
            }
            "--refined" => options.patch = PatchShape::Refined,
            "--triangulation" => options.patch = PatchShape::Triangulation,
            "--out" => {
                out_path = args.get(i + 1).cloned();
                i += 1;
            }
            other => common::unknown_option(other),
        }
        i += 1;
    }
    let mesh = common::read_mesh(&args[0]);
    let mut times = Vec::new();
    let mut result = None;
    for _ in 0..runs.max(1) {
        let t = Instant::now();
        let r = fill_holes(&mesh, &options).expect("fill_holes");
        times.push(t.elapsed().as_secs_f64());
        result = Some(r);
    }
    times.sort_by(f64::total_cmp);
    let (filled, rep) = result.unwrap();
    let a = analyze(&filled).unwrap();
    // folded faces: per connected patch, faces whose normal points against the patch's area-weighted mean normal
    let n0 = mesh.n_faces();
    let patch = &filled.faces[n0..];
    let mut parent: Vec<u32> = (0..filled.n_vertices() as u32).collect();
    fn find(p: &mut [u32], mut x: u32) -> u32 {
        while p[x as usize] != x {
            p[x as usize] = p[p[x as usize] as usize];
            x = p[x as usize];
        }
        x
    }
    for f in patch {
        for k in 0..2 {
            let (x, y) = (find(&mut parent, f[k]), find(&mut parent, f[k + 1]));
            if x != y {
                parent[x.max(y) as usize] = x.min(y);
            }
        }
    }
    let normal = |f: &[u32; 3]| {
        let p = |v: u32| filled.positions[v as usize];
        let a = p(f[0]);
        cross(sub(p(f[1]), a), sub(p(f[2]), a))
    };
    let mut mean: std::collections::HashMap<u32, [f64; 3]> = Default::default();
    for f in patch {
        let r = find(&mut parent, f[0]);
        let n = normal(f);
        let m = mean.entry(r).or_insert([0.0; 3]);
        for k in 0..3 {
            m[k] += n[k];
        }
    }
    let mut folded = 0;
    for f in patch {
        let r = find(&mut parent, f[0]);
        let m = mean[&r];
        let n = normal(f);
        let (lm, ln) = (norm(m), norm(n));
        if lm > 0.0 && ln > 0.0 && dot(m, n) / (lm * ln) < 0.0 {
            folded += 1;
        }
    }
    let si = self_intersecting_faces(&filled).len();
    println!(
        "fill_holes median {:.3} s (min {:.3}, max {:.3}, {} runs): holes found {} filled {} skipped {}; +{} faces +{} vertices; boundary edges left {}; patch faces against their patch's mean normal {}; self-intersecting faces {}",
        times[times.len() / 2],
        times[0],
        times[times.len() - 1],
        times.len(),
        rep.holes_found,
        rep.holes_filled,
        rep.holes_skipped.len(),
        rep.faces_added,
        rep.vertices_added,
        a.n_boundary_edges,
        folded,
        si
    );
    if let Some(p) = out_path {
        io::write(&filled, Path::new(&p), &Default::default()).expect("write");
    }
}
