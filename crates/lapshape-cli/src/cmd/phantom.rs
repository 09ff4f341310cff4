//! `lapshape phantom c2|sphere|snowman -o M.vtk [--vertices K]`: write a generated shape.

use std::path::PathBuf;

use anyhow::Result;
use lapshape::io::mesh as mesh_io;
use lapshape::shapes::phantom;

use crate::outputs::{Kind, OutputPlan};

/// Which generated shape.
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum Shape {
    /// Genus-3 solid shaped like the C2 vertebra: body, dens, arch, two transverse foramina.
    C2,
    /// A sphere (icosphere).
    Sphere,
    /// A snowman: stacked spheres joined smoothly (genus 0).
    Snowman,
}

/// Arguments of `lapshape phantom`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The shape to generate.
    pub shape: Shape,
    /// Output mesh (format by extension).
    #[arg(short, long)]
    pub output: PathBuf,
    #[arg(
        long,
        default_value_t = 8000,
        allow_hyphen_values = true,
        value_parser = crate::ranges::count::<usize>(phantom::SPHERE_VERTEX_RANGE, "--vertices"),
        help = format!(
            "Approximate number of vertices. Valid range: c2 and snowman {}, sphere {} (the \
             nearest icosphere level).",
            phantom::VERTEX_RANGE,
            phantom::SPHERE_VERTEX_RANGE
        )
    )]
    pub vertices: usize,
    /// Replace the output if it exists.
    #[arg(long)]
    pub force: bool,
}

/// Check `vertices` against the shape's range ([`phantom::VERTEX_RANGE`] or
/// [`phantom::SPHERE_VERTEX_RANGE`]).
pub fn check_vertices(shape: Shape, vertices: usize) -> lapshape::Result<()> {
    let range = match shape {
        Shape::Sphere => phantom::SPHERE_VERTEX_RANGE,
        Shape::C2 | Shape::Snowman => phantom::VERTEX_RANGE,
    };
    range.check_count("--vertices", vertices as u64).map(|_| ())
}

/// Build the requested shape.
pub fn build(shape: Shape, vertices: usize) -> lapshape::Mesh {
    match shape {
        Shape::C2 => phantom::c2(vertices),
        Shape::Sphere => phantom::sphere(vertices),
        Shape::Snowman => phantom::snowman(vertices),
    }
}

/// Run `lapshape phantom`.
pub fn run(args: Args) -> Result<()> {
    check_vertices(args.shape, args.vertices)?;
    let mut plan = OutputPlan::new(&[], args.force);
    plan.file(&args.output, Kind::Mesh)?;
    let mesh = build(args.shape, args.vertices);
    let mut staging = plan.begin()?;
    staging.write(&args.output, |p| {
        mesh_io::write_mesh(p, &mesh, &mesh_io::PointData::default())
    })?;
    staging.commit()?;
    eprintln!(
        "wrote {} ({} vertices, {} faces)",
        args.output.display(),
        mesh.n_vertices(),
        mesh.n_faces()
    );
    Ok(())
}
