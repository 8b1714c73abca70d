//! Remeshing of large and noisy inputs: the run record (`RemeshReport::attempts`) and the retry
//! policy, on meshes built in code.

use cellmesh_core::algo::remeshing::{remesh, RemeshOptions};
use cellmesh_core::shapes;

#[test]
fn attempts_record_every_run_and_mark_the_kept_one() {
    // a coarse polyhedral sphere with a tight tolerance: the default target misses it, so the
    // run is retried with shorter targets
    let sphere = shapes::icosphere(1.0, 1);
    let options = RemeshOptions {
        tolerance: Some(0.01),
        ..Default::default()
    };
    let (out, report) = remesh(&sphere, &options).unwrap();
    let runs = &report.attempts;
    assert!(runs.len() >= 2, "expected retries, got {runs:?}");
    assert_eq!(runs.iter().filter(|a| a.kept).count(), 1);
    let kept = runs.iter().find(|a| a.kept).unwrap();
    assert_eq!(kept.target_edge_length, report.target_edge_length);
    assert_eq!(kept.max_deviation, report.max_deviation);
    assert!(kept.n_faces > 0 && kept.n_faces <= out.n_faces() + out.n_faces() / 2);
    for w in runs.windows(2) {
        assert!(w[1].target_edge_length < w[0].target_edge_length);
    }
    // the first run missed the tolerance (that is why it was retried)
    assert!(runs[0].max_deviation > options.tolerance.unwrap());
}

#[test]
fn a_given_target_makes_one_run() {
    let torus = shapes::torus(2.0, 0.7, 48, 16);
    let options = RemeshOptions {
        target_edge_length: Some(0.25),
        ..Default::default()
    };
    let (out, report) = remesh(&torus, &options).unwrap();
    assert_eq!(report.attempts.len(), 1);
    assert!(report.attempts[0].kept);
    assert_eq!(report.attempts[0].n_faces, out.n_faces());
}
