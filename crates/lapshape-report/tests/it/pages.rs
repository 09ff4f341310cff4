//! Page generation from real fit, batch-like and stats-like outputs: the buffers of a page
//! decode back to the meshes, the target's distance map agrees with an analytic ellipsoid, ids
//! are escaped, and a 20k-vertex fit page stays under 3 MB.

use std::path::Path;

use glam::{DMat4, DVec3};
use lapshape::fit::{fit, FitConfig, NoObserver};
use lapshape::image::label::LabelSelector;
use lapshape::image::Volume;
use lapshape::io::mesh::{write_mesh, PointData};
use lapshape::mesh::Mesh;
use lapshape_report::detect::FitFiles;
use lapshape_report::encode::{decode_f32, decode_u32};
use lapshape_report::{fit as fitpage, Options};
use serde_json::Value;

const AXES: [f64; 3] = [11.0, 9.0, 8.0];

/// An ellipsoid mask with semi-axes AXES (mm) on a 0.5 mm grid centred at (1, 2, 3).
fn ellipsoid_mask() -> Volume<u8> {
    let n = 56usize;
    let h = 0.5;
    let o = DVec3::new(1.0, 2.0, 3.0) - DVec3::splat(h * (n - 1) as f64 / 2.0);
    let aff = DMat4::from_cols_array(&[
        h, 0.0, 0.0, 0.0, 0.0, h, 0.0, 0.0, 0.0, 0.0, h, 0.0, o.x, o.y, o.z, 1.0,
    ]);
    let mut data = vec![0u8; n * n * n];
    for k in 0..n {
        for j in 0..n {
            for i in 0..n {
                let p =
                    o + DVec3::new(i as f64, j as f64, k as f64) * h - DVec3::new(1.0, 2.0, 3.0);
                let r = (p.x / AXES[0]).powi(2) + (p.y / AXES[1]).powi(2) + (p.z / AXES[2]).powi(2);
                data[i + n * (j + n * k)] = (r <= 1.0) as u8;
            }
        }
    }
    Volume::new([n, n, n], data, aff).unwrap()
}

/// Fit an icosphere to the ellipsoid and write NAME.vtk, NAME_report.json, template and image
/// the way `lapshape fit` does.
fn write_fit(dir: &Path, level: u32) -> (FitFiles, Mesh) {
    let template = lapshape::shapes::icosphere::icosphere(level, 7.0, DVec3::ZERO);
    let mask = ellipsoid_mask();
    let result = fit(
        &template,
        &mask,
        &FitConfig::default(),
        None,
        &mut NoObserver,
    )
    .unwrap();
    let tpath = dir.join("template.vtk");
    let ipath = dir.join("label.nii.gz");
    write_mesh(&tpath, &template, &PointData::default()).unwrap();
    lapshape::io::image::write_image(&ipath, &mask).unwrap();
    let mesh = dir.join("fit.vtk");
    write_mesh(
        &mesh,
        &result.fitted,
        &lapshape::fit::outputs::point_data(&result),
    )
    .unwrap();
    let report = dir.join("fit_report.json");
    let v = lapshape::fit::outputs::report_json(&result, &tpath, &ipath, &LabelSelector::Binary)
        .unwrap();
    lapshape::io::write_json(&report, &v).unwrap();
    (FitFiles { mesh, report }, result.fitted)
}

fn data_block(html: &str) -> Value {
    let start = html
        .find("<script type=\"application/json\" id=\"lapshape-data\">")
        .unwrap();
    let rest = &html[start..];
    let a = rest.find('>').unwrap() + 1;
    let b = rest.find("</script>").unwrap();
    serde_json::from_str(&rest[a..b]).unwrap()
}

