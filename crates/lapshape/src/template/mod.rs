//! Template construction (Section II, first paragraphs): the template is the surface of a mean
//! shape image, extracted by marching cubes, decimated and then regularised for a uniform point
//! distribution.
//!
//! # Pipeline of [`build_template`]
//! 1. the organ's voxels (a [`LabelSelector`]) as a 0/1 mask, cropped to its bounding box plus a
//!    margin;
//! 2. optional Gaussian smoothing of the mask (σ in mm, separable, per-axis σ/spacing voxels:
//!    [`smooth`]); the genus of the unsmoothed mask's surface is reported too;
//! 3. extraction of the ½ level ([`crate::extract::marching_cubes::extract`], marching
//!    tetrahedra: closed, manifold, outward, world coordinates), keeping the largest connected
//!    component (the others are reported);
//! 4. decimation to the requested vertex count by meshoptimizer's quadric-error simplifier
//!    ([`decimate`]); if its output is not a closed manifold of the same genus the remesher starts
//!    from the dense surface instead (reported);
//! 5. isotropic remeshing ([`remesh`], Botsch–Kobbelt) with every vertex projected back onto the
//!    dense extracted surface, to the requested vertex count;
//! 6. final checks: closed, manifold, the genus of step 3, no self-intersections
//!    ([`crate::mesh::self_intersections`]) — otherwise an error.
//!
//! [`group`] builds the mean shape image of several subjects (moment alignment, resampling,
//! averaging) and runs the same steps 3–6 on it, optionally refining by fitting.
//!
//! # Default smoothing
//! σ = 1.5 mm, the smallest σ (in 0.25 mm steps) that gives genus 1 for all nine VerSe verse004
//! vertebrae (labels 16–24, 1×1×2 mm; at 1.0 and 1.25 mm label 20 keeps genus 2); dense-surface
//! Dice against the labels 0.959–0.980. See docs/template.md for the genus and Dice per σ.

pub mod components;
pub mod decimate;
pub mod group;
pub mod remesh;
pub mod smooth;

use std::time::Instant;

use glam::DVec3;
use serde::{Deserialize, Serialize};

use crate::error::{Error, ErrorKind, Result};
use crate::extract::marching_cubes::extract;
use crate::image::label::{select_checked, LabelSelector};
use crate::image::Volume;
use crate::io::landmarks::Landmark;
use crate::mesh::checks::analyze;
use crate::mesh::quality::{edge_stats, min_angle_deg, EdgeStats};
use crate::mesh::self_intersections::count_self_intersections;
use crate::mesh::Mesh;
use crate::params::{check_allocation, Range};

pub use group::{
    group_template, group_template_with, GroupObserver, GroupOptions, GroupReport, GroupResult,
    NoGroupObserver, ReferenceChoice, RefineRound, SubjectAlignment,
};
pub use remesh::{
    remesh, remesh_with, target_edge_length, RemeshOptions, RemeshProgress, RemeshReport,
};

/// Default smoothing σ in mm (see the module docs).
pub const DEFAULT_SIGMA_MM: f64 = 1.5;

/// Step by which σ grows while searching for the expected genus, mm.
pub const SIGMA_STEP_MM: f64 = 0.25;

/// Valid smoothing σ (`smoothing_sigma_mm`, `max_sigma_mm`, `--smooth`): [0, 10] mm. The blur
/// pads the cropped mask by 3σ on every side, so its memory grows with σ³ (checked against the
/// memory cap before the allocation).
pub const SMOOTH_RANGE: Range = Range::closed(0.0, 10.0).unit("mm");

/// Valid vertex requests (`target_vertices`, `--vertices`): [20, 200000], as the phantoms.
pub const VERTICES_RANGE: Range = Range::count(20, 200_000);

/// Valid genus requests (`expected_genus`, `--genus`).
pub const GENUS_RANGE: Range = Range::count(0, 100);

/// Valid group refinement rounds (`refine_rounds`, `--rounds`).
pub const ROUNDS_RANGE: Range = Range::count(0, 100);

/// Valid group refinement tolerance (`refine_tolerance_mm`, `--tolerance`).
pub const TOLERANCE_RANGE: Range = Range::closed(0.0, 100.0).unit("mm");

