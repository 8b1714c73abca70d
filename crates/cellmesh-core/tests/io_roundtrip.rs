//! Native file formats: tiny hand-written files with exact expected contents, round trips of
//! random meshes, and readers that never panic on damaged or hostile input.

use std::path::Path;

use cellmesh_core::io::{self, Format, PlyEncoding, StlEncoding, WriteOptions};
use cellmesh_core::{Error, Location, MarkerTable, SurfaceMesh};
use proptest::prelude::*;

fn read(text: &[u8], format: Format, name: &str) -> cellmesh_core::Result<SurfaceMesh> {
    io::read_bytes(text, format, Path::new(name))
}

fn ok(text: &[u8], format: Format, name: &str) -> SurfaceMesh {
    match read(text, format, name) {
        Ok(m) => m,
        Err(e) => panic!("{name}: {e}"),
    }
}

fn parse_error(text: &[u8], format: Format, name: &str) -> (Location, String) {
    match read(text, format, name) {
        Err(e @ Error::Parse { .. }) => {
            let shown = e.to_string();
            assert!(shown.contains(name), "'{shown}' does not name the file");
            let Error::Parse {
                location, message, ..
            } = e
            else {
                unreachable!()
            };
            (location, message)
        }
        Err(e) => panic!("{name}: expected a parse error, got {e}"),
        Ok(m) => panic!("{name}: expected a parse error, read {} faces", m.n_faces()),
    }
}

fn bytes_of(mesh: &SurfaceMesh, format: Format, options: WriteOptions) -> Vec<u8> {
    io::write_bytes(mesh, format, &options).expect("write")
}

fn ply(encoding: PlyEncoding) -> WriteOptions {
    WriteOptions {
        ply: encoding,
        ..WriteOptions::default()
    }
}

fn stl(encoding: StlEncoding) -> WriteOptions {
    WriteOptions {
        stl: encoding,
        ..WriteOptions::default()
    }
}

fn position_bits(mesh: &SurfaceMesh) -> Vec<[u64; 3]> {
    mesh.positions
        .iter()
        .map(|p| [p[0].to_bits(), p[1].to_bits(), p[2].to_bits()])
        .collect()
}

fn table(entries: &[(i32, &str)]) -> MarkerTable {
    let mut t = MarkerTable::new();
    for (id, name) in entries {
        t.insert(*id, *name, None);
    }
    t
}

// ---------------------------------------------------------------------------------------------
// OFF

#[test]
fn off_tiny_file_with_markers_colours_polygon_and_comments() {
    let text = b"# a tetrahedron with a quad\n\
        OFF\n\
        # cellmesh-marker 7 PSD\n\
        4 3 0\n\
        0 0 0\n\
        1 0 0   # inline comment\n\
        \n\
        0 1 0\n\
        0 0 1.5e0\n\
        3 0 1 2 7\n\
        4 0 1 2 3 255 0 0\n\
        3 1 2 3 0.1 0.2 0.3 1.0\n";
    let m = ok(text, Format::Off, "tiny.off");
    assert_eq!(m.n_vertices(), 4);
    assert_eq!(m.positions[3], [0.0, 0.0, 1.5]);
    assert_eq!(m.faces, vec![[0, 1, 2], [0, 1, 2], [0, 2, 3], [1, 2, 3]]);
    assert_eq!(m.markers, vec![7, 0, 0, 0]);
    assert_eq!(m.marker_table, table(&[(7, "PSD")]));
}

#[test]
fn off_variants_and_counts_on_the_keyword_line() {
    let m = ok(
        b"OFF 3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n",
        Format::Off,
        "a.off",
    );
    assert_eq!((m.n_vertices(), m.n_faces()), (3, 1));
    let coff = b"COFF\n3 1 3\n0 0 0 255 0 0 255\n1 0 0 0 255 0 255\n0 1 0 0 0 255 255\n3 2 1 0\n";
    let m = ok(coff, Format::Off, "c.off");
    assert_eq!(m.faces, vec![[2, 1, 0]]);
    assert_eq!(m.positions[1], [1.0, 0.0, 0.0]);
    let noff = b"NOFF\n3 1 0\n0 0 0 0 0 1\n1 0 0 0 0 1\n0 1 0 0 0 1\n3 0 1 2 -4\n";
    assert_eq!(ok(noff, Format::Off, "n.off").markers, vec![-4]);
    for kw in ["CNOFF", "STOFF"] {
        let t = format!("{kw}\n3 1 0\n0 0 0 9 9 9\n1 0 0 9 9 9\n0 1 0 9 9 9\n3 0 1 2\n");
        assert_eq!(ok(t.as_bytes(), Format::Off, "v.off").n_faces(), 1);
    }
    for kw in ["4OFF", "nOFF"] {
        let t = format!("{kw}\n3 1 0\n0 0 0 0\n1 0 0 0\n0 1 0 0\n3 0 1 2\n");
        let (loc, msg) = parse_error(t.as_bytes(), Format::Off, "d.off");
        assert_eq!(loc, Location::Line(1));
        assert!(msg.contains("only 3-D OFF"), "{msg}");
    }
    let (_, msg) = parse_error(b"OFF BINARY\n", Format::Off, "b.off");
    assert!(msg.contains("binary OFF"), "{msg}");
}

