//! Wavefront OBJ, geometry only.
//!
//! # Conventions
//! - `v x y z [w | r g b]`: the first three numbers are the position.
//! - `f` takes `i`, `i/t`, `i//n` and `i/t/n`; only the vertex index `i` is used. Indices start
//!   at 1; negative ones count back from the last vertex defined so far (`-1` is the latest).
//!   Faces with more than three vertices are triangulated in the plane of the polygon (the plane
//!   normal to its Newell normal, through its centroid): when the fan `(v0, vk, vk+1)` is a
//!   triangulation of the projected polygon (every fan triangle counter-clockwise, the angles at
//!   `v0` summing to less than a full turn, the polygon simple: e.g. every convex polygon) the fan
//!   is kept; otherwise a concave simple polygon is cut by ear clipping (best-shaped ear first,
//!   see `algo/holes.rs`), so its triangles cover it without overlapping. Polygons whose
//!   projection is not simple (self-crossing, repeated corners) keep the fan. Either way a
//!   polygon of `k` corners gives `k − 2` consecutive faces with the polygon's marker, in the
//!   polygon's place in the face order. Corners may refer to vertices defined later in the file:
//!   polygons are triangulated once all vertices are read.
//! - A line ending in `\` continues on the next one. `#` starts a comment at the start of a
//!   line or after a blank. `vt`, `vn`, `s`, `mtllib`, `l`, `p` and every other statement are
//!   ignored.
//! - Markers: the current group name is set by `o NAME`, `g NAME …` (several names are joined
//!   by one space) or `usemtl NAME`, whichever came last. Names become ids as described in
//!   `io/groups.rs`: `# cellmesh-marker <id> <name>` comments fix a name's id, `marker_<int>`
//!   means that integer, other names get 1, 2, 3 … in order of first use, and faces outside any
//!   named group get 0. `# cellmesh-marker-color <id> <r> <g> <b> <a>` gives an entry its
//!   colour (RGBA in 0..1).
//! - The writer emits the marker comments, the vertices, then the faces in mesh order with a
//!   `g NAME` line wherever the marker changes (`NAME` from the table, else `marker_<id>`), so
//!   faces, their order, markers and the table all round-trip.

use std::borrow::Cow;
use std::io::Write;
use std::path::Path;

use super::groups::{self, Groups};
use super::text::{self, Chunked, Lines, Tokens};
use crate::algo::holes;
use crate::error::{Error, Location, Result};
use crate::mesh::SurfaceMesh;

fn show(tok: &[u8]) -> String {
    let s = String::from_utf8_lossy(tok);
    if s.chars().count() > 40 {
        format!("{}…", s.chars().take(40).collect::<String>())
    } else {
        s.into_owned()
    }
}

/// The vertex part of a face corner `i[/t[/n]]`, as written.
#[inline]
fn corner_index(tok: &[u8]) -> Option<i64> {
    let end = tok.iter().position(|&b| b == b'/').unwrap_or(tok.len());
    text::parse_i64(&tok[..end])
}

/// `line` up to a comment: a `#` at its start or after a blank.
fn strip_comment(line: &[u8]) -> &[u8] {
    let mut prev_blank = true;
    for (i, &b) in line.iter().enumerate() {
        if b == b'#' && prev_blank {
            return &line[..i];
        }
        prev_blank = text::is_blank(b);
    }
    line
}

/// True when the line ends in a continuation backslash.
fn continues(line: &[u8]) -> bool {
    text::trim(line).last() == Some(&b'\\')
}

/// The line without its continuation backslash.
fn without_backslash(line: &[u8]) -> &[u8] {
    let t = text::trim(line);
    &t[..t.len().saturating_sub(1)]
}

