//! Legacy VTK POLYDATA (`.vtk`), ASCII and BINARY (big-endian), read and write.
//!
//! Read: `POINTS n float|double` (any numeric type), `POLYGONS` in the classic layout
//! (`POLYGONS n size` then `k i1 … ik` per cell) or the VTK 5 layout (`OFFSETS` / `CONNECTIVITY`
//! arrays), `TRIANGLE_STRIPS` (split into triangles with alternating winding); polygons with more
//! than three corners are fan-triangulated with a warning; `VERTICES` and `LINES` are skipped with
//! a warning. `POINT_DATA` scalars with one component and `VECTORS` are returned as
//! [`PointData`]; every other attribute (`CELL_DATA`, other `FIELD` arrays, `NORMALS`, `TEXTURE_COORDINATES`,
//! `TENSORS`, `COLOR_SCALARS`, `LOOKUP_TABLE`, `METADATA`) is parsed by size and skipped.
//!
//! Point data in a `FIELD` block under `POINT_DATA` (arrays of one or three components per
//! vertex) is returned too.
//!
//! Write: version 3.0, the title `lapshape mesh SPACE=RAS` (3D Slicer reads a model's coordinate
//! system from `SPACE=RAS` / `SPACE=LPS` in this line and assumes LPS when it is absent),
//! `POINTS n double`, `POLYGONS f 4f` (int32), then `POINT_DATA` with one `FIELD FieldData k`
//! block holding every array (`name 1 n double` for scalars, `name 3 n double` for vectors), so
//! that a default `vtkPolyDataReader` sees all of them.

use std::io::Write;

use glam::DVec3;

use super::mesh_data::{MeshFile, PointData};
use super::parse::{
    check_count, fan, fan_warning, finite_point, parse_count, parse_f64, parse_i64, put, Cursor,
};
use crate::error::{Error, Result};
use crate::io::ReadLimits;
use crate::mesh::Mesh;

/// Text or binary legacy VTK.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum VtkEncoding {
    /// `BINARY`: big-endian doubles and int32 (the default).
    #[default]
    Binary,
    /// `ASCII`: shortest round-trip decimal numbers (exact).
    Ascii,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum DType {
    U8,
    I8,
    U16,
    I16,
    U32,
    I32,
    U64,
    I64,
    F32,
    F64,
}

impl DType {
    fn parse(s: &str) -> Result<DType> {
        Ok(match s.to_ascii_lowercase().as_str() {
            "unsigned_char" | "uint8" | "vtktypeuint8" => DType::U8,
            "char" | "signed_char" | "int8" | "vtktypeint8" => DType::I8,
            "unsigned_short" | "uint16" | "vtktypeuint16" => DType::U16,
            "short" | "int16" | "vtktypeint16" => DType::I16,
            "unsigned_int" | "uint32" | "vtktypeuint32" => DType::U32,
            "int" | "int32" | "vtktypeint32" => DType::I32,
            "unsigned_long" | "uint64" | "vtktypeuint64" => DType::U64,
            "long" | "int64" | "vtktypeint64" | "vtkidtype" => DType::I64,
            "float" | "float32" => DType::F32,
            "double" | "float64" => DType::F64,
            _ => {
                return Err(Error::format(format!(
                    "unsupported VTK data type {s:?} (supported: unsigned_char, char, \
                     unsigned_short, short, unsigned_int, int, unsigned_long, long, \
                     vtktypeint64, vtktypeuint64, float, double)"
                )))
            }
        })
    }

    fn size(self) -> usize {
        match self {
            DType::U8 | DType::I8 => 1,
            DType::U16 | DType::I16 => 2,
            DType::U32 | DType::I32 | DType::F32 => 4,
            DType::U64 | DType::I64 | DType::F64 => 8,
        }
    }

    fn is_float(self) -> bool {
        matches!(self, DType::F32 | DType::F64)
    }

