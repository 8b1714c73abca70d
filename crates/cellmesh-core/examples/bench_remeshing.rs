//! Timing of `remesh` on analytic meshes:
//! `cargo run --release -p cellmesh-core --example bench_remeshing [SHAPE] [threads] [OUT]`
//! with SHAPE one of `icosphere` (level 8, 1.3M faces), `torus` (1M faces, the default),
//! `torus-small` (a quick check). The target length is the input's mean edge length. Optionally
//! writes the output to OUT. Timings are printed, not checked.

use std::path::Path;
use std::time::Instant;

use cellmesh_core::algo::remeshing::{remesh, RemeshOptions};
use cellmesh_core::shapes;

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let shape = args.first().map(String::as_str).unwrap_or("torus");
    let threads: usize = args.get(1).and_then(|a| a.parse().ok()).unwrap_or(2);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    pool.install(|| {
        let t = Instant::now();
        let m = match shape {
            "icosphere" => shapes::icosphere(1.0, 8),
            "torus-small" => shapes::torus(2.0, 0.7, 48, 16),
            "sphere-small" => shapes::icosphere(2.0, 4),
            "torus-mid" => shapes::torus(2.0, 0.7, 96, 32),
            "torus-250k" => shapes::torus(2.0, 0.7, 625, 200),
            _ => shapes::torus(2.0, 0.7, 1250, 400),
        };
        println!("{shape}: {} faces built in {:.2} s, {threads} threads", m.n_faces(), t.elapsed().as_secs_f64());
        let t = Instant::now();
        let target = std::env::var("TARGET").ok().and_then(|t| t.parse().ok());
        let options = RemeshOptions { target_edge_length: target, ..Default::default() };
        let (out, r) = remesh(&m, &options).unwrap();
        println!(
            "remesh → {} faces in {:.2} s: min angle {:.2}, std {:.2}, deviation {:.3e} (tolerance {:.3e}), dV {:.3}%, {} splits, {} collapses, {} flips",
            out.n_faces(),
            t.elapsed().as_secs_f64(),
            r.min_angle_after,
            r.angle_std_after,
            r.max_deviation,
            r.tolerance,
            100.0 * r.volume_change,
            r.n_splits,
            r.n_collapses,
            r.n_flips
        );
        if std::env::var("REPORT").is_ok() {
            println!("{r:#?}");
        }
        if let Some(path) = args.get(2) {
            cellmesh_core::io::write(&m, Path::new(&format!("{path}.in.off")), &Default::default()).unwrap();
            cellmesh_core::io::write(&out, Path::new(path), &Default::default()).unwrap();
        }
    });
}
