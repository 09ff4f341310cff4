//! `lapshape info FILE [--json]`: describe a mesh or an image.

use std::path::PathBuf;

use anyhow::Result;
use lapshape::image::{label, orientation};
use lapshape::io::{self, image as image_io, mesh as mesh_io};
use lapshape::mesh::{checks, quality};
use serde_json::{json, Value};

/// Arguments of `lapshape info`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// A mesh (.vtk .ply .obj .stl .off) or an image (.nii .nii.gz .nrrd .nhdr .mha .mhd).
    pub file: PathBuf,
    /// Print JSON instead of text.
    #[arg(long)]
    pub json: bool,
}

/// Run `lapshape info`.
pub fn run(args: Args) -> Result<()> {
    let value = describe(&args.file)?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&value)?);
    } else {
        print_text(&value, 0);
    }
    Ok(())
}

/// Describe `path` as a JSON value (also used by `demo`).
pub fn describe(path: &std::path::Path) -> Result<Value> {
    if io::is_image_path(path) {
        describe_image(path)
    } else {
        describe_mesh(path)
    }
}

fn describe_mesh(path: &std::path::Path) -> Result<Value> {
    let file = mesh_io::read_mesh_with(path, &io::ReadLimits::default())?;
    for w in &file.warnings {
        eprintln!("lapshape: warning: {}: {w}", path.display());
    }
    Ok(mesh_value(path, &file.mesh))
}

/// The `info` description of a mesh already in memory.
pub fn mesh_value(path: &std::path::Path, mesh: &lapshape::Mesh) -> Value {
    let report = checks::analyze(mesh);
    let edges = quality::edge_stats(mesh);
    let bbox = mesh.bounding_box();
    json!({
        "file": path.display().to_string(),
        "kind": "mesh",
        "bounding_box_mm": bbox.map(|(lo, hi)| json!({
            "min": [lo.x, lo.y, lo.z], "max": [hi.x, hi.y, hi.z],
            "size": [hi.x - lo.x, hi.y - lo.y, hi.z - lo.z],
        })),
        "topology": report,
        "edge_length_mm": edges,
    })
}

fn describe_image(path: &std::path::Path) -> Result<Value> {
    let file = image_io::read_image(path)?;
    let vol = &file.volume;
    let aff = vol.affine();
    let rows: Vec<[f64; 4]> = (0..4)
        .map(|r| {
            let row = aff.row(r);
            [row.x, row.y, row.z, row.w]
        })
        .collect();
    let sp = vol.spacing();
    let labels = label::label_stats(vol);
    Ok(json!({
        "file": path.display().to_string(),
        "kind": "image",
        "dims": vol.dims(),
        "spacing_mm": [sp.x, sp.y, sp.z],
        "voxel_volume_mm3": vol.voxel_volume(),
        "affine_voxel_to_ras_mm": rows,
        "orientation": orientation::axcodes(&aff),
        "format": file.meta.format.name(),
        "datatype": file.meta.datatype,
        "big_endian": file.meta.big_endian,
        "affine_source": file.meta.affine_source,
        "header": file.meta.header.iter().map(|(k, v)| json!([k, v])).collect::<Vec<_>>(),
        "continuous_values": labels.continuous,
        "nonzero_voxels": labels.nonzero_voxels,
        "nonzero_volume_mm3": labels.nonzero_volume_mm3,
        "labels": labels.labels.iter().map(|l| json!({
            "value": l.value, "voxels": l.voxels, "volume_mm3": l.volume_mm3,
        })).collect::<Vec<_>>(),
    }))
}

fn print_text(v: &Value, indent: usize) {
    let pad = " ".repeat(indent);
    match v {
        Value::Object(map) => {
            for (k, val) in map {
                match val {
                    Value::Object(_) => {
                        println!("{pad}{k}:");
                        print_text(val, indent + 2);
                    }
                    Value::Array(items) if items.iter().any(|i| i.is_object()) => {
                        println!("{pad}{k}:");
                        for item in items {
                            println!("{pad}  - {}", inline(item));
                        }
                    }
                    _ => println!("{pad}{k}: {}", inline(val)),
                }
            }
        }
        other => println!("{pad}{}", inline(other)),
    }
}

fn inline(v: &Value) -> String {
    match v {
        Value::Number(n) => match n.as_f64() {
            Some(f) if n.is_f64() => format_float(f),
            _ => n.to_string(),
        },
        Value::String(s) => s.clone(),
        Value::Array(items) => format!(
            "[{}]",
            items.iter().map(inline).collect::<Vec<_>>().join(", ")
        ),
        Value::Object(map) => map
            .iter()
            .map(|(k, v)| format!("{k}={}", inline(v)))
            .collect::<Vec<_>>()
            .join(" "),
        other => other.to_string(),
    }
}

fn format_float(f: f64) -> String {
    if f == f.trunc() && f.abs() < 1e15 {
        format!("{f:.1}")
    } else if f.abs() >= 1e-3 && f.abs() < 1e7 {
        let s = format!("{f:.6}");
        s.trim_end_matches('0').to_string()
    } else {
        format!("{f:.6e}")
    }
}
