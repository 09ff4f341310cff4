//! Robustness of the mesh readers (VTK, PLY, OBJ, STL, OFF) against malformed input: huge
//! declared counts, NaN/Inf coordinates, out-of-range and negative face indices, polygons with
//! fewer or more than three corners, and generated files whose headers, counts and indices are
//! drawn at random. Every outcome is `Ok` with a mesh whose indices are in range, or a typed
//! error; through a path the error names the file.

use std::time::Instant;

use lapshape::io::mesh::{read_mesh_bytes, read_mesh_with};
use lapshape::io::{MeshFormat, ReadLimits};
use lapshape::ErrorKind;
use proptest::prelude::*;

const LIMITS: ReadLimits = ReadLimits { max_bytes: 1 << 24 };

fn err(bytes: &[u8], fmt: MeshFormat) -> lapshape::Error {
    match read_mesh_bytes(bytes, fmt, &LIMITS) {
        Ok(f) => panic!(
            "{fmt:?} should be rejected, read {} vertices {} faces",
            f.mesh.n_vertices(),
            f.mesh.n_faces()
        ),
        Err(e) => e,
    }
}

fn assert_kind(e: &lapshape::Error, kinds: &[ErrorKind], words: &[&str]) {
    assert!(kinds.contains(&e.kind()), "kind {:?}: {e}", e.kind());
    let m = e.message().to_lowercase();
    assert!(
        words.iter().any(|w| m.contains(&w.to_lowercase())),
        "message should mention one of {words:?}: {e}"
    );
}

/// A valid result must be internally consistent.
fn check_ok(f: &lapshape::io::mesh::MeshFile) {
    let n = f.mesh.n_vertices();
    assert!(f.mesh.positions().iter().all(|p| p.is_finite()));
    assert!(f.mesh.faces().iter().flatten().all(|&v| (v as usize) < n));
}

const TET_POINTS: &str = "0 0 0\n1 0 0\n0 1 0\n0 0 1\n";

fn vtk_ascii(points: &str, n_points: &str, polys: &str) -> Vec<u8> {
    format!("# vtk DataFile Version 3.0\nt\nASCII\nDATASET POLYDATA\nPOINTS {n_points} float\n{points}{polys}")
        .into_bytes()
}

fn ply_ascii(n_vertex: &str, n_face: &str, body: &str) -> Vec<u8> {
    format!(
        "ply\nformat ascii 1.0\nelement vertex {n_vertex}\nproperty float x\nproperty float y\nproperty float z\nelement face {n_face}\nproperty list uchar int vertex_indices\nend_header\n{body}"
    )
    .into_bytes()
}

#[test]
fn huge_declared_counts_are_rejected_fast() {
    let t = Instant::now();
    let cases: Vec<(MeshFormat, Vec<u8>)> = vec![
        (
            MeshFormat::Vtk,
            vtk_ascii("0 0 0\n", "1000000000000", ""),
        ),
        (
            MeshFormat::Vtk,
            b"# vtk DataFile Version 3.0\nt\nBINARY\nDATASET POLYDATA\nPOINTS 1000000000000 float\n\0\0\0\0".to_vec(),
        ),
        (
            MeshFormat::Vtk,
            vtk_ascii(TET_POINTS, "4", "POLYGONS 1000000000000 4000000000000\n3 0 1 2\n"),
        ),
        (MeshFormat::Ply, ply_ascii("1000000000000", "0", "0 0 0\n")),
        (MeshFormat::Ply, ply_ascii("4", "1000000000000", TET_POINTS)),
        (
            MeshFormat::Ply,
            b"ply\nformat binary_little_endian 1.0\nelement vertex 1000000000000\nproperty float x\nproperty float y\nproperty float z\nend_header\n\0\0\0\0".to_vec(),
        ),
        (MeshFormat::Off, b"OFF\n1000000000000 1 0\n0 0 0\n".to_vec()),
        (MeshFormat::Off, format!("OFF\n4 1000000000000 0\n{TET_POINTS}").into_bytes()),
        // Binary STL: 80-byte header and a triangle count of 2^32 - 1.
        (MeshFormat::Stl, {
            let mut b = vec![0u8; 80];
            b.extend_from_slice(&u32::MAX.to_le_bytes());
            b.extend_from_slice(&[0u8; 50]);
            b
        }),
    ];
    for (fmt, b) in &cases {
        let e = err(b, *fmt);
        assert!(
            matches!(e.kind(), ErrorKind::TooLarge | ErrorKind::Format),
            "{fmt:?}: {e}"
        );
    }
    assert!(t.elapsed().as_secs_f64() < 1.0, "{:?}", t.elapsed());
}

