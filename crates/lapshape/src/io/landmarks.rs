//! Landmark files: CSV of named template vertices and template surface points.
//!
//! Read: one landmark per line, either
//! - `name,index`: a vertex of the mesh;
//! - `name,x,y,z`: a point in mm, attached to the closest point of the mesh's surface (a face
//!   and barycentric weights, [`crate::mesh::surface_point`]), its index the nearest vertex;
//! - `name,index,x,y,z`: the written form of a vertex landmark (the index is used, the point is
//!   where it was written);
//! - `name,index,x,y,z,face,w0,w1,w2`: the written form of a surface point (face and weights are
//!   used; empty face fields make it a vertex landmark).
//!
//! A first line whose second field is not a number is a header and skipped; blank lines and
//! lines starting with `#` are ignored; fields may be quoted with `"` and surrounded by spaces.
//! Errors name the file and the line.
//!
//! Write: `name,index,x,y,z` with a header line, the coordinates taken from the given mesh (e.g.
//! the fitted mesh: the landmark at its fitted position), written atomically; when a landmark is
//! a surface point, every line has the four columns `face,w0,w1,w2` more (empty for vertex
//! landmarks) so that the file, read against a mesh of the same connectivity, gives the same
//! points.

use std::io::Write;
use std::path::Path;

use glam::DVec3;

use crate::error::{Error, Result};
use crate::io::files::{read_file, write_atomic, write_err};
use crate::mesh::surface_point::{closest_surface_points, SurfacePoint};
use crate::mesh::Mesh;

/// A named template vertex or template surface point.
#[derive(Debug, Clone, PartialEq)]
pub struct Landmark {
    /// The landmark's name (first CSV field).
    pub name: String,
    /// The vertex it is attached to; for a surface point, the vertex nearest to the given point.
    pub vertex: u32,
    /// The point on the surface (face and barycentric weights) for landmarks given as points;
    /// `None` for a vertex landmark (given by index).
    pub surface: Option<SurfacePoint>,
    /// For landmarks given as points: the distance from the point to where it was attached (the
    /// surface point), mm; 0 for landmarks given by index.
    pub snap_distance: f64,
}

impl Landmark {
    /// A landmark on vertex `vertex`.
    pub fn at_vertex(name: impl Into<String>, vertex: u32) -> Landmark {
        Landmark {
            name: name.into(),
            vertex,
            surface: None,
            snap_distance: 0.0,
        }
    }

    /// The landmark's position on `mesh` (a mesh with the template's connectivity): its surface
    /// point's weights on its face, or its vertex. Errors (InvalidInput) for an index outside
    /// the mesh.
    pub fn position(&self, mesh: &Mesh) -> Result<DVec3> {
        match &self.surface {
            Some(sp) => sp.position(mesh).map_err(|e| {
                Error::invalid_input(format!("landmark \"{}\": {}", self.name, e.message()))
            }),
            None => mesh
                .positions()
                .get(self.vertex as usize)
                .copied()
                .ok_or_else(|| {
                    Error::invalid_input(format!(
                        "landmark \"{}\" refers to vertex {}, but the mesh has {} vertices",
                        self.name,
                        self.vertex,
                        mesh.n_vertices()
                    ))
                }),
        }
    }
}

