//! A software renderer of triangle meshes with one colour per vertex, for figures and
//! thumbnails: orthographic, fitted to a bounding sphere, Lambert-shaded with a headlight, back
//! faces culled. Two outputs from the same camera:
//!
//! - raster ([`render_raster`], [`render_png`]): a z-buffer rasterizer with the colours and normals of the
//!   vertices interpolated barycentrically across each face, supersampled s×s and box-filtered
//!   down, into an [`RgbImage`] (PNG through [`crate::plot::encode_png_rgb`]);
//! - vector ([`render_svg`], [`svg_polygons`]): one SVG polygon per front face, painted back to
//!   front (painter's algorithm, by the mean depth of its vertices), in the flat colour of the
//!   face: the mean of its vertices' colours, shaded with the face normal.
//!
//! **Camera.** A [`View`] gives the direction from the object towards the eye, e, and an up
//! direction. The image's right axis is r = (−e) × up/|…| and its up axis u = r × (−e), so (r, u, e)
//! is right-handed and a face wound counter-clockwise seen from outside faces the camera when its
//! normal n has n·e > 0 (faces with n·e ≤ 0 are culled). World coordinates are RAS millimetres
//! (+x right, +y anterior, +z superior); the named views look from that side of the subject:
//! [`View::RIGHT`] from +x with +z up (anterior on the image's right), [`View::SUPERIOR`] from
//! +z with +y (anterior) up.
//!
//! **Projection.** A point p goes to image coordinates x = W/2 + σ (p − c)·r,
//! y = H/2 − σ (p − c)·u with σ = (1 − 2·margin) min(W, H) / (2R), where the [`Framing`]'s
//! sphere (centre c, radius R) encloses the meshes; the depth (p − c)·e grows towards the eye.
//!
//! **Shading.** Lambert's cosine law with the light at the eye (a headlight): a surface colour C
//! is drawn as C·(a + (1 − a)·max(0, n·e)), a = ambient term, n the unit normal (per pixel, the
//! interpolated area-weighted vertex normals, renormalised; per SVG face, the face normal). A
//! face seen head-on keeps its colour exactly.
//!
//! Same inputs give the same bytes: faces are drawn in index order, depth ties keep the first
//! face, and the painter's sort is stable.

use std::fmt::Write as _;

use glam::DVec3;
use lapshape::error::{Error, Result};

use crate::colormap::Rgb;
use crate::plot::encode_png_rgb;

/// A viewing direction: from the object towards the eye, and the image's up direction.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct View {
    /// Direction from the object towards the camera (need not be unit length).
    pub eye: DVec3,
    /// Up direction of the image (need not be unit length or orthogonal to `eye`).
    pub up: DVec3,
}

impl View {
    /// Seen from the subject's right (+x), superior up: anterior on the image's right.
    pub const RIGHT: View = View::fixed(DVec3::X, DVec3::Z);
    /// Seen from the subject's left (−x), superior up: anterior on the image's left.
    pub const LEFT: View = View::fixed(DVec3::NEG_X, DVec3::Z);
    /// Seen from the front (+y), superior up: the subject's right on the image's left.
    pub const ANTERIOR: View = View::fixed(DVec3::Y, DVec3::Z);
    /// Seen from behind (−y), superior up: the subject's right on the image's right.
    pub const POSTERIOR: View = View::fixed(DVec3::NEG_Y, DVec3::Z);
    /// Seen from above (+z), anterior up: the subject's right on the image's right.
    pub const SUPERIOR: View = View::fixed(DVec3::Z, DVec3::Y);
    /// Seen from below (−z), anterior up: the subject's right on the image's left.
    pub const INFERIOR: View = View::fixed(DVec3::NEG_Z, DVec3::Y);

