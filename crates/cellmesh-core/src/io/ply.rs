//! Stanford PLY, ASCII and binary (little- and big-endian).
//!
//! # Conventions
//! - Element `vertex` gives the positions from its scalar properties `x`, `y`, `z` (any scalar
//!   type, anywhere among other properties). Element `face` gives the faces from its list
//!   property `vertex_indices` (or `vertex_index`), 0-based; a polygon with n > 3 corners is
//!   triangulated as a fan `(v0, vk, vk+1)`. An integer scalar face property `marker` gives the
//!   face markers (0 without it).
//! - Every other element and property, lists included, is skipped.
//! - Header comments `comment cellmesh-marker <id> <name>` hold the marker table, and
//!   `comment cellmesh-marker-color <id> <r> <g> <b> <a>` a colour (RGBA in 0..1).
//! - The writer uses `double` coordinates, `list uchar int vertex_indices` and `int marker`, so
//!   a binary round trip is bit-exact; ASCII uses shortest round-trip decimals and is exact too.

use std::io::Write;
use std::path::Path;

use super::text::{self, Chunked, Lines, Scanner, Tokens};
use crate::error::{Error, Location, Result};
use crate::mesh::{MarkerTable, SurfaceMesh};

/// PLY encodings.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PlyEncoding {
    Ascii,
    BinaryLittleEndian,
    BinaryBigEndian,
}

/// A PLY scalar type.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Scalar {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    F32,
    F64,
}

impl Scalar {
    fn from_name(name: &[u8]) -> Option<Self> {
        Some(match name {
            b"char" | b"int8" => Scalar::I8,
            b"uchar" | b"uint8" => Scalar::U8,
            b"short" | b"int16" => Scalar::I16,
            b"ushort" | b"uint16" => Scalar::U16,
            b"int" | b"int32" => Scalar::I32,
            b"uint" | b"uint32" => Scalar::U32,
            b"float" | b"float32" => Scalar::F32,
            b"double" | b"float64" => Scalar::F64,
            _ => return None,
        })
    }

    fn size(self) -> usize {
        match self {
            Scalar::I8 | Scalar::U8 => 1,
            Scalar::I16 | Scalar::U16 => 2,
            Scalar::I32 | Scalar::U32 | Scalar::F32 => 4,
            Scalar::F64 => 8,
        }
    }

    fn is_integer(self) -> bool {
        !matches!(self, Scalar::F32 | Scalar::F64)
    }
}

#[derive(Debug, Clone, Copy)]
enum Kind {
    Scalar(Scalar),
    List { count: Scalar, item: Scalar },
}

#[derive(Debug)]
struct Property {
    name: Vec<u8>,
    kind: Kind,
}

