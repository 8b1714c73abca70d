//! Removal of self-intersections and separation of touching components.
//! (Being written; see issue 4.)
