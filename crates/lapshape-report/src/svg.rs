//! Small inline SVG plots (line traces, histograms, bars) for the pages: plain markup, no
//! script, so they show without WebGL and print.

use std::fmt::Write as _;

use crate::html::escape;

const W: f64 = 320.0;
const H: f64 = 150.0;
const L: f64 = 46.0;
const R: f64 = 8.0;
const T: f64 = 20.0;
const B: f64 = 26.0;

/// A tick label: 3 significant digits.
fn tick(v: f64) -> String {
    if v == 0.0 {
        return "0".into();
    }
    let a = v.abs();
    if (1e4..1e7).contains(&a) {
        format!("{v:.0}")
    } else if !(1e-3..1e4).contains(&a) {
        format!("{v:.1e}")
    } else {
        let d = (2 - a.log10().floor() as i32).max(0) as usize;
        format!("{v:.d$}")
    }
}

fn range(values: impl Iterator<Item = f64>) -> Option<(f64, f64)> {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in values.filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if lo > hi {
        return None;
    }
    if hi - lo < 1e-12 * hi.abs().max(1.0) {
        let pad = if hi == 0.0 { 1.0 } else { hi.abs() * 0.05 };
        return Some((lo - pad, hi + pad));
    }
    Some((lo, hi))
}

fn frame(s: &mut String, title: &str, x: (f64, f64), y: (f64, f64), xlabel: &str) {
    let _ = write!(
        s,
        "<svg class=\"plot\" xmlns=\"http://www.w3.org/2000/svg\" viewBox=\"0 0 {W} {H}\" width=\"{W}\" height=\"{H}\" role=\"img\"><title>{t}</title>\
<text x=\"{L}\" y=\"13\" class=\"pt\">{t}</text>\
<rect x=\"{L}\" y=\"{T}\" width=\"{pw}\" height=\"{ph}\" class=\"pf\"/>\
<text x=\"{lx}\" y=\"{yb}\" class=\"pl\" text-anchor=\"end\">{y0}</text><text x=\"{lx}\" y=\"{yt}\" class=\"pl\" text-anchor=\"end\">{y1}</text>\
<text x=\"{L}\" y=\"{xb}\" class=\"pl\">{x0}</text><text x=\"{xr}\" y=\"{xb}\" class=\"pl\" text-anchor=\"end\">{x1}</text>\
<text x=\"{xm}\" y=\"{xb}\" class=\"pl\" text-anchor=\"middle\">{xl}</text>",
        t = escape(title),
        pw = W - L - R,
        ph = H - T - B,
        lx = L - 3.0,
        yb = H - B,
        yt = T + 8.0,
        y0 = tick(y.0),
        y1 = tick(y.1),
        xb = H - B + 14.0,
        x0 = tick(x.0),
        x1 = tick(x.1),
        xr = W - R,
        xm = (L + W - R) / 2.0,
        xl = escape(xlabel),
    );
}

fn px(v: f64, r: (f64, f64)) -> f64 {
    L + (v - r.0) / (r.1 - r.0) * (W - L - R)
}

fn py(v: f64, r: (f64, f64)) -> f64 {
    H - B - (v - r.0) / (r.1 - r.0) * (H - T - B)
}

/// A line plot of `y` against `x` (markers at the points; non-finite points skipped).
pub fn line_plot(title: &str, xlabel: &str, x: &[f64], y: &[f64]) -> String {
    let pts: Vec<(f64, f64)> = x
        .iter()
        .zip(y)
        .map(|(a, b)| (*a, *b))
        .filter(|(a, b)| a.is_finite() && b.is_finite())
        .collect();
    let (Some(xr), Some(yr)) = (
        range(pts.iter().map(|p| p.0)),
        range(pts.iter().map(|p| p.1)),
    ) else {
        return format!("<p class=\"empty\">{}: no data</p>", escape(title));
    };
    let mut s = String::new();
    frame(&mut s, title, xr, yr, xlabel);
    s.push_str("<polyline class=\"pline\" points=\"");
    for (a, b) in &pts {
        let _ = write!(s, "{:.1},{:.1} ", px(*a, xr), py(*b, yr));
    }
    s.push_str("\"/>");
    if pts.len() <= 60 {
        for (a, b) in &pts {
            let _ = write!(
                s,
                "<circle cx=\"{:.1}\" cy=\"{:.1}\" r=\"2\" class=\"pdot\"/>",
                px(*a, xr),
                py(*b, yr)
            );
        }
    }
    s.push_str("</svg>");
    s
}

/// A histogram of the finite `values` in `bins` equal bins, with the values' count.
pub fn histogram(title: &str, values: &[f64], bins: usize) -> String {
    let v: Vec<f64> = values.iter().copied().filter(|v| v.is_finite()).collect();
    let Some(xr) = range(v.iter().copied()) else {
        return format!("<p class=\"empty\">{}: no data</p>", escape(title));
    };
    let bins = bins.max(1);
    let mut counts = vec![0usize; bins];
    for x in &v {
        let k = (((x - xr.0) / (xr.1 - xr.0)) * bins as f64).floor() as usize;
        counts[k.min(bins - 1)] += 1;
    }
    let top = *counts.iter().max().unwrap_or(&1) as f64;
    let yr = (0.0, top.max(1.0));
    let mut s = String::new();
    frame(&mut s, &format!("{title} (n = {})", v.len()), xr, yr, "");
    let bw = (xr.1 - xr.0) / bins as f64;
    for (k, c) in counts.iter().enumerate() {
        let x0 = px(xr.0 + k as f64 * bw, xr);
        let x1 = px(xr.0 + (k + 1) as f64 * bw, xr);
        let y = py(*c as f64, yr);
        let _ = write!(
            s,
            "<rect x=\"{x0:.1}\" y=\"{y:.1}\" width=\"{:.1}\" height=\"{:.1}\" class=\"pbar\"><title>{c}</title></rect>",
            (x1 - x0 - 1.0).max(0.5),
            H - B - y
        );
    }
    s.push_str("</svg>");
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plots_place_points_inside_the_frame_and_count_every_value() {
        let s = line_plot("α", "iteration", &[1.0, 2.0, 3.0], &[10.0, 5.0, 1.0]);
        // First point at the left/top corner of the plot area, last at the right/bottom.
        assert!(s.contains(&format!("{:.1},{:.1} ", L, T)), "{s}");
        assert!(s.contains(&format!("{:.1},{:.1} ", W - R, H - B)), "{s}");
        let h = histogram("dice", &[0.1, 0.2, 0.2, 0.9, f64::NAN], 4);
        assert!(h.contains("(n = 4)"));
        let titles: Vec<usize> = h
            .match_indices("<title>")
            .skip(1)
            .map(|(i, _)| h[i + 7..].split('<').next().unwrap().parse().unwrap())
            .collect();
        assert_eq!(titles, [3, 0, 0, 1]);
        assert!(line_plot("<x>", "", &[], &[]).contains("&lt;x&gt;"));
    }
}
