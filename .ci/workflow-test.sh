#!/usr/bin/env bash
# Workflow test: the Snakemake workflow (workflow/Snakefile, one `lapshape fit` job per subject
# plus `lapshape batch --summary-only`) and `lapshape batch` on the same synthetic manifest, with
# template landmarks, must write byte-identical meshes, byte-identical fitted landmarks and the
# same summary rows (all columns but the timings).
#
# Creates a venv with snakemake from PyPI, builds the binary and the cohort generator (example
# batch_cohort: 3 transformed C2 phantoms voxelised to NIfTI), runs both with 2 cores.
# Environment:
#   CARGO_TARGET_DIR    default <repo>/target
#   WORKFLOW_PROFILE    cargo profile of the binaries (default release; `test` = the binaries of the README's `cargo test --workspace --release`; .ci/run passes `test`
#                       to reuse the build of `cargo test --workspace`, which holds both)
#   WORKFLOW_VENV       reuse a venv there (created when it lacks snakemake)
#   SNAKEMAKE_VERSION   default 9.27.1
#   WORKFLOW_COHORT     "SUBJECTS VERTICES SPACING_MM" of the synthetic cohort (default "3 3000 0.5")
#   WORKFLOW_KEEP=1     keep the work folder (printed) for inspection
set -euo pipefail

ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
TARGET=${CARGO_TARGET_DIR:-$ROOT/target}
PROFILE=${WORKFLOW_PROFILE:-release}
WORK=$(mktemp -d "${TMPDIR:-/tmp}/lapshape-workflow.XXXXXX")
if [ "${WORKFLOW_KEEP:-0}" = 1 ]; then
    echo "work folder: $WORK"
else
    trap 'rm -rf "$WORK"' EXIT
fi
VENV=${WORKFLOW_VENV:-$WORK/venv}
SNAKEMAKE_VERSION=${SNAKEMAKE_VERSION:-9.27.1}
start=$(date +%s)

echo "== workflow-test: snakemake $SNAKEMAKE_VERSION in $VENV"
if [ ! -x "$VENV/bin/snakemake" ]; then
    if ! python3 -m venv "$VENV"; then
        # Debian/Ubuntu ship the venv module (ensurepip) separately.
        if command -v apt-get >/dev/null && [ "$(id -u)" = 0 ]; then
            echo "python3 -m venv failed: installing python3-venv"
            rm -rf "$VENV"
            apt-get install -y -qq python3-venv >/dev/null
            python3 -m venv "$VENV"
        else
            echo "workflow-test: python3 -m venv failed; install the venv module (Debian: apt-get install python3-venv)" >&2
            exit 1
        fi
    fi
    "$VENV/bin/pip" install --quiet --disable-pip-version-check "snakemake==$SNAKEMAKE_VERSION"
fi
"$VENV/bin/snakemake" --version
t_venv=$(date +%s)

echo "== workflow-test: building the binary and the cohort generator (profile $PROFILE)"
if [ "$PROFILE" = test ]; then
    # Exactly the build of `cargo test --workspace --release` (same targets, same features: a no-op right
    # after the tests). `cargo build --bin` alone would resolve the dependencies' features
    # without the dev-dependencies and recompile the library.
    (cd "$ROOT" && cargo test --workspace --release --locked --no-run --quiet)
else
    (cd "$ROOT" && cargo build --profile "$PROFILE" --locked --quiet -p lapshape-cli --bin lapshape && \
        cargo build --profile "$PROFILE" --locked --quiet -p lapshape --example batch_cohort)
fi
case "$PROFILE" in
    dev) OUTDIR=$TARGET/debug ;;
    test | bench) OUTDIR=$TARGET/release ;;
    *) OUTDIR=$TARGET/$PROFILE ;;
esac
BIN=$OUTDIR/lapshape
read -r n_subjects n_vertices spacing <<<"${WORKFLOW_COHORT:-3 3000 0.5}"
"$OUTDIR/examples/batch_cohort" "$WORK/cohort" "$n_subjects" "$n_vertices" "$spacing" >/dev/null
MANIFEST=$WORK/cohort/manifest.csv
TEMPLATE=$WORK/cohort/template.vtk
# Template landmarks in both accepted forms: vertex indices and a point attached to the
# template's surface (a face and barycentric weights).
LANDMARKS=$WORK/cohort/landmarks.csv
nv=$(grep -a -m1 '^POINTS ' "$TEMPLATE" | cut -d' ' -f2)
printf 'name,index\nfirst,0\nmiddle,%d\nlast,%d\n' $((nv / 2)) $((nv - 1)) > "$LANDMARKS"
printf 'snapped,1.5,-2.25,3\n' >> "$LANDMARKS"
t_build=$(date +%s)

cat > "$WORK/config.yaml" <<YAML
manifest: $MANIFEST
template: $TEMPLATE
outdir: $WORK/smk/results
lapshape: $BIN
fit_config: ""
landmarks: $LANDMARKS
label: binary
dice_threshold: 0.9
YAML

echo "== workflow-test: snakemake --cores 2"
mkdir -p "$WORK/smk"
"$VENV/bin/snakemake" -s "$ROOT/workflow/Snakefile" --configfile "$WORK/config.yaml" \
    --directory "$WORK/smk" --cores 2 --quiet rules
