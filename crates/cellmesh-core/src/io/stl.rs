//! STL, ASCII and binary.
//!
//! # Conventions
//! - Detection: binary when the file is exactly `84 + 50 × count` bytes long (`count` being the
//!   little-endian `u32` at bytes 80..84), else ASCII when it starts with `solid` (after
//!   blanks), else an error. The size test comes first because many binary files also begin
//!   with "solid".
//! - Geometry is single precision, as STL defines it: ASCII coordinates are rounded to `f32`
//!   once. STL stores three vertices per facet; exactly equal vertices are welded on reading
//!   ([`weld_exact`]), so vertex ids are those of first appearance. Facet normals are ignored on
//!   reading and recomputed on writing. An ASCII facet loop with more than three vertices is
//!   triangulated as a fan.
//! - Markers, ASCII: every `solid NAME` block is a group (see `io/groups.rs`): `marker_<int>`
//!   means that id, other non-empty names get 1, 2, 3 … in order of first appearance and enter
//!   the table, unnamed solids get 0. The writer emits one `solid NAME` block per run of equal
//!   markers, `NAME` from the table or `marker_<id>`, so markers come back but named ids are
//!   renumbered in order of appearance.
//! - Markers, binary: when the 80-byte header starts with `cellmesh markers`, each facet's
//!   attribute word is its marker. The writer uses that header when every marker lies in
//!   0..=65535 and writes attribute 0 and a plain header otherwise. Binary STL has no room for
//!   the marker table.

use std::io::Write;
use std::path::Path;

use super::groups::{self, Groups};
use super::text::{self, Chunked, Scanner};
use crate::error::{Error, Location, Result};
use crate::mesh::weld::{remap_faces, weld_exact};
use crate::mesh::SurfaceMesh;

/// STL encodings.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StlEncoding {
    Ascii,
    Binary,
}

/// Header of binary files whose attribute words are markers.
const MARKER_HEADER: &[u8] = b"cellmesh markers";

fn show(tok: &[u8]) -> String {
    let s = String::from_utf8_lossy(tok);
    if s.chars().count() > 40 {
        format!("{}…", s.chars().take(40).collect::<String>())
    } else {
        s.into_owned()
    }
}

/// Parse an STL file held in memory.
///
/// # Errors
/// [`Error::Parse`] when the file is neither a complete binary STL nor ASCII STL, naming the
/// line of the first problem in ASCII files.
pub fn read(bytes: &[u8], path: &Path) -> Result<SurfaceMesh> {
    let count = bytes
        .get(80..84)
        .map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as u64);
    if let Some(count) = count {
        if bytes.len() as u64 == 84 + 50 * count {
            if 3 * count > u32::MAX as u64 {
                return Err(Error::parse(
                    path,
                    Location::Byte(80),
                    format!("{count} facets have more corners than cellmesh can index (2^32 - 1)"),
                ));
            }
            return Ok(read_binary(bytes, count as usize));
        }
    }
    let start = bytes
        .iter()
        .position(|&b| !b.is_ascii_whitespace())
        .unwrap_or(bytes.len());
    if bytes[start..].len() >= 5 && bytes[start..start + 5].eq_ignore_ascii_case(b"solid") {
        // Text never holds NUL bytes; binary data behind a "solid" header with a wrong count do.
        let looks_binary = bytes[..bytes.len().min(4096)].contains(&0);
        match count {
            Some(count) if looks_binary => {
                return Err(Error::parse(
                    path,
                    Location::Byte(80),
                    format!(
                        "the file starts with 'solid' but holds binary data: as binary STL its \
                         header announces {count} facets, which take {} bytes, but the file has \
                         {} bytes (truncated or padded?)",
                        84 + 50 * count,
                        bytes.len()
                    ),
                ))
            }
            _ => return read_ascii(bytes, path),
        }
    }
    let message = match count {
        Some(count) => format!(
            "not an STL file: it does not start with 'solid' (ASCII), and as binary STL its \
             header announces {count} facets, which take {} bytes, but the file has {} bytes",
            84 + 50 * count,
            bytes.len()
        ),
        None => format!(
            "not an STL file: it does not start with 'solid' (ASCII) and has {} bytes, fewer than \
             the 84 of a binary STL header",
            bytes.len()
        ),
    };
    Err(Error::parse(path, Location::File, message))
}

