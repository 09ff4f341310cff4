"""Tests of the Python package against the command line: inputs made by `lapshape phantom`
and `lapshape synth`, the CLI's outputs read back and compared bit for bit.

LAPSHAPE_BIN names the CLI binary (default: <repo>/target/release/lapshape)."""

import csv
import json
import os
import signal
import subprocess
import threading
import time
from pathlib import Path

import numpy as np
import pytest

import lapshape

ROOT = Path(__file__).resolve().parents[3]
BIN = os.environ.get("LAPSHAPE_BIN", str(ROOT / "target" / "release" / "lapshape"))


def cli(*args):
    """Run the CLI, failing the test with its stderr when it fails."""
    p = subprocess.run([BIN, *map(str, args)], capture_output=True, text=True)
    assert p.returncode == 0, f"lapshape {' '.join(map(str, args))}: {p.stderr}"
    return p


@pytest.fixture(scope="session")
def data(tmp_path_factory):
    """A 500-vertex genus-3 C2 phantom and its transformed voxelisation (0.6 mm), a 162-vertex
    sphere and a coarse (4 mm) ellipsoid target, and the CLI's fit of the phantom."""
    d = tmp_path_factory.mktemp("data")
    cli("phantom", "c2", "--vertices", 500, "-o", d / "c2.vtk")
    cli("synth", "--mesh", d / "c2.vtk", "--rotate", "x=8,z=5", "--scale", "1.05",
        "--spacing", 0.6, "-o", d / "c2s")
    cli("phantom", "sphere", "--vertices", 162, "-o", d / "sphere.vtk")
    cli("synth", "--mesh", d / "sphere.vtk", "--scale", "1.2,1,0.9", "--spacing", 4,
        "-o", d / "coarse")
    (d / "lm.csv").write_text("name,index\ntip,0\nbase,123\n")
    cli("fit", "--template", d / "c2.vtk", "--image", d / "c2s" / "label.nii.gz",
        "--landmarks", d / "lm.csv", "-o", d / "cli_fit.vtk", "-q")
    return d


def fit_path(d):
    return lapshape.fit(d / "c2.vtk", d / "c2s" / "label.nii.gz")


# ----------------------------------------------------------------------------- CLI agreement


def test_fit_gives_the_cli_vertices_report_and_landmarks(data):
    r = lapshape.fit(data / "c2.vtk", str(data / "c2s" / "label.nii.gz"),
                     landmarks=data / "lm.csv")
    v, f, pd = lapshape.read_mesh(data / "cli_fit.vtk")
    assert np.array_equal(r.vertices, v)
    assert np.array_equal(r.faces, f)
    for name in ("displacement", "displacement_mm", "constraint_state"):
        assert np.array_equal(r.point_data[name], pd[name]), name
    rep = json.loads((data / "cli_fit_report.json").read_text())
    assert r.report["qc"] == rep["qc"] == r.qc
    assert r.report["iterations"] == rep["iterations"]
    assert r.flags == rep["flags"]["raised"]
    assert r.report["inputs"]["template"] == str(data / "c2.vtk")
    # The fitted landmarks: the CLI's CSV, and the fitted vertices they name.
    rows = list(csv.reader((data / "cli_fit_landmarks.csv").open()))[1:]
    assert {row[0] for row in rows} == set(r.landmarks) == {"tip", "base"}
    assert np.array_equal(r.landmarks["base"], r.vertices[123])
    assert 0.9 < r.dice <= 1.0