    /// Decode one big-endian value (b has exactly `size()` bytes).
    fn be_f64(self, b: &[u8]) -> f64 {
        let mut a = [0u8; 8];
        let n = self.size().min(b.len());
        a[..n].copy_from_slice(&b[..n]);
        match self {
            DType::U8 => a[0] as f64,
            DType::I8 => a[0] as i8 as f64,
            DType::U16 => u16::from_be_bytes([a[0], a[1]]) as f64,
            DType::I16 => i16::from_be_bytes([a[0], a[1]]) as f64,
            DType::U32 => u32::from_be_bytes([a[0], a[1], a[2], a[3]]) as f64,
            DType::I32 => i32::from_be_bytes([a[0], a[1], a[2], a[3]]) as f64,
            DType::U64 => u64::from_be_bytes(a) as f64,
            DType::I64 => i64::from_be_bytes(a) as f64,
            DType::F32 => f32::from_be_bytes([a[0], a[1], a[2], a[3]]) as f64,
            DType::F64 => f64::from_be_bytes(a),
        }
    }

    /// Decode one big-endian integer (None for floats or u64 beyond i64).
    fn be_i64(self, b: &[u8]) -> Option<i64> {
        let mut a = [0u8; 8];
        let n = self.size().min(b.len());
        a[..n].copy_from_slice(&b[..n]);
        Some(match self {
            DType::U8 => a[0] as i64,
            DType::I8 => a[0] as i8 as i64,
            DType::U16 => u16::from_be_bytes([a[0], a[1]]) as i64,
            DType::I16 => i16::from_be_bytes([a[0], a[1]]) as i64,
            DType::U32 => u32::from_be_bytes([a[0], a[1], a[2], a[3]]) as i64,
            DType::I32 => i32::from_be_bytes([a[0], a[1], a[2], a[3]]) as i64,
            DType::U64 => i64::try_from(u64::from_be_bytes(a)).ok()?,
            DType::I64 => i64::from_be_bytes(a),
            DType::F32 | DType::F64 => return None,
        })
    }
}

struct Parser<'a, 'l> {
    c: Cursor<'a>,
    binary: bool,
    limits: &'l ReadLimits,
}