#[test]
fn off_errors_name_face_vertex_count_and_line() {
    let text = b"OFF\n3 2 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n3 0 1 9\n";
    let (loc, msg) = parse_error(text, Format::Off, "bad.off");
    assert_eq!(loc, Location::Line(7));
    assert!(
        msg.contains("face 1 refers to vertex 9 but the file has 3 vertices"),
        "{msg}"
    );
    let (loc, msg) = parse_error(
        b"OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n2 0 1\n",
        Format::Off,
        "f.off",
    );
    assert_eq!(loc, Location::Line(6));
    assert!(msg.contains("at least 3"), "{msg}");
    let (_, msg) = parse_error(b"OFF\n3 1 0\n0 0 0\n1 0 0\n", Format::Off, "t.off");
    assert!(msg.contains("announces 3 vertices"), "{msg}");
    let (loc, msg) = parse_error(b"OFF\n1 0 0\n0 x 0\n", Format::Off, "x.off");
    assert_eq!(loc, Location::Line(3));
    assert!(msg.contains("'x' is not a number"), "{msg}");
}

#[test]
fn off_huge_counts_fail_fast_without_allocating() {
    let (_, msg) = parse_error(b"OFF\n5000000000 1 0\n0 0 0\n", Format::Off, "h.off");
    assert!(msg.contains("more than"), "{msg}");
    let (_, msg) = parse_error(
        b"OFF\n4000000000 4000000000 0\n0 0 0\n",
        Format::Off,
        "h.off",
    );
    assert!(
        msg.contains("announces 4000000000 vertices but the file ends after 1"),
        "{msg}"
    );
    let (_, msg) = parse_error(b"OFF\n1 99999999999999 0\n0 0 0\n", Format::Off, "h.off");
    assert!(msg.contains("file ends"), "{msg}");
}

// ---------------------------------------------------------------------------------------------
// OBJ

#[test]
fn obj_tiny_file_with_groups_continuation_negative_indices_and_corner_forms() {
    let text = b"# test\n\
        # cellmesh-marker 5 membrane\n\
        mtllib x.mtl\n\
        v 0 0 0\n\
        v 1 0 0\n\
        v 0 1 0 1.0\n\
        v 0 0 1 0.5 0.5 0.5\n\
        vt 0 0\n\
        vn 0 0 1\n\
        s off\n\
        f 1/1/1 2/1/1 3/1/1\n\
        o membrane\n\
        f -4//1 -3//1 \\\n  -1//1\n\
        g PSD   top\n\
        f 1/1 2/1 3/1 4/1 # a quad\n\
        usemtl marker_9\n\
        f 1 2 4\n\
        g\n\
        l 1 2\n\
        f 2 3 4\r\n\
        usemtl PSD top\n\
        f 3 2 1\n";
    let m = ok(text, Format::Obj, "tiny.obj");
    assert_eq!(m.n_vertices(), 4);
    assert_eq!(m.positions[2], [0.0, 1.0, 0.0]);
    assert_eq!(
        m.faces,
        vec![
            [0, 1, 2],
            [0, 1, 3],
            [0, 1, 2],
            [0, 2, 3],
            [0, 1, 3],
            [1, 2, 3],
            [2, 1, 0]
        ]
    );
    assert_eq!(m.markers, vec![0, 5, 1, 1, 9, 0, 1]);
    assert_eq!(m.marker_table, table(&[(5, "membrane"), (1, "PSD top")]));
}

#[test]
fn obj_explicit_ids_are_not_reused_for_new_names() {
    let text = b"v 0 0 0\nv 1 0 0\nv 0 1 0\n\
        g a\nf 1 2 3\ng marker_2\nf 1 2 3\ng b\nf 1 2 3\n# cellmesh-marker 1 c\ng c\nf 1 2 3\n";
    let m = ok(text, Format::Obj, "ids.obj");
    assert_eq!(m.markers, vec![3, 2, 4, 1]);
    assert_eq!(m.marker_table, table(&[(1, "c"), (3, "a"), (4, "b")]));
}

#[test]
fn obj_errors_name_face_vertex_count_and_line() {
    let text = b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\nf 1 2 9\n";
    let (loc, msg) = parse_error(text, Format::Obj, "bad.obj");
    assert_eq!(loc, Location::Line(5));
    assert!(
        msg.contains("face 1 refers to vertex 9 but the file has 3 vertices"),
        "{msg}"
    );
    let (loc, msg) = parse_error(b"v 0 0 0\nf -2 1 1\n", Format::Obj, "neg.obj");
    assert_eq!(loc, Location::Line(2));
    assert!(msg.contains("face 0 refers to vertex -2"), "{msg}");
    let (_, msg) = parse_error(b"v 0 0 0\nf 0 1 1\n", Format::Obj, "zero.obj");
    assert!(msg.contains("start at 1"), "{msg}");
    let (loc, msg) = parse_error(b"v 0 0 0\nv 0 0 0\nf 1 2\n", Format::Obj, "two.obj");
    assert_eq!(loc, Location::Line(3));
    assert!(msg.contains("at least 3"), "{msg}");
    let (_, msg) = parse_error(b"v 0 zero 0\n", Format::Obj, "nan.obj");
    assert!(msg.contains("'zero' is not a number"), "{msg}");
}