    /// The six named views with their names, in the order right, left, anterior, posterior,
    /// superior, inferior.
    pub const NAMED: [(&'static str, View); 6] = [
        ("right", View::RIGHT),
        ("left", View::LEFT),
        ("anterior", View::ANTERIOR),
        ("posterior", View::POSTERIOR),
        ("superior", View::SUPERIOR),
        ("inferior", View::INFERIOR),
    ];

    const fn fixed(eye: DVec3, up: DVec3) -> View {
        View { eye, up }
    }

    /// A view from `eye` (towards the camera) with `up`; both finite and non-zero, not parallel.
    pub fn new(eye: DVec3, up: DVec3) -> Result<View> {
        let v = View { eye, up };
        v.basis()?;
        Ok(v)
    }

    /// The named view (`right`, `left`, `anterior`, `posterior`, `superior`, `inferior`; case
    /// is ignored).
    pub fn named(name: &str) -> Result<View> {
        View::NAMED
            .iter()
            .find(|(n, _)| n.eq_ignore_ascii_case(name))
            .map(|&(_, v)| v)
            .ok_or_else(|| {
                Error::invalid_input(format!(
                    "unknown view '{name}'; use one of right, left, anterior, posterior, superior, inferior"
                ))
            })
    }

    /// The camera basis (r, u, e): image right, image up, towards the eye; unit and orthogonal.
    pub fn basis(&self) -> Result<(DVec3, DVec3, DVec3)> {
        let e = self.eye.normalize_or_zero();
        let r = (-e).cross(self.up).normalize_or_zero();
        if !e.is_finite() || e == DVec3::ZERO || !r.is_finite() || r == DVec3::ZERO {
            return Err(Error::invalid_input(format!(
                "a view needs a non-zero eye direction and an up direction not parallel to it, \
                 got eye {:?}, up {:?}",
                self.eye, self.up
            )));
        }
        let u = r.cross(-e);
        Ok((r, u, e))
    }
}

/// The sphere the camera is fitted to: centre and radius (shared by the panels of a figure so
/// that they are drawn at one scale).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Framing {
    /// Centre of the sphere.
    pub centre: DVec3,
    /// Radius (> 0).
    pub radius: f64,
}

impl Framing {
    /// The sphere centred on the bounding box of all the finite points of `meshes`, through the
    /// farthest of them (radius 1 when there is no extent).
    pub fn enclosing(meshes: &[&[DVec3]]) -> Framing {
        let mut lo = DVec3::splat(f64::INFINITY);
        let mut hi = DVec3::splat(f64::NEG_INFINITY);
        for p in meshes
            .iter()
            .flat_map(|m| m.iter())
            .filter(|p| p.is_finite())
        {
            lo = lo.min(*p);
            hi = hi.max(*p);
        }
        if !lo.is_finite() {
            return Framing {
                centre: DVec3::ZERO,
                radius: 1.0,
            };
        }
        let centre = 0.5 * (lo + hi);
        let radius = meshes
            .iter()
            .flat_map(|m| m.iter())
            .filter(|p| p.is_finite())
            .map(|p| p.distance(centre))
            .fold(0.0, f64::max);
        Framing {
            centre,
            radius: if radius > 0.0 { radius } else { 1.0 },
        }
    }
}

/// A triangle mesh with one colour per vertex, checked: as many colours as positions, finite
/// positions, face indices in range.
#[derive(Debug, Clone, Copy)]
pub struct Surface<'a> {
    positions: &'a [DVec3],
    faces: &'a [[u32; 3]],
    colours: &'a [Rgb],
}

