//! Valid ranges of numeric parameters and the memory check of parameter-sized allocations.
//!
//! Every numeric option of the command line and every numeric key of a configuration has a
//! documented valid range, a [`Range`], kept next to the concept it belongs to:
//!
//! | concept | where its ranges live |
//! |---|---|
//! | fit configuration keys | [`crate::fit::config::FIT_PARAMS`] (one [`Param`] per key) |
//! | template construction (`--smooth`, `--vertices`, `--genus`, group `--rounds`, `--tolerance`) | [`crate::template::SMOOTH_RANGE`], [`crate::template::VERTICES_RANGE`], [`crate::template::GENUS_RANGE`], [`crate::template::ROUNDS_RANGE`], [`crate::template::TOLERANCE_RANGE`] |
//! | generated phantoms (`--vertices`) | [`crate::shapes::phantom::VERTEX_RANGE`], [`crate::shapes::phantom::SPHERE_VERTEX_RANGE`] |
//! | synthetic targets and experiments (`--spacing`, `--scale`, `--rotate`, `--warp`) | [`crate::synth::SPACING_RANGE`], [`crate::synth::SCALE_RANGE`], [`crate::synth::ROTATE_RANGE`], [`crate::synth::WARP_AMPLITUDE_RANGE`] |
//! | batches (`--jobs`, `--dice-threshold`) | [`crate::batch::JOBS_RANGE`], [`crate::batch::DICE_THRESHOLD_RANGE`] |
//!
//! A new fit-configuration key is registered with one line in `FIT_PARAMS` (its TOML path,
//! meaning, [`Valid`] range and a getter); a new CLI option takes its range from the concept's
//! constant through the CLI's value parsers.
//!
//! The same value is used by the library's checks, by the CLI's argument parsers and in the
//! help texts (`--help`, `lapshape fit --print-config`), so the documented range is the enforced
//! one. A value outside its range is an [`ErrorKind::InvalidInput`] error whose message names
//! the parameter, the value and the range ([`Range::check`]).
//!
//! Allocations whose size follows from parameters (a smoothing kernel's padding, a voxel grid
//! from a spacing, a vertex target) are checked before they are made by [`check_allocation`]
//! against the readers' memory cap ([`crate::io::ReadLimits`], 8 GiB).

use std::fmt;

use crate::error::{Error, ErrorKind, Result};

/// A closed or half-open interval of valid values, with a unit for messages and help texts.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Range {
    /// Lower end.
    pub lo: f64,
    /// Upper end.
    pub hi: f64,
    /// Whether `lo` itself is excluded.
    pub lo_open: bool,
    /// Whether the value must be a whole number.
    pub integer: bool,
    /// Unit shown after the interval ("mm", "degrees", "" for none).
    pub unit: &'static str,
}

impl Range {
    /// The closed interval [lo, hi] of real numbers.
    pub const fn closed(lo: f64, hi: f64) -> Range {
        Range {
            lo,
            hi,
            lo_open: false,
            integer: false,
            unit: "",
        }
    }

    /// The interval (lo, hi] of real numbers (lo excluded).
    pub const fn above(lo: f64, hi: f64) -> Range {
        Range {
            lo,
            hi,
            lo_open: true,
            integer: false,
            unit: "",
        }
    }

    /// The whole numbers in [lo, hi].
    pub const fn count(lo: u64, hi: u64) -> Range {
        Range {
            lo: lo as f64,
            hi: hi as f64,
            lo_open: false,
            integer: true,
            unit: "",
        }
    }

    /// The same interval with a unit.
    pub const fn unit(self, unit: &'static str) -> Range {
        Range { unit, ..self }
    }

    /// Whether `v` lies in the range (NaN never does).
    pub fn contains(&self, v: f64) -> bool {
        let above_lo = if self.lo_open {
            v > self.lo
        } else {
            v >= self.lo
        };
        above_lo && v <= self.hi && (!self.integer || v.fract() == 0.0)
    }

    /// `v` if it lies in the range, else an [`ErrorKind::InvalidInput`] error
    /// "`name` = `v` is outside its valid range `range`".
    pub fn check(&self, name: &str, v: f64) -> Result<f64> {
        if self.contains(v) {
            Ok(v)
        } else {
            Err(Error::invalid_input(format!(
                "{name} = {} is outside its valid range {self}",
                num(v)
            )))
        }
    }

