//! Fit configuration: every parameter of Section II with defaults that scale with the problem.
//!
//! Lengths that depend on the data default to `"auto"` and are resolved per fit
//! ([`FitConfig::resolve`]) from the image's smallest voxel spacing h and the placed template's
//! mean edge length ē and size R (the RMS distance of its vertices from their centroid):
//!
//! | parameter | auto value |
//! |---|---|
//! | `t_sampling` | 0.5·h |
//! | `t_boundary_max` | max(4·ē, 0.15·R, 4·t_sampling) |
//! | `t_boundary_min` | max(ē, 4·t_sampling), at most `t_boundary_max` |
//! | `epsilon` | 0.05·h |
//!
//! so a new organ or resolution needs no tuning. The search distance t_boundary falls linearly
//! with the rigidity: t_boundary(α) = t_boundary_min + (t_boundary_max − t_boundary_min) ·
//! (α − α_min)/(α_max − α_min) (for a fixed α it is t_boundary_max).
//!
//! The TOML form ([`FitConfig::from_toml_str`], [`FitConfig::to_toml_string`]) has one key per
//! field; unknown keys are errors.

use serde::{Deserialize, Deserializer, Serialize, Serializer};

use crate::align::{InitMode, PlacementFrame, PlacementRule};
use crate::error::{Error, Result};
use crate::fit::solver::SolveStrategy;
use crate::params::{Param, Range, Valid, Value};
use crate::schedule::Schedule;

/// A length in mm, or `"auto"` to derive it from the data.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum Length {
    /// Derived from the image and template (see the module documentation).
    #[default]
    Auto,
    /// This many mm.
    Mm(f64),
}

impl Length {
    fn or(self, auto: f64) -> f64 {
        match self {
            Length::Auto => auto,
            Length::Mm(v) => v,
        }
    }
}

impl Serialize for Length {
    fn serialize<S: Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        match self {
            Length::Auto => s.serialize_str("auto"),
            Length::Mm(v) => s.serialize_f64(*v),
        }
    }
}

impl<'de> Deserialize<'de> for Length {
    fn deserialize<D: Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        #[derive(Deserialize)]
        #[serde(untagged)]
        enum Raw {
            Num(f64),
            Int(i64),
            Str(String),
        }
        match Raw::deserialize(d)? {
            Raw::Num(v) => Ok(Length::Mm(v)),
            Raw::Int(v) => Ok(Length::Mm(v as f64)),
            Raw::Str(s) if s == "auto" => Ok(Length::Auto),
            Raw::Str(s) => Err(serde::de::Error::custom(format!(
                "expected a length in mm or \"auto\", got \"{s}\""
            ))),
        }
    }
}

/// Which differential coordinates the Laplacian term of Eq. (2) preserves.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum LaplacianReference {
    /// L·V of the current mesh at each iteration: each step preserves the local shape of the
    /// previous iterate.
    Current,
    /// L·V of the placed template throughout: the template's local shape is the prior (the
    /// paper's, `method = "paper"`).
    Template,
    /// L·V of the placed template turned by each neighbourhood's rotation from the template to
    /// the current mesh (as-rigid-as-possible local rotations, [`crate::laplacian::rotation`]):
    /// the template's local shape without its local orientation.
    Rotated,
    /// L·V of the placed template mapped by the least-squares affine map from the placed
    /// template to the current mesh, re-estimated every iteration
    /// ([`crate::laplacian::affine`]): the template's local shape without the mesh's global
    /// pose, stretch and shear, which the placement may have left (default; measured in
    /// docs/correspondence.md).
    #[default]
    Affine,
}

/// Where the data term of Eq. (2) fits the mesh to the boundary.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum BoundaryFit {
    /// The paper's: each constrained vertex to its own boundary point, Cᵢ = vᵢ + β cᵢ.
    Vertices,
    /// The faces too: each target moved along its normal by the mean boundary residual at the
    /// midpoints of the vertex's edges, so the flat triangles between boundary points lie on
    /// the boundary in the mean instead of cutting its curves
    /// ([`crate::boundary::midpoint_corrections`]). Default.
    #[default]
    Surface,
}

/// Which segment the self-intersection guard tests.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum GuardMode {
    /// The paper's: from vᵢ + nᵢ t_sampling to vᵢ + nᵢ t_boundary in the searched direction.
    #[default]
    Full,
    /// Only from vᵢ + nᵢ t_sampling up to the boundary point found.
    ToBoundary,
    /// No guard.
    Off,
}

/// Which method's settings the keys of [`Method::KEYS`] default to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Method {
    /// The engine's best measured method (default): the moment placement refined by an affine
    /// fit, the affine-aware differential coordinates (`laplacian_reference = "affine"`), the
    /// surface data term (`boundary_fit = "surface"`), the sliding term from α_max
    /// (`tangential_weight = 0`) and the crease relaxation of two rings (`crease_relaxation =
    /// 2`). Measured against the paper's on the benchmark (docs/correspondence.md).
    #[default]
    Lapshape,
    /// Kim & Park's method as published: the placement by centre of mass, principal axes and
    /// size alone (II.A, `affine_refinement = 0`) and Eq. (2)–(3) with the template's fixed
    /// differential coordinates (`laplacian_reference = "template"`), each constrained vertex
    /// pulled point to point to its own boundary point (`boundary_fit = "vertices"`,
    /// `tangential_weight = 1`), no crease relaxation. What `lapshape demo` and
    /// `lapshape experiment paper` run.
    Paper,
}

impl Method {
    /// The keys whose defaults the method sets.
    pub const KEYS: [&'static str; 5] = [
        "affine_refinement",
        "laplacian_reference",
        "boundary_fit",
        "tangential_weight",
        "crease_relaxation",
    ];
}

