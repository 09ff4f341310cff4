//! Mesh IO acceptance tests: the shipped femur files, writer → reader round trips of every format
//! and encoding, point data, and typed errors on bad input.

use std::path::{Path, PathBuf};

use glam::DVec3;
use lapshape::io::mesh::{
    read_mesh, read_mesh_with, write_mesh, write_mesh_with, MeshWriteOptions, PointData,
};
use lapshape::io::ply::PlyEncoding;
use lapshape::io::vtk::VtkEncoding;
use lapshape::io::ReadLimits;
use lapshape::shapes::{icosphere, torus};
use lapshape::{ErrorKind, Mesh};

fn data(name: &str) -> PathBuf {
    Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../data/statismo-femur"
    ))
    .join(name)
}

fn femur1() -> Mesh {
    read_mesh(&data("VSD001_femur.vtk")).unwrap()
}

fn landmarks(name: &str) -> Vec<DVec3> {
    std::fs::read_to_string(data(name))
        .unwrap()
        .lines()
        .filter(|l| !l.trim().is_empty())
        .map(|l| {
            let v: Vec<f64> = l
                .split(',')
                .skip(1)
                .map(|s| s.trim().parse().unwrap())
                .collect();
            DVec3::new(v[0], v[1], v[2])
        })
        .collect()
}

#[test]
fn femur_counts_bbox_and_landmarks() {
    let m = femur1();
    assert_eq!((m.n_vertices(), m.n_faces()), (18_934, 37_864));
    let m2 = read_mesh(&data("VSD002_femur.vtk")).unwrap();
    assert_eq!((m2.n_vertices(), m2.n_faces()), (18_008, 36_012));

    let (lo, hi) = m.bounding_box().unwrap();
    let size = hi - lo;
    for (got, want) in size.to_array().iter().zip([170.0, 84.0, 472.0]) {
        assert!((got - want).abs() <= 2.0, "bbox {size:?} vs 170×84×472");
    }
    // Landmarks are measured independently of the mesh; wrong endianness or a misread stride
    // would put every vertex far from them.
    for (m, lm) in [(&m, "VSD001-lm.csv"), (&m2, "VSD002-lm.csv")] {
        let lms = landmarks(lm);
        assert_eq!(lms.len(), 4);
        for l in lms {
            let d = m
                .positions()
                .iter()
                .map(|p| p.distance(l))
                .fold(f64::INFINITY, f64::min);
            assert!(
                d < 2.0,
                "{lm}: landmark {l:?} is {d} mm from the nearest vertex"
            );
        }
    }
    // The femur is a closed surface with outward winding: positive enclosed volume ~599 cm³.
    let vol = lapshape::mesh::moments::signed_volume(&m);
    assert!((vol / 1000.0 - 599.0).abs() < 10.0, "volume {vol}");
}

fn shapes() -> Vec<(&'static str, Mesh)> {
    vec![
        ("icosphere", icosphere(3, 12.5, DVec3::new(1.25, -3.0, 7.1))),
        (
            "torus",
            torus(20.0, 6.5, 24, 12, DVec3::new(-4.0, 0.3, 2.0)),
        ),
        ("femur", femur1()),
    ]
}

fn write_read(dir: &Path, name: &str, mesh: &Mesh, opts: MeshWriteOptions) -> Mesh {
    let p = dir.join(name);
    write_mesh_with(&p, mesh, &PointData::default(), &opts).unwrap();
    read_mesh(&p).unwrap()
}