#[test]
fn non_finite_coordinates_are_invalid_mesh() {
    for bad in ["nan", "inf", "-inf", "1e999"] {
        let pts = format!("0 0 0\n1 {bad} 0\n0 1 0\n0 0 1\n");
        let faces = "3 0 1 2\n3 0 1 3\n3 0 2 3\n3 1 2 3\n";
        let cases = [
            (MeshFormat::Vtk, vtk_ascii(&pts, "4", "POLYGONS 4 16\n3 0 2 1\n3 0 1 3\n3 0 3 2\n3 1 2 3\n")),
            (MeshFormat::Ply, ply_ascii("4", "4", &format!("{pts}{faces}"))),
            (MeshFormat::Off, format!("OFF\n4 4 0\n{pts}{faces}").into_bytes()),
            (
                MeshFormat::Obj,
                format!("v 0 0 0\nv 1 {bad} 0\nv 0 1 0\nf 1 2 3\n").into_bytes(),
            ),
            (
                MeshFormat::Stl,
                format!("solid s\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 {bad} 0\nvertex 0 1 0\nendloop\nendfacet\nendsolid s\n").into_bytes(),
            ),
        ];
        for (fmt, b) in cases {
            let e = err(&b, fmt);
            assert_kind(
                &e,
                &[ErrorKind::InvalidMesh, ErrorKind::Format],
                &["finite", "number", "not a"],
            );
        }
    }
}

#[test]
fn out_of_range_and_negative_indices_are_invalid_mesh() {
    for idx in ["4", "-1", "99999999999", "4294967296"] {
        let faces = format!("3 0 1 {idx}\n");
        let cases = [
            (
                MeshFormat::Vtk,
                vtk_ascii(TET_POINTS, "4", &format!("POLYGONS 1 4\n{faces}")),
            ),
            (
                MeshFormat::Ply,
                ply_ascii("4", "1", &format!("{TET_POINTS}{faces}")),
            ),
            (
                MeshFormat::Off,
                format!("OFF\n4 1 0\n{TET_POINTS}{faces}").into_bytes(),
            ),
        ];
        for (fmt, b) in cases {
            let e = err(&b, fmt);
            assert_kind(
                &e,
                &[ErrorKind::InvalidMesh, ErrorKind::Format],
                &["vertex", "index", "integer", "range"],
            );
        }
    }
    // OBJ: 1-based, 0 is invalid, negative counts back beyond the first vertex is invalid.
    for idx in ["0", "5", "-5", "99999999999"] {
        let b = format!("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 2 {idx}\n");
        let e = err(b.as_bytes(), MeshFormat::Obj);
        assert_kind(
            &e,
            &[ErrorKind::InvalidMesh, ErrorKind::Format],
            &["vertex", "index", "range"],
        );
    }
}

#[test]
fn faces_with_fewer_than_three_corners_are_rejected() {
    let cases = [
        (
            MeshFormat::Vtk,
            vtk_ascii(TET_POINTS, "4", "POLYGONS 1 3\n2 0 1\n"),
        ),
        (
            MeshFormat::Ply,
            ply_ascii("4", "1", &format!("{TET_POINTS}2 0 1\n")),
        ),
        (
            MeshFormat::Off,
            format!("OFF\n4 1 0\n{TET_POINTS}2 0 1\n").into_bytes(),
        ),
        (
            MeshFormat::Obj,
            b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2\n".to_vec(),
        ),
    ];
    for (fmt, b) in cases {
        let e = err(&b, fmt);
        assert_kind(
            &e,
            &[ErrorKind::InvalidMesh, ErrorKind::Format],
            &["corner", "3"],
        );
    }
}

