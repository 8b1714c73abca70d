//! Repair a mesh file and print the report.
//!
//! `cargo run --release -p cellmesh-core --example repair_file -- IN OUT [--keep-self-intersections]
//! [--no-fill] [--drop-sheets] [--refined-patches] [--weld TOL] [--min-area FRACTION]`
//!
//! Prints the repair report, the number of self-intersecting faces (MeshLab's rules) before and
//! after, the sampled distances between input and output surfaces, and the time the repair
//! took.

mod common;

use std::path::Path;
use std::time::Instant;

use cellmesh_core::algo::distance::{bounding_box_diagonal, surface_distance};
use cellmesh_core::algo::holes::PatchShape;
use cellmesh_core::algo::intersection::self_intersecting_faces;
use cellmesh_core::algo::repair::{repair, OpenSheets, RepairOptions, TopologySummary};
use cellmesh_core::io;

fn summary(label: &str, s: &TopologySummary, self_intersecting: usize) {
    println!(
        "{label}: V={} F={} components={} boundary_edges={} nonmanifold_edges={} nonmanifold_vertices={} \
         degenerate={} duplicates={} inconsistent_edges={} orientable={} euler={} betti={} \
         closed_oriented_manifold={} volume={} self_intersecting_faces={}",
        s.n_vertices,
        s.n_faces,
        s.n_components,
        s.n_boundary_edges,
        s.n_nonmanifold_edges,
        s.n_nonmanifold_vertices,
        s.n_degenerate_faces,
        s.n_duplicate_faces,
        s.n_inconsistently_oriented_edges,
        s.is_orientable,
        s.euler_characteristic,
        s.betti.map_or("undefined".to_string(), |b| format!("{b:?}")),
        s.is_closed_oriented_manifold,
        s.volume.map_or("none".to_string(), |v| format!("{v:.6e}")),
        self_intersecting,
    );
}

fn main() {
    let args = common::args(2, "usage: repair_file IN OUT [--keep-self-intersections] [--no-fill] [--drop-sheets] [--refined-patches] [--weld TOL] [--min-area FRACTION]");
    let mut options = RepairOptions::default();
    let mut i = 2;
    while i < args.len() {
        match args[i].as_str() {
            "--keep-self-intersections" => options.remove_self_intersections = false,
            "--no-fill" => options.fill_holes = false,
            "--drop-sheets" => options.open_sheets = OpenSheets::Drop,
            "--refined-patches" => options.holes.patch = PatchShape::Refined,
            "--triangulated-patches" => options.holes.patch = PatchShape::Triangulation,
            "--weld" | "--min-area" => {
                let v = common::number_after(&args, i);
                if args[i] == "--weld" {
                    options.weld_tolerance = v;
                } else {
                    options.min_component_area = v;
                }
                i += 1;
            }
            other => common::unknown_option(other),
        }
        i += 1;
    }
    let mesh = common::read_mesh(&args[0]);
    let si_before = self_intersecting_faces(&mesh).len();
    let start = Instant::now();
    let result = repair(&mesh, &options);
    let seconds = start.elapsed().as_secs_f64();
    let (out, report) = match result {
        Ok(r) => r,
        Err(e) => {
            println!("error: {e}");
            println!("time: {seconds:.3} s");
            std::process::exit(1);
        }
    };
    let si_after = self_intersecting_faces(&out).len();
    summary("before", &report.before, si_before);
    summary("after", &report.after, si_after);
    println!("weld_distance: {:.6e}", report.weld_distance);
    println!("vertices_welded: {}", report.vertices_welded);
    println!(
        "nonfinite_faces_removed: {}",
        report.nonfinite_faces_removed
    );
    println!(
        "repeated_vertex_faces_removed: {}",
        report.repeated_vertex_faces_removed
    );
    println!("flat_faces_removed: {}", report.flat_faces_removed);
    println!(
        "t_junctions_stitched: {} (faces split: {})",
        report.t_junctions_stitched, report.faces_split
    );
    println!(
        "duplicate_faces_removed: {}",
        report.duplicate_faces_removed
    );
    println!(
        "internal_wall_pairs_removed: {}",
        report.internal_wall_pairs_removed
    );
    println!(
        "nonmanifold_edges_split: {}",
        report.nonmanifold_edges_split
    );
    println!(
        "nonmanifold_vertices_split: {}",
        report.nonmanifold_vertices_split
    );
    println!("nonmanifold_edges_cut: {}", report.nonmanifold_edges_cut);
    println!("faces_flipped: {}", report.faces_flipped);
    println!(
        "faces_flipped_after_intersection_removal: {}",
        report.faces_flipped_after_intersection_removal
    );
    println!(
        "components_dropped: {} (area {:.6e})",
        report.components_dropped, report.area_dropped
    );
    match &report.holes {
        Some(h) => {
            println!(
                "holes: found {} filled {} skipped {} (faces added {}, vertices added {})",
                h.holes_found,
                h.holes_filled,
                h.holes_skipped.len(),
                h.faces_added,
                h.vertices_added
            );
            for s in &h.holes_skipped {
                println!(
                    "  skipped hole: {} edges, diameter {:.4e}: {:?}",
                    s.n_edges, s.diameter, s.reason
                );
            }
        }
        None => println!("holes: not filled"),
    }
    println!(
        "planar_holes_filled_flat: {}",
        report.planar_holes_filled_flat
    );
    println!("open_sheets: {}", report.open_sheets.len());
    for s in &report.open_sheets {
        println!(
            "  sheet: {} faces, area {:.4e}, {} boundary edges, thickness {:.3} edge lengths, sphericity {:.3e}, dropped {}",
            s.n_faces, s.area, s.n_boundary_edges, s.thickness, s.sphericity, s.dropped
        );
    }
    match &report.self_intersections {
        Some(r) => println!("self_intersections: {r:?}"),
        None => println!("self_intersections: not removed"),
    }
    if let Ok(d) = surface_distance(&mesh, &out) {
        let diagonal = bounding_box_diagonal(&mesh);
        println!(
            "distance (of the input's bounding-box diagonal {diagonal:.4e}): input->output max {:.3e} mean {:.3e}; output->input max {:.3e} mean {:.3e}",
            d.a_to_b.max / diagonal,
            d.a_to_b.mean / diagonal,
            d.b_to_a.max / diagonal,
            d.b_to_a.mean / diagonal
        );
    }
    println!("time: {seconds:.3} s");
    if let Err(e) = io::write(&out, Path::new(&args[1]), &Default::default()) {
        eprintln!("{e}");
        std::process::exit(1);
    }
}