    /// [`Range::check`] for a count (exact for every `u64`: values beyond 2⁵³ exceed every
    /// range's upper end).
    pub fn check_count(&self, name: &str, v: u64) -> Result<u64> {
        if (v as f64) <= self.hi && self.contains(v as f64) {
            Ok(v)
        } else {
            Err(Error::invalid_input(format!(
                "{name} = {v} is outside its valid range {self}"
            )))
        }
    }

    /// Parse a command-line value and check it (`flag` names the option in the message).
    pub fn parse_f64(&self, flag: &str, text: &str) -> Result<f64> {
        let v: f64 = text.trim().parse().map_err(|_| {
            Error::invalid_input(format!(
                "{flag} {text:?} is not a number; valid range {self}"
            ))
        })?;
        self.check(flag, v)
    }

    /// Parse a whole-number command-line value and check it.
    pub fn parse_count(&self, flag: &str, text: &str) -> Result<u64> {
        let v: u64 = text.trim().parse().map_err(|_| {
            Error::invalid_input(format!(
                "{flag} {text:?} is not a whole number; valid range {self}"
            ))
        })?;
        self.check_count(flag, v)
    }
}

impl fmt::Display for Range {
    /// `[0.01, 100] mm`, `(0, 1]`, `[1, 100000]` (whole numbers).
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let open = if self.lo_open { '(' } else { '[' };
        write!(f, "{open}{}, {}]", num(self.lo), num(self.hi))?;
        if !self.unit.is_empty() {
            write!(f, " {}", self.unit)?;
        }
        Ok(())
    }
}

/// A number as a reader writes it: `100`, `0.01`, `1e300`, `NaN`, `inf`.
pub fn num(v: f64) -> String {
    if v.is_finite() && v.fract() == 0.0 && v.abs() < 1e16 {
        format!("{}", v as i64)
    } else {
        format!("{v:?}")
    }
}

/// What a configuration key accepts.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Valid {
    /// A number in the range.
    Number(Range),
    /// A number in the range or the string `"auto"`.
    NumberOrAuto(Range),
    /// One of the listed words (checked by the parser).
    Choice(&'static [&'static str]),
    /// `true` or `false`.
    Bool,
}

impl fmt::Display for Valid {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Valid::Number(r) => write!(f, "{r}"),
            Valid::NumberOrAuto(r) => write!(f, "\"auto\" or {r}"),
            Valid::Choice(words) => {
                let quoted: Vec<String> = words.iter().map(|w| format!("\"{w}\"")).collect();
                f.write_str(&quoted.join(", "))
            }
            Valid::Bool => f.write_str("true or false"),
        }
    }
}

/// A parameter's value as seen by its range check and its documentation.
#[derive(Debug, Clone, PartialEq)]
pub enum Value {
    /// A number (counts are converted).
    Num(f64),
    /// `"auto"`.
    Auto,
    /// A word or a boolean, already checked by the parser.
    Text(String),
}

impl From<f64> for Value {
    fn from(v: f64) -> Value {
        Value::Num(v)
    }
}

impl From<usize> for Value {
    fn from(v: usize) -> Value {
        Value::Num(v as f64)
    }
}

impl From<u32> for Value {
    fn from(v: u32) -> Value {
        Value::Num(v as f64)
    }
}

impl From<bool> for Value {
    fn from(v: bool) -> Value {
        Value::Text(v.to_string())
    }
}

impl fmt::Display for Value {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Value::Num(v) => f.write_str(&num(*v)),
            Value::Auto => f.write_str("\"auto\""),
            Value::Text(t) => f.write_str(t),
        }
    }
}

/// One documented key of a configuration `C`: its TOML path (`"alpha_max"`, `"init.mode"`,
/// `"qc.max_flipped_fraction"`), a one-line meaning, what it accepts and how to read it.
#[derive(Debug, Clone, Copy)]
pub struct Param<C> {
    /// TOML path of the key (table names joined by dots).
    pub key: &'static str,
    /// What the key means, one line.
    pub meaning: &'static str,
    /// What it accepts.
    pub valid: Valid,
    /// Its value in a configuration.
    pub get: fn(&C) -> Value,
}