/// All parameters of a fit. Every field has a default; in TOML, omit what you do not change.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FitConfig {
    /// The method whose settings the keys of [`Method::KEYS`] default to: "lapshape" (default)
    /// or "paper" (Kim & Park as published: `affine_refinement = 0`, `laplacian_reference =
    /// "template"`, `boundary_fit = "vertices"`, `tangential_weight = 1`, `crease_relaxation =
    /// 0`). Keys given in the same document override the method's.
    pub method: Method,
    /// Initial placement (II.A): `{ mode = "moments" }`, `{ mode = "moments_scale", isotropic =
    /// false }` (default), `{ mode = "com" }` or `{ mode = "none" }`.
    pub init: InitMode,
    /// The placement's frame prior ([`PlacementFrame`]): "shared" (default: the images of a
    /// study share the scanner's anatomical frame; prefer the candidate closest to no rotation
    /// unless another scores `rotation_margin` better, and keep the frame where the principal
    /// axes are ill-defined) or "independent" (the best overlap wins; for data whose frames
    /// differ).
    pub placement_frame: PlacementFrame,
    /// Shared frame: candidates whose volume overlap is within this of the best count as equally
    /// good, and the one with the smallest rotation is taken; in [0, 1]. Default 0.05.
    pub rotation_margin: f64,
    /// Relative gap (λ_a − λ_b)/λ_a of two principal variances (template or target) below which
    /// the axes count as ill-defined and the placement as ambiguous; in [0, 1). Default 0.05.
    pub ambiguity_gap: f64,
    /// Affine refinement steps after the moment placement (point-to-plane least squares on the
    /// boundary hits, see [`crate::align::refine`]), kept only when it reaches
    /// `affine_min_overlap`; 0 = the paper's placement only. Default 10.
    pub affine_refinement: usize,
    /// Starting rigidity α_max of the progressive weighting (Eq. 5). Default 20 (the paper's
    /// case 6: α = 20 → 1).
    pub alpha_max: f64,
    /// Final rigidity α_min (Eq. 5); equal to `alpha_max` for a fixed α. Default 1.
    pub alpha_min: f64,
    /// Number of α steps κ_max (Eq. 5). Default 8.
    pub kappa_max: u32,
    /// Convergence threshold ε on the mean vertex displacement per iteration (Eq. 4), mm, or
    /// "auto" (0.05 × smallest voxel spacing).
    pub epsilon: Length,
    /// Iteration cap over all stages; reaching it reports the fit as not converged. Default 600.
    pub max_iterations: usize,
    /// Weight β of the external reference cᵢ in Cᵢ = vᵢ + β cᵢ (Eq. 2–3), in (0, 1]: the
    /// fraction of the way to the boundary a constrained vertex is pulled (more than 1 would
    /// aim past the boundary). Default 1.
    pub beta: f64,
    /// Weight γ₀ of the tangential part of the data term at α_max, in [0, 1]: a constrained
    /// vertex's residual xᵢ − Cᵢ counts fully along its normal nᵢ and γ-weighted across it,
    /// γ rising linearly in α to 1 at α_min. 1 is the paper's Eq. (2) throughout (point to
    /// point: Cᵢ pins the vertex where the search found it); below 1 the vertex may slide along
    /// the boundary's tangent plane where the differential coordinates ask (point to plane at
    /// 0). Module `solver::sliding`, docs/correspondence.md. Default 0 (`method = "paper"`:
    /// 1).
    pub tangential_weight: f64,
    /// Where the data term fits the mesh to the boundary: "vertices" (the paper's Eq. 2: each
    /// constrained vertex to its own boundary point) or "surface" (default: each target moved
    /// along its normal by the mean boundary residual at its edges' midpoints, so the faces
    /// between the vertices lie on the boundary in the mean; [`BoundaryFit`]).
    pub boundary_fit: BoundaryFit,
    /// Neighbourhood of the uniform Laplacian (Eq. 1): 1 = 1-ring (default), N = N-ring.
    pub rings: usize,
    /// Reference differential coordinates of Eq. (2): "affine" (default: the placed template's
    /// mapped by the mesh's global affine motion), "template" (the paper's), "rotated" or
    /// "current" ([`LaplacianReference`]).
    pub laplacian_reference: LaplacianReference,
    /// Boundary-search step t_sampling along the normal, mm, or "auto" (0.5 × smallest spacing).
    pub t_sampling: Length,
    /// Search distance t_boundary at α_max, mm, or "auto".
    pub t_boundary_max: Length,
    /// Search distance t_boundary at α_min, mm, or "auto".
    pub t_boundary_min: Length,
    /// Self-intersection guard: "full" (the paper's, default), "to_boundary" or "off".
    pub guard: GuardMode,
    /// Normal-equation solver: "auto" (default: "low_rank" when its estimated memory fits in two
    /// bytes per voxel of the image, so the fit stays within 4 bytes per voxel plus the mesh,
    /// else "hybrid" up to 128 MB of direct-solver memory, else "matrix_free"; the report's
    /// config names the one used), "hybrid" ("matrix_free" until an α level runs past two
    /// solves, then "low_rank" for the rest of the fit), "low_rank" (refactor when
    /// α changes or many constraints flipped, exact Woodbury corrections otherwise: fastest),
    /// "matrix_free" (CG preconditioned by an incomplete Cholesky factor, no matrix assembled:
    /// least memory), "adaptive" / "per_level" (PCG with the level's factor) or "refactor"
    /// (every iteration).
    pub solver: SolveStrategy,
    /// Keep a vertex the guard dropped unconstrained for the rest of its α stage. Without it a
    /// vertex can alternate: constrained, it moves so that its search segment crosses the mesh;
    /// dropped, it relaxes back and its segment is clear again; and the stage never converges.
    /// Default true.
    pub sticky_guard: bool,
    /// After each solve, test the new mesh for self-intersecting face pairs it did not have
    /// before; drop the constraints of the vertices of those faces (for the rest of the stage)
    /// and solve again; if that does not remove them within `fold_repair_rounds` rounds, keep
    /// the previous mesh (which ends the stage). The paper's guard tests search segments; this
    /// tests the result, so a fit never introduces a self-intersection. Default true.
    pub fold_check: bool,
    /// Re-solves per iteration the fold check may spend (≥ 1). Default 4.
    pub fold_repair_rounds: usize,
    /// After the fit loop, relax the fitted mesh's folded edges
    /// ([`crate::mesh::quality::folded_edges`]): the vertices at each folded edge and this many
    /// rings around them move to the mean of their 1-ring neighbours, sweep by sweep, until no
    /// edge is folded (10 sweeps at most, `CREASE_MAX_SWEEPS`); the result is kept
    /// only if it adds no self-intersection. 0 = off (the paper's fit, `method = "paper"`);
    /// default 2, the measured setting (docs/crease-relaxation.md).
    pub crease_relaxation: usize,
    /// The affine refinement is kept only when the volume overlap (an estimate of the Dice
    /// overlap of the placed template with the mask) it reaches is at least this; otherwise
    /// the moment placement is used. A target that is an affine image of the template reaches
    /// 0.97 (Table 1); real vertebrae of other levels reach 0.65–0.72, where an affine fit of
    /// the boundary distorts the template and the deformation then fits worse (docs/fit.md).
    /// Default 0.9.
    pub affine_min_overlap: f64,
    /// Thresholds of the QC flags (the `[qc]` table; [`crate::fit::flags`]).
    pub qc: QcThresholds,
}

