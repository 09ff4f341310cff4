//! Landmark files: CSV of named template vertices.
//!
//! Read: one landmark per line, either `name,index` (a vertex index), `name,x,y,z` (a point in
//! mm, snapped to the nearest vertex of the mesh) or `name,index,x,y,z` (the written form; the
//! index is used). A first line whose second field is not a
//! number is a header and skipped; blank lines and lines starting with `#` are ignored; fields
//! may be quoted with `"` and surrounded by spaces. Errors name the file and the line.
//!
//! Write: `name,index,x,y,z` with a header line, the coordinates taken from the given mesh (e.g.
//! the fitted mesh: the landmark's vertex at its fitted position), written atomically.

use std::io::Write;
use std::path::Path;

use glam::DVec3;

use crate::error::{Error, Result};
use crate::io::files::{read_file, write_atomic, write_err};
use crate::mesh::Mesh;

/// A named template vertex.
#[derive(Debug, Clone, PartialEq)]
pub struct Landmark {
    /// The landmark's name (first CSV field).
    pub name: String,
    /// The vertex it is attached to.
    pub vertex: u32,
    /// For landmarks given as points: the distance from the point to the vertex it snapped to,
    /// mm (0 for landmarks given by index).
    pub snap_distance: f64,
}

fn unquote(s: &str) -> &str {
    let s = s.trim();
    s.strip_prefix('"')
        .and_then(|t| t.strip_suffix('"'))
        .unwrap_or(s)
        .trim()
}

/// Parse landmark CSV text against `mesh` (for index range checks and snapping).
pub fn parse_landmarks(text: &str, mesh: &Mesh) -> Result<Vec<Landmark>> {
    let n = mesh.n_vertices();
    let mut out = Vec::new();
    let mut first_data = true;
    for (ln, line) in text.lines().enumerate() {
        let lineno = ln + 1;
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let fields: Vec<&str> = line.split(',').map(unquote).collect();
        let is_header = first_data && fields.len() >= 2 && fields[1].parse::<f64>().is_err();
        first_data = false;
        if is_header {
            continue;
        }
        let name = fields[0].to_string();
        if name.is_empty() {
            return Err(Error::format(format!(
                "line {lineno}: the landmark has no name"
            )));
        }
        let num = |k: usize| -> Result<f64> {
            let v: f64 = fields[k].parse().map_err(|_| {
                Error::format(format!(
                    "line {lineno}: field {} (\"{}\") of landmark \"{name}\" is not a number",
                    k + 1,
                    fields[k]
                ))
            })?;
            if !v.is_finite() {
                return Err(Error::format(format!(
                    "line {lineno}: landmark \"{name}\" has a non-finite value"
                )));
            }
            Ok(v)
        };
        match fields.len() {
            // name,index or name,index,x,y,z (the written form): the index is authoritative.
            2 | 5 => {
                let idx: u64 = fields[1].parse().map_err(|_| {
                    Error::format(format!(
                        "line {lineno}: the vertex index \"{}\" of landmark \"{name}\" is not a \
                         non-negative integer",
                        fields[1]
                    ))
                })?;
                if idx as usize >= n {
                    return Err(Error::invalid_input(format!(
                        "line {lineno}: landmark \"{name}\" refers to vertex {idx}, but the mesh \
                         has {n} vertices"
                    )));
                }
                out.push(Landmark {
                    name,
                    vertex: idx as u32,
                    snap_distance: 0.0,
                });
            }
            4 => {
                let p = DVec3::new(num(1)?, num(2)?, num(3)?);
                let (vi, d) = mesh
                    .positions()
                    .iter()
                    .enumerate()
                    .map(|(i, q)| (i, (*q - p).length()))
                    .min_by(|a, b| a.1.total_cmp(&b.1).then(a.0.cmp(&b.0)))
                    .ok_or_else(|| {
                        Error::invalid_mesh("the mesh has no vertex to snap landmarks to")
                    })?;
                out.push(Landmark {
                    name,
                    vertex: vi as u32,
                    snap_distance: d,
                });
            }
            k => {
                return Err(Error::format(format!(
                    "line {lineno}: expected name,index or name,x,y,z but found {k} fields"
                )))
            }
        }
    }
    Ok(out)
}

