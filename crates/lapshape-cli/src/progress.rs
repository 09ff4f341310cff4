//! Shared progress output of the long-running commands.

use indicatif::ProgressBar;

/// Print `text` as a line above the progress `bar` (or on stderr when the bar is hidden, e.g.
/// not on a terminal); nothing when `quiet`.
pub fn bar_line(bar: &ProgressBar, quiet: bool, text: String) {
    if quiet {
        return;
    }
    if bar.is_hidden() {
        eprintln!("{text}");
    } else {
        bar.println(text);
    }
}