/// Named points (world mm) attached to the closest points of `mesh`'s surface, each with its
/// nearest vertex (ties: the lower index) and its distance to the surface.
///
/// Errors: [`crate::ErrorKind::InvalidMesh`] for a mesh without faces,
/// [`crate::ErrorKind::InvalidInput`] for a non-finite point or an empty name.
pub fn attach_to_surface(mesh: &Mesh, points: &[(String, DVec3)]) -> Result<Vec<Landmark>> {
    if points.iter().any(|(n, _)| n.trim().is_empty()) {
        return Err(Error::invalid_input("a landmark has an empty name"));
    }
    if let Some((name, _)) = points.iter().find(|(_, p)| !p.is_finite()) {
        return Err(Error::invalid_input(format!(
            "landmark \"{name}\" has a non-finite coordinate"
        )));
    }
    let ps: Vec<DVec3> = points.iter().map(|(_, p)| *p).collect();
    let found = closest_surface_points(mesh, &ps)?;
    Ok(points
        .iter()
        .zip(found)
        .map(|((name, p), (sp, d))| {
            let vertex = mesh
                .positions()
                .iter()
                .enumerate()
                .map(|(i, q)| (i, (*q - *p).length()))
                .min_by(|a, b| a.1.total_cmp(&b.1).then(a.0.cmp(&b.0)))
                .map_or(0, |(i, _)| i as u32);
            Landmark {
                name: name.clone(),
                vertex,
                surface: Some(sp),
                snap_distance: d,
            }
        })
        .collect())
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
    // Lines given as points: their index in `out` (a placeholder until attached), the point.
    let mut points: Vec<(usize, String, DVec3)> = Vec::new();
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
        let index = |k: usize| -> Result<u32> {
            let idx: u64 = fields[k].parse().map_err(|_| {
                Error::format(format!(
                    "line {lineno}: the vertex index \"{}\" of landmark \"{name}\" is not a \
                     non-negative integer",
                    fields[k]
                ))
            })?;
            if idx as usize >= n {
                return Err(Error::invalid_input(format!(
                    "line {lineno}: landmark \"{name}\" refers to vertex {idx}, but the mesh \
                     has {n} vertices"
                )));
            }
            Ok(idx as u32)
        };
        match fields.len() {
            // name,index or name,index,x,y,z (the written form): the index is authoritative.
            2 | 5 => out.push(Landmark::at_vertex(name.clone(), index(1)?)),
            // The written form of a surface point: face and weights are authoritative.
            9 => {
                let vertex = index(1)?;
                if fields[5..].iter().all(|f| f.is_empty()) {
                    out.push(Landmark::at_vertex(name.clone(), vertex));
                    continue;
                }
                let face: u64 = fields[5].parse().map_err(|_| {
                    Error::format(format!(
                        "line {lineno}: the face index \"{}\" of landmark \"{name}\" is not a \
                         non-negative integer",
                        fields[5]
                    ))
                })?;
                if face as usize >= mesh.n_faces() {
                    return Err(Error::invalid_input(format!(
                        "line {lineno}: landmark \"{name}\" refers to face {face}, but the mesh \
                         has {} faces",
                        mesh.n_faces()
                    )));
                }
                let w = [num(6)?, num(7)?, num(8)?];
                let weights = SurfacePoint::checked_weights(w).ok_or_else(|| {
                    Error::format(format!(
                        "line {lineno}: the weights {}, {}, {} of landmark \"{name}\" are not \
                         barycentric (non-negative, summing to 1)",
                        w[0], w[1], w[2]
                    ))
                })?;
                out.push(Landmark {
                    name: name.clone(),
                    vertex,
                    surface: Some(SurfacePoint {
                        face: face as u32,
                        weights,
                    }),
                    snap_distance: 0.0,
                });
            }
            4 => {
                let p = DVec3::new(num(1)?, num(2)?, num(3)?);
                points.push((out.len(), name.clone(), p));
                out.push(Landmark::at_vertex(name.clone(), 0));
            }
            k => {
                return Err(Error::format(format!(
                    "line {lineno}: expected name,index or name,x,y,z (or the written forms \
                     name,index,x,y,z and name,index,x,y,z,face,w0,w1,w2) but found {k} fields"
                )))
            }
        }
    }
    if !points.is_empty() {
        let named: Vec<(String, DVec3)> = points.iter().map(|(_, n, p)| (n.clone(), *p)).collect();
        for ((slot, _, _), l) in points.iter().zip(attach_to_surface(mesh, &named)?) {
            out[*slot] = l;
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

/// Format landmarks as `name,index,x,y,z` lines (with a header) at `mesh`'s positions, with
/// the columns `face,w0,w1,w2` when any landmark is a surface point (module docs).
pub fn format_landmarks(landmarks: &[Landmark], mesh: &Mesh) -> Result<String> {
    let surface = landmarks.iter().any(|l| l.surface.is_some());
    let mut s = String::from(if surface {
        "name,index,x,y,z,face,w0,w1,w2\n"
    } else {
        "name,index,x,y,z\n"
    });
    for l in landmarks {
        if l.vertex as usize >= mesh.n_vertices() {
            return Err(Error::invalid_input(format!(
                "landmark \"{}\" refers to vertex {}, but the mesh has {} vertices",
                l.name,
                l.vertex,
                mesh.n_vertices()
            )));
        }
        let p = l.position(mesh)?;
        let name = if l.name.contains(',') || l.name.contains('"') {
            format!("\"{}\"", l.name.replace('"', ""))
        } else {
            l.name.clone()
        };
        s.push_str(&format!("{name},{},{},{},{}", l.vertex, p.x, p.y, p.z));
        match (&l.surface, surface) {
            (Some(sp), _) => s.push_str(&format!(
                ",{},{},{},{}",
                sp.face, sp.weights[0], sp.weights[1], sp.weights[2]
            )),
            (None, true) => s.push_str(",,,,"),
            (None, false) => {}
        }
        s.push('\n');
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
    fn reads_indices_and_surface_points_and_round_trips() {
        let m = icosphere(2, 10.0, DVec3::ZERO);
        let p7 = m.positions()[7];
        // A point 0.5 mm radially out of vertex 7 (its closest surface point is the vertex) and
        // one 0.3 mm out of the centre of face 11 (the centre itself, weights 1/3 each).
        let f = m.faces()[11];
        let c = f.iter().map(|&v| m.positions()[v as usize]).sum::<DVec3>() / 3.0;
        let n = m.face_area_vectors()[11].normalize();
        let q = c + 0.3 * n;
        let out7 = p7 * (1.0 + 0.5 / p7.length());
        let text = format!(
            "name,x,y,z\n# comment\ntip, 5\n\"dens\",{},{},{}\nmid,{},{},{}\n\n",
            out7.x, out7.y, out7.z, q.x, q.y, q.z
        );
        let l = parse_landmarks(&text, &m).unwrap();
        assert_eq!(l.len(), 3);
        assert_eq!(
            (l[0].name.as_str(), l[0].vertex, l[0].surface),
            ("tip", 5, None)
        );
        assert_eq!((l[1].name.as_str(), l[1].vertex), ("dens", 7));
        assert!((l[1].snap_distance - 0.5).abs() < 1e-9);
        assert!((l[1].position(&m).unwrap() - p7).length() < 1e-9);
        let sp = l[2].surface.unwrap();
        assert_eq!(sp.face, 11);
        assert!(sp.weights.iter().all(|w| (w - 1.0 / 3.0).abs() < 1e-9));
        assert!((l[2].snap_distance - 0.3).abs() < 1e-9);
        assert!((l[2].position(&m).unwrap() - c).length() < 1e-9);
        assert!(f.contains(&l[2].vertex));

        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("lm.csv");
        write_landmarks(&path, &l, &m).unwrap();
        let written = std::fs::read_to_string(&path).unwrap();
        assert!(written.starts_with("name,index,x,y,z,face,w0,w1,w2\n"));
        let p5 = m.positions()[5];
        assert!(written.contains(&format!("tip,5,{},{},{},,,,\n", p5.x, p5.y, p5.z)));
        // Read back against a moved mesh of the same connectivity: the same points, moved.
        let moved = Mesh::new(
            m.positions().iter().map(|p| *p * 2.0 + DVec3::Y).collect(),
            m.faces().to_vec(),
        )
        .unwrap();
        let back = read_landmarks(&path, &moved).unwrap();
        assert_eq!(back[0].surface, None);
        for (a, b) in l.iter().zip(&back) {
            assert_eq!((&a.name, a.vertex), (&b.name, b.vertex));
            let want = a.position(&m).unwrap() * 2.0 + DVec3::Y;
            assert!((b.position(&moved).unwrap() - want).length() < 1e-9);
        }
        // Vertex landmarks alone keep the five-column form.
        let only = vec![l[0].clone()];
        write_landmarks(&path, &only, &m).unwrap();
        assert_eq!(
            std::fs::read_to_string(&path).unwrap(),
            format!("name,index,x,y,z\ntip,5,{},{},{}\n", p5.x, p5.y, p5.z)
        );
    }

    #[test]
    fn the_surface_form_is_checked() {
        let m = icosphere(1, 1.0, DVec3::ZERO);
        let nf = m.n_faces();
        let e = parse_landmarks(&format!("a,0,0,0,0,{nf},1,0,0\n"), &m).unwrap_err();
        assert!(e.message().contains("face") && e.message().contains("line 1"));
        let e = parse_landmarks("a,0,0,0,0,1,0.5,0.5,0.5\n", &m).unwrap_err();
        assert!(e.message().contains("barycentric"), "{}", e.message());
        let e = parse_landmarks("a,0,0,0,0,x,1,0,0\n", &m).unwrap_err();
        assert!(e.message().contains("\"x\""), "{}", e.message());
        let l = parse_landmarks("a,3,0,0,0,1,0.25,0.25,0.5\n", &m).unwrap();
        assert_eq!(l[0].vertex, 3);
        assert_eq!(l[0].surface.unwrap().face, 1);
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
