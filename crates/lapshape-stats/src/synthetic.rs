//! Synthetic cohorts with known truth, for the tests, the calibration and the benchmark: smooth
//! Gaussian random fields on a mesh and the responses built from them.
//!
//! A smooth field is white noise convolved with a Gaussian kernel of the given full width at half
//! maximum (Euclidean distance between vertices, cut at 3σ), each row of the kernel scaled so the
//! field has unit variance at every vertex.

use faer::Mat;
use glam::DVec3;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

/// A smoothing kernel on a set of vertices.
#[derive(Debug, Clone)]
pub struct SmoothKernel {
    rows: Vec<Vec<(u32, f64)>>,
}

impl SmoothKernel {
    /// The kernel of full width at half maximum `fwhm` on `positions`.
    pub fn new(positions: &[DVec3], fwhm: f64) -> Self {
        let sigma = fwhm / (8.0 * std::f64::consts::LN_2).sqrt();
        let cut2 = (3.0 * sigma).powi(2);
        let rows = positions
            .iter()
            .map(|p| {
                let mut r: Vec<(u32, f64)> = positions
                    .iter()
                    .enumerate()
                    .filter_map(|(j, q)| {
                        let d2 = p.distance_squared(*q);
                        (d2 <= cut2).then(|| (j as u32, (-d2 / (2.0 * sigma * sigma)).exp()))
                    })
                    .collect();
                let norm = r.iter().map(|(_, w)| w * w).sum::<f64>().sqrt();
                r.iter_mut().for_each(|(_, w)| *w /= norm);
                r
            })
            .collect();
        SmoothKernel { rows }
    }

    /// Number of vertices.
    pub fn len(&self) -> usize {
        self.rows.len()
    }

    /// Whether there is no vertex.
    pub fn is_empty(&self) -> bool {
        self.rows.is_empty()
    }

    /// One unit-variance smooth field from `rng`.
    pub fn field(&self, rng: &mut ChaCha8Rng) -> Vec<f64> {
        let white: Vec<f64> = (0..self.rows.len())
            .map(|_| StandardNormal.sample(rng))
            .collect();
        self.rows
            .iter()
            .map(|r| r.iter().map(|&(j, w)| w * white[j as usize]).sum())
            .collect()
    }
}

/// A deterministic generator for subject `i` of cohort `seed`.
pub fn subject_rng(seed: u64, i: usize) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(i as u64);
    rng
}

/// Responses (n × V·dim) whose value for subject i, vertex v, component c is
/// `signal(i, v, c)` + `noise_sd` × a smooth unit-variance field (independent per subject and
/// component).
pub fn responses(
    kernel: &SmoothKernel,
    n: usize,
    dim: usize,
    noise_sd: f64,
    seed: u64,
    signal: impl Fn(usize, usize, usize) -> f64,
) -> Mat<f64> {
    let nv = kernel.len();
    let mut data = Mat::<f64>::zeros(n, nv * dim);
    for i in 0..n {
        let mut rng = subject_rng(seed, i);
        for c in 0..dim {
            let f = kernel.field(&mut rng);
            for v in 0..nv {
                data[(i, v * dim + c)] = signal(i, v, c) + noise_sd * f[v];
            }
        }
    }
    data
}

/// A generated two-group study on disk (see [`write_phantom_study`]).
#[derive(Debug, Clone)]
pub struct PhantomStudy {
    /// The template mesh (`template.vtk`).
    pub template: std::path::PathBuf,
    /// The batch manifest (`manifest.csv`: `id,image,label,group,age`).
    pub manifest: std::path::PathBuf,
    /// The truth (`truth.vtk`): the template with point data `planted_normal_mm` (the group
    /// difference along the outward normal) and `patch` (1 where it is non-zero).
    pub truth: std::path::PathBuf,
    /// Template vertices inside the planted patch.
    pub patch: Vec<bool>,
    /// Each subject's true surface (`truth/sub-XX.vtk`, in manifest order): the template's
    /// vertices where that subject has them, in the template's vertex order and world
    /// coordinates, with point data `planted_normal_mm` (the group difference this subject
    /// carries: the study's for group `b`, 0 for group `a`) and `variation_normal_mm` (its own
    /// smooth variation), both along the template's outward normal before the pose. The
    /// known map of every subject, for `lapshape eval --truth`.
    pub subject_truths: Vec<std::path::PathBuf>,
}

