//! STL (`.stl`), ASCII and binary read, binary write.
//!
//! STL stores each triangle with its own three corners, so it carries no shared vertices and no
//! vertex order. The reader merges exactly equal positions (`-0.0` equals `0.0`), numbering
//! vertices in order of first occurrence, and always returns a warning saying so.
//!
//! Binary is recognised by its size (`84 + 50·n` bytes for the `n` in the header), not by the
//! `solid` prefix alone (many binary files start with `solid` too).

use std::collections::HashMap;
use std::io::Write;

use glam::DVec3;

use super::mesh_data::{MeshFile, PointData};
use super::parse::{check_count, finite_point, parse_f64, put, Cursor};
use crate::error::{Error, Result};
use crate::io::ReadLimits;
use crate::mesh::Mesh;

/// Parse STL bytes (binary or ASCII).
pub fn read(bytes: &[u8], limits: &ReadLimits) -> Result<MeshFile> {
    let declared = bytes
        .get(80..84)
        .map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as u64);
    let corners = match declared {
        Some(n) if 84 + 50 * n == bytes.len() as u64 => read_binary(bytes, n, limits)?,
        _ => {
            let head = bytes
                .iter()
                .position(|b| !b.is_ascii_whitespace())
                .and_then(|i| bytes.get(i..i + 5));
            if head == Some(b"solid") {
                read_ascii(bytes, limits)?
            } else if let Some(n) = declared {
                let need = 84 + 50 * n;
                let what = format!("binary STL: {n} triangles");
                check_count(need, 1, 1, bytes.len(), limits, &what)?;
                return Err(Error::format(format!(
                    "binary STL declares {n} triangles ({need} bytes) but the file has {} bytes",
                    bytes.len()
                )));
            } else {
                return Err(Error::format(
                    "not an STL file: too short for binary STL and no `solid` header",
                ));
            }
        }
    };
    let n_corners = corners.len();
    let mut index: HashMap<[u64; 3], u32> = HashMap::new();
    let mut positions: Vec<DVec3> = Vec::new();
    let mut flat = Vec::with_capacity(n_corners);
    for p in corners {
        // +0.0 turns -0.0 into 0.0 so equal values share a key.
        let key = [
            (p.x + 0.0).to_bits(),
            (p.y + 0.0).to_bits(),
            (p.z + 0.0).to_bits(),
        ];
        let i = *index.entry(key).or_insert_with(|| {
            positions.push(p);
            (positions.len() - 1) as u32
        });
        flat.push(i);
    }
    let faces: Vec<[u32; 3]> = flat.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
    let warning = format!(
        "STL carries no vertex order: {n_corners} triangle corners were merged by exact position \
         into {} vertices numbered by first occurrence; this order is not in correspondence \
         with any other mesh",
        positions.len()
    );
    let mesh = Mesh::new(positions, faces)?;
    Ok(MeshFile {
        mesh,
        warnings: vec![warning],
        point_data: PointData::default(),
    })
}

fn read_binary(bytes: &[u8], n: u64, limits: &ReadLimits) -> Result<Vec<DVec3>> {
    limits.check(n, 3 * 24 + 12, "binary STL triangles")?;
    let mut c = Cursor::new(bytes);
    c.take(84, "the binary STL header")?;
    let mut out = Vec::with_capacity(3 * n as usize);
    for t in 0..n as usize {
        let rec = c.take(50, &format!("triangle {t}"))?;
        for k in 0..3 {
            let mut xyz = [0.0; 3];
            for (a, x) in xyz.iter_mut().enumerate() {
                let o = 12 + 12 * k + 4 * a;
                let b = rec.get(o..o + 4).unwrap_or(&[0, 0, 0, 0]);
                *x = f32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64;
            }
            out.push(
                finite_point(DVec3::from_array(xyz), 3 * t + k)
                    .map_err(|e| Error::invalid_mesh(format!("triangle {t}: {}", e.message())))?,
            );
        }
    }
    Ok(out)
}