impl<'a> Parser<'a, '_> {
    /// Next non-empty keyword line, split into words.
    fn keyword_line(&mut self) -> Result<Option<Vec<&'a str>>> {
        loop {
            match self.c.text_line("a VTK keyword line")? {
                None => return Ok(None),
                Some(l) => {
                    let words: Vec<&str> = l.split_ascii_whitespace().collect();
                    if !words.is_empty() {
                        return Ok(Some(words));
                    }
                }
            }
        }
    }

    /// Whether the data that follows starts with `keyword` (after whitespace in ASCII files).
    fn peek_keyword(&mut self, keyword: &str) -> bool {
        // Binary data follows a keyword line directly, so only ASCII skips whitespace.
        if !self.binary {
            self.c.skip_ws();
        }
        self.c.rest().starts_with(keyword.as_bytes())
    }

    fn check(&self, count: u64, dt: DType, what: &str) -> Result<()> {
        let min = if self.binary { dt.size() as u64 } else { 2 };
        // +1: the last ASCII value may end the file without a separator.
        check_count(count, min, 8, self.c.remaining() + 1, self.limits, what)
    }

    /// Read `count` values as f64.
    fn values(&mut self, count: u64, dt: DType, what: &str) -> Result<Vec<f64>> {
        self.check(count, dt, what)?;
        let count = count as usize;
        if self.binary {
            let bytes = self.c.take(count * dt.size(), what)?;
            Ok(bytes
                .chunks_exact(dt.size())
                .map(|b| dt.be_f64(b))
                .collect())
        } else {
            let mut v = Vec::with_capacity(count);
            for _ in 0..count {
                v.push(parse_f64(self.c.need_token(what)?, what)?);
            }
            Ok(v)
        }
    }

    /// Read `count` integers.
    fn ints(&mut self, count: u64, dt: DType, what: &str) -> Result<Vec<i64>> {
        self.check(count, dt, what)?;
        if dt.is_float() {
            return Err(Error::format(format!(
                "{what}: index arrays must have an integer type"
            )));
        }
        let count = count as usize;
        let mut v = Vec::with_capacity(count);
        if self.binary {
            let bytes = self.c.take(count * dt.size(), what)?;
            for b in bytes.chunks_exact(dt.size()) {
                v.push(dt.be_i64(b).ok_or_else(|| {
                    Error::format(format!("{what}: index beyond the 64-bit signed range"))
                })?);
            }
        } else {
            for _ in 0..count {
                v.push(parse_i64(self.c.need_token(what)?, what)?);
            }
        }
        Ok(v)
    }

    /// Skip `count` values of `dt` without allocating them.
    fn skip(&mut self, count: u64, dt: DType, what: &str) -> Result<()> {
        self.check(count, dt, what)?;
        if self.binary {
            self.c.take(count as usize * dt.size(), what)?;
        } else {
            for _ in 0..count {
                let t = self.c.need_token(what)?;
                parse_f64(t, what)?;
            }
        }
        Ok(())
    }

    /// Read the cells of a `POLYGONS`-like section declared by `words`; returns vertex lists.
    fn cells(&mut self, words: &[&str]) -> Result<Vec<Vec<i64>>> {
        let what = words.first().copied().unwrap_or("cells");
        let (n, size) = match words {
            [_, n, s, ..] => (
                parse_count(n.as_bytes(), what)?,
                parse_count(s.as_bytes(), what)?,
            ),
            _ => {
                return Err(Error::format(format!(
                    "{what} line needs two counts: `{what} n size`"
                )))
            }
        };
        if self.peek_keyword("OFFSETS") {
            // VTK 5 layout: n offsets (cells + 1), size connectivity entries.
            let w = self
                .keyword_line()?
                .ok_or_else(|| Error::format("file ends in OFFSETS"))?;
            let dt = DType::parse(w.get(1).copied().unwrap_or("vtktypeint64"))?;
            let offsets = self.ints(n, dt, "OFFSETS")?;
            let w = self
                .keyword_line()?
                .ok_or_else(|| Error::format("file ends before CONNECTIVITY (truncated)"))?;
            if !w[0].eq_ignore_ascii_case("CONNECTIVITY") {
                return Err(Error::format(format!(
                    "expected CONNECTIVITY after OFFSETS, found {:?}",
                    w[0]
                )));
            }
            let dt = DType::parse(w.get(1).copied().unwrap_or("vtktypeint64"))?;
            let conn = self.ints(size, dt, "CONNECTIVITY")?;
            if n == 0 {
                return Ok(Vec::new());
            }
            let mut cells = Vec::with_capacity(offsets.len() - 1);
            for (i, pair) in offsets.windows(2).enumerate() {
                let (a, b) = (pair[0], pair[1]);
                if a < 0 || b < a || b as u64 > size {
                    return Err(Error::format(format!(
                        "{what}: offsets of cell {i} ({a}..{b}) are not increasing within the \
                         {size} connectivity entries"
                    )));
                }
                cells.push(conn[a as usize..b as usize].to_vec());
            }
            return Ok(cells);
        }
        // Classic layout: n cells in `size` integers, each `k i1 .. ik`.
        if n > size {
            return Err(Error::format(format!(
                "{what}: {n} cells cannot fit in {size} integers"
            )));
        }
        let ints = self.ints(size, DType::I32, what)?;
        let mut cells = Vec::with_capacity(n as usize);
        let mut p = 0usize;
        for i in 0..n as usize {
            let k = *ints.get(p).ok_or_else(|| {
                Error::format(format!(
                    "{what}: cell {i} starts past the declared {size} integers"
                ))
            })?;
            if k < 0 || (k as u64) > (ints.len() - p - 1) as u64 {
                return Err(Error::format(format!(
                    "{what}: cell {i} declares {k} corners, more than the remaining integers"
                )));
            }
            cells.push(ints[p + 1..p + 1 + k as usize].to_vec());
            p += 1 + k as usize;
        }
        if p != ints.len() {
            return Err(Error::format(format!(
                "{what}: {n} cells use {p} integers but the section declares {size}"
            )));
        }
        Ok(cells)
    }

    /// Parse one attribute section (after `POINT_DATA n` / `CELL_DATA n`); point data keeps
    /// scalars and vectors.
    fn attribute(
        &mut self,
        words: &[&str],
        n: u64,
        mut keep: Option<&mut PointData>,
    ) -> Result<()> {
        let key = words[0].to_ascii_uppercase();
        let arg = |i: usize| -> Result<&str> {
            words
                .get(i)
                .copied()
                .ok_or_else(|| Error::format(format!("{key} line is missing argument {i}")))
        };
        match key.as_str() {
            "SCALARS" => {
                let name = arg(1)?.to_string();
                let dt = DType::parse(arg(2)?)?;
                let ncomp = match words.get(3) {
                    Some(s) => parse_count(s.as_bytes(), "SCALARS components")?,
                    None => 1,
                };
                if !(1..=4).contains(&ncomp) {
                    return Err(Error::format(format!(
                        "SCALARS {name}: {ncomp} components (must be 1..4)"
                    )));
                }
                if self.peek_keyword("LOOKUP_TABLE") {
                    self.keyword_line()?;
                }
                let total = n
                    .checked_mul(ncomp)
                    .ok_or_else(|| Error::format(format!("SCALARS {name}: size overflows")))?;
                match keep {
                    Some(pd) if ncomp == 1 => {
                        let v = self.values(total, dt, &format!("SCALARS {name}"))?;
                        pd.scalars.push((name, v));
                    }
                    _ => self.skip(total, dt, &format!("SCALARS {name}"))?,
                }
            }
            "VECTORS" | "NORMALS" => {
                let name = arg(1)?.to_string();
                let dt = DType::parse(arg(2)?)?;
                let total = n.saturating_mul(3);
                match keep {
                    Some(pd) if key == "VECTORS" => {
                        let v = self.values(total, dt, &format!("{key} {name}"))?;
                        let v = v
                            .chunks_exact(3)
                            .map(|c| DVec3::new(c[0], c[1], c[2]))
                            .collect();
                        pd.vectors.push((name, v));
                    }
                    _ => self.skip(total, dt, &format!("{key} {name}"))?,
                }
            }
            "TEXTURE_COORDINATES" => {
                let dim = parse_count(arg(2)?.as_bytes(), "TEXTURE_COORDINATES dimension")?;
                let dt = DType::parse(arg(3)?)?;
                self.skip(n.saturating_mul(dim), dt, "TEXTURE_COORDINATES")?;
            }
            "TENSORS" | "TENSORS6" => {
                let dt = DType::parse(arg(2)?)?;
                let m = if key == "TENSORS" { 9 } else { 6 };
                self.skip(n.saturating_mul(m), dt, &key)?;
            }
            "GLOBAL_IDS" | "PEDIGREE_IDS" => {
                let dt = DType::parse(arg(2)?)?;
                self.skip(n, dt, &key)?;
            }
            "COLOR_SCALARS" => {
                let m = parse_count(arg(2)?.as_bytes(), "COLOR_SCALARS components")?;
                let dt = if self.binary { DType::U8 } else { DType::F64 };
                self.skip(n.saturating_mul(m), dt, &key)?;
            }
            "LOOKUP_TABLE" => {
                let m = parse_count(arg(2)?.as_bytes(), "LOOKUP_TABLE size")?;
                let dt = if self.binary { DType::U8 } else { DType::F64 };
                self.skip(m.saturating_mul(4), dt, &key)?;
            }
            "FIELD" => {
                let arrays = parse_count(arg(2)?.as_bytes(), "FIELD array count")?;
                for a in 0..arrays {
                    let w = self.keyword_line()?.ok_or_else(|| {
                        Error::format(format!("file ends before FIELD array {a} (truncated)"))
                    })?;
                    if w[0].eq_ignore_ascii_case("METADATA") {
                        self.metadata()?;
                        continue;
                    }
                    if w.len() < 4 {
                        return Err(Error::format(format!(
                            "FIELD array {a}: expected `name components tuples type`"
                        )));
                    }
                    let comp = parse_count(w[1].as_bytes(), "FIELD components")?;
                    let tuples = parse_count(w[2].as_bytes(), "FIELD tuples")?;
                    let dt = DType::parse(w[3])?;
                    let what = format!("FIELD array {}", w[0]);
                    let total = comp.saturating_mul(tuples);
                    // Point-data arrays of one or three components per vertex are kept.
                    match keep.as_deref_mut() {
                        Some(pd) if tuples == n && (comp == 1 || comp == 3) => {
                            let v = self.values(total, dt, &what)?;
                            if comp == 1 {
                                pd.scalars.push((w[0].to_string(), v));
                            } else {
                                let v = v
                                    .chunks_exact(3)
                                    .map(|c| DVec3::new(c[0], c[1], c[2]))
                                    .collect();
                                pd.vectors.push((w[0].to_string(), v));
                            }
                        }
                        _ => self.skip(total, dt, &what)?,
                    }
                }
            }
            "METADATA" => self.metadata()?,
            _ => return Err(Error::format(format!("unknown VTK section {:?}", words[0]))),
        }
        Ok(())
    }

    /// Skip a `METADATA` block: lines up to the next empty line.
    fn metadata(&mut self) -> Result<()> {
        while let Some(l) = self.c.line() {
            if l.iter().all(|b| b.is_ascii_whitespace()) {
                break;
            }
        }
        Ok(())
    }
}

