//! Small vector helpers on `[f64; 3]` shared by every algorithm.

pub type Vec3 = [f64; 3];

#[inline]
pub fn sub(a: Vec3, b: Vec3) -> Vec3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

#[inline]
pub fn add(a: Vec3, b: Vec3) -> Vec3 {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

#[inline]
pub fn scale(a: Vec3, s: f64) -> Vec3 {
    [a[0] * s, a[1] * s, a[2] * s]
}

#[inline]
pub fn dot(a: Vec3, b: Vec3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

#[inline]
pub fn cross(a: Vec3, b: Vec3) -> Vec3 {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

#[inline]
pub fn norm(a: Vec3) -> f64 {
    dot(a, a).sqrt()
}

#[inline]
pub fn dist(a: Vec3, b: Vec3) -> f64 {
    norm(sub(a, b))
}

/// Signed volume `(a − o) · ((b − o) × (c − o)) / 6` of the tetrahedron that triangle `(a, b,
/// c)` spans with the reference point `o`. Summed over a closed surface it gives the enclosed
/// volume for any `o`; taking `o` near the surface (e.g. [`crate::SurfaceMesh::bounding_box_centre`]) keeps
/// the terms small, so the sum does not lose its digits to cancellation when the coordinates
/// are far from the origin (microscopy coordinates in nanometres are often 10⁴–10⁵ from it).
#[inline]
pub fn signed_volume_about(o: Vec3, a: Vec3, b: Vec3, c: Vec3) -> f64 {
    let (a, b, c) = (sub(a, o), sub(b, o), sub(c, o));
    dot(a, cross(b, c)) / 6.0
}

/// Area of triangle `abc`.
#[inline]
pub fn triangle_area(a: Vec3, b: Vec3, c: Vec3) -> f64 {
    0.5 * norm(cross(sub(b, a), sub(c, a)))
}