fn read_ascii(bytes: &[u8], limits: &ReadLimits) -> Result<Vec<DVec3>> {
    if std::str::from_utf8(bytes).is_err() {
        return Err(Error::format("ASCII STL file is not valid UTF-8 text"));
    }
    limits.check(bytes.len() as u64 / 8 + 1, 24, "ASCII STL")?;
    let mut c = Cursor::new(bytes);
    c.line(); // `solid name`
    let mut out = Vec::new();
    let mut facet: Option<Vec<DVec3>> = None;
    let mut n_facets = 0usize;
    let mut ended = false;
    while let Some(tok) = c.token() {
        match tok {
            b"facet" => {
                if facet.is_some() {
                    return Err(Error::format(format!(
                        "facet {n_facets} starts before the previous one ended (no endfacet)"
                    )));
                }
                facet = Some(Vec::with_capacity(3));
                ended = false;
            }
            b"vertex" => {
                let what = format!("facet {n_facets} vertex");
                let f = facet
                    .as_mut()
                    .ok_or_else(|| Error::format(format!("{what} outside a facet")))?;
                let mut xyz = [0.0; 3];
                for x in &mut xyz {
                    *x = parse_f64(c.need_token(&what)?, &what)?;
                }
                let p = DVec3::from_array(xyz);
                if !p.is_finite() {
                    return Err(Error::invalid_mesh(format!(
                        "{what} has a non-finite coordinate"
                    )));
                }
                f.push(p);
            }
            b"endfacet" => {
                let f = facet.take().ok_or_else(|| {
                    Error::format(format!("endfacet without facet after facet {n_facets}"))
                })?;
                if f.len() != 3 {
                    return Err(Error::format(format!(
                        "facet {n_facets} has {} vertices; STL facets have 3",
                        f.len()
                    )));
                }
                out.extend(f);
                n_facets += 1;
            }
            b"endsolid" => {
                c.line(); // the name
                ended = true;
            }
            b"solid" => {
                c.line();
                ended = false;
            }
            _ => {}
        }
    }
    if facet.is_some() || !ended {
        return Err(Error::format(
            "ASCII STL ends without endfacet/endsolid (truncated)",
        ));
    }
    Ok(out)
}

/// Write `mesh` as binary STL (float32; per-face unit normals from the winding).
pub fn write(w: &mut dyn Write, mesh: &Mesh) -> Result<()> {
    let nf = u32::try_from(mesh.n_faces())
        .map_err(|_| Error::invalid_input("too many faces for binary STL"))?;
    let mut buf = Vec::with_capacity(84 + 50 * nf as usize);
    let mut header = [b' '; 80];
    let text = b"binary STL written by lapshape SPACE=RAS";
    header[..text.len()].copy_from_slice(text);
    buf.extend_from_slice(&header);
    buf.extend_from_slice(&nf.to_le_bytes());
    for (f, n) in mesh.faces().iter().zip(mesh.face_normals()) {
        let n = if n.is_finite() { n } else { DVec3::ZERO };
        for x in n.to_array() {
            buf.extend_from_slice(&(x as f32).to_le_bytes());
        }
        for &v in f {
            for x in mesh.positions()[v as usize].to_array() {
                buf.extend_from_slice(&(x as f32).to_le_bytes());
            }
        }
        buf.extend_from_slice(&[0, 0]);
    }
    put(w, &buf)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::error::ErrorKind;

    #[test]
    fn ascii_merges_in_first_occurrence_order() {
        let s = "solid t\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\n\
            vertex 0 1 0\nendloop\nendfacet\nfacet normal 0 0 1\nouter loop\nvertex 1 0 0\n\
            vertex 1 1 0\nvertex -0 1 0\nendloop\nendfacet\nendsolid t\n";
        let f = read(s.as_bytes(), &ReadLimits::default()).unwrap();
        assert_eq!(f.mesh.n_vertices(), 4);
        assert_eq!(f.mesh.faces(), &[[0, 1, 2], [1, 3, 2]]);
        assert_eq!(f.warnings.len(), 1);
    }

    #[test]
    fn binary_starting_with_solid_is_binary() {
        let mut b = vec![0u8; 84 + 50];
        b[..5].copy_from_slice(b"solid");
        b[80] = 1;
        for (k, x) in [1.0f32, 0.0, 0.0, 0.0, 1.0, 0.0].iter().enumerate() {
            let o = 24 + 4 * k;
            b[84 + o..84 + o + 4].copy_from_slice(&x.to_le_bytes());
        }
        let f = read(&b, &ReadLimits::default()).unwrap();
        assert_eq!(f.mesh.n_faces(), 1);
        assert_eq!(f.mesh.n_vertices(), 3);
        b.pop();
        assert_eq!(
            read(&b, &ReadLimits::default()).unwrap_err().kind(),
            ErrorKind::Format
        );
    }
}