/// Binary data whose size has been checked against `count`.
fn read_binary(bytes: &[u8], count: usize) -> SurfaceMesh {
    let with_markers = bytes.starts_with(MARKER_HEADER);
    let mut corners: Vec<[f64; 3]> = Vec::with_capacity(3 * count);
    let mut markers: Vec<i32> = Vec::with_capacity(count);
    let f32_at =
        |r: &[u8], o: usize| f32::from_le_bytes([r[o], r[o + 1], r[o + 2], r[o + 3]]) as f64;
    for r in bytes[84..].chunks_exact(50) {
        for k in 0..3 {
            let o = 12 + 12 * k;
            corners.push([f32_at(r, o), f32_at(r, o + 4), f32_at(r, o + 8)]);
        }
        markers.push(if with_markers {
            u16::from_le_bytes([r[48], r[49]]) as i32
        } else {
            0
        });
    }
    let faces = (0..count as u32)
        .map(|f| [3 * f, 3 * f + 1, 3 * f + 2])
        .collect();
    weld(corners, faces, markers, Default::default())
}

/// Weld the per-facet corners into a mesh.
fn weld(
    corners: Vec<[f64; 3]>,
    mut faces: Vec<[u32; 3]>,
    markers: Vec<i32>,
    marker_table: crate::mesh::MarkerTable,
) -> SurfaceMesh {
    let (positions, map) = weld_exact(&corners);
    remap_faces(&mut faces, &map);
    SurfaceMesh {
        positions,
        faces,
        markers,
        marker_table,
    }
}

fn read_ascii(bytes: &[u8], path: &Path) -> Result<SurfaceMesh> {
    let mut s = Scanner::new(bytes, 1);
    let err = |line: usize, msg: String| Error::parse(path, Location::Line(line), msg);
    let is = |tok: &[u8], word: &[u8]| tok.eq_ignore_ascii_case(word);
    let mut corners: Vec<[f64; 3]> = Vec::new();
    let mut faces: Vec<[u32; 3]> = Vec::new();
    let mut handles: Vec<u32> = Vec::new();
    let mut groups = Groups::default();
    let mut n_facets: usize = 0;
    let mut loop_start: usize;

    // Each turn reads one solid; the first "solid" is known to be there.
    while let Some(tok) = s.next_token() {
        if !is(tok, b"solid") {
            return Err(err(
                s.line(),
                format!("expected 'solid' to start a solid, found '{}'", show(tok)),
            ));
        }
        let name = text::normalize_words(s.rest_of_line());
        let handle = groups.intern(&name);
        let mut used = false;
        // A missing final 'endsolid' is forgiven.
        while let Some(tok) = s.next_token() {
            if is(tok, b"endsolid") {
                s.rest_of_line();
                break;
            }
            if !is(tok, b"facet") {
                return Err(err(
                    s.line(),
                    format!("expected 'facet' or 'endsolid', found '{}'", show(tok)),
                ));
            }
            let fi = n_facets;
            n_facets += 1;
            // "normal nx ny nz", not parsed: exporters write nan and worse there.
            let mut skipped = 0;
            loop {
                let tok = s
                    .next_token()
                    .ok_or_else(|| err(s.line(), format!("the file ends inside facet {fi}")))?;
                if is(tok, b"outer") {
                    break;
                }
                skipped += 1;
                if skipped > 4 {
                    return Err(err(
                        s.line(),
                        format!("facet {fi}: expected 'normal nx ny nz' then 'outer loop'"),
                    ));
                }
            }
            match s.next_token() {
                Some(t) if is(t, b"loop") => {}
                _ => return Err(err(s.line(), format!("facet {fi}: expected 'outer loop'"))),
            }
            loop_start = corners.len();
            loop {
                let tok = s
                    .next_token()
                    .ok_or_else(|| err(s.line(), format!("the file ends inside facet {fi}")))?;
                if is(tok, b"endloop") {
                    break;
                }
                if !is(tok, b"vertex") {
                    return Err(err(
                        s.line(),
                        format!(
                            "facet {fi}: expected 'vertex x y z' or 'endloop', found '{}'",
                            show(tok)
                        ),
                    ));
                }
                let mut p = [0.0f64; 3];
                for slot in &mut p {
                    let tok = s
                        .next_token()
                        .ok_or_else(|| err(s.line(), format!("the file ends inside facet {fi}")))?;
                    *slot = text::parse_f32(tok).ok_or_else(|| {
                        err(
                            s.line(),
                            format!("facet {fi}: coordinate '{}' is not a number", show(tok)),
                        )
                    })? as f64;
                }
                corners.push(p);
            }
            let n = corners.len() - loop_start;
            if n < 3 {
                return Err(err(
                    s.line(),
                    format!("facet {fi} has {n} vertices; a facet needs at least 3"),
                ));
            }
            if corners.len() > u32::MAX as usize {
                return Err(err(
                    s.line(),
                    "more vertices than cellmesh can index (2^32 - 1)".into(),
                ));
            }
            match s.next_token() {
                Some(t) if is(t, b"endfacet") => {}
                _ => return Err(err(s.line(), format!("facet {fi}: expected 'endfacet'"))),
            }
            let v0 = loop_start as u32;
            for k in 1..n - 1 {
                faces.push([v0, v0 + k as u32, v0 + k as u32 + 1]);
                handles.push(handle);
            }
            if !used {
                groups.mark_used(handle);
                used = true;
            }
        }
    }
    let (markers, table) = groups.resolve(&handles);
    Ok(weld(corners, faces, markers, table))
}

