//! Label selection, label statistics and the physical moments of a mask.
//!
//! The moments ([`mask_moments`]) feed the placement by moments of section II.A: the mask is
//! treated as a solid made of voxels, each a uniform parallelepiped spanned by the affine's
//! columns, so its centroid and covariance are those of the solid organ in world mm.

use std::collections::BTreeMap;
use std::fmt;
use std::path::Path;
use std::str::FromStr;

use glam::{DMat3, DVec3};

use crate::error::{Error, Result};
use crate::image::Volume;

/// Which voxels of a label image form the organ.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum LabelSelector {
    /// The non-zero voxels of a binary mask: like [`LabelSelector::NonZero`], but an image with
    /// more than one non-zero value (a multi-label image, a probability map) is refused
    /// ([`ValueTally::require_binary`]) instead of having its labels fused. The CLI's default.
    Binary,
    /// Every voxel whose value is non-zero (and not NaN): fuses all labels.
    NonZero,
    /// Voxels equal to this label value (compared at `f32` precision).
    Label(f64),
    /// Voxels with value ≥ the threshold (probability maps).
    Threshold(f64),
}

impl LabelSelector {
    /// Whether a voxel value is selected.
    #[inline]
    pub fn matches(&self, v: f32) -> bool {
        match *self {
            LabelSelector::NonZero | LabelSelector::Binary => v != 0.0 && !v.is_nan(),
            LabelSelector::Label(l) => v == l as f32,
            LabelSelector::Threshold(t) => (v as f64) >= t,
        }
    }
}

impl fmt::Display for LabelSelector {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            LabelSelector::Binary => f.write_str("binary"),
            LabelSelector::NonZero => f.write_str("nonzero"),
            LabelSelector::Label(l) => write!(f, "label {l}"),
            LabelSelector::Threshold(t) => write!(f, "threshold >= {t}"),
        }
    }
}

impl LabelSelector {
    /// The selector as `--label` takes it back (`binary`, `nonzero`, `16`, `>=0.5`): the value
    /// a table column holds (a batch summary's `label`), without the words of [`fmt::Display`].
    pub fn as_arg(&self) -> String {
        match self {
            LabelSelector::Binary => "binary".into(),
            LabelSelector::NonZero => "nonzero".into(),
            LabelSelector::Label(l) => l.to_string(),
            LabelSelector::Threshold(t) => format!(">={t}"),
        }
    }
}

impl FromStr for LabelSelector {
    type Err = Error;

    /// Parses `binary`, `nonzero` (or `any`, `all`), a label number such as `16`, `label:16` or
    /// `label=16`, and a threshold `>=0.5`, `threshold:0.5` or `threshold=0.5`.
    fn from_str(s: &str) -> Result<Self> {
        let t = s.trim();
        let lower = t.to_ascii_lowercase();
        let num = |v: &str| -> Result<f64> {
            let x: f64 = v.trim().parse().map_err(|_| {
                Error::invalid_input(format!(
                    "label selector '{s}': '{v}' is not a number; use 'nonzero', a label such as '16', or a threshold such as '>=0.5'"
                ))
            })?;
            if !x.is_finite() {
                return Err(Error::invalid_input(format!(
                    "label selector '{s}': the value must be finite"
                )));
            }
            Ok(x)
        };
        if lower == "binary" {
            return Ok(LabelSelector::Binary);
        }
        if matches!(lower.as_str(), "nonzero" | "non-zero" | "any" | "all") {
            return Ok(LabelSelector::NonZero);
        }
        if let Some(v) = lower.strip_prefix(">=") {
            return Ok(LabelSelector::Threshold(num(v)?));
        }
        for p in ["threshold:", "threshold=", "thr:", "thr="] {
            if let Some(v) = lower.strip_prefix(p) {
                return Ok(LabelSelector::Threshold(num(v)?));
            }
        }
        for p in ["label:", "label=", "label "] {
            if let Some(v) = lower.strip_prefix(p) {
                return Ok(LabelSelector::Label(num(v)?));
            }
        }
        Ok(LabelSelector::Label(num(t)?))
    }
}

/// The 0/1 mask of the voxels of `vol` that `sel` picks (same grid and affine). For
/// [`LabelSelector::Binary`] see [`select_checked`].
pub fn select(vol: &Volume<f32>, sel: &LabelSelector) -> Volume<u8> {
    vol.map(|&v| sel.matches(v) as u8)
}

