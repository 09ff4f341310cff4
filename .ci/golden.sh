#!/usr/bin/env bash
# Golden outputs: a fixed set of runs of the `lapshape` binary whose outputs must stay
# byte-identical across refactors (meshes, landmark files, images; JSON reports and CSV/markdown
# tables equal apart from timings). `record` writes the checksums to .ci/golden.sha256; `check`
# recomputes them and lists every file that differs.
#
# The runs: the six cases of the paper's Table 1 (C2 phantom, 3000 vertices, 0.4 mm, each case
# fitted and evaluated against its truth), a template from the shipped VerSe scan (label 20,
# 3000 vertices, with landmarks) fitted to three other levels (16, 19, 24), a batch of three
# VerSe subjects, and the demo at 3000 vertices and 0.4 mm.
#
# Floating-point results depend on the CPU's vector units (the solver dispatches at run time), so
# the checksums hold for one machine type: record and check on the same machine.
#
# Usage: .ci/golden.sh record|check [LAPSHAPE_BINARY]   (default: target/release/lapshape, built)
# Environment: GOLDEN_KEEP=1 keeps the work folder (printed).
set -euo pipefail

ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
MODE=${1:-}
if [ "$MODE" != record ] && [ "$MODE" != check ]; then
    echo "usage: $0 record|check [LAPSHAPE_BINARY]" >&2
    exit 2
fi
BIN=${2:-}
[ -n "$BIN" ] && BIN=$(realpath "$BIN")
if [ -z "$BIN" ]; then
    (cd "$ROOT" && cargo build --release --locked -p lapshape-cli -q)
    BIN=$ROOT/target/release/lapshape
fi
SUMS=$ROOT/.ci/golden.sha256
WORK=$(mktemp -d "${TMPDIR:-/tmp}/lapshape-golden.XXXXXX")
if [ "${GOLDEN_KEEP:-0}" = 1 ]; then
    echo "work folder: $WORK"
else
    trap 'rm -rf "$WORK"' EXIT
fi
SEG=$ROOT/data/verse004-thoracolumbar/sub-verse004_seg-vert_msk.nii.gz
start=$(date +%s)
cd "$WORK"
run() { "$BIN" "$@" >>log.txt 2>&1 || { echo "failed: lapshape $*" >&2; tail -20 log.txt >&2; exit 1; }; }

# Table 1: cases 1–6 (scale; scale per axis; with a 10° + 10° rotation).
run phantom c2 --vertices 3000 -o c2.vtk
i=0
for spec in "1.3,1.3,1.3|" "0.7,0.7,0.7|" "1.5,1.3,1.1|" "0.5,0.7,0.9|" \
    "1.5,1.3,1.1|x=10,y=10" "0.5,0.7,0.9|x=10,y=10"; do
    i=$((i + 1))
    scale=${spec%|*}
    rot=${spec#*|}
    if [ -n "$rot" ]; then
        run synth --mesh c2.vtk -o case$i --scale "$scale" --rotate "$rot" --spacing 0.4
    else
        run synth --mesh c2.vtk -o case$i --scale "$scale" --spacing 0.4
    fi
    run fit --template c2.vtk --image case$i/label.nii.gz -o case$i/fit.vtk
    run eval --mesh case$i/fit.vtk --image case$i/label.nii.gz --template c2.vtk \
        --truth case$i/truth.vtk --json case$i/eval.json
done

# VerSe: a template of L1 (label 20), fitted to T9, T12 and L5 with three template landmarks.
run template --image "$SEG" --label 20 --vertices 3000 --genus 1 -o t20.vtk
printf 'name,index\nfirst,0\nmiddle,1500\nlast,2999\n' >lm.csv
for l in 16 19 24; do
    run fit --template t20.vtk --image "$SEG" --label $l --landmarks lm.csv -o verse$l.vtk
done

# A batch of three VerSe subjects.
printf 'id,image,label\nt9,%s,16\nt12,%s,19\nl5,%s,24\n' "$SEG" "$SEG" "$SEG" >cohort.csv
run batch --manifest cohort.csv --template t20.vtk --landmarks lm.csv -o batch --jobs 2 --quiet

# The demo (the paper experiment) at a smaller size.
run demo -o demo --vertices 3000 --spacing 0.4

# Checksums: JSON without timing keys, CSV without timing columns, markdown without timing
# rows; every other file as its bytes.
python3 - "$WORK" >sums.txt <<'EOF'
import csv, hashlib, io, json, os, re, sys
root = sys.argv[1]
TIMING = re.compile(r"(seconds|_ms$|^ms$|wall|timings|elapsed|time)", re.I)
def strip(v):
    if isinstance(v, dict):
        return {k: strip(x) for k, x in v.items() if not TIMING.search(k)}
    if isinstance(v, list):
        return [strip(x) for x in v]
    return v
def digest(path):
    data = open(path, "rb").read()
    name = os.path.basename(path)
    if name.endswith(".json"):
        doc = strip(json.loads(data))
        if name == "done.json":
            # The report's checksum covers its timings.
            doc.get("outputs", {}).pop("report.json", None)
        data = json.dumps(doc, sort_keys=True).encode()
    elif name.endswith(".csv") and not name.endswith("landmarks.csv"):
        rows = list(csv.reader(io.StringIO(data.decode())))
        if rows:
            keep = [i for i, h in enumerate(rows[0]) if not TIMING.search(h)]
            rows = [r for r in rows if not (r and TIMING.search(r[0]))]
            data = "\n".join(",".join(r[i] for i in keep if i < len(r)) for r in rows).encode()
    elif name.endswith(".md") or name.endswith(".txt"):
        data = "\n".join(l for l in data.decode().splitlines() if not TIMING.search(l)).encode()
    elif name.endswith(".svg") or name.endswith(".png"):
        return None  # figures carry timing plots and font rendering; their data is in the tables
    return hashlib.sha256(data).hexdigest()
for dirpath, dirs, files in sorted(os.walk(root)):
    dirs.sort()
    for f in sorted(files):
        p = os.path.join(dirpath, f)
        rel = os.path.relpath(p, root)
        if rel in ("log.txt", "sums.txt") or rel.startswith("batch/.") or "/." in rel:
            continue
        d = digest(p)
        if d is not None:
            print(f"{d}  {rel}")
EOF

if [ "$MODE" = record ]; then
    {
        echo "# .ci/golden.sh record, $(date -u +%Y-%m-%d), commit $(git -C "$ROOT" rev-parse --short HEAD)"
        cat sums.txt
    } >"$SUMS"
    echo "golden: recorded $(wc -l <sums.txt) checksums in $SUMS ($(( $(date +%s) - start )) s)"
else
    if diff <(grep -v '^#' "$SUMS") sums.txt >diff.txt; then
        echo "golden: all $(wc -l <sums.txt) outputs identical ($(( $(date +%s) - start )) s)"
    else
        echo "golden: outputs differ from $SUMS:" >&2
        cat diff.txt >&2
        exit 1
    fi
fi
