//! Default `smooth` (with flips) on the jittered 1M-face torus of `bench_smoothing`, once, for
//! profiling: `cargo run --release -p cellmesh-core --example bench_smoothing_flips [threads]
//! [iterations] [amplitude]` (default 2 threads, the default 10 iterations, jitter amplitude
//! 0.002; 0.0013 gives the jitter of `bench/bench_gamer_recipe.py`'s torus).

use std::time::Instant;

use cellmesh_core::algo::smoothing::{smooth, SmoothOptions};
use cellmesh_core::shapes;

fn main() {
    let threads: usize = std::env::args()
        .nth(1)
        .and_then(|a| a.parse().ok())
        .unwrap_or(2);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    let iterations: usize = std::env::args()
        .nth(2)
        .and_then(|a| a.parse().ok())
        .unwrap_or(SmoothOptions::default().iterations);
    let amplitude: f64 = std::env::args()
        .nth(3)
        .and_then(|a| a.parse().ok())
        .unwrap_or(0.002);
    let mesh = shapes::jittered_torus(2.0, 0.6, 1000, 500, amplitude, 12345);
    let nv = mesh.n_vertices() as f64;
    pool.install(|| {
        let t = Instant::now();
        let options = SmoothOptions {
            iterations,
            ..Default::default()
        };
        let (_, r) = smooth(&mesh, &options).unwrap();
        let s = t.elapsed().as_secs_f64();
        let it = iterations;
        println!(
            "smooth, flips, LST (default): {s:.3} s, {:.2} M vertex updates/s, {} flips",
            nv * it as f64 / s / 1e6,
            r.flips
        );
    });
}
