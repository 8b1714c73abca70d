//! Geometric and topological algorithms.

pub mod bvh;
pub mod decimation;
pub mod flips;
pub mod holes;
pub mod intersection;
pub mod lst;
pub mod quality;
pub mod refinement;
pub mod repair;
pub mod report;
pub mod smoothing;
pub mod validate;