def test_a_point_landmark_is_a_surface_point_carried_by_its_weights(data):
    # 0.2 mm out of the centre of face 7 of the sphere: attached to that centre (weights 1/3),
    # so the fitted landmark is the centre of face 7 of the fitted mesh.
    v, f, _ = lapshape.read_mesh(data / "sphere.vtk")
    c = v[f[7]].mean(axis=0)
    n = np.cross(v[f[7][1]] - v[f[7][0]], v[f[7][2]] - v[f[7][0]])
    q = c + 0.2 * n / np.linalg.norm(n)
    r = lapshape.fit(data / "sphere.vtk", data / "coarse" / "label.nii.gz",
                     landmarks={"mid": tuple(q), "pole": 3})
    assert np.allclose(r.landmarks["mid"], r.vertices[f[7]].mean(axis=0), atol=1e-9)
    assert np.array_equal(r.landmarks["pole"], r.vertices[3])
    snap = {s["name"]: s for s in r.report["landmark_snaps"]}
    assert snap["mid"]["face"] == 7 and abs(snap["mid"]["distance_mm"] - 0.2) < 1e-9
    assert "face" not in snap["pole"]


def test_save_writes_the_cli_bytes(data, tmp_path):
    r = lapshape.fit(data / "c2.vtk", data / "c2s" / "label.nii.gz")
    r.save(tmp_path / "py.vtk")
    assert (tmp_path / "py.vtk").read_bytes() == (data / "cli_fit.vtk").read_bytes()


def test_eval_matches_the_cli(data, tmp_path):
    cli("eval", "--mesh", data / "cli_fit.vtk", "--image", data / "c2s" / "label.nii.gz",
        "--template", data / "c2.vtk", "--truth", data / "c2s" / "truth.vtk",
        "--json", tmp_path / "e.json")
    want = json.loads((tmp_path / "e.json").read_text())
    got = lapshape.eval(data / "cli_fit.vtk", data / "c2s" / "label.nii.gz",
                        template=data / "c2.vtk", truth=data / "c2s" / "truth.vtk")
    assert got == want
    v, f, _ = lapshape.read_mesh(data / "cli_fit.vtk")
    got_arrays = lapshape.eval((v, f), lapshape.read_image(data / "c2s" / "label.nii.gz"),
                               template=lapshape.read_mesh(data / "c2.vtk")[:2],
                               truth=data / "c2s" / "truth.vtk")
    assert got_arrays == want


def test_template_matches_the_cli(data, tmp_path):
    cli("template", "--image", data / "coarse" / "label.nii.gz", "--vertices", 300,
        "-o", tmp_path / "t.vtk", "-q")
    v, f, _ = lapshape.read_mesh(tmp_path / "t.vtk")
    t = lapshape.template(data / "coarse" / "label.nii.gz", vertices=300)
    assert np.array_equal(t["vertices"], v) and np.array_equal(t["faces"], f)
    assert t["report"]["genus"] == 0
    ta = lapshape.template(lapshape.read_image(data / "coarse" / "label.nii.gz"), vertices=300)
    assert np.array_equal(ta["vertices"], v)


# ----------------------------------------------------------------------------- arrays vs paths


def test_array_inputs_give_the_path_vertices(data):
    want = fit_path(data).vertices
    v, f, _ = lapshape.read_mesh(data / "c2.vtk")
    img = lapshape.read_image(data / "c2s" / "label.nii.gz")
    assert img[0].shape == (80, 87, 74) and img[0].flags.f_contiguous
    r = lapshape.fit((v, f), img)
    assert np.array_equal(r.vertices, want)
    assert r.report["inputs"]["image"] == "<array>"


def test_nibabel_and_trimesh_inputs(data):
    nib = pytest.importorskip("nibabel")
    trimesh = pytest.importorskip("trimesh")
    want = fit_path(data).vertices
    img = nib.load(str(data / "c2s" / "label.nii.gz"))
    v, f, _ = lapshape.read_mesh(data / "c2.vtk")
    tm = lapshape.to_trimesh(v, f)
    assert isinstance(tm, trimesh.Trimesh)
    r = lapshape.fit(tm, img)
    assert np.array_equal(r.vertices, want)
    # Round trips.
    data_, aff = lapshape.from_nibabel(lapshape.to_nibabel(*lapshape.read_image(
        data / "c2s" / "label.nii.gz")))
    assert np.array_equal(aff, img.affine)
    assert np.array_equal(data_, np.asanyarray(img.dataobj))
    fv, ff = lapshape.from_trimesh(r.to_trimesh())
    assert np.array_equal(fv, r.vertices) and np.array_equal(ff, r.faces)


