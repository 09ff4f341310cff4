use super::*;
use crate::colormap::{ColorMap, ColorScale};
use lapshape::shapes::icosphere::icosphere;

const WHITE: Rgb = [255, 255, 255];

fn sphere(level: u32, radius: f64, centre: DVec3) -> (Vec<DVec3>, Vec<[u32; 3]>) {
    let m = icosphere(level, radius, centre);
    (m.positions().to_vec(), m.faces().to_vec())
}

/// Two meshes as one (the second's indices shifted).
fn join(
    a: &(Vec<DVec3>, Vec<[u32; 3]>),
    b: &(Vec<DVec3>, Vec<[u32; 3]>),
) -> (Vec<DVec3>, Vec<[u32; 3]>) {
    let n = a.0.len() as u32;
    let mut p = a.0.clone();
    p.extend_from_slice(&b.0);
    let mut f = a.1.clone();
    f.extend(b.1.iter().map(|t| t.map(|v| v + n)));
    (p, f)
}

fn opts(size: u32) -> RenderOptions {
    RenderOptions {
        width: size,
        height: size,
        ..RenderOptions::default()
    }
}

fn draw(p: &[DVec3], f: &[[u32; 3]], c: &[Rgb], view: View, size: u32) -> RgbImage {
    let s = Surface::new(p, f, c).unwrap();
    render_raster(&s, &view, &Framing::enclosing(&[p]), &opts(size)).unwrap()
}

fn is_bg(c: Rgb) -> bool {
    c == WHITE
}

#[test]
fn sphere_covers_the_centre_and_leaves_the_corners() {
    let (p, f) = sphere(3, 10.0, DVec3::new(5.0, -3.0, 2.0));
    let red = vec![[200, 30, 30]; p.len()];
    for (name, view) in View::NAMED {
        let img = draw(&p, &f, &red, view, 101);
        let centre = img.pixel(50, 50).unwrap();
        // Seen head-on the shading factor is 1: the centre keeps the vertex colour.
        for c in 0..3 {
            assert!(
                (centre[c] as i32 - red[0][c] as i32).abs() <= 2,
                "{name}: {centre:?}"
            );
        }
        for (x, y) in [(0, 0), (100, 0), (0, 100), (100, 100), (8, 8)] {
            assert!(is_bg(img.pixel(x, y).unwrap()), "{name}: corner ({x},{y})");
        }
        // The disc covers π/4·(1 − 2·margin)² of the square: count the covered pixels.
        let covered = (0..101 * 101)
            .filter(|&i| !is_bg(img.pixel(i % 101, i / 101).unwrap()))
            .count() as f64;
        let disc = std::f64::consts::FRAC_PI_4 * (0.94f64 * 101.0).powi(2);
        assert!(
            (covered / disc - 1.0).abs() < 0.04,
            "{name}: {covered} vs {disc}"
        );
        // Lambert: darker towards the silhouette than at the centre.
        let rim = img.pixel(50, 6).unwrap();
        assert!(
            !is_bg(rim) && rim[0] < centre[0] - 60,
            "{name}: rim {rim:?}"
        );
    }
}

#[test]
fn two_colour_maps_give_different_pixels() {
    let (p, f) = sphere(3, 1.0, DVec3::ZERO);
    let values: Vec<f64> = p.iter().map(|q| q.x).collect();
    let a = ColorScale::for_values(&values, true).colours(&values);
    let b = ColorScale::new(ColorMap::Viridis, -1.0, 1.0)
        .unwrap()
        .colours(&values);
    let ia = draw(&p, &f, &a, View::RIGHT, 64);
    let ib = draw(&p, &f, &b, View::RIGHT, 64);
    // Seen from +x the centre is x = 1: the top of both maps.
    let ca = ia.pixel(32, 32).unwrap();
    let cb = ib.pixel(32, 32).unwrap();
    assert!(
        ca[0] > 80 && ca[0] > ca[2] + 50,
        "red end of the diverging map: {ca:?}"
    );
    assert!(cb[1] > 180 && cb[2] < 90, "yellow end of viridis: {cb:?}");
    let differ = ia
        .data
        .chunks(3)
        .zip(ib.data.chunks(3))
        .filter(|(x, y)| x != y)
        .count();
    assert!(differ > 1000, "{differ} pixels differ");
}

