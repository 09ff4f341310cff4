//! The cohort page of a `lapshape batch` output folder: one row per subject (thumbnail, status,
//! group, QC numbers, flags, time) in a table that sorts by any column and filters by text or
//! by raised flags, each row linking the subject's fit page; a histogram of each QC number.
//!
//! Layout of the report folder: `index.html`, `subjects/<id>.html` (fit pages),
//! `thumbs/<id>.png` (the fitted mesh coloured by displacement, lapshape-figures' renderer),
//! `assets/three.min.js` and `assets/viewer.js` (shared by the subject pages; classic scripts,
//! which load from `file://`). Ids are made file names by [`crate::html::file_stem`].

use std::fmt::Write as _;
use std::path::Path;

use lapshape::batch::summary::SubjectQc;
use lapshape::batch::{BatchSummary, Status};
use lapshape::error::{Error, Result};
use serde_json::json;

use crate::detect::{resolve, FitFiles};
use crate::html::{escape, file_stem, num, page, shared_scripts, url_segment, Scripts};
use crate::svg::histogram;
use crate::{fit, write_file, Options, Written};

/// A QC number of a subject.
type QcGetter = fn(&SubjectQc) -> f64;

/// Thumbnail size, pixels.
pub const THUMB_PX: u32 = 128;

/// Read `summary.json` of a batch folder.
pub fn read_summary(dir: &Path) -> Result<BatchSummary> {
    let p = dir.join("summary.json");
    let text = std::fs::read_to_string(&p).map_err(|e| Error::io(&p, e))?;
    serde_json::from_str(&text).map_err(|e| {
        Error::invalid_input(format!(
            "not a lapshape batch summary ({e}); give the folder `lapshape batch -o` wrote"
        ))
        .with_path(&p)
    })
}