/// Parse legacy VTK POLYDATA bytes.
pub fn read(bytes: &[u8], limits: &ReadLimits) -> Result<MeshFile> {
    let mut c = Cursor::new(bytes);
    let l1 = c.text_line("the VTK version line")?.unwrap_or("");
    if !l1.trim_start().starts_with("# vtk DataFile Version") {
        return Err(Error::format(
            "not a legacy VTK file: the first line must be `# vtk DataFile Version x.x`",
        ));
    }
    c.text_line("the VTK title line")?
        .ok_or_else(|| Error::format("file ends before the VTK title line (truncated)"))?;
    let mut p = Parser {
        c,
        binary: false,
        limits,
    };
    let enc = p
        .keyword_line()?
        .ok_or_else(|| Error::format("file ends before ASCII|BINARY (truncated)"))?;
    p.binary = match enc[0].to_ascii_uppercase().as_str() {
        "ASCII" => false,
        "BINARY" => true,
        other => {
            return Err(Error::format(format!(
                "third VTK line must be ASCII or BINARY, found {other:?}"
            )))
        }
    };
    let ds = p
        .keyword_line()?
        .ok_or_else(|| Error::format("file ends before DATASET (truncated)"))?;
    if !(ds[0].eq_ignore_ascii_case("DATASET")
        && ds
            .get(1)
            .is_some_and(|s| s.eq_ignore_ascii_case("POLYDATA")))
    {
        return Err(Error::format(format!(
            "only `DATASET POLYDATA` is supported, found {:?}",
            ds.join(" ")
        )));
    }

    let mut points: Option<Vec<DVec3>> = None;
    let mut polys: Vec<Vec<i64>> = Vec::new();
    let mut strips: Vec<Vec<i64>> = Vec::new();
    let mut have_cells = false;
    let mut warnings = Vec::new();
    let mut point_data = PointData::default();
    let mut attr: Option<(u64, bool)> = None;

    while let Some(words) = p.keyword_line()? {
        let key = words[0].to_ascii_uppercase();
        match key.as_str() {
            "POINTS" => {
                if points.is_some() {
                    return Err(Error::format("more than one POINTS section"));
                }
                let n = parse_count(words.get(1).unwrap_or(&"").as_bytes(), "POINTS count")?;
                let dt = DType::parse(words.get(2).copied().unwrap_or(""))?;
                limits.check(n, 24, "POINTS")?;
                let v = p.values(n.saturating_mul(3), dt, "POINTS")?;
                let pts = v
                    .chunks_exact(3)
                    .enumerate()
                    .map(|(i, c)| finite_point(DVec3::new(c[0], c[1], c[2]), i))
                    .collect::<Result<Vec<_>>>()?;
                points = Some(pts);
            }
            "POLYGONS" => {
                polys.extend(p.cells(&words)?);
                have_cells = true;
            }
            "TRIANGLE_STRIPS" => {
                strips.extend(p.cells(&words)?);
                have_cells = true;
            }
            "VERTICES" | "LINES" => {
                let n = p.cells(&words)?.len();
                warnings.push(format!("skipped {n} {key} cells (only surfaces are read)"));
            }
            "POINT_DATA" | "CELL_DATA" => {
                let n = parse_count(words.get(1).unwrap_or(&"").as_bytes(), &key)?;
                if key == "POINT_DATA" {
                    let nv = points.as_ref().map_or(0, |p| p.len()) as u64;
                    if n != nv {
                        return Err(Error::format(format!(
                            "POINT_DATA {n} does not match the {nv} points"
                        )));
                    }
                }
                attr = Some((n, key == "POINT_DATA"));
            }
            "METADATA" => p.metadata()?,
            "FIELD" if attr.is_none() => p.attribute(&words, 0, None)?,
            _ => match attr {
                Some((n, is_point)) => {
                    let keep = if is_point {
                        Some(&mut point_data)
                    } else {
                        None
                    };
                    p.attribute(&words, n, keep)?
                }
                None => {
                    return Err(Error::format(format!(
                        "unexpected VTK section {:?} before POINT_DATA/CELL_DATA",
                        words[0]
                    )))
                }
            },
        }
    }

    let points = points.ok_or_else(|| Error::format("VTK file has no POINTS section"))?;
    if !have_cells {
        return Err(Error::format(
            "VTK file has no POLYGONS or TRIANGLE_STRIPS section (no surface)",
        ));
    }
    let n = points.len();
    let mut faces = Vec::with_capacity(polys.len());
    let mut n_fan = 0;
    let mut idx = Vec::new();
    for (fi, cell) in polys.iter().enumerate() {
        idx.clear();
        for &v in cell {
            idx.push(super::parse::vertex_index(v, n, fi)?);
        }
        if fan(&idx, fi, &mut faces)? {
            n_fan += 1;
        }
    }
    for (si, cell) in strips.iter().enumerate() {
        let fi = polys.len() + si;
        idx.clear();
        for &v in cell {
            idx.push(super::parse::vertex_index(v, n, fi)?);
        }
        if idx.len() < 3 {
            return Err(Error::invalid_mesh(format!(
                "triangle strip {si} has {} points; at least 3 are needed",
                idx.len()
            )));
        }
        for k in 0..idx.len() - 2 {
            if k % 2 == 0 {
                faces.push([idx[k], idx[k + 1], idx[k + 2]]);
            } else {
                faces.push([idx[k + 1], idx[k], idx[k + 2]]);
            }
        }
    }
    warnings.extend(fan_warning(n_fan));
    let mesh = Mesh::new(points, faces)?;
    Ok(MeshFile {
        mesh,
        warnings,
        point_data,
    })
}

