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

use crate::align::InitMode;
use crate::error::{Error, Result};
use crate::fit::flags::QcThresholds;
use crate::fit::solver::SolveStrategy;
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
    /// L·V of the placed template throughout: the template's local shape is the prior
    /// (default; measured better correspondence, see docs/fit.md).
    #[default]
    Template,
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

/// All parameters of a fit. Every field has a default; in TOML, omit what you do not change.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FitConfig {
    /// Initial placement (II.A): `{ mode = "moments" }`, `{ mode = "moments_scale", isotropic =
    /// false }` (default), `{ mode = "com" }` or `{ mode = "none" }`.
    pub init: InitMode,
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
    /// Neighbourhood of the uniform Laplacian (Eq. 1): 1 = 1-ring (default), N = N-ring.
    pub rings: usize,
    /// Reference differential coordinates of Eq. (2): "template" (default) or "current".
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
    /// bytes per voxel of the image, else "matrix_free", so the fit stays within 4 bytes per
    /// voxel plus the mesh; the report's config names the one used), "low_rank" (refactor when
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
            init: InitMode::default(),
            affine_refinement: 10,
            alpha_max: 20.0,
            alpha_min: 1.0,
            kappa_max: 8,
            epsilon: Length::Auto,
            max_iterations: 600,
            beta: 1.0,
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
    /// Affine refinement steps after the placement (at most).
    pub affine_refinement: usize,
    /// The α schedule (Eq. 4–5) with ε in mm.
    pub schedule: Schedule,
    /// β of Eq. (2).
    pub beta: f64,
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

impl ResolvedConfig {
    /// t_boundary at rigidity `alpha`: linear in α between t_boundary_min and t_boundary_max.
    pub fn t_boundary(&self, alpha: f64) -> f64 {
        let p = self.schedule.progress(alpha);
        if self.schedule.is_fixed() {
            return self.t_boundary_max;
        }
        self.t_boundary_max + (self.t_boundary_min - self.t_boundary_max) * p
    }
}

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
    /// Parse a TOML document (all keys optional, unknown keys rejected).
    pub fn from_toml_str(text: &str) -> Result<FitConfig> {
        let c: FitConfig = toml::from_str(text)
            .map_err(|e| Error::invalid_input(format!("invalid fit configuration: {e}")))?;
        c.check()?;
        Ok(c)
    }

    /// The configuration as a TOML document (`lapshape fit --print-config`); parses back to the
    /// same value with [`FitConfig::from_toml_str`].
    pub fn to_toml_string(&self) -> String {
        toml::to_string(self).expect("a FitConfig always serialises to TOML")
    }

    /// Check the values that do not depend on the data.
    pub fn check(&self) -> Result<()> {
        self.qc.check()?;
        if !(self.beta > 0.0 && self.beta <= 1.0) {
            return Err(Error::invalid_input(format!(
                "beta must be in (0, 1] (the fraction of the way to the boundary), got {}",
                self.beta
            )));
        }
        if self.rings == 0 {
            return Err(Error::invalid_input("rings must be at least 1"));
        }
        if !(0.0..=1.0).contains(&self.affine_min_overlap) {
            return Err(Error::invalid_input(format!(
                "affine_min_overlap must be a number in [0, 1], got {}",
                self.affine_min_overlap
            )));
        }
        if self.fold_repair_rounds == 0 {
            return Err(Error::invalid_input(
                "fold_repair_rounds must be at least 1",
            ));
        }
        for (n, l) in [
            ("epsilon", self.epsilon),
            ("t_sampling", self.t_sampling),
            ("t_boundary_max", self.t_boundary_max),
            ("t_boundary_min", self.t_boundary_min),
        ] {
            if let Length::Mm(v) = l {
                positive(n, v)?;
            }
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
            affine_refinement: self.affine_refinement,
            schedule,
            beta: self.beta,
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
            affine_min_overlap: self.affine_min_overlap,
            qc: self.qc,
            min_spacing: h,
            mean_edge,
            size,
        })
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
}