#[test]
fn quads_are_fan_triangulated_with_a_warning() {
    let pts = "0 0 0\n1 0 0\n1 1 0\n0 1 0\n";
    let cases = [
        (
            MeshFormat::Vtk,
            vtk_ascii(pts, "4", "POLYGONS 1 5\n4 0 1 2 3\n"),
        ),
        (
            MeshFormat::Ply,
            ply_ascii("4", "1", &format!("{pts}4 0 1 2 3\n")),
        ),
        (
            MeshFormat::Off,
            format!("OFF\n4 1 0\n{pts}4 0 1 2 3\n").into_bytes(),
        ),
        (
            MeshFormat::Obj,
            b"v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3 4\n".to_vec(),
        ),
    ];
    for (fmt, b) in cases {
        let f = read_mesh_bytes(&b, fmt, &LIMITS).unwrap();
        assert_eq!(f.mesh.faces(), &[[0, 1, 2], [0, 2, 3]], "{fmt:?}");
        assert!(
            f.warnings.iter().any(|w| w.contains("fan")),
            "{fmt:?}: {:?}",
            f.warnings
        );
    }
}

#[test]
fn errors_through_a_path_name_the_file() {
    let dir = tempfile::tempdir().unwrap();
    for (name, b) in [
        (
            "nan.obj",
            b"v 0 0 nan\nv 1 0 0\nv 0 1 0\nf 1 2 3\n".to_vec(),
        ),
        (
            "idx.off",
            format!("OFF\n4 1 0\n{TET_POINTS}3 0 1 7\n").into_bytes(),
        ),
        ("huge.ply", ply_ascii("1000000000000", "0", "")),
        ("empty.vtk", Vec::new()),
        ("empty.stl", Vec::new()),
    ] {
        let p = dir.path().join(name);
        std::fs::write(&p, &b).unwrap();
        let e = read_mesh_with(&p, &LIMITS).unwrap_err();
        assert_eq!(e.path(), Some(p.as_path()));
        assert!(e.to_string().contains(name), "{e}");
    }
}

// ---------------------------------------------------------------------------------------------
// Generated files.

/// A text token that is sometimes a valid number and sometimes not.
fn num() -> impl Strategy<Value = String> {
    prop_oneof![
        6 => (-3.0f64..3.0).prop_map(|v| format!("{v}")),
        1 => prop::sample::select(vec!["nan", "inf", "-inf", "1e400", "", "x", "0x10", "--1", "1e", "\u{e9}"]).prop_map(String::from),
    ]
}

/// A count or index: small, sometimes negative, sometimes huge or malformed.
fn count() -> impl Strategy<Value = String> {
    prop_oneof![
        8 => (0i64..8).prop_map(|v| v.to_string()),
        1 => prop::sample::select(vec!["-1", "-100", "1000000000000", "18446744073709551616", "4294967295", "2147483648", "3.5", "", "a"]).prop_map(String::from),
    ]
}

fn points(n: usize) -> impl Strategy<Value = String> {
    prop::collection::vec((num(), num(), num()), n).prop_map(|v| {
        v.into_iter()
            .map(|(a, b, c)| format!("{a} {b} {c}\n"))
            .collect()
    })
}

fn polys() -> impl Strategy<Value = Vec<Vec<String>>> {
    prop::collection::vec(prop::collection::vec(count(), 0..6), 0..6)
}

fn poly_text(polys: &[Vec<String>], one_based: bool) -> String {
    polys
        .iter()
        .map(|p| {
            let idx: Vec<String> = p
                .iter()
                .map(|s| match (one_based, s.parse::<i64>()) {
                    (true, Ok(v)) => (v + 1).to_string(),
                    _ => s.clone(),
                })
                .collect();
            if one_based {
                format!("f {}\n", idx.join(" "))
            } else {
                format!("{} {}\n", p.len(), idx.join(" "))
            }
        })
        .collect()
}

