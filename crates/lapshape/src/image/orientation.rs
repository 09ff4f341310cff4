//! Orientation codes of a voxel→world affine, as nibabel's `aff2axcodes`.
//!
//! The code has one letter per voxel axis naming the world direction that axis points to:
//! R/L (world +x/−x), A/P (+y/−y), S/I (+z/−z). The identity affine is "RAS"; the VerSe
//! masks are "PIR". For oblique affines each voxel axis takes the world axis of its largest
//! direction-cosine component, assigned greedily from the largest component down so that no
//! world axis is used twice.

use glam::{DMat3, DMat4};

/// The three-letter orientation code of `affine` (voxel centre → world RAS).
pub fn axcodes(affine: &DMat4) -> String {
    let lin = DMat3::from_mat4(*affine);
    let cols = [lin.x_axis, lin.y_axis, lin.z_axis];
    // Candidates (|cosine|, voxel axis, world axis), largest first; ties broken by index.
    let mut cand = Vec::with_capacity(9);
    for (c, col) in cols.iter().enumerate() {
        let len = col.length();
        for w in 0..3 {
            let v = if len > 0.0 { col[w] / len } else { 0.0 };
            cand.push((v.abs(), c, w, v));
        }
    }
    cand.sort_by(|a, b| {
        b.0.partial_cmp(&a.0)
            .unwrap_or(std::cmp::Ordering::Equal)
            .then(a.1.cmp(&b.1))
            .then(a.2.cmp(&b.2))
    });
    let mut code = ['?'; 3];
    let mut used_world = [false; 3];
    let mut done = [false; 3];
    for (mag, c, w, v) in cand {
        if done[c] || used_world[w] || mag.is_nan() || mag <= 0.0 {
            continue;
        }
        done[c] = true;
        used_world[w] = true;
        code[c] = match (w, v > 0.0) {
            (0, true) => 'R',
            (0, false) => 'L',
            (1, true) => 'A',
            (1, false) => 'P',
            (2, true) => 'S',
            _ => 'I',
        };
    }
    code.iter().collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::{DVec3, DVec4};

    #[test]
    fn codes_of_simple_and_oblique_affines() {
        assert_eq!(axcodes(&DMat4::IDENTITY), "RAS");
        let pir = DMat4::from_cols(
            DVec4::new(0.0, -1.0, 0.0, 0.0),
            DVec4::new(0.0, 0.0, -1.0, 0.0),
            DVec4::new(2.0, 0.0, 0.0, 0.0),
            DVec4::new(0.0, 0.0, 0.0, 1.0),
        );
        assert_eq!(axcodes(&pir), "PIR");
        let lps = DMat4::from_scale(DVec3::new(-1.0, -1.0, 1.0));
        assert_eq!(axcodes(&lps), "LPS");
        // 30° about z: axis i is mostly +x, axis j mostly +y.
        let rot = DMat4::from_rotation_z(30f64.to_radians());
        assert_eq!(axcodes(&rot), "RAS");
        // 60° about z: i mostly +y (A), j mostly −x (L).
        let rot = DMat4::from_rotation_z(60f64.to_radians());
        assert_eq!(axcodes(&rot), "ALS");
    }
}
