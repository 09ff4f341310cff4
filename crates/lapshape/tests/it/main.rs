//! The library's integration tests, one test binary (one link of the library instead of one
//! per file). Each module is one former test file, named `<stage>_<what>`; shared builders are
//! in `support/`. Run one module with `cargo test -p lapshape --test it MODULE`.
//!
//! Two tests stay their own binaries: `robust_memory` (re-runs its binary per input to measure a
//! fresh process's peak memory) and `mesh_core_self_intersection_cache` (a counting global
//! allocator, which would count the other tests' allocations here).

mod support;

// meshes: validity, genus, quality, self-intersections; mesh readers and writers
mod mesh_core;
mod mesh_core_quality;
mod mesh_core_self_intersections;
mod mesh_io;
mod mesh_io_fuzz;

// geometry: voxelisation, marching cubes, the phantom, distance transform
mod geom_distance;
mod geom_marching;
mod geom_phantom;
mod geom_voxelize;

// images: readers and writers
mod image_io;

// the fit: placement, boundary, guard, schedule, the loop, QC flags; Table 1; real VerSe data
mod fit_crease;
mod fit_determinism;
mod fit_errors;
mod fit_placement;
mod fit_qc_flags;
mod fit_reference;
mod fit_simple;
mod fit_sliding;
mod fit_surface;
mod fit_table1;
mod fit_verse;

// evaluation: Dice, surface distance, correspondence, synth, the paper's experiments
mod eval_measures;
mod eval_synth;

// templates: one label, remeshing, group
mod template_group;
mod template_phantom;
mod template_remesh;
mod template_verse;

// batches: manifests, resume
mod batch_resume;

// malformed input, resource limits, parameters
mod robust_fit_geometry;
mod robust_image_readers;
mod robust_mesh_readers;
mod robust_params;
mod robust_text_readers;