#[test]
fn obj_and_stl_keep_awkward_marker_names_through_the_table() {
    let mut mesh = SurfaceMesh::with_markers(
        vec![[0.0; 3], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
        vec![[0, 1, 2]; 5],
        vec![1, 2, 3, 4, 0],
    )
    .unwrap();
    for (id, name) in [
        (1, "a #b"),
        (2, "two  spaces"),
        (3, "  "),
        (4, "line\nbreak"),
    ] {
        mesh.marker_table.insert(id, name, None);
    }
    let back = ok(
        &bytes_of(&mesh, Format::Obj, WriteOptions::default()),
        Format::Obj,
        "n.obj",
    );
    assert_eq!(back.markers, mesh.markers);
    assert_eq!(back.marker_table.name_of(1), Some("a #b"));
    assert_eq!(back.marker_table.name_of(2), Some("two  spaces"));
    assert_eq!(back.marker_table.name_of(4), Some("line break"));
    let back = ok(
        &bytes_of(&mesh, Format::Stl, stl(StlEncoding::Ascii)),
        Format::Stl,
        "n.stl",
    );
    assert_eq!(back.markers, mesh.markers);
}

#[test]
fn obj_faces_may_use_vertices_defined_later() {
    let m = ok(
        b"f 1 2 3\nv 0 0 0\nv 1 0 0\nv 0 1 0\n",
        Format::Obj,
        "late.obj",
    );
    assert_eq!(m.faces, vec![[0, 1, 2]]);
}

// ---------------------------------------------------------------------------------------------
// PLY

/// A binary PLY with an extra element before and after, extra vertex properties (one a list)
/// with `z` before `x`, and a face element with properties around its index list.
fn odd_binary_ply(big: bool) -> Vec<u8> {
    let format = if big {
        "binary_big_endian"
    } else {
        "binary_little_endian"
    };
    let header = format!(
        "ply\r\nformat {format} 1.0\r\ncomment cellmesh-marker 3 ER\r\nobj_info made by hand\r\n\
         element camera 1\r\nproperty float px\r\nproperty list uchar int junk\r\n\
         element vertex 4\r\nproperty uchar red\r\nproperty float z\r\nproperty double x\r\n\
         property list ushort float extra\r\nproperty int16 y\r\n\
         element face 2\r\nproperty int flags\r\nproperty list uchar uint vertex_indices\r\n\
         property short marker\r\nproperty list int uchar more\r\n\
         element edge 1\r\nproperty int a\r\nproperty int b\r\nend_header\r\n"
    );
    let mut d = header.into_bytes();
    macro_rules! put {
        ($v:expr) => {
            if big {
                d.extend_from_slice(&$v.to_be_bytes())
            } else {
                d.extend_from_slice(&$v.to_le_bytes())
            }
        };
    }
    // camera: px, junk list of 2 ints
    put!(1.5f32);
    d.push(2);
    put!(7i32);
    put!(8i32);
    let vertices: [(f32, f64, i16); 4] = [
        (0.0, 0.0, 0),
        (0.0, 1.25, 0),
        (0.5, 0.0, 1),
        (-2.0, 1e300, -3),
    ];
    for (i, (z, x, y)) in vertices.iter().enumerate() {
        d.push(200);
        put!(*z);
        put!(*x);
        put!(i as u16);
        for k in 0..i {
            put!(k as f32);
        }
        put!(*y);
    }
    // face 0: quad, marker 11, `more` with 1 item
    put!(-1i32);
    d.push(4);
    for v in [0u32, 1, 2, 3] {
        put!(v);
    }
    put!(11i16);
    put!(1i32);
    d.push(9);
    // face 1: triangle, marker -2, empty `more`
    put!(0i32);
    d.push(3);
    for v in [3u32, 2, 1] {
        put!(v);
    }
    put!(-2i16);
    put!(0i32);
    // edge
    put!(0i32);
    put!(1i32);
    d
}

#[test]
fn ply_binary_both_endians_with_extra_elements_and_properties() {
    for big in [false, true] {
        let m = ok(&odd_binary_ply(big), Format::Ply, "odd.ply");
        assert_eq!(
            m.positions,
            vec![
                [0.0, 0.0, 0.0],
                [1.25, 0.0, 0.0],
                [0.0, 1.0, 0.5],
                [1e300, -3.0, -2.0]
            ]
        );
        assert_eq!(m.faces, vec![[0, 1, 2], [0, 2, 3], [3, 2, 1]]);
        assert_eq!(m.markers, vec![11, 11, -2]);
        assert_eq!(m.marker_table, table(&[(3, "ER")]));
    }
}

#[test]
fn ply_ascii_with_crlf_header_and_extra_columns() {
    let text = b"ply\r\nformat ascii 1.0\r\ncomment hi\r\nelement vertex 4\r\nproperty float x\r\n\
        property float y\r\nproperty float z\r\nproperty uchar red\r\nelement face 2\r\n\
        property list uchar int vertex_index\r\nend_header\r\n\
        0 0 0 1\r\n1 0 0 2\r\n0 1 0 3\r\n0 0 1 4\r\n3 0 1 2\r\n4 0 1 2 3\r\n";
    let m = ok(text, Format::Ply, "a.ply");
    assert_eq!(m.n_vertices(), 4);
    assert_eq!(m.faces, vec![[0, 1, 2], [0, 1, 2], [0, 2, 3]]);
    assert_eq!(m.markers, vec![0, 0, 0]);
}

#[test]
fn ply_errors_name_face_vertex_count_and_position() {
    let text = b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n\
        property float z\nelement face 2\nproperty list uchar int vertex_indices\nend_header\n\
        0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n3 0 1 9\n";
    let (loc, msg) = parse_error(text, Format::Ply, "bad.ply");
    assert_eq!(loc, Location::Line(14));
    assert!(
        msg.contains("face 1 refers to vertex 9 but the file has 3 vertices"),
        "{msg}"
    );

    let mesh = SurfaceMesh::new(
        vec![[0.0; 3], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
        vec![[0, 1, 2], [2, 1, 0]],
    )
    .unwrap();
    let mut bytes = bytes_of(&mesh, Format::Ply, ply(PlyEncoding::BinaryLittleEndian));
    // Second face, third index: 17 bytes per face (count, 3 ints, marker).
    let at = bytes.len() - 17 + 1 + 8;
    bytes[at..at + 4].copy_from_slice(&9000i32.to_le_bytes());
    let (loc, msg) = parse_error(&bytes, Format::Ply, "bad.ply");
    assert_eq!(loc, Location::Byte(at as u64));
    assert!(
        msg.contains("face 1 refers to vertex 9000 but the file has 3 vertices"),
        "{msg}"
    );

    let (loc, msg) = parse_error(&bytes[..bytes.len() - 5], Format::Ply, "cut.ply");
    assert!(matches!(loc, Location::Byte(_)));
    assert!(msg.contains("truncated"), "{msg}");
    let (_, msg) = parse_error(
        b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nend_header\n0\n",
        Format::Ply,
        "noy.ply",
    );
    assert!(msg.contains("no property 'y'"), "{msg}");
}

#[test]
fn ply_huge_counts_fail_fast_or_cost_nothing() {
    let head =
        b"ply\nformat binary_little_endian 1.0\nelement vertex 4294967295\nproperty float x\n\
        property float y\nproperty float z\nend_header\n";
    let (_, msg) = parse_error(head, Format::Ply, "huge.ply");
    assert!(msg.contains("truncated"), "{msg}");
    let empty = b"ply\nformat binary_little_endian 1.0\nelement nothing 18446744073709551615\n\
        element vertex 0\nproperty float x\nproperty float y\nproperty float z\nend_header\n";
    assert_eq!(ok(empty, Format::Ply, "nothing.ply").n_vertices(), 0);
    let faces = b"ply\nformat binary_little_endian 1.0\nelement vertex 0\nproperty float x\n\
        property float y\nproperty float z\nelement face 18446744073709551615\n\
        property list uint uint vertex_indices\nend_header\n\xff\xff\xff\xff";
    parse_error(faces, Format::Ply, "faces.ply");
}

// ---------------------------------------------------------------------------------------------
// STL

const TWO_SOLIDS: &[u8] = b"solid  top  part\n\
    facet normal 0 0 1\n outer loop\n  vertex 0 0 0\n  vertex 1 0 0\n  vertex 0 1 0\n endloop\nendfacet\n\
    facet normal nan nan nan\n outer loop\n  vertex 1 0 0\n  vertex 1 1 0\n  vertex 0 1 0\n endloop\nendfacet\n\
    endsolid top part\n\
    SOLID\nFACET NORMAL 0 0 -1\nOUTER LOOP\nVERTEX 0 0 0\nVERTEX 0 1 0\nVERTEX 0 0 -1.5\nENDLOOP\nENDFACET\nENDSOLID\n\
    solid marker_4\nfacet normal 0 0 0\nouter loop\nvertex 0 0 0\nvertex 1 0 0\nvertex 0 0 -1.5\nendloop\nendfacet\nendsolid\n\
    solid base\nfacet normal 0 0 0\nouter loop\nvertex 0 0 0\nvertex 1 0 0\nvertex 0 0 -1.5\nendloop\nendfacet\nendsolid base\n";

#[test]
fn stl_ascii_solids_become_markers_and_vertices_weld() {
    let m = ok(TWO_SOLIDS, Format::Stl, "two.stl");
    assert_eq!(m.n_faces(), 5);
    assert_eq!(m.n_vertices(), 5);
    assert_eq!(
        m.positions,
        vec![
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [1.0, 1.0, 0.0],
            [0.0, 0.0, -1.5]
        ]
    );
    assert_eq!(m.faces[1], [1, 3, 2]);
    assert_eq!(m.markers, vec![1, 1, 0, 4, 2]);
    assert_eq!(m.marker_table, table(&[(1, "top part"), (2, "base")]));
}

fn binary_stl(header: &[u8], facets: &[([[f32; 3]; 3], u16)]) -> Vec<u8> {
    let mut d = vec![0u8; 80];
    d[..header.len()].copy_from_slice(header);
    d.extend_from_slice(&(facets.len() as u32).to_le_bytes());
    for (corners, attribute) in facets {
        d.extend_from_slice(&[0u8; 12]);
        for c in corners {
            for x in c {
                d.extend_from_slice(&x.to_le_bytes());
            }
        }
        d.extend_from_slice(&attribute.to_le_bytes());
    }
    d
}

#[test]
fn stl_binary_whose_header_begins_with_solid_is_read_as_binary() {
    let facets = [
        ([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]], 5),
        ([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.1, 0.2, 0.3]], 6),
    ];
    let m = ok(
        &binary_stl(b"solid exported by some CAD tool", &facets),
        Format::Stl,
        "b.stl",
    );
    assert_eq!((m.n_vertices(), m.n_faces()), (4, 2));
    assert_eq!(m.faces, vec![[0, 1, 2], [1, 2, 3]]);
    assert_eq!(
        m.positions[3],
        [0.1f32 as f64, 0.2f32 as f64, 0.3f32 as f64]
    );
    assert_eq!(m.markers, vec![0, 0]);
    let m = ok(
        &binary_stl(b"cellmesh markers", &facets),
        Format::Stl,
        "b.stl",
    );
    assert_eq!(m.markers, vec![5, 6]);
}