#[test]
fn exact_round_trips_keep_order_positions_and_faces() {
    let dir = tempfile::tempdir().unwrap();
    let encodings: Vec<(&str, MeshWriteOptions)> = vec![
        ("vtk", MeshWriteOptions::default()),
        (
            "vtk",
            MeshWriteOptions {
                vtk: VtkEncoding::Ascii,
                ..Default::default()
            },
        ),
        ("ply", MeshWriteOptions::default()),
        (
            "ply",
            MeshWriteOptions {
                ply: PlyEncoding::BinaryBigEndian,
                ..Default::default()
            },
        ),
        (
            "ply",
            MeshWriteOptions {
                ply: PlyEncoding::Ascii,
                ..Default::default()
            },
        ),
        ("obj", MeshWriteOptions::default()),
        ("off", MeshWriteOptions::default()),
    ];
    for (shape, mesh) in shapes() {
        for (i, (ext, opts)) in encodings.iter().enumerate() {
            let back = write_read(dir.path(), &format!("{shape}{i}.{ext}"), &mesh, *opts);
            // Doubles (binary) and shortest round-trip decimals (text) are exact: tolerance 0.
            assert_eq!(back.positions(), mesh.positions(), "{shape} {ext} {opts:?}");
            assert_eq!(back.faces(), mesh.faces(), "{shape} {ext} {opts:?}");
        }
    }
    // Binary formats are byte-identical when written twice (deterministic output).
    let m = icosphere(2, 1.0, DVec3::ZERO);
    for ext in ["vtk", "ply", "stl"] {
        let (a, b) = (
            dir.path().join(format!("a.{ext}")),
            dir.path().join(format!("b.{ext}")),
        );
        write_mesh(&a, &m, &PointData::default()).unwrap();
        write_mesh(&b, &m, &PointData::default()).unwrap();
        assert_eq!(std::fs::read(a).unwrap(), std::fs::read(b).unwrap());
    }
}

#[test]
fn stl_round_trip_same_geometry_after_merge() {
    let dir = tempfile::tempdir().unwrap();
    for (shape, mesh) in shapes() {
        let p = dir.path().join(format!("{shape}.stl"));
        write_mesh(&p, &mesh, &PointData::default()).unwrap();
        assert_eq!(
            std::fs::metadata(&p).unwrap().len(),
            84 + 50 * mesh.n_faces() as u64
        );
        let f = read_mesh_with(&p, &ReadLimits::default()).unwrap();
        assert_eq!(f.warnings.len(), 1);
        assert!(f.warnings[0].contains("no vertex order"));
        let back = f.mesh;
        let round = |p: DVec3| DVec3::new(p.x as f32 as f64, p.y as f32 as f64, p.z as f32 as f64);
        // Positions: the same set, to float32 precision.
        let key = |p: &DVec3| [p.x.to_bits(), p.y.to_bits(), p.z.to_bits()];
        let mut want: Vec<_> = mesh.positions().iter().map(|&p| key(&round(p))).collect();
        want.sort();
        want.dedup();
        let mut got: Vec<_> = back.positions().iter().map(key).collect();
        got.sort();
        assert_eq!(got, want, "{shape}: merged position set");
        // Faces: same count, and each face has the same corners as the written one.
        assert_eq!(back.n_faces(), mesh.n_faces());
        for (fa, fb) in mesh.faces().iter().zip(back.faces()) {
            for k in 0..3 {
                assert_eq!(
                    round(mesh.positions()[fa[k] as usize]),
                    back.positions()[fb[k] as usize]
                );
            }
        }
        // Vertex order is that of first occurrence in the face list.
        let mut seen = vec![false; back.n_vertices()];
        let mut next = 0u32;
        for f in back.faces() {
            for &v in f {
                if !seen[v as usize] {
                    assert_eq!(v, next, "{shape}: first-occurrence numbering");
                    seen[v as usize] = true;
                    next += 1;
                }
            }
        }
    }
}