/// [`select`], refusing an image with several non-zero values for [`LabelSelector::Binary`]
/// (InvalidInput, with the list of its values and voxel counts).
pub fn select_checked(vol: &Volume<f32>, sel: &LabelSelector) -> Result<Volume<u8>> {
    if *sel == LabelSelector::Binary {
        let mut t = ValueTally::default();
        vol.data().iter().for_each(|&v| t.add(v));
        t.require_binary()?;
    }
    Ok(select(vol, sel))
}

/// Refuse a mask in which `sel` picked no voxel of `image` ([`empty_selection`]).
pub fn require_selected(mask: &Volume<u8>, sel: &LabelSelector, image: &Path) -> Result<()> {
    if mask.data().iter().any(|&v| v != 0) {
        Ok(())
    } else {
        Err(empty_selection(sel, Some(image)))
    }
}

/// The error for a selection that picks no voxel: [`ErrorKind::InvalidImage`] about `image`,
/// naming the selection as `--label` takes it and how to list the labels present. The one
/// message for an empty selection, whichever command (fit, eval, template, batch) read the
/// image.
///
/// [`ErrorKind::InvalidImage`]: crate::ErrorKind::InvalidImage
pub fn empty_selection(sel: &LabelSelector, image: Option<&Path>) -> Error {
    let e = Error::invalid_image(format!(
        "the label selection `{}` selects no voxel of this image; list the labels present with \
         `lapshape info {}`",
        sel.as_arg(),
        image.map_or_else(|| "IMAGE".to_string(), |p| p.display().to_string())
    ));
    match image {
        Some(p) => e.with_path(p),
        None => e,
    }
}

/// Most distinct non-zero values [`ValueTally`] keeps counts of.
const TALLY_MAX: usize = 64;

/// Counts of the distinct non-zero values of an image (up to 64 of them), to tell a binary
/// mask from a multi-label image while it is read.
#[derive(Debug, Clone, Default)]
pub struct ValueTally {
    /// (value, voxels), in order of first appearance.
    values: Vec<(f32, usize)>,
    /// Whether more distinct values were seen than are kept.
    more: bool,
}

impl ValueTally {
    /// Count one voxel value (zero and NaN are background and not counted).
    #[inline]
    pub fn add(&mut self, v: f32) {
        if v == 0.0 || v.is_nan() {
            return;
        }
        if let Some(e) = self.values.first_mut() {
            if e.0 == v {
                e.1 += 1;
                return;
            }
        }
        if let Some(e) = self.values.iter_mut().find(|e| e.0 == v) {
            e.1 += 1;
        } else if self.values.len() < TALLY_MAX {
            self.values.push((v, 1));
        } else {
            self.more = true;
        }
    }

    /// Ok for an image with at most one non-zero value; else an InvalidInput error listing the
    /// values with their voxel counts and saying to pass `--label N` (or `--label nonzero` to
    /// fuse them on purpose, `--label '>=T'` for a probability map).
    pub fn require_binary(&self) -> Result<()> {
        if self.values.len() <= 1 {
            return Ok(());
        }
        let mut v = self.values.clone();
        v.sort_by(|a, b| a.0.total_cmp(&b.0));
        let continuous = v.iter().any(|(x, _)| x.fract() != 0.0) || self.more;
        let list: Vec<String> = v.iter().map(|(x, n)| format!("{x} ({n} voxels)")).collect();
        Err(Error::invalid_input(format!(
            "the image holds {}{} distinct non-zero values: {}{}; choose the object with \
             --label N (a manifest's `label` column in a batch){}, or pass --label nonzero to \
             fuse all of them on purpose",
            if self.more { "more than " } else { "" },
            v.len(),
            list.join(", "),
            if self.more { ", …" } else { "" },
            if continuous {
                " or a threshold such as --label '>=0.5' for a probability map"
            } else {
                ""
            }
        )))
    }
}

/// Count and physical volume of one label.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LabelStat {
    /// The label value.
    pub value: f64,
    /// Number of voxels with that value.
    pub voxels: usize,
    /// Their volume in mm³.
    pub volume_mm3: f64,
}