impl Default for FitConfig {
    fn default() -> Self {
        FitConfig {
            method: Method::Lapshape,
            init: InitMode::default(),
            placement_frame: PlacementFrame::default(),
            rotation_margin: crate::align::ROTATION_MARGIN,
            ambiguity_gap: crate::align::AMBIGUITY_GAP,
            affine_refinement: 10,
            alpha_max: 20.0,
            alpha_min: 1.0,
            kappa_max: 8,
            epsilon: Length::Auto,
            max_iterations: 600,
            beta: 1.0,
            tangential_weight: 0.0,
            boundary_fit: BoundaryFit::default(),
            rings: 1,
            laplacian_reference: LaplacianReference::default(),
            t_sampling: Length::Auto,
            t_boundary_max: Length::Auto,
            t_boundary_min: Length::Auto,
            guard: GuardMode::default(),
            solver: SolveStrategy::default(),
            sticky_guard: true,
            fold_check: true,
            fold_repair_rounds: 4,
            crease_relaxation: 2,
            affine_min_overlap: 0.9,
            qc: QcThresholds::default(),
        }
    }
}

/// The configuration with every "auto" replaced by the number used.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ResolvedConfig {
    /// Initial placement mode.
    pub init: InitMode,
    /// The placement's frame prior.
    #[serde(default)]
    pub placement_frame: PlacementFrame,
    /// Score margin of the shared frame.
    #[serde(default = "default_rotation_margin")]
    pub rotation_margin: f64,
    /// Relative eigenvalue gap below which the principal axes count as ill-defined.
    #[serde(default = "default_ambiguity_gap")]
    pub ambiguity_gap: f64,
    /// Affine refinement steps after the placement (at most).
    pub affine_refinement: usize,
    /// The α schedule (Eq. 4–5) with ε in mm.
    pub schedule: Schedule,
    /// β of Eq. (2).
    pub beta: f64,
    /// γ₀, the data term's tangential weight at α_max ([`ResolvedConfig::tangential_weight_at`]).
    pub tangential_weight: f64,
    /// Where the data term fits the mesh to the boundary.
    #[serde(default)]
    pub boundary_fit: BoundaryFit,
    /// Laplacian neighbourhood rings.
    pub rings: usize,
    /// Reference differential coordinates.
    pub laplacian_reference: LaplacianReference,
    /// Boundary-search step, mm.
    pub t_sampling: f64,
    /// t_boundary at α_max, mm.
    pub t_boundary_max: f64,
    /// t_boundary at α_min, mm.
    pub t_boundary_min: f64,
    /// Guard mode.
    pub guard: GuardMode,
    /// Solver strategy.
    pub solver: SolveStrategy,
    /// Guard drops last for the rest of the stage.
    pub sticky_guard: bool,
    /// Reject new self-intersections after each solve.
    pub fold_check: bool,
    /// Re-solves per iteration of the fold check.
    pub fold_repair_rounds: usize,
    /// Rings around the folded edges the crease relaxation moves (0: off).
    #[serde(default)]
    pub crease_relaxation: usize,
    /// Least volume overlap for keeping the affine refinement.
    pub affine_min_overlap: f64,
    /// Thresholds of the QC flags.
    #[serde(default)]
    pub qc: QcThresholds,
    /// Smallest voxel spacing of the image, mm (input to the auto rules).
    pub min_spacing: f64,
    /// Mean edge length of the placed template, mm (input to the auto rules).
    pub mean_edge: f64,
    /// RMS radius of the placed template, mm (input to the auto rules).
    pub size: f64,
}

fn default_rotation_margin() -> f64 {
    crate::align::ROTATION_MARGIN
}

fn default_ambiguity_gap() -> f64 {
    crate::align::AMBIGUITY_GAP
}

impl ResolvedConfig {
    /// The placement rule of this configuration.
    pub fn placement_rule(&self) -> PlacementRule {
        PlacementRule {
            frame: self.placement_frame,
            rotation_margin: self.rotation_margin,
            ambiguity_gap: self.ambiguity_gap,
        }
    }

    /// t_boundary at rigidity `alpha`: linear in α between t_boundary_min and t_boundary_max.
    pub fn t_boundary(&self, alpha: f64) -> f64 {
        let p = self.schedule.progress(alpha);
        if self.schedule.is_fixed() {
            return self.t_boundary_max;
        }
        self.t_boundary_max + (self.t_boundary_min - self.t_boundary_max) * p
    }

    /// The data term's tangential weight at rigidity `alpha`: `tangential_weight` γ₀ at α_max,
    /// rising linearly in α to 1 (the paper's point-to-point term) at α_min, so the last stage
    /// pins each vertex where its last search found the boundary; γ₀ throughout for a fixed α.
    pub fn tangential_weight_at(&self, alpha: f64) -> f64 {
        let g0 = self.tangential_weight;
        if self.schedule.is_fixed() {
            return g0;
        }
        g0 + (1.0 - g0) * self.schedule.progress(alpha)
    }
}

