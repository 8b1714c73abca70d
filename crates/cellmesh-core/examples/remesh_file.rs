//! Remesh a surface file:
//! `cargo run --release -p cellmesh-core --example remesh_file -- IN OUT [--target L]
//! [--tolerance T] [--adaptive] [--iterations N] [--feature-angle A]`.
//!
//! Inconsistently oriented inputs are oriented first (`algo::repair::orient`). Prints the report
//! and the time.

mod common;

use std::path::Path;
use std::time::Instant;

use cellmesh_core::algo::remeshing::{remesh, RemeshOptions};
use cellmesh_core::algo::repair::{orient, OrientOptions};
use cellmesh_core::io;

fn main() {
    let args = common::args(2, "usage: remesh_file IN OUT [--target L] [--tolerance T] [--adaptive] [--iterations N] [--feature-angle A]");
    let mut options = RemeshOptions::default();
    let mut i = 2;
    while i < args.len() {
        let value = || -> f64 { common::number_after(&args, i) };
        match args[i].as_str() {
            "--target" => {
                options.target_edge_length = Some(value());
                i += 1;
            }
            "--tolerance" => {
                options.tolerance = Some(value());
                i += 1;
            }
            "--iterations" => {
                options.iterations = Some(value() as usize);
                i += 1;
            }
            "--feature-angle" => {
                options.feature_angle = Some(value());
                i += 1;
            }
            "--repair" => {
                options.repair_rounds = value() as usize;
                i += 1;
            }
            "--smoothing" => {
                options.smoothing_iterations = value() as usize;
                i += 1;
            }
            "--adaptive" => options.adaptive = true,
            other => common::unknown_option(other),
        }
        i += 1;
    }
    let t = Instant::now();
    let mesh = common::read_mesh(&args[0]);
    let (mesh, orient_report) = orient(&mesh, &OrientOptions::default()).expect("orient");
    let t_read = t.elapsed().as_secs_f64();
    let t = Instant::now();
    let (out, report) = match remesh(&mesh, &options) {
        Ok(r) => r,
        Err(e) => {
            eprintln!("{e}");
            std::process::exit(1);
        }
    };
    let t_remesh = t.elapsed().as_secs_f64();
    io::write(&out, Path::new(&args[1]), &Default::default()).expect("write");
    println!(
        "{}: {} → {} faces; oriented {} faces; read {:.2} s, remesh {:.2} s",
        args[0],
        mesh.n_faces(),
        out.n_faces(),
        orient_report.faces_flipped,
        t_read,
        t_remesh
    );
    println!("{report:#?}");
}