/// A unit sphere with a small sphere on its +y (anterior) side and one on its +x (right) side.
fn bumpy() -> (Vec<DVec3>, Vec<[u32; 3]>) {
    let body = sphere(3, 1.0, DVec3::ZERO);
    let front = sphere(2, 0.3, DVec3::new(0.0, 1.5, 0.0));
    let side = sphere(2, 0.3, DVec3::new(1.5, 0.0, 0.0));
    join(&join(&body, &front), &side)
}

/// Whether any pixel of a 5×5 block around (x, y) is drawn.
fn drawn_near(img: &RgbImage, x: u32, y: u32) -> bool {
    (x - 2..=x + 2).any(|i| (y - 2..=y + 2).any(|j| !is_bg(img.pixel(i, j).unwrap())))
}

#[test]
fn named_views_put_the_sides_where_anatomy_says() {
    let (p, f) = bumpy();
    let grey = vec![[180, 180, 180]; p.len()];
    let s = Surface::new(&p, &f, &grey).unwrap();
    // The image centre is the world origin; 0.94·200/(2·2) = 47 px per unit.
    let fr = Framing {
        centre: DVec3::ZERO,
        radius: 2.0,
    };
    let draw = |view: View| render_raster(&s, &view, &fr, &opts(200)).unwrap();
    let at = |img: &RgbImage, dx: f64, dy: f64| {
        drawn_near(
            img,
            (100.0 + 47.0 * dx).round() as u32,
            (100.0 - 47.0 * dy).round() as u32,
        )
    };
    // The bumps are centred 1.5 from the origin; nothing is drawn at their mirror images.
    // From the right (+x): anterior (+y) on the image's right.
    let right = draw(View::RIGHT);
    assert!(at(&right, 1.5, 0.0) && !at(&right, -1.5, 0.0));
    // From the left (−x): anterior on the image's left.
    let left = draw(View::LEFT);
    assert!(at(&left, -1.5, 0.0) && !at(&left, 1.5, 0.0));
    assert_ne!(right.data, left.data);
    // From the front (+y): the subject's right (+x) on the image's left.
    let front = draw(View::ANTERIOR);
    assert!(at(&front, -1.5, 0.0) && !at(&front, 1.5, 0.0));
    // From behind (−y): the subject's right on the image's right.
    let back = draw(View::POSTERIOR);
    assert!(at(&back, 1.5, 0.0) && !at(&back, -1.5, 0.0));
    // From above (+z), anterior up: the front bump above the centre, the side bump on the right.
    let top = draw(View::SUPERIOR);
    assert!(at(&top, 0.0, 1.5) && at(&top, 1.5, 0.0));
    assert!(!at(&top, 0.0, -1.5) && !at(&top, -1.5, 0.0));
    // From below (−z), anterior up: the side bump on the left.
    let bottom = draw(View::INFERIOR);
    assert!(at(&bottom, 0.0, 1.5) && at(&bottom, -1.5, 0.0) && !at(&bottom, 1.5, 0.0));
    assert_eq!(View::named("Superior").unwrap(), View::SUPERIOR);
    assert!(View::named("sideways").is_err());
    assert!(View::new(DVec3::Z, DVec3::Z * 2.0).is_err());
    assert!(View::new(DVec3::ZERO, DVec3::Z).is_err());
}

#[test]
fn the_nearer_surface_hides_the_farther_in_either_face_order() {
    // Seen from +x, a red sphere at x = 3 is in front of a blue one at x = 0.
    let red = sphere(2, 1.0, DVec3::new(3.0, 0.0, 0.0));
    let blue = sphere(2, 1.0, DVec3::ZERO);
    for (first_red, (p, f)) in [(true, join(&red, &blue)), (false, join(&blue, &red))] {
        let n = red.0.len();
        let colours: Vec<Rgb> = (0..p.len())
            .map(|i| {
                if (i < n) == first_red {
                    [220, 0, 0]
                } else {
                    [0, 0, 220]
                }
            })
            .collect();
        let img = draw(&p, &f, &colours, View::RIGHT, 80);
        let c = img.pixel(40, 40).unwrap();
        assert!(c[0] > 200 && c[2] < 10, "first_red {first_red}: {c:?}");
        // From −x the blue one is in front.
        let img = draw(&p, &f, &colours, View::LEFT, 80);
        let c = img.pixel(40, 40).unwrap();
        assert!(c[2] > 200 && c[0] < 10, "first_red {first_red}: {c:?}");
    }
}