impl<'a> Surface<'a> {
    /// Check and wrap a coloured mesh.
    pub fn new(positions: &'a [DVec3], faces: &'a [[u32; 3]], colours: &'a [Rgb]) -> Result<Self> {
        if colours.len() != positions.len() {
            return Err(Error::invalid_input(format!(
                "a rendered mesh needs one colour per vertex: {} vertices, {} colours",
                positions.len(),
                colours.len()
            )));
        }
        if let Some(i) = positions.iter().position(|p| !p.is_finite()) {
            return Err(Error::invalid_input(format!(
                "vertex {i} of the rendered mesh is not finite ({:?})",
                positions[i]
            )));
        }
        let n = positions.len() as u64;
        if let Some(f) = faces.iter().position(|f| f.iter().any(|&v| v as u64 >= n)) {
            return Err(Error::invalid_input(format!(
                "face {f} of the rendered mesh ({:?}) refers to a vertex beyond the {n} vertices",
                faces[f]
            )));
        }
        Ok(Surface {
            positions,
            faces,
            colours,
        })
    }

    /// Vertex positions.
    pub fn positions(&self) -> &'a [DVec3] {
        self.positions
    }

    /// Triangles (vertex indices, counter-clockwise seen from outside).
    pub fn faces(&self) -> &'a [[u32; 3]] {
        self.faces
    }

    /// One colour per vertex.
    pub fn colours(&self) -> &'a [Rgb] {
        self.colours
    }
}

/// Most samples (pixels × supersampling²) of one raster image: 4096² (about 330 MB of depth
/// and colour buffers).
pub const MAX_SAMPLES: u64 = 4096 * 4096;

/// How an image is drawn.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RenderOptions {
    /// Image width, pixels (1–8000).
    pub width: u32,
    /// Image height, pixels (1–8000).
    pub height: u32,
    /// Colour where no face is drawn.
    pub background: Rgb,
    /// Fraction of min(width, height) left free on each side of the framing sphere (0–0.45).
    pub margin: f64,
    /// Ambient share a of the Lambert shading C·(a + (1 − a) max(0, n·e)), in [0, 1].
    pub ambient: f64,
    /// Samples per pixel along each axis for the raster image (1–4; 2 smooths the outline).
    pub supersample: u32,
}

impl Default for RenderOptions {
    fn default() -> Self {
        RenderOptions {
            width: 400,
            height: 400,
            background: [255, 255, 255],
            margin: 0.03,
            ambient: 0.3,
            supersample: 2,
        }
    }
}

impl RenderOptions {
    /// Check the ranges; `raster`: also the sample count of a raster image.
    fn check(&self, raster: bool) -> Result<()> {
        if !(1..=8000).contains(&self.width) || !(1..=8000).contains(&self.height) {
            return Err(Error::invalid_input(format!(
                "image size {}×{} px is out of range (1–8000 px per side)",
                self.width, self.height
            )));
        }
        if !(0.0..=0.45).contains(&self.margin) {
            return Err(Error::invalid_input(format!(
                "render margin {} is out of range (0–0.45 of the image)",
                self.margin
            )));
        }
        if !(0.0..=1.0).contains(&self.ambient) {
            return Err(Error::invalid_input(format!(
                "ambient shading {} is out of range (0–1)",
                self.ambient
            )));
        }
        if !(1..=4).contains(&self.supersample) {
            return Err(Error::invalid_input(format!(
                "supersampling {} is out of range (1–4 samples per pixel side)",
                self.supersample
            )));
        }
        let samples = self.width as u64 * self.height as u64 * (self.supersample as u64).pow(2);
        if raster && samples > MAX_SAMPLES {
            return Err(Error::invalid_input(format!(
                "a {}×{} px image with {}×{} supersampling needs {samples} samples, more than \
                 {MAX_SAMPLES}: use a smaller image or less supersampling",
                self.width, self.height, self.supersample, self.supersample
            )));
        }
        Ok(())
    }
}

/// An 8-bit RGB image, row-major, top row first.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RgbImage {
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
    /// `3·width·height` bytes: R, G, B of each pixel.
    pub data: Vec<u8>,
}

impl RgbImage {
    /// An image filled with one colour.
    pub fn filled(width: u32, height: u32, colour: Rgb) -> RgbImage {
        let mut data = Vec::with_capacity(width as usize * height as usize * 3);
        for _ in 0..width as usize * height as usize {
            data.extend_from_slice(&colour);
        }
        RgbImage {
            width,
            height,
            data,
        }
    }