/// Most boundary-search samples per direction, t_boundary_max / t_sampling: the search costs
/// this many image samples per vertex and direction at every iteration. The auto values give
/// 0.3·R/h (R the template's RMS radius, h the spacing), below this for any image within the
/// readers' memory cap.
pub const MAX_SEARCH_STEPS: f64 = 10_000.0;

fn check_search_steps(t_sampling: f64, t_boundary_max: f64) -> Result<()> {
    let steps = t_boundary_max / t_sampling;
    if steps > MAX_SEARCH_STEPS {
        return Err(Error::invalid_input(format!(
            "t_boundary_max / t_sampling = {t_boundary_max} mm / {t_sampling} mm = {steps:.0} \
             search steps, more than {MAX_SEARCH_STEPS:.0}; raise t_sampling or lower \
             t_boundary_max"
        )));
    }
    Ok(())
}

/// A length in mm in (0, `hi`], or "auto".
const fn length(hi: f64) -> Valid {
    Valid::NumberOrAuto(Range::above(0.0, hi).unit("mm"))
}

fn len(l: Length) -> Value {
    match l {
        Length::Auto => Value::Auto,
        Length::Mm(v) => Value::Num(v),
    }
}

/// The serde name of an enum value (`"low_rank"`).
fn word<T: Serialize>(v: &T) -> Value {
    match serde_json::to_value(v) {
        Ok(serde_json::Value::String(s)) => Value::Text(format!("\"{s}\"")),
        Ok(other) => Value::Text(other.to_string()),
        Err(_) => Value::Text(String::new()),
    }
}

fn init_mode(c: &FitConfig) -> Value {
    match serde_json::to_value(c.init) {
        Ok(v) => Value::Text(format!("{}", v["mode"])),
        Err(_) => Value::Text(String::new()),
    }
}