/// What [`label_stats`] found in an image.
#[derive(Debug, Clone, PartialEq)]
pub struct LabelStats {
    /// Non-zero labels sorted by value (empty for a continuous image).
    pub labels: Vec<LabelStat>,
    /// Whether the image holds non-integer (or non-finite) values, i.e. is not a label map.
    pub continuous: bool,
    /// Number of non-zero voxels.
    pub nonzero_voxels: usize,
    /// Their volume in mm³.
    pub nonzero_volume_mm3: f64,
}

/// Per-label voxel counts of an integer-valued label image; for a continuous image only the
/// count of non-zero voxels is reported and `continuous` is set.
pub fn label_stats(vol: &Volume<f32>) -> LabelStats {
    let vv = vol.voxel_volume();
    let continuous = vol
        .data()
        .iter()
        .any(|v| !v.is_finite() || v.fract() != 0.0);
    let nonzero_voxels = vol
        .data()
        .iter()
        .filter(|v| **v != 0.0 && !v.is_nan())
        .count();
    let mut labels = Vec::new();
    if !continuous {
        let mut counts: BTreeMap<i64, usize> = BTreeMap::new();
        for &v in vol.data() {
            if v != 0.0 {
                *counts.entry(v as i64).or_insert(0) += 1;
            }
        }
        labels = counts
            .into_iter()
            .map(|(value, voxels)| LabelStat {
                value: value as f64,
                voxels,
                volume_mm3: voxels as f64 * vv,
            })
            .collect();
    }
    LabelStats {
        labels,
        continuous,
        nonzero_voxels,
        nonzero_volume_mm3: nonzero_voxels as f64 * vv,
    }
}

/// Physical moments of a mask treated as a solid of uniform voxels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MaskMoments {
    /// Number of mask voxels.
    pub voxels: usize,
    /// Volume in mm³.
    pub volume_mm3: f64,
    /// Centroid in world RAS mm.
    pub centroid: DVec3,
    /// Covariance of the solid in world mm²: that of the voxel centres plus L·Lᵀ/12, the
    /// covariance of one uniform voxel parallelepiped (L = the affine's linear part).
    pub covariance: DMat3,
}

/// The moments of the non-zero voxels of `mask`, or `None` if it is empty.
pub fn mask_moments(mask: &Volume<u8>) -> Option<MaskMoments> {
    // Pass 1: mean voxel index.
    let mut count = 0usize;
    let mut sum = DVec3::ZERO;
    for (idx, &m) in mask.data().iter().enumerate() {
        if m != 0 {
            sum += mask.ijk_of(idx);
            count += 1;
        }
    }
    if count == 0 {
        return None;
    }
    let mean = sum / count as f64;
    // Pass 2: centred second moments of the indices.
    let mut c = [[0.0f64; 3]; 3];
    for (idx, &m) in mask.data().iter().enumerate() {
        if m != 0 {
            let d = (mask.ijk_of(idx) - mean).to_array();
            for a in 0..3 {
                for b in a..3 {
                    c[a][b] += d[a] * d[b];
                }
            }
        }
    }
    let n = count as f64;
    let cov_ijk = DMat3::from_cols(
        DVec3::new(c[0][0], c[0][1], c[0][2]) / n,
        DVec3::new(c[0][1], c[1][1], c[1][2]) / n,
        DVec3::new(c[0][2], c[1][2], c[2][2]) / n,
    );
    let l = mask.linear();
    let covariance = l * cov_ijk * l.transpose() + l * l.transpose() * (1.0 / 12.0);
    Some(MaskMoments {
        voxels: count,
        volume_mm3: n * mask.voxel_volume(),
        centroid: mask.voxel_to_world(mean),
        covariance,
    })
}