fn read_any(b: &[u8], fmt: MeshFormat) {
    if let Ok(f) = read_mesh_bytes(b, fmt, &LIMITS) {
        check_ok(&f);
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 1500, failure_persistence: None, ..ProptestConfig::default() })]

    #[test]
    fn generated_vtk(np in count(), pts in points(4), ps in polys(), nf in count(), size in count(), kw in prop::sample::select(vec!["POLYGONS", "TRIANGLE_STRIPS", "LINES", "VERTICES"]), ty in prop::sample::select(vec!["float", "double", "int", "vtkIdType", "bogus"])) {
        let body = format!(
            "# vtk DataFile Version 3.0\nt\nASCII\nDATASET POLYDATA\nPOINTS {np} {ty}\n{pts}{kw} {nf} {size}\n{}",
            poly_text(&ps, false)
        );
        read_any(body.as_bytes(), MeshFormat::Vtk);
    }

    #[test]
    fn generated_ply(nv in count(), nf in count(), pts in points(4), ps in polys(), enc in prop::sample::select(vec!["ascii", "binary_little_endian", "binary_big_endian"]), cnt in prop::sample::select(vec!["uchar", "int", "uint", "char", "float"]), idx in prop::sample::select(vec!["int", "uint", "short", "uchar", "double"]), tail in prop::collection::vec(any::<u8>(), 0..64)) {
        let mut b = format!(
            "ply\nformat {enc} 1.0\nelement vertex {nv}\nproperty float x\nproperty float y\nproperty float z\nelement face {nf}\nproperty list {cnt} {idx} vertex_indices\nend_header\n"
        ).into_bytes();
        if enc == "ascii" {
            b.extend_from_slice(pts.as_bytes());
            b.extend_from_slice(poly_text(&ps, false).as_bytes());
        } else {
            b.extend_from_slice(&tail);
        }
        read_any(&b, MeshFormat::Ply);
    }

    #[test]
    fn generated_off(nv in count(), nf in count(), pts in points(4), ps in polys(), head in prop::sample::select(vec!["OFF", "COFF", "NOFF", "OFF BINARY", "", "4OFF"])) {
        let b = format!("{head}\n{nv} {nf} 0\n{pts}{}", poly_text(&ps, false));
        read_any(b.as_bytes(), MeshFormat::Off);
    }

    #[test]
    fn generated_obj(pts in points(4), ps in polys(), extra in prop::sample::select(vec!["", "vt 0 0\n", "vn 0 0 1\n", "f 1/1/1 2//2 3/3\n", "f -1 -2 -3\n", "o x\ng y\nusemtl m\n", "f 1/x 2 3\n"])) {
        let v: String = pts.lines().map(|l| format!("v {l}\n")).collect();
        let b = format!("{v}{extra}{}", poly_text(&ps, true));
        read_any(b.as_bytes(), MeshFormat::Obj);
    }

    #[test]
    fn generated_binary_stl(n in prop_oneof![0u32..6, Just(u32::MAX), Just(1u32 << 31)], tris in prop::collection::vec(prop::collection::vec(any::<f32>(), 12), 0..6), solid in any::<bool>()) {
        let mut b = vec![0u8; 80];
        if solid { b[..5].copy_from_slice(b"solid"); }
        b.extend_from_slice(&n.to_le_bytes());
        for t in &tris {
            for v in t { b.extend_from_slice(&v.to_le_bytes()); }
            b.extend_from_slice(&[0, 0]);
        }
        read_any(&b, MeshFormat::Stl);
    }

    #[test]
    fn random_bytes_never_panic(fmt in prop::sample::select(vec![MeshFormat::Vtk, MeshFormat::Ply, MeshFormat::Obj, MeshFormat::Stl, MeshFormat::Off]), junk in prop::collection::vec(any::<u8>(), 0..300), prefix in prop::sample::select(vec!["", "# vtk DataFile Version 3.0\nx\nBINARY\nDATASET POLYDATA\n", "ply\nformat binary_big_endian 1.0\n", "OFF\n", "solid ", "v "])) {
        let mut b = prefix.as_bytes().to_vec();
        b.extend_from_slice(&junk);
        read_any(&b, fmt);
    }
}