/// Write the cohort report of batch folder `dir` into `out`.
pub fn write(dir: &Path, out: &Path, options: &Options) -> Result<Written> {
    let summary = read_summary(dir)?;
    let manifest_dir =
        resolve(&summary.manifest, &[dir]).and_then(|m| m.parent().map(|p| p.to_path_buf()));
    let mut bases: Vec<&Path> = vec![dir];
    if let Some(m) = &manifest_dir {
        bases.push(m);
    }
    let mut files = Vec::new();
    let mut notes = Vec::new();
    for (name, text) in shared_scripts() {
        let p = out.join("assets").join(name);
        write_file(&p, text.as_bytes())?;
        files.push(p);
    }
    let mut opts = options.clone();
    if opts.template.is_none() {
        opts.template = resolve(&summary.template, &bases);
    }
    let mut rows = String::new();
    let mut has_page = Vec::new();
    for s in &summary.subjects {
        let stem = file_stem(&s.id);
        let sub = dir.join(&s.id);
        let mut linked = false;
        if s.status == Status::Ok
            && sub.join("fit.vtk").is_file()
            && sub.join("report.json").is_file()
        {
            let ff = FitFiles {
                mesh: sub.join("fit.vtk"),
                report: sub.join("report.json"),
            };
            let mut o = opts.clone();
            o.image = resolve(&s.image, &bases);
            match fit::load(&ff, &o, &bases) {
                Ok(d) => {
                    let title = format!("{} — lapshape fit", s.id);
                    let html = fit::fit_page(
                        &d,
                        &title,
                        &Scripts::Beside("../assets".into()),
                        Some("../index.html"),
                    )?;
                    let p = out.join("subjects").join(format!("{stem}.html"));
                    write_file(&p, html.as_bytes())?;
                    files.push(p);
                    let t = out.join("thumbs").join(format!("{stem}.png"));
                    write_file(&t, &fit::render_thumbnail(&d, THUMB_PX)?)?;
                    files.push(t);
                    linked = true;
                    notes.extend(d.notes.iter().map(|n| format!("{}: {n}", s.id)));
                }
                Err(e) => notes.push(format!("{}: no page: {e}", s.id)),
            }
        }
        has_page.push(linked);
        let q = s.qc.as_ref();
        let f = |g: QcGetter| q.map(g).unwrap_or(f64::NAN);
        let cells: Vec<(f64, String)> = vec![
            (f(|q| q.dice), num(f(|q| q.dice), 4)),
            (
                f(|q| q.mean_surface_distance),
                num(f(|q| q.mean_surface_distance), 3),
            ),
            (
                f(|q| q.p95_surface_distance),
                num(f(|q| q.p95_surface_distance), 3),
            ),
            (
                f(|q| q.max_surface_distance),
                num(f(|q| q.max_surface_distance), 3),
            ),
            (
                f(|q| q.self_intersecting_pairs as f64),
                num(f(|q| q.self_intersecting_pairs as f64), 0),
            ),
            (
                f(|q| q.flipped_faces as f64),
                num(f(|q| q.flipped_faces as f64), 0),
            ),
            (
                f(|q| q.folded_edges as f64),
                num(f(|q| q.folded_edges as f64), 0),
            ),
            (
                f(|q| q.distorted_faces as f64),
                num(f(|q| q.distorted_faces as f64), 0),
            ),
            (
                f(|q| q.placement_rotation_deg),
                num(f(|q| q.placement_rotation_deg), 1),
            ),
            (
                f(|q| q.iterations as f64),
                num(f(|q| q.iterations as f64), 0),
            ),
            (f(|q| q.seconds), num(f(|q| q.seconds), 2)),
        ];
        let href = format!("subjects/{}.html", url_segment(&stem));
        let id_cell = if linked {
            format!("<a href=\"{}\">{}</a>", escape(&href), escape(&s.id))
        } else {
            escape(&s.id)
        };
        let thumb = if linked {
            format!("<a href=\"{}\"><img loading=\"lazy\" width=\"{THUMB_PX}\" height=\"{THUMB_PX}\" alt=\"\" src=\"thumbs/{}.png\"></a>", escape(&href), escape(&url_segment(&stem)))
        } else {
            String::new()
        };
        let flags = s.flags.raised.join(" ");
        let status = s.status.as_str();
        let cls = if s.status == Status::Failed {
            "failed"
        } else if flags.is_empty() {
            ""
        } else {
            "flagged"
        };
        let _ = write!(
            rows,
            "<tr class=\"{cls}\" data-flags=\"{}\"><td>{thumb}</td><td data-v=\"{}\">{id_cell}</td><td>{status}</td><td>{}</td>",
            escape(&flags), escape(&s.id), escape(&s.group)
        );
        for (v, text) in cells {
            let dv = if v.is_finite() {
                format!("{v}")
            } else {
                String::new()
            };
            let _ = write!(rows, "<td class=\"n\" data-v=\"{dv}\">{text}</td>");
        }
        let ftext = if s.status == Status::Failed {
            escape(&format!(
                "{}: {}",
                s.error_kind.clone().unwrap_or_default(),
                s.error.clone().unwrap_or_default()
            ))
        } else {
            s.flags
                .raised
                .iter()
                .map(|f| format!("<span class=\"flag\">{}</span>", escape(f)))
                .collect::<Vec<_>>()
                .join(" ")
        };
        let _ = writeln!(rows, "<td data-v=\"{}\">{ftext}</td></tr>", escape(&flags));
    }
    let heads = [
        "",
        "id",
        "status",
        "group",
        "Dice",
        "mean SD, mm",
        "p95 SD, mm",
        "max SD, mm",
        "self-int.",
        "flipped",
        "folded",
        "distorted",
        "rotation, °",
        "iterations",
        "time, s",
        "flags",
    ];
    let mut body = String::new();
    let ok = summary
        .subjects
        .iter()
        .filter(|s| s.status == Status::Ok)
        .count();
    let flagged = summary
        .subjects
        .iter()
        .filter(|s| !s.flags.raised.is_empty())
        .count();
    let _ = writeln!(
        body,
        "<h1>lapshape cohort: {}</h1>",
        escape(&dir.display().to_string())
    );
    let _ = writeln!(
        body,
        "<p class=\"summary\">{} subjects · {ok} fitted · {} failed · {flagged} with a raised flag · template {}</p>",
        summary.subjects.len(), summary.subjects.len() - ok, escape(&summary.template)
    );
    body.push_str("<div class=\"filters\"><label>filter <input id=\"filter\" type=\"search\" placeholder=\"id, group, flag…\"></label> <label><input id=\"only-flagged\" type=\"checkbox\"> only flagged or failed</label> <span id=\"shown\"></span></div>\n");
    body.push_str("<table id=\"cohort\" class=\"cohort\"><thead><tr>");
    for (k, h) in heads.iter().enumerate() {
        let cls = if k == 0 { "" } else { "sortable" };
        let _ = write!(
            body,
            "<th class=\"{cls}\" data-col=\"{k}\">{}</th>",
            escape(h)
        );
    }
    body.push_str("</tr></thead><tbody>\n");
    body.push_str(&rows);
    body.push_str("</tbody></table>\n<h2>QC distributions</h2><div class=\"plots\">");
    let qcs: Vec<_> = summary
        .subjects
        .iter()
        .filter_map(|s| s.qc.as_ref())
        .collect();
    let plots: [(&str, QcGetter); 7] = [
        ("Dice", |q| q.dice),
        ("mean surface distance, mm", |q| q.mean_surface_distance),
        ("p95 surface distance, mm", |q| q.p95_surface_distance),
        ("max surface distance, mm", |q| q.max_surface_distance),
        ("distorted faces", |q| q.distorted_faces as f64),
        ("placement rotation, °", |q| q.placement_rotation_deg),
        ("fit time, s", |q| q.seconds),
    ];
    for (name, g) in plots {
        body.push_str(&histogram(
            name,
            &qcs.iter().map(|q| g(q)).collect::<Vec<_>>(),
            12,
        ));
    }
    body.push_str("</div>\n");
    if !summary.flag_counts.is_empty() {
        body.push_str("<h2>Flags</h2><table><tbody>");
        for (k, v) in &summary.flag_counts {
            let _ = write!(
                body,
                "<tr class=\"{}\"><td>{}</td><td class=\"n\">{v}</td></tr>",
                if *v > 0 { "raised" } else { "" },
                escape(k)
            );
        }
        body.push_str("</tbody></table>\n");
    }
    if !notes.is_empty() {
        body.push_str("<h2>Notes</h2><ul>");
        for n in &notes {
            let _ = write!(body, "<li>{}</li>", escape(n));
        }
        body.push_str("</ul>\n");
    }
    body.push_str("<pre id=\"selftest\" class=\"hidden\"></pre>\n");
    let data = json!({"kind": "cohort", "n": summary.subjects.len(), "pages": has_page});
    let html = page(
        "lapshape cohort",
        &body,
        &data,
        &Scripts::Beside("assets".into()),
    );
    let index = out.join("index.html");
    write_file(&index, html.as_bytes())?;
    files.push(index.clone());
    Ok(Written {
        kind: "cohort",
        index,
        files,
        notes,
    })
}
