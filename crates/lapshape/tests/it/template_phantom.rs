//! The genus-3 C2 phantom voxelised at 0.2 mm (the paper's synthetic-image spacing) and rebuilt
//! with `build_template`: genus 3, regular, close to the phantom (Dice on the grid, volume).

use lapshape::mesh::checks::analyze;
use lapshape::mesh::moments::signed_volume;
use lapshape::mesh::self_intersections::count_self_intersections;
use lapshape::shapes::phantom::c2;
use lapshape::template::{build_template_from_mask, snap_landmarks, TemplateOptions};
use lapshape::voxelize::{grid_around, voxelize};

#[test]
fn c2_phantom_rebuilt_from_its_voxels_has_genus_three() {
    let phantom = c2(8000);
    let g = grid_around(&phantom, 0.2, 1.0).unwrap();
    let mask = voxelize(&phantom, g.dims, g.affine).unwrap();
    let opts = TemplateOptions {
        target_vertices: 4000,
        smoothing_sigma_mm: 0.4,
        expected_genus: Some(3),
        ..TemplateOptions::default()
    };
    let t = std::time::Instant::now();
    let r = build_template_from_mask(&mask, &opts).unwrap();
    let q = &r.report;
    eprintln!(
        "C2: genus raw {:?} → {}, V {} → {}, CV {:.3} → {:.3}, min angle {:.2}° → {:.2}°, {:.2} s {:?}",
        q.genus_unsmoothed,
        q.genus,
        q.extracted.vertices,
        r.mesh.n_vertices(),
        q.extracted.edges.cv,
        q.result.edges.cv,
        q.extracted.min_angle_deg,
        q.result.min_angle_deg,
        t.elapsed().as_secs_f64(),
        q.timings
    );
    let a = analyze(&r.mesh);
    assert_eq!(a.genus, Some(3));
    assert!(a.closed && a.vertex_manifold && a.outward);
    assert!((r.mesh.n_vertices() as f64 / 4000.0 - 1.0).abs() <= 0.05);
    assert!(q.result.edges.cv <= 0.25);
    assert_eq!(count_self_intersections(&r.mesh), 0);
    let vol = signed_volume(&r.mesh) / signed_volume(&phantom);
    assert!((vol - 1.0).abs() < 0.03, "volume ratio {vol}");
    let back = voxelize(&r.mesh, g.dims, g.affine).unwrap();
    let (mut ab, mut n) = (0usize, 0usize);
    for (&x, &y) in back.data().iter().zip(mask.data()) {
        ab += (x != 0 && y != 0) as usize;
        n += (x != 0) as usize + (y != 0) as usize;
    }
    let dice = 2.0 * ab as f64 / n as f64;
    assert!(dice > 0.95, "Dice {dice}");
    // Landmarks: the tip of the dens (highest phantom vertex) snaps to the template's top.
    let top = phantom
        .positions()
        .iter()
        .copied()
        .max_by(|a, b| a.z.total_cmp(&b.z))
        .unwrap();
    let lm = snap_landmarks(&r.mesh, &[("dens_tip".to_string(), top)]).unwrap();
    assert_eq!(lm[0].name, "dens_tip");
    assert!(lm[0].snap_distance < 1.5, "{}", lm[0].snap_distance);
    let tz = r.mesh.positions()[lm[0].vertex as usize].z;
    let zmax = r
        .mesh
        .positions()
        .iter()
        .map(|p| p.z)
        .fold(f64::MIN, f64::max);
    assert!(zmax - tz < 1.0);
}
