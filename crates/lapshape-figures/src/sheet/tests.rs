use super::*;
use crate::colormap::{ColorMap, Rgb, BELOW_THRESHOLD};
use glam::DVec3;
use lapshape::shapes::icosphere::icosphere;

fn close(a: Rgb, b: Rgb, tol: i32) -> bool {
    (0..3).all(|c| (a[c] as i32 - b[c] as i32).abs() <= tol)
}

#[test]
fn layout_places_tiles_in_rows_without_overlap() {
    let l = Layout::new(5, 3, 100, true, true).unwrap();
    assert_eq!(l.tiles.len(), 5);
    // Three columns: 2·12 + 3·100 + 2·10 = 344 px wide.
    assert_eq!(l.width, 344);
    assert_eq!(
        l.tiles[0],
        Rect {
            x: 12,
            y: 12 + 34 + 22,
            width: 100,
            height: 100
        }
    );
    assert_eq!(l.tiles[1].x, 122);
    assert_eq!(l.tiles[3].x, 12);
    assert_eq!(l.tiles[3].y, l.tiles[0].y + 22 + 100 + 10);
    for (i, a) in l.tiles.iter().enumerate() {
        assert!(a.x + a.width <= l.width && a.y + a.height <= l.height);
        for b in &l.tiles[i + 1..] {
            let apart = a.x + a.width <= b.x
                || b.x + b.width <= a.x
                || a.y + a.height <= b.y
                || b.y + b.height <= a.y;
            assert!(apart, "{a:?} {b:?}");
        }
    }
    let bar = l.colour_bar.unwrap();
    assert!(bar.y > l.tiles[4].y + 100 && bar.y + bar.height < l.height);
    assert!(bar.x + bar.width <= l.width && bar.width >= 240);
    // One narrow tile still leaves room for the colour bar.
    let one = Layout::new(1, 4, 40, false, true).unwrap();
    assert!(one.width >= 300 && one.tiles[0].x + 40 <= one.width);
    assert!(Layout::new(0, 3, 100, false, false).is_err());
    assert!(Layout::new(2, 0, 100, false, false).is_err());
    assert!(Layout::new(2, 1, 8, false, false).is_err());
    assert!(Layout::new(100, 1, 2000, false, false).is_err());
}

#[test]
fn nice_ticks_and_labels() {
    assert_eq!(
        nice_ticks(-3.2, 3.2, 6),
        (vec![-3.0, -2.0, -1.0, 0.0, 1.0, 2.0, 3.0], 0)
    );
    assert_eq!(nice_ticks(0.0, 7.3, 6), (vec![0.0, 2.0, 4.0, 6.0], 0));
    let (t, d) = nice_ticks(0.0, 1.2, 5);
    assert_eq!((t, d), (vec![0.0, 0.25, 0.5, 0.75, 1.0], 2));
    let (t, d) = nice_ticks(0.0, 0.37, 5);
    assert_eq!(d, 1);
    assert_eq!(t.len(), 4);
    assert!((t[3] - 0.3).abs() < 1e-12);
    assert_eq!(nice_ticks(2.0, 2.0, 5).0, vec![2.0]);
    assert_eq!(tick_label(-1.0, 0), "−1");
    assert_eq!(tick_label(-0.0001, 2), "0.00");
    assert_eq!(tick_label(0.25, 2), "0.25");
}

/// A red sphere and a blue sphere, one tile each, with a colour bar.
fn two_spheres() -> (Vec<DVec3>, Vec<[u32; 3]>, Vec<Rgb>, Vec<Rgb>) {
    let m = icosphere(3, 5.0, DVec3::new(1.0, 2.0, 3.0));
    let n = m.n_vertices();
    (
        m.positions().to_vec(),
        m.faces().to_vec(),
        vec![[230, 20, 20]; n],
        vec![[20, 20, 230]; n],
    )
}

fn sheet<'a>(p: &'a [DVec3], f: &'a [[u32; 3]], a: &'a [Rgb], b: &'a [Rgb]) -> Sheet<'a> {
    let mut s = Sheet::new("Two spheres", 2, 120);
    s.tiles.push(Tile {
        title: "red, right".into(),
        surface: Surface::new(p, f, a).unwrap(),
        view: View::RIGHT,
    });
    s.tiles.push(Tile {
        title: "blue, superior".into(),
        surface: Surface::new(p, f, b).unwrap(),
        view: View::SUPERIOR,
    });
    s.colour_bar = Some(ColourBar {
        scale: ColorScale::diverging(2.0).with_threshold(0.5),
        label: "t statistic".into(),
    });
    s
}

