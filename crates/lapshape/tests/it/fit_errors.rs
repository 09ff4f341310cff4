//! Bad input gives the right error kind with a clear message, never a partial result.

use crate::support;

use glam::{DMat4, DVec3};
use lapshape::fit::{fit, FitConfig, NoObserver};
use lapshape::image::label::{select, LabelSelector};
use lapshape::io::image::read_image;
use lapshape::shapes::icosphere;
use lapshape::{ErrorKind, Mesh, Volume};
use support::implicit_mask;

fn ball_mask() -> Volume<u8> {
    implicit_mask(DVec3::splat(-6.0), DVec3::splat(6.0), 0.5, |p| {
        p.length() <= 5.0
    })
}

#[test]
fn empty_mask_is_an_invalid_image() {
    let mask = Volume::new([8, 8, 8], vec![0u8; 512], DMat4::IDENTITY).unwrap();
    let e = fit(
        &icosphere(2, 3.0, DVec3::ZERO),
        &mask,
        &FitConfig::default(),
        None,
        &mut NoObserver,
    )
    .unwrap_err();
    assert_eq!(e.kind(), ErrorKind::InvalidImage);
    assert!(e.message().contains("empty"), "{}", e.message());
}

#[test]
fn absent_label_is_an_invalid_image() {
    let path = std::path::Path::new(support::VERSE_SEG);
    let image = read_image(path).unwrap().volume;
    let mask = select(&image, &LabelSelector::Label(99.0));
    let e = fit(
        &icosphere(2, 10.0, DVec3::ZERO),
        &mask,
        &FitConfig::default(),
        None,
        &mut NoObserver,
    )
    .unwrap_err();
    assert_eq!(e.kind(), ErrorKind::InvalidImage);
    assert!(e.message().contains("label"), "{}", e.message());
}

#[test]
fn open_template_is_an_invalid_mesh() {
    let s = icosphere(2, 4.0, DVec3::ZERO);
    let mut faces = s.faces().to_vec();
    faces.pop();
    let open = Mesh::new(s.positions().to_vec(), faces).unwrap();
    let e = fit(
        &open,
        &ball_mask(),
        &FitConfig::default(),
        None,
        &mut NoObserver,
    )
    .unwrap_err();
    assert_eq!(e.kind(), ErrorKind::InvalidMesh);
    assert!(
        e.message().contains("open") || e.message().contains("boundary"),
        "{}",
        e.message()
    );
}

#[test]
fn non_manifold_template_is_an_invalid_mesh() {
    // Two icospheres sharing one vertex: closed, but the shared vertex is not a single fan.
    let a = icosphere(1, 3.0, DVec3::ZERO);
    let b = icosphere(1, 3.0, DVec3::new(6.0, 0.0, 0.0));
    let n = a.n_vertices() as u32;
    // Vertex of a with the largest x and of b with the smallest x coincide at (3, 0, 0)?
    // Glue them by index instead: replace b's leftmost vertex by a's rightmost.
    let ra = (0..a.n_vertices())
        .max_by(|&i, &j| a.positions()[i].x.total_cmp(&a.positions()[j].x))
        .unwrap() as u32;
    let lb = (0..b.n_vertices())
        .min_by(|&i, &j| b.positions()[i].x.total_cmp(&b.positions()[j].x))
        .unwrap() as u32;
    let mut pos = a.positions().to_vec();
    pos.extend_from_slice(b.positions());
    let mut faces = a.faces().to_vec();
    faces.extend(
        b.faces()
            .iter()
            .map(|f| f.map(|v| if v == lb { ra } else { v + n })),
    );
    let m = Mesh::new(pos, faces).unwrap();
    let e = fit(
        &m,
        &ball_mask(),
        &FitConfig::default(),
        None,
        &mut NoObserver,
    )
    .unwrap_err();
    assert_eq!(e.kind(), ErrorKind::InvalidMesh);
    assert!(e.message().contains("manifold"), "{}", e.message());
}

#[test]
fn template_outside_the_image_fails_the_fit() {
    let far = icosphere(2, 4.0, DVec3::splat(500.0));
    let cfg = FitConfig::from_toml_str("init = { mode = \"none\" }\n").unwrap();
    let e = fit(&far, &ball_mask(), &cfg, None, &mut NoObserver).unwrap_err();
    assert_eq!(e.kind(), ErrorKind::FitFailed);
    assert!(e.message().contains("overlap"), "{}", e.message());
}

#[test]
fn bad_configuration_is_invalid_input() {
    let cfg = FitConfig {
        alpha_min: 50.0,
        ..FitConfig::default()
    };
    let e = fit(
        &icosphere(2, 4.0, DVec3::ZERO),
        &ball_mask(),
        &cfg,
        None,
        &mut NoObserver,
    )
    .unwrap_err();
    assert_eq!(e.kind(), ErrorKind::InvalidInput);
}
