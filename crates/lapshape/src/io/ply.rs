//! Stanford PLY (`.ply`): `ascii`, `binary_little_endian` and `binary_big_endian`, read and write.
//!
//! Read: element `vertex` with scalar properties `x y z` (any numeric type); every other vertex
//! property is read by its size and returned as point data (scalars; a `name_x name_y name_z`
//! triple becomes a vector `name`); list properties on vertices are skipped. Element `face` with a
//! list property `vertex_indices` or `vertex_index` (any integer count/index types); polygons with
//! more than three corners are fan-triangulated with a warning. Other elements are skipped.
//!
//! Write: `x y z` and point data as `property double`, faces as `list uchar int vertex_indices`.

use std::io::Write;

use glam::DVec3;

use super::mesh_data::{MeshFile, PointData};
use super::parse::{
    check_count, fan, fan_warning, finite_point, parse_count, parse_f64, put, vertex_index, Cursor,
};
use crate::error::{Error, Result};
use crate::io::ReadLimits;
use crate::mesh::Mesh;

/// PLY encoding to write.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum PlyEncoding {
    /// `binary_little_endian 1.0` (the default).
    #[default]
    BinaryLittleEndian,
    /// `binary_big_endian 1.0`.
    BinaryBigEndian,
    /// `ascii 1.0` with shortest round-trip decimals (exact).
    Ascii,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum PType {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    F32,
    F64,
}

impl PType {
    fn parse(s: &str) -> Result<PType> {
        Ok(match s {
            "char" | "int8" => PType::I8,
            "uchar" | "uint8" => PType::U8,
            "short" | "int16" => PType::I16,
            "ushort" | "uint16" => PType::U16,
            "int" | "int32" => PType::I32,
            "uint" | "uint32" => PType::U32,
            "float" | "float32" => PType::F32,
            "double" | "float64" => PType::F64,
            _ => return Err(Error::format(format!("unknown PLY property type {s:?}"))),
        })
    }

    fn size(self) -> usize {
        match self {
            PType::I8 | PType::U8 => 1,
            PType::I16 | PType::U16 => 2,
            PType::I32 | PType::U32 | PType::F32 => 4,
            PType::F64 => 8,
        }
    }

    fn decode(self, b: &[u8], big: bool) -> f64 {
        let mut a = [0u8; 8];
        let n = self.size().min(b.len());
        a[..n].copy_from_slice(&b[..n]);
        if big {
            a[..n].reverse();
        }
        // `a` now holds the value little-endian.
        match self {
            PType::I8 => a[0] as i8 as f64,
            PType::U8 => a[0] as f64,
            PType::I16 => i16::from_le_bytes([a[0], a[1]]) as f64,
            PType::U16 => u16::from_le_bytes([a[0], a[1]]) as f64,
            PType::I32 => i32::from_le_bytes([a[0], a[1], a[2], a[3]]) as f64,
            PType::U32 => u32::from_le_bytes([a[0], a[1], a[2], a[3]]) as f64,
            PType::F32 => f32::from_le_bytes([a[0], a[1], a[2], a[3]]) as f64,
            PType::F64 => f64::from_le_bytes(a),
        }
    }
}

#[derive(Debug, Clone)]
enum Prop {
    Scalar(String, PType),
    List(String, PType, PType),
}

#[derive(Debug, Clone)]
struct Element {
    name: String,
    count: u64,
    props: Vec<Prop>,
}

#[derive(Clone, Copy, PartialEq, Eq)]
enum Fmt {
    Ascii,
    Le,
    Be,
}

struct Body<'a> {
    c: Cursor<'a>,
    fmt: Fmt,
}

