//! Value → colour maps for surface figures.
//!
//! Two maps, each a list of sRGB anchor colours at equal steps, interpolated linearly in sRGB:
//!
//! - [`ColorMap::BlueWhiteRed`]: a diverging map for signed values (t statistics, effects,
//!   displacements), ColorBrewer's 11-class RdBu reversed (Harrower & Brewer 2003): dark blue at
//!   the low end, near-white (#f7f7f7) in the middle, dark red at the high end. Its lightness rises
//!   monotonically to the middle and falls after it, so equal |values| of either sign look equally
//!   strong. Used with a range symmetric around 0 ([`ColorScale::diverging`]), white is 0.
//! - [`ColorMap::Viridis`]: a sequential, perceptually uniform map with monotonically increasing
//!   lightness (van der Walt & Smith 2015, matplotlib's default), for magnitudes and −log10 p;
//!   anchors are its 11 colours at t = 0, 0.1, …, 1.
//!
//! A [`ColorScale`] maps a value v with a range [min, max] to t = (v − min)/(max − min), clamped
//! to [0, 1]; missing values (NaN, ±∞) get the scale's `nan` colour, and values with
//! |v| below an optional threshold get the `below` colour (grey), so only supra-threshold values
//! are coloured.

use lapshape::error::{Error, Result};

/// An 8-bit sRGB colour.
pub type Rgb = [u8; 3];

/// ColorBrewer RdBu (11 classes), reversed: blue (low) → near-white → red (high).
const BLUE_WHITE_RED: [Rgb; 11] = [
    [5, 48, 97],
    [33, 102, 172],
    [67, 147, 195],
    [146, 197, 222],
    [209, 229, 240],
    [247, 247, 247],
    [253, 219, 199],
    [244, 165, 130],
    [214, 96, 77],
    [178, 24, 43],
    [103, 0, 31],
];

/// viridis at t = 0, 0.1, …, 1.
const VIRIDIS: [Rgb; 11] = [
    [68, 1, 84],
    [72, 37, 118],
    [65, 68, 135],
    [53, 96, 141],
    [42, 120, 142],
    [33, 144, 140],
    [34, 168, 132],
    [67, 191, 113],
    [122, 209, 81],
    [187, 223, 39],
    [253, 231, 37],
];

/// Colour of missing values (NaN): a dark grey, distinct from every map colour and from
/// [`BELOW_THRESHOLD`].
pub const NAN_COLOUR: Rgb = [90, 90, 90];
/// Colour of values below the threshold: a light grey.
pub const BELOW_THRESHOLD: Rgb = [200, 200, 200];

/// A colour map on t ∈ [0, 1].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ColorMap {
    /// Diverging blue–white–red (ColorBrewer RdBu reversed); white at t = 0.5.
    BlueWhiteRed,
    /// Sequential viridis, dark purple (t = 0) to yellow (t = 1).
    Viridis,
}

impl ColorMap {
    fn anchors(self) -> &'static [Rgb] {
        match self {
            ColorMap::BlueWhiteRed => &BLUE_WHITE_RED,
            ColorMap::Viridis => &VIRIDIS,
        }
    }

    /// The colour at t (clamped to [0, 1]; NaN gives the middle), linear in sRGB between the
    /// anchors.
    pub fn at(self, t: f64) -> Rgb {
        let a = self.anchors();
        let t = if t.is_nan() { 0.5 } else { t.clamp(0.0, 1.0) };
        let s = t * (a.len() - 1) as f64;
        let i = (s.floor() as usize).min(a.len() - 2);
        let f = s - i as f64;
        let mut out = [0u8; 3];
        for (c, o) in out.iter_mut().enumerate() {
            let v = a[i][c] as f64 * (1.0 - f) + a[i + 1][c] as f64 * f;
            *o = v.round().clamp(0.0, 255.0) as u8;
        }
        out
    }
}

/// A map from values to colours: a [`ColorMap`] over [min, max], a colour for missing values
/// and an optional threshold below which (in absolute value) values are greyed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ColorScale {
    /// The colour map.
    pub map: ColorMap,
    /// Value at t = 0.
    pub min: f64,
    /// Value at t = 1.
    pub max: f64,
    /// Colour of NaN and infinite values.
    pub nan: Rgb,
    /// Values with |v| < threshold get `below_colour` (none when `None`).
    pub threshold: Option<f64>,
    /// Colour of the values below the threshold.
    pub below_colour: Rgb,
}

