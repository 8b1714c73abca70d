//! Regression hashes of the smoothing, flip and decimation outputs (positions bit for bit,
//! faces, markers, report) on a jittered torus (with and without markers) and six meshes of
//! ../shared/data (skipped when absent), for checking that a change keeps results identical:
//! `cargo run --release -p cellmesh-core --example smooth_check [threads] > hashes.txt`, then
//! diff against the hashes of the previous build (and of another thread count).
use std::collections::hash_map::DefaultHasher;
use std::hash::{Hash, Hasher};
use std::path::Path;

use cellmesh_core::algo::smoothing::*;
use cellmesh_core::mesh::SurfaceMesh;
use cellmesh_core::{io, shapes};

fn h(m: &SurfaceMesh, r: &str) -> u64 {
    let mut s = DefaultHasher::new();
    for p in &m.positions {
        for c in p {
            c.to_bits().hash(&mut s);
        }
    }
    m.faces.hash(&mut s);
    m.markers.hash(&mut s);
    r.hash(&mut s);
    s.finish()
}

fn main() {
    let threads: usize = std::env::args()
        .nth(1)
        .and_then(|a| a.parse().ok())
        .unwrap_or(2);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    let mut meshes: Vec<(String, SurfaceMesh)> = Vec::new();
    let mut t = shapes::torus(2.0, 0.6, 300, 150);
    let mut state = 12345u64;
    for p in &mut t.positions {
        for c in p.iter_mut() {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            *c += 0.01 * ((state >> 11) as f64 / (1u64 << 53) as f64 - 0.5);
        }
    }
    // some markers: a band
    let mut tm = t.clone();
    for (f, face) in tm.faces.iter().enumerate() {
        let z = tm.positions[face[0] as usize][0];
        tm.markers[f] = if z > 0.5 { 2 } else { 1 };
    }
    let _ = face_dummy(&tm);
    meshes.push(("torus".into(), t));
    meshes.push(("torus_markers".into(), tm));
    for f in [
        "gamer-derived/2jho_molsurf.off",
        "rangamani_spatial_mito_model/mito5_IMM_OMM.obj",
        "mcellteam_mcell_tests/rat_nmj.obj",
        "common-3d-test-models/stanford-bunny.obj",
        "mcellteam_mesh_tools/psm_voxel_isosurface.obj",
        "mcellteam_gamer-v1/1CID_molecular_surface.off",
    ] {
        let p = Path::new("/work/shared/data").join(f);
        match io::read(&p) {
            Ok(m) => meshes.push((f.into(), m)),
            Err(e) => eprintln!("{f}: {e}"),
        }
    }
    pool.install(|| {
        for (name, m) in &meshes {
            let opts: Vec<(&str, SmoothOptions)> = vec![
                ("default", SmoothOptions::default()),
                (
                    "noflips",
                    SmoothOptions {
                        flips: false,
                        ..Default::default()
                    },
                ),
                (
                    "nolst",
                    SmoothOptions {
                        lst_damping: false,
                        ..Default::default()
                    },
                ),
                (
                    "feature45_noflip",
                    SmoothOptions {
                        feature_angle_deg: Some(45.0),
                        flips: false,
                        ..Default::default()
                    },
                ),
                (
                    "fixed_rings3",
                    SmoothOptions {
                        boundary: BoundaryMode::Fixed,
                        rings: 3,
                        iterations: 6,
                        ..Default::default()
                    },
                ),
                (
                    "novol_noguard",
                    SmoothOptions {
                        preserve_volume: false,
                        guard_min_angle: false,
                        ..Default::default()
                    },
                ),
                (
                    "rings1",
                    SmoothOptions {
                        rings: 1,
                        ..Default::default()
                    },
                ),
            ];
            for (oname, o) in opts {
                let r = smooth(m, &o);
                let hv = match &r {
                    Ok((out, rep)) => h(out, &format!("{rep:?}")),
                    Err(e) => h(m, &format!("{e:?}")),
                };
                let flips = r.as_ref().map(|x| x.1.flips).unwrap_or(0);
                println!("{name} smooth {oname}: {hv:016x} flips {flips}");
            }
            let r = smooth_normals(
                m,
                &NormalSmoothOptions {
                    iterations: 2,
                    ..Default::default()
                },
            );
            let hv = match &r {
                Ok((out, rep)) => h(out, &format!("{rep:?}")),
                Err(e) => h(m, &format!("{e:?}")),
            };
            println!("{name} smooth_normals: {hv:016x}");
            let mut mm = m.clone();
            let verts: Vec<u32> = (0..m.n_vertices() as u32).step_by(7).collect();
            let rep = smooth_vertices_in_place(&mut mm, &verts, &SmoothOptions::default());
            println!("{name} in_place: {:016x}", h(&mm, &format!("{rep:?}")));
            let r = cellmesh_core::algo::flips::flip_edges(m, &Default::default());
            let hv = match &r {
                Ok((out, rep)) => h(out, &format!("{rep:?}")),
                Err(e) => h(m, &format!("{e:?}")),
            };
            println!("{name} flip_edges: {hv:016x}");
            let r = cellmesh_core::algo::decimation::decimate(m, &Default::default());
            let hv = match &r {
                Ok((out, rep)) => h(out, &format!("{rep:?}")),
                Err(e) => h(m, &format!("{e:?}")),
            };
            println!("{name} decimate: {hv:016x}");
            let mut shrunk = m.clone();
            for p in &mut shrunk.positions {
                *p = [p[0] * 0.99, p[1] * 0.99, p[2] * 0.99];
            }
            let r = restore_volumes(&mut shrunk, m);
            println!("{name} restore: {:016x}", h(&shrunk, &format!("{r:?}")));
        }
    });
}

fn face_dummy(_m: &SurfaceMesh) {}