impl Body<'_> {
    fn value(&mut self, t: PType, what: &str) -> Result<f64> {
        match self.fmt {
            Fmt::Ascii => parse_f64(self.c.need_token(what)?, what),
            Fmt::Le | Fmt::Be => {
                let b = self.c.take(t.size(), what)?;
                Ok(t.decode(b, self.fmt == Fmt::Be))
            }
        }
    }

    fn int(&mut self, t: PType, what: &str) -> Result<i64> {
        let v = self.value(t, what)?;
        if v.fract() != 0.0 || !v.is_finite() || v.abs() > 9.0e15 {
            return Err(Error::format(format!("{what}: {v} is not an integer")));
        }
        Ok(v as i64)
    }
}

/// Parse PLY bytes.
pub fn read(bytes: &[u8], limits: &ReadLimits) -> Result<MeshFile> {
    let mut c = Cursor::new(bytes);
    if c.text_line("the PLY magic line")?.map(str::trim_end) != Some("ply") {
        return Err(Error::format(
            "not a PLY file: the first line must be `ply`",
        ));
    }
    let mut fmt = None;
    let mut elements: Vec<Element> = Vec::new();
    loop {
        let line = c
            .text_line("the PLY header")?
            .ok_or_else(|| Error::format("PLY header has no end_header line (truncated)"))?;
        let w: Vec<&str> = line.split_ascii_whitespace().collect();
        match w.as_slice() {
            [] => {}
            ["end_header"] => break,
            ["comment", ..] | ["obj_info", ..] => {}
            ["format", f, _version] => {
                fmt = Some(match *f {
                    "ascii" => Fmt::Ascii,
                    "binary_little_endian" => Fmt::Le,
                    "binary_big_endian" => Fmt::Be,
                    _ => return Err(Error::format(format!("unknown PLY format {f:?}"))),
                })
            }
            ["element", name, count] => elements.push(Element {
                name: name.to_string(),
                count: parse_count(count.as_bytes(), "PLY element count")?,
                props: Vec::new(),
            }),
            ["property", "list", ct, it, name] => {
                let e = elements
                    .last_mut()
                    .ok_or_else(|| Error::format("PLY property before any element"))?;
                e.props.push(Prop::List(
                    name.to_string(),
                    PType::parse(ct)?,
                    PType::parse(it)?,
                ));
            }
            ["property", t, name] => {
                let e = elements
                    .last_mut()
                    .ok_or_else(|| Error::format("PLY property before any element"))?;
                e.props
                    .push(Prop::Scalar(name.to_string(), PType::parse(t)?));
            }
            _ => {
                return Err(Error::format(format!(
                    "unrecognised PLY header line {line:?}"
                )))
            }
        }
    }
    let fmt = fmt.ok_or_else(|| Error::format("PLY header has no format line"))?;
    let mut b = Body { c, fmt };

    let mut positions: Option<Vec<DVec3>> = None;
    let mut extras: Vec<(String, Vec<f64>)> = Vec::new();
    let mut polys: Option<Vec<[u32; 3]>> = None;
    let mut raw_faces: Vec<Vec<i64>> = Vec::new();
    let mut n_fan = 0usize;
    let mut warnings = Vec::new();

    for e in &elements {
        let min_row: u64 = e
            .props
            .iter()
            .map(|p| match (fmt, p) {
                (Fmt::Ascii, _) => 2,
                (_, Prop::Scalar(_, t)) => t.size() as u64,
                (_, Prop::List(_, ct, _)) => ct.size() as u64,
            })
            .sum::<u64>()
            .max(1);
        let what = format!("PLY element {}", e.name);
        let remaining = b.c.remaining() + usize::from(fmt == Fmt::Ascii);
        let alloc = 8 * e.props.len().max(1) as u64;
        check_count(e.count, min_row, alloc, remaining, limits, &what)?;
        let n = e.count as usize;
        if e.name == "vertex" {
            if positions.is_some() {
                return Err(Error::format("PLY file has two vertex elements"));
            }
            let find = |name: &str| {
                e.props
                    .iter()
                    .position(|p| matches!(p, Prop::Scalar(s, _) if s == name))
            };
            let (ix, iy, iz) = match (find("x"), find("y"), find("z")) {
                (Some(x), Some(y), Some(z)) => (x, y, z),
                _ => {
                    return Err(Error::format(
                        "PLY vertex element lacks scalar properties x, y and z",
                    ))
                }
            };
            let extra_idx: Vec<usize> = (0..e.props.len())
                .filter(|&i| i != ix && i != iy && i != iz)
                .filter(|&i| matches!(e.props[i], Prop::Scalar(..)))
                .collect();
            let mut cols: Vec<Vec<f64>> = extra_idx.iter().map(|_| Vec::with_capacity(n)).collect();
            let mut pos = Vec::with_capacity(n);
            let mut row = vec![0.0; e.props.len()];
            for vi in 0..n {
                for (pi, p) in e.props.iter().enumerate() {
                    match p {
                        Prop::Scalar(name, t) => {
                            row[pi] = b.value(*t, &format!("vertex {vi} property {name}"))?
                        }
                        Prop::List(name, ct, it) => {
                            let what = format!("vertex {vi} list {name}");
                            let k = b.int(*ct, &what)?;
                            if k < 0 {
                                return Err(Error::format(format!("{what}: negative count")));
                            }
                            for _ in 0..k {
                                b.value(*it, &what)?;
                            }
                        }
                    }
                }
                pos.push(finite_point(DVec3::new(row[ix], row[iy], row[iz]), vi)?);
                for (col, &i) in cols.iter_mut().zip(&extra_idx) {
                    col.push(row[i]);
                }
            }
            for (col, &i) in cols.into_iter().zip(&extra_idx) {
                if let Prop::Scalar(name, _) = &e.props[i] {
                    extras.push((name.clone(), col));
                }
            }
            positions = Some(pos);
        } else if e.name == "face" {
            if !raw_faces.is_empty() || polys.is_some() {
                return Err(Error::format("PLY file has two face elements"));
            }
            let li = e
                .props
                .iter()
                .position(|p| {
                    matches!(p, Prop::List(s, ..) if s == "vertex_indices" || s == "vertex_index")
                })
                .ok_or_else(|| {
                    Error::format("PLY face element has no list property vertex_indices")
                })?;
            raw_faces.reserve(n);
            for fi in 0..n {
                for (pi, p) in e.props.iter().enumerate() {
                    match p {
                        Prop::Scalar(name, t) => {
                            b.value(*t, &format!("face {fi} property {name}"))?;
                        }
                        Prop::List(name, ct, it) => {
                            let what = format!("face {fi} list {name}");
                            let k = b.int(*ct, &what)?;
                            if k < 0 {
                                return Err(Error::format(format!("{what}: negative count")));
                            }
                            let minb = if fmt == Fmt::Ascii {
                                2
                            } else {
                                it.size() as u64
                            };
                            check_count(k as u64, minb, 8, b.c.remaining() + 1, limits, &what)?;
                            let mut idx = Vec::with_capacity(if pi == li { k as usize } else { 0 });
                            for _ in 0..k {
                                let v = b.int(*it, &what)?;
                                if pi == li {
                                    idx.push(v);
                                }
                            }
                            if pi == li {
                                raw_faces.push(idx);
                            }
                        }
                    }
                }
            }
            polys = Some(Vec::new());
        } else {
            for ri in 0..n {
                for p in &e.props {
                    let what = format!("element {} row {ri}", e.name);
                    match p {
                        Prop::Scalar(_, t) => {
                            b.value(*t, &what)?;
                        }
                        Prop::List(_, ct, it) => {
                            let k = b.int(*ct, &what)?;
                            if k < 0 {
                                return Err(Error::format(format!("{what}: negative count")));
                            }
                            for _ in 0..k {
                                b.value(*it, &what)?;
                            }
                        }
                    }
                }
            }
            if n > 0 {
                warnings.push(format!("skipped PLY element {} ({n} rows)", e.name));
            }
        }
    }
    let positions = positions.ok_or_else(|| Error::format("PLY file has no vertex element"))?;
    if polys.is_none() {
        return Err(Error::format("PLY file has no face element"));
    }
    let nv = positions.len();
    let mut faces = Vec::with_capacity(raw_faces.len());
    let mut idx = Vec::new();
    for (fi, f) in raw_faces.iter().enumerate() {
        idx.clear();
        for &v in f {
            idx.push(vertex_index(v, nv, fi)?);
        }
        if fan(&idx, fi, &mut faces)? {
            n_fan += 1;
        }
    }
    warnings.extend(fan_warning(n_fan));

    // Point data: name_x/_y/_z triples become vectors, the rest scalars.
    let mut point_data = PointData::default();
    let mut used = vec![false; extras.len()];
    for i in 0..extras.len() {
        if let Some(base) = extras[i].0.strip_suffix("_x") {
            let find = |suf: &str| {
                extras
                    .iter()
                    .position(|(n, _)| *n == format!("{base}{suf}"))
            };
            if let (Some(j), Some(k)) = (find("_y"), find("_z")) {
                let v = (0..nv)
                    .map(|r| DVec3::new(extras[i].1[r], extras[j].1[r], extras[k].1[r]))
                    .collect();
                point_data.vectors.push((base.to_string(), v));
                used[i] = true;
                used[j] = true;
                used[k] = true;
            }
        }
    }
    for (i, (name, col)) in extras.into_iter().enumerate() {
        if !used[i] {
            point_data.scalars.push((name, col));
        }
    }
    let mesh = Mesh::new(positions, faces)?;
    Ok(MeshFile {
        mesh,
        warnings,
        point_data,
    })
}

