//! Distance transforms against brute force on random masks with anisotropic spacing.

use glam::{DMat3, DMat4, DVec3};
use lapshape::image::distance::{boundary_voxels, edt, signed_edt};
use lapshape::Volume;

fn random_mask(dims: [usize; 3], density: f64, seed: u64, affine: DMat4) -> Volume<u8> {
    let mut s = seed | 1;
    let n = dims[0] * dims[1] * dims[2];
    let data = (0..n)
        .map(|_| {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            u8::from(((s >> 11) as f64 / (1u64 << 53) as f64) < density)
        })
        .collect();
    Volume::new(dims, data, affine).unwrap()
}

/// Brute-force world distance from each voxel centre to the nearest centre where `pred` holds.
fn brute(m: &Volume<u8>, pred: impl Fn(u8) -> bool) -> Vec<f64> {
    let [nx, ny, nz] = m.dims();
    let mut pts = Vec::new();
    let mut all = Vec::new();
    for k in 0..nz {
        for j in 0..ny {
            for i in 0..nx {
                let w = m.voxel_to_world(DVec3::new(i as f64, j as f64, k as f64));
                all.push(w);
                if pred(*m.get(i, j, k)) {
                    pts.push(w);
                }
            }
        }
    }
    all.iter()
        .map(|&p| {
            pts.iter()
                .map(|&q| (p - q).length())
                .fold(f64::INFINITY, f64::min)
        })
        .collect()
}

fn affines() -> Vec<DMat4> {
    let rot = DMat3::from_axis_angle(DVec3::new(1.0, -2.0, 0.5).normalize(), 0.9);
    vec![
        DMat4::from_scale(DVec3::new(0.7, 1.3, 2.1)),
        // Orthogonal columns, anisotropic, negative determinant, oblique: still exact.
        DMat4::from_mat3_translation(
            rot * DMat3::from_diagonal(DVec3::new(1.1, -0.6, 1.7)),
            DVec3::new(5.0, -3.0, 2.0),
        ),
    ]
}

#[test]
fn edt_matches_brute_force() {
    let mut case = 0;
    for aff in affines().into_iter().cycle().take(8) {
        for (dims, density) in [
            ([9, 7, 6], 0.05),
            ([12, 5, 8], 0.2),
            ([6, 11, 7], 0.01),
            ([10, 10, 1], 0.1),
            ([1, 1, 9], 0.2),
        ] {
            case += 1;
            let m = random_mask(dims, density, 1234 + case, aff);
            if m.data().iter().all(|&v| v == 0) {
                continue;
            }
            let d = edt(&m);
            let b = brute(&m, |v| v != 0);
            for (x, y) in d.data().iter().zip(&b) {
                assert!((*x as f64 - y).abs() < 1e-4, "case {case}: {x} vs {y}");
            }
        }
    }
    assert!(case >= 40);
}

#[test]
fn signed_edt_matches_its_convention() {
    for (c, aff) in affines().into_iter().enumerate() {
        let m = random_mask([10, 9, 8], 0.5, 77 + c as u64, aff);
        let s = signed_edt(&m);
        let din = brute(&m, |v| v != 0);
        let dout = brute(&m, |v| v == 0);
        let sp = m.spacing();
        let half = 0.5 * sp.x.min(sp.y).min(sp.z);
        for (idx, &v) in m.data().iter().enumerate() {
            let expect = if v != 0 {
                -(dout[idx] - half)
            } else {
                din[idx] - half
            };
            let got = s.data()[idx] as f64;
            assert!((got - expect).abs() < 1e-4, "{got} vs {expect}");
            assert!((got < 0.0) == (v != 0));
        }
    }
    // Isotropic: a half-space mask x < 3.5 has the exact signed distance to the plane x = 3.5.
    let h = 0.8;
    let aff = DMat4::from_scale(DVec3::splat(h));
    let data: Vec<u8> = (0..8 * 3 * 3).map(|x| u8::from(x % 8 < 4)).collect();
    let m = Volume::new([8, 3, 3], data, aff).unwrap();
    let s = signed_edt(&m);
    for i in 0..8 {
        let expect = (i as f64 - 3.5) * h;
        assert!((*s.get(i, 1, 1) as f64 - expect).abs() < 1e-6);
    }
}

#[test]
fn boundary_voxels_match_brute_force() {
    let m = random_mask([9, 8, 7], 0.7, 5, DMat4::IDENTITY);
    let [nx, ny, nz] = m.dims();
    let inside = |i: i64, j: i64, k: i64| {
        i >= 0
            && j >= 0
            && k >= 0
            && (i as usize) < nx
            && (j as usize) < ny
            && (k as usize) < nz
            && *m.get(i as usize, j as usize, k as usize) != 0
    };
    let mut expect = Vec::new();
    for k in 0..nz as i64 {
        for j in 0..ny as i64 {
            for i in 0..nx as i64 {
                if inside(i, j, k)
                    && [(1, 0, 0), (0, 1, 0), (0, 0, 1)].iter().any(|&(a, b, c)| {
                        !inside(i + a, j + b, k + c) || !inside(i - a, j - b, k - c)
                    })
                {
                    expect.push([i as usize, j as usize, k as usize]);
                }
            }
        }
    }
    let got = boundary_voxels(&m);
    assert_eq!(got, expect);
    assert!(!got.is_empty());
}