/// The unit normal of a triangle in single precision; zero when it is degenerate.
fn normal(t: [[f64; 3]; 3]) -> [f32; 3] {
    let u = [t[1][0] - t[0][0], t[1][1] - t[0][1], t[1][2] - t[0][2]];
    let v = [t[2][0] - t[0][0], t[2][1] - t[0][1], t[2][2] - t[0][2]];
    let n = [
        u[1] * v[2] - u[2] * v[1],
        u[2] * v[0] - u[0] * v[2],
        u[0] * v[1] - u[1] * v[0],
    ];
    let len = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
    if len > 0.0 && len.is_finite() {
        [
            (n[0] / len) as f32,
            (n[1] / len) as f32,
            (n[2] / len) as f32,
        ]
    } else {
        [0.0; 3]
    }
}

/// Write an STL file (coordinates rounded to `f32`).
///
/// # Errors
/// Whatever the writer returns; [`std::io::ErrorKind::InvalidInput`] for a binary file of more
/// than 2^32 - 1 facets or a face that refers to a missing vertex.
pub fn write(mesh: &SurfaceMesh, w: &mut dyn Write, encoding: StlEncoding) -> std::io::Result<()> {
    let invalid =
        |msg: &str| std::io::Error::new(std::io::ErrorKind::InvalidInput, msg.to_string());
    let n = mesh.positions.len();
    if mesh
        .faces
        .iter()
        .any(|f| f.iter().any(|&v| v as usize >= n))
    {
        return Err(invalid("a face refers to a vertex that does not exist"));
    }
    let marker = |i: usize| mesh.markers.get(i).copied().unwrap_or(0);
    let mut out = Chunked::new(w);
    match encoding {
        StlEncoding::Binary => {
            let count = u32::try_from(mesh.faces.len())
                .map_err(|_| invalid("binary STL holds at most 2^32 - 1 facets"))?;
            let with_markers = (0..mesh.faces.len()).all(|i| (0..=65535).contains(&marker(i)));
            let mut header = [b' '; 80];
            let title: &[u8] = if with_markers {
                MARKER_HEADER
            } else {
                b"binary STL written by cellmesh"
            };
            header[..title.len()].copy_from_slice(title);
            out.buf.extend_from_slice(&header);
            out.buf.extend_from_slice(&count.to_le_bytes());
            for (i, _) in mesh.faces.iter().enumerate() {
                let t = mesh.triangle(i);
                for x in normal(t) {
                    out.buf.extend_from_slice(&x.to_le_bytes());
                }
                for p in t {
                    for x in p {
                        out.buf.extend_from_slice(&(x as f32).to_le_bytes());
                    }
                }
                let attribute = if with_markers { marker(i) as u16 } else { 0 };
                out.buf.extend_from_slice(&attribute.to_le_bytes());
                out.maybe_flush()?;
            }
        }
        StlEncoding::Ascii => {
            let mut i = 0;
            loop {
                let m = marker(i);
                let name = groups::group_name(&mesh.marker_table, m);
                out.buf.extend_from_slice(b"solid ");
                out.buf.extend_from_slice(name.as_bytes());
                out.buf.push(b'\n');
                while i < mesh.faces.len() && marker(i) == m {
                    let t = mesh.triangle(i);
                    out.buf.extend_from_slice(b"facet normal");
                    for x in normal(t) {
                        out.buf.push(b' ');
                        text::push_f32(&mut out.buf, x);
                    }
                    out.buf.extend_from_slice(b"\nouter loop\n");
                    for p in t {
                        out.buf.extend_from_slice(b"vertex");
                        for x in p {
                            out.buf.push(b' ');
                            text::push_f32(&mut out.buf, x as f32);
                        }
                        out.buf.push(b'\n');
                    }
                    out.buf.extend_from_slice(b"endloop\nendfacet\n");
                    out.maybe_flush()?;
                    i += 1;
                }
                out.buf.extend_from_slice(b"endsolid ");
                out.buf.extend_from_slice(name.as_bytes());
                out.buf.push(b'\n');
                if i >= mesh.faces.len() {
                    break;
                }
            }
        }
    }
    out.finish()
}