def test_pyvista_round_trip(data):
    pytest.importorskip("pyvista")
    v, f, _ = lapshape.read_mesh(data / "c2.vtk")
    pv_mesh = lapshape.to_pyvista(v, f, {"x": v[:, 0].copy()})
    back = lapshape.from_pyvista(pv_mesh)
    assert np.array_equal(back[0], v) and np.array_equal(back[1], f)


# ----------------------------------------------------------------------------- dtypes, layouts


def test_import_and_fit_need_no_optional_package(data):
    """With nibabel, trimesh and pyvista made unimportable, lapshape imports, fits from paths and
    arrays, and only the converters that need one of them fail (with ImportError)."""
    script = f"""
import importlib.abc, sys
class Block(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in ("nibabel", "trimesh", "pyvista"):
            raise ModuleNotFoundError(f"No module named {{name!r}} (blocked)")
        return None
sys.meta_path.insert(0, Block())
import numpy as np
import lapshape
r = lapshape.fit({str(data / "sphere.vtk")!r}, {str(data / "coarse" / "label.nii.gz")!r})
v, f, _ = lapshape.read_mesh({str(data / "sphere.vtk")!r})
img = lapshape.read_image({str(data / "coarse" / "label.nii.gz")!r})
assert np.array_equal(lapshape.fit((v, f), img).vertices, r.vertices)
for conv in (lambda: lapshape.to_trimesh(v, f), lambda: lapshape.to_pyvista(v, f),
             lambda: lapshape.to_nibabel(*img)):
    try:
        conv()
    except ImportError:
        pass
    else:
        raise SystemExit("a converter worked without its package")
assert not any(m.split(".")[0] in ("nibabel", "trimesh", "pyvista") for m in sys.modules)
print("ok", r.vertices.shape[0])
"""
    import sys
    p = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    assert p.stdout.split() == ["ok", "162"]


def test_every_public_name_has_a_docstring_and_a_stub():
    """Every name of ``lapshape.__all__`` has a docstring and is declared in the installed
    package's ``__init__.pyi`` (functions with the same parameter names as at run time)."""
    import ast
    import inspect
    stub_path = Path(lapshape.__file__).with_name("__init__.pyi")
    tree = ast.parse(stub_path.read_text())
    stubs = {}
    for node in tree.body:
        if isinstance(node, (ast.FunctionDef, ast.ClassDef)):
            stubs[node.name] = node
        elif isinstance(node, ast.Assign):
            for t in node.targets:
                if isinstance(t, ast.Name):
                    stubs[t.id] = node
    assert (stub_path.parent / "py.typed").is_file()
    for name in lapshape.__all__:
        obj = getattr(lapshape, name)
        assert inspect.getdoc(obj), f"{name} has no docstring"
        assert name in stubs, f"{name} is not in __init__.pyi"
        node = stubs[name]
        if inspect.isfunction(obj) or inspect.isbuiltin(obj):
            assert isinstance(node, ast.FunctionDef), name
            try:
                params = list(inspect.signature(obj).parameters)
            except ValueError:
                continue
            a = node.args
            declared = [x.arg for x in a.posonlyargs + a.args + a.kwonlyargs]
            declared += [x.arg for x in (a.vararg, a.kwarg) if x is not None]
            assert declared == params, f"{name}: stub {declared} vs {params}"


@pytest.fixture(scope="session")
def small(data):
    """The sphere and the coarse target as arrays, and their fit."""
    v, f, _ = lapshape.read_mesh(data / "sphere.vtk")
    d, a = lapshape.read_image(data / "coarse" / "label.nii.gz")
    return v, f, d, a, lapshape.fit((v, f), (d, a)).vertices


