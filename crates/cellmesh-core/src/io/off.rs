//! Geomview OFF (Object File Format), ASCII.
//!
//! # Conventions
//! - Header keyword `OFF`, or a variant with per-vertex extras `ST`, `C`, `N` in front (`COFF`,
//!   `NOFF`, `CNOFF`, `STOFF`, …): only the first three numbers of each vertex line are used.
//!   `4OFF` and `nOFF` (other dimensions) and `OFF BINARY` are refused; a file without keyword
//!   that starts with the counts is accepted.
//! - Counts `n_vertices n_faces [n_edges]`, on the keyword's line or the next one; the edge count
//!   is ignored.
//! - One vertex per line, one face per line: `n i0 … i(n-1) [colorspec]`, 0-based indices.
//!   Faces with more than three vertices are triangulated as a fan `(i0, ik, ik+1)`.
//! - Markers: a colorspec that is exactly one integer (Geomview's colour-map index) is the face's
//!   marker; three or four numbers (RGB, RGBA) and anything else leave the marker 0.
//! - `#` starts a comment anywhere on a line. A comment `# cellmesh-marker <id> <name>` names a
//!   marker id; the writer puts one per table entry after the keyword line, followed by
//!   `# cellmesh-marker-color <id> <r> <g> <b> <a>` when the entry has a colour (RGBA in 0..1).

use std::io::Write;
use std::path::Path;

use super::text::{self, Chunked, Lines, Tokens};
use crate::error::{Error, Location, Result};
use crate::mesh::{MarkerTable, SurfaceMesh};

/// Content lines of an OFF file: comments cut off (and marker comments recorded), blank lines
/// skipped.
struct Content<'a> {
    lines: Lines<'a>,
    table: MarkerTable,
    colors: Vec<(i32, [f32; 4])>,
}

impl<'a> Content<'a> {
    fn next(&mut self) -> Option<(usize, &'a [u8])> {
        loop {
            let (n, line) = self.lines.next()?;
            let content = match text::find_byte(line, b'#') {
                Some(p) => {
                    if let Some((id, name)) = text::parse_marker_comment(&line[p + 1..]) {
                        self.table.insert(id, name, None);
                    } else if let Some(c) = text::parse_marker_color_comment(&line[p + 1..]) {
                        self.colors.push(c);
                    }
                    &line[..p]
                }
                None => line,
            };
            if content.iter().any(|&b| !text::is_blank(b)) {
                return Some((n, content));
            }
        }
    }
}

fn show(tok: &[u8]) -> String {
    let s = String::from_utf8_lossy(tok);
    if s.chars().count() > 40 {
        format!("{}…", s.chars().take(40).collect::<String>())
    } else {
        s.into_owned()
    }
}

/// Check an OFF header keyword.
fn check_keyword(kw: &[u8]) -> std::result::Result<(), String> {
    let mut k = kw;
    for prefix in [&b"ST"[..], b"C", b"N"] {
        k = k.strip_prefix(prefix).unwrap_or(k);
    }
    if (k.starts_with(b"4") || k.starts_with(b"n")) && k.ends_with(b"OFF") {
        return Err(format!(
            "'{}' is a 4-D or n-D OFF file; only 3-D OFF is supported",
            show(kw)
        ));
    }
    if k != b"OFF" {
        return Err(format!(
            "not an OFF file: expected the keyword OFF (or COFF, NOFF, CNOFF, STOFF), found '{}'",
            show(kw)
        ));
    }
    Ok(())
}

