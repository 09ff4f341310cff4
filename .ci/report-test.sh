#!/usr/bin/env bash
# Browser test of `lapshape report`: generates a fit page (a 20k-vertex C2 phantom fit), a cohort
# page and its subject pages (`lapshape phantom-study --per-group 3` + `lapshape batch`) and a
# statistics page (`lapshape stats`), opens each from file:// in headless Chromium (Debian's
# `chromium`, SwiftShader WebGL, no network) in the page's self-test mode (#selftest: no error
# caught, mesh pixels in the canvas centre, two colour maps differ, toggles change the picture,
# threshold and modes, the cohort table sorts and filters), checks the fallback without WebGL,
# and keeps PNG screenshots and a results file (page sizes, first-frame times) as artefacts.
# Environment:
#   CARGO_TARGET_DIR   default <repo>/target
#   REPORT_PROFILE     cargo profile of the binary (default release; `test` = the binary of the README's `cargo test --workspace --release`, which .ci/run passes)
#   REPORT_ARTIFACTS   screenshots and results (default $CARGO_TARGET_DIR/report-screenshots)
#   CHROMIUM           the browser (default: chromium on PATH, apt-get installed when missing and root)
set -euo pipefail

ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
TARGET=${CARGO_TARGET_DIR:-$ROOT/target}
PROFILE=${REPORT_PROFILE:-release}
ART=${REPORT_ARTIFACTS:-$TARGET/report-screenshots}
WORK=$(mktemp -d "${TMPDIR:-/tmp}/lapshape-report.XXXXXX")
trap 'rm -rf "$WORK"' EXIT
start=$(date +%s)

CHROMIUM=${CHROMIUM:-$(command -v chromium || true)}
if [ -z "$CHROMIUM" ]; then
    if command -v apt-get >/dev/null && [ "$(id -u)" = 0 ]; then
        apt-get install -y -qq --no-install-recommends chromium >/dev/null \
            || { apt-get update -qq >/dev/null && apt-get install -y -qq --no-install-recommends chromium >/dev/null; }
        CHROMIUM=$(command -v chromium)
    else
        echo "report-test: chromium not found; install Debian's chromium package" >&2
        exit 1
    fi
fi
installed=$(date +%s)

if [ "$PROFILE" = test ]; then
    (cd "$ROOT" && cargo test --workspace --release --locked --no-run --quiet)
    BIN=$TARGET/release/lapshape
else
    (cd "$ROOT" && cargo build --profile "$PROFILE" --locked --quiet -p lapshape-cli --bin lapshape)
    BIN=$TARGET/$PROFILE/lapshape
fi

rm -rf "$ART" && mkdir -p "$ART"
cd "$WORK"
"$BIN" phantom c2 -o c2.vtk --vertices 20000 >/dev/null 2>&1
"$BIN" synth --mesh c2.vtk -o target --scale 1.05,1,0.95 --spacing 0.5 >/dev/null 2>&1
"$BIN" fit --template c2.vtk --image target/label.nii.gz -o fit.vtk 2>/dev/null | tail -n 1
"$BIN" report fit_report.json -o fit-report --quiet
"$BIN" phantom-study -o study --per-group 3 >/dev/null 2>&1
"$BIN" batch --manifest study/manifest.csv --template study/template.vtk -o fits --quiet
"$BIN" stats --meshes fits -o stats --quiet --no-figures
"$BIN" report fits -o cohort-report --quiet
"$BIN" report stats -o stats-report --quiet
# A bad input fails with a message and writes nothing.
if "$BIN" report study -o bad-report 2>/dev/null || [ -e bad-report/index.html ]; then
    echo "report-test: a folder without lapshape output was accepted" >&2
    exit 1
fi

generated=$(date +%s)
echo "report-test: chromium $(( installed - start )) s, build and data $(( generated - installed )) s"

browse() { # browse NAME URL [extra chromium flags...]: dump the DOM after load, keep a screenshot
    local name=$1 url=$2
    shift 2
    local flags=(--headless --no-sandbox --disable-gpu --use-angle=swiftshader --enable-unsafe-swiftshader
        --no-first-run --no-default-browser-check --disable-extensions --disable-background-networking
        --hide-scrollbars --window-size=1200,1400 --user-data-dir="$WORK/profile-$name" "$@")
    local t0 t1
    t0=$(date +%s%N)
    timeout 120 "$CHROMIUM" "${flags[@]}" --dump-dom "$url#selftest" >"$WORK/$name.dom" 2>"$WORK/$name.log"
    t1=$(date +%s%N)
    echo $(( (t1 - t0) / 1000000 )) >"$WORK/$name.wall"
    timeout 120 "$CHROMIUM" "${flags[@]}" --screenshot="$ART/$name.png" "$url" >/dev/null 2>&1
}