    /// The colour of pixel (x, y) (x to the right, y down); `None` outside the image.
    pub fn pixel(&self, x: u32, y: u32) -> Option<Rgb> {
        if x >= self.width || y >= self.height {
            return None;
        }
        let i = 3 * (y as usize * self.width as usize + x as usize);
        Some([self.data[i], self.data[i + 1], self.data[i + 2]])
    }

    /// Copy `src` into this image with its top-left corner at (x, y), clipped to this image.
    pub fn blit(&mut self, src: &RgbImage, x: u32, y: u32) {
        let w = src.width.min(self.width.saturating_sub(x)) as usize;
        for row in 0..src.height.min(self.height.saturating_sub(y)) as usize {
            let s = 3 * row * src.width as usize;
            let d = 3 * ((y as usize + row) * self.width as usize + x as usize);
            self.data[d..d + 3 * w].copy_from_slice(&src.data[s..s + 3 * w]);
        }
    }

    /// The image as a PNG file's bytes.
    pub fn to_png(&self) -> Result<Vec<u8>> {
        encode_png_rgb(&self.data, self.width, self.height)
    }

    /// Decode an 8-bit RGB, non-interlaced PNG (every row filter; the IDAT chunks
    /// concatenated), as this crate writes them. Other PNG types are refused.
    pub fn from_png(png: &[u8]) -> Result<RgbImage> {
        let bad = |what: &str| Error::invalid_input(format!("not a readable RGB PNG: {what}"));
        if png.len() < 8 || png[..8] != [0x89, b'P', b'N', b'G', b'\r', b'\n', 0x1a, b'\n'] {
            return Err(bad("no PNG signature"));
        }
        let (mut pos, mut size, mut idat) = (8usize, None, Vec::new());
        while pos + 12 <= png.len() {
            let len = u32::from_be_bytes(png[pos..pos + 4].try_into().expect("4 bytes")) as usize;
            let kind = &png[pos + 4..pos + 8];
            let end = pos + 8 + len;
            if end + 4 > png.len() {
                return Err(bad("a chunk runs past the end of the file"));
            }
            let data = &png[pos + 8..end];
            match kind {
                b"IHDR" => {
                    if len != 13 || data[8..13] != [8, 2, 0, 0, 0] {
                        return Err(bad("only 8-bit RGB, non-interlaced PNGs are read"));
                    }
                    let w = u32::from_be_bytes(data[0..4].try_into().expect("4 bytes"));
                    let h = u32::from_be_bytes(data[4..8].try_into().expect("4 bytes"));
                    if w == 0 || h == 0 || w > 8000 || h > 8000 {
                        return Err(bad("image size out of range (1–8000 px per side)"));
                    }
                    size = Some((w, h));
                }
                b"IDAT" => idat.extend_from_slice(data),
                b"IEND" => break,
                _ => {}
            }
            pos = end + 4;
        }
        let (w, h) = size.ok_or_else(|| bad("no IHDR chunk"))?;
        let row = 3 * w as usize;
        // At most one byte more than the image needs is decompressed (a longer stream is refused).
        let need = ((row + 1) * h as usize) as u64;
        let mut raw = Vec::new();
        let decoder = flate2::read::ZlibDecoder::new(&idat[..]);
        std::io::Read::read_to_end(&mut std::io::Read::take(decoder, need + 1), &mut raw)
            .map_err(|e| bad(&format!("the image data does not decompress ({e})")))?;
        if raw.len() != (row + 1) * h as usize {
            return Err(bad("the image data has the wrong length"));
        }
        let mut data = vec![0u8; row * h as usize];
        for y in 0..h as usize {
            let filter = raw[y * (row + 1)];
            let src = &raw[y * (row + 1) + 1..(y + 1) * (row + 1)];
            let (done, rest) = data.split_at_mut(y * row);
            let prev = if y > 0 {
                &done[(y - 1) * row..]
            } else {
                &[][..]
            };
            let cur = &mut rest[..row];
            for i in 0..row {
                let a = if i >= 3 { cur[i - 3] as i32 } else { 0 };
                let b = if y > 0 { prev[i] as i32 } else { 0 };
                let c = if y > 0 && i >= 3 {
                    prev[i - 3] as i32
                } else {
                    0
                };
                let pred = match filter {
                    0 => 0,
                    1 => a,
                    2 => b,
                    3 => (a + b) / 2,
                    4 => {
                        let p = a + b - c;
                        let (pa, pb, pc) = ((p - a).abs(), (p - b).abs(), (p - c).abs());
                        if pa <= pb && pa <= pc {
                            a
                        } else if pb <= pc {
                            b
                        } else {
                            c
                        }
                    }
                    _ => return Err(bad("unknown row filter")),
                };
                cur[i] = (src[i] as i32 + pred) as u8;
            }
        }
        Ok(RgbImage {
            width: w,
            height: h,
            data,
        })
    }
}