/// Parse an OFF file held in memory.
///
/// # Errors
/// [`Error::Parse`] naming the line of the first problem: a missing or unsupported keyword,
/// counts that the file does not hold, a coordinate that is not a number, a face with fewer than
/// three vertices or an index out of range.
pub fn read(bytes: &[u8], path: &Path) -> Result<SurfaceMesh> {
    let err = |line: usize, msg: String| Error::parse(path, Location::Line(line), msg);
    let mut content = Content {
        lines: Lines::new(bytes),
        table: MarkerTable::new(),
        colors: Vec::new(),
    };

    // Keyword and counts.
    let Some((first_line, line)) = content.next() else {
        return Err(Error::parse(
            path,
            Location::File,
            "empty file: an OFF file starts with 'OFF' and the counts 'n_vertices n_faces n_edges'",
        ));
    };
    let mut tokens = Tokens::new(line);
    let mut counts: Vec<&[u8]> = Vec::new();
    let mut counts_line = first_line;
    if let Some(kw) = tokens.next() {
        if text::parse_u64(kw).is_some() {
            counts.push(kw);
        } else {
            check_keyword(kw).map_err(|m| err(first_line, m))?;
        }
    }
    let rest: Vec<&[u8]> = tokens.collect();
    if counts.is_empty()
        && rest
            .first()
            .is_some_and(|t| t.eq_ignore_ascii_case(b"BINARY"))
    {
        return Err(err(
            first_line,
            "binary OFF is not supported: convert the file to ASCII OFF or to PLY".into(),
        ));
    }
    counts.extend(rest);
    if counts.len() < 2 {
        match content.next() {
            Some((n, line)) => {
                counts_line = n;
                counts.extend(Tokens::new(line));
            }
            None => {
                return Err(err(
                    first_line,
                    "the file ends before the counts 'n_vertices n_faces n_edges'".into(),
                ))
            }
        }
    }
    let count = |i: usize, what: &str| -> Result<u64> {
        let tok = counts.get(i).copied().unwrap_or(b"");
        text::parse_u64(tok).ok_or_else(|| {
            err(
                counts_line,
                format!(
                    "expected the {what} count (line 'n_vertices n_faces n_edges'), found '{}'",
                    show(tok)
                ),
            )
        })
    };
    let n_vertices = count(0, "vertex")?;
    let n_faces = count(1, "face")?;
    if n_vertices > u32::MAX as u64 {
        return Err(err(
            counts_line,
            format!("{n_vertices} vertices is more than the 2^32 - 1 that cellmesh can index"),
        ));
    }

    // Vertices: at least "0 0 0\n" each, so the file size bounds the allocation.
    let mut positions: Vec<[f64; 3]> =
        Vec::with_capacity((n_vertices as usize).min(bytes.len() / 6));
    for i in 0..n_vertices {
        let Some((n, line)) = content.next() else {
            return Err(err(
                content.lines.line_no(),
                format!("the header announces {n_vertices} vertices but the file ends after {i}"),
            ));
        };
        let mut tokens = Tokens::new(line);
        let mut p = [0.0; 3];
        for (k, slot) in p.iter_mut().enumerate() {
            let Some(tok) = tokens.next() else {
                return Err(err(
                    n,
                    format!("vertex {i} has {k} coordinates; a vertex line needs x y z"),
                ));
            };
            *slot = text::parse_f64(tok).ok_or_else(|| {
                err(
                    n,
                    format!("vertex {i}: coordinate '{}' is not a number", show(tok)),
                )
            })?;
        }
        positions.push(p);
    }

    // Faces: at least "3 0 0 0\n" each.
    let cap = (n_faces as usize).min(bytes.len() / 8);
    let mut faces: Vec<[u32; 3]> = Vec::with_capacity(cap);
    let mut markers: Vec<i32> = Vec::with_capacity(cap);
    let mut polygon: Vec<u32> = Vec::new();
    for fi in 0..n_faces {
        let Some((n, line)) = content.next() else {
            return Err(err(
                content.lines.line_no(),
                format!("the header announces {n_faces} faces but the file ends after {fi}"),
            ));
        };
        let mut tokens = Tokens::new(line);
        let size_tok = tokens.next().unwrap_or(b"");
        let size = text::parse_u64(size_tok).ok_or_else(|| {
            err(
                n,
                format!(
                    "face {fi}: expected the vertex count of the face, found '{}'",
                    show(size_tok)
                ),
            )
        })?;
        if size < 3 {
            return Err(err(
                n,
                format!("face {fi} has {size} vertices; a face needs at least 3"),
            ));
        }
        polygon.clear();
        for k in 0..size {
            let Some(tok) = tokens.next() else {
                return Err(err(
                    n,
                    format!("face {fi} announces {size} vertices but lists only {k}"),
                ));
            };
            let v = text::parse_i64(tok).ok_or_else(|| {
                err(
                    n,
                    format!("face {fi}: vertex index '{}' is not an integer", show(tok)),
                )
            })?;
            if v < 0 || v as u64 >= n_vertices {
                return Err(err(
                    n,
                    format!(
                        "face {fi} refers to vertex {v} but the file has {n_vertices} vertices \
                         (OFF indices start at 0)"
                    ),
                ));
            }
            polygon.push(v as u32);
        }
        let marker = {
            let first = tokens.next();
            match (first, tokens.next()) {
                (Some(tok), None) => match text::parse_i64(tok) {
                    Some(m) => i32::try_from(m).map_err(|_| {
                        err(
                            n,
                            format!("face {fi}: marker {m} does not fit a 32-bit integer"),
                        )
                    })?,
                    None => 0,
                },
                _ => 0,
            }
        };
        for k in 1..polygon.len() - 1 {
            faces.push([polygon[0], polygon[k], polygon[k + 1]]);
            markers.push(marker);
        }
    }

    Ok(SurfaceMesh {
        positions,
        faces,
        markers,
        marker_table: {
            let mut table = content.table;
            text::apply_marker_colors(&mut table, &content.colors);
            table
        },
    })
}

/// Write an OFF file: `OFF`, one `# cellmesh-marker <id> <name>` comment per table entry, the
/// counts, the vertices, then faces `3 a b c`, with ` m` appended when the face's marker `m` is
/// not 0.
///
/// # Errors
/// Whatever the writer returns.
pub fn write(mesh: &SurfaceMesh, w: &mut dyn Write) -> std::io::Result<()> {
    let mut out = Chunked::new(w);
    out.buf.extend_from_slice(b"OFF\n");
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
    text::push_int(&mut out.buf, mesh.positions.len() as i64);
    out.buf.push(b' ');
    text::push_int(&mut out.buf, mesh.faces.len() as i64);
    out.buf.extend_from_slice(b" 0\n");
    for p in &mesh.positions {
        text::push_f64_triple(&mut out.buf, *p);
        out.buf.push(b'\n');
        out.maybe_flush()?;
    }
    for (i, f) in mesh.faces.iter().enumerate() {
        out.buf.extend_from_slice(b"3 ");
        text::push_index_triple(&mut out.buf, *f);
        let m = mesh.markers.get(i).copied().unwrap_or(0);
        if m != 0 {
            out.buf.push(b' ');
            text::push_int(&mut out.buf, m as i64);
        }
        out.buf.push(b'\n');
        out.maybe_flush()?;
    }
    out.finish()
}
