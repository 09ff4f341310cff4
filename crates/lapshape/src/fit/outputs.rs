//! What a fit writes, shared by `lapshape fit` and the batch runner so that both produce the
//! same bytes: the point data of the fitted mesh and the report JSON (written with
//! [`crate::io::write_json`]).

use std::path::Path;

use serde_json::json;

use crate::error::{Error, ErrorKind, Result};
use crate::fit::{ConstraintState, FitResult};
use crate::image::label::LabelSelector;
use crate::io::mesh::PointData;

/// The point data written with a fitted mesh: `displacement` (vector from the placed template
/// to the fitted vertex, mm), `displacement_mm` (its length) and `constraint_state` of the last
/// iteration (0 constrained, 1 dropped by the guard, 2 no boundary, 3 dropped by the fold
/// check).
pub fn point_data(result: &FitResult) -> PointData {
    let disp: Vec<_> = result
        .fitted
        .positions()
        .iter()
        .zip(result.placed.positions())
        .map(|(f, p)| *f - *p)
        .collect();
    let mag = disp.iter().map(|d| d.length()).collect();
    let state = result
        .constraints
        .iter()
        .map(|c| match c {
            ConstraintState::Constrained => 0.0,
            ConstraintState::DroppedByGuard => 1.0,
            ConstraintState::NoBoundary => 2.0,
            ConstraintState::DroppedByFoldCheck => 3.0,
        })
        .collect();
    PointData::default()
        .with_vectors("displacement", disp)
        .with_scalars("displacement_mm", mag)
        .with_scalars("constraint_state", state)
}

/// The report JSON: the serialised [`crate::fit::FitReport`] with an `inputs` object (template,
/// image, label, lapshape version).
pub fn report_json(
    result: &FitResult,
    template: &Path,
    image: &Path,
    label: &LabelSelector,
) -> Result<serde_json::Value> {
    let mut v = serde_json::to_value(&result.report)
        .map_err(|e| Error::new(ErrorKind::Io, format!("cannot serialise the report: {e}")))?;
    if let Some(obj) = v.as_object_mut() {
        obj.insert(
            "inputs".into(),
            json!({
                "template": template.display().to_string(),
                "image": image.display().to_string(),
                "label": label.to_string(),
                "lapshape_version": env!("CARGO_PKG_VERSION"),
            }),
        );
    }
    Ok(v)
}