/// Parse an OBJ file held in memory.
///
/// # Errors
/// [`Error::Parse`] naming the line of the first problem: a coordinate that is not a number, a
/// face with fewer than three vertices, or an index that names no vertex.
pub fn read(bytes: &[u8], path: &Path) -> Result<SurfaceMesh> {
    let err = |line: usize, msg: String| Error::parse(path, Location::Line(line), msg);
    let mut positions: Vec<[f64; 3]> = Vec::new();
    let mut faces: Vec<[u32; 3]> = Vec::new();
    let mut handles: Vec<u32> = Vec::new();
    let mut groups = Groups::default();
    let mut colors = Vec::new();
    let mut current: u32 = 0;
    let mut current_used = false;
    let mut n_face_statements: usize = 0;
    // Largest index that pointed past the vertices defined so far: (0-based index, as written,
    // face number, line). OBJ allows using a vertex defined later, so it is checked at the end.
    let mut forward: Option<(u64, i64, usize, usize)> = None;
    let mut polygon: Vec<u32> = Vec::new();
    // polygons with more than three corners: (index of their first face, corners)
    let mut polygons: Vec<(usize, Vec<u32>)> = Vec::new();

    let mut lines = Lines::new(bytes);
    while let Some((line_no, raw)) = lines.next() {
        let line: Cow<[u8]> = if continues(raw) {
            let mut joined = without_backslash(raw).to_vec();
            loop {
                joined.push(b' ');
                match lines.next() {
                    Some((_, next)) if continues(next) => {
                        joined.extend_from_slice(without_backslash(next))
                    }
                    Some((_, next)) => {
                        joined.extend_from_slice(next);
                        break;
                    }
                    None => break,
                }
            }
            Cow::Owned(joined)
        } else {
            Cow::Borrowed(raw)
        };
        let line: &[u8] = &line;
        let mut tokens = Tokens::new(line);
        let Some(keyword) = tokens.next() else {
            continue;
        };
        match keyword {
            b"v" => {
                let mut p = [0.0; 3];
                for (k, slot) in p.iter_mut().enumerate() {
                    let tok = match tokens.next() {
                        Some(t) if !t.starts_with(b"#") => t,
                        _ => {
                            return Err(err(
                                line_no,
                                format!(
                                    "vertex {} has {k} coordinates; 'v' needs x y z",
                                    positions.len() + 1
                                ),
                            ))
                        }
                    };
                    *slot = text::parse_f64(tok).ok_or_else(|| {
                        err(
                            line_no,
                            format!(
                                "vertex {}: coordinate '{}' is not a number",
                                positions.len() + 1,
                                show(tok)
                            ),
                        )
                    })?;
                }
                positions.push(p);
            }
            b"f" => {
                let fi = n_face_statements;
                n_face_statements += 1;
                let nv = positions.len();
                polygon.clear();
                for tok in tokens {
                    if tok.starts_with(b"#") {
                        break;
                    }
                    let i = corner_index(tok).ok_or_else(|| {
                        err(
                            line_no,
                            format!(
                                "face {fi}: '{}' is not a vertex reference (i, i/t, i//n or i/t/n)",
                                show(tok)
                            ),
                        )
                    })?;
                    let index = if i > 0 {
                        let index = (i - 1) as u64;
                        if index > u32::MAX as u64 {
                            return Err(err(
                                line_no,
                                format!(
                                    "face {fi} refers to vertex {i} but the file has {nv} vertices"
                                ),
                            ));
                        }
                        if index >= nv as u64 && forward.map_or(true, |(f, ..)| index > f) {
                            forward = Some((index, i, fi, line_no));
                        }
                        index as u32
                    } else if i < 0 {
                        let back = i.unsigned_abs();
                        if back > nv as u64 {
                            return Err(err(
                                line_no,
                                format!(
                                    "face {fi} refers to vertex {i}, which counts back past the \
                                     first vertex: only {nv} vertices are defined before this line"
                                ),
                            ));
                        }
                        (nv as u64 - back) as u32
                    } else {
                        return Err(err(
                            line_no,
                            format!(
                                "face {fi} refers to vertex 0; OBJ indices start at 1 \
                                 (negative ones count back from the last vertex)"
                            ),
                        ));
                    };
                    polygon.push(index);
                }
                if polygon.len() < 3 {
                    return Err(err(
                        line_no,
                        format!(
                            "face {fi} has {} vertices; a face needs at least 3",
                            polygon.len()
                        ),
                    ));
                }
                if !current_used {
                    groups.mark_used(current);
                    current_used = true;
                }
                if polygon.len() > 3 {
                    polygons.push((faces.len(), polygon.clone()));
                }
                for k in 1..polygon.len() - 1 {
                    faces.push([polygon[0], polygon[k], polygon[k + 1]]);
                    handles.push(current);
                }
            }
            b"o" | b"g" | b"usemtl" => {
                let name = text::normalize_words(strip_comment(tokens.rest()));
                current = groups.intern(&name);
                current_used = false;
            }
            _ if keyword[0] == b'#' => {
                let p = line.iter().position(|&b| b == b'#').unwrap_or(0);
                if let Some((id, name)) = text::parse_marker_comment(&line[p + 1..]) {
                    groups.add_explicit(id, name);
                } else if let Some(c) = text::parse_marker_color_comment(&line[p + 1..]) {
                    colors.push(c);
                }
            }
            _ => {}
        }
    }

    if let Some((index, written, fi, line_no)) = forward {
        if index >= positions.len() as u64 {
            return Err(err(
                line_no,
                format!(
                    "face {fi} refers to vertex {written} but the file has {} vertices \
                     (OBJ indices start at 1)",
                    positions.len()
                ),
            ));
        }
    }
    for (first, corners) in &polygons {
        if let Some(tris) = triangulate_polygon(&positions, corners) {
            faces[*first..*first + tris.len()].copy_from_slice(&tris);
        }
    }
    let (markers, mut marker_table) = groups.resolve(&handles);
    text::apply_marker_colors(&mut marker_table, &colors);
    Ok(SurfaceMesh {
        positions,
        faces,
        markers,
        marker_table,
    })
}