/// The projection of one view: camera basis, scale and image centre.
struct Camera {
    r: DVec3,
    u: DVec3,
    e: DVec3,
    c: DVec3,
    scale: f64,
    cx: f64,
    cy: f64,
}

impl Camera {
    fn new(view: &View, framing: &Framing, width: f64, height: f64, margin: f64) -> Result<Self> {
        let (r, u, e) = view.basis()?;
        if !(framing.radius.is_finite() && framing.radius > 0.0 && framing.centre.is_finite()) {
            return Err(Error::invalid_input(format!(
                "a framing sphere needs a finite centre and a positive radius, got {:?}, {}",
                framing.centre, framing.radius
            )));
        }
        Ok(Camera {
            r,
            u,
            e,
            c: framing.centre,
            scale: (1.0 - 2.0 * margin) * width.min(height) / (2.0 * framing.radius),
            cx: 0.5 * width,
            cy: 0.5 * height,
        })
    }

    /// Image x, image y (down), depth (towards the eye).
    fn project(&self, p: DVec3) -> (f64, f64, f64) {
        let d = p - self.c;
        (
            self.cx + self.scale * d.dot(self.r),
            self.cy - self.scale * d.dot(self.u),
            d.dot(self.e),
        )
    }
}

/// Whether face `f` faces the camera looking from `e` (its normal (b − a) × (c − a) has a
/// positive component towards the eye).
fn front_facing(positions: &[DVec3], f: &[u32; 3], e: DVec3) -> bool {
    let [a, b, c] = f.map(|v| positions[v as usize]);
    (b - a).cross(c - a).dot(e) > 0.0
}

/// The faces of `surface` that face the camera of `view` (the ones drawn), in index order.
pub fn front_faces(surface: &Surface, view: &View) -> Result<Vec<usize>> {
    let (_, _, e) = view.basis()?;
    Ok(surface
        .faces
        .iter()
        .enumerate()
        .filter(|(_, f)| front_facing(surface.positions, f, e))
        .map(|(i, _)| i)
        .collect())
}

fn shade(colour: [f64; 3], cosine: f64, ambient: f64) -> [f64; 3] {
    let k = ambient + (1.0 - ambient) * cosine.max(0.0);
    colour.map(|c| c * k)
}

fn to_rgb(c: [f64; 3]) -> Rgb {
    c.map(|v| v.round().clamp(0.0, 255.0) as u8)
}

