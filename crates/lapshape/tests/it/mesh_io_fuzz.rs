//! Robustness of the mesh readers: truncations and byte flips of small valid files of every
//! format and encoding must give `Ok` or a typed `Err`, never a panic or a huge allocation.

use std::sync::OnceLock;

use glam::DVec3;
use lapshape::io::mesh::{read_mesh_bytes, write_mesh_with, MeshWriteOptions, PointData};
use lapshape::io::ply::PlyEncoding;
use lapshape::io::vtk::VtkEncoding;
use lapshape::io::{MeshFormat, ReadLimits};
use lapshape::shapes::icosphere;
use proptest::prelude::*;

/// Small valid files: (format, bytes), written by the library's writers (with point data for
/// VTK and PLY, so the attribute parsers are exercised) plus a hand-written ASCII STL and a
/// VTK 5 OFFSETS/CONNECTIVITY file.
fn samples() -> &'static [(MeshFormat, Vec<u8>)] {
    static S: OnceLock<Vec<(MeshFormat, Vec<u8>)>> = OnceLock::new();
    S.get_or_init(|| {
        let mesh = icosphere(0, 2.0, DVec3::new(0.5, -1.0, 3.0));
        let pd = PointData::default()
            .with_scalars("s", mesh.positions().iter().map(|p| p.x).collect())
            .with_vectors("n", mesh.vertex_normals());
        let dir = tempfile::tempdir().unwrap();
        let vtk_a = MeshWriteOptions {
            vtk: VtkEncoding::Ascii,
            ..Default::default()
        };
        let ply = |e| MeshWriteOptions {
            ply: e,
            ..Default::default()
        };
        let cases = [
            ("a.vtk", MeshWriteOptions::default(), MeshFormat::Vtk),
            ("b.vtk", vtk_a, MeshFormat::Vtk),
            (
                "c.ply",
                ply(PlyEncoding::BinaryLittleEndian),
                MeshFormat::Ply,
            ),
            ("d.ply", ply(PlyEncoding::BinaryBigEndian), MeshFormat::Ply),
            ("e.ply", ply(PlyEncoding::Ascii), MeshFormat::Ply),
            ("f.obj", MeshWriteOptions::default(), MeshFormat::Obj),
            ("g.off", MeshWriteOptions::default(), MeshFormat::Off),
            ("h.stl", MeshWriteOptions::default(), MeshFormat::Stl),
        ];
        let mut out = Vec::new();
        for (name, opts, fmt) in cases {
            let p = dir.path().join(name);
            write_mesh_with(&p, &mesh, &pd, &opts).unwrap();
            out.push((fmt, std::fs::read(&p).unwrap()));
        }
        let mut stl = String::from("solid s\n");
        for f in mesh.faces() {
            stl.push_str("facet normal 0 0 1\nouter loop\n");
            for &v in f {
                let p = mesh.positions()[v as usize];
                stl.push_str(&format!("vertex {} {} {}\n", p.x, p.y, p.z));
            }
            stl.push_str("endloop\nendfacet\n");
        }
        stl.push_str("endsolid s\n");
        out.push((MeshFormat::Stl, stl.into_bytes()));
        let vtk5 = "# vtk DataFile Version 5.1\nx\nASCII\nDATASET POLYDATA\nPOINTS 4 double\n\
            0 0 0 1 0 0 0 1 0 0 0 1\nPOLYGONS 5 12\nOFFSETS vtktypeint64\n0 3 6 9 12\n\
            CONNECTIVITY vtktypeint64\n0 2 1 0 1 3 0 3 2 1 2 3\nCELL_DATA 4\nFIELD f 1\n\
            a 1 4 int\n1 2 3 4\n";
        out.push((MeshFormat::Vtk, vtk5.as_bytes().to_vec()));
        // Every sample is valid to begin with.
        for (fmt, b) in &out {
            read_mesh_bytes(b, *fmt, &ReadLimits::default())
                .unwrap_or_else(|e| panic!("{fmt:?} sample does not read: {e}"));
        }
        out
    })
}

/// A cap small enough that a corrupted count cannot make a reader allocate much.
const LIMITS: ReadLimits = ReadLimits { max_bytes: 1 << 24 };

#[test]
fn every_truncation_is_an_error_or_ok_without_panic() {
    for (fmt, bytes) in samples() {
        for cut in 0..bytes.len() {
            let r = read_mesh_bytes(&bytes[..cut], *fmt, &LIMITS);
            // A cut may read (e.g. inside the last text number); it must not panic, and an
            // empty file never reads.
            if cut == 0 {
                assert!(r.is_err(), "{fmt:?}: empty file read");
            }
        }
    }
    // Binary files have exact sizes: every cut of a binary PLY or STL fails; a cut binary VTK
    // reads only where whole trailing sections (point data) were dropped, and then the mesh is
    // the full one: a truncation never silently yields a different mesh.
    for i in [0usize, 2, 3, 7] {
        let (fmt, bytes) = &samples()[i];
        let full = read_mesh_bytes(bytes, *fmt, &LIMITS).unwrap();
        let mut n_ok = 0;
        for cut in 0..bytes.len() {
            if let Ok(f) = read_mesh_bytes(&bytes[..cut], *fmt, &LIMITS) {
                assert_eq!(*fmt, MeshFormat::Vtk, "sample {i} cut at {cut} read");
                assert_eq!(f.mesh, full.mesh, "sample {i} cut at {cut}");
                n_ok += 1;
            }
        }
        // VTK: only cuts at section ends (before/after a block's newline, after the
        // `POINT_DATA 12` line) read.
        if *fmt == MeshFormat::Vtk {
            assert!(
                n_ok <= 8,
                "{n_ok} truncations of the binary VTK sample read"
            );
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 2000, failure_persistence: None, ..ProptestConfig::default() })]

    #[test]
    fn corrupted_files_never_panic(
        which in 0usize..10,
        cut in any::<prop::sample::Index>(),
        flips in prop::collection::vec((any::<prop::sample::Index>(), any::<u8>()), 0..6),
        truncate in any::<bool>(),
    ) {
        let (fmt, orig) = &samples()[which % samples().len()];
        let mut b = orig.clone();
        for (i, v) in &flips {
            let i = i.index(b.len());
            b[i] = *v;
        }
        if truncate {
            b.truncate(cut.index(b.len() + 1));
        }
        // Ok or Err are both fine; a panic fails the test.
        let _ = read_mesh_bytes(&b, *fmt, &LIMITS);
    }
}