#[test]
fn point_data_round_trips_through_vtk_and_ply() {
    let dir = tempfile::tempdir().unwrap();
    let mesh = torus(10.0, 3.0, 16, 8, DVec3::new(0.5, 0.25, -1.0));
    let pd = PointData::default()
        .with_scalars("height", mesh.positions().iter().map(|p| p.z).collect())
        .with_scalars(
            "index",
            (0..mesh.n_vertices()).map(|i| i as f64 / 3.0).collect(),
        )
        .with_vectors("normal", mesh.vertex_normals());
    let opts = [
        ("vtk", MeshWriteOptions::default()),
        (
            "vtk",
            MeshWriteOptions {
                vtk: VtkEncoding::Ascii,
                ..Default::default()
            },
        ),
        ("ply", MeshWriteOptions::default()),
        (
            "ply",
            MeshWriteOptions {
                ply: PlyEncoding::BinaryBigEndian,
                ..Default::default()
            },
        ),
        (
            "ply",
            MeshWriteOptions {
                ply: PlyEncoding::Ascii,
                ..Default::default()
            },
        ),
    ];
    for (i, (ext, o)) in opts.iter().enumerate() {
        let p = dir.path().join(format!("pd{i}.{ext}"));
        write_mesh_with(&p, &mesh, &pd, o).unwrap();
        let f = read_mesh_with(&p, &ReadLimits::default()).unwrap();
        assert_eq!(f.mesh, mesh);
        assert_eq!(f.point_data, pd, "{ext} {o:?}");
    }
    // Formats without point data ignore it.
    let p = dir.path().join("pd.obj");
    write_mesh(&p, &mesh, &pd).unwrap();
    assert!(read_mesh_with(&p, &ReadLimits::default())
        .unwrap()
        .point_data
        .is_empty());
}

fn write_bytes(dir: &Path, name: &str, bytes: &[u8]) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, bytes).unwrap();
    p
}

fn expect_err(p: &Path, kind: ErrorKind) -> String {
    let e = read_mesh(p).unwrap_err();
    let msg = e.to_string();
    assert_eq!(e.kind(), kind, "{msg}");
    let name = p.file_name().unwrap().to_str().unwrap();
    assert!(msg.contains(name), "message {msg:?} lacks the file name");
    msg
}