/// Remeshing rounds per pass (`remesh_iterations`).
pub const REMESH_ITERATIONS_RANGE: Range = Range::count(1, 100);

/// Parameters of template construction (serde: every field optional in TOML/JSON).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TemplateOptions {
    /// Requested vertex count of the template (≥ 20). The result is within a few vertices of it.
    pub target_vertices: usize,
    /// Gaussian smoothing of the binary mask before extraction, σ in mm (0 = none).
    pub smoothing_sigma_mm: f64,
    /// Decimate with meshoptimizer before remeshing (otherwise remesh the dense surface).
    pub decimate: bool,
    /// Remesh isotropically (Botsch–Kobbelt) after decimation.
    pub remesh: bool,
    /// Remeshing rounds per pass.
    pub remesh_iterations: usize,
    /// When set, σ is increased in steps of [`SIGMA_STEP_MM`] up to `max_sigma_mm` until the
    /// largest component has this genus (e.g. 1 for a vertebra); if none does, an error.
    pub expected_genus: Option<u32>,
    /// Largest σ tried when searching for `expected_genus`, mm.
    pub max_sigma_mm: f64,
}

impl Default for TemplateOptions {
    fn default() -> Self {
        TemplateOptions {
            target_vertices: 3000,
            smoothing_sigma_mm: DEFAULT_SIGMA_MM,
            decimate: true,
            remesh: true,
            remesh_iterations: RemeshOptions::default().iterations,
            expected_genus: None,
            max_sigma_mm: 3.0,
        }
    }
}

impl TemplateOptions {
    /// Check the values against their ranges ([`VERTICES_RANGE`], [`SMOOTH_RANGE`],
    /// [`GENUS_RANGE`], [`REMESH_ITERATIONS_RANGE`]); errors are [`ErrorKind::InvalidInput`]
    /// naming the field, the value and the range.
    pub fn check(&self) -> Result<()> {
        VERTICES_RANGE.check_count("target_vertices", self.target_vertices as u64)?;
        SMOOTH_RANGE.check("smoothing_sigma_mm", self.smoothing_sigma_mm)?;
        SMOOTH_RANGE.check("max_sigma_mm", self.max_sigma_mm)?;
        if let Some(g) = self.expected_genus {
            GENUS_RANGE.check_count("expected_genus", g as u64)?;
        }
        if self.remesh {
            REMESH_ITERATIONS_RANGE
                .check_count("remesh_iterations", self.remesh_iterations as u64)?;
        }
        Ok(())
    }
}

/// Size and quality of a mesh at one stage.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StageQuality {
    /// Vertex count.
    pub vertices: usize,
    /// Face count.
    pub faces: usize,
    /// Genus (None when not a closed oriented manifold).
    pub genus: Option<u32>,
    /// Edge-length statistics (mm).
    pub edges: EdgeStats,
    /// Smallest triangle angle, degrees.
    pub min_angle_deg: f64,
}

impl StageQuality {
    /// Measure `mesh`.
    pub fn of(mesh: &Mesh) -> StageQuality {
        StageQuality {
            vertices: mesh.n_vertices(),
            faces: mesh.n_faces(),
            genus: analyze(mesh).genus,
            edges: edge_stats(mesh),
            min_angle_deg: min_angle_deg(mesh),
        }
    }
}

/// Wall-clock time per stage, milliseconds.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct Timings {
    /// Cropping, the unsmoothed genus and smoothing.
    pub smooth_ms: f64,
    /// Extraction and component selection.
    pub extract_ms: f64,
    /// Decimation.
    pub decimate_ms: f64,
    /// Remeshing.
    pub remesh_ms: f64,
    /// Final checks (self-intersections, topology).
    pub check_ms: f64,
}

