//! Memory and time: files that declare absurd sizes (100000³ voxels; 10¹² points) but hold a few
//! bytes are rejected in well under a second, and the peak resident memory of the process that
//! reads them stays far below the declared size.
//!
//! Each file is read in a fresh child process (this test binary re-run on one test with an
//! environment variable set), which reports its own peak RSS (`VmHWM` in /proc/self/status) after
//! the read; a fresh process has a small, known baseline, so the peak measures the reader.

use std::path::Path;
use std::process::Command;
use std::time::Instant;

use lapshape::io::image::read_image_with_limits;
use lapshape::io::mesh::read_mesh_with;
use lapshape::io::ReadLimits;

const CHILD_ENV: &str = "LAPSHAPE_ROBUST_MEMORY_CHILD";

/// Peak resident set size of this process in kB (Linux), if available.
fn vm_hwm_kb() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = s.lines().find(|l| l.starts_with("VmHWM:"))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

fn gzip(b: &[u8]) -> Vec<u8> {
    use std::io::Write;
    let mut e = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::fast());
    e.write_all(b).unwrap();
    e.finish().unwrap()
}

fn nifti_header(dims: [i16; 3]) -> Vec<u8> {
    let mut h = vec![0u8; 352];
    h[0..4].copy_from_slice(&348i32.to_le_bytes());
    h[40..42].copy_from_slice(&3i16.to_le_bytes());
    for (i, d) in dims.iter().enumerate() {
        h[42 + 2 * i..44 + 2 * i].copy_from_slice(&d.to_le_bytes());
    }
    h[70..72].copy_from_slice(&16i16.to_le_bytes()); // float32
    h[72..74].copy_from_slice(&32i16.to_le_bytes());
    for i in 0..4 {
        h[76 + 4 * i..80 + 4 * i].copy_from_slice(&1f32.to_le_bytes());
    }
    h[108..112].copy_from_slice(&352f32.to_le_bytes());
    h[344..348].copy_from_slice(b"n+1\0");
    h.extend_from_slice(&[0u8; 16]);
    h
}

/// The test files: (name, bytes, declared payload in bytes).
fn files() -> Vec<(&'static str, Vec<u8>, f64)> {
    // NIfTI-1 dims are i16: 32767³ is the largest it can declare (3.5·10¹³ voxels); NIfTI-2,
    // NRRD and MetaImage declare 100000³.
    let nii = nifti_header([32767, 32767, 32767]);
    let mut nii2 = vec![0u8; 544];
    nii2[0..4].copy_from_slice(&540i32.to_le_bytes());
    nii2[4..12].copy_from_slice(b"n+2\0\r\n\x1a\n");
    nii2[12..14].copy_from_slice(&16i16.to_le_bytes());
    nii2[14..16].copy_from_slice(&32i16.to_le_bytes());
    nii2[16..24].copy_from_slice(&3i64.to_le_bytes());
    for i in 0..3 {
        nii2[24 + 8 * i..32 + 8 * i].copy_from_slice(&100000i64.to_le_bytes());
    }
    for i in 0..4 {
        nii2[104 + 8 * i..112 + 8 * i].copy_from_slice(&1f64.to_le_bytes());
    }
    nii2[168..176].copy_from_slice(&544i64.to_le_bytes());
    nii2.extend_from_slice(&[0u8; 16]);
    let big = 1e15 * 4.0;
    vec![
        ("huge.nii", nii.clone(), 32767f64.powi(3) * 4.0),
        ("huge.nii.gz", gzip(&nii), 32767f64.powi(3) * 4.0),
        ("huge2.nii", nii2.clone(), big),
        ("huge2.nii.gz", gzip(&nii2), big),
        (
            "huge.nrrd",
            b"NRRD0004\ntype: float\ndimension: 3\nsizes: 100000 100000 100000\nencoding: raw\n\n\0\0\0\0".to_vec(),
            big,
        ),
        (
            "huge_gz.nrrd",
            {
                let mut b = b"NRRD0004\ntype: float\ndimension: 3\nsizes: 100000 100000 100000\nencoding: gzip\n\n".to_vec();
                b.extend_from_slice(&gzip(&[0u8; 64]));
                b
            },
            big,
        ),
        (
            "huge.mha",
            b"ObjectType = Image\nNDims = 3\nDimSize = 100000 100000 100000\nElementType = MET_FLOAT\nElementDataFile = LOCAL\n\0\0\0\0".to_vec(),
            big,
        ),
        (
            "huge.vtk",
            b"# vtk DataFile Version 3.0\nt\nBINARY\nDATASET POLYDATA\nPOINTS 1000000000000 float\n\0\0\0\0".to_vec(),
            1e12 * 24.0,
        ),
        (
            "huge_ascii.vtk",
            b"# vtk DataFile Version 3.0\nt\nASCII\nDATASET POLYDATA\nPOINTS 1000000000000 float\n0 0 0\n".to_vec(),
            1e12 * 24.0,
        ),
        (
            "huge.ply",
            b"ply\nformat binary_little_endian 1.0\nelement vertex 1000000000000\nproperty float x\nproperty float y\nproperty float z\nend_header\n\0\0\0\0".to_vec(),
            1e12 * 24.0,
        ),
        (
            "huge_ascii.ply",
            b"ply\nformat ascii 1.0\nelement vertex 1000000000000\nproperty float x\nproperty float y\nproperty float z\nend_header\n0 0 0\n".to_vec(),
            1e12 * 24.0,
        ),
    ]
}