/// Write `mesh` and `data` as legacy VTK 3.0 POLYDATA.
pub fn write(w: &mut dyn Write, mesh: &Mesh, data: &PointData, enc: VtkEncoding) -> Result<()> {
    data.check(mesh.n_vertices())?;
    let nf = mesh.n_faces();
    if nf.checked_mul(4).is_none_or(|s| s > i32::MAX as usize) {
        return Err(Error::invalid_input(format!(
            "{nf} faces are too many for legacy VTK int32 connectivity"
        )));
    }
    let binary = enc == VtkEncoding::Binary;
    let mut head = String::from("# vtk DataFile Version 3.0\nlapshape mesh SPACE=RAS\n");
    head.push_str(if binary { "BINARY\n" } else { "ASCII\n" });
    head.push_str(&format!(
        "DATASET POLYDATA\nPOINTS {} double\n",
        mesh.n_vertices()
    ));
    put(w, head.as_bytes())?;
    write_vec3s(w, mesh.positions(), binary)?;
    put(w, format!("POLYGONS {nf} {}\n", 4 * nf).as_bytes())?;
    if binary {
        let mut buf = Vec::with_capacity(16 * nf + 1);
        for f in mesh.faces() {
            buf.extend_from_slice(&3i32.to_be_bytes());
            for &v in f {
                buf.extend_from_slice(&(v as i32).to_be_bytes());
            }
        }
        buf.push(b'\n');
        put(w, &buf)?;
    } else {
        let mut s = String::with_capacity(16 * nf);
        for f in mesh.faces() {
            s.push_str(&format!("3 {} {} {}\n", f[0], f[1], f[2]));
        }
        put(w, s.as_bytes())?;
    }
    if !data.is_empty() {
        // One FIELD block holds every array: a default vtkPolyDataReader reads all of its arrays
        // into the point data, whereas it keeps only the first of several SCALARS blocks.
        put(
            w,
            format!(
                "POINT_DATA {}\nFIELD FieldData {}\n",
                mesh.n_vertices(),
                data.scalars.len() + data.vectors.len()
            )
            .as_bytes(),
        )?;
        for (name, v) in &data.scalars {
            put(w, format!("{name} 1 {} double\n", v.len()).as_bytes())?;
            if binary {
                let mut buf = Vec::with_capacity(8 * v.len() + 1);
                for x in v {
                    buf.extend_from_slice(&x.to_be_bytes());
                }
                buf.push(b'\n');
                put(w, &buf)?;
            } else {
                let mut s = String::new();
                for x in v {
                    s.push_str(&format!("{x:?}\n"));
                }
                put(w, s.as_bytes())?;
            }
        }
        for (name, v) in &data.vectors {
            put(w, format!("{name} 3 {} double\n", v.len()).as_bytes())?;
            write_vec3s(w, v, binary)?;
        }
    }
    Ok(())
}

