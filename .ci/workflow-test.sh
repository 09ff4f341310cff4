#!/usr/bin/env bash
# Workflow test: the Snakemake workflow (workflow/Snakefile, one `lapshape fit` job per subject
# plus `lapshape batch --summary-only`) and `lapshape batch` on the same synthetic manifest must
# write byte-identical meshes and the same summary rows (all columns but the timings).
#
# Creates a venv with snakemake from PyPI, builds the release binary and the cohort generator
# (example batch_cohort: 3 transformed C2 phantoms voxelised to NIfTI), runs both with 2 cores.
# Environment: CARGO_TARGET_DIR (default: <repo>/target), WORKFLOW_VENV (reuse a venv there),
# SNAKEMAKE_VERSION (default 9.27.1).
set -euo pipefail

ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
TARGET=${CARGO_TARGET_DIR:-$ROOT/target}
WORK=$(mktemp -d "${TMPDIR:-/tmp}/lapshape-workflow.XXXXXX")
trap 'rm -rf "$WORK"' EXIT
VENV=${WORKFLOW_VENV:-$WORK/venv}
SNAKEMAKE_VERSION=${SNAKEMAKE_VERSION:-9.27.1}
start=$(date +%s)

echo "== workflow-test: snakemake $SNAKEMAKE_VERSION in $VENV"
if [ ! -x "$VENV/bin/snakemake" ]; then
    python3 -m venv "$VENV"
    "$VENV/bin/pip" install --quiet --disable-pip-version-check "snakemake==$SNAKEMAKE_VERSION"
fi
"$VENV/bin/snakemake" --version

echo "== workflow-test: building the release binary and the cohort generator"
(cd "$ROOT" && cargo build --release --quiet -p lapshape-cli && \
    cargo build --release --quiet -p lapshape --example batch_cohort)
BIN=$TARGET/release/lapshape
"$TARGET/release/examples/batch_cohort" "$WORK/cohort" 3 3000 0.5 >/dev/null
MANIFEST=$WORK/cohort/manifest.csv
TEMPLATE=$WORK/cohort/template.vtk

cat > "$WORK/config.yaml" <<YAML
manifest: $MANIFEST
template: $TEMPLATE
outdir: $WORK/smk/results
lapshape: $BIN
fit_config: ""
landmarks: ""
label: nonzero
dice_threshold: 0.9
YAML

echo "== workflow-test: snakemake --cores 2"
mkdir -p "$WORK/smk"
"$VENV/bin/snakemake" -s "$ROOT/workflow/Snakefile" --configfile "$WORK/config.yaml" \
    --directory "$WORK/smk" --cores 2 --quiet rules
echo "== workflow-test: lapshape batch --jobs 2"
"$BIN" batch --manifest "$MANIFEST" --template "$TEMPLATE" -o "$WORK/batch" --jobs 2

fail=0
ids=$(tail -n +2 "$MANIFEST" | cut -d, -f1)
for id in $ids; do
    if cmp -s "$WORK/smk/results/$id/fit.vtk" "$WORK/batch/$id/fit.vtk"; then
        echo "same mesh: $id"
    else
        echo "DIFFERENT mesh: $id"; fail=1
    fi
done
python3 - "$WORK/smk/results/summary.csv" "$WORK/batch/summary.csv" <<'PY' || fail=1
import csv, sys
a, b = ([r for r in csv.DictReader(open(p, newline=""))] for p in sys.argv[1:3])
# Numbers to 1e-12 (both read them back from report.json, so they should agree exactly); the
# meshes themselves are compared byte by byte.
def same(x, y):
    try:
        fx, fy = float(x), float(y)
        return abs(fx - fy) <= 1e-12 * max(1.0, abs(fx))
    except ValueError:
        return x == y
ok = len(a) == len(b) and a and all(
    ra.keys() == rb.keys() and all(same(ra[k], rb[k]) for k in ra if k != "seconds")
    for ra, rb in zip(a, b))
if not ok:
    sys.exit(f"summaries differ:\n{a}\n{b}")
print(f"same summary rows: {len(a)} subjects, all columns but seconds (numbers to 1e-12)")
PY
n=$(echo "$ids" | wc -w)
echo "workflow-test: $(( $(date +%s) - start )) s"
if [ "$fail" = 0 ]; then echo "$((n + 1)) passed, 0 failed"; else echo "0 passed, 1 failed"; exit 1; fi