/// Read one file with the default limits (8 GiB cap) and print the outcome and peak RSS.
fn child(path: &Path) {
    let before = vm_hwm_kb().unwrap_or(0);
    let t = Instant::now();
    let name = path.to_string_lossy();
    let r = if lapshape::io::is_image_path(path) {
        read_image_with_limits(path, &ReadLimits::default()).map(|_| ())
    } else {
        read_mesh_with(path, &ReadLimits::default()).map(|_| ())
    };
    let dt = t.elapsed().as_secs_f64();
    let after = vm_hwm_kb().unwrap_or(0);
    let msg = match &r {
        Ok(()) => "OK".to_string(),
        Err(e) => format!("{:?}|{}", e.kind(), e),
    };
    let line = format!("ROBUST-CHILD {before} {after} {dt} {name} {msg}");
    std::fs::write(format!("{name}.report"), line).unwrap();
}

#[test]
fn huge_declared_sizes_are_rejected_without_allocating() {
    if let Ok(p) = std::env::var(CHILD_ENV) {
        child(Path::new(&p));
        return;
    }
    if vm_hwm_kb().is_none() {
        eprintln!("no /proc/self/status VmHWM on this system; skipping the RSS part");
    }
    let dir = tempfile::tempdir().unwrap();
    let exe = std::env::current_exe().unwrap();
    let mut report = Vec::new();
    for (name, bytes, declared) in files() {
        let p = dir.path().join(name);
        std::fs::write(&p, &bytes).unwrap();
        let t = Instant::now();
        let out = Command::new(&exe)
            .args([
                "huge_declared_sizes_are_rejected_without_allocating",
                "--exact",
                "--nocapture",
                "--test-threads=1",
            ])
            .env(CHILD_ENV, &p)
            .output()
            .unwrap();
        let wall = t.elapsed().as_secs_f64();
        let text = std::fs::read_to_string(format!("{}.report", p.display())).unwrap_or_default();
        assert!(
            out.status.success(),
            "{name}: child failed: {text} {}",
            String::from_utf8_lossy(&out.stderr)
        );
        let line = text
            .lines()
            .find(|l| l.starts_with("ROBUST-CHILD "))
            .unwrap_or_else(|| panic!("{name}: no child report in {text}"));
        let f: Vec<&str> = line.splitn(6, ' ').collect();
        let (before, after, dt): (u64, u64, f64) = (
            f[1].parse().unwrap(),
            f[2].parse().unwrap(),
            f[3].parse().unwrap(),
        );
        let msg = f[5];
        assert!(
            msg.starts_with("TooLarge|") || msg.starts_with("Format|"),
            "{name}: {msg}"
        );
        assert!(
            msg.contains(name),
            "{name}: the error names the file: {msg}"
        );
        assert!(dt < 1.0, "{name}: read took {dt} s");
        if after > 0 {
            let grown_mb = (after.saturating_sub(before)) as f64 / 1024.0;
            // "Unchanged": under 16 MB of growth, against a declared payload of terabytes.
            assert!(grown_mb < 16.0, "{name}: peak RSS grew by {grown_mb} MB");
            assert!(
                (after as f64) * 1024.0 < declared / 1e4,
                "{name}: peak {after} kB"
            );
        }
        report.push(format!(
            "{name}: {dt:.4} s read, {wall:.3} s process, VmHWM {before}→{after} kB: {msg}"
        ));
    }
    for r in &report {
        eprintln!("{r}");
    }
}
