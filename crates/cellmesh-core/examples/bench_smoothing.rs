//! Throughput of the smoothers on the jittered 1M-face torus (`shapes::jittered_torus`), in
//! vertex updates per second per iteration (vertices × iterations / seconds of the whole call):
//! `cargo run --release -p cellmesh-core --example bench_smoothing [threads ...] [--repeats N]`
//! (default: 1 and 2 threads, 3 repeats; the median is printed, with the other runs).

use std::time::Instant;

use cellmesh_core::algo::lst::local_structure_tensors;
use cellmesh_core::algo::smoothing::{smooth, smooth_normals, NormalSmoothOptions, SmoothOptions};
use cellmesh_core::shapes;

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let mut repeats = 3usize;
    let mut threads: Vec<usize> = Vec::new();
    let mut i = 0;
    while i < args.len() {
        if args[i] == "--repeats" {
            repeats = args
                .get(i + 1)
                .and_then(|a| a.parse().ok())
                .unwrap_or(3)
                .max(1);
            i += 1;
        } else if let Ok(t) = args[i].parse() {
            threads.push(t);
        }
        i += 1;
    }
    if threads.is_empty() {
        threads = vec![1, 2];
    }
    let mesh = shapes::jittered_torus(2.0, 0.6, 1000, 500, 0.002, 12345);
    let nv = mesh.n_vertices() as f64;
    println!(
        "jittered torus: {} vertices, {} faces, median of {repeats}",
        mesh.n_vertices(),
        mesh.n_faces()
    );
    for &t in &threads {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(t)
            .build()
            .unwrap();
        pool.install(|| {
            let run = |name: &str, iterations: usize, f: &dyn Fn()| {
                let mut s: Vec<f64> = (0..repeats)
                    .map(|_| {
                        let start = Instant::now();
                        f();
                        start.elapsed().as_secs_f64()
                    })
                    .collect();
                let all = s.iter().map(|x| format!("{x:.2}")).collect::<Vec<_>>().join(", ");
                s.sort_by(f64::total_cmp);
                let med = s[s.len() / 2];
                println!(
                    "  {t} thread(s) {name:32} {med:7.3} s  {:6.2} M vertex updates/s per iteration  ({all} s)",
                    nv * iterations as f64 / med / 1e6
                );
            };
            run("lst (2 rings)", 1, &|| {
                let _ = local_structure_tensors(&mesh, 2);
            });
            for (name, flips, lst) in [
                ("smooth, no flips, LST", false, true),
                ("smooth, no flips, no LST", false, false),
                ("smooth, flips, LST (default)", true, true),
            ] {
                let o = SmoothOptions { flips, lst_damping: lst, ..Default::default() };
                run(name, o.iterations, &|| {
                    let _ = smooth(&mesh, &o).unwrap();
                });
            }
            run("smooth_normals (5 iterations)", 5, &|| {
                let o = NormalSmoothOptions { iterations: 5, ..Default::default() };
                let _ = smooth_normals(&mesh, &o).unwrap();
            });
        });
    }
}
