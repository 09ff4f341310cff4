//! Numeric options checked against the library's documented ranges ([`lapshape::params`]):
//! clap value parsers that refuse a value outside its range (exit 2, before any work, with a
//! message naming the option, the value and the range) and help texts that show the range.

use lapshape::params::Range;

/// `text` followed by the valid range, for an option's `--help` line.
pub fn help(text: &str, range: &Range) -> String {
    format!("{text} Valid range: {range}.")
}

/// A clap value parser for a real number in `range`; `flag` names the option in the message.
pub fn real(
    range: Range,
    flag: &'static str,
) -> impl Fn(&str) -> Result<f64, String> + Clone + Send + Sync + 'static {
    move |s: &str| {
        range
            .parse_f64(flag, s)
            .map_err(|e| e.message().to_string())
    }
}

/// A clap value parser for a whole number in `range`.
pub fn count<T: TryFrom<u64> + Clone + Send + Sync + 'static>(
    range: Range,
    flag: &'static str,
) -> impl Fn(&str) -> Result<T, String> + Clone + Send + Sync + 'static {
    move |s: &str| {
        let v = range
            .parse_count(flag, s)
            .map_err(|e| e.message().to_string())?;
        T::try_from(v).map_err(|_| format!("{flag} = {v} does not fit this platform"))
    }
}