/// Everything [`build_template`] measured.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TemplateReport {
    /// The options used.
    pub options: TemplateOptions,
    /// Genus of the largest component of the unsmoothed mask's surface (None when not defined
    /// or not computed, e.g. for a group mean image).
    pub genus_unsmoothed: Option<u32>,
    /// Genus of the kept component after smoothing.
    pub genus: u32,
    /// The smoothing σ actually used, mm (larger than the option's when the genus search
    /// raised it).
    pub sigma_used_mm: f64,
    /// Connected components of the extracted surface.
    pub components: usize,
    /// Vertex counts of the discarded (smaller) components, largest first.
    pub discarded_component_vertices: Vec<usize>,
    /// The extracted (dense) surface.
    pub extracted: StageQuality,
    /// The decimated surface, when decimation ran and was usable.
    pub decimated: Option<StageQuality>,
    /// Why the decimated surface was not used, if it was not.
    pub decimation_fallback: Option<String>,
    /// The final template.
    pub result: StageQuality,
    /// Remeshing details.
    pub remesh: Option<RemeshReport>,
    /// Self-intersecting face pairs of the result (always 0 for a returned template).
    pub self_intersections: usize,
    /// Enclosed volume of the result, mm³.
    pub volume_mm3: f64,
    /// Surface area of the result, mm².
    pub area_mm2: f64,
    /// Stage timings.
    pub timings: Timings,
}

/// A template and how it was made.
#[derive(Debug, Clone)]
pub struct TemplateResult {
    /// The template mesh (closed, manifold, outward, no self-intersections).
    pub mesh: Mesh,
    /// The construction report.
    pub report: TemplateReport,
    /// Landmarks attached to the template's surface ([`snap_landmarks`]); empty unless attached.
    pub landmarks: Vec<Landmark>,
}

impl TemplateResult {
    /// Attach named points (world mm) to the template's surface and keep them as landmarks.
    pub fn attach_landmarks(&mut self, points: &[(String, DVec3)]) -> Result<()> {
        self.landmarks = snap_landmarks(&self.mesh, points)?;
        Ok(())
    }
}

/// Each named point (world mm) attached to the closest point of `mesh`'s surface
/// ([`crate::io::landmarks::attach_to_surface`]: a face and barycentric weights, the nearest
/// vertex, the distance to the surface).
///
/// Errors: [`ErrorKind::InvalidMesh`] for a mesh without faces,
/// [`ErrorKind::InvalidInput`] for a non-finite point or an empty name.
pub fn snap_landmarks(mesh: &Mesh, points: &[(String, DVec3)]) -> Result<Vec<Landmark>> {
    crate::io::landmarks::attach_to_surface(mesh, points)
}

fn ms(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}

/// Build a template from the voxels of `volume` that `selector` picks (see the module docs).
///
/// Errors: [`ErrorKind::InvalidImage`] when the selection is empty;
/// [`ErrorKind::InvalidInput`] for bad options; [`ErrorKind::InvalidMesh`] when the surface has
/// an unexpected genus or the result self-intersects; [`ErrorKind::Numerical`] on internal
/// failures.
pub fn build_template(
    volume: &Volume<f32>,
    selector: &LabelSelector,
    opts: &TemplateOptions,
) -> Result<TemplateResult> {
    build_template_with(volume, selector, opts, &mut NoTemplateObserver)
}

/// Receives the progress of a template construction ([`build_template_with`]), e.g. for a
/// progress bar: the stage being entered and every remeshing iteration.
pub trait TemplateObserver {
    /// Called when a stage starts: `"smooth"` (smoothing and extraction, repeated while σ is
    /// raised for the expected genus), `"decimate"` or `"remesh"`.
    fn stage(&mut self, _stage: &str) {}
    /// Called after every remeshing iteration.
    fn remesh(&mut self, _progress: &RemeshProgress) {}
}

/// A [`TemplateObserver`] that ignores everything.
#[derive(Debug, Default, Clone, Copy)]
pub struct NoTemplateObserver;

impl TemplateObserver for NoTemplateObserver {}

/// [`build_template`] reporting its progress to `observer`.
pub fn build_template_with(
    volume: &Volume<f32>,
    selector: &LabelSelector,
    opts: &TemplateOptions,
    observer: &mut dyn TemplateObserver,
) -> Result<TemplateResult> {
    let mask = select_checked(volume, selector)?;
    if !mask.data().iter().any(|&v| v != 0) {
        return Err(crate::image::label::empty_selection(selector, None));
    }
    build_template_from_mask_with(&mask, opts, observer)
}

/// [`build_template`] for a 0/1 mask (voxels ≠ 0 are the organ).
pub fn build_template_from_mask(
    mask: &Volume<u8>,
    opts: &TemplateOptions,
) -> Result<TemplateResult> {
    build_template_from_mask_with(mask, opts, &mut NoTemplateObserver)
}