/// Every key of [`FitConfig`] with its meaning and valid range: used by [`FitConfig::check`]
/// and by [`FitConfig::to_documented_toml`] (`lapshape fit --print-config`). A new key is
/// registered with one line: its TOML path (`"table.key"` inside a table), a one-line meaning,
/// what it accepts ([`Valid`]) and how to read it from a configuration.
#[rustfmt::skip]
pub const FIT_PARAMS: &[Param<FitConfig>] = &[
    Param { key: "method", meaning: "the method the keys affine_refinement, laplacian_reference, boundary_fit, tangential_weight and crease_relaxation default to: lapshape (the best measured) or paper (Kim & Park as published); keys given alongside override it", valid: Valid::Choice(&["lapshape", "paper"]), get: |c| word(&c.method) },
    Param { key: "affine_refinement", meaning: "affine refinement steps after the moment placement (0 = none)", valid: Valid::Number(Range::count(0, 1000)), get: |c| c.affine_refinement.into() },
    Param { key: "alpha_max", meaning: "starting rigidity alpha_max of the progressive weighting (Eq. 5); >= alpha_min", valid: Valid::Number(Range::closed(1e-3, 1e6)), get: |c| c.alpha_max.into() },
    Param { key: "alpha_min", meaning: "final rigidity alpha_min (Eq. 5); = alpha_max for a fixed alpha", valid: Valid::Number(Range::closed(1e-3, 1e6)), get: |c| c.alpha_min.into() },
    Param { key: "kappa_max", meaning: "number of alpha steps kappa_max (Eq. 5)", valid: Valid::Number(Range::count(1, 1000)), get: |c| c.kappa_max.into() },
    Param { key: "epsilon", meaning: "convergence threshold on the mean vertex displacement per iteration (Eq. 4); auto = 0.05 x smallest voxel spacing", valid: length(100.0), get: |c| len(c.epsilon) },
    Param { key: "max_iterations", meaning: "iteration cap over all stages; reaching it reports the fit as not converged", valid: Valid::Number(Range::count(1, 100_000)), get: |c| c.max_iterations.into() },
    Param { key: "beta", meaning: "fraction of the way to the boundary a constrained vertex is pulled (Eq. 2-3)", valid: Valid::Number(Range::above(0.0, 1.0)), get: |c| c.beta.into() },
    Param { key: "tangential_weight", meaning: "weight at alpha_max of a constrained vertex's offset across its normal, rising linearly to 1 at alpha_min (1 = point to point, Eq. 2; 0 = point to plane: it slides along the boundary)", valid: Valid::Number(Range::closed(0.0, 1.0)), get: |c| c.tangential_weight.into() },
    Param { key: "boundary_fit", meaning: "where the data term meets the boundary: vertices (Eq. 2, each vertex at its own boundary point) or surface (targets moved along the normal by the boundary residual at the edge midpoints, so the faces lie on the boundary in the mean)", valid: Valid::Choice(&["vertices", "surface"]), get: |c| word(&c.boundary_fit) },
    Param { key: "rings", meaning: "neighbourhood of the uniform Laplacian (Eq. 1): 1 = 1-ring, N = N-ring", valid: Valid::Number(Range::count(1, 4)), get: |c| c.rings.into() },
    Param { key: "laplacian_reference", meaning: "differential coordinates preserved by Eq. (2): of the placed template, of the current mesh, the template's turned by each neighbourhood's local rotation, or the template's mapped by the mesh's global affine motion", valid: Valid::Choice(&["template", "current", "rotated", "affine"]), get: |c| word(&c.laplacian_reference) },
    Param { key: "t_sampling", meaning: "boundary-search step along the normal; auto = 0.5 x smallest voxel spacing", valid: length(100.0), get: |c| len(c.t_sampling) },
    Param { key: "t_boundary_max", meaning: "search distance at alpha_max; auto = max(4 x mean edge, 0.15 x RMS radius, 4 x t_sampling); at most 10000 x t_sampling", valid: length(1000.0), get: |c| len(c.t_boundary_max) },
    Param { key: "t_boundary_min", meaning: "search distance at alpha_min; auto = max(mean edge, 4 x t_sampling), at most t_boundary_max", valid: length(1000.0), get: |c| len(c.t_boundary_min) },
    Param { key: "guard", meaning: "self-intersection guard of the search segments", valid: Valid::Choice(&["full", "to_boundary", "off"]), get: |c| word(&c.guard) },
    Param { key: "solver", meaning: "normal-equation solver (auto: low_rank where its memory fits the image, else hybrid, else matrix_free)", valid: Valid::Choice(&["auto", "low_rank", "hybrid", "matrix_free", "adaptive", "per_level", "refactor"]), get: |c| word(&c.solver) },
    Param { key: "sticky_guard", meaning: "keep a vertex the guard dropped unconstrained for the rest of its alpha stage", valid: Valid::Bool, get: |c| c.sticky_guard.into() },
    Param { key: "fold_check", meaning: "after each solve, reject new self-intersections (drop their constraints, solve again)", valid: Valid::Bool, get: |c| c.fold_check.into() },
    Param { key: "fold_repair_rounds", meaning: "re-solves per iteration the fold check may spend", valid: Valid::Number(Range::count(1, 100)), get: |c| c.fold_repair_rounds.into() },
    Param { key: "crease_relaxation", meaning: "after the fit, relax each folded edge (its faces' normals opposed): its vertices and this many rings around them move to the mean of their neighbours until no edge is folded, kept only without new self-intersections; 0 = off", valid: Valid::Number(Range::count(0, 8)), get: |c| c.crease_relaxation.into() },
    Param { key: "affine_min_overlap", meaning: "least volume overlap for keeping the affine refinement (else the moment placement)", valid: Valid::Number(Range::closed(0.0, 1.0)), get: |c| c.affine_min_overlap.into() },
    Param { key: "init.mode", meaning: "initial placement (II.A): moments, moments_scale (with a per-axis or isotropic scale), com (centre of mass) or none", valid: Valid::Choice(&["moments", "moments_scale", "com", "none"]), get: init_mode },
    Param { key: "placement_frame", meaning: "shared: the study's images share one anatomical frame, so the placement keeps the frame (or takes the smallest rotation) unless another candidate scores rotation_margin better; independent: the best-scoring candidate", valid: Valid::Choice(&["shared", "independent"]), get: |c| word(&c.placement_frame) },
    Param { key: "rotation_margin", meaning: "volume-overlap margin by which a farther-rotated placement candidate must beat a nearer one (shared frame)", valid: Valid::Number(Range::closed(0.0, 1.0)), get: |c| c.rotation_margin.into() },
    Param { key: "ambiguity_gap", meaning: "relative principal-variance gap below which two axes count as undetermined (placement flagged ambiguous)", valid: Valid::Number(Range::closed(0.0, 0.99)), get: |c| c.ambiguity_gap.into() },
    Param { key: "qc.max_flipped_fraction", meaning: "flag flipped_faces: fraction of faces whose normal opposes the template's above this", valid: Valid::Number(Range::closed(0.0, 1.0)), get: |c| c.qc.max_flipped_fraction.into() },
    Param { key: "qc.max_rotation_deg", meaning: "flag large_rotation: placement rotation above this many degrees", valid: Valid::Number(Range::closed(0.0, 180.0)), get: |c| c.qc.max_rotation_deg.into() },
    Param { key: "qc.max_self_intersecting_pairs", meaning: "flag self_intersections: more self-intersecting face pairs than this", valid: Valid::Number(Range::count(0, 1_000_000_000)), get: |c| c.qc.max_self_intersecting_pairs.into() },
    Param { key: "qc.max_p95_distance_voxels", meaning: "flag high_surface_distance: symmetric p95 surface distance above this many smallest voxel spacings", valid: Valid::Number(Range::above(0.0, 1e6)), get: |c| c.qc.max_p95_distance_voxels.into() },
    Param { key: "qc.distortion_ratio", meaning: "a face is distorted when its area ratio to the placed template, over the global ratio, is outside [1/k, k]", valid: Valid::Number(Range::above(1.0, 1e6)), get: |c| c.qc.distortion_ratio.into() },
    Param { key: "qc.max_distorted_fraction", meaning: "flag distortion: fraction of distorted faces above this", valid: Valid::Number(Range::closed(0.0, 1.0)), get: |c| c.qc.max_distorted_fraction.into() },
    Param { key: "qc.min_dice", meaning: "flag low_dice: Dice (Eq. 6) below this", valid: Valid::Number(Range::closed(0.0, 1.0)), get: |c| c.qc.min_dice.into() },
    Param { key: "qc.landmark_max_snap_edges", meaning: "a landmark farther than this many mean edge lengths from the template (its vertex, or the surface for a point) is refused (or flagged)", valid: Valid::Number(Range::above(0.0, 1e6)), get: |c| c.qc.landmark_max_snap_edges.into() },
    Param { key: "qc.landmark_snap", meaning: "a far snap or two vertex landmarks on one vertex: refuse the fit (exit 2) or fit and flag landmark_snap", valid: Valid::Choice(&["refuse", "flag"]), get: |c| word(&c.qc.landmark_snap) },
    Param { key: "init.isotropic", meaning: "moments_scale only: one scale factor from the volume ratio instead of one per principal axis", valid: Valid::Bool, get: |c| match c.init { InitMode::MomentsScale { isotropic } => isotropic.into(), _ => Value::Text("false".into()) } },
];

fn positive(name: &str, v: f64) -> Result<f64> {
    if v > 0.0 && v.is_finite() {
        Ok(v)
    } else {
        Err(Error::invalid_input(format!(
            "{name} must be a positive number, got {v}"
        )))
    }
}

impl FitConfig {
    /// The placement rule of this configuration (`placement_frame`, `rotation_margin`,
    /// `ambiguity_gap`).
    pub fn placement_rule(&self) -> PlacementRule {
        PlacementRule {
            frame: self.placement_frame,
            rotation_margin: self.rotation_margin,
            ambiguity_gap: self.ambiguity_gap,
        }
    }