def test_vertex_and_face_dtypes_and_layouts(small):
    v, f, d, a, want = small
    variants = {
        "F order": (np.asfortranarray(v), f),
        "strided view": (np.hstack([v, np.zeros_like(v)])[:, :3], f),
        "reversed-rows view": (v[::-1][::-1], f),
        "int32": (v, f.astype(np.int32)),
        "uint32": (v, f.astype(np.uint32)),
        "uint64": (v, f.astype(np.uint64)),
        "F-order int32 faces": (v, np.asfortranarray(f.astype(np.int32))),
        "list of lists": (v.tolist(), f.tolist()),
    }
    for name, tpl in variants.items():
        assert np.array_equal(lapshape.fit(tpl, (d, a)).vertices, want), name
    # float32: the rounded positions, exactly as a float64 input holding them.
    v32 = v.astype(np.float32)
    assert np.array_equal(lapshape.fit((v32, f), (d, a)).vertices,
                          lapshape.fit((v32.astype(np.float64), f), (d, a)).vertices)


def test_image_dtypes_and_layouts(small):
    v, f, d, a, want = small
    big = np.zeros(tuple(2 * s for s in d.shape), dtype=np.uint8)
    big[::2, ::2, ::2] = d
    variants = {
        "uint8": d.astype(np.uint8),
        "int16": d.astype(np.int16),
        "int64": d.astype(np.int64),
        "float64": d.astype(np.float64),
        "bool": d.astype(bool),
        "C order": np.ascontiguousarray(d),
        "strided view": big[::2, ::2, ::2],
    }
    for name, img in variants.items():
        assert np.array_equal(lapshape.fit((v, f), (img, a)).vertices, want), name
    r = lapshape.fit((v, f), (d, a.astype(np.float32)))
    assert r.vertices.shape == want.shape


@pytest.mark.parametrize("template, kind, text", [
    (lambda v, f: (v.astype(np.int64), f), lapshape.BadInput, "float64 or float32"),
    (lambda v, f: (v[:, :2], f), lapshape.BadInput, "shape (n, 3)"),
    (lambda v, f: (v, f.astype(np.float64)), lapshape.BadInput, "integer numpy array"),
    (lambda v, f: (v, np.where(f == 0, -1, f)), lapshape.BadInput, "non-negative"),
    (lambda v, f: (v, np.where(f == 0, len(v), f)), lapshape.InvalidMesh, ""),
    (lambda v, f: (v, f[:-1]), lapshape.InvalidMesh, ""),
    (lambda v, f: (v, f, f), lapshape.BadInput, "(vertices, faces)"),
])
def test_bad_templates_are_refused(small, template, kind, text):
    v, f, d, a, _ = small
    with pytest.raises(kind) as e:
        lapshape.fit(template(v, f), (d, a))
    assert text in str(e.value)
    assert isinstance(e.value, lapshape.LapshapeError)
    assert e.value.kind == {lapshape.BadInput: "invalid_input",
                            lapshape.InvalidMesh: "invalid_mesh"}[kind]


@pytest.mark.parametrize("image, kind, text", [
    (lambda d, a: (d[:, :, 0], a), lapshape.BadInput, "3-D numpy array"),
    (lambda d, a: (d.astype(np.complex64), a), lapshape.BadInput, "3-D numpy array"),
    (lambda d, a: (d, a[:3]), lapshape.BadInput, "(4, 4)"),
    (lambda d, a: (d, np.zeros((4, 4))), lapshape.InvalidImage, ""),
    (lambda d, a: (np.zeros_like(d), a), lapshape.InvalidImage, "selects no voxel"),
    (lambda d, a: (d * np.arange(d.shape[0])[:, None, None] % 3, a), lapshape.BadInput, ""),
])
def test_bad_images_are_refused(small, image, kind, text):
    v, f, d, a, _ = small
    with pytest.raises(kind) as e:
        lapshape.fit((v, f), image(d, a))
    assert text in str(e.value)


