//! Timing of decimation on a 1.3M-face icosphere (halved in up to 10 passes, with and without
//! the re-conditioning after each pass) and of a full `flip_edges` on the result:
//! `cargo run --release -p cellmesh-core --example bench_decimation [threads]`.
//! Timings are printed, not checked.

use std::time::Instant;

use cellmesh_core::algo::decimation::{decimate, DecimateOptions, Target};
use cellmesh_core::algo::flips::{flip_edges, FlipOptions};
use cellmesh_core::shapes;

fn main() {
    let threads: usize = std::env::args().nth(1).and_then(|a| a.parse().ok()).unwrap_or(2);
    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
    pool.install(|| {
        let t = Instant::now();
        let m = shapes::icosphere(1.0, 8);
        println!("icosphere(8): {} faces in {:.3} s, {threads} threads", m.n_faces(), t.elapsed().as_secs_f64());
        let target = Some(Target::Faces(m.n_faces() / 2));
        let t = Instant::now();
        let options = DecimateOptions { target, iterations: 10, ..Default::default() };
        let (out, r) = decimate(&m, &options).unwrap();
        println!(
            "decimate {} → {} faces in {:.3} s ({} passes)",
            m.n_faces(),
            out.n_faces(),
            t.elapsed().as_secs_f64(),
            r.iterations
        );
        let t = Instant::now();
        let options = DecimateOptions { target, iterations: 10, smooth_after: false, ..Default::default() };
        let (_, r) = decimate(&m, &options).unwrap();
        println!("without re-conditioning: {:.3} s ({} passes)", t.elapsed().as_secs_f64(), r.iterations);
        let t = Instant::now();
        let (_, fr) = flip_edges(&out, &FlipOptions::default()).unwrap();
        println!("flip_edges: {} flips in {} sweeps, {:.3} s", fr.flips, fr.sweeps, t.elapsed().as_secs_f64());
    });
}