#[test]
fn svg_has_one_polygon_per_front_face_and_is_well_formed() {
    let (p, f) = bumpy();
    let colours: Vec<Rgb> = p
        .iter()
        .map(|q| ColorMap::Viridis.at(0.5 + 0.3 * q.z))
        .collect();
    let s = Surface::new(&p, &f, &colours).unwrap();
    let fr = Framing::enclosing(&[&p]);
    for (name, view) in View::NAMED {
        let svg = render_svg(&s, &view, &fr, &opts(300)).unwrap();
        assert!(
            svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"),
            "{name}"
        );
        // The front faces counted here from the face normals and the eye direction alone.
        let e = view.eye.normalize();
        let front = f
            .iter()
            .filter(|t| {
                let [a, b, c] = t.map(|v| p[v as usize]);
                (b - a).cross(c - a).dot(e) > 0.0
            })
            .count();
        assert_eq!(svg.matches("<polygon ").count(), front, "{name}");
        assert!(
            front > f.len() * 2 / 5 && front < f.len() * 3 / 5,
            "{name}: {front}"
        );
        assert_eq!(front_faces(&s, &view).unwrap().len(), front);
        assert_balanced(&svg);
    }
    // Painter's order: the last polygon drawn from +x belongs to the side bump (nearest).
    let svg = render_svg(&s, &View::RIGHT, &fr, &opts(300)).unwrap();
    let last = svg.lines().rfind(|l| l.starts_with("<polygon")).unwrap();
    let xs: Vec<f64> = last
        .split('"')
        .nth(1)
        .unwrap()
        .split(' ')
        .map(|pt| pt.split(',').next().unwrap().parse().unwrap())
        .collect();
    let scale = 0.94 * 300.0 / (2.0 * fr.radius);
    let bump_x = 150.0 + (0.0 - fr.centre.y) * scale;
    assert!(
        xs.iter().all(|x| (x - bump_x).abs() < 0.3 * scale + 1.0),
        "{xs:?} vs {bump_x}"
    );
}

/// Every element opened is closed, in order (self-closing ones count as both).
fn assert_balanced(svg: &str) {
    let mut stack: Vec<&str> = Vec::new();
    let mut rest = svg;
    while let Some(i) = rest.find('<') {
        let end = rest[i..].find('>').expect("unterminated tag") + i;
        let tag = &rest[i + 1..end];
        if let Some(name) = tag.strip_prefix('/') {
            assert_eq!(stack.pop(), Some(name.trim()), "closing {name}");
        } else if !tag.ends_with('/') && !tag.starts_with('?') && !tag.starts_with('!') {
            stack.push(tag.split_whitespace().next().unwrap());
        }
        rest = &rest[end + 1..];
    }
    assert!(stack.is_empty(), "unclosed {stack:?}");
}

#[test]
fn same_input_same_bytes() {
    let (p, f) = bumpy();
    let colours: Vec<Rgb> = p
        .iter()
        .map(|q| ColorMap::BlueWhiteRed.at(0.5 + 0.4 * q.y))
        .collect();
    let s = Surface::new(&p, &f, &colours).unwrap();
    let fr = Framing::enclosing(&[&p]);
    let view = View::new(DVec3::new(1.0, 0.4, 0.3), DVec3::Z).unwrap();
    let a = render_png(&s, &view, &fr, &opts(120)).unwrap();
    let b = render_raster(&s, &view, &fr, &opts(120))
        .unwrap()
        .to_png()
        .unwrap();
    assert_eq!(a, b);
    let a = render_svg(&s, &view, &fr, &opts(120)).unwrap();
    let b = render_svg(&s, &view, &fr, &opts(120)).unwrap();
    assert_eq!(a, b);
}

