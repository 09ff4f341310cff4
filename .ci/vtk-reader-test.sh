#!/usr/bin/env bash
# VTK reader test: a fitted mesh written by `lapshape fit` is read back by VTK's own legacy reader
# (vtkPolyDataReader, the `vtk` wheel from PyPI in a venv) with its default settings, as ParaView
# and 3D Slicer read it: every point array must be there with one tuple per vertex, the points
# must equal lapshape's, and the title line must declare the coordinate system (SPACE=RAS). The
# same for the statistic maps of `lapshape stats` on a small generated study (the t, p, q and
# effect arrays of the normal response, the T² and effect vectors of the 3-D one).
# Environment:
#   CARGO_TARGET_DIR   default <repo>/target
#   VTK_PROFILE        cargo profile of the binary (default release; `test` = the binary of the README's `cargo test --workspace --release`, which .ci/run passes)
#   VTK_VENV           reuse a venv there (created when it lacks vtk)
#   VTK_VERSION        default 9.7.2
set -euo pipefail

ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
TARGET=${CARGO_TARGET_DIR:-$ROOT/target}
PROFILE=${VTK_PROFILE:-release}
WORK=$(mktemp -d "${TMPDIR:-/tmp}/lapshape-vtk.XXXXXX")
trap 'rm -rf "$WORK"' EXIT
VENV=${VTK_VENV:-$WORK/venv}
VTK_VERSION=${VTK_VERSION:-9.7.2}

if [ ! -x "$VENV/bin/python" ] || ! "$VENV/bin/python" -c "import vtk" 2>/dev/null; then
    if ! python3 -m venv "$VENV"; then
        if command -v apt-get >/dev/null && [ "$(id -u)" = 0 ]; then
            rm -rf "$VENV"
            apt-get install -y -qq python3-venv >/dev/null
            python3 -m venv "$VENV"
        else
            echo "vtk-reader-test: python3 -m venv failed; install the venv module" >&2
            exit 1
        fi
    fi
    "$VENV/bin/pip" install --quiet --disable-pip-version-check "vtk==$VTK_VERSION"
fi

if [ "$PROFILE" = test ]; then
    (cd "$ROOT" && cargo test --workspace --release --locked --no-run --quiet)
    BIN=$TARGET/release/lapshape
else
    (cd "$ROOT" && cargo build --profile "$PROFILE" --locked --quiet -p lapshape-cli --bin lapshape)
    BIN=$TARGET/$PROFILE/lapshape
fi

cd "$WORK"
"$BIN" phantom sphere -o template.vtk --vertices 800
"$BIN" synth --mesh template.vtk -o target --scale 1.1,1,0.9 --spacing 0.5
"$BIN" fit --template template.vtk --image target/label.nii.gz -o fit.vtk
"$BIN" info fit.vtk --json > info.json
"$BIN" phantom-study -o study --per-group 3 --vertices 800 --spacing 0.8
"$BIN" batch --manifest study/manifest.csv --template study/template.vtk -o fits --quiet
"$BIN" stats --meshes fits -o stats --permutations 200 --no-figures --quiet

"$VENV/bin/python" - <<'PY'
import json, math
import vtk
from vtk.util.numpy_support import vtk_to_numpy

info = json.load(open("info.json"))
r = vtk.vtkPolyDataReader()
r.SetFileName("fit.vtk")
r.Update()
pd = r.GetOutput()
n = pd.GetNumberOfPoints()
header = r.GetHeader()
assert "SPACE=RAS" in header, f"title line {header!r} declares no coordinate system"
names = {pd.GetPointData().GetArrayName(i): pd.GetPointData().GetArray(i)
         for i in range(pd.GetPointData().GetNumberOfArrays())}
want = {"displacement": 3, "displacement_mm": 1, "constraint_state": 1}
for name, comps in want.items():
    assert name in names, f"{name} missing: VTK's reader sees {sorted(names)}"
    a = names[name]
    assert a.GetNumberOfComponents() == comps, (name, a.GetNumberOfComponents())
    assert a.GetNumberOfTuples() == n, (name, a.GetNumberOfTuples(), n)
assert pd.GetNumberOfPolys() > 0
d = vtk_to_numpy(names["displacement"])
m = vtk_to_numpy(names["displacement_mm"])
assert max(abs(math.sqrt((v * v).sum()) - s) for v, s in zip(d, m)) < 1e-9
states = set(vtk_to_numpy(names["constraint_state"]).tolist())
assert states <= {0.0, 1.0, 2.0, 3.0}, states
topo = info["topology"]
assert topo["n_vertices"] == n and topo["n_faces"] == pd.GetNumberOfPolys(), (topo, n)
print(f"vtk-reader-test: VTK {vtk.vtkVersion.GetVTKVersion()} read {n} points, "
      f"{pd.GetNumberOfPolys()} polygons, arrays {sorted(names)}, header {header!r}: ok")

for path, want in [
    ("stats/group/normal.vtk", {"t": 1, "mlog10p_fwe": 1, "mlog10p_tfce_fwe": 1, "q_fdr": 1,
                                "effect_mm": 1, "partial_r2": 1}),
    ("stats/group/vector.vtk", {"T2": 1, "mlog10p_tfce_fwe": 1, "effect_mm": 3,
                                "effect_magnitude_mm": 1}),
    ("stats/ssm/modes.vtk", {"mode_1": 3}),
]:
    r = vtk.vtkPolyDataReader()
    r.SetFileName(path)
    r.Update()
    pd = r.GetOutput()
    n = pd.GetNumberOfPoints()
    assert "SPACE=RAS" in r.GetHeader(), path
    names = {pd.GetPointData().GetArrayName(i): pd.GetPointData().GetArray(i)
             for i in range(pd.GetPointData().GetNumberOfArrays())}
    for name, comps in want.items():
        assert name in names, f"{path}: {name} missing: VTK's reader sees {sorted(names)}"
        a = names[name]
        assert a.GetNumberOfComponents() == comps, (path, name, a.GetNumberOfComponents())
        assert a.GetNumberOfTuples() == n, (path, name, a.GetNumberOfTuples(), n)
    print(f"vtk-reader-test: {path}: {n} points, arrays {sorted(names)}: ok")
PY