#[test]
fn fit_page_buffers_decode_back_to_the_meshes_and_the_distance_map_is_the_ellipsoids() {
    let d = tempfile::tempdir().unwrap();
    let (files, fitted) = write_fit(d.path(), 3);
    let data = fitpage::load(&files, &Options::default(), &[]).unwrap();
    assert!(data.notes.is_empty(), "{:?}", data.notes);
    let target = data.target.as_ref().expect("target surface");
    // The target surface lies on the ellipsoid boundary (within a voxel).
    for p in target.positions() {
        let q = *p - DVec3::new(1.0, 2.0, 3.0);
        let r =
            ((q.x / AXES[0]).powi(2) + (q.y / AXES[1]).powi(2) + (q.z / AXES[2]).powi(2)).sqrt();
        assert!(
            (r - 1.0).abs() * AXES[2] < 0.6,
            "target vertex off the ellipsoid: {p}"
        );
    }
    // Distances of the fitted vertices: small (a converged fit), and on a second construction
    // (radial distance to the ellipsoid along the axes-scaled radius) within a voxel.
    let dist = data.distance_mm.as_ref().unwrap();
    for (p, dv) in fitted.positions().iter().zip(dist) {
        let q = *p - DVec3::new(1.0, 2.0, 3.0);
        let r =
            ((q.x / AXES[0]).powi(2) + (q.y / AXES[1]).powi(2) + (q.z / AXES[2]).powi(2)).sqrt();
        let approx = (r - 1.0) * q.length() / r; // along the ray through the centre
        assert!(
            (dv - approx).abs() < 0.5,
            "distance {dv} vs {approx} at {p}"
        );
    }
    let html =
        fitpage::fit_page(&data, "t", &lapshape_report::html::Scripts::Inline, None).unwrap();
    let block = data_block(&html);
    let pos = fitpage::layer_positions(&block, "fitted").unwrap();
    assert_eq!(pos.len(), 3 * fitted.n_vertices());
    for (i, p) in fitted.positions().iter().enumerate() {
        assert_eq!(
            [pos[3 * i], pos[3 * i + 1], pos[3 * i + 2]],
            p.to_array().map(|c| c as f32)
        );
    }
    let faces = decode_u32(block["buffers"]["shared"].as_str().unwrap()).unwrap();
    assert_eq!(
        faces,
        fitted.faces().iter().flatten().copied().collect::<Vec<_>>()
    );
    // placed = fitted − displacement; the template layer is the template as written.
    let placed = fitpage::layer_positions(&block, "placed").unwrap();
    let disp_mm = decode_f32(block["maps"][0]["values"].as_str().unwrap()).unwrap();
    for i in 0..fitted.n_vertices() {
        let d = DVec3::new(
            (pos[3 * i] - placed[3 * i]) as f64,
            (pos[3 * i + 1] - placed[3 * i + 1]) as f64,
            (pos[3 * i + 2] - placed[3 * i + 2]) as f64,
        );
        assert!((d.length() - disp_mm[i] as f64).abs() < 1e-4);
    }
    let tmpl = fitpage::layer_positions(&block, "template").unwrap();
    let ico = lapshape::shapes::icosphere::icosphere(3, 7.0, DVec3::ZERO);
    assert!((tmpl[0] as f64 - ico.positions()[0].x).abs() < 1e-6);
    // Self-contained: no external script, stylesheet or URL fetch.
    for bad in [
        "<script src",
        "<link ",
        "src=\"http",
        "href=\"http",
        "import(",
    ] {
        assert!(
            !html.contains(bad),
            "the page refers to an outside resource: {bad}"
        );
    }
}