#[test]
fn sheet_draws_tiles_titles_and_colour_bar() {
    let (p, f, a, b) = two_spheres();
    let s = sheet(&p, &f, &a, &b);
    let layout = s.layout().unwrap();
    let (svg, img) = render_sheet(&s).unwrap();
    assert_eq!((img.width, img.height), (layout.width, layout.height));
    let (x, y) = layout.tiles[0].centre();
    assert!(
        close(img.pixel(x, y).unwrap(), a[0], 3),
        "{:?}",
        img.pixel(x, y)
    );
    let (x, y) = layout.tiles[1].centre();
    assert!(
        close(img.pixel(x, y).unwrap(), b[0], 3),
        "{:?}",
        img.pixel(x, y)
    );
    // Tile corners are background.
    let t = layout.tiles[0];
    assert_eq!(img.pixel(t.x + 1, t.y + 1), Some([255, 255, 255]));
    // The bar: the map's ends at its ends, the threshold's grey in the middle.
    let bar = layout.colour_bar.unwrap();
    let mid_y = bar.y + bar.height / 2;
    let left = img.pixel(bar.x + 3, mid_y).unwrap();
    let right = img.pixel(bar.x + bar.width - 3, mid_y).unwrap();
    assert!(close(left, ColorMap::BlueWhiteRed.at(0.0), 12), "{left:?}");
    assert!(
        close(right, ColorMap::BlueWhiteRed.at(1.0), 12),
        "{right:?}"
    );
    assert_eq!(
        img.pixel(bar.x + bar.width / 2, mid_y),
        Some(BELOW_THRESHOLD)
    );
    // Text was rasterised: dark pixels in the title band and under the bar (tick labels).
    let dark_in = |x0: u32, y0: u32, x1: u32, y1: u32| {
        (y0..y1)
            .flat_map(|y| (x0..x1).map(move |x| (x, y)))
            .filter(|&(x, y)| img.pixel(x, y).unwrap().iter().all(|&c| c < 100))
            .count()
    };
    assert!(dark_in(0, 0, img.width, MARGIN + TITLE_BAND) > 30);
    assert!(dark_in(bar.x, bar.y + bar.height + 6, bar.x + bar.width, img.height) > 30);
    assert!(dark_in(t.x, t.y - TILE_TITLE_BAND, t.x + t.width, t.y) > 10);
    // SVG: text as text, one polygon per front face of each tile.
    for text in [
        "Two spheres",
        "red, right",
        "blue, superior",
        "t statistic",
        "−2",
    ] {
        assert!(svg.contains(text), "{text}");
    }
    let fronts: usize = s
        .tiles
        .iter()
        .map(|t| {
            crate::render::front_faces(&t.surface, &t.view)
                .unwrap()
                .len()
        })
        .sum();
    assert_eq!(svg.matches("<polygon ").count(), fronts);
    assert!(svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"));
    assert!(
        svg.contains("fill=\"#e61414\"") || svg.contains("#e51414"),
        "head-on red face"
    );
}

#[test]
fn sheet_files_are_deterministic_and_decode_to_the_image() {
    let (p, f, a, b) = two_spheres();
    let s = sheet(&p, &f, &a, &b);
    let dir = tempfile::tempdir().unwrap();
    let files = write_sheet(&s, &dir.path().join("fig")).unwrap();
    assert_eq!(
        files,
        vec![dir.path().join("fig.svg"), dir.path().join("fig.png")]
    );
    let again = write_sheet(&s, &dir.path().join("again")).unwrap();
    for (x, y) in files.iter().zip(&again) {
        assert_eq!(std::fs::read(x).unwrap(), std::fs::read(y).unwrap());
    }
    let (_, img) = render_sheet(&s).unwrap();
    let dec = RgbImage::from_png(&std::fs::read(&files[1]).unwrap()).unwrap();
    assert_eq!(dec, img);
    let empty = Sheet::new("", 2, 100);
    assert!(write_sheet(&empty, &dir.path().join("none")).is_err());
    assert!(!dir.path().join("none.png").exists());
}