/// [`build_template_from_mask`] reporting its progress to `observer`.
pub fn build_template_from_mask_with(
    mask: &Volume<u8>,
    opts: &TemplateOptions,
    observer: &mut dyn TemplateObserver,
) -> Result<TemplateResult> {
    opts.check()?;
    let t0 = Instant::now();
    let sp = mask.spacing();
    let max_sigma = opts.max_sigma_mm.max(opts.smoothing_sigma_mm);
    let pad_sigma = if opts.expected_genus.is_some() {
        max_sigma
    } else {
        opts.smoothing_sigma_mm
    };
    let pad: [usize; 3] = std::array::from_fn(|a| smooth::kernel_radius(pad_sigma / sp[a]) + 2);
    check_smoothing_memory(mask, pad, pad_sigma)?;
    let cropped = smooth::crop_to_mask(mask, pad).ok_or_else(|| {
        Error::invalid_image("the mask is empty: no voxel is set, there is no surface to extract")
    })?;
    let crop_ms = ms(t0);
    let mut r = template_from_field_with(&cropped, opts, observer)?;
    // Cropping counts as part of the smoothing stage.
    r.report.timings.smooth_ms += crop_ms;
    Ok(r)
}

/// Refuse a blur whose padded volume would not fit the memory cap: the cropped mask grows by
/// `pad` voxels on every side (3σ), and the blur holds three f32 copies of it (the field, the
/// output and one axis' source).
fn check_smoothing_memory(mask: &Volume<u8>, pad: [usize; 3], sigma: f64) -> Result<()> {
    let Some((lo, hi)) = smooth::mask_bounds(mask) else {
        return Ok(());
    };
    let voxels: f64 = (0..3)
        .map(|a| (hi[a] - lo[a] + 1) as f64 + 2.0 * pad[a] as f64)
        .product();
    check_allocation(
        voxels * 4.0 * 3.0,
        &format!("smoothing with σ = {sigma} mm (the mask padded by 3σ: {pad:?} voxels a side)"),
        "use a smaller --smooth",
    )
}

/// Steps 2–6 of the pipeline on a field in [0, 1] (a cropped 0/1 mask, or a group's mean shape
/// image: the fraction of subjects inside): the genus of the unsmoothed ½ level is reported,
/// the field is smoothed with `opts.smoothing_sigma_mm` and, with `opts.expected_genus`, σ is
/// raised in [`SIGMA_STEP_MM`] steps up to `opts.max_sigma_mm` until the largest component of
/// the ½ level has that genus (an [`ErrorKind::InvalidMesh`] error listing every σ tried
/// otherwise); the surface is then decimated, remeshed and checked.
///
/// The field should have background (≤ ½) margins of about 3σ_max so the blur is not cut by the
/// grid's edge.
pub fn template_from_field(field: &Volume<f32>, opts: &TemplateOptions) -> Result<TemplateResult> {
    template_from_field_with(field, opts, &mut NoTemplateObserver)
}

/// [`template_from_field`] reporting its progress to `observer`.
pub fn template_from_field_with(
    field: &Volume<f32>,
    opts: &TemplateOptions,
    observer: &mut dyn TemplateObserver,
) -> Result<TemplateResult> {
    opts.check()?;
    observer.stage("smooth");
    let t0 = Instant::now();
    let max_sigma = opts.max_sigma_mm.max(opts.smoothing_sigma_mm);
    let raw = extract(field, 0.5)?;
    let genus_unsmoothed = components::split_components(&raw)?
        .first()
        .and_then(|m| analyze(m).genus);
    drop(raw);
    let mut sigma = opts.smoothing_sigma_mm;
    let mut tried = Vec::new();
    loop {
        let smoothed = smooth::gaussian_smooth(field, sigma)?;
        let surf = largest_surface(&smoothed, 0.5)?;
        tried.push((sigma, surf.genus));
        let ok = opts.expected_genus.is_none_or(|g| g == surf.genus);
        if ok {
            let smooth_ms = ms(t0);
            let mut r = finish_template(surf, sigma, opts, observer)?;
            r.report.genus_unsmoothed = genus_unsmoothed;
            r.report.timings.smooth_ms = smooth_ms - r.report.timings.extract_ms;
            return Ok(r);
        }
        if sigma + SIGMA_STEP_MM > max_sigma + 1e-9 {
            let list: Vec<String> = tried
                .iter()
                .map(|(s, g)| format!("σ {s} mm → genus {g}"))
                .collect();
            return Err(Error::invalid_mesh(format!(
                "no smoothing up to σ = {max_sigma} mm gives the expected genus {} ({}): the \
                 label has handles or holes the template should not have; clean the \
                 segmentation, or start from a --smooth above {max_sigma} mm (σ is raised from \
                 --smooth up to the larger of --smooth and {} mm)",
                opts.expected_genus.unwrap_or(0),
                list.join(", "),
                opts.max_sigma_mm
            )));
        }
        sigma += SIGMA_STEP_MM;
    }
}