impl<C> Param<C> {
    /// Check the key's value in `c` against its range.
    pub fn check(&self, c: &C) -> Result<()> {
        let v = (self.get)(c);
        match (&self.valid, &v) {
            (Valid::Number(r), Value::Num(x)) | (Valid::NumberOrAuto(r), Value::Num(x)) => {
                r.check(self.key, *x).map(|_| ())
            }
            (Valid::Number(r), other) => Err(Error::invalid_input(format!(
                "{} = {other} is not a number; valid range {r}",
                self.key
            ))),
            _ => Ok(()),
        }
    }
}

/// `doc` (a TOML document as [`toml::to_string`] writes it: `key = value` lines, `[table]`
/// headers) with two comment lines before every key found in `params`: its meaning, then its
/// default (its value in `defaults`) and what it accepts. Keys not in `params` are kept as they
/// are. The result parses to the same value as `doc`.
pub fn document_toml<C>(doc: &str, params: &[Param<C>], defaults: &C) -> String {
    let mut out = String::new();
    let mut table = String::new();
    for line in doc.lines() {
        let t = line.trim();
        if t.starts_with('[') && t.ends_with(']') {
            table = t.trim_matches(|c| c == '[' || c == ']').trim().to_string();
        } else if let Some((k, _)) = t.split_once('=') {
            let k = k.trim();
            let path = if table.is_empty() {
                k.to_string()
            } else {
                format!("{table}.{k}")
            };
            if let Some(p) = params.iter().find(|p| p.key == path) {
                out.push_str(&format!("# {}\n", p.meaning));
                out.push_str(&format!(
                    "# default: {}; valid: {}\n",
                    (p.get)(defaults),
                    p.valid
                ));
            }
        }
        out.push_str(line);
        out.push('\n');
    }
    out
}

/// Refuse an allocation of `bytes` (estimated from parameters, before it is made) beyond the
/// readers' memory cap ([`crate::io::ReadLimits`], 8 GiB): an [`ErrorKind::TooLarge`] error
/// "`what` would need N GiB, more than the memory cap of 8 GiB; `hint`".
pub fn check_allocation(bytes: f64, what: &str, hint: &str) -> Result<()> {
    let cap = crate::io::ReadLimits::default().max_bytes as f64;
    if bytes.is_nan() || bytes > cap {
        const GIB: f64 = (1u64 << 30) as f64;
        return Err(Error::new(
            ErrorKind::TooLarge,
            format!(
                "{what} would need {:.1} GiB, more than the memory cap of {:.0} GiB; {hint}",
                bytes / GIB,
                cap / GIB
            ),
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ranges_check_and_print() {
        let r = Range::closed(0.01, 100.0).unit("mm");
        assert_eq!(r.to_string(), "[0.01, 100] mm");
        assert!(r.contains(0.01) && r.contains(100.0) && !r.contains(100.000001));
        assert!(!r.contains(f64::NAN) && !r.contains(f64::INFINITY));
        let e = r.check("--spacing", 1e300).unwrap_err();
        assert_eq!(e.kind(), ErrorKind::InvalidInput);
        assert_eq!(
            e.message(),
            "--spacing = 1e300 is outside its valid range [0.01, 100] mm"
        );
        let b = Range::above(0.0, 1.0);
        assert_eq!(b.to_string(), "(0, 1]");
        assert!(!b.contains(0.0) && b.contains(1e-300) && b.contains(1.0));
        let c = Range::count(1, 1000);
        assert!(c.check_count("k", 0).is_err() && c.check_count("k", 1000).is_ok());
        assert!(c.check_count("k", u64::MAX).is_err());
        assert!(!c.contains(2.5));
        assert!(c.parse_count("--jobs", "-1").is_err());
        assert!(c.parse_count("--jobs", "18446744073709551616").is_err());
        assert_eq!(c.parse_count("--jobs", "7").unwrap(), 7);
        assert!(r.parse_f64("--spacing", "nan").is_err());
    }

    #[test]
    fn allocations_beyond_the_cap_are_refused() {
        assert!(check_allocation(1e6, "x", "").is_ok());
        let e =
            check_allocation(448e9, "the smoothing volume", "use a smaller --smooth").unwrap_err();
        assert_eq!(e.kind(), ErrorKind::TooLarge);
        assert!(e.message().contains("417.2 GiB"), "{}", e.message());
        assert!(check_allocation(f64::NAN, "x", "").is_err());
        assert!(check_allocation(f64::INFINITY, "x", "").is_err());
    }
}