t_smk=$(date +%s)
echo "== workflow-test: lapshape batch --jobs 2"
"$BIN" batch --manifest "$MANIFEST" --template "$TEMPLATE" --landmarks "$LANDMARKS" \
    -o "$WORK/batch" --jobs 2
t_batch=$(date +%s)

fail=0
checks=0
ids=$(tail -n +2 "$MANIFEST" | cut -d, -f1)
for id in $ids; do
    for f in fit.vtk landmarks.csv; do
        checks=$((checks + 1))
        if cmp -s "$WORK/smk/results/$id/$f" "$WORK/batch/$id/$f"; then
            echo "same $f: $id"
        else
            echo "DIFFERENT $f: $id"; fail=1
            diff "$WORK/smk/results/$id/$f" "$WORK/batch/$id/$f" | head -8 || true
        fi
    done
done
# The fitted landmarks are the fitted mesh's vertices (vertex landmarks) or the same barycentric
# weights on the same face of the fitted mesh (the surface point): check them against the mesh,
# and that they are not the template's positions (the fit moved them).
checks=$((checks + 1))
python3 - "$WORK/batch" "$TEMPLATE" $ids <<'PY' || fail=1
import csv, struct, sys

def vtk_points(path):
    b = open(path, "rb").read()
    i = b.index(b"POINTS ")
    line_end = b.index(b"\n", i)
    n = int(b[i:line_end].split()[1])
    if b"BINARY" in b[:i]:
        raw = b[line_end + 1: line_end + 1 + 24 * n]
        xs = struct.unpack(f">{3 * n}d", raw)
    else:
        xs = [float(v) for v in b[line_end + 1:].split()[: 3 * n]]
    return [tuple(xs[3 * k: 3 * k + 3]) for k in range(n)]

def vtk_faces(path):
    b = open(path, "rb").read()
    i = b.index(b"POLYGONS ")
    line_end = b.index(b"\n", i)
    n, size = (int(v) for v in b[i:line_end].split()[1:3])
    if b"BINARY" in b[:i]:
        xs = struct.unpack(f">{size}i", b[line_end + 1: line_end + 1 + 4 * size])
    else:
        xs = [int(v) for v in b[line_end + 1:].split()[:size]]
    return [tuple(xs[4 * k + 1: 4 * k + 4]) for k in range(n)]

def at(pts, faces, r):
    if not r.get("face"):
        return pts[int(r["index"])]
    w = [float(r[k]) for k in ("w0", "w1", "w2")]
    corners = [pts[v] for v in faces[int(r["face"])]]
    return tuple(sum(wk * c[axis] for wk, c in zip(w, corners)) for axis in range(3))

out, template, ids = sys.argv[1], sys.argv[2], sys.argv[3:]
tpl = vtk_points(template)
for sid in ids:
    pts = vtk_points(f"{out}/{sid}/fit.vtk")
    rows = list(csv.DictReader(open(f"{out}/{sid}/landmarks.csv", newline="")))
    if [r["name"] for r in rows] != ["first", "middle", "last", "snapped"]:
        sys.exit(f"{sid}: landmark names {[r['name'] for r in rows]}")
    faces = vtk_faces(f"{out}/{sid}/fit.vtk")
    if not rows[3].get("face") or any(r.get("face") for r in rows[:3]):
        sys.exit(f"{sid}: the point landmark should be the one surface point")
    for r in rows:
        got = (float(r["x"]), float(r["y"]), float(r["z"]))
        want = at(pts, faces, r)
        if max(abs(a - b) for a, b in zip(got, want)) > 1e-9:
            sys.exit(f"{sid}: landmark {r['name']} at {got}, its fitted point at {want}")
    if all(at(pts, faces, r) == at(tpl, faces, r) for r in rows):
        sys.exit(f"{sid}: the landmarks did not move")
print(f"landmarks = fitted vertices and surface point: {len(ids)} subjects")
PY
checks=$((checks + 1))
python3 - "$WORK/smk/results/summary.csv" "$WORK/batch/summary.csv" <<'PY' || fail=1
import csv, sys
a, b = ([r for r in csv.DictReader(open(p, newline=""))] for p in sys.argv[1:3])
# Both read the numbers back from the same report.json bytes, so everything but the wall time
# must agree exactly (the meshes and landmarks themselves are compared byte by byte above).
ok = len(a) == len(b) and a and all(
    ra.keys() == rb.keys() and all(ra[k] == rb[k] for k in ra if k != "seconds")
    for ra, rb in zip(a, b))
if not ok:
    sys.exit(f"summaries differ:\n{a}\n{b}")
if any(r["status"] != "ok" for r in a):
    sys.exit(f"not every subject fitted:\n{a}")
print(f"same summary rows: {len(a)} subjects, all columns but seconds")
PY
end=$(date +%s)
echo "workflow-test: $((end - start)) s (venv $((t_venv - start)) s, build+cohort $((t_build - t_venv)) s, snakemake $((t_smk - t_build)) s, batch $((t_batch - t_smk)) s)"
if [ "$fail" = 0 ]; then
    echo "$checks passed, 0 failed"
else
    echo "some of $checks checks failed"; exit 1
fi