impl ColorScale {
    /// A scale over [min, max]; both finite and min ≤ max (min = max maps every value to the
    /// middle of the map).
    pub fn new(map: ColorMap, min: f64, max: f64) -> Result<Self> {
        if !(min.is_finite() && max.is_finite() && min <= max) {
            return Err(Error::invalid_input(format!(
                "a colour scale needs a finite range min ≤ max, got [{min}, {max}]"
            )));
        }
        Ok(ColorScale {
            map,
            min,
            max,
            nan: NAN_COLOUR,
            threshold: None,
            below_colour: BELOW_THRESHOLD,
        })
    }

    /// The diverging blue–white–red map over [−m, m], m = |abs_max| (0 when not finite): 0 is
    /// white.
    pub fn diverging(abs_max: f64) -> Self {
        let m = if abs_max.is_finite() {
            abs_max.abs()
        } else {
            0.0
        };
        ColorScale {
            map: ColorMap::BlueWhiteRed,
            min: -m,
            max: m,
            nan: NAN_COLOUR,
            threshold: None,
            below_colour: BELOW_THRESHOLD,
        }
    }

    /// The scale a figure of `values` uses: `symmetric` gives the diverging map over
    /// [−max|v|, max|v|]; otherwise viridis over [min(0, min v), max(0, max v)] (the range holds
    /// 0, so magnitudes and −log10 p start at 0). Non-finite values are ignored; with no finite
    /// value the range is [0, 0] (diverging) or [0, 1].
    pub fn for_values(values: &[f64], symmetric: bool) -> Self {
        let finite = values.iter().copied().filter(|v| v.is_finite());
        if symmetric {
            return ColorScale::diverging(finite.fold(0.0, |m, v| m.max(v.abs())));
        }
        let (lo, hi) = finite.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
            (lo.min(v), hi.max(v))
        });
        let (lo, hi) = if lo.is_finite() {
            (lo.min(0.0), hi.max(0.0))
        } else {
            (0.0, 1.0)
        };
        ColorScale {
            map: ColorMap::Viridis,
            min: lo,
            max: hi,
            nan: NAN_COLOUR,
            threshold: None,
            below_colour: BELOW_THRESHOLD,
        }
    }

    /// The same scale with values |v| < |threshold| greyed (no threshold when it is not finite).
    pub fn with_threshold(mut self, threshold: f64) -> Self {
        self.threshold = threshold.is_finite().then_some(threshold.abs());
        self
    }

    /// t ∈ [0, 1] of a finite value: (v − min)/(max − min), clamped; 0.5 when min = max.
    pub fn position(&self, v: f64) -> f64 {
        if self.max > self.min {
            ((v - self.min) / (self.max - self.min)).clamp(0.0, 1.0)
        } else {
            0.5
        }
    }

    /// The colour of one value.
    pub fn colour(&self, v: f64) -> Rgb {
        if !v.is_finite() {
            return self.nan;
        }
        if let Some(t) = self.threshold {
            if v.abs() < t {
                return self.below_colour;
            }
        }
        self.map.at(self.position(v))
    }

    /// The colour of every value, in order.
    pub fn colours(&self, values: &[f64]) -> Vec<Rgb> {
        values.iter().map(|&v| self.colour(v)).collect()
    }
}

