# Configuration of workflow/Snakefile (paths relative to the folder snakemake runs in).
manifest: cohort/manifest.csv     # CSV: id,image[,label,group,covariates...]
template: cohort/template.vtk     # template mesh (closed manifold)
outdir: results                   # OUT/<id>/fit.vtk ..., OUT/summary.csv
lapshape: lapshape                # the lapshape binary (a path, or a name on PATH)
fit_config: ""                    # fit parameters (TOML), "" for the defaults
landmarks: ""                     # template landmarks CSV, "" for none
label: binary                     # label selector of rows without a label value (binary: refuse multi-label images)
dice_threshold: 0.9               # flag fits below this Dice in the summary
