//! The full `info` report of a surface mesh: defects, topology, quality, self-intersections.

use std::collections::BTreeMap;

use super::quality::{self, AngleStats, Summary};
use super::validate::{self, Analysis};
use crate::mesh::weld::{remap_faces, weld_exact};
use crate::mesh::{EdgeTable, SurfaceMesh};

/// Options of [`info`].
#[derive(Debug, Clone, PartialEq)]
pub struct InfoOptions {
    /// Weld exactly coincident vertices first (default true): counts are then of the welded mesh.
    pub weld: bool,
    /// Look for self-intersections (default true; the most expensive part).
    pub self_intersections: bool,
    /// Bins of the angle histogram over 0–180° (default 18, i.e. 10° each).
    pub histogram_bins: usize,
}

impl Default for InfoOptions {
    fn default() -> Self {
        InfoOptions {
            weld: true,
            self_intersections: true,
            histogram_bins: 18,
        }
    }
}

/// What [`info`] reports.
#[derive(Debug, Clone)]
pub struct InfoReport {
    pub analysis: Analysis,
    pub angles: AngleStats,
    /// Triangle radius ratio `2r/R`.
    pub radius_ratio: Summary,
    pub edge_length: Summary,
    /// Faces that intersect a non-adjacent face, ascending; `None` when not computed.
    pub self_intersecting_faces: Option<Vec<u32>>,
    /// Face count per marker id.
    pub marker_counts: BTreeMap<i32, usize>,
    /// Vertices before welding.
    pub n_vertices_before_weld: usize,
}

/// Compute the full report of `mesh`.
///
/// # Errors
/// [`crate::Error::IndexOutOfRange`] / [`crate::Error::InvalidMesh`] for inconsistent arrays.
pub fn info(mesh: &SurfaceMesh, options: &InfoOptions) -> crate::Result<InfoReport> {
    mesh.check_indices()?;
    let welded;
    let m = if options.weld {
        let (positions, map) = weld_exact(&mesh.positions);
        let mut faces = mesh.faces.clone();
        remap_faces(&mut faces, &map);
        welded = SurfaceMesh {
            positions,
            faces,
            markers: mesh.markers.clone(),
            marker_table: mesh.marker_table.clone(),
        };
        &welded
    } else {
        mesh
    };
    let edges = EdgeTable::of(m);
    let (analysis, self_intersecting_faces) = rayon::join(
        || validate::analyze_with_edges(m, &edges),
        || {
            options
                .self_intersections
                .then(|| super::intersection::self_intersecting_faces(m))
        },
    );
    let analysis = analysis?;
    let angles = quality::angle_stats(&quality::face_angles(m), options.histogram_bins);
    let radius_ratio = quality::summarize(&quality::face_radius_ratios(m));
    let edge_length = quality::summarize(&quality::edge_lengths(m, &edges));
    let mut marker_counts = BTreeMap::new();
    for &k in &m.markers {
        *marker_counts.entry(k).or_insert(0) += 1;
    }
    Ok(InfoReport {
        analysis,
        angles,
        radius_ratio,
        edge_length,
        self_intersecting_faces,
        marker_counts,
        n_vertices_before_weld: mesh.n_vertices(),
    })
}