/// True when the fan from corner 0 triangulates the projected polygon `q`.
fn fan_is_valid(q: &[[f64; 2]]) -> bool {
    let mut turn = 0.0;
    for k in 1..q.len() - 1 {
        let o = holes::orient(q[0], q[k], q[k + 1]);
        if o.is_nan() || o <= 0.0 {
            return false;
        }
        let (u, v) = (
            [q[k][0] - q[0][0], q[k][1] - q[0][1]],
            [q[k + 1][0] - q[0][0], q[k + 1][1] - q[0][1]],
        );
        turn += (u[0] * v[1] - u[1] * v[0]).atan2(u[0] * v[0] + u[1] * v[1]);
    }
    turn < 2.0 * std::f64::consts::PI - 1e-9
}

/// The triangles of a polygon with more than three corners when they differ from the fan (see
/// the module documentation), `None` to keep the fan.
fn triangulate_polygon(positions: &[[f64; 3]], corners: &[u32]) -> Option<Vec<[u32; 3]>> {
    let p: Vec<[f64; 3]> = corners
        .iter()
        .map(|&v| positions.get(v as usize).copied())
        .collect::<Option<_>>()?;
    let q = holes::project_to_plane(&p, holes::polygon_normal(&p))?;
    if !holes::is_simple_polygon(&q) || fan_is_valid(&q) {
        return None;
    }
    let tris = holes::ear_clip(&q, |_, _| false)?;
    (tris.len() == corners.len() - 2)
        .then(|| tris.into_iter().map(|t| t.map(|i| corners[i])).collect())
}

/// Write an OBJ file: `# cellmesh-marker <id> <name>` comments for the table, `v` lines, then
/// the faces in mesh order (1-based), with `g NAME` wherever the marker changes.
///
/// # Errors
/// Whatever the writer returns.
pub fn write(mesh: &SurfaceMesh, w: &mut dyn Write) -> std::io::Result<()> {
    let mut out = Chunked::new(w);
    for (id, marker) in mesh.marker_table.iter() {
        let name = text::one_line_name(&marker.name);
        if !name.is_empty() {
            out.buf
                .extend_from_slice(format!("# cellmesh-marker {id} {name}\n").as_bytes());
            if let Some(c) = marker.color {
                out.buf.extend_from_slice(
                    format!("# {}\n", text::marker_color_comment(id, c)).as_bytes(),
                );
            }
        }
    }
    for p in &mesh.positions {
        out.buf.extend_from_slice(b"v ");
        text::push_f64_triple(&mut out.buf, *p);
        out.buf.push(b'\n');
        out.maybe_flush()?;
    }
    let mut previous = 0;
    for (i, f) in mesh.faces.iter().enumerate() {
        let m = mesh.markers.get(i).copied().unwrap_or(0);
        if m != previous {
            out.buf.extend_from_slice(b"g ");
            out.buf
                .extend_from_slice(groups::group_name(&mesh.marker_table, m).as_bytes());
            out.buf.push(b'\n');
            previous = m;
        }
        out.buf.extend_from_slice(b"f ");
        text::push_int(&mut out.buf, f[0] as i64 + 1);
        out.buf.push(b' ');
        text::push_int(&mut out.buf, f[1] as i64 + 1);
        out.buf.push(b' ');
        text::push_int(&mut out.buf, f[2] as i64 + 1);
        out.buf.push(b'\n');
        out.maybe_flush()?;
    }
    out.finish()
}
