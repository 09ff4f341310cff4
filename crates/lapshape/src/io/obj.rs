//! Wavefront OBJ (`.obj`), read and write.
//!
//! Read: `v x y z [w]` (extra values such as a weight or colour are ignored) and `f` with the
//! corner forms `v`, `v/vt`, `v/vt/vn` and `v//vn`; indices are 1-based, negative indices count
//! back from the last vertex defined so far. Polygons are fan-triangulated (with a warning);
//! every other statement (`vt`, `vn`, `g`, `o`, `s`, `usemtl`, `l`, …) and comments are ignored.
//!
//! Write: `v x y z` with shortest round-trip decimals (exact) and `f a b c`, 1-based.

use std::io::Write;

use glam::DVec3;

use super::mesh_data::{MeshFile, PointData};
use super::parse::{fan, fan_warning, finite_point, parse_f64, parse_i64, put};
use crate::error::{Error, Result};
use crate::io::ReadLimits;
use crate::mesh::Mesh;

/// Parse OBJ bytes.
pub fn read(bytes: &[u8], limits: &ReadLimits) -> Result<MeshFile> {
    // Text grows its arrays only as lines are read, so the file size bounds every allocation;
    // still honour the cap: each vertex/face line is at least 6 bytes and costs ≤ 24 bytes.
    limits.check(bytes.len() as u64 / 6 + 1, 24, "OBJ file")?;
    let text = std::str::from_utf8(bytes).map_err(|e| {
        Error::format(format!(
            "OBJ file is not valid UTF-8 text (byte {})",
            e.valid_up_to()
        ))
    })?;
    let mut positions: Vec<DVec3> = Vec::new();
    let mut polys: Vec<(usize, Vec<i64>)> = Vec::new();
    for (ln, line) in text.lines().enumerate() {
        let line = line.split('#').next().unwrap_or("");
        let mut w = line.split_ascii_whitespace();
        match w.next() {
            Some("v") => {
                let what = format!("line {}: vertex", ln + 1);
                let mut xyz = [0.0; 3];
                for x in &mut xyz {
                    let t = w
                        .next()
                        .ok_or_else(|| Error::format(format!("{what} needs three coordinates")))?;
                    *x = parse_f64(t.as_bytes(), &what)?;
                }
                let i = positions.len();
                positions.push(finite_point(DVec3::from_array(xyz), i)?);
            }
            Some("f") => {
                let what = format!("line {}: face {}", ln + 1, polys.len());
                let n = positions.len() as i64;
                let mut idx = Vec::new();
                for corner in w {
                    let v = corner.split('/').next().unwrap_or("");
                    let k = parse_i64(v.as_bytes(), &what)?;
                    let abs = if k > 0 {
                        k - 1
                    } else if k < 0 {
                        n + k
                    } else {
                        return Err(Error::invalid_mesh(format!(
                            "{what}: vertex index 0 (OBJ indices start at 1)"
                        )));
                    };
                    if abs < 0 {
                        return Err(Error::invalid_mesh(format!(
                            "{what}: relative index {k} reaches before the first vertex \
                             (only {n} defined so far)"
                        )));
                    }
                    idx.push(abs);
                }
                polys.push((ln + 1, idx));
            }
            _ => {}
        }
    }
    let nv = positions.len();
    let mut faces = Vec::with_capacity(polys.len());
    let mut n_fan = 0;
    let mut idx = Vec::new();
    for (fi, (ln, p)) in polys.iter().enumerate() {
        idx.clear();
        for &v in p {
            if v as u64 >= nv as u64 {
                return Err(Error::invalid_mesh(format!(
                    "line {ln}: face {fi} refers to vertex {} (1-based), but the file has only \
                     {nv} vertices",
                    v + 1
                )));
            }
            idx.push(v as u32);
        }
        if fan(&idx, fi, &mut faces)
            .map_err(|e| Error::invalid_mesh(format!("line {ln}: {}", e.message())))?
        {
            n_fan += 1;
        }
    }
    if faces.is_empty() {
        return Err(Error::format("OBJ file has no faces (`f` lines)"));
    }
    let mesh = Mesh::new(positions, faces)?;
    Ok(MeshFile {
        mesh,
        warnings: fan_warning(n_fan).into_iter().collect(),
        point_data: PointData::default(),
    })
}

/// Write `mesh` as OBJ.
pub fn write(w: &mut dyn Write, mesh: &Mesh) -> Result<()> {
    let mut s = String::with_capacity(40 * mesh.n_vertices() + 30 * mesh.n_faces());
    s.push_str("# written by lapshape SPACE=RAS\n");
    for p in mesh.positions() {
        s.push_str(&format!("v {:?} {:?} {:?}\n", p.x, p.y, p.z));
    }
    for f in mesh.faces() {
        s.push_str(&format!("f {} {} {}\n", f[0] + 1, f[1] + 1, f[2] + 1));
    }
    put(w, s.as_bytes())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::error::ErrorKind;

    #[test]
    fn corner_forms_and_relative_indices() {
        let s = "# c\nv 0 0 0\nv 1 0 0\nv 1 1 0\nvt 0 0\nvn 0 0 1\nv 0 1 0 1.0\n\
            f 1/1/1 2//1 3/1\nf -4 -2 -1\ng x\n";
        let f = read(s.as_bytes(), &ReadLimits::default()).unwrap();
        assert_eq!(f.mesh.faces(), &[[0, 1, 2], [0, 2, 3]]);
        let e = read(b"v 0 0 0\nv 1 0 0\nf 1 2 -3\n", &ReadLimits::default()).unwrap_err();
        assert_eq!(e.kind(), ErrorKind::InvalidMesh);
    }
}