browse fit "file://$WORK/fit-report/index.html"
browse fit-nowebgl "file://$WORK/fit-report/index.html" --disable-webgl --disable-3d-apis
browse cohort "file://$WORK/cohort-report/index.html"
browse subject "file://$WORK/cohort-report/subjects/sub-01.html"
browse stats "file://$WORK/stats-report/index.html"

python3 - "$WORK" "$ART" "$(( installed - start ))" <<'PY'
import json, os, re, sys
work, art, install_s = sys.argv[1], sys.argv[2], int(sys.argv[3])
want = {"fit": True, "fit-nowebgl": False, "cohort": None, "subject": True, "stats": True}
pages = {"fit": "fit-report/index.html", "fit-nowebgl": "fit-report/index.html",
         "cohort": "cohort-report/index.html", "subject": "cohort-report/subjects/sub-01.html",
         "stats": "stats-report/index.html"}
failed, rows = [], []
for name, webgl in want.items():
    dom = open(os.path.join(work, name + ".dom"), encoding="utf-8", errors="replace").read()
    m = re.search(r"LAPSHAPE-SELFTEST (\{.*?\}) END-SELFTEST", dom)
    if not m:
        failed.append(f"{name}: no self-test result in the DOM ({len(dom)} bytes; log {work}/{name}.log)")
        continue
    res = json.loads(m.group(1))
    bad = [c for c in res["checks"] if not c["ok"]]
    if res["errors"] or bad or not res["pass"] or not res["checks"]:
        failed.append(f"{name}: errors {res['errors']}, failed checks {bad}")
    if webgl is not None and res.get("webgl") != webgl:
        failed.append(f"{name}: webgl {res.get('webgl')}, expected {webgl}")
    if not os.path.getsize(os.path.join(art, name + ".png")) > 1000:
        failed.append(f"{name}: no screenshot")
    size = os.path.getsize(os.path.join(work, pages[name]))
    wall = int(open(os.path.join(work, name + ".wall")).read())
    rows.append((name, size, res.get("firstFrameMs"), wall, len(res["checks"])))
    print(f"report-test: {name}: {len(res['checks'])} checks passed, page {size / 1e6:.2f} MB, "
          f"first frame {res.get('firstFrameMs')} ms after navigation start, browser run {wall} ms")
fit = next((r for r in rows if r[0] == "fit"), None)
if fit:
    if fit[1] >= 3_000_000:
        failed.append(f"fit page of a 20k-vertex fit is {fit[1]} bytes (limit 3 MB)")
    # The 2 s budget holds on a quiet machine; a machine busier than its cores (other jobs
    # sharing the CI box) stretches every wall-clock time by about load / cores, so the limit is
    # scaled by that factor and the scaling is printed.
    load, cores = os.getloadavg()[0], os.cpu_count() or 1
    stretch = max(1.0, load / cores)
    limit = 2000 * stretch
    if stretch > 1.0:
        print(f"report-test: load {load:.1f} on {cores} cores: first-frame limit {limit:.0f} ms")
    if fit[2] is None or fit[2] >= limit:
        failed.append(f"fit page first frame {fit[2]} ms (limit {limit:.0f} ms)")
with open(os.path.join(art, "report-results.md"), "w") as f:
    f.write("Written by .ci/report-test.sh (headless Chromium, SwiftShader WebGL).\n\n")
    f.write("| page | size, bytes | first frame, ms after navigation start | browser run, ms | checks |\n|---|---|---|---|---|\n")
    for r in rows:
        f.write(f"| {r[0]} | {r[1]} | {r[2] if r[2] is not None else '–'} | {r[3]} | {r[4]} |\n")
    f.write(f"\nchromium install: {install_s} s\n")
if failed:
    print("report-test: FAILED\n  " + "\n  ".join(failed), file=sys.stderr)
    sys.exit(1)
PY
echo "report-test: ok in $(( $(date +%s) - start )) s (screenshots and results in $ART)"
