//! Isotropic and curvature-adaptive remeshing with a bounded deviation from the input.
//! (Being written; see issue 4.)