# ----------------------------------------------------------------------------- errors


def test_errors_carry_kind_path_and_message(data, tmp_path):
    with pytest.raises(lapshape.IoError) as e:
        lapshape.fit(tmp_path / "missing.vtk", data / "c2s" / "label.nii.gz")
    assert e.value.kind == "io" and e.value.path == str(tmp_path / "missing.vtk")
    assert str(e.value).startswith(str(tmp_path / "missing.vtk"))
    (tmp_path / "x.xyz").write_text("")
    with pytest.raises(lapshape.UnsupportedFormat):
        lapshape.read_mesh(tmp_path / "x.xyz")
    (tmp_path / "bad.vtk").write_text("not a vtk file\n")
    with pytest.raises(lapshape.FormatError):
        lapshape.read_mesh(tmp_path / "bad.vtk")
    with pytest.raises(lapshape.InvalidImage) as e:
        lapshape.fit(data / "c2.vtk", data / "c2s" / "label.nii.gz", label="7")
    assert "selects no voxel" in e.value.message
    with pytest.raises(lapshape.BadInput):
        lapshape.fit(data / "c2.vtk", data / "c2s" / "label.nii.gz", label="what")
    with pytest.raises(lapshape.BadInput) as e:
        lapshape.fit(data / "c2.vtk", data / "c2s" / "label.nii.gz", config={"kappa_max": -3})
    assert "kappa_max" in str(e.value)
    with pytest.raises(lapshape.BadInput):
        lapshape.fit(data / "c2.vtk", data / "c2s" / "label.nii.gz", config={"no_such_key": 1})
    with pytest.raises(lapshape.BadInput):
        lapshape.fit(data / "c2.vtk", data / "c2s" / "label.nii.gz", landmarks={"a": 10**6})
    with pytest.raises(lapshape.BadInput):
        lapshape.fit(42, data / "c2s" / "label.nii.gz")


def test_config_dict_and_file_agree(data, tmp_path):
    cfg = lapshape.default_config()
    assert isinstance(cfg, dict) and "kappa_max" in cfg
    text = lapshape.config_toml({"kappa_max": 3})
    assert "kappa_max = 3" in text
    (tmp_path / "c.toml").write_text("kappa_max = 3\n")
    a = lapshape.fit(data / "c2.vtk", data / "c2s" / "label.nii.gz", config={"kappa_max": 3})
    b = lapshape.fit(data / "c2.vtk", data / "c2s" / "label.nii.gz", config=tmp_path / "c.toml")
    assert np.array_equal(a.vertices, b.vertices)
    assert a.report["config"]["schedule"] == b.report["config"]["schedule"]


def test_write_mesh_and_image_round_trip(small, tmp_path):
    v, f, d, a, _ = small
    lapshape.write_mesh(tmp_path / "m.ply", v, f, {"s": v[:, 0].copy(), "n": v.copy()})
    v2, f2, pd = lapshape.read_mesh(tmp_path / "m.ply")
    assert np.array_equal(v2, v) and np.array_equal(f2, f)
    assert np.array_equal(pd["s"], v[:, 0]) and np.array_equal(pd["n"], v)
    lapshape.write_image(tmp_path / "i.nii.gz", d, a)
    d2, a2 = lapshape.read_image(tmp_path / "i.nii.gz")
    assert np.array_equal(d2, d) and np.allclose(a2, a)


# ----------------------------------------------------------------------------- GIL, leaks


def test_the_gil_is_released_during_a_fit(data):
    """A Python thread keeps counting while a fit runs in the main thread."""
    ticks = []
    stop = threading.Event()

    def count():
        while not stop.is_set():
            ticks.append(time.perf_counter())
            time.sleep(0.001)

    th = threading.Thread(target=count)
    th.start()
    time.sleep(0.02)
    t0 = time.perf_counter()
    fit_path(data)
    t1 = time.perf_counter()
    stop.set()
    th.join()
    during = [t for t in ticks if t0 < t < t1]
    # Holding the GIL for the fit would leave no tick inside it.
    assert t1 - t0 > 0.05 and len(during) >= max(5, 0.05 * (t1 - t0) / 0.002)