#[test]
fn a_20k_vertex_fit_page_is_under_3_mb() {
    // level 6 icosphere: 40 962 vertices; level 5: 10 242. Use a 20k-vertex mesh from the C2
    // phantom's sphere-like budget: phantom::sphere picks the nearest icosphere level, so build
    // 20 000 vertices as the C2 phantom (as the docs measure).
    let d = tempfile::tempdir().unwrap();
    let template = lapshape::shapes::phantom::c2(20_000);
    let n = template.n_vertices();
    assert!((19_000..=21_000).contains(&n), "{n}");
    // Synthetic "fit": the template scaled by 1.05 as the fitted mesh, displacement from it.
    let placed = template.positions().to_vec();
    let fitted_pos: Vec<DVec3> = placed.iter().map(|p| *p * 1.05).collect();
    let fitted = Mesh::new(fitted_pos.clone(), template.faces().to_vec()).unwrap();
    let disp: Vec<DVec3> = fitted_pos
        .iter()
        .zip(&placed)
        .map(|(f, p)| *f - *p)
        .collect();
    let pd = PointData::default()
        .with_vectors("displacement", disp.clone())
        .with_scalars("displacement_mm", disp.iter().map(|d| d.length()).collect())
        .with_scalars("constraint_state", vec![0.0; n]);
    let (small, _) = write_fit(d.path(), 2);
    write_mesh(&d.path().join("big.vtk"), &fitted, &pd).unwrap();
    write_mesh(&d.path().join("c2.vtk"), &template, &PointData::default()).unwrap();
    let opts = Options {
        mesh: Some(d.path().join("big.vtk")),
        template: Some(d.path().join("c2.vtk")),
        ..Options::default()
    };
    let data = fitpage::load(&small, &opts, &[]).unwrap();
    assert_eq!(data.fitted.n_vertices(), n);
    let html =
        fitpage::fit_page(&data, "t", &lapshape_report::html::Scripts::Inline, None).unwrap();
    let mb = html.len() as f64 / 1e6;
    assert!(mb < 3.0, "{mb} MB");
    // Dominated by the buffers and the viewer, not by markup: the three position layers and the
    // faces alone are 4·12·n·4/3 bytes.
    assert!(html.len() as f64 > 4.0 * 12.0 * n as f64 * 4.0 / 3.0);
}

#[test]
fn cohort_ids_are_escaped_in_markup_links_and_file_names() {
    use lapshape::batch::{BatchSummary, Status, SubjectSummary};
    let d = tempfile::tempdir().unwrap();
    let batch = d.path().join("batch");
    let id = "a<b>&\"c d#1";
    let sub = batch.join(id);
    std::fs::create_dir_all(&sub).unwrap();
    let (files, fitted) = write_fit(d.path(), 2);
    std::fs::copy(&files.mesh, sub.join("fit.vtk")).unwrap();
    std::fs::copy(&files.report, sub.join("report.json")).unwrap();
    let report: Value =
        serde_json::from_str(&std::fs::read_to_string(&files.report).unwrap()).unwrap();
    let rep: lapshape::fit::FitReport = serde_json::from_value(report).unwrap();
    let row = |id: &str, status: Status| SubjectSummary {
        id: id.into(),
        status,
        reused: false,
        label: "binary".into(),
        group: "g<1>".into(),
        image: d.path().join("label.nii.gz").display().to_string(),
        qc: None,
        flags: rep.flags.clone(),
        error_kind: (status == Status::Failed).then(|| "invalid_image".into()),
        error: (status == Status::Failed).then(|| "<bad> image".into()),
        covariates: Default::default(),
    };
    let summary = BatchSummary {
        lapshape_version: "0".into(),
        manifest: "manifest.csv".into(),
        template: d.path().join("template.vtk").display().to_string(),
        dice_threshold: None,
        flag_counts: Default::default(),
        covariate_names: vec![],
        counts: Default::default(),
        subjects: vec![row(id, Status::Ok), row("broken", Status::Failed)],
    };
    std::fs::write(
        batch.join("summary.json"),
        serde_json::to_string(&summary).unwrap(),
    )
    .unwrap();
    let out = d.path().join("report");
    let w = lapshape_report::write_report(&batch, &out, &Options::default()).unwrap();
    assert_eq!(w.kind, "cohort");
    let index = std::fs::read_to_string(out.join("index.html")).unwrap();
    assert!(!index.contains("a<b>") && !index.contains("<bad>") && !index.contains("g<1>"));
    assert!(index.contains("a&lt;b&gt;&amp;&quot;c d#1"));
    let stem = lapshape_report::html::file_stem(id);
    assert!(!stem.contains(['<', '>', '&', '"', ' ', '#']));
    // The link is the percent-encoded file name, and that file exists.
    assert!(index.contains(&format!(
        "href=\"subjects/{}.html\"",
        lapshape_report::html::url_segment(&stem)
    )));
    let page = std::fs::read_to_string(out.join("subjects").join(format!("{stem}.html"))).unwrap();
    assert!(page.contains("<script src=\"../assets/three.min.js\">"));
    assert!(out.join("assets/three.min.js").is_file() && out.join("assets/viewer.js").is_file());
    assert_eq!(
        fitpage::layer_positions(&data_block(&page), "fitted")
            .unwrap()
            .len(),
        3 * fitted.n_vertices()
    );
    let png = std::fs::read(out.join("thumbs").join(format!("{stem}.png"))).unwrap();
    let img = lapshape_figures::render::RgbImage::from_png(&png).unwrap();
    assert_eq!(
        (img.width, img.height),
        (
            lapshape_report::cohort::THUMB_PX,
            lapshape_report::cohort::THUMB_PX
        )
    );
    // The failed subject has a row but no page.
    assert!(index.contains(">broken<") && !out.join("subjects/broken.html").exists());
}

