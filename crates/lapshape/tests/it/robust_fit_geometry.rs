//! Geometry robustness of `fit::fit`: degenerate templates (zero-area faces, collapsed normals),
//! templates that leave or miss the image, and extreme parameters. Each case must end in `Ok` with
//! a finite mesh of the template's connectivity, or a typed error of the documented kind — never
//! a panic, a NaN mesh, or an error of the wrong kind (which would give the wrong exit code).

use glam::DVec3;
use lapshape::fit::{fit, FitConfig, NoObserver};
use lapshape::shapes::icosphere;
use lapshape::{ErrorKind, Mesh, Volume};

/// An ellipsoid (semi-axes 6, 5, 4.5 mm) at `c`, voxelised at 1 mm with a 3 mm margin.
fn target(c: DVec3) -> Volume<u8> {
    let s = icosphere(4, 1.0, DVec3::ZERO);
    let e = Mesh::new(
        s.positions()
            .iter()
            .map(|p| c + *p * DVec3::new(6.0, 5.0, 4.5))
            .collect(),
        s.faces().to_vec(),
    )
    .unwrap();
    let g = lapshape::voxelize::grid_around(&e, 1.0, 3.0).unwrap();
    lapshape::voxelize::voxelize(&e, g.dims, g.affine).unwrap()
}

fn sphere() -> Mesh {
    icosphere(3, 5.0, DVec3::ZERO)
}

fn init_none() -> FitConfig {
    FitConfig::from_toml_str("init = { mode = \"none\" }\n").unwrap()
}

/// Ok → finite, same connectivity; Err → one of `kinds`.
fn check(template: &Mesh, mask: &Volume<u8>, cfg: &FitConfig, kinds: &[ErrorKind]) -> bool {
    match fit(template, mask, cfg, None, &mut NoObserver) {
        Ok(r) => {
            assert_eq!(r.fitted.faces(), template.faces());
            assert!(
                r.fitted.positions().iter().all(|p| p.is_finite()),
                "the fitted mesh has non-finite vertices"
            );
            assert!(r.report.qc.dice.is_finite());
            true
        }
        Err(e) => {
            assert!(kinds.contains(&e.kind()), "kind {:?}: {e}", e.kind());
            assert!(!e.message().is_empty());
            false
        }
    }
}

#[test]
fn zero_area_faces_in_an_otherwise_good_template() {
    // Move vertex v onto its neighbour u: the faces holding edge (u, v) get zero area, the
    // connectivity stays closed and manifold.
    let m = sphere();
    let f = m.faces()[0];
    let (u, v) = (f[0] as usize, f[1] as usize);
    let mut pos = m.positions().to_vec();
    pos[v] = pos[u];
    let t = Mesh::new(pos, m.faces().to_vec()).unwrap();
    check(
        &t,
        &target(DVec3::ZERO),
        &FitConfig::default(),
        &[
            ErrorKind::InvalidMesh,
            ErrorKind::Numerical,
            ErrorKind::FitFailed,
        ],
    );
}

#[test]
fn template_with_only_zero_area_faces_is_invalid_mesh() {
    let t = Mesh::new(
        vec![DVec3::ZERO, DVec3::X, DVec3::X * 2.0, DVec3::X * 3.0],
        vec![[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]],
    )
    .unwrap();
    let e = fit(
        &t,
        &target(DVec3::ZERO),
        &FitConfig::default(),
        None,
        &mut NoObserver,
    )
    .expect_err("a template with no area cannot be fitted");
    assert_eq!(e.kind(), ErrorKind::InvalidMesh, "{e}");
}

#[test]
fn collapsed_normals_flat_cap() {
    // Flatten the upper half of the sphere onto z = 0: the upper faces lie in the plane of the
    // lower rim, many vertex normals become ill-defined, faces fold onto each other.
    let m = sphere();
    let pos: Vec<DVec3> = m
        .positions()
        .iter()
        .map(|p| DVec3::new(p.x, p.y, p.z.min(0.0)))
        .collect();
    let t = Mesh::new(pos, m.faces().to_vec()).unwrap();
    check(
        &t,
        &target(DVec3::ZERO),
        &FitConfig::default(),
        &[
            ErrorKind::InvalidMesh,
            ErrorKind::Numerical,
            ErrorKind::FitFailed,
        ],
    );
}