def rss_bytes():
    with open("/proc/self/statm") as fh:
        return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")


@pytest.mark.skipif(not os.path.exists("/proc/self/statm"), reason="needs /proc")
def test_no_leak_over_1000_small_fits(small):
    v, f, d, a, want = small
    for _ in range(100):  # warm-up: allocator pools, numpy caches
        lapshape.fit((v, f), (d, a))
    before = rss_bytes()
    t0 = time.perf_counter()
    for _ in range(1000):
        r = lapshape.fit((v, f), (d, a))
    seconds = time.perf_counter() - t0
    growth = rss_bytes() - before
    assert np.array_equal(r.vertices, want)
    # One fit's inputs and outputs are ~40 kB; a leak of any of them per fit would add > 40 MB.
    print(f"1000 fits: {seconds:.1f} s, RSS growth {growth / 2**20:.2f} MiB")
    assert growth < 8 * 2**20, f"RSS grew by {growth / 2**20:.1f} MiB over 1000 fits"


# ----------------------------------------------------------------------------- batch, stats


@pytest.fixture(scope="session")
def cohort(data, tmp_path_factory):
    """Six coarse ellipsoid targets in two groups, and their manifest."""
    d = tmp_path_factory.mktemp("cohort")
    rows = ["id,image,group,age"]
    for k in range(6):
        sx = 1.1 + 0.04 * k + (0.1 if k % 2 else 0.0)
        cli("synth", "--mesh", data / "sphere.vtk", "--scale", f"{sx},1,0.9",
            "--rotate", f"z={3 * k}", "--spacing", 2.5, "-o", d / f"s{k}")
        rows.append(f"s{k},s{k}/label.nii.gz,{'ab'[k % 2]},{40 + k}")
    (d / "m.csv").write_text("\n".join(rows) + "\n")
    return d


def test_group_template_matches_the_cli(cohort, tmp_path):
    cli("template", "--manifest", cohort / "m.csv", "--vertices", 300, "-o", tmp_path / "g.vtk",
        "-q")
    v, f, _ = lapshape.read_mesh(tmp_path / "g.vtk")
    g = lapshape.group_template(cohort / "m.csv", vertices=300)
    assert np.array_equal(g["vertices"], v) and np.array_equal(g["faces"], f)
    assert g["subjects"] == [f"s{k}" for k in range(6)]
    data, affine = g["mean_image"]
    assert data.ndim == 3 and 0.0 <= data.min() and data.max() <= 1.0 and affine.shape == (4, 4)
    with pytest.raises(lapshape.BadInput):
        lapshape.group_template(cohort / "m.csv", reference="largest")


def test_batch_matches_the_cli_and_reports_progress(data, cohort, tmp_path):
    cli("batch", "--manifest", cohort / "m.csv", "--template", data / "sphere.vtk",
        "-o", tmp_path / "cli", "--jobs", 2, "-q")
    seen = []
    s = lapshape.batch(cohort / "m.csv", data / "sphere.vtk", tmp_path / "py", jobs=2,
                       progress=lambda done, total, row: seen.append((done, total, row["id"])))
    assert sorted(x[2] for x in seen) == [f"s{k}" for k in range(6)]
    assert [x[0] for x in seen] == list(range(1, 7)) and {x[1] for x in seen} == {6}
    assert [r["id"] for r in s["subjects"]] == [f"s{k}" for k in range(6)]
    assert s["counts"]["ok"] == 6
    for k in range(6):
        assert (tmp_path / "py" / f"s{k}" / "fit.vtk").read_bytes() == \
            (tmp_path / "cli" / f"s{k}" / "fit.vtk").read_bytes()
    want = list(csv.DictReader((tmp_path / "cli" / "summary.csv").open()))
    got = list(csv.DictReader((tmp_path / "py" / "summary.csv").open()))
    for w, g in zip(want, got):
        w.pop("seconds"), g.pop("seconds")
        assert w == g


