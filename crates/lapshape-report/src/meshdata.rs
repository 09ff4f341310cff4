//! Mesh and colour data shared by the pages: the layers and maps of the data block, colour
//! lookup tables from lapshape-figures, static renderings, and values sampled from an image.

use glam::DVec3;
use lapshape::error::Result;
use lapshape::image::Volume;
use lapshape::mesh::Mesh;
use lapshape_figures::colormap::{ColorMap, ColorScale};
use lapshape_figures::render::{render_png, Framing, RenderOptions, Surface, View};
use serde_json::{json, Value};

use crate::encode::{base64, values_f32};

/// 256-entry RGB lookup tables of the two colour maps (`bwr`: diverging blue–white–red, `viridis`),
/// sampled from lapshape-figures at t = k/255 so pages and PNG figures share their colours.
pub fn luts() -> Value {
    let table = |m: ColorMap| {
        let mut b = Vec::with_capacity(768);
        for k in 0..256 {
            b.extend_from_slice(&m.at(k as f64 / 255.0));
        }
        base64(&b)
    };
    json!({ "bwr": table(ColorMap::BlueWhiteRed), "viridis": table(ColorMap::Viridis) })
}

/// A scalar colour map of a layer: values as a Float32 buffer with the range shown by the
/// legend (`kind` `sequential` → viridis over [min, max], `diverging` → blue–white–red over
/// [−max|v|, max|v|]).
pub fn scalar_map(
    key: &str,
    label: &str,
    layer: &str,
    values: &[f64],
    kind: &str,
    unit: &str,
) -> Value {
    let finite = values.iter().copied().filter(|v| v.is_finite());
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in finite {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if lo > hi {
        (lo, hi) = (0.0, 1.0);
    }
    if kind == "diverging" {
        let m = lo.abs().max(hi.abs()).max(1e-12);
        (lo, hi) = (-m, m);
    } else if hi - lo < 1e-12 {
        hi = lo + 1.0;
    }
    json!({ "key": key, "label": label, "layer": layer, "kind": kind, "unit": unit,
            "min": lo, "max": hi, "values": values_f32(values) })
}

/// Bounding-sphere framing of several point sets.
pub fn framing(sets: &[&[DVec3]]) -> Framing {
    Framing::enclosing(sets)
}

/// A PNG of `mesh` coloured by `values` with `scale`, from the anterior view (or `view`).
pub fn thumbnail(
    mesh: &Mesh,
    values: &[f64],
    scale: &ColorScale,
    view: &View,
    px: u32,
) -> Result<Vec<u8>> {
    let colours = scale.colours(values);
    let surface = Surface::new(mesh.positions(), mesh.faces(), &colours)?;
    let fr = Framing::enclosing(&[mesh.positions()]);
    let opts = RenderOptions {
        width: px,
        height: px,
        background: [255, 255, 255],
        ..RenderOptions::default()
    };
    render_png(&surface, view, &fr, &opts)
}

/// Trilinear interpolation of `vol` at world point `p` (clamped to the grid).
pub fn sample_trilinear(vol: &Volume<f32>, p: DVec3) -> f64 {
    let ijk = vol.world_to_voxel_affine().transform_point3(p);
    let d = vol.dims();
    let mut i0 = [0usize; 3];
    let mut t = [0.0f64; 3];
    for a in 0..3 {
        let n = d[a].max(1);
        let c = ijk[a].clamp(0.0, (n - 1) as f64);
        let f = c.floor().min((n.saturating_sub(2)) as f64).max(0.0);
        i0[a] = f as usize;
        t[a] = if n > 1 { c - f } else { 0.0 };
    }
    let at = |i: usize, j: usize, k: usize| -> f64 {
        let ii = (i0[0] + i).min(d[0] - 1);
        let jj = (i0[1] + j).min(d[1] - 1);
        let kk = (i0[2] + k).min(d[2] - 1);
        *vol.get(ii, jj, kk) as f64
    };
    let mut v = 0.0;
    for (i, wi) in [(0, 1.0 - t[0]), (1, t[0])] {
        for (j, wj) in [(0, 1.0 - t[1]), (1, t[1])] {
            for (k, wk) in [(0, 1.0 - t[2]), (1, t[2])] {
                let w = wi * wj * wk;
                if w > 0.0 {
                    v += w * at(i, j, k);
                }
            }
        }
    }
    v
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::DMat4;

    #[test]
    fn trilinear_sampling_reproduces_a_linear_field() {
        // f(x, y, z) = x + 2y − 3z on a 4×5×6 grid with spacing 0.5 and an offset origin.
        let aff = DMat4::from_cols_array(&[
            0.5, 0.0, 0.0, 0.0, 0.0, 0.5, 0.0, 0.0, 0.0, 0.0, 0.5, 0.0, 10.0, -3.0, 2.0, 1.0,
        ]);
        let dims = [4, 5, 6];
        let mut data = Vec::new();
        for k in 0..6 {
            for j in 0..5 {
                for i in 0..4 {
                    let w = aff.transform_point3(DVec3::new(i as f64, j as f64, k as f64));
                    data.push((w.x + 2.0 * w.y - 3.0 * w.z) as f32);
                }
            }
        }
        let vol = Volume::new(dims, data, aff).unwrap();
        for p in [DVec3::new(10.3, -2.1, 3.7), DVec3::new(11.4, -1.05, 2.2)] {
            let want = p.x + 2.0 * p.y - 3.0 * p.z;
            assert!((sample_trilinear(&vol, p) - want).abs() < 1e-4, "{p}");
        }
    }

    #[test]
    fn luts_are_the_figures_colour_maps() {
        let l = luts();
        let v = crate::encode::base64_decode(l["viridis"].as_str().unwrap()).unwrap();
        assert_eq!(v.len(), 768);
        assert_eq!(v[..3], ColorMap::Viridis.at(0.0));
        assert_eq!(v[765..], ColorMap::Viridis.at(1.0));
    }
}