    /// Parse a TOML document (all keys optional, unknown keys rejected).
    /// With `method = "paper"`, the keys of [`Method::KEYS`] the document does not give take
    /// [`FitConfig::paper`]'s values.
    pub fn from_toml_str(text: &str) -> Result<FitConfig> {
        let invalid =
            |e: toml::de::Error| Error::invalid_input(format!("invalid fit configuration: {e}"));
        let mut table: toml::Table = toml::from_str(text).map_err(invalid)?;
        if table.get("method").and_then(|m| m.as_str()) == Some("paper") {
            let paper = toml::Table::try_from(FitConfig::paper())
                .expect("a FitConfig always serialises to a TOML table");
            for key in Method::KEYS {
                if !table.contains_key(key) {
                    table.insert(key.to_string(), paper[key].clone());
                }
            }
        }
        let c: FitConfig = table.try_into().map_err(invalid)?;
        c.check()?;
        Ok(c)
    }

    /// Kim & Park's method as published ([`Method::Paper`]): the defaults with
    /// `affine_refinement = 0`, `laplacian_reference = "template"`, `boundary_fit =
    /// "vertices"`, `tangential_weight = 1` and `crease_relaxation = 0`.
    pub fn paper() -> FitConfig {
        FitConfig {
            method: Method::Paper,
            affine_refinement: 0,
            laplacian_reference: LaplacianReference::Template,
            boundary_fit: BoundaryFit::Vertices,
            tangential_weight: 1.0,
            crease_relaxation: 0,
            ..FitConfig::default()
        }
    }

    /// The configuration as a TOML document (`lapshape fit --print-config`); parses back to the
    /// same value with [`FitConfig::from_toml_str`].
    pub fn to_toml_string(&self) -> String {
        toml::to_string(self).expect("a FitConfig always serialises to TOML")
    }

    /// The configuration as a TOML document with two comment lines before every key: its
    /// meaning, its default and its valid range ([`FIT_PARAMS`]); `lapshape fit --print-config`
    /// prints it. Parses back to the same value with [`FitConfig::from_toml_str`].
    pub fn to_documented_toml(&self) -> String {
        crate::params::document_toml(&self.to_toml_string(), FIT_PARAMS, &FitConfig::default())
    }

    /// Check the values that do not depend on the data: every key against its range in
    /// [`FIT_PARAMS`], then the relations between keys (α_max ≥ α_min; t_boundary_min ≤
    /// t_boundary_max and at most [`MAX_SEARCH_STEPS`] search steps when they are given in mm).
    pub fn check(&self) -> Result<()> {
        for p in FIT_PARAMS {
            p.check(self)?;
        }
        if let (Length::Mm(lo), Length::Mm(hi)) = (self.t_boundary_min, self.t_boundary_max) {
            if lo > hi {
                return Err(Error::invalid_input(format!(
                    "t_boundary_min ({lo} mm) exceeds t_boundary_max ({hi} mm)"
                )));
            }
        }
        if let (Length::Mm(ts), Length::Mm(tb)) = (self.t_sampling, self.t_boundary_max) {
            check_search_steps(ts, tb)?;
        }
        Schedule {
            alpha_max: self.alpha_max,
            alpha_min: self.alpha_min,
            kappa_max: self.kappa_max,
            epsilon: 1.0,
            max_iterations: self.max_iterations,
        }
        .validate()
    }

    /// Replace every "auto" by its value for an image of smallest spacing `min_spacing` and a
    /// placed template of mean edge length `mean_edge` and RMS radius `size` (all mm).
    pub fn resolve(&self, min_spacing: f64, mean_edge: f64, size: f64) -> Result<ResolvedConfig> {
        self.check()?;
        let h = positive("the image's smallest voxel spacing", min_spacing)?;
        for (what, v) in [
            ("the placed template's mean edge length", mean_edge),
            ("the placed template's RMS radius", size),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(Error::invalid_input(format!(
                    "{what} must be a finite number of mm, got {v}"
                )));
            }
        }
        let t_sampling = self.t_sampling.or(0.5 * h);
        let t_bmax = self
            .t_boundary_max
            .or((4.0 * mean_edge).max(0.15 * size).max(4.0 * t_sampling));
        let t_bmin = self
            .t_boundary_min
            .or(mean_edge.max(4.0 * t_sampling).min(t_bmax));
        if t_bmin > t_bmax {
            return Err(Error::invalid_input(format!(
                "t_boundary_min ({t_bmin} mm) exceeds t_boundary_max ({t_bmax} mm)"
            )));
        }
        check_search_steps(t_sampling, t_bmax)?;
        let schedule = Schedule {
            alpha_max: self.alpha_max,
            alpha_min: self.alpha_min,
            kappa_max: self.kappa_max,
            epsilon: self.epsilon.or(0.05 * h),
            max_iterations: self.max_iterations,
        };
        schedule.validate()?;
        Ok(ResolvedConfig {
            init: self.init,
            placement_frame: self.placement_frame,
            rotation_margin: self.rotation_margin,
            ambiguity_gap: self.ambiguity_gap,
            affine_refinement: self.affine_refinement,
            schedule,
            beta: self.beta,
            tangential_weight: self.tangential_weight,
            boundary_fit: self.boundary_fit,
            rings: self.rings,
            laplacian_reference: self.laplacian_reference,
            t_sampling,
            t_boundary_max: t_bmax,
            t_boundary_min: t_bmin,
            guard: self.guard,
            solver: self.solver,
            sticky_guard: self.sticky_guard,
            fold_check: self.fold_check,
            fold_repair_rounds: self.fold_repair_rounds,
            crease_relaxation: self.crease_relaxation,
            affine_min_overlap: self.affine_min_overlap,
            qc: self.qc,
            min_spacing: h,
            mean_edge,
            size,
        })
    }
}

/// What to do with a landmark that snaps far from the template, or onto the vertex of another.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum SnapPolicy {
    /// Refuse the fit with an error (exit code 2), before any work (default).
    #[default]
    Refuse,
    /// Fit anyway and raise the `landmark_snap` flag.
    Flag,
}