/// Valid subjects per group of [`write_phantom_study`].
pub const PER_GROUP_RANGE: lapshape::params::Range = lapshape::params::Range::count(2, 500);
/// Valid template vertex counts of [`write_phantom_study`].
pub const STUDY_VERTICES_RANGE: lapshape::params::Range =
    lapshape::params::Range::count(500, 50_000);
/// Valid voxel spacings of [`write_phantom_study`] (mm).
pub const STUDY_SPACING_RANGE: lapshape::params::Range =
    lapshape::params::Range::closed(0.1, 2.0).unit("mm");
/// Valid stretches of [`write_phantom_study`] (the largest relative change of an axis).
pub const STRETCH_RANGE: lapshape::params::Range = lapshape::params::Range::closed(0.0, 0.5);
/// Valid bump heights of [`write_phantom_study`] (mm, signed: negative is inward).
pub const BUMP_RANGE: lapshape::params::Range =
    lapshape::params::Range::closed(-3.0, 3.0).unit("mm");

/// Options of [`write_phantom_study`].
#[derive(Debug, Clone)]
pub struct PhantomStudyOptions {
    /// Subjects per group.
    pub per_group: usize,
    /// Approximate template vertex count.
    pub template_vertices: usize,
    /// Voxel spacing of the images (mm).
    pub spacing: f64,
    /// Height of the planted bump of group `b` along the outward normal (mm).
    pub bump_mm: f64,
    /// Radius of the planted patch (mm).
    pub patch_radius_mm: f64,
    /// SD of each subject's own smooth normal variation (mm).
    pub variation_mm: f64,
    /// FWHM of that variation (mm).
    pub variation_fwhm_mm: f64,
    /// Largest rotation of a subject's pose (degrees) and translation (mm).
    pub pose: (f64, f64),
    /// Largest relative change of each axis of a subject's own stretch: every subject is scaled
    /// by factors drawn from [1 − s, 1 + s] along three random orthogonal axes through the
    /// template's centroid, after its normal offsets and before its pose (0: none).
    pub stretch: f64,
    /// Seed.
    pub seed: u64,
}

impl Default for PhantomStudyOptions {
    fn default() -> Self {
        PhantomStudyOptions {
            per_group: 10,
            template_vertices: 1500,
            spacing: 0.5,
            bump_mm: 1.5,
            patch_radius_mm: 7.0,
            variation_mm: 0.3,
            variation_fwhm_mm: 10.0,
            pose: (8.0, 2.0),
            stretch: 0.0,
            seed: 0,
        }
    }
}