#[test]
fn stl_neither_binary_nor_ascii_is_an_error() {
    let mut d = binary_stl(b"x", &[([[0.0; 3]; 3], 0)]);
    d.push(0);
    let (loc, msg) = parse_error(&d, Format::Stl, "odd.stl");
    assert_eq!(loc, Location::File);
    assert!(msg.contains("announces 1 facets"), "{msg}");
    let mut d = binary_stl(b"solid but binary", &[([[0.0; 3]; 3], 0); 2]);
    d.truncate(d.len() - 3);
    let (loc, msg) = parse_error(&d, Format::Stl, "cut.stl");
    assert_eq!(loc, Location::Byte(80));
    assert!(
        msg.contains("binary data") && msg.contains("announces 2 facets"),
        "{msg}"
    );
    let (loc, msg) = parse_error(
        b"solid x\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0\nendloop\n",
        Format::Stl,
        "a.stl",
    );
    assert_eq!(loc, Location::Line(6));
    assert!(msg.contains("'endloop' is not a number"), "{msg}");
}

// ---------------------------------------------------------------------------------------------
// Files on disk

#[test]
fn every_format_round_trips_through_a_file() {
    let dir = tempfile::tempdir().unwrap();
    let mut mesh = SurfaceMesh::with_markers(
        vec![[0.0; 3], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
        vec![[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]],
        vec![0, 11, 11, 12],
    )
    .unwrap();
    mesh.marker_table.insert(11, "PSD", None);
    let before = mesh.clone();
    for ext in ["off", "obj", "ply", "stl"] {
        let path = dir.path().join(format!("tet.{ext}"));
        io::write(&mesh, &path, &WriteOptions::default()).unwrap();
        let back = io::read(&path).unwrap();
        assert_eq!(back.markers, mesh.markers, "{ext}");
        if ext == "stl" {
            // Welding numbers vertices in order of first use.
            assert_eq!(corners_f32(&back), corners_f32(&mesh));
        } else {
            assert_eq!(back, mesh, "{ext}");
        }
    }
    assert_eq!(mesh, before, "writing must not change the mesh");
}

// ---------------------------------------------------------------------------------------------
// Random meshes

fn coordinate() -> impl Strategy<Value = f64> {
    prop_oneof![
        3 => -10.0f64..10.0,
        1 => prop::num::f64::POSITIVE
            | prop::num::f64::NEGATIVE
            | prop::num::f64::NORMAL
            | prop::num::f64::SUBNORMAL
            | prop::num::f64::ZERO,
        1 => Just(0.1),
        1 => Just(-0.0),
    ]
}

fn name() -> impl Strategy<Value = String> {
    "[A-Za-z_][A-Za-z0-9_]{0,10}"
}

fn mesh() -> impl Strategy<Value = SurfaceMesh> {
    (1usize..30)
        .prop_flat_map(|n| {
            (
                prop::collection::vec([coordinate(), coordinate(), coordinate()], n),
                prop::collection::vec(([0..n as u32, 0..n as u32, 0..n as u32], -3i32..12), 0..40),
                prop::collection::vec((-3i32..12, name()), 0..5),
            )
        })
        .prop_map(|(positions, faces, names)| {
            let (faces, markers): (Vec<[u32; 3]>, Vec<i32>) = faces.into_iter().unzip();
            let mut mesh = SurfaceMesh::with_markers(positions, faces, markers).unwrap();
            for (id, name) in names {
                mesh.marker_table.insert(id, name, None);
            }
            mesh
        })
}

fn assert_exact(back: &SurfaceMesh, mesh: &SurfaceMesh, what: &str) {
    assert_eq!(
        position_bits(back),
        position_bits(mesh),
        "{what}: positions"
    );
    assert_eq!(back.faces, mesh.faces, "{what}: faces");
    assert_eq!(back.markers, mesh.markers, "{what}: markers");
    assert_eq!(back.marker_table, mesh.marker_table, "{what}: table");
}

/// The corners of every face, in single precision.
fn corners_f32(mesh: &SurfaceMesh) -> Vec<[[f32; 3]; 3]> {
    (0..mesh.n_faces())
        .map(|f| mesh.triangle(f).map(|p| p.map(|x| x as f32)))
        .collect()
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 200, ..ProptestConfig::default() })]

    #[test]
    fn ply_round_trips_bit_exactly(mesh in mesh()) {
        for encoding in [PlyEncoding::BinaryLittleEndian, PlyEncoding::BinaryBigEndian, PlyEncoding::Ascii] {
            let bytes = bytes_of(&mesh, Format::Ply, ply(encoding));
            let back = ok(&bytes, Format::Ply, "r.ply");
            assert_exact(&back, &mesh, &format!("{encoding:?}"));
        }
    }

    #[test]
    fn obj_round_trips_exactly(mesh in mesh()) {
        let back = ok(&bytes_of(&mesh, Format::Obj, WriteOptions::default()), Format::Obj, "r.obj");
        assert_exact(&back, &mesh, "obj");
    }

    #[test]
    fn off_round_trips_exactly(mesh in mesh()) {
        let back = ok(&bytes_of(&mesh, Format::Off, WriteOptions::default()), Format::Off, "r.off");
        assert_exact(&back, &mesh, "off");
    }

    #[test]
    fn stl_round_trips_geometry_in_single_precision(mesh in mesh()) {
        for encoding in [StlEncoding::Binary, StlEncoding::Ascii] {
            let back = ok(&bytes_of(&mesh, Format::Stl, stl(encoding)), Format::Stl, "r.stl");
            prop_assert_eq!(corners_f32(&back), corners_f32(&mesh), "{:?}", encoding);
            match encoding {
                StlEncoding::Binary if mesh.markers.iter().all(|&m| m >= 0) => {
                    prop_assert_eq!(&back.markers, &mesh.markers);
                }
                StlEncoding::Binary => prop_assert!(back.markers.iter().all(|&m| m == 0)),
                StlEncoding::Ascii => {
                    // Unnamed ids come back as they were; named ones keep their name.
                    for (b, m) in back.markers.iter().zip(&mesh.markers) {
                        match mesh.marker_table.name_of(*m) {
                            Some(name) => prop_assert_eq!(back.marker_table.name_of(*b), Some(name)),
                            None => prop_assert_eq!(b, m),
                        }
                    }
                }
            }
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Readers never panic

const FORMATS: [(Format, &str); 4] = [
    (Format::Off, "fuzz/input.off"),
    (Format::Obj, "fuzz/input.obj"),
    (Format::Ply, "fuzz/input.ply"),
    (Format::Stl, "fuzz/input.stl"),
];

/// Reading may fail, but only with a parse error that names the file.
fn check_no_panic(bytes: &[u8], format: Format, name: &str) {
    match io::read_bytes(bytes, format, Path::new(name)) {
        Ok(mesh) => {
            assert!(
                mesh.check_indices().is_ok(),
                "reader returned a broken mesh"
            );
        }
        Err(e @ Error::Parse { .. }) => {
            assert!(e.to_string().contains(name), "{e}");
        }
        Err(e) => panic!("unexpected error kind: {e}"),
    }
}

/// Valid files of every kind the readers know, as seeds for damage.
fn seeds() -> Vec<(Format, &'static str, Vec<u8>)> {
    let mut mesh = SurfaceMesh::with_markers(
        vec![
            [0.0; 3],
            [1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [0.0, 0.0, 1.0],
            [1e-300, -5e300, 0.5],
        ],
        vec![[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3], [4, 0, 1]],
        vec![0, 11, 11, 12, 3],
    )
    .unwrap();
    mesh.marker_table.insert(11, "PSD", None);
    let mut out = Vec::new();
    for (format, name) in FORMATS {
        out.push((
            format,
            name,
            bytes_of(&mesh, format, WriteOptions::default()),
        ));
    }
    out.push((
        Format::Ply,
        "fuzz/a.ply",
        bytes_of(&mesh, Format::Ply, ply(PlyEncoding::Ascii)),
    ));
    out.push((Format::Ply, "fuzz/be.ply", odd_binary_ply(true)));
    out.push((Format::Ply, "fuzz/le.ply", odd_binary_ply(false)));
    out.push((
        Format::Stl,
        "fuzz/a.stl",
        bytes_of(&mesh, Format::Stl, stl(StlEncoding::Ascii)),
    ));
    out.push((Format::Stl, "fuzz/two.stl", TWO_SOLIDS.to_vec()));
    out
}

/// Text made of the words the readers look for.
fn wordy(words: &'static [&'static str]) -> impl Strategy<Value = Vec<u8>> {
    prop::collection::vec(prop::sample::select(words), 0..200).prop_map(|w| w.concat().into_bytes())
}

const WORDS: &[&str] = &[
    " ",
    " ",
    "\n",
    "\n",
    "\r\n",
    "\t",
    "#",
    "\\\n",
    "0",
    "1",
    "2",
    "3",
    "4",
    "-1",
    "-2",
    "7",
    "0.5",
    "1e308",
    "1e-320",
    "nan",
    "-inf",
    "99999999999",
    "18446744073709551616",
    "/",
    "//",
    "OFF",
    "COFF",
    "4OFF",
    "v",
    "f",
    "g",
    "o",
    "usemtl",
    "marker_3",
    "vt",
    "ply",
    "format",
    "ascii",
    "binary_little_endian",
    "binary_big_endian",
    "1.0",
    "element",
    "vertex",
    "face",
    "property",
    "list",
    "uchar",
    "int",
    "float",
    "double",
    "x",
    "y",
    "z",
    "vertex_indices",
    "marker",
    "end_header",
    "comment",
    "cellmesh-marker",
    "solid",
    "facet",
    "normal",
    "outer",
    "loop",
    "endloop",
    "endfacet",
    "endsolid",
    "\u{e9}",
    "\u{ff}",
];

proptest! {
    #![proptest_config(ProptestConfig { cases: 300, ..ProptestConfig::default() })]

    #[test]
    fn random_bytes_never_panic(bytes in prop::collection::vec(any::<u8>(), 0..600)) {
        for (format, name) in FORMATS {
            check_no_panic(&bytes, format, name);
        }
    }

    #[test]
    fn random_words_never_panic(text in wordy(WORDS)) {
        for (format, name) in FORMATS {
            check_no_panic(&text, format, name);
        }
    }

    #[test]
    fn damaged_files_never_panic(
        which in any::<prop::sample::Index>(),
        cut in any::<prop::sample::Index>(),
        flips in prop::collection::vec((any::<prop::sample::Index>(), any::<u8>()), 0..6),
        truncate in any::<bool>(),
    ) {
        let seeds = seeds();
        let (format, name, mut bytes) = seeds[which.index(seeds.len())].clone();
        for (at, value) in flips {
            let i = at.index(bytes.len());
            bytes[i] = value;
        }
        if truncate {
            bytes.truncate(cut.index(bytes.len() + 1));
        }
        check_no_panic(&bytes, format, name);
    }
}

// ---------------------------------------------------------------------------------------------
// OBJ polygons: concave ones are cut by ear clipping, never fanned into overlapping faces

fn tri_area(m: &SurfaceMesh, f: usize) -> f64 {
    let [a, b, c] = m.triangle(f);
    let u = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
    let v = [c[0] - a[0], c[1] - a[1], c[2] - a[2]];
    let n = [
        u[1] * v[2] - u[2] * v[1],
        u[2] * v[0] - u[0] * v[2],
        u[0] * v[1] - u[1] * v[0],
    ];
    0.5 * (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt()
}

/// Signed normal of a face (not normalised).
fn face_normal(m: &SurfaceMesh, f: usize) -> [f64; 3] {
    let [a, b, c] = m.triangle(f);
    let u = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
    let v = [c[0] - a[0], c[1] - a[1], c[2] - a[2]];
    [
        u[1] * v[2] - u[2] * v[1],
        u[2] * v[0] - u[0] * v[2],
        u[0] * v[1] - u[1] * v[0],
    ]
}

#[test]
fn obj_concave_polygons_are_ear_clipped() {
    // an arrow-head quad with a reflex corner at (1, 1): the fan from its first corner (2, 0)
    // goes outside the quad; and an L-shaped hexagon whose third corner is reflex
    let text = b"v 0 0 0\nv 2 0 0\nv 1 1 0\nv 1 3 0\n\
        g quad\nf 2 3 4 1\n\
        v 0 0 5\nv 1 0 5\nv 1 1 5\nv 3 1 5\nv 3 3 5\nv 0 3 5\n\
        g ell\nf 5 6 7 8 9 10\n\
        g convex\nf 1 2 4\n";
    let mut m = ok(text, Format::Obj, "concave.obj");
    assert_eq!(m.n_faces(), 2 + 4 + 1);
    assert_eq!(m.markers, vec![1, 1, 2, 2, 2, 2, 3]);
    // polygon areas by the shoelace formula
    let quad = [[2.0, 0.0], [1.0, 1.0], [1.0, 3.0], [0.0, 0.0]];
    let shoelace = |p: &[[f64; 2]]| {
        (0..p.len())
            .map(|i| {
                let (a, b) = (p[i], p[(i + 1) % p.len()]);
                a[0] * b[1] - a[1] * b[0]
            })
            .sum::<f64>()
            .abs()
            / 2.0
    };
    let quad_area = shoelace(&quad);
    let got: f64 = (0..2).map(|f| tri_area(&m, f)).sum();
    assert!(
        (got - quad_area).abs() < 1e-12,
        "quad: triangles {got} vs polygon {quad_area}"
    );
    let ell = [
        [0.0, 0.0],
        [1.0, 0.0],
        [1.0, 1.0],
        [3.0, 1.0],
        [3.0, 3.0],
        [0.0, 3.0],
    ];
    let ell_area = shoelace(&ell);
    let got: f64 = (2..6).map(|f| tri_area(&m, f)).sum();
    assert!(
        (got - ell_area).abs() < 1e-12,
        "ell: triangles {got} vs polygon {ell_area}"
    );
    // every triangle keeps the polygon's orientation (+z here) and uses only its corners
    for f in 0..6 {
        assert!(
            face_normal(&m, f)[2] > 0.0,
            "face {f} {:?} is flipped",
            m.faces[f]
        );
    }
    assert!(m.faces[..2].iter().flatten().all(|&v| v < 4));
    assert!(m.faces[2..6]
        .iter()
        .flatten()
        .all(|&v| (4..10).contains(&v)));
    assert_eq!(m.faces[6], [0, 1, 3]);
    // no two faces of one polygon overlap (exact test, MeshLab's rules)
    m.faces.truncate(6);
    m.markers.truncate(6);
    assert!(cellmesh_core::algo::intersection::self_intersecting_faces(&m).is_empty());
}

#[test]
fn obj_convex_polygons_keep_the_fan() {
    let text = b"v 0 0 0\nv 1 0 0\nv 2 1 0\nv 1 2 0\nv 0 1 0\nf 1 2 3 4 5\n";
    let m = ok(text, Format::Obj, "convex.obj");
    assert_eq!(m.faces, vec![[0, 1, 2], [0, 2, 3], [0, 3, 4]]);
    // a self-crossing "bow tie" keeps the fan too (there is no proper triangulation)
    let text = b"v 0 0 0\nv 1 1 0\nv 1 0 0\nv 0 1 0\nf 1 2 3 4\n";
    let m = ok(text, Format::Obj, "bowtie.obj");
    assert_eq!(m.faces, vec![[0, 1, 2], [0, 2, 3]]);
    // forward references: the polygon is triangulated once its corners are known
    let text = b"f 2 3 4 1\nv 0 0 0\nv 2 0 0\nv 1 1 0\nv 1 3 0\n";
    let m = ok(text, Format::Obj, "forward.obj");
    let got: f64 = (0..2).map(|f| tri_area(&m, f)).sum();
    assert!((got - 2.0).abs() < 1e-12, "{got}");
}

#[test]
fn obj_wallhole_polygons_do_not_overlap() {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/trimesh/wallhole.obj");
    if !p.exists() {
        eprintln!("skipping: {} not found", p.display());
        return;
    }
    let m = io::read(&p).unwrap();
    let bytes = std::fs::read(&p).unwrap();
    // continuation lines joined
    let text = String::from_utf8_lossy(&bytes)
        .replace("\\\r\n", " ")
        .replace("\\\n", " ");
    // the area of each polygon (half the length of its Newell normal) is the sum of its triangles
    let mut f = 0;
    for line in text.lines() {
        let mut tok = line.split_whitespace();
        if tok.next() != Some("f") {
            continue;
        }
        let corners: Vec<usize> = tok
            .map(|t| t.split('/').next().unwrap().parse::<usize>().unwrap() - 1)
            .collect();
        let mut n = [0.0; 3];
        for i in 0..corners.len() {
            let a = m.positions[corners[i]];
            let b = m.positions[corners[(i + 1) % corners.len()]];
            n[0] += a[1] * b[2] - a[2] * b[1];
            n[1] += a[2] * b[0] - a[0] * b[2];
            n[2] += a[0] * b[1] - a[1] * b[0];
        }
        let polygon_area = 0.5 * (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
        let k = corners.len() - 2;
        let sum: f64 = (f..f + k).map(|g| tri_area(&m, g)).sum();
        assert!(
            (sum - polygon_area).abs() <= 1e-9 * polygon_area.max(1.0),
            "polygon {corners:?}: triangles {sum} vs polygon {polygon_area}"
        );
        f += k;
    }
    assert_eq!(f, m.n_faces());
}