/// The thresholds of the QC flags: the `[qc]` table of the fit configuration.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct QcThresholds {
    /// Largest fraction of faces flipped against the template, in [0, 1]. Default 0.01.
    pub max_flipped_fraction: f64,
    /// Largest placement rotation, degrees, in [0, 180]. The images of a study share the
    /// scanner's anatomical frame, so a large rotation is more often a wrong axis assignment
    /// than the truth. Default 45.
    pub max_rotation_deg: f64,
    /// Largest number of self-intersecting face pairs (≥ 0). Default 0.
    pub max_self_intersecting_pairs: usize,
    /// Largest symmetric p95 surface distance in units of the smallest voxel spacing, > 0.
    /// Default 2.
    pub max_p95_distance_voxels: f64,
    /// k of the distortion test: a face is distorted when its normalised area ratio is outside
    /// [1/k, k]; > 1. Default 4.
    pub distortion_ratio: f64,
    /// Largest fraction of distorted faces, in [0, 1]. Default 0.05.
    pub max_distorted_fraction: f64,
    /// Least Dice (Eq. 6), in [0, 1]. Default 0.9.
    pub min_dice: f64,
    /// Farthest a landmark given as a point may lie from the vertex it snaps to, in mean edge
    /// lengths of the template, > 0. Default 3.
    pub landmark_max_snap_edges: f64,
    /// "refuse" (default): a far snap or two vertex landmarks on one vertex is an error; "flag": fit
    /// and raise `landmark_snap`.
    pub landmark_snap: SnapPolicy,
}