#[test]
fn bad_input_gives_typed_errors_naming_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let femur = std::fs::read(data("VSD001_femur.vtk")).unwrap();

    // Truncated binary file: the declared sizes exceed the bytes left.
    let p = write_bytes(d, "trunc.vtk", &femur[..femur.len() / 2]);
    expect_err(&p, ErrorKind::TooLarge);
    // Truncated just inside the last cell: still caught before reading.
    let p = write_bytes(d, "trunc2.vtk", &femur[..femur.len() - 3]);
    expect_err(&p, ErrorKind::TooLarge);
    // Truncated text mid-record.
    let p = write_bytes(d, "trunc.off", b"OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1");
    expect_err(&p, ErrorKind::Format);
    let p = write_bytes(
        d,
        "trunc.stl",
        b"solid x\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\n",
    );
    expect_err(&p, ErrorKind::Format);

    // Wrong magic / header.
    let mut bad = femur.clone();
    bad[2] = b'x';
    expect_err(&write_bytes(d, "magic.vtk", &bad), ErrorKind::Format);
    expect_err(
        &write_bytes(d, "magic.ply", b"plx\nformat ascii 1.0\nend_header\n"),
        ErrorKind::Format,
    );
    expect_err(
        &write_bytes(d, "magic.off", b"OFX\n0 0 0\n"),
        ErrorKind::Format,
    );
    expect_err(&write_bytes(d, "magic.stl", b"hello"), ErrorKind::Format);
    let p = write_bytes(
        d,
        "dataset.vtk",
        b"# vtk DataFile Version 3.0\nx\nASCII\nDATASET UNSTRUCTURED_GRID\n",
    );
    assert!(expect_err(&p, ErrorKind::Format).contains("POLYDATA"));
    // Non-UTF-8 header text.
    expect_err(
        &write_bytes(
            d,
            "utf.ply",
            b"ply\nformat ascii 1.0\ncomment \xff\xfe\nend_header\n",
        ),
        ErrorKind::Format,
    );

    // Counts exceeding the file, rejected before allocating.
    let p = write_bytes(
        d,
        "count.vtk",
        b"# vtk DataFile Version 3.0\nx\nBINARY\nDATASET POLYDATA\nPOINTS 1000000000000 float\n\0\0\0\0",
    );
    expect_err(&p, ErrorKind::TooLarge);
    let p = write_bytes(d, "count.off", b"OFF\n100000 1 0\n0 0 0\n");
    expect_err(&p, ErrorKind::TooLarge);
    let p = write_bytes(
        d,
        "count.ply",
        b"ply\nformat binary_little_endian 1.0\nelement vertex 1000000000000\nproperty float x\n\
          property float y\nproperty float z\nend_header\n",
    );
    expect_err(&p, ErrorKind::TooLarge);
    let mut stl = vec![0u8; 84];
    stl[80..84].copy_from_slice(&1000u32.to_le_bytes());
    expect_err(&write_bytes(d, "count.stl", &stl), ErrorKind::TooLarge);
    // The memory cap applies on its own.
    let e = read_mesh_with(
        &data("VSD001_femur.vtk"),
        &ReadLimits { max_bytes: 100_000 },
    )
    .unwrap_err();
    assert_eq!(e.kind(), ErrorKind::TooLarge);

    // Out-of-range and negative face indices name the face.
    let p = write_bytes(
        d,
        "index.vtk",
        b"# vtk DataFile Version 3.0\nx\nASCII\nDATASET POLYDATA\nPOINTS 3 float\n0 0 0 1 0 0 0 1 0\n\
          POLYGONS 2 8\n3 0 1 2\n3 0 1 3\n",
    );
    assert!(expect_err(&p, ErrorKind::InvalidMesh).contains("face 1"));
    let p = write_bytes(
        d,
        "index.off",
        b"OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 -1 2\n",
    );
    assert!(expect_err(&p, ErrorKind::InvalidMesh).contains("face 0"));
    let p = write_bytes(
        d,
        "index.obj",
        b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\nf 1 2 4\n",
    );
    assert!(expect_err(&p, ErrorKind::InvalidMesh).contains("face 1"));
    let p = write_bytes(d, "neg.obj", b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf -1 -2 -4\n");
    assert!(expect_err(&p, ErrorKind::InvalidMesh).contains("face 0"));
    let p = write_bytes(d, "zero.obj", b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 0 1 2\n");
    expect_err(&p, ErrorKind::InvalidMesh);

    // Non-finite coordinates.
    let p = write_bytes(d, "nan.obj", b"v 0 0 0\nv nan 0 0\nv 0 1 0\nf 1 2 3\n");
    assert!(expect_err(&p, ErrorKind::InvalidMesh).contains("vertex 1"));
    let p = write_bytes(
        d,
        "inf.off",
        b"OFF\n3 1 0\n0 0 0\n1 inf 0\n0 1 0\n3 0 1 2\n",
    );
    expect_err(&p, ErrorKind::InvalidMesh);

    // Unknown extension, on read and on write.
    let p = write_bytes(d, "mesh.xyz", b"whatever");
    expect_err(&p, ErrorKind::UnsupportedFormat);
    let e = write_mesh(
        &d.join("out.xyz"),
        &icosphere(0, 1.0, DVec3::ZERO),
        &PointData::default(),
    )
    .unwrap_err();
    assert_eq!(e.kind(), ErrorKind::UnsupportedFormat);
    assert!(e.to_string().contains("out.xyz"));
}

#[test]
fn failed_writes_leave_no_file() {
    let dir = tempfile::tempdir().unwrap();
    let mesh = icosphere(1, 1.0, DVec3::ZERO);
    let short = PointData::default().with_scalars("s", vec![1.0; 3]);
    let spaced = PointData::default().with_scalars("a b", vec![1.0; mesh.n_vertices()]);
    for (name, pd) in [
        ("a.vtk", &short),
        ("b.ply", &short),
        ("c.vtk", &spaced),
        ("d.ply", &spaced),
    ] {
        let p = dir.path().join(name);
        let e = write_mesh(&p, &mesh, pd).unwrap_err();
        assert_eq!(e.kind(), ErrorKind::InvalidInput);
        assert!(e.to_string().contains(name), "{e}");
    }
    let e = write_mesh(&dir.path().join("x.unknown"), &mesh, &PointData::default()).unwrap_err();
    assert_eq!(e.kind(), ErrorKind::UnsupportedFormat);
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
    // A write into a missing folder fails with Io and creates nothing.
    let e = write_mesh(
        &dir.path().join("no/such/dir.vtk"),
        &mesh,
        &PointData::default(),
    )
    .unwrap_err();
    assert_eq!(e.kind(), ErrorKind::Io);
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
}

#[test]
fn polygon_files_are_fan_triangulated_with_a_warning() {
    let dir = tempfile::tempdir().unwrap();
    // A cube of 6 quads in OBJ and OFF: 12 triangles, closed, volume 8.
    let v = "v -1 -1 -1\nv 1 -1 -1\nv 1 1 -1\nv -1 1 -1\nv -1 -1 1\nv 1 -1 1\nv 1 1 1\nv -1 1 1\n";
    let quads = [
        [0, 3, 2, 1],
        [4, 5, 6, 7],
        [0, 1, 5, 4],
        [2, 3, 7, 6],
        [1, 2, 6, 5],
        [0, 4, 7, 3],
    ];
    let mut obj = v.to_string();
    let mut off = format!("OFF\n8 6 12\n{}", v.replace("v ", ""));
    for q in quads {
        obj.push_str(&format!(
            "f {} {} {} {}\n",
            q[0] + 1,
            q[1] + 1,
            q[2] + 1,
            q[3] + 1
        ));
        off.push_str(&format!("4 {} {} {} {}\n", q[0], q[1], q[2], q[3]));
    }
    for (name, text) in [("cube.obj", obj), ("cube.off", off)] {
        let p = write_bytes(dir.path(), name, text.as_bytes());
        let f = read_mesh_with(&p, &ReadLimits::default()).unwrap();
        assert_eq!(f.mesh.n_faces(), 12);
        assert!(
            f.warnings.iter().any(|w| w.contains("6 polygon")),
            "{:?}",
            f.warnings
        );
        let vol = lapshape::mesh::moments::signed_volume(&f.mesh);
        assert!((vol - 8.0).abs() < 1e-12, "{name}: volume {vol}");
    }
}

/// Every writer declares the RAS frame where 3D Slicer reads it (it assumes LPS otherwise and
/// would show the mesh mirrored against its NIfTI image), and reading the file back takes it as
/// RAS again.
#[test]
fn writers_declare_space_ras_where_slicer_reads_it() {
    use lapshape::io::mesh::{declared_space, Space};
    use lapshape::io::MeshFormat;
    let dir = tempfile::tempdir().unwrap();
    let mesh = icosphere(2, 5.0, DVec3::new(3.0, -2.0, 1.0));
    for (ext, format) in [
        ("vtk", MeshFormat::Vtk),
        ("ply", MeshFormat::Ply),
        ("obj", MeshFormat::Obj),
        ("stl", MeshFormat::Stl),
        ("off", MeshFormat::Off),
    ] {
        let p = dir.path().join(format!("m.{ext}"));
        write_mesh(&p, &mesh, &PointData::default()).unwrap();
        let bytes = std::fs::read(&p).unwrap();
        assert_eq!(declared_space(&bytes, format), Some(Space::Ras), "{ext}");
        let back = read_mesh_with(&p, &ReadLimits::default()).unwrap();
        assert!(
            back.warnings.iter().all(|w| !w.contains("LPS")),
            "{ext}: {:?}",
            back.warnings
        );
        if ext != "stl" {
            assert_eq!(back.mesh, mesh, "{ext}");
        }
    }
    // The VTK title line is where Slicer looks.
    let text = std::fs::read(dir.path().join("m.vtk")).unwrap();
    let title = text.split(|&b| b == b'\n').nth(1).unwrap();
    assert_eq!(title, b"lapshape mesh SPACE=RAS");
}

/// A model written by 3D Slicer in LPS (`SPACE=LPS` in the header) is read into RAS: x and y
/// negated, positions and vector point data, winding kept (a rotation by 180° about z).
#[test]
fn files_declaring_space_lps_are_converted_to_ras() {
    let dir = tempfile::tempdir().unwrap();
    let ras = icosphere(2, 5.0, DVec3::new(30.0, -20.0, 10.0));
    let lps: Vec<DVec3> = ras
        .positions()
        .iter()
        .map(|p| DVec3::new(-p.x, -p.y, p.z))
        .collect();
    let mut vtk = String::from("# vtk DataFile Version 5.1\nvtk output SPACE=LPS\nASCII\n");
    vtk.push_str(&format!("DATASET POLYDATA\nPOINTS {} double\n", lps.len()));
    for p in &lps {
        vtk.push_str(&format!("{:?} {:?} {:?}\n", p.x, p.y, p.z));
    }
    vtk.push_str(&format!(
        "POLYGONS {} {}\n",
        ras.n_faces(),
        4 * ras.n_faces()
    ));
    for f in ras.faces() {
        vtk.push_str(&format!("3 {} {} {}\n", f[0], f[1], f[2]));
    }
    vtk.push_str(&format!("POINT_DATA {}\nVECTORS dir double\n", lps.len()));
    for p in &lps {
        vtk.push_str(&format!("{:?} {:?} {:?}\n", p.x, p.y, p.z));
    }
    let mut obj = String::from("# Slicer model\n# SPACE=LPS\n");
    for p in &lps {
        obj.push_str(&format!("v {:?} {:?} {:?}\n", p.x, p.y, p.z));
    }
    for f in ras.faces() {
        obj.push_str(&format!("f {} {} {}\n", f[0] + 1, f[1] + 1, f[2] + 1));
    }
    let mut ply = format!(
        "ply\nformat ascii 1.0\ncomment SPACE=LPS\nelement vertex {}\nproperty double x\n\
         property double y\nproperty double z\nelement face {}\n\
         property list uchar int vertex_indices\nend_header\n",
        lps.len(),
        ras.n_faces()
    );
    for p in &lps {
        ply.push_str(&format!("{:?} {:?} {:?}\n", p.x, p.y, p.z));
    }
    for f in ras.faces() {
        ply.push_str(&format!("3 {} {} {}\n", f[0], f[1], f[2]));
    }
    for (name, text) in [("s.vtk", vtk), ("s.obj", obj), ("s.ply", ply)] {
        let p = write_bytes(dir.path(), name, text.as_bytes());
        let f = read_mesh_with(&p, &ReadLimits::default()).unwrap();
        assert_eq!(f.mesh.faces(), ras.faces(), "{name}");
        for (a, b) in f.mesh.positions().iter().zip(ras.positions()) {
            assert!((*a - *b).length() < 1e-12, "{name}: {a} vs {b}");
        }
        assert!(f.warnings.iter().any(|w| w.contains("SPACE=LPS")), "{name}");
        assert!(
            lapshape::mesh::moments::signed_volume(&f.mesh) > 0.0,
            "{name}: winding kept"
        );
        if name == "s.vtk" {
            for (a, b) in f
                .point_data
                .vector("dir")
                .unwrap()
                .iter()
                .zip(ras.positions())
            {
                assert!((*a - *b).length() < 1e-12);
            }
        }
    }
}

/// Every point array sits in one FIELD block, which a default vtkPolyDataReader reads whole
/// (several SCALARS blocks would leave all but the first unread).
#[test]
fn vtk_point_data_is_one_field_block() {
    let dir = tempfile::tempdir().unwrap();
    let mesh = icosphere(1, 2.0, DVec3::ZERO);
    let n = mesh.n_vertices();
    let pd = PointData::default()
        .with_scalars("a", vec![1.0; n])
        .with_scalars("b", vec![2.0; n])
        .with_vectors("v", vec![DVec3::X; n]);
    let p = dir.path().join("f.vtk");
    write_mesh_with(
        &p,
        &mesh,
        &pd,
        &MeshWriteOptions {
            vtk: VtkEncoding::Ascii,
            ..Default::default()
        },
    )
    .unwrap();
    let text = std::fs::read_to_string(&p).unwrap();
    assert!(text.contains(&format!(
        "POINT_DATA {n}\nFIELD FieldData 3\na 1 {n} double\n"
    )));
    assert!(text.contains(&format!("\nb 1 {n} double\n")));
    assert!(text.contains(&format!("\nv 3 {n} double\n")));
    assert!(!text.contains("SCALARS") && !text.contains("VECTORS"));
    assert_eq!(
        read_mesh_with(&p, &ReadLimits::default())
            .unwrap()
            .point_data,
        pd
    );
}
