//! Throughput of curvature estimation on a jittered 1M-vertex torus:
//! `cargo run --release -p cellmesh-core --example bench_curvature [threads] [repeats]`.
//!
//! Prints wall-clock seconds and the process CPU seconds (user + system, from /proc/self/stat)
//! of each run, and the load average, since the machine is shared: on a loaded machine the wall
//! time exceeds CPU time / threads.

use std::time::Instant;

use cellmesh_core::algo::curvature::{curvature, CurvatureMethod, CurvatureOptions};
use cellmesh_core::shapes;

/// User + system CPU seconds of this process (Linux; 0 elsewhere).
fn cpu_seconds() -> f64 {
    let Ok(stat) = std::fs::read_to_string("/proc/self/stat") else {
        return 0.0;
    };
    // fields after the parenthesised command name; utime and stime are the 14th and 15th
    let rest = stat.rsplit_once(')').map_or("", |r| r.1);
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks = |i: usize| f.get(i).and_then(|x| x.parse::<f64>().ok()).unwrap_or(0.0);
    (ticks(11) + ticks(12)) / 100.0
}

fn main() {
    let threads: usize = std::env::args()
        .nth(1)
        .and_then(|a| a.parse().ok())
        .unwrap_or(2);
    let repeats: usize = std::env::args()
        .nth(2)
        .and_then(|a| a.parse().ok())
        .unwrap_or(3);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    let mut mesh = shapes::torus(2.0, 0.6, 1000, 1000);
    let mut state = 12345u64;
    for p in &mut mesh.positions {
        for c in p.iter_mut() {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            *c += 0.0005 * ((state >> 11) as f64 / (1u64 << 53) as f64 - 0.5);
        }
    }
    println!(
        "torus: {} vertices, {} faces, {threads} threads",
        mesh.n_vertices(),
        mesh.n_faces()
    );
    pool.install(|| {
        for method in [CurvatureMethod::Mdsb, CurvatureMethod::Jets] {
            let o = CurvatureOptions { method, ..Default::default() };
            let mut times = Vec::new();
            let mut cpu = Vec::new();
            for _ in 0..repeats {
                let (t, c0) = (Instant::now(), cpu_seconds());
                let (c, _) = curvature(&mesh, &o).unwrap();
                times.push(t.elapsed().as_secs_f64());
                cpu.push(cpu_seconds() - c0);
                std::hint::black_box(c);
            }
            times.sort_by(f64::total_cmp);
            cpu.sort_by(f64::total_cmp);
            let load = std::fs::read_to_string("/proc/loadavg").unwrap_or_default();
            println!(
                "{method:?}: wall median {:.3} s (min {:.3}), CPU median {:.2} s over {repeats}; load average {}",
                times[repeats / 2],
                times[0],
                cpu[repeats / 2],
                load.split_whitespace().take(3).collect::<Vec<_>>().join(" ")
            );
        }
    });
}