#[test]
fn bad_inputs_are_refused() {
    let (p, f) = sphere(1, 1.0, DVec3::ZERO);
    let c = vec![WHITE; p.len()];
    assert!(Surface::new(&p, &f, &c[1..]).is_err());
    let mut bad_f = f.clone();
    bad_f[3][1] = p.len() as u32;
    assert!(Surface::new(&p, &bad_f, &c).is_err());
    let mut bad_p = p.clone();
    bad_p[2].y = f64::NAN;
    assert!(Surface::new(&bad_p, &f, &c).is_err());
    let s = Surface::new(&p, &f, &c).unwrap();
    let fr = Framing::enclosing(&[&p]);
    for o in [
        RenderOptions {
            width: 0,
            ..opts(10)
        },
        RenderOptions {
            supersample: 0,
            ..opts(10)
        },
        RenderOptions {
            margin: 0.6,
            ..opts(10)
        },
        RenderOptions {
            ambient: -0.1,
            ..opts(10)
        },
    ] {
        assert!(render_raster(&s, &View::RIGHT, &fr, &o).is_err());
        assert!(render_svg(&s, &View::RIGHT, &fr, &o).is_err());
    }
    // Too many samples for a raster image (not for SVG).
    let big = RenderOptions {
        width: 3000,
        height: 3000,
        ..opts(10)
    };
    assert!(render_raster(&s, &View::RIGHT, &fr, &big).is_err());
    assert!(render_svg(&s, &View::RIGHT, &fr, &big).is_ok());
    let flat = Framing {
        centre: DVec3::ZERO,
        radius: 0.0,
    };
    assert!(render_raster(&s, &View::RIGHT, &flat, &opts(10)).is_err());
    // An empty mesh renders the background.
    let e = Surface::new(&[], &[], &[]).unwrap();
    let img = render_raster(&e, &View::RIGHT, &Framing::enclosing(&[]), &opts(7)).unwrap();
    assert!(img.data.iter().all(|&b| b == 255));
}

#[test]
fn png_decoder_reads_every_row_filter() {
    // A 5×4 image with varied bytes, filtered here with Sub, Up, Average and Paeth (PNG spec §9).
    let (w, h) = (5usize, 4usize);
    let img: Vec<u8> = (0..w * h * 3)
        .map(|i| ((i * 37 + 11) % 251) as u8)
        .collect();
    let row = 3 * w;
    let mut raw = Vec::new();
    for y in 0..h {
        let filter = (y + 1) as u8; // rows use filters 1, 2, 3, 4
        raw.push(filter);
        for i in 0..row {
            let x = img[y * row + i] as i32;
            let a = if i >= 3 {
                img[y * row + i - 3] as i32
            } else {
                0
            };
            let b = if y > 0 {
                img[(y - 1) * row + i] as i32
            } else {
                0
            };
            let c = if y > 0 && i >= 3 {
                img[(y - 1) * row + i - 3] as i32
            } else {
                0
            };
            let pred = match filter {
                1 => a,
                2 => b,
                3 => (a + b) / 2,
                _ => {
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
            };
            raw.push((x - pred).rem_euclid(256) as u8);
        }
    }
    // Re-wrap the filtered rows in the PNG made by the encoder (replacing its IDAT).
    let base = encode_png_rgb(&img, w as u32, h as u32).unwrap();
    let mut enc = flate2::write::ZlibEncoder::new(Vec::new(), flate2::Compression::default());
    std::io::Write::write_all(&mut enc, &raw).unwrap();
    let idat = enc.finish().unwrap();
    let mut png = base[..33].to_vec();
    png.extend_from_slice(&(idat.len() as u32).to_be_bytes());
    png.extend_from_slice(b"IDAT");
    png.extend_from_slice(&idat);
    png.extend_from_slice(&[0, 0, 0, 0]); // CRC (not checked by the decoder)
    png.extend_from_slice(&base[base.len() - 12..]);
    let dec = RgbImage::from_png(&png).unwrap();
    assert_eq!((dec.width, dec.height), (w as u32, h as u32));
    assert_eq!(dec.data, img);
    let plain = RgbImage::from_png(&base).unwrap();
    assert_eq!(plain.data, img);
    assert!(RgbImage::from_png(&base[..20]).is_err());
    assert!(RgbImage::from_png(b"GIF89a").is_err());
}

#[test]
fn blit_clips_at_the_edges() {
    let mut dst = RgbImage::filled(4, 3, [0, 0, 0]);
    let src = RgbImage::filled(3, 3, [9, 9, 9]);
    dst.blit(&src, 2, 1);
    assert_eq!(dst.pixel(1, 1), Some([0, 0, 0]));
    assert_eq!(dst.pixel(2, 1), Some([9, 9, 9]));
    assert_eq!(dst.pixel(3, 2), Some([9, 9, 9]));
    assert_eq!(dst.pixel(2, 0), Some([0, 0, 0]));
    assert_eq!(dst.pixel(4, 0), None);
}