/// Read a landmark CSV file against `mesh`; errors carry the path.
pub fn read_landmarks(path: &Path, mesh: &Mesh) -> Result<Vec<Landmark>> {
    let bytes = read_file(path)?;
    let text = std::str::from_utf8(&bytes).map_err(|e| {
        Error::format(format!("the landmark file is not UTF-8 text: {e}")).with_path(path)
    })?;
    parse_landmarks(text, mesh).map_err(|e| e.with_path(path))
}

/// Format landmarks as `name,index,x,y,z` lines (with a header) at `mesh`'s positions.
pub fn format_landmarks(landmarks: &[Landmark], mesh: &Mesh) -> Result<String> {
    let mut s = String::from("name,index,x,y,z\n");
    for l in landmarks {
        let p = *mesh.positions().get(l.vertex as usize).ok_or_else(|| {
            Error::invalid_input(format!(
                "landmark \"{}\" refers to vertex {}, but the mesh has {} vertices",
                l.name,
                l.vertex,
                mesh.n_vertices()
            ))
        })?;
        let name = if l.name.contains(',') || l.name.contains('"') {
            format!("\"{}\"", l.name.replace('"', ""))
        } else {
            l.name.clone()
        };
        s.push_str(&format!("{name},{},{},{},{}\n", l.vertex, p.x, p.y, p.z));
    }
    Ok(s)
}

/// Write landmarks at `mesh`'s positions to `path` atomically.
pub fn write_landmarks(path: &Path, landmarks: &[Landmark], mesh: &Mesh) -> Result<()> {
    let text = format_landmarks(landmarks, mesh).map_err(|e| e.with_path(path))?;
    write_atomic(path, |w: &mut dyn Write| {
        w.write_all(text.as_bytes()).map_err(write_err)
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::shapes::icosphere;

    #[test]
    fn reads_indices_and_snapped_points_and_round_trips() {
        let m = icosphere(2, 10.0, DVec3::ZERO);
        let p7 = m.positions()[7];
        let text = format!(
            "name,x,y,z\n# comment\ntip, 5\n\"dens\",{},{},{}\n\n",
            p7.x + 0.01,
            p7.y,
            p7.z - 0.02
        );
        let l = parse_landmarks(&text, &m).unwrap();
        assert_eq!(l.len(), 2);
        assert_eq!((l[0].name.as_str(), l[0].vertex), ("tip", 5));
        assert_eq!((l[1].name.as_str(), l[1].vertex), ("dens", 7));
        assert!((l[1].snap_distance - (0.0005f64).sqrt()).abs() < 1e-9);
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("lm.csv");
        write_landmarks(&path, &l, &m).unwrap();
        let back = read_landmarks(&path, &m).unwrap();
        assert_eq!(
            back.iter().map(|x| x.vertex).collect::<Vec<_>>(),
            vec![5, 7]
        );
        let written = std::fs::read_to_string(&path).unwrap();
        assert!(written.starts_with("name,index,x,y,z\n"));
        assert!(written.contains(&format!(
            "tip,5,{},{},{}",
            m.positions()[5].x,
            m.positions()[5].y,
            m.positions()[5].z
        )));
    }

    #[test]
    fn errors_name_the_line_and_file() {
        let m = icosphere(1, 1.0, DVec3::ZERO);
        let e = parse_landmarks("a,1\nb,99999\n", &m).unwrap_err();
        assert!(
            e.message().contains("line 2") && e.message().contains("99999"),
            "{}",
            e.message()
        );
        let e = parse_landmarks("a,1,2\n", &m).unwrap_err();
        assert!(e.message().contains("line 1"));
        let e = parse_landmarks("a,1\nb,x,2,3\n", &m).unwrap_err();
        assert!(e.message().contains("line 2") && e.message().contains("\"x\""));
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("bad.csv");
        std::fs::write(&path, "a,-3\n").unwrap();
        let e = read_landmarks(&path, &m).unwrap_err();
        assert_eq!(e.path(), Some(path.as_path()));
        assert!(read_landmarks(&dir.path().join("missing.csv"), &m).is_err());
    }
}