/// Write `mesh` and `data` as PLY.
pub fn write(w: &mut dyn Write, mesh: &Mesh, data: &PointData, enc: PlyEncoding) -> Result<()> {
    data.check(mesh.n_vertices())?;
    if mesh.n_vertices() > i32::MAX as usize {
        return Err(Error::invalid_input(
            "too many vertices for PLY int vertex indices",
        ));
    }
    let mut h = String::from("ply\nformat ");
    h.push_str(match enc {
        PlyEncoding::BinaryLittleEndian => "binary_little_endian 1.0\n",
        PlyEncoding::BinaryBigEndian => "binary_big_endian 1.0\n",
        PlyEncoding::Ascii => "ascii 1.0\n",
    });
    h.push_str("comment written by lapshape SPACE=RAS\n");
    h.push_str(&format!("element vertex {}\n", mesh.n_vertices()));
    h.push_str("property double x\nproperty double y\nproperty double z\n");
    for (name, _) in &data.scalars {
        h.push_str(&format!("property double {name}\n"));
    }
    for (name, _) in &data.vectors {
        for s in ["x", "y", "z"] {
            h.push_str(&format!("property double {name}_{s}\n"));
        }
    }
    h.push_str(&format!(
        "element face {}\nproperty list uchar int vertex_indices\nend_header\n",
        mesh.n_faces()
    ));
    put(w, h.as_bytes())?;
    let nv = mesh.n_vertices();
    let ncol = 3 + data.scalars.len() + 3 * data.vectors.len();
    let mut row = Vec::with_capacity(ncol);
    let mut buf: Vec<u8> = Vec::with_capacity(nv * ncol * 8 + mesh.n_faces() * 13);
    for i in 0..nv {
        row.clear();
        row.extend_from_slice(&mesh.positions()[i].to_array());
        for (_, v) in &data.scalars {
            row.push(v[i]);
        }
        for (_, v) in &data.vectors {
            row.extend_from_slice(&v[i].to_array());
        }
        match enc {
            PlyEncoding::BinaryLittleEndian => row
                .iter()
                .for_each(|x| buf.extend_from_slice(&x.to_le_bytes())),
            PlyEncoding::BinaryBigEndian => row
                .iter()
                .for_each(|x| buf.extend_from_slice(&x.to_be_bytes())),
            PlyEncoding::Ascii => {
                let s: Vec<String> = row.iter().map(|x| format!("{x:?}")).collect();
                buf.extend_from_slice(s.join(" ").as_bytes());
                buf.push(b'\n');
            }
        }
    }
    for f in mesh.faces() {
        match enc {
            PlyEncoding::Ascii => {
                buf.extend_from_slice(format!("3 {} {} {}\n", f[0], f[1], f[2]).as_bytes())
            }
            PlyEncoding::BinaryLittleEndian => {
                buf.push(3);
                f.iter()
                    .for_each(|&v| buf.extend_from_slice(&(v as i32).to_le_bytes()));
            }
            PlyEncoding::BinaryBigEndian => {
                buf.push(3);
                f.iter()
                    .for_each(|&v| buf.extend_from_slice(&(v as i32).to_be_bytes()));
            }
        }
    }
    put(w, &buf)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::error::ErrorKind;

    #[test]
    fn ascii_with_extras_and_quads() {
        let s = "ply\nformat ascii 1.0\ncomment hi\nelement vertex 4\nproperty float x\n\
            property float y\nproperty float z\nproperty uchar red\nelement face 1\n\
            property list uint8 int32 vertex_index\nproperty int tag\nelement edge 1\n\
            property int a\nproperty int b\nend_header\n0 0 0 9\n1 0 0 8\n1 1 0 7\n0 1 0 6\n\
            4 0 1 2 3 5\n0 1\n";
        let f = read(s.as_bytes(), &ReadLimits::default()).unwrap();
        assert_eq!(f.mesh.faces(), &[[0, 1, 2], [0, 2, 3]]);
        assert_eq!(f.point_data.scalar("red"), Some(&[9.0, 8.0, 7.0, 6.0][..]));
        assert_eq!(f.warnings.len(), 2);
    }

    #[test]
    fn binary_big_endian_skips_properties_by_size() {
        let mut b = b"ply\r\nformat binary_big_endian 1.0\r\nelement vertex 3\r\n\
            property float x\r\nproperty short q\r\nproperty float y\r\nproperty float z\r\n\
            property list uchar int junk\r\nelement face 1\r\nproperty uchar flags\r\n\
            property list uint8 uint32 vertex_indices\r\nend_header\r\n"
            .to_vec();
        for (i, p) in [[0f32, 0., 0.], [1., 0., 0.], [0., 1., 0.]]
            .iter()
            .enumerate()
        {
            b.extend_from_slice(&p[0].to_be_bytes());
            b.extend_from_slice(&(i as i16 - 1).to_be_bytes());
            b.extend_from_slice(&p[1].to_be_bytes());
            b.extend_from_slice(&p[2].to_be_bytes());
            b.push(1);
            b.extend_from_slice(&7i32.to_be_bytes());
        }
        b.push(9);
        b.push(3);
        for v in [0u32, 1, 2] {
            b.extend_from_slice(&v.to_be_bytes());
        }
        let f = read(&b, &ReadLimits::default()).unwrap();
        assert_eq!(f.mesh.faces(), &[[0, 1, 2]]);
        assert_eq!(f.mesh.positions()[1], DVec3::new(1.0, 0.0, 0.0));
        assert_eq!(f.point_data.scalar("q"), Some(&[-1.0, 0.0, 1.0][..]));
        b.pop();
        assert_eq!(
            read(&b, &ReadLimits::default()).unwrap_err().kind(),
            ErrorKind::Format
        );
    }

    #[test]
    fn bad_index_names_face() {
        let s = "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n\
            property float z\nelement face 1\nproperty list uchar int vertex_indices\n\
            end_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 3\n";
        let e = read(s.as_bytes(), &ReadLimits::default()).unwrap_err();
        assert_eq!(e.kind(), ErrorKind::InvalidMesh);
        assert!(e.message().contains("face 0"));
    }
}