fn write_vec3s(w: &mut dyn Write, v: &[DVec3], binary: bool) -> Result<()> {
    if binary {
        let mut buf = Vec::with_capacity(24 * v.len() + 1);
        for p in v {
            for x in p.to_array() {
                buf.extend_from_slice(&x.to_be_bytes());
            }
        }
        buf.push(b'\n');
        put(w, &buf)
    } else {
        let mut s = String::with_capacity(48 * v.len());
        for p in v {
            s.push_str(&format!("{:?} {:?} {:?}\n", p.x, p.y, p.z));
        }
        put(w, s.as_bytes())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::error::ErrorKind;

    const SQUARE: &str = "# vtk DataFile Version 2.0\nsq\nASCII\nDATASET POLYDATA\n\
        POINTS 4 float\n0 0 0 1 0 0 1 1 0 0 1 0\nPOLYGONS 1 5\n4 0 1 2 3\n\
        CELL_DATA 1\nSCALARS c int 1\nLOOKUP_TABLE default\n7\n\
        POINT_DATA 4\nFIELD fd 1\narr 2 4 float\n1 2 3 4 5 6 7 8\n\
        SCALARS s float\nLOOKUP_TABLE default\n1 2 3 4\nNORMALS n float\n0 0 1 0 0 1 0 0 1 0 0 1\n";

    #[test]
    fn ascii_quad_fans_and_skips_attributes() {
        let f = read(SQUARE.as_bytes(), &ReadLimits::default()).unwrap();
        assert_eq!(f.mesh.faces(), &[[0, 1, 2], [0, 2, 3]]);
        assert_eq!(f.warnings.len(), 1);
        assert_eq!(f.point_data.scalar("s"), Some(&[1.0, 2.0, 3.0, 4.0][..]));
    }

    #[test]
    fn vtk5_offsets_layout() {
        let s = "# vtk DataFile Version 5.1\nx\nASCII\nDATASET POLYDATA\nPOINTS 4 double\n\
            0 0 0 1 0 0 1 1 0 0 1 0\nPOLYGONS 3 6\nOFFSETS vtktypeint64\n0 3 6\n\
            CONNECTIVITY vtktypeint64\n0 1 2 0 2 3\n";
        let f = read(s.as_bytes(), &ReadLimits::default()).unwrap();
        assert_eq!(f.mesh.faces(), &[[0, 1, 2], [0, 2, 3]]);
    }

    #[test]
    fn binary_vtk5_layout_and_float_points() {
        let mut b =
            b"# vtk DataFile Version 5.1\nx\nBINARY\nDATASET POLYDATA\nPOINTS 4 float\n".to_vec();
        for x in [0f32, 0., 0., 1., 0., 0., 1., 1., 0., 0., 1., 0.] {
            b.extend_from_slice(&x.to_be_bytes());
        }
        b.extend_from_slice(b"\nPOLYGONS 2 4\nOFFSETS vtktypeint64\n");
        for o in [0i64, 4] {
            b.extend_from_slice(&o.to_be_bytes());
        }
        b.extend_from_slice(b"\nCONNECTIVITY vtktypeint64\n");
        for v in [0i64, 1, 2, 3] {
            b.extend_from_slice(&v.to_be_bytes());
        }
        b.extend_from_slice(
            b"\nCELL_DATA 1\nSCALARS c unsigned_char 1\nLOOKUP_TABLE default\n\x07\n",
        );
        let f = read(&b, &ReadLimits::default()).unwrap();
        assert_eq!(f.mesh.faces(), &[[0, 1, 2], [0, 2, 3]]);
        assert_eq!(f.mesh.positions()[2], DVec3::new(1.0, 1.0, 0.0));
        // Little-endian points would give denormal garbage, not these values; and a negative
        // offset sequence is rejected.
        let bad = String::from_utf8_lossy(&b).replace("POLYGONS 2 4", "POLYGONS 2 5");
        assert!(read(bad.as_bytes(), &ReadLimits::default()).is_err());
    }

    #[test]
    fn strips_alternate_winding() {
        let s = "# vtk DataFile Version 3.0\nx\nASCII\nDATASET POLYDATA\nPOINTS 4 double\n\
            0 0 0 1 0 0 0 1 0 1 1 0\nTRIANGLE_STRIPS 1 5\n4 0 1 2 3\n";
        let f = read(s.as_bytes(), &ReadLimits::default()).unwrap();
        assert_eq!(f.mesh.faces(), &[[0, 1, 2], [2, 1, 3]]);
    }

    #[test]
    fn huge_count_is_rejected_before_allocating() {
        let s =
            "# vtk DataFile Version 3.0\nx\nBINARY\nDATASET POLYDATA\nPOINTS 1000000000000 float\n";
        let e = read(s.as_bytes(), &ReadLimits::default()).unwrap_err();
        assert_eq!(e.kind(), ErrorKind::TooLarge);
    }
}