#[derive(Debug)]
struct Element {
    name: Vec<u8>,
    count: u64,
    props: Vec<Property>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Format {
    Ascii,
    Little,
    Big,
}

struct Header {
    format: Format,
    elements: Vec<Element>,
    table: MarkerTable,
    /// Byte offset of the data.
    data_start: usize,
    /// Number of header lines (the data start on the next).
    n_lines: usize,
}

fn show(tok: &[u8]) -> String {
    let s = String::from_utf8_lossy(tok);
    if s.chars().count() > 40 {
        format!("{}…", s.chars().take(40).collect::<String>())
    } else {
        s.into_owned()
    }
}

fn parse_header(bytes: &[u8], path: &Path) -> Result<Header> {
    let err = |line: usize, msg: String| Error::parse(path, Location::Line(line), msg);
    let mut lines = Lines::new(bytes);
    match lines.next() {
        Some((_, l)) if text::trim(l) == b"ply" => {}
        _ => {
            return Err(err(
                1,
                "not a PLY file: the first line must be 'ply'".into(),
            ))
        }
    }
    let mut format = None;
    let mut elements: Vec<Element> = Vec::new();
    let mut table = MarkerTable::new();
    let mut colors = Vec::new();
    loop {
        let Some((n, line)) = lines.next() else {
            return Err(err(
                lines.line_no(),
                "the header has no 'end_header' line: the file is truncated or not PLY".into(),
            ));
        };
        let mut tokens = Tokens::new(line);
        let Some(keyword) = tokens.next() else {
            continue;
        };
        match keyword {
            b"format" => {
                let f = match tokens.next().unwrap_or(b"") {
                    b"ascii" => Format::Ascii,
                    b"binary_little_endian" => Format::Little,
                    b"binary_big_endian" => Format::Big,
                    other => {
                        return Err(err(
                            n,
                            format!(
                                "unknown PLY format '{}': expected ascii, binary_little_endian \
                                 or binary_big_endian",
                                show(other)
                            ),
                        ))
                    }
                };
                match tokens.next() {
                    Some(b"1.0") | Some(b"1") => {}
                    v => {
                        return Err(err(
                            n,
                            format!(
                                "unsupported PLY version '{}': only 1.0 exists",
                                show(v.unwrap_or(b""))
                            ),
                        ))
                    }
                }
                format = Some(f);
            }
            b"comment" => {
                if let Some((id, name)) = text::parse_marker_comment(tokens.rest()) {
                    table.insert(id, name, None);
                } else if let Some(c) = text::parse_marker_color_comment(tokens.rest()) {
                    colors.push(c);
                }
            }
            b"obj_info" => {}
            b"element" => {
                let name = tokens.next().unwrap_or(b"");
                let count_tok = tokens.next().unwrap_or(b"");
                let count = text::parse_u64(count_tok).ok_or_else(|| {
                    err(
                        n,
                        format!(
                            "element '{}': expected a count, found '{}'",
                            show(name),
                            show(count_tok)
                        ),
                    )
                })?;
                if name.is_empty() {
                    return Err(err(n, "'element' needs a name and a count".into()));
                }
                if (name == b"vertex" || name == b"face") && elements.iter().any(|e| e.name == name)
                {
                    return Err(err(
                        n,
                        format!("the header declares element '{}' twice", show(name)),
                    ));
                }
                elements.push(Element {
                    name: name.to_vec(),
                    count,
                    props: Vec::new(),
                });
            }
            b"property" => {
                let Some(element) = elements.last_mut() else {
                    return Err(err(n, "'property' before any 'element'".into()));
                };
                let type_tok = tokens.next().unwrap_or(b"");
                let bad_type = |t: &[u8]| {
                    err(
                        n,
                        format!(
                            "unknown property type '{}' (expected char, uchar, short, ushort, \
                             int, uint, float, double or int8 … float64)",
                            show(t)
                        ),
                    )
                };
                let kind = if type_tok == b"list" {
                    let ct = tokens.next().unwrap_or(b"");
                    let count = Scalar::from_name(ct).ok_or_else(|| bad_type(ct))?;
                    let it = tokens.next().unwrap_or(b"");
                    let item = Scalar::from_name(it).ok_or_else(|| bad_type(it))?;
                    if !count.is_integer() {
                        return Err(err(
                            n,
                            format!("list count type '{}' must be an integer type", show(ct)),
                        ));
                    }
                    Kind::List { count, item }
                } else {
                    Kind::Scalar(Scalar::from_name(type_tok).ok_or_else(|| bad_type(type_tok))?)
                };
                let name = tokens.next().unwrap_or(b"");
                if name.is_empty() {
                    return Err(err(n, "'property' needs a type and a name".into()));
                }
                element.props.push(Property {
                    name: name.to_vec(),
                    kind,
                });
            }
            b"end_header" => {
                let Some(format) = format else {
                    return Err(err(n, "the header has no 'format' line".into()));
                };
                // The iterator stands at the start of the next line: the data.
                let data_start = lines.offset();
                text::apply_marker_colors(&mut table, &colors);
                return Ok(Header {
                    format,
                    elements,
                    table,
                    data_start,
                    n_lines: n,
                });
            }
            other => {
                return Err(err(
                    n,
                    format!(
                        "unknown header line '{}': expected format, comment, obj_info, element, \
                         property or end_header",
                        show(other)
                    ),
                ))
            }
        }
    }
}

/// What to do with one property while reading an element.
#[derive(Debug, Clone, Copy)]
enum Op {
    /// Skip this many bytes (binary) or tokens (ASCII) of scalars.
    Skip(usize),
    SkipList {
        count: Scalar,
        item: Scalar,
    },
    Coord(usize, Scalar),
    Indices {
        count: Scalar,
        item: Scalar,
    },
    Marker(Scalar),
}

/// The ops for an element, with runs of skipped scalars merged.
fn ops_for(
    element: &Element,
    binary: bool,
    mut role: impl FnMut(&Property) -> Option<Op>,
) -> Vec<Op> {
    let mut ops: Vec<Op> = Vec::new();
    for p in &element.props {
        let op = role(p).unwrap_or(match p.kind {
            Kind::Scalar(t) => Op::Skip(if binary { t.size() } else { 1 }),
            Kind::List { count, item } => Op::SkipList { count, item },
        });
        match (ops.last_mut(), op) {
            (Some(Op::Skip(a)), Op::Skip(b)) => *a += b,
            (_, op) => ops.push(op),
        }
    }
    ops
}

#[inline]
fn array<const N: usize>(d: &[u8], o: usize) -> [u8; N] {
    let mut a = [0u8; N];
    a.copy_from_slice(&d[o..o + N]);
    a
}

/// The scalar at `d[o..]` as `f64`; the caller has checked the bounds. Integer types go through
/// [`get_int`] (exact: every PLY integer type fits an `f64`).
#[inline(always)]
fn get_f64(d: &[u8], o: usize, t: Scalar, big: bool) -> f64 {
    match t {
        Scalar::F32 => {
            let a = array::<4>(d, o);
            (if big {
                f32::from_be_bytes(a)
            } else {
                f32::from_le_bytes(a)
            }) as f64
        }
        Scalar::F64 => {
            let a = array::<8>(d, o);
            if big {
                f64::from_be_bytes(a)
            } else {
                f64::from_le_bytes(a)
            }
        }
        _ => get_int(d, o, t, big) as f64,
    }
}

/// The integer at `d[o..]`; the caller has checked the bounds and that `t` is an integer type.
#[inline(always)]
fn get_int(d: &[u8], o: usize, t: Scalar, big: bool) -> i64 {
    macro_rules! rd {
        ($ty:ty) => {{
            let a = array::<{ std::mem::size_of::<$ty>() }>(d, o);
            if big {
                <$ty>::from_be_bytes(a)
            } else {
                <$ty>::from_le_bytes(a)
            }
        }};
    }
    match t {
        Scalar::I8 => d[o] as i8 as i64,
        Scalar::U8 => d[o] as i64,
        Scalar::I16 => rd!(i16) as i64,
        Scalar::U16 => rd!(u16) as i64,
        Scalar::I32 => rd!(i32) as i64,
        Scalar::U32 => rd!(u32) as i64,
        Scalar::F32 => rd!(f32) as i64,
        Scalar::F64 => rd!(f64) as i64,
    }
}

/// Where the data go while reading.
struct Sink {
    positions: Vec<[f64; 3]>,
    faces: Vec<[u32; 3]>,
    markers: Vec<i32>,
    /// Vertex count announced by the header, against which face indices are checked.
    n_vertices: u64,
}

/// Parse a PLY file held in memory.
///
/// # Errors
/// [`Error::Parse`] naming the header line, the data line (ASCII) or the byte offset (binary)
/// of the first problem: a malformed header, a missing `x`/`y`/`z` or `vertex_indices`
/// property, a truncated file, a face with fewer than three vertices or an index out of range.
pub fn read(bytes: &[u8], path: &Path) -> Result<SurfaceMesh> {
    let header = parse_header(bytes, path)?;
    let hline = |msg: String| Error::parse(path, Location::Line(header.n_lines), msg);
    let vertex = header.elements.iter().position(|e| e.name == b"vertex");
    let face = header.elements.iter().position(|e| e.name == b"face");

    let mut coord_ops = Vec::new();
    let mut n_vertices = 0;
    if let Some(vi) = vertex {
        let el = &header.elements[vi];
        for axis in [&b"x"[..], b"y", b"z"] {
            match el.props.iter().find(|p| p.name == axis) {
                Some(Property {
                    kind: Kind::Scalar(_),
                    ..
                }) => {}
                Some(_) => {
                    return Err(hline(format!(
                        "vertex property '{}' is a list; it must be a scalar",
                        show(axis)
                    )))
                }
                None => {
                    return Err(hline(format!(
                        "element 'vertex' has no property '{}'",
                        show(axis)
                    )))
                }
            }
        }
        n_vertices = el.count;
        if n_vertices > u32::MAX as u64 {
            return Err(hline(format!(
                "{n_vertices} vertices is more than the 2^32 - 1 that cellmesh can index"
            )));
        }
        let binary = header.format != Format::Ascii;
        coord_ops = ops_for(el, binary, |p| match (p.name.as_slice(), p.kind) {
            (b"x", Kind::Scalar(t)) => Some(Op::Coord(0, t)),
            (b"y", Kind::Scalar(t)) => Some(Op::Coord(1, t)),
            (b"z", Kind::Scalar(t)) => Some(Op::Coord(2, t)),
            _ => None,
        });
    }
    let mut face_ops = Vec::new();
    if let Some(fi) = face {
        let el = &header.elements[fi];
        let list = el
            .props
            .iter()
            .position(|p| p.name == b"vertex_indices" || p.name == b"vertex_index");
        let Some(list) = list else {
            return Err(hline(
                "element 'face' has no list property 'vertex_indices' (or 'vertex_index')".into(),
            ));
        };
        match el.props[list].kind {
            Kind::List { item, .. } if item.is_integer() => {}
            _ => {
                return Err(hline(format!(
                    "face property '{}' must be a list of an integer type",
                    show(&el.props[list].name)
                )))
            }
        }
        let marker = el.props.iter().position(|p| p.name == b"marker");
        if let Some(m) = marker {
            match el.props[m].kind {
                Kind::Scalar(t) if t.is_integer() => {}
                _ => {
                    return Err(hline(
                        "face property 'marker' must be a scalar of an integer type".into(),
                    ))
                }
            }
        }
        let binary = header.format != Format::Ascii;
        let mut k = 0usize;
        face_ops = ops_for(el, binary, |p| {
            let i = k;
            k += 1;
            match p.kind {
                Kind::List { count, item } if i == list => Some(Op::Indices { count, item }),
                Kind::Scalar(t) if Some(i) == marker => Some(Op::Marker(t)),
                _ => None,
            }
        });
    }

    let mut sink = Sink {
        positions: Vec::new(),
        faces: Vec::new(),
        markers: Vec::new(),
        n_vertices,
    };
    let data = &bytes[header.data_start.min(bytes.len())..];
    match header.format {
        Format::Ascii => read_ascii(
            data, &header, vertex, face, &coord_ops, &face_ops, &mut sink, path,
        )?,
        Format::Little | Format::Big => read_binary(
            data, &header, vertex, face, &coord_ops, &face_ops, &mut sink, path,
        )?,
    }
    Ok(SurfaceMesh {
        positions: sink.positions,
        faces: sink.faces,
        markers: sink.markers,
        marker_table: header.table,
    })
}

fn element_label(el: &Element) -> String {
    show(&el.name)
}

/// Binary data: element by element, record by record.
#[allow(clippy::too_many_arguments)]
fn read_binary(
    d: &[u8],
    header: &Header,
    vertex: Option<usize>,
    face: Option<usize>,
    coord_ops: &[Op],
    face_ops: &[Op],
    sink: &mut Sink,
    path: &Path,
) -> Result<()> {
    let big = header.format == Format::Big;
    let base = header.data_start as u64;
    let mut pos = 0usize;
    for (ei, el) in header.elements.iter().enumerate() {
        if el.props.is_empty() {
            continue;
        }
        let truncated = |pos: usize, record: u64| {
            Error::parse(
                path,
                Location::Byte(base + pos as u64),
                format!(
                    "the file ends inside {} {record} of {} (element '{}'): it is truncated",
                    element_label(el),
                    el.count,
                    element_label(el)
                ),
            )
        };
        let fixed: Option<usize> = el
            .props
            .iter()
            .map(|p| match p.kind {
                Kind::Scalar(t) => Some(t.size()),
                Kind::List { .. } => None,
            })
            .sum();
        if Some(ei) == vertex {
            let ops = coord_ops;
            if let Some(size) = fixed {
                let total = (el.count as u128) * (size as u128);
                let avail = (d.len() - pos) as u128;
                if total > avail {
                    let whole = (avail / size as u128) as u64;
                    return Err(truncated(pos + whole as usize * size, whole));
                }
                let mut offsets = [(0usize, Scalar::F64); 3];
                let mut o = 0;
                for op in ops {
                    match *op {
                        Op::Coord(k, t) => {
                            offsets[k] = (o, t);
                            o += t.size();
                        }
                        Op::Skip(n) => o += n,
                        _ => {}
                    }
                }
                let records = &d[pos..pos + total as usize];
                sink.positions.reserve_exact(el.count as usize);
                let [(ox, tx), (oy, ty), (oz, tz)] = offsets;
                if tx == Scalar::F32 && ty == Scalar::F32 && tz == Scalar::F32 {
                    for r in records.chunks_exact(size) {
                        sink.positions.push([
                            get_f64(r, ox, Scalar::F32, big),
                            get_f64(r, oy, Scalar::F32, big),
                            get_f64(r, oz, Scalar::F32, big),
                        ]);
                    }
                } else {
                    for r in records.chunks_exact(size) {
                        sink.positions.push([
                            get_f64(r, ox, tx, big),
                            get_f64(r, oy, ty, big),
                            get_f64(r, oz, tz, big),
                        ]);
                    }
                }
                pos += total as usize;
            } else {
                for i in 0..el.count {
                    let mut p = [0.0; 3];
                    for op in ops {
                        match *op {
                            Op::Coord(k, t) => {
                                if d.len() - pos < t.size() {
                                    return Err(truncated(pos, i));
                                }
                                p[k] = get_f64(d, pos, t, big);
                                pos += t.size();
                            }
                            op => skip_binary(d, &mut pos, op, big)
                                .ok_or_else(|| truncated(pos, i))?,
                        }
                    }
                    sink.positions.push(p);
                }
            }
        } else if Some(ei) == face {
            // A face takes at least its count byte plus three indices.
            let min_face = face_ops
                .iter()
                .map(|op| match op {
                    Op::Skip(n) => *n,
                    Op::SkipList { count, .. } => count.size(),
                    Op::Indices { count, item } => count.size() + 3 * item.size(),
                    Op::Marker(t) => t.size(),
                    Op::Coord(_, t) => t.size(),
                })
                .sum::<usize>()
                .max(1);
            let cap = (el.count as usize).min((d.len() - pos) / min_face);
            sink.faces.reserve(cap);
            sink.markers.reserve(cap);
            let done = triangles_fast(d, &mut pos, el.count, face_ops, big, sink);
            for fi in done..el.count {
                let mut marker = 0i32;
                for op in face_ops {
                    match *op {
                        Op::Indices { count, item } => {
                            let cs = count.size();
                            if d.len() - pos < cs {
                                return Err(truncated(pos, fi));
                            }
                            let n = get_int(d, pos, count, big);
                            if n < 3 {
                                return Err(Error::parse(
                                    path,
                                    Location::Byte(base + pos as u64),
                                    format!("face {fi} has {n} vertices; a face needs at least 3"),
                                ));
                            }
                            pos += cs;
                            let is = item.size();
                            let bytes = (n as u128) * (is as u128);
                            if bytes > (d.len() - pos) as u128 {
                                return Err(truncated(pos, fi));
                            }
                            let nv = sink.n_vertices;
                            let index = |k: usize| -> Result<u32> {
                                let o = pos + k * is;
                                let v = get_int(d, o, item, big);
                                if v < 0 || v as u64 >= nv {
                                    return Err(Error::parse(
                                        path,
                                        Location::Byte(base + o as u64),
                                        format!(
                                            "face {fi} refers to vertex {v} but the file has \
                                             {nv} vertices"
                                        ),
                                    ));
                                }
                                Ok(v as u32)
                            };
                            let v0 = index(0)?;
                            let mut prev = index(1)?;
                            for k in 2..n as usize {
                                let cur = index(k)?;
                                sink.faces.push([v0, prev, cur]);
                                prev = cur;
                            }
                            pos += bytes as usize;
                        }
                        Op::Marker(t) => {
                            if d.len() - pos < t.size() {
                                return Err(truncated(pos, fi));
                            }
                            let m = get_int(d, pos, t, big);
                            marker = i32::try_from(m).map_err(|_| {
                                Error::parse(
                                    path,
                                    Location::Byte(base + pos as u64),
                                    format!("face {fi}: marker {m} does not fit a 32-bit integer"),
                                )
                            })?;
                            pos += t.size();
                        }
                        op => {
                            skip_binary(d, &mut pos, op, big).ok_or_else(|| truncated(pos, fi))?
                        }
                    }
                }
                let n = sink.faces.len();
                sink.markers.resize(n, marker);
            }
        } else if let Some(size) = fixed {
            let total = (el.count as u128) * (size as u128);
            let avail = (d.len() - pos) as u128;
            if total > avail {
                let whole = (avail / size as u128) as u64;
                return Err(truncated(pos + whole as usize * size, whole));
            }
            pos += total as usize;
        } else {
            let ops = ops_for(el, true, |_| None);
            for i in 0..el.count {
                for op in &ops {
                    skip_binary(d, &mut pos, *op, big).ok_or_else(|| truncated(pos, i))?;
                }
            }
        }
    }
    Ok(())
}

/// The common case of binary faces: one index list of 4-byte integers among fixed-size
/// scalars, every face a triangle. Reads faces at a fixed stride while that holds and every
/// index is in range; returns how many it read, leaving the rest (and any error report) to the
/// general loop.
fn triangles_fast(
    d: &[u8],
    pos: &mut usize,
    count: u64,
    ops: &[Op],
    big: bool,
    sink: &mut Sink,
) -> u64 {
    let mut offset = 0usize;
    let mut list = None;
    let mut marker = None;
    for op in ops {
        match *op {
            Op::Skip(n) => offset += n,
            Op::Marker(t) => {
                marker = Some((offset, t));
                offset += t.size();
            }
            Op::Indices { count, item } if list.is_none() && item.size() == 4 => {
                list = Some((offset, count));
                offset += count.size() + 12;
            }
            _ => return 0,
        }
    }
    let Some((list_at, count_type)) = list else {
        return 0;
    };
    let stride = offset;
    let cs = count_type.size();
    let nv = sink.n_vertices;
    let available = ((d.len() - *pos) / stride) as u64;
    let records = &d[*pos..*pos + (available.min(count) as usize) * stride];
    let index_at = |r: &[u8], o: usize| {
        let a = array::<4>(r, o);
        if big {
            u32::from_be_bytes(a)
        } else {
            u32::from_le_bytes(a)
        }
    };
    let mut done = 0u64;
    for r in records.chunks_exact(stride) {
        if get_int(r, list_at, count_type, big) != 3 {
            break;
        }
        let o = list_at + cs;
        let (a, b, c) = (index_at(r, o), index_at(r, o + 4), index_at(r, o + 8));
        // Negative `int` indices read as huge `u32` and fail here too.
        if a.max(b).max(c) as u64 >= nv {
            break;
        }
        let m = match marker {
            Some((mo, t)) => match i32::try_from(get_int(r, mo, t, big)) {
                Ok(m) => m,
                Err(_) => break,
            },
            None => 0,
        };
        sink.faces.push([a, b, c]);
        sink.markers.push(m);
        done += 1;
    }
    *pos += done as usize * stride;
    done
}

/// Skip one skipping op in binary data; `None` when the data end first.
#[inline]
fn skip_binary(d: &[u8], pos: &mut usize, op: Op, big: bool) -> Option<()> {
    let avail = d.len() - *pos;
    match op {
        Op::Skip(n) => {
            if avail < n {
                return None;
            }
            *pos += n;
        }
        Op::SkipList { count, item } => {
            if avail < count.size() {
                return None;
            }
            let n = get_int(d, *pos, count, big);
            let bytes = u128::try_from(n).ok()? * item.size() as u128;
            if bytes > (avail - count.size()) as u128 {
                return None;
            }
            *pos += count.size() + bytes as usize;
        }
        // Only skipping ops reach here.
        _ => {}
    }
    Some(())
}

/// ASCII data: whitespace-separated tokens, element by element.
#[allow(clippy::too_many_arguments)]
fn read_ascii(
    d: &[u8],
    header: &Header,
    vertex: Option<usize>,
    face: Option<usize>,
    coord_ops: &[Op],
    face_ops: &[Op],
    sink: &mut Sink,
    path: &Path,
) -> Result<()> {
    let mut s = Scanner::new(d, header.n_lines + 1);
    for (ei, el) in header.elements.iter().enumerate() {
        if el.props.is_empty() {
            continue;
        }
        let ends = |line: usize, record: u64| {
            Error::parse(
                path,
                Location::Line(line),
                format!(
                    "the file ends inside {} {record} of {} (element '{}'): it is truncated",
                    element_label(el),
                    el.count,
                    element_label(el)
                ),
            )
        };
        let bad = |line: usize, what: String| Error::parse(path, Location::Line(line), what);
        if Some(ei) == vertex {
            // A vertex line has at least "0 0 0\n".
            sink.positions.reserve((el.count as usize).min(d.len() / 6));
            for i in 0..el.count {
                let mut p = [0.0; 3];
                for op in coord_ops {
                    match *op {
                        Op::Coord(k, _) => {
                            let tok = s.next_token().ok_or_else(|| ends(s.line(), i))?;
                            p[k] = text::parse_f64(tok).ok_or_else(|| {
                                bad(
                                    s.line(),
                                    format!(
                                        "vertex {i}: coordinate '{}' is not a number",
                                        show(tok)
                                    ),
                                )
                            })?;
                        }
                        op => skip_ascii(&mut s, op).map_err(|e| match e {
                            None => ends(s.line(), i),
                            Some(msg) => bad(s.line(), format!("vertex {i}: {msg}")),
                        })?,
                    }
                }
                sink.positions.push(p);
            }
        } else if Some(ei) == face {
            let cap = (el.count as usize).min(d.len() / 8);
            sink.faces.reserve(cap);
            sink.markers.reserve(cap);
            let mut polygon: Vec<u32> = Vec::new();
            for fi in 0..el.count {
                let mut marker = 0i32;
                for op in face_ops {
                    match *op {
                        Op::Indices { .. } => {
                            let tok = s.next_token().ok_or_else(|| ends(s.line(), fi))?;
                            let n = text::parse_u64(tok).ok_or_else(|| {
                                bad(
                                    s.line(),
                                    format!(
                                        "face {fi}: expected the vertex count, found '{}'",
                                        show(tok)
                                    ),
                                )
                            })?;
                            if n < 3 {
                                return Err(bad(
                                    s.line(),
                                    format!("face {fi} has {n} vertices; a face needs at least 3"),
                                ));
                            }
                            polygon.clear();
                            for _ in 0..n {
                                let tok = s.next_token().ok_or_else(|| ends(s.line(), fi))?;
                                let v = text::parse_i64(tok).ok_or_else(|| {
                                    bad(
                                        s.line(),
                                        format!(
                                            "face {fi}: vertex index '{}' is not an integer",
                                            show(tok)
                                        ),
                                    )
                                })?;
                                if v < 0 || v as u64 >= sink.n_vertices {
                                    return Err(bad(
                                        s.line(),
                                        format!(
                                            "face {fi} refers to vertex {v} but the file has {} \
                                             vertices",
                                            sink.n_vertices
                                        ),
                                    ));
                                }
                                polygon.push(v as u32);
                            }
                            for k in 1..polygon.len() - 1 {
                                sink.faces.push([polygon[0], polygon[k], polygon[k + 1]]);
                            }
                        }
                        Op::Marker(_) => {
                            let tok = s.next_token().ok_or_else(|| ends(s.line(), fi))?;
                            let m = text::parse_i64(tok).ok_or_else(|| {
                                bad(
                                    s.line(),
                                    format!("face {fi}: marker '{}' is not an integer", show(tok)),
                                )
                            })?;
                            marker = i32::try_from(m).map_err(|_| {
                                bad(
                                    s.line(),
                                    format!("face {fi}: marker {m} does not fit a 32-bit integer"),
                                )
                            })?;
                        }
                        op => skip_ascii(&mut s, op).map_err(|e| match e {
                            None => ends(s.line(), fi),
                            Some(msg) => bad(s.line(), format!("face {fi}: {msg}")),
                        })?,
                    }
                }
                let n = sink.faces.len();
                sink.markers.resize(n, marker);
            }
        } else {
            let ops = ops_for(el, false, |_| None);
            for i in 0..el.count {
                for op in &ops {
                    skip_ascii(&mut s, *op).map_err(|e| match e {
                        None => ends(s.line(), i),
                        Some(msg) => bad(s.line(), format!("{} {i}: {msg}", element_label(el))),
                    })?;
                }
            }
        }
    }
    Ok(())
}

/// Skip the tokens of one skipping op; `Err(None)` at the end of the data, `Err(Some(msg))` for
/// a list count that is not a count.
fn skip_ascii(s: &mut Scanner<'_>, op: Op) -> std::result::Result<(), Option<String>> {
    match op {
        Op::Skip(n) => {
            for _ in 0..n {
                s.next_token().ok_or(None)?;
            }
        }
        Op::SkipList { .. } => {
            let tok = s.next_token().ok_or(None)?;
            let n = text::parse_u64(tok)
                .ok_or_else(|| Some(format!("list count '{}' is not a count", show(tok))))?;
            for _ in 0..n {
                s.next_token().ok_or(None)?;
            }
        }
        _ => {}
    }
    Ok(())
}

/// Write a PLY file: `comment cellmesh-marker <id> <name>` lines for the table, vertices with
/// `double x, y, z`, faces with `list uchar int vertex_indices` and `int marker`.
///
/// # Errors
/// Whatever the writer returns.
pub fn write(mesh: &SurfaceMesh, w: &mut dyn Write, encoding: PlyEncoding) -> std::io::Result<()> {
    let mut out = Chunked::new(w);
    let format = match encoding {
        PlyEncoding::Ascii => "ascii",
        PlyEncoding::BinaryLittleEndian => "binary_little_endian",
        PlyEncoding::BinaryBigEndian => "binary_big_endian",
    };
    // `int` indices hold up to 2^31 - 1; beyond that, `uint`.
    let index_type = if mesh.positions.len() > i32::MAX as usize {
        "uint"
    } else {
        "int"
    };
    let mut head = format!("ply\nformat {format} 1.0\ncomment written by cellmesh\n");
    for (id, marker) in mesh.marker_table.iter() {
        let name = text::one_line_name(&marker.name);
        if !name.is_empty() {
            head.push_str(&format!("comment cellmesh-marker {id} {name}\n"));
            if let Some(c) = marker.color {
                head.push_str(&format!("comment {}\n", text::marker_color_comment(id, c)));
            }
        }
    }
    head.push_str(&format!(
        "element vertex {}\nproperty double x\nproperty double y\nproperty double z\n\
         element face {}\nproperty list uchar {index_type} vertex_indices\nproperty int marker\n\
         end_header\n",
        mesh.positions.len(),
        mesh.faces.len()
    ));
    out.buf.extend_from_slice(head.as_bytes());
    let marker = |i: usize| mesh.markers.get(i).copied().unwrap_or(0);
    match encoding {
        PlyEncoding::Ascii => {
            for p in &mesh.positions {
                text::push_f64_triple(&mut out.buf, *p);
                out.buf.push(b'\n');
                out.maybe_flush()?;
            }
            for (i, f) in mesh.faces.iter().enumerate() {
                out.buf.extend_from_slice(b"3 ");
                text::push_index_triple(&mut out.buf, *f);
                out.buf.push(b' ');
                text::push_int(&mut out.buf, marker(i) as i64);
                out.buf.push(b'\n');
                out.maybe_flush()?;
            }
        }
        PlyEncoding::BinaryLittleEndian | PlyEncoding::BinaryBigEndian => {
            let big = encoding == PlyEncoding::BinaryBigEndian;
            for p in &mesh.positions {
                for x in p {
                    let b = if big {
                        x.to_be_bytes()
                    } else {
                        x.to_le_bytes()
                    };
                    out.buf.extend_from_slice(&b);
                }
                out.maybe_flush()?;
            }
            for (i, f) in mesh.faces.iter().enumerate() {
                out.buf.push(3);
                for v in f {
                    let b = if big {
                        v.to_be_bytes()
                    } else {
                        v.to_le_bytes()
                    };
                    out.buf.extend_from_slice(&b);
                }
                let m = marker(i);
                let b = if big {
                    m.to_be_bytes()
                } else {
                    m.to_le_bytes()
                };
                out.buf.extend_from_slice(&b);
                out.maybe_flush()?;
            }
        }
    }
    out.finish()
}