/// Render `surface` from `view` into an image: z-buffered, per-pixel interpolated colours and
/// normals, supersampled `options.supersample`² times per pixel and box-filtered.
pub fn render_raster(
    surface: &Surface,
    view: &View,
    framing: &Framing,
    options: &RenderOptions,
) -> Result<RgbImage> {
    options.check(true)?;
    let s = options.supersample as usize;
    let (w, h) = (options.width as usize * s, options.height as usize * s);
    let cam = Camera::new(view, framing, w as f64, h as f64, options.margin)?;
    let pos = surface.positions;
    let normals = lapshape::mesh::vertex_normals_of(surface.faces, pos);
    let proj: Vec<(f64, f64, f64)> = pos.iter().map(|&p| cam.project(p)).collect();
    let cosines: Vec<f64> = normals.iter().map(|n| n.dot(cam.e)).collect();
    let bg = options.background.map(|c| c as f32);
    let mut depth = vec![f64::NEG_INFINITY; w * h];
    let mut samples = vec![bg; w * h];
    for f in surface.faces {
        if !front_facing(pos, f, cam.e) {
            continue;
        }
        let [ia, ib, ic] = f.map(|v| v as usize);
        let (pa, pb, pc) = (proj[ia], proj[ib], proj[ic]);
        // Twice the signed area in image coordinates (negative for front faces: y points down).
        let area = (pb.0 - pa.0) * (pc.1 - pa.1) - (pb.1 - pa.1) * (pc.0 - pa.0);
        if area == 0.0 || !area.is_finite() {
            continue;
        }
        let x0 = pa.0.min(pb.0).min(pc.0).floor().max(0.0) as usize;
        let y0 = pa.1.min(pb.1).min(pc.1).floor().max(0.0) as usize;
        let x1 = (pa.0.max(pb.0).max(pc.0).ceil().max(0.0) as usize).min(w);
        let y1 = (pa.1.max(pb.1).max(pc.1).ceil().max(0.0) as usize).min(h);
        let col = [ia, ib, ic].map(|v| surface.colours[v].map(|c| c as f64));
        let nrm = [normals[ia], normals[ib], normals[ic]];
        for y in y0..y1 {
            let py = y as f64 + 0.5;
            for x in x0..x1 {
                let px = x as f64 + 0.5;
                let wa = ((pb.0 - px) * (pc.1 - py) - (pb.1 - py) * (pc.0 - px)) / area;
                let wb = ((pc.0 - px) * (pa.1 - py) - (pc.1 - py) * (pa.0 - px)) / area;
                let wc = 1.0 - wa - wb;
                if wa < 0.0 || wb < 0.0 || wc < 0.0 {
                    continue;
                }
                let z = wa * pa.2 + wb * pb.2 + wc * pc.2;
                let k = y * w + x;
                if z <= depth[k] {
                    continue;
                }
                depth[k] = z;
                let n = wa * nrm[0] + wb * nrm[1] + wc * nrm[2];
                let cosine = match n.try_normalize() {
                    Some(n) => n.dot(cam.e),
                    None => wa * cosines[ia] + wb * cosines[ib] + wc * cosines[ic],
                };
                let c = [0, 1, 2].map(|i| wa * col[0][i] + wb * col[1][i] + wc * col[2][i]);
                samples[k] = shade(c, cosine, options.ambient).map(|v| v as f32);
            }
        }
    }
    let (ow, oh) = (options.width as usize, options.height as usize);
    let mut data = Vec::with_capacity(ow * oh * 3);
    let n = (s * s) as f32;
    for y in 0..oh {
        for x in 0..ow {
            let mut acc = [0f32; 3];
            for dy in 0..s {
                let row = (y * s + dy) * w + x * s;
                for sample in &samples[row..row + s] {
                    for c in 0..3 {
                        acc[c] += sample[c];
                    }
                }
            }
            data.extend(acc.map(|v| (v / n).round().clamp(0.0, 255.0) as u8));
        }
    }
    Ok(RgbImage {
        width: options.width,
        height: options.height,
        data,
    })
}