#[test]
fn cohort_table_shows_each_qc_count_under_its_own_heading() {
    use lapshape::batch::summary::SubjectQc;
    use lapshape::batch::{BatchSummary, Status, SubjectSummary};
    let d = tempfile::tempdir().unwrap();
    let batch = d.path().join("batch");
    std::fs::create_dir_all(&batch).unwrap();
    let qc = SubjectQc {
        dice: 0.987,
        mean_surface_distance: 0.25,
        p95_surface_distance: 0.5,
        max_surface_distance: 1.5,
        mesh_to_mask_mean: 0.2,
        mask_to_mesh_mean: 0.3,
        self_intersecting_pairs: 2,
        flipped_faces: 17,
        folded_edges: 5,
        distorted_faces: 11,
        n_faces: 1000,
        placement_rotation_deg: 3.5,
        converged: true,
        stop_reason: "converged".into(),
        iterations: 41,
        seconds: 1.25,
    };
    let summary = BatchSummary {
        lapshape_version: "0".into(),
        manifest: "manifest.csv".into(),
        template: "template.vtk".into(),
        dice_threshold: None,
        flag_counts: Default::default(),
        covariate_names: vec![],
        counts: Default::default(),
        subjects: vec![SubjectSummary {
            id: "s1".into(),
            status: Status::Ok,
            reused: false,
            label: "binary".into(),
            group: "g".into(),
            image: "s1.nii.gz".into(),
            qc: Some(qc),
            flags: Default::default(),
            error_kind: None,
            error: None,
            covariates: Default::default(),
        }],
    };
    std::fs::write(
        batch.join("summary.json"),
        serde_json::to_string(&summary).unwrap(),
    )
    .unwrap();
    let out = d.path().join("report");
    lapshape_report::write_report(&batch, &out, &Options::default()).unwrap();
    let index = std::fs::read_to_string(out.join("index.html")).unwrap();
    // The headings in order, and the subject's cells' values in order.
    let between = |s: &str, open: &str, close: &str| -> Vec<String> {
        s.split(open)
            .skip(1)
            .map(|t| {
                let t = &t[t.find('>').unwrap() + 1..];
                t[..t.find(close).unwrap()].to_string()
            })
            .collect()
    };
    let thead =
        &index[index.find("<thead>").unwrap() + "<thead>".len()..index.find("</thead>").unwrap()];
    let heads = between(thead, "<th", "</th>");
    let tbody =
        &index[index.find("<tbody>").unwrap() + "<tbody>".len()..index.find("</tbody>").unwrap()];
    let cells = between(tbody, "<td", "</td>");
    assert_eq!(heads.len(), cells.len());
    let at = |h: &str| cells[heads.iter().position(|x| x == h).unwrap()].clone();
    assert_eq!(at("Dice"), "0.9870");
    assert_eq!(at("self-int."), "2");
    assert_eq!(at("flipped"), "17");
    assert_eq!(at("folded"), "5");
    assert_eq!(at("distorted"), "11");
    assert_eq!(at("iterations"), "41");
}