/// Write a two-group study of the genus-3 C2 phantom into `dir`: the template, one label image
/// per subject and a batch manifest. Every subject is the template displaced along its outward
/// normals by its own smooth random field (SD `variation_mm`); group `b` adds a smooth bump
/// (height `bump_mm`, cos² profile of radius `patch_radius_mm`) around the template's most
/// anterior vertex (largest y); then, with `stretch`, a random anisotropic scale; then a
/// random rigid pose. `age` is a covariate with no effect.
/// Each subject's true surface, in the template's vertex order, goes to `truth/sub-XX.vtk`.
/// Deterministic for a seed.
pub fn write_phantom_study(
    dir: &std::path::Path,
    o: &PhantomStudyOptions,
) -> lapshape::error::Result<PhantomStudy> {
    use lapshape::error::Error;
    use lapshape::io::mesh::{self as mesh_io, PointData};
    use lapshape::mesh::Mesh;
    use rand::RngExt;

    PER_GROUP_RANGE.check_count("--per-group", o.per_group as u64)?;
    STUDY_VERTICES_RANGE.check_count("--vertices", o.template_vertices as u64)?;
    STUDY_SPACING_RANGE.check("--spacing", o.spacing)?;
    BUMP_RANGE.check("--bump", o.bump_mm)?;
    STRETCH_RANGE.check("--stretch", o.stretch)?;
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    let template = lapshape::shapes::phantom::c2(o.template_vertices);
    let pos = template.positions().to_vec();
    let normals = template.vertex_normals();
    let centre_v = (0..pos.len())
        .max_by(|&a, &b| pos[a].y.total_cmp(&pos[b].y))
        .expect("the phantom has vertices");
    let planted: Vec<f64> = pos
        .iter()
        .map(|p| {
            let d = p.distance(pos[centre_v]);
            if d < o.patch_radius_mm {
                o.bump_mm
                    * (std::f64::consts::FRAC_PI_2 * d / o.patch_radius_mm)
                        .cos()
                        .powi(2)
            } else {
                0.0
            }
        })
        .collect();
    // Where anything is planted, outward or inward (a negative bump).
    let patch: Vec<bool> = planted.iter().map(|&x| x != 0.0).collect();
    let template_path = dir.join("template.vtk");
    mesh_io::write_mesh(&template_path, &template, &PointData::default())?;
    let truth_path = dir.join("truth.vtk");
    mesh_io::write_mesh(
        &truth_path,
        &template,
        &PointData::default()
            .with_scalars("planted_normal_mm", planted.clone())
            .with_scalars(
                "patch",
                patch.iter().map(|&b| f64::from(u8::from(b))).collect(),
            ),
    )?;
    let kernel = SmoothKernel::new(&pos, o.variation_fwhm_mm);
    let centroid = pos.iter().sum::<DVec3>() / pos.len() as f64;
    let mut manifest = String::from("id,image,label,group,age\n");
    let truth_dir = dir.join("truth");
    std::fs::create_dir_all(&truth_dir).map_err(|e| Error::io(&truth_dir, e))?;
    let mut subject_truths = Vec::with_capacity(2 * o.per_group);
    for i in 0..2 * o.per_group {
        let group_b = i % 2 == 1;
        let mut rng = subject_rng(o.seed, i);
        let field = kernel.field(&mut rng);
        let axis = DVec3::new(
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
        )
        .normalize_or(DVec3::Z);
        let angle = rng.random_range(-o.pose.0..=o.pose.0).to_radians();
        let shift = DVec3::new(
            rng.random_range(-o.pose.1..=o.pose.1),
            rng.random_range(-o.pose.1..=o.pose.1),
            rng.random_range(-o.pose.1..=o.pose.1),
        );
        let age: f64 = rng.random_range(40.0..80.0);
        let rot = glam::DMat3::from_axis_angle(axis, angle);
        // The stretch is drawn after everything else, so a study without it is the same study.
        let stretch = if o.stretch > 0.0 {
            let q = glam::DQuat::from_xyzw(
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
            );
            // Any unit quaternion is a frame; a draw too near zero to normalise keeps the axes.
            let frame = if q.length() > 1e-6 {
                glam::DMat3::from_quat(q.normalize())
            } else {
                glam::DMat3::IDENTITY
            };
            let k = glam::DVec3::new(
                rng.random_range(1.0 - o.stretch..=1.0 + o.stretch),
                rng.random_range(1.0 - o.stretch..=1.0 + o.stretch),
                rng.random_range(1.0 - o.stretch..=1.0 + o.stretch),
            );
            frame * glam::DMat3::from_diagonal(k) * frame.transpose()
        } else {
            glam::DMat3::IDENTITY
        };
        let variation: Vec<f64> = field.iter().map(|f| o.variation_mm * f).collect();
        let carried: Vec<f64> = if group_b {
            planted.clone()
        } else {
            vec![0.0; pos.len()]
        };
        let moved: Vec<DVec3> = (0..pos.len())
            .map(|v| {
                let p = pos[v] + (variation[v] + carried[v]) * normals[v];
                centroid + rot * (stretch * (p - centroid)) + shift
            })
            .collect();
        let mesh = Mesh::new(moved, template.faces().to_vec())?;
        let grid = lapshape::voxelize::grid_around(&mesh, o.spacing, 3.0)?;
        let mask = lapshape::voxelize::voxelize(&mesh, grid.dims, grid.affine)?;
        let id = format!("sub-{:02}", i + 1);
        let name = format!("{id}.nii.gz");
        lapshape::io::image::write_image(&dir.join(&name), &mask)?;
        let truth_i = truth_dir.join(format!("{id}.vtk"));
        mesh_io::write_mesh(
            &truth_i,
            &mesh,
            &PointData::default()
                .with_scalars("planted_normal_mm", carried)
                .with_scalars("variation_normal_mm", variation),
        )?;
        subject_truths.push(truth_i);
        manifest.push_str(&format!(
            "{id},{name},1,{},{age:.1}\n",
            if group_b { "b" } else { "a" }
        ));
    }
    let manifest_path = dir.join("manifest.csv");
    lapshape::io::write_atomic(&manifest_path, |w| {
        w.write_all(manifest.as_bytes())
            .map_err(|e| Error::io(&manifest_path, e))
    })?;
    Ok(PhantomStudy {
        template: template_path,
        manifest: manifest_path,
        truth: truth_path,
        patch,
        subject_truths,
    })
}
