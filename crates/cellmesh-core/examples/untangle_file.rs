//! Remove self-intersections from a mesh file and write the result:
//! `cargo run --release -p cellmesh-core --example untangle_file -- IN OUT [--threads N] [--largest]`.
//!
//! The input is prepared with existing code first (the repair pipeline is separate): exact
//! welding, faces repeating a vertex id and duplicate faces dropped, faces on non-manifold
//! edges dropped (`--largest` also keeps only the largest component), orientation, hole
//! filling; or, with `--repair`, the repair pipeline (`algo::repair::repair`) without its
//! last step. `--tol X` sets the contact tolerance, `--meshlab` MeshLab's rules, `--rounds N`
//! the number of rounds. Figures and timings are printed, not checked.

use std::collections::HashSet;
use std::path::Path;
use std::time::Instant;

use cellmesh_core::algo::holes::{fill_holes, FillHolesOptions, FillMarker};
use cellmesh_core::algo::intersection::self_intersecting_pairs;
use cellmesh_core::algo::intersection_removal::{
    remove_self_intersections, IntersectionRemovalOptions,
};
use cellmesh_core::algo::repair::{orient, OrientOptions};
use cellmesh_core::algo::validate::{analyze, Analysis};
use cellmesh_core::io::{self, WriteOptions};
use cellmesh_core::mesh::weld::{remap_faces, weld_exact};
use cellmesh_core::mesh::EdgeTable;
use cellmesh_core::SurfaceMesh;

fn keep_faces(mesh: &SurfaceMesh, keep: &[bool]) -> SurfaceMesh {
    let mut out = mesh.clone();
    out.faces = mesh
        .faces
        .iter()
        .zip(keep)
        .filter(|(_, &k)| k)
        .map(|(f, _)| *f)
        .collect();
    out.markers = mesh
        .markers
        .iter()
        .zip(keep)
        .filter(|(_, &k)| k)
        .map(|(m, _)| *m)
        .collect();
    out
}

fn summary(name: &str, a: &Analysis) {
    println!(
        "{name}: V={} F={} components={} boundary_edges={} nonmanifold_edges={} nonmanifold_vertices={} betti={:?} volume={:?}",
        a.n_vertices - a.n_unreferenced_vertices,
        a.n_faces,
        a.n_components,
        a.n_boundary_edges,
        a.n_nonmanifold_edges,
        a.n_nonmanifold_vertices,
        a.betti,
        a.volume()
    );
}

fn prepare(mut mesh: SurfaceMesh, largest: bool) -> SurfaceMesh {
    let (positions, map) = weld_exact(&mesh.positions);
    mesh.positions = positions;
    remap_faces(&mut mesh.faces, &map);
    let mut seen = HashSet::new();
    let keep: Vec<bool> = mesh
        .faces
        .iter()
        .map(|f| {
            let mut s = *f;
            s.sort_unstable();
            s[0] != s[1] && s[1] != s[2] && seen.insert(s)
        })
        .collect();
    mesh = keep_faces(&mesh, &keep);
    loop {
        let edges = EdgeTable::of(&mesh);
        let mut keep = vec![true; mesh.n_faces()];
        let mut any = false;
        for e in 0..edges.n_edges() {
            if edges.valence(e) > 2 {
                for &f in edges.faces_of(e) {
                    keep[f as usize] = false;
                    any = true;
                }
            }
        }
        if !any {
            break;
        }
        mesh = keep_faces(&mesh, &keep);
    }
    if largest {
        let a = analyze(&mesh).unwrap();
        let mut count = vec![0usize; a.n_components];
        for &c in &a.face_component {
            count[c as usize] += 1;
        }
        let best = (0..a.n_components)
            .max_by_key(|&c| (count[c], std::cmp::Reverse(c)))
            .unwrap_or(0) as u32;
        let keep: Vec<bool> = a.face_component.iter().map(|&c| c == best).collect();
        mesh = keep_faces(&mesh, &keep);
    }
    let (mut mesh, _) = orient(&mesh, &OrientOptions::default()).unwrap();
    let a = analyze(&mesh).unwrap();
    if a.n_boundary_edges > 0 {
        let options = FillHolesOptions {
            marker: FillMarker::FromNeighbours,
            ..Default::default()
        };
        mesh = fill_holes(&mesh, &options).unwrap().0;
    }
    mesh
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if args.len() < 3 {
        eprintln!("usage: untangle_file IN OUT [--threads N] [--largest] [--repair] [--prepared PATH] [--tol X] [--meshlab] [--rounds N]");
        std::process::exit(2);
    }
    let threads = args
        .iter()
        .position(|a| a == "--threads")
        .and_then(|i| args.get(i + 1))
        .and_then(|s| s.parse().ok())
        .unwrap_or(2);
    let largest = args.iter().any(|a| a == "--largest");
    let prepared_path = args
        .iter()
        .position(|a| a == "--prepared")
        .and_then(|i| args.get(i + 1));
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    pool.install(|| {
        let raw = io::read(Path::new(&args[1])).unwrap();
        let t = Instant::now();
        let mesh = if args.iter().any(|a| a == "--repair") {
            // The repair pipeline without its last step (this one).
            let options = cellmesh_core::algo::repair::RepairOptions {
                remove_self_intersections: false,
                ..Default::default()
            };
            cellmesh_core::algo::repair::repair(&raw, &options)
                .unwrap()
                .0
        } else {
            prepare(raw, largest)
        };
        println!("prepared in {:.3} s", t.elapsed().as_secs_f64());
        if let Some(p) = prepared_path {
            io::write(&mesh, Path::new(p), &WriteOptions::default()).unwrap();
        }
        let before = analyze(&mesh).unwrap();
        summary("before", &before);
        let t = Instant::now();
        let mut options = IntersectionRemovalOptions::default();
        if let Some(r) = args
            .iter()
            .position(|a| a == "--rounds")
            .and_then(|i| args.get(i + 1))
        {
            options.max_rounds = r.parse().unwrap();
        }
        if let Some(t) = args
            .iter()
            .position(|a| a == "--tol")
            .and_then(|i| args.get(i + 1))
        {
            options.contact_tolerance = t.parse().unwrap();
        }
        if args.iter().any(|a| a == "--meshlab") {
            options.detection = cellmesh_core::algo::intersection_removal::Detection::MeshLab;
        }
        let result = remove_self_intersections(&mesh, &options);
        let secs = t.elapsed().as_secs_f64();
        let (out, report) = match result {
            Ok(r) => r,
            Err(e) => {
                println!("error: {e}");
                std::process::exit(1);
            }
        };
        println!("remove_self_intersections: {secs:.3} s, {threads} threads");
        println!("{report:#?}");
        let after = analyze(&out).unwrap();
        summary("after", &after);
        println!(
            "meshlab pairs after: {}, closed oriented manifold: {}",
            self_intersecting_pairs(&out).len(),
            after.is_closed_oriented_manifold()
        );
        if let (Some(v0), Some(v1)) = (before.volume(), after.volume()) {
            println!("volume change: {:+.4} %", 100.0 * (v1 - v0) / v0);
        }
        io::write(&out, Path::new(&args[2]), &WriteOptions::default()).unwrap();
    });
}