/// CIE L* (D65) of an sRGB colour: the sRGB transfer function inverted, the relative luminance
/// Y = 0.2126 R + 0.7152 G + 0.0722 B, and L* = 116 f(Y) − 16 (CIE 1976).
pub fn lightness(c: Rgb) -> f64 {
    let lin = |u: u8| {
        let s = u as f64 / 255.0;
        if s <= 0.04045 {
            s / 12.92
        } else {
            ((s + 0.055) / 1.055).powf(2.4)
        }
    };
    let y = 0.2126 * lin(c[0]) + 0.7152 * lin(c[1]) + 0.0722 * lin(c[2]);
    let f = if y > 216.0 / 24389.0 {
        y.cbrt()
    } else {
        (24389.0 / 27.0 * y + 16.0) / 116.0
    };
    116.0 * f - 16.0
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lightness_of_reference_colours() {
        // Black, white and mid grey (#777777 is L* ≈ 50.03).
        assert!(lightness([0, 0, 0]).abs() < 1e-9);
        assert!((lightness([255, 255, 255]) - 100.0).abs() < 1e-9);
        assert!((lightness([119, 119, 119]) - 50.03).abs() < 0.05);
    }

    #[test]
    fn endpoints_and_middle() {
        assert_eq!(ColorMap::Viridis.at(0.0), [68, 1, 84]);
        assert_eq!(ColorMap::Viridis.at(1.0), [253, 231, 37]);
        assert_eq!(ColorMap::Viridis.at(-3.0), [68, 1, 84]);
        assert_eq!(ColorMap::Viridis.at(7.0), [253, 231, 37]);
        assert_eq!(ColorMap::BlueWhiteRed.at(0.0), [5, 48, 97]);
        assert_eq!(ColorMap::BlueWhiteRed.at(1.0), [103, 0, 31]);
        assert_eq!(ColorMap::BlueWhiteRed.at(0.5), [247, 247, 247]);
        // Halfway between two anchors is their mean.
        assert_eq!(ColorMap::Viridis.at(0.05), [70, 19, 101]);
        // The low end is blue (b dominant), the high end red (r dominant).
        let lo = ColorMap::BlueWhiteRed.at(0.1);
        let hi = ColorMap::BlueWhiteRed.at(0.9);
        assert!(lo[2] > lo[0] + 100 && hi[0] > hi[2] + 100, "{lo:?} {hi:?}");
    }

    #[test]
    fn viridis_lightness_increases() {
        let l: Vec<f64> = (0..=200)
            .map(|i| lightness(ColorMap::Viridis.at(i as f64 / 200.0)))
            .collect();
        for w in l.windows(2) {
            assert!(w[1] > w[0] - 1e-9, "{} then {}", w[0], w[1]);
        }
        assert!(l[0] < 20.0 && l[200] > 85.0, "{} … {}", l[0], l[200]);
    }

    #[test]
    fn diverging_lightness_peaks_at_zero_and_is_near_symmetric() {
        let n = 200;
        let l: Vec<f64> = (0..=n)
            .map(|i| lightness(ColorMap::BlueWhiteRed.at(i as f64 / n as f64)))
            .collect();
        for i in 0..n / 2 {
            assert!(l[i + 1] > l[i] - 1e-9, "rising half at {i}");
            assert!(l[n - i - 1] > l[n - i] - 1e-9, "falling half at {i}");
        }
        assert!(l[n / 2] > 95.0);
        // Equal |t − 0.5| on either side: lightness within 12 L* units (RdBu is near-symmetric).
        for i in 0..=n / 2 {
            assert!(
                (l[i] - l[n - i]).abs() < 12.0,
                "{i}: {} vs {}",
                l[i],
                l[n - i]
            );
        }
    }

    #[test]
    fn scale_ranges_nan_and_threshold() {
        let s = ColorScale::for_values(&[-1.0, 3.0, f64::NAN], true);
        assert_eq!((s.min, s.max), (-3.0, 3.0));
        assert_eq!(s.colour(0.0), [247, 247, 247]);
        assert_eq!(s.colour(3.0), ColorMap::BlueWhiteRed.at(1.0));
        assert_eq!(s.colour(-3.0), ColorMap::BlueWhiteRed.at(0.0));
        assert_eq!(s.colour(-9.0), ColorMap::BlueWhiteRed.at(0.0));
        assert_eq!(s.colour(f64::NAN), NAN_COLOUR);
        assert_eq!(s.colour(f64::INFINITY), NAN_COLOUR);
        let g = s.with_threshold(-2.0);
        assert_eq!(g.threshold, Some(2.0));
        assert_eq!(g.colour(1.9), BELOW_THRESHOLD);
        assert_eq!(g.colour(-1.9), BELOW_THRESHOLD);
        assert_eq!(g.colour(2.5), s.colour(2.5));
        let v = ColorScale::for_values(&[2.0, 5.0], false);
        assert_eq!((v.map, v.min, v.max), (ColorMap::Viridis, 0.0, 5.0));
        let neg = ColorScale::for_values(&[-4.0, -1.0], false);
        assert_eq!((neg.min, neg.max), (-4.0, 0.0));
        let empty = ColorScale::for_values(&[f64::NAN], false);
        assert_eq!((empty.min, empty.max), (0.0, 1.0));
        let flat = ColorScale::for_values(&[0.0], true);
        assert_eq!(flat.colour(0.0), [247, 247, 247]);
        assert!(ColorScale::new(ColorMap::Viridis, 1.0, 0.0).is_err());
        assert!(ColorScale::new(ColorMap::Viridis, 0.0, f64::NAN).is_err());
    }
}