/// The largest component of an extracted surface and what was discarded.
struct Surface {
    dense: Mesh,
    genus: u32,
    components: usize,
    discarded: Vec<usize>,
    extract_ms: f64,
}

fn largest_surface(field: &Volume<f32>, iso: f32) -> Result<Surface> {
    let t1 = Instant::now();
    let dense_all = extract(field, iso)?;
    let parts = components::split_components(&dense_all)?;
    drop(dense_all);
    let components = parts.len();
    let mut parts = parts.into_iter();
    let dense = parts
        .next()
        .ok_or_else(|| Error::invalid_image("the extracted surface is empty"))?;
    let discarded: Vec<usize> = parts.map(|m| m.n_vertices()).collect();
    let genus = analyze(&dense).genus.ok_or_else(|| {
        Error::new(
            ErrorKind::Numerical,
            "the extracted surface is not a closed oriented manifold (a bug in extraction)",
        )
    })?;
    Ok(Surface {
        dense,
        genus,
        components,
        discarded,
        extract_ms: ms(t1),
    })
}

/// Steps 3–6 of the pipeline on a scalar field: the surface of {field > iso}, its largest
/// component, decimated and remeshed to `opts.target_vertices`. The field is used as given (no
/// smoothing; `opts.smoothing_sigma_mm` is only recorded). With `opts.expected_genus` set, a
/// surface of another genus is an [`ErrorKind::InvalidMesh`] error.
pub fn surface_from_field(
    field: &Volume<f32>,
    iso: f32,
    opts: &TemplateOptions,
) -> Result<TemplateResult> {
    opts.check()?;
    let surf = largest_surface(field, iso)?;
    if let Some(g) = opts.expected_genus {
        if g != surf.genus {
            return Err(Error::invalid_mesh(format!(
                "the extracted surface has genus {}, expected {g}: the image has spurious handles \
                 or holes; smooth more or clean the segmentation",
                surf.genus
            )));
        }
    }
    finish_template(surf, opts.smoothing_sigma_mm, opts, &mut NoTemplateObserver)
}

