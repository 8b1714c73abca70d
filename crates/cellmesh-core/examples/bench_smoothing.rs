//! Throughput of the smoothers on a jittered 1M-face torus:
//! `cargo run --release -p cellmesh-core --example bench_smoothing [threads]`.

use std::time::Instant;

use cellmesh_core::algo::lst::local_structure_tensors;
use cellmesh_core::algo::smoothing::{smooth, smooth_normals, NormalSmoothOptions, SmoothOptions};
use cellmesh_core::shapes;

fn main() {
    let threads: usize = std::env::args().nth(1).and_then(|a| a.parse().ok()).unwrap_or(2);
    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
    let mut mesh = shapes::torus(2.0, 0.6, 1000, 500);
    let mut state = 12345u64;
    for p in &mut mesh.positions {
        for c in p.iter_mut() {
            state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            *c += 0.002 * ((state >> 11) as f64 / (1u64 << 53) as f64 - 0.5);
        }
    }
    let nv = mesh.n_vertices() as f64;
    println!("torus: {} vertices, {} faces, {threads} threads", mesh.n_vertices(), mesh.n_faces());
    pool.install(|| {
        let run = |name: &str, iterations: usize, f: &dyn Fn()| {
            let t = Instant::now();
            f();
            let s = t.elapsed().as_secs_f64();
            println!(
                "{name}: {s:.3} s, {:.2} M vertex updates/s",
                nv * iterations as f64 / s / 1e6
            );
        };
        run("lst (2 rings)", 1, &|| {
            let _ = local_structure_tensors(&mesh, 2);
        });
        for (name, lst) in [("smooth, no flips, LST", true), ("smooth, no flips, no LST", false)] {
            run(name, 10, &|| {
                let o = SmoothOptions { flips: false, lst_damping: lst, ..Default::default() };
                let _ = smooth(&mesh, &o).unwrap();
            });
        }
        run("smooth, flips, LST (default)", 10, &|| {
            let _ = smooth(&mesh, &SmoothOptions::default()).unwrap();
        });
        run("smooth_normals", 5, &|| {
            let o = NormalSmoothOptions { iterations: 5, ..Default::default() };
            let _ = smooth_normals(&mesh, &o).unwrap();
        });
    });
}
