//! The tet sliver optimizer, exposed to Python.
//!
//! One function: arrays in, the GIL released around one core call, arrays and the core report
//! (as a dict through serde) out. Options are built from the core `Default`.

use cellmesh_core::algo::tetopt::{self, TetOptOptions};
use cellmesh_core::TetMesh;
use numpy::{PyReadonlyArray1, PyReadonlyArray2};
use pyo3::prelude::*;

use crate::convert::{
    array1, array2, faces_from, markers_from, positions_from, report_dict, tets_from, MeshOut,
};
use crate::error::IntoPyResult;

/// optimize_tets(vertices, tets, regions, fixed_faces, *, min_dihedral=10, min_radius_ratio=1/3,
/// dihedral_margin=2, radius_ratio_margin=0.03, max_passes=16, steiner_points=True,
/// max_volume=None ({region: volume}), global_max_volume=None, work_budget=None)
/// -> (vertices, tets, regions, report)
///
/// Tets must be positively oriented; `fixed_faces` (with the hull faces and the faces between
/// regions) are never changed and their vertices never move. Inserted vertices are appended.
#[pyfunction]
#[pyo3(signature = (vertices, tets, regions, fixed_faces, *, min_dihedral=None, min_radius_ratio=None, dihedral_margin=None, radius_ratio_margin=None, max_passes=None, steiner_points=None, max_volume=None, global_max_volume=None, work_budget=None))]
#[allow(clippy::too_many_arguments)]
pub fn optimize_tets<'py>(
    py: Python<'py>,
    vertices: PyReadonlyArray2<'py, f64>,
    tets: PyReadonlyArray2<'py, u32>,
    regions: PyReadonlyArray1<'py, i32>,
    fixed_faces: PyReadonlyArray2<'py, u32>,
    min_dihedral: Option<f64>,
    min_radius_ratio: Option<f64>,
    dihedral_margin: Option<f64>,
    radius_ratio_margin: Option<f64>,
    max_passes: Option<usize>,
    steiner_points: Option<bool>,
    max_volume: Option<std::collections::BTreeMap<i32, f64>>,
    global_max_volume: Option<f64>,
    work_budget: Option<u64>,
) -> PyResult<MeshOut<'py>> {
    let built = (|| {
        let faces = faces_from(&fixed_faces)?;
        let mesh = TetMesh {
            positions: positions_from(&vertices)?,
            tets: tets_from(&tets)?,
            regions: markers_from(&regions),
            boundary_markers: vec![0; faces.len()],
            boundary_faces: faces,
            ..Default::default()
        };
        mesh.check_indices()?;
        Ok(mesh)
    })()
    .into_py_result(py)?;
    let d = TetOptOptions::default();
    // `..d` keeps the binding valid when the core gains an option
    #[allow(clippy::needless_update)]
    let options = TetOptOptions {
        min_dihedral_deg: min_dihedral.unwrap_or(d.min_dihedral_deg),
        min_radius_ratio: min_radius_ratio.unwrap_or(d.min_radius_ratio),
        dihedral_margin_deg: dihedral_margin.unwrap_or(d.dihedral_margin_deg),
        radius_ratio_margin: radius_ratio_margin.unwrap_or(d.radius_ratio_margin),
        max_passes: max_passes.unwrap_or(d.max_passes),
        steiner_points: steiner_points.unwrap_or(d.steiner_points),
        max_volume: max_volume
            .map(|m| m.into_iter().collect())
            .unwrap_or_default(),
        global_max_volume: global_max_volume.or(d.global_max_volume),
        work_budget: work_budget.or(d.work_budget),
        ..d
    };
    let (out, r) = py
        .detach(|| tetopt::optimize_tets(&built, &options))
        .into_py_result(py)?;
    let dict = report_dict(py, &r)?;
    Ok((
        array2(py, out.positions),
        array2(py, out.tets),
        array1(py, out.regions),
        dict,
    ))
}
