#!/usr/bin/env bash
# Python package test: builds the abi3 wheel of crates/lapshape-py with maturin in a venv
# (reusing the workspace's target folder, so the library is not rebuilt), installs it and runs
# its pytest suite (crates/lapshape-py/tests), which compares the package with the binary
# `lapshape` that `cargo test --workspace --release` built.
# Environment:
#   CARGO_TARGET_DIR   default <repo>/target
#   PYTHON_VENV        reuse a venv there (created when it lacks maturin)
#   MATURIN_VERSION    default 1.16.0
#   PYTEST_ARGS        extra pytest arguments (e.g. `-k "not leak"`)
set -euo pipefail

ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
TARGET=${CARGO_TARGET_DIR:-$ROOT/target}
WORK=$(mktemp -d "${TMPDIR:-/tmp}/lapshape-python.XXXXXX")
trap 'rm -rf "$WORK"' EXIT
VENV=${PYTHON_VENV:-$WORK/venv}
MATURIN_VERSION=${MATURIN_VERSION:-1.16.0}
start=$(date +%s)

echo "== python-test: maturin $MATURIN_VERSION, numpy, pytest, nibabel, trimesh, pyvista in $VENV"
if [ ! -x "$VENV/bin/maturin" ]; then
    if ! python3 -m venv "$VENV"; then
        # Debian/Ubuntu ship the venv module (ensurepip) separately.
        if command -v apt-get >/dev/null && [ "$(id -u)" = 0 ]; then
            rm -rf "$VENV"
            apt-get install -y -qq python3-venv >/dev/null
            python3 -m venv "$VENV"
        else
            echo "python-test: python3 -m venv failed; install the venv module" >&2
            exit 1
        fi
    fi
    "$VENV/bin/pip" install --quiet --disable-pip-version-check \
        "maturin==$MATURIN_VERSION" numpy pytest nibabel trimesh pyvista
fi
t_venv=$(date +%s)

echo "== python-test: maturin build --release (abi3 wheel)"
(cd "$ROOT" && CARGO_TARGET_DIR=$TARGET "$VENV/bin/maturin" build --release --locked \
    -m crates/lapshape-py/Cargo.toml -o "$WORK/wheels" --quiet)
"$VENV/bin/pip" install --quiet --disable-pip-version-check --force-reinstall --no-deps \
    --no-index --find-links "$WORK/wheels" lapshape
t_build=$(date +%s)

echo "== python-test: pytest"
BIN=$TARGET/release/lapshape
[ -x "$BIN" ] || (cd "$ROOT" && cargo build --release --locked --quiet -p lapshape-cli --bin lapshape)
# Run from the tests folder so `import lapshape` is the installed wheel, not the source tree.
(cd "$ROOT/crates/lapshape-py/tests" && LAPSHAPE_BIN=$BIN "$VENV/bin/python" -m pytest -q \
    -p no:cacheprovider ${PYTEST_ARGS:-} .)
end=$(date +%s)
echo "== python-test: venv+pip $((t_venv - start)) s, wheel $((t_build - t_venv)) s, pytest $((end - t_build)) s, total $((end - start)) s"
