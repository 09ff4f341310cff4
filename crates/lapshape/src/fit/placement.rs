//! The placement stage of the fit (step 0, Section II.A): the moment placement itself is
//! [`crate::align::place_with`]; this file holds what the fit adds to it — the size measures of
//! the placed template that resolve the "auto" parameters, the check that the placed template
//! meets the target, and the affine refinement on the guarded boundary hits.

use glam::DVec3;

use super::config::{FitConfig, ResolvedConfig};
use super::guard::Guard;
use crate::align::{place_with, Placement, VolumeOverlap};
use crate::boundary::{search_all, MaskField, SearchParams};
use crate::error::{Error, ErrorKind, Result};
use crate::image::Volume;
use crate::mesh::moments::volume_moments;
use crate::mesh::topology::Topology;
use crate::mesh::Mesh;
use crate::schedule::e_deform;

/// The template after placement and what the placement sized.
pub(super) struct Placed {
    /// The placed template.
    pub mesh: Mesh,
    /// The placement's details (refinement included).
    pub placement: Placement,
    /// The configuration with every "auto" resolved by the placed template's sizes (the
    /// solver's strategy is resolved later, with the system's size).
    pub cfg: ResolvedConfig,
    /// The self-intersection guard, built on the placed template (the refinement used it).
    pub guard: Guard,
}

/// Place `template` (connectivity `topology`) on the object of `mask` by `config`: the moment
/// placement scored by volume overlap ([`place_with`]), the "auto" parameters resolved by the
/// placed template's mean edge and size, and the affine refinement
/// ([`FitConfig::affine_refinement`] steps). Errors: a template that meets no part of the target
/// after placement (FitFailed), the placement's and the configuration's own errors.
pub(super) fn place(
    template: &Mesh,
    topology: &Topology,
    mask: &Volume<u8>,
    config: &FitConfig,
) -> Result<Placed> {
    let min_spacing = mask.spacing().min_element();
    let overlap = match volume_moments(template) {
        Some(m) if m.volume > 0.0 => Some(VolumeOverlap::new(template, m.volume, mask)?),
        _ => None,
    };
    let (mut mesh, mut placement) = place_with(
        template,
        mask,
        config.init,
        &config.placement_rule(),
        overlap.as_ref(),
    )?;
    let (mean_edge, size) = mean_edge_and_size(&mesh, topology);
    let cfg = config.resolve(min_spacing, mean_edge, size)?;
    let field = MaskField::new(mask);
    if !mesh.positions().iter().any(|&p| field.value(p) > 0.0) {
        return Err(Error::new(
            ErrorKind::FitFailed,
            "after placement no template vertex lies on or near the target object; the \
             template and the image do not overlap (check the world frames or the init mode)",
        ));
    }
    let mut guard = Guard::new(mesh.faces(), mesh.positions(), cfg.guard, cfg.t_sampling);
    if cfg.affine_refinement > 0 {
        refine_placement(
            &mut mesh,
            &mut placement,
            &field,
            overlap.as_ref(),
            &mut guard,
            &cfg,
            min_spacing,
        );
    }
    // The placement's samples are freed here (peak memory).
    Ok(Placed {
        mesh,
        placement,
        cfg,
        guard,
    })
}

/// Mean edge length and RMS radius about the vertex centroid of `mesh` (mm): the sizes that
/// resolve the "auto" search distances ([`super::FitConfig::resolve`]).
fn mean_edge_and_size(mesh: &Mesh, topology: &Topology) -> (f64, f64) {
    let e = topology.edge_lengths(mesh.positions());
    let mean_edge = if e.is_empty() {
        0.0
    } else {
        e.iter().sum::<f64>() / e.len() as f64
    };
    let n = mesh.n_vertices().max(1) as f64;
    let c = mesh.positions().iter().fold(DVec3::ZERO, |a, p| a + *p) / n;
    let size = (mesh
        .positions()
        .iter()
        .map(|p| (*p - c).length_squared())
        .sum::<f64>()
        / n)
        .sqrt();
    (mean_edge, size)
}

/// Affine refinement of the placement ([`crate::align::refine`]): point-to-plane steps on the
/// guarded boundary hits at t_boundary_max until the mean step falls below ε, a step would lower
/// the volume overlap with the mask ([`VolumeOverlap`], the placement's own score; that step is
/// not taken), or the configured number of steps is reached. Updates the mesh and the
/// placement's affine map.
fn refine_placement(
    placed: &mut Mesh,
    placement: &mut Placement,
    field: &MaskField<'_>,
    overlap: Option<&VolumeOverlap<'_>>,
    guard: &mut Guard,
    cfg: &ResolvedConfig,
    min_spacing: f64,
) {
    let params = SearchParams {
        t_sampling: cfg.t_sampling,
        t_boundary: cfg.t_boundary_max,
        tolerance: 1e-3 * min_spacing,
    };
    let mut lin = glam::DMat3::from_cols_array_2d(&placement.linear).transpose();
    let mut tr = DVec3::from_array(placement.translation);
    let score =
        |lin: glam::DMat3, tr: DVec3| overlap.map_or(0.0, |o| o.score(lin, DVec3::ZERO, tr));
    let mut best = score(lin, tr);
    let mut steps = 0;
    let start_positions = placed.positions().to_vec();
    for _ in 0..cfg.affine_refinement {
        let positions = placed.positions().to_vec();
        let normals = placed.vertex_normals();
        let hits = search_all(field, &positions, &normals, &params);
        let dropped = guard.crossed(
            placed.faces(),
            &positions,
            &normals,
            &hits,
            cfg.t_boundary_max,
        );
        let t: Vec<Option<f64>> = hits
            .iter()
            .zip(&dropped)
            .map(|(h, &d)| if d { None } else { h.map(|h| h.t) })
            .collect();
        let Some((d, t, mean)) = crate::align::refine::affine_step(&positions, &normals, &t, 1e-4)
        else {
            break;
        };
        let next: Vec<DVec3> = positions.iter().map(|&p| p + d * (p - mean) + t).collect();
        if next.iter().any(|p| !p.is_finite()) {
            break;
        }
        let step = e_deform(&positions, &next);
        // x ↦ lin x + tr, then p ↦ (I + D)(p − mean) + mean + t.
        let m = glam::DMat3::IDENTITY + d;
        let (lin_next, tr_next) = (m * lin, m * (tr - mean) + mean + t);
        let s = score(lin_next, tr_next);
        if s < best {
            break;
        }
        best = s;
        (lin, tr) = (lin_next, tr_next);
        placed.set_positions(next).expect("same vertex count");
        steps += 1;
        if step < cfg.schedule.epsilon {
            break;
        }
    }
    if steps == 0 {
        return;
    }
    placement.refinement_score = Some(best);
    if best < cfg.affine_min_overlap {
        // The target is not (close to) an affine image of the template: keep the moment
        // placement (see `FitConfig::affine_min_overlap`).
        placed
            .set_positions(start_positions)
            .expect("same vertex count");
        return;
    }
    placement.linear = lin.transpose().to_cols_array_2d();
    placement.translation = tr.to_array();
    placement.refinement_steps = steps;
    placement.score = best;
}
