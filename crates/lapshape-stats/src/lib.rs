//! lapshape-stats: shape statistics on meshes in point correspondence (every subject's mesh in
//! the template's vertex order, as `lapshape batch` writes them).
//!
//! The study pipeline, one module per step:
//! - [`cohort`]: the meshes and the per-subject variables of a study, read and checked.
//! - [`gpa`]: generalized Procrustes analysis (rigid or similarity), centroid sizes.
//! - [`pca`]: the statistical shape model (modes, variances, scores) and
//!   [`model_measures`]: compactness, generalization and specificity.
//! - [`design`]: the model formula, the design matrix and the contrasts.
//! - [`glm`]: the per-vertex general linear model and its statistics (t, F, Hotelling T²).
//! - [`permutation`]: the permutation and sign-flip sets (random, seeded; or exact enumeration).
//! - [`surface`]: vertex adjacency and areas of the mean shape; [`tfce`] and [`cluster`] on them.
//! - [`fdr`]: Benjamini–Hochberg q-values; [`linalg`]: Gram–Schmidt bases.
//! - [`inference`]: permutation inference (Freedman–Lane, max-statistic family-wise error).
//! - [`responses`]: the normal and 3-D displacements from the mean shape.
//! - [`synthetic`]: cohorts with known truth (smooth random fields, a generated phantom study).
//! - [`run`]: `lapshape stats` end to end, writing tables, meshes and figures.
//! - [`figures`]: the scree plot, model measures, mode shapes and statistic maps (PNG, SVG).

pub mod cluster;
pub mod cohort;
pub mod design;
pub mod fdr;
pub mod figures;
pub mod glm;
pub mod gpa;
pub mod inference;
pub mod linalg;
pub mod model_measures;
pub mod pca;
pub mod permutation;
pub mod responses;
pub mod run;
pub mod surface;
pub mod synthetic;
pub mod tfce;