fn finish_template(
    surf: Surface,
    sigma_used: f64,
    opts: &TemplateOptions,
    observer: &mut dyn TemplateObserver,
) -> Result<TemplateResult> {
    let Surface {
        dense,
        genus,
        components: n_components,
        discarded,
        extract_ms,
    } = surf;
    let extracted = StageQuality::of(&dense);
    let t2 = Instant::now();
    let k = opts.target_vertices;
    let mut decimated = None;
    let mut fallback = None;
    let mut start = dense.clone();
    if opts.decimate && dense.n_vertices() > k {
        observer.stage("decimate");
        let d = decimate::decimate(&dense, k, genus, 1.0)?;
        let rd = analyze(&d);
        if rd.genus == Some(genus) && rd.consistently_oriented && rd.outward {
            decimated = Some(StageQuality::of(&d));
            start = d;
        } else {
            fallback = Some(format!(
                "meshoptimizer's result was not a closed outward manifold of genus {genus} \
                 (genus {:?}, {} boundary and {} non-manifold edges); remeshed the dense surface",
                rd.genus, rd.boundary_edges, rd.non_manifold_edges
            ));
        }
    }
    let decimate_ms = ms(t2);

    let t3 = Instant::now();
    let (mesh, remesh_report) = if opts.remesh {
        let ro = RemeshOptions {
            target_vertices: k,
            iterations: opts.remesh_iterations,
            ..RemeshOptions::default()
        };
        observer.stage("remesh");
        let (m, rep) = remesh_with(&start, &dense, &ro, &mut |p| observer.remesh(&p))?;
        (m, Some(rep))
    } else {
        (start, None)
    };
    let remesh_ms = ms(t3);

    let t4 = Instant::now();
    let fin = analyze(&mesh);
    if fin.genus != Some(genus) || !fin.consistently_oriented || !fin.outward {
        return Err(Error::new(
            ErrorKind::Numerical,
            format!(
                "the template lost its topology (genus {genus} → {:?}); this is a bug",
                fin.genus
            ),
        ));
    }
    let si = count_self_intersections(&mesh);
    if si > 0 {
        return Err(Error::invalid_mesh(format!(
            "the template has {si} self-intersecting face pairs after remeshing; the surface has \
             parts thinner than the edge length — request more vertices or smooth more"
        )));
    }
    let check_ms = ms(t4);
    let report = TemplateReport {
        options: opts.clone(),
        genus_unsmoothed: None,
        genus,
        sigma_used_mm: sigma_used,
        components: n_components,
        discarded_component_vertices: discarded,
        extracted,
        decimated,
        decimation_fallback: fallback,
        result: StageQuality::of(&mesh),
        remesh: remesh_report,
        self_intersections: si,
        volume_mm3: fin.signed_volume,
        area_mm2: fin.area,
        timings: Timings {
            smooth_ms: 0.0,
            extract_ms,
            decimate_ms,
            remesh_ms,
            check_ms,
        },
    };
    Ok(TemplateResult {
        mesh,
        report,
        landmarks: Vec::new(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn options_parse_from_partial_toml_and_reject_unknown_fields() {
        let o: TemplateOptions =
            toml::from_str("target_vertices = 1234\nexpected_genus = 1\n").unwrap();
        assert_eq!(o.target_vertices, 1234);
        assert_eq!(o.expected_genus, Some(1));
        assert_eq!(o.smoothing_sigma_mm, DEFAULT_SIGMA_MM);
        assert!(toml::from_str::<TemplateOptions>("target_vertex = 3").is_err());
        let g: GroupOptions =
            toml::from_str("reference = \"first\"\n[template]\ntarget_vertices = 500\n").unwrap();
        assert_eq!(g.reference, ReferenceChoice::First);
        assert_eq!(g.template.target_vertices, 500);
        let back: GroupOptions = toml::from_str(&toml::to_string(&g).unwrap()).unwrap();
        assert_eq!(back, g);
        let bad = TemplateOptions {
            smoothing_sigma_mm: -1.0,
            ..TemplateOptions::default()
        };
        assert_eq!(bad.check().unwrap_err().kind(), ErrorKind::InvalidInput);
    }

    #[test]
    fn landmarks_attach_to_the_closest_surface_point() {
        let m = crate::shapes::icosphere(2, 10.0, DVec3::ZERO);
        let target = m.positions()[17];
        // Radially out of a vertex of a convex mesh: the closest surface point is the vertex.
        let lm = snap_landmarks(&m, &[("a".into(), target * 1.05)]).unwrap();
        assert_eq!(lm[0].vertex, 17);
        assert!((lm[0].snap_distance - 0.5).abs() < 1e-9);
        assert!((lm[0].position(&m).unwrap() - target).length() < 1e-9);
        // Out of a face's centre: the centre itself (weights 1/3), nearer than any vertex.
        let f = m.faces()[5];
        let c = f.iter().map(|&v| m.positions()[v as usize]).sum::<DVec3>() / 3.0;
        let n = m.face_area_vectors()[5].normalize();
        let lm = snap_landmarks(&m, &[("c".into(), c + 0.2 * n)]).unwrap();
        let sp = lm[0].surface.unwrap();
        assert_eq!(sp.face, 5);
        assert!(sp.weights.iter().all(|w| (w - 1.0 / 3.0).abs() < 1e-9));
        assert!((lm[0].snap_distance - 0.2).abs() < 1e-9);
        assert!(f.contains(&lm[0].vertex));
        assert!(snap_landmarks(&m, &[("".into(), target)]).is_err());
        assert!(snap_landmarks(&m, &[("b".into(), DVec3::NAN)]).is_err());
    }
}