/// [`render_raster`] encoded as a PNG file's bytes (e.g. a thumbnail; draw several meshes with one
/// [`Framing`] to show them at one scale).
pub fn render_png(
    surface: &Surface,
    view: &View,
    framing: &Framing,
    options: &RenderOptions,
) -> Result<Vec<u8>> {
    render_raster(surface, view, framing, options)?.to_png()
}

/// SVG `<polygon>` elements of the front faces of `surface` seen from `view`, back to front, in
/// an image of `options.width`×`options.height` whose top-left corner is at (`x0`, `y0`) of the
/// document. Each polygon has the flat shaded colour of its face (mean of its vertices'
/// colours); its outline is stroked in the same colour (the enclosing group sets the stroke
/// width) so that neighbouring polygons leave no hairline gaps. Coordinates have 0.1 px steps.
pub fn svg_polygons(
    surface: &Surface,
    view: &View,
    framing: &Framing,
    options: &RenderOptions,
    x0: f64,
    y0: f64,
) -> Result<String> {
    options.check(false)?;
    let cam = Camera::new(
        view,
        framing,
        options.width as f64,
        options.height as f64,
        options.margin,
    )?;
    let pos = surface.positions;
    // (depth, face index, image points, colour) of each front face.
    type Drawn = (f64, usize, [(f64, f64); 3], Rgb);
    let mut drawn: Vec<Drawn> = Vec::new();
    for (i, f) in surface.faces.iter().enumerate() {
        if !front_facing(pos, f, cam.e) {
            continue;
        }
        let [a, b, c] = f.map(|v| pos[v as usize]);
        let normal = (b - a).cross(c - a).normalize_or_zero();
        let pts = [a, b, c].map(|p| cam.project(p));
        let z = (pts[0].2 + pts[1].2 + pts[2].2) / 3.0;
        let mut mean = [0.0; 3];
        for &v in f {
            for (m, &c) in mean.iter_mut().zip(&surface.colours[v as usize]) {
                *m += c as f64 / 3.0;
            }
        }
        let colour = to_rgb(shade(mean, normal.dot(cam.e), options.ambient));
        drawn.push((z, i, pts.map(|p| (p.0 + x0, p.1 + y0)), colour));
    }
    drawn.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    let mut out = String::with_capacity(drawn.len() * 80);
    for (_, _, pts, [r, g, b]) in drawn {
        let _ = writeln!(
            out,
            "<polygon points=\"{:.1},{:.1} {:.1},{:.1} {:.1},{:.1}\" fill=\"#{r:02x}{g:02x}{b:02x}\" stroke=\"#{r:02x}{g:02x}{b:02x}\"/>",
            pts[0].0, pts[0].1, pts[1].0, pts[1].1, pts[2].0, pts[2].1
        );
    }
    Ok(out)
}

/// The attributes of the `<g>` element that holds [`svg_polygons`]: the stroke that closes the
/// seams between neighbouring polygons.
pub const SVG_POLYGON_GROUP: &str = "stroke-width=\"0.5\" stroke-linejoin=\"round\"";

/// A standalone SVG document of `surface` seen from `view` (background rectangle, then the
/// polygons of [`svg_polygons`]).
pub fn render_svg(
    surface: &Surface,
    view: &View,
    framing: &Framing,
    options: &RenderOptions,
) -> Result<String> {
    let body = svg_polygons(surface, view, framing, options, 0.0, 0.0)?;
    let [r, g, b] = options.background;
    let (w, h) = (options.width, options.height);
    Ok(format!(
        "<svg width=\"{w}\" height=\"{h}\" viewBox=\"0 0 {w} {h}\" xmlns=\"http://www.w3.org/2000/svg\">\n\
         <rect x=\"0\" y=\"0\" width=\"{w}\" height=\"{h}\" fill=\"#{r:02x}{g:02x}{b:02x}\"/>\n\
         <g {SVG_POLYGON_GROUP}>\n{body}</g>\n</svg>\n"
    ))
}

#[cfg(test)]
mod tests;