/// [`mask_moments`] of a mask made with `sel`, with an [`crate::ErrorKind::InvalidImage`] error
/// naming the selector when the mask is empty.
pub fn selected_moments(mask: &Volume<u8>, sel: &LabelSelector) -> Result<MaskMoments> {
    mask_moments(mask).ok_or_else(|| empty_selection(sel, None))
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::{DMat4, DVec4};

    #[test]
    fn selector_parsing() {
        assert_eq!(
            "nonzero".parse::<LabelSelector>().unwrap(),
            LabelSelector::NonZero
        );
        assert_eq!(
            "16".parse::<LabelSelector>().unwrap(),
            LabelSelector::Label(16.0)
        );
        assert_eq!(
            "label:3".parse::<LabelSelector>().unwrap(),
            LabelSelector::Label(3.0)
        );
        assert_eq!(
            ">=0.5".parse::<LabelSelector>().unwrap(),
            LabelSelector::Threshold(0.5)
        );
        assert_eq!(
            "binary".parse::<LabelSelector>().unwrap(),
            LabelSelector::Binary
        );
        assert!("abc".parse::<LabelSelector>().is_err());
        assert!(">=nan".parse::<LabelSelector>().is_err());
    }

    #[test]
    fn box_moments_match_the_solid_box() {
        // A 4×2×3 block of voxels with spacing (2, 1, 3): a solid box 8×2×9 mm.
        let aff = DMat4::from_cols(
            DVec4::new(2.0, 0.0, 0.0, 0.0),
            DVec4::new(0.0, 1.0, 0.0, 0.0),
            DVec4::new(0.0, 0.0, 3.0, 0.0),
            DVec4::new(5.0, 6.0, 7.0, 1.0),
        );
        let dims = [6, 4, 5];
        let mut data = vec![0u8; 120];
        for k in 1..4 {
            for j in 1..3 {
                for i in 1..5 {
                    data[i + 6 * (j + 4 * k)] = 1;
                }
            }
        }
        let m = mask_moments(&Volume::new(dims, data, aff).unwrap()).unwrap();
        assert_eq!(m.voxels, 24);
        assert!((m.volume_mm3 - 8.0 * 2.0 * 9.0).abs() < 1e-9);
        let centre = DVec3::new(5.0 + 2.0 * 2.5, 6.0 + 1.5, 7.0 + 3.0 * 2.0);
        assert!((m.centroid - centre).length() < 1e-12);
        // Uniform box of side a has variance a²/12.
        let want = DVec3::new(64.0, 4.0, 81.0) / 12.0;
        let got = DVec3::new(
            m.covariance.x_axis.x,
            m.covariance.y_axis.y,
            m.covariance.z_axis.z,
        );
        assert!((got - want).length() < 1e-12, "{got} vs {want}");
        assert!(m.covariance.x_axis.y.abs() < 1e-12);
        let empty = Volume::new([2, 2, 2], vec![0u8; 8], DMat4::IDENTITY).unwrap();
        let e = selected_moments(&empty, &LabelSelector::Label(7.0)).unwrap_err();
        assert_eq!(e.kind(), crate::ErrorKind::InvalidImage);
        assert_eq!(
            e.message(),
            "the label selection `7` selects no voxel of this image; list the labels present \
             with `lapshape info IMAGE`"
        );
        let img = Path::new("a/seg.nii.gz");
        let e = require_selected(&empty, &LabelSelector::Threshold(0.5), img).unwrap_err();
        assert_eq!(e.kind(), crate::ErrorKind::InvalidImage);
        assert_eq!(e.path(), Some(img));
        assert_eq!(
            e.message(),
            "the label selection `>=0.5` selects no voxel of this image; list the labels present \
             with `lapshape info a/seg.nii.gz`"
        );
        let full = Volume::new([1, 1, 1], vec![1u8], DMat4::IDENTITY).unwrap();
        require_selected(&full, &LabelSelector::Binary, img).unwrap();
    }

    #[test]
    fn stats_distinguish_labels_and_continuous() {
        let v = Volume::new([4, 1, 1], vec![0.0, 2.0, 2.0, 1.0], DMat4::IDENTITY).unwrap();
        let s = label_stats(&v);
        assert!(!s.continuous);
        assert_eq!(s.labels.len(), 2);
        assert_eq!((s.labels[0].value, s.labels[0].voxels), (1.0, 1));
        assert_eq!((s.labels[1].value, s.labels[1].voxels), (2.0, 2));
        let v = Volume::new([3, 1, 1], vec![0.0, 0.25, 1.0], DMat4::IDENTITY).unwrap();
        let s = label_stats(&v);
        assert!(s.continuous && s.labels.is_empty());
        assert_eq!(s.nonzero_voxels, 2);
    }

    #[test]
    fn as_arg_parses_back_to_the_same_selector() {
        for sel in [
            LabelSelector::Binary,
            LabelSelector::NonZero,
            LabelSelector::Label(16.0),
            LabelSelector::Threshold(0.5),
        ] {
            assert_eq!(sel.as_arg().parse::<LabelSelector>().unwrap(), sel, "{sel}");
        }
        assert_eq!(LabelSelector::Label(23.0).as_arg(), "23");
    }
}
