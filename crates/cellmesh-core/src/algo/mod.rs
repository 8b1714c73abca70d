//! Geometric and topological algorithms.

pub mod bvh;
pub mod intersection;
pub mod quality;
pub mod report;
pub mod validate;
