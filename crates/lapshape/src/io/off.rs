//! Object File Format (`.off`), read and write.
//!
//! Read: an `OFF` header (counts may follow on the same line), `#` comments, a counts line
//! `#V #F #E`, #V lines `x y z`, #F lines `k i1 … ik [colour]`; polygons are fan-triangulated
//! (with a warning). Write: `OFF`, counts, shortest round-trip decimals (exact), `3 a b c`.

use std::io::Write;

use glam::DVec3;

use super::mesh_data::{MeshFile, PointData};
use super::parse::{
    check_count, fan, fan_warning, finite_point, parse_count, parse_f64, parse_i64, put,
    vertex_index, Cursor,
};
use crate::error::{Error, Result};
use crate::io::ReadLimits;
use crate::mesh::Mesh;

/// The next non-empty, comment-stripped line split into words.
fn words<'a>(c: &mut Cursor<'a>, what: &str) -> Result<Vec<&'a str>> {
    loop {
        let l = c
            .text_line(what)?
            .ok_or_else(|| Error::format(format!("file ends before {what} (truncated)")))?;
        let l = l.split('#').next().unwrap_or("");
        let w: Vec<&str> = l.split_ascii_whitespace().collect();
        if !w.is_empty() {
            return Ok(w);
        }
    }
}

/// Parse OFF bytes.
pub fn read(bytes: &[u8], limits: &ReadLimits) -> Result<MeshFile> {
    let mut c = Cursor::new(bytes);
    let mut head = words(&mut c, "the OFF header")?;
    if head[0] != "OFF" {
        return Err(Error::format(format!(
            "not an OFF file: the header must be `OFF`, found {:?}",
            head[0]
        )));
    }
    head.remove(0);
    if head.is_empty() {
        head = words(&mut c, "the OFF counts line")?;
    }
    if head.len() < 2 {
        return Err(Error::format(
            "OFF counts line needs `#vertices #faces [#edges]`",
        ));
    }
    let nv = parse_count(head[0].as_bytes(), "OFF vertex count")?;
    let nf = parse_count(head[1].as_bytes(), "OFF face count")?;
    check_count(nv, 6, 24, c.remaining() + 1, limits, "OFF vertices")?;
    check_count(nf, 8, 12, c.remaining() + 1, limits, "OFF faces")?;
    let nv = nv as usize;
    let mut positions = Vec::with_capacity(nv);
    for i in 0..nv {
        let what = format!("vertex {i}");
        let w = words(&mut c, &what)?;
        if w.len() < 3 {
            return Err(Error::format(format!("{what} needs three coordinates")));
        }
        let mut xyz = [0.0; 3];
        for (x, t) in xyz.iter_mut().zip(&w) {
            *x = parse_f64(t.as_bytes(), &what)?;
        }
        positions.push(finite_point(DVec3::from_array(xyz), i)?);
    }
    let mut faces = Vec::with_capacity(nf as usize);
    let mut n_fan = 0;
    let mut idx = Vec::new();
    for fi in 0..nf as usize {
        let what = format!("face {fi}");
        let w = words(&mut c, &what)?;
        let k = parse_count(w[0].as_bytes(), &what)? as usize;
        if w.len() - 1 < k {
            return Err(Error::format(format!(
                "{what} declares {k} corners but lists {}",
                w.len() - 1
            )));
        }
        idx.clear();
        for t in &w[1..=k] {
            idx.push(vertex_index(parse_i64(t.as_bytes(), &what)?, nv, fi)?);
        }
        if fan(&idx, fi, &mut faces)? {
            n_fan += 1;
        }
    }
    let mesh = Mesh::new(positions, faces)?;
    Ok(MeshFile {
        mesh,
        warnings: fan_warning(n_fan).into_iter().collect(),
        point_data: PointData::default(),
    })
}

/// Write `mesh` as OFF.
pub fn write(w: &mut dyn Write, mesh: &Mesh) -> Result<()> {
    let mut s = String::with_capacity(40 * mesh.n_vertices() + 30 * mesh.n_faces());
    s.push_str(&format!(
        "OFF\n# written by lapshape SPACE=RAS\n{} {} 0\n",
        mesh.n_vertices(),
        mesh.n_faces()
    ));
    for p in mesh.positions() {
        s.push_str(&format!("{:?} {:?} {:?}\n", p.x, p.y, p.z));
    }
    for f in mesh.faces() {
        s.push_str(&format!("3 {} {} {}\n", f[0], f[1], f[2]));
    }
    put(w, s.as_bytes())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn comments_counts_on_header_and_quads() {
        let s = "OFF 4 1 0\n# a comment\n0 0 0\n1 0 0\n1 1 0 # c\n0 1 0\n4 0 1 2 3 255 0 0\n";
        let f = read(s.as_bytes(), &ReadLimits::default()).unwrap();
        assert_eq!(f.mesh.faces(), &[[0, 1, 2], [0, 2, 3]]);
        assert_eq!(f.warnings.len(), 1);
    }
}
