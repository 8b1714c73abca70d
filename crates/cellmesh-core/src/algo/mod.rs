//! Geometric and topological algorithms.

pub mod bvh;
pub mod coplanar;
pub mod curvature;
pub mod decimation;
pub mod distance;
pub mod flips;
pub mod holes;
pub mod intersection;
pub mod intersection_removal;
pub mod lst;
pub mod marking;
pub mod quality;
pub mod refinement;
pub mod remeshing;
pub mod repair;
pub mod report;
pub mod smoothing;
pub mod tetopt;
pub mod timing;
pub mod validate;
