//! Bounding-volume hierarchy over axis-aligned boxes (to be implemented).