#[test]
fn fully_flattened_template() {
    // Zero volume: every vertex at z = 0.
    let m = sphere();
    let pos: Vec<DVec3> = m
        .positions()
        .iter()
        .map(|p| DVec3::new(p.x, p.y, 0.0))
        .collect();
    let t = Mesh::new(pos, m.faces().to_vec()).unwrap();
    check(
        &t,
        &target(DVec3::ZERO),
        &FitConfig::default(),
        &[
            ErrorKind::InvalidMesh,
            ErrorKind::Numerical,
            ErrorKind::FitFailed,
        ],
    );
}

#[test]
fn template_partly_outside_the_image() {
    // With init none, a template three times the object's size: most vertices lie outside the
    // image grid, the fit must still shrink onto the object or fail cleanly.
    let t = icosphere(3, 15.0, DVec3::ZERO);
    check(
        &t,
        &target(DVec3::ZERO),
        &init_none(),
        &[ErrorKind::FitFailed, ErrorKind::Numerical],
    );
}

#[test]
fn template_entirely_outside_the_image_is_fit_failed() {
    let t = icosphere(3, 5.0, DVec3::new(500.0, 0.0, 0.0));
    let e = fit(
        &t,
        &target(DVec3::ZERO),
        &init_none(),
        None,
        &mut NoObserver,
    )
    .expect_err("a template 500 mm away cannot be fitted");
    assert_eq!(e.kind(), ErrorKind::FitFailed, "{e}");
}

#[test]
fn template_inside_the_grid_but_not_overlapping_is_fit_failed() {
    // The grid spans about x ∈ [11, 29]; the template at the origin misses it and the object.
    let t = sphere();
    let e = fit(
        &t,
        &target(DVec3::new(20.0, 0.0, 0.0)),
        &init_none(),
        None,
        &mut NoObserver,
    )
    .expect_err("no overlap after init none");
    assert_eq!(e.kind(), ErrorKind::FitFailed, "{e}");
}

#[test]
fn extreme_weights_do_not_give_nan() {
    // Huge α (the Laplacian dwarfs the boundary terms: the matrix is numerically singular) and
    // tiny α or β: the solve is badly conditioned or does almost nothing; each must produce a
    // finite mesh or a Numerical/FitFailed error, quickly.
    // Rigidities beyond the documented range [0.001, 1e6] are refused before any work.
    for text in [
        "alpha_max = 1e12\nalpha_min = 1e10\n",
        "alpha_max = 1e-8\nalpha_min = 1e-10\n",
    ] {
        let e = FitConfig::from_toml_str(text).unwrap_err();
        assert_eq!(e.kind(), ErrorKind::InvalidInput);
        assert!(e.message().contains("valid range"), "{}", e.message());
    }
    for text in [
        "alpha_max = 1e6\nalpha_min = 1e5\nmax_iterations = 40\n",
        "alpha_max = 0.001\nalpha_min = 0.001\nmax_iterations = 40\n",
        "beta = 1e-12\nmax_iterations = 40\n",
    ] {
        let cfg = FitConfig::from_toml_str(text).unwrap();
        check(
            &sphere(),
            &target(DVec3::ZERO),
            &cfg,
            &[ErrorKind::Numerical, ErrorKind::FitFailed],
        );
    }
    // β > 1 aims past the boundary (β = 1e12 once sent the mesh to 1e12 mm and the QC's
    // surface sampling never finished): rejected as a bad configuration.
    for text in ["beta = 1e12\n", "beta = 1.5\n", "beta = 0\n"] {
        let e = FitConfig::from_toml_str(text).unwrap_err();
        assert_eq!(e.kind(), ErrorKind::InvalidInput, "{e}");
        assert!(e.message().contains("beta"), "{e}");
    }
}

#[test]
fn single_voxel_target() {
    let mut v = Volume::new(
        [5, 5, 5],
        vec![0u8; 125],
        glam::DMat4::from_scale(DVec3::ONE),
    )
    .unwrap();
    v.data_mut()[62] = 1;
    check(
        &sphere(),
        &v,
        &FitConfig::default(),
        &[
            ErrorKind::FitFailed,
            ErrorKind::Numerical,
            ErrorKind::InvalidImage,
        ],
    );
}