impl Default for QcThresholds {
    fn default() -> Self {
        QcThresholds {
            max_flipped_fraction: 0.01,
            max_rotation_deg: 45.0,
            max_self_intersecting_pairs: 0,
            max_p95_distance_voxels: 2.0,
            distortion_ratio: 4.0,
            max_distorted_fraction: 0.05,
            min_dice: 0.9,
            landmark_max_snap_edges: 3.0,
            landmark_snap: SnapPolicy::Refuse,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn toml_round_trip_and_partial_documents() {
        let c = FitConfig::default();
        let text = c.to_toml_string();
        assert!(text.contains("epsilon = \"auto\""), "{text}");
        assert!(text.contains("solver = \"auto\""), "{text}");
        assert_eq!(c.solver, SolveStrategy::Auto);
        assert_eq!(FitConfig::from_toml_str(&text).unwrap(), c);
        let c = FitConfig::from_toml_str(
            "alpha_max = 10\nepsilon = 0.02\ninit = { mode = \"com\" }\nguard = \"off\"\n",
        )
        .unwrap();
        assert_eq!(c.alpha_max, 10.0);
        assert_eq!(c.epsilon, Length::Mm(0.02));
        assert_eq!(c.init, InitMode::Com);
        assert_eq!(c.guard, GuardMode::Off);
        assert_eq!(c.beta, 1.0);
        let c = FitConfig::from_toml_str("solver = \"matrix_free\"\n").unwrap();
        assert_eq!(c.solver, SolveStrategy::MatrixFree);
        let c = FitConfig::from_toml_str("solver = \"hybrid\"\n").unwrap();
        assert_eq!(c.solver, SolveStrategy::Hybrid);
        assert!(FitConfig::from_toml_str("solver = \"cholmod\"\n").is_err());
        let mut d = FitConfig {
            t_boundary_max: Length::Mm(3.5),
            laplacian_reference: LaplacianReference::Template,
            init: InitMode::MomentsScale { isotropic: true },
            ..FitConfig::default()
        };
        d.solver = SolveStrategy::PerLevel;
        assert_eq!(FitConfig::from_toml_str(&d.to_toml_string()).unwrap(), d);
    }

    #[test]
    fn unknown_keys_and_bad_values_are_rejected() {
        let e = FitConfig::from_toml_str("alpha = 3\n").unwrap_err();
        assert_eq!(e.kind(), crate::ErrorKind::InvalidInput);
        assert!(e.message().contains("alpha"), "{}", e.message());
        assert!(FitConfig::from_toml_str("alpha_min = 30\n").is_err());
        assert!(FitConfig::from_toml_str("epsilon = \"soon\"\n").is_err());
        assert!(FitConfig::from_toml_str("beta = -1\n").is_err());
    }

    #[test]
    fn auto_values_scale_with_the_data() {
        let c = FitConfig::default();
        let a = c.resolve(0.2, 1.0, 15.0).unwrap();
        let b = c.resolve(0.4, 2.0, 30.0).unwrap();
        assert!((b.t_sampling - 2.0 * a.t_sampling).abs() < 1e-12);
        assert!((b.t_boundary_max - 2.0 * a.t_boundary_max).abs() < 1e-12);
        assert!((b.t_boundary_min - 2.0 * a.t_boundary_min).abs() < 1e-12);
        assert!((b.schedule.epsilon - 2.0 * a.schedule.epsilon).abs() < 1e-12);
        assert_eq!(a.t_boundary(20.0), a.t_boundary_max);
        assert_eq!(a.t_boundary(1.0), a.t_boundary_min);
        assert!(a.t_boundary(10.0) < a.t_boundary_max && a.t_boundary(10.0) > a.t_boundary_min);
    }

    #[test]
    fn the_tangential_weight_rises_linearly_in_alpha_to_one() {
        // α = 20 → 1 over 8 steps: γ₀ at α_max, 1 at α_min, linear in α between.
        let c = FitConfig {
            tangential_weight: 0.2,
            ..FitConfig::default()
        };
        let r = c.resolve(0.2, 1.0, 15.0).unwrap();
        assert_eq!(r.tangential_weight_at(20.0), 0.2);
        assert_eq!(r.tangential_weight_at(1.0), 1.0);
        let mid = r.tangential_weight_at(10.5);
        assert!((mid - 0.6).abs() < 1e-12, "{mid}");
        // The paper's term stays the paper's at every α.
        let p = FitConfig::paper().resolve(0.2, 1.0, 15.0).unwrap();
        for a in [20.0, 10.5, 1.0] {
            assert_eq!(p.tangential_weight_at(a), 1.0);
        }
        // A fixed α keeps γ₀ throughout.
        let f = FitConfig {
            tangential_weight: 0.2,
            alpha_max: 5.0,
            alpha_min: 5.0,
            ..FitConfig::default()
        };
        assert_eq!(
            f.resolve(0.2, 1.0, 15.0).unwrap().tangential_weight_at(5.0),
            0.2
        );
        // Outside [0, 1] (negative, NaN, above 1, huge) the key is refused by name.
        for bad in [-0.1, f64::NAN, 1.5, 1e300, f64::INFINITY] {
            let e = FitConfig {
                tangential_weight: bad,
                ..FitConfig::default()
            }
            .check()
            .unwrap_err();
            assert!(
                e.message().contains("tangential_weight"),
                "{bad}: {}",
                e.message()
            );
        }
        for good in [0.0, 1.0] {
            FitConfig {
                tangential_weight: good,
                ..FitConfig::default()
            }
            .check()
            .unwrap();
        }
    }

    #[test]
    fn crease_relaxation_takes_0_to_8_rings_and_refuses_the_rest() {
        // Two rings by default, off in the paper's method; 0 and 8 are in range and
        // round-trip through the TOML.
        assert_eq!(FitConfig::default().crease_relaxation, 2);
        assert_eq!(FitConfig::paper().crease_relaxation, 0);
        for ok in [0usize, 2, 8] {
            let c = FitConfig::from_toml_str(&format!("crease_relaxation = {ok}\n")).unwrap();
            assert_eq!(c.crease_relaxation, ok);
            let back = FitConfig::from_toml_str(&c.to_toml_string()).unwrap();
            assert_eq!(back.crease_relaxation, ok);
            assert_eq!(c.resolve(0.3, 1.0, 10.0).unwrap().crease_relaxation, ok);
        }
        // Negative, fractional, NaN, infinite, huge and non-numbers are refused by name.
        for bad in [
            "9",
            "-1",
            "1.5",
            "nan",
            "inf",
            "1e300",
            "18446744073709551615",
            "\"two\"",
            "true",
        ] {
            let e = FitConfig::from_toml_str(&format!("crease_relaxation = {bad}\n"))
                .and_then(|c| c.check().map(|()| c))
                .unwrap_err();
            assert!(
                e.message().contains("crease_relaxation"),
                "{bad}: {}",
                e.message()
            );
        }
    }

    #[test]
    fn boundary_fit_reads_its_two_words_and_refuses_others() {
        // The surface fit is the default, the paper's per-vertex target the paper method's.
        assert_eq!(FitConfig::default().boundary_fit, BoundaryFit::Surface);
        assert_eq!(FitConfig::paper().boundary_fit, BoundaryFit::Vertices);
        for (word, fit) in [
            ("surface", BoundaryFit::Surface),
            ("vertices", BoundaryFit::Vertices),
        ] {
            let c = FitConfig::from_toml_str(&format!("boundary_fit = \"{word}\"\n")).unwrap();
            assert_eq!(c.boundary_fit, fit);
            let back = FitConfig::from_toml_str(&c.to_toml_string()).unwrap();
            assert_eq!(back.boundary_fit, fit);
            assert_eq!(c.resolve(0.3, 1.0, 10.0).unwrap().boundary_fit, fit);
        }
        for bad in ["\"faces\"", "\"Surface\"", "1", "true"] {
            let e = FitConfig::from_toml_str(&format!("boundary_fit = {bad}\n")).unwrap_err();
            assert!(
                e.message().contains("boundary_fit"),
                "{bad}: {}",
                e.message()
            );
        }
    }

    #[test]
    fn method_paper_sets_the_papers_keys_and_given_keys_override_it() {
        // The default method is lapshape's; its keys differ from the paper's in all five.
        let d = FitConfig::default();
        let p = FitConfig::paper();
        assert_eq!(d.method, Method::Lapshape);
        assert_eq!(p.method, Method::Paper);
        assert_eq!(
            (p.affine_refinement, p.laplacian_reference, p.boundary_fit),
            (0, LaplacianReference::Template, BoundaryFit::Vertices)
        );
        assert_eq!((p.tangential_weight, p.crease_relaxation), (1.0, 0));
        assert_eq!(
            (d.affine_refinement, d.laplacian_reference, d.boundary_fit),
            (10, LaplacianReference::Affine, BoundaryFit::Surface)
        );
        assert_eq!((d.tangential_weight, d.crease_relaxation), (0.0, 2));
        // Every other key is the same in both.
        let strip = |c: &FitConfig| {
            let mut t = toml::Table::try_from(c).unwrap();
            for k in Method::KEYS.iter().chain(&["method"]) {
                t.remove(*k);
            }
            t
        };
        assert_eq!(strip(&d), strip(&p));
        // One value selects the paper's method.
        assert_eq!(FitConfig::from_toml_str("method = \"paper\"\n").unwrap(), p);
        assert_eq!(
            FitConfig::from_toml_str("method = \"lapshape\"\n").unwrap(),
            d
        );
        // A key given alongside overrides the method's value, in either order.
        for text in [
            "method = \"paper\"\naffine_refinement = 10\n",
            "affine_refinement = 10\nmethod = \"paper\"\n",
        ] {
            let c = FitConfig::from_toml_str(text).unwrap();
            assert_eq!(c.affine_refinement, 10);
            assert_eq!(c.laplacian_reference, LaplacianReference::Template);
            assert_eq!(c.tangential_weight, 1.0);
        }
        // The printed configuration reads back to the same value.
        for c in [&d, &p] {
            assert_eq!(&FitConfig::from_toml_str(&c.to_toml_string()).unwrap(), c);
            assert_eq!(
                &FitConfig::from_toml_str(&c.to_documented_toml()).unwrap(),
                c
            );
        }
        // Other words are refused by name.
        for bad in ["\"kim_park\"", "\"Paper\"", "1", "true"] {
            let e = FitConfig::from_toml_str(&format!("method = {bad}\n")).unwrap_err();
            assert!(e.message().contains("method"), "{bad}: {}", e.message());
        }
    }
}