def test_batch_stops_on_keyboard_interrupt_and_resumes(data, cohort, tmp_path):
    out = tmp_path / "b"

    def interrupt(done, total, row):
        if done == 2:
            os.kill(os.getpid(), signal.SIGINT)  # Ctrl-C, delivered to the main thread

    # Python's own Ctrl-C handler, whatever this process inherited: a shell that starts a job in
    # the background (`cmd &`, without job control) starts it with SIGINT ignored.
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        with pytest.raises(KeyboardInterrupt):
            lapshape.batch(cohort / "m.csv", data / "sphere.vtk", out, jobs=1,
                           progress=interrupt)
    finally:
        signal.signal(signal.SIGINT, previous)
    rows = list(csv.DictReader((out / "summary.csv").open()))
    assert [r["id"] for r in rows] == ["s0", "s1"]
    assert not (out / "s2").exists()
    s = lapshape.batch(cohort / "m.csv", data / "sphere.vtk", out, jobs=1)
    assert s["counts"]["ok"] == 6 and s["counts"]["reused"] == 2


def test_batch_stops_when_the_callback_raises(data, cohort, tmp_path):
    def boom(done, total, row):
        raise RuntimeError("stop here")

    with pytest.raises(RuntimeError, match="stop here"):
        lapshape.batch(cohort / "m.csv", data / "sphere.vtk", tmp_path / "b", jobs=1,
                       progress=boom)
    assert [r["id"] for r in csv.DictReader((tmp_path / "b" / "summary.csv").open())] == ["s0"]


def test_stats_matches_the_cli(data, cohort, tmp_path):
    lapshape.batch(cohort / "m.csv", data / "sphere.vtk", tmp_path / "fits", jobs=2)
    args = dict(permutations=50, seed=3, figures=False, specificity_samples=20)
    cli("stats", "--meshes", tmp_path / "fits", "-o", tmp_path / "cli", "--permutations", 50,
        "--seed", 3, "--no-figures", "--specificity-samples", 20, "--quiet")
    events = []
    out = lapshape.stats(tmp_path / "py", meshes=tmp_path / "fits",
                         progress=lambda e, v: events.append(e), **args)
    assert out["n_subjects"] == 6 and out["model"] == "group" and out["tests"]
    assert "step" in events and "tested" in events
    cli_files = sorted(p.relative_to(tmp_path / "cli") for p in (tmp_path / "cli").rglob("*.csv"))
    assert cli_files
    for rel in cli_files:
        assert (tmp_path / "py" / rel).read_bytes() == (tmp_path / "cli" / rel).read_bytes(), rel
    with pytest.raises(lapshape.BadInput):
        lapshape.stats(tmp_path / "x", meshes=tmp_path / "fits", manifest=cohort / "m.csv")
    # Every numeric setting out of its range is refused by the library, naming the option, and
    # nothing is written.
    bad = [("modes", 0, "--modes"), ("specificity_samples", 10**7, "--specificity-samples"),
           ("mode_sd", float("nan"), "--mode-sd"), ("mode_sd", 0.0, "--mode-sd"),
           ("tfce_e", -1.0, "--tfce-e"), ("tfce_h", 11.0, "--tfce-h"),
           ("cluster_p", 0.7, "--cluster-p"), ("cluster_p", -0.01, "--cluster-p"),
           ("permutations", 0, "--permutations")]
    for key, value, flag in bad:
        out_dir = tmp_path / f"bad_{key}"
        with pytest.raises(lapshape.BadInput, match=flag):
            lapshape.stats(out_dir, meshes=tmp_path / "fits", **{**args, key: value})
        assert not out_dir.exists(), key
