"""One fit of the peer method, in a process of its own (bench/run.py measures its wall clock and
peak RSS with wait4).

trimesh.registration.nricp_amberg (Amberg et al. 2007, optimal-step non-rigid ICP) deforms the
source mesh onto the target surface. Source: the mesh lapshape placed (so both methods start
from the same placement). Target: the marching-cubes surface of the label image's object at
level 0.5, in world coordinates (the NIfTI affine), outward-oriented.

Writes the deformed source (source vertex order, source faces) as ASCII OFF and a JSON with the
parameters and the timings of the parts.
"""

import argparse
import json
import sys
import time

T0 = time.perf_counter()

import nibabel as nib  # noqa: E402
import numpy as np  # noqa: E402
import trimesh  # noqa: E402
from skimage.measure import marching_cubes  # noqa: E402

sys.path.insert(0, __import__("os").path.dirname(__file__))
from meshio_min import write_off  # noqa: E402

T_IMPORT = time.perf_counter() - T0


def label_mask(path, label):
    """The object's voxels and the image's voxel-to-world affine."""
    img = nib.load(path)
    data = np.asanyarray(img.dataobj)
    if label in (None, "binary", "nonzero"):
        mask = data != 0
    else:
        mask = np.rint(data) == float(label)
    if not mask.any():
        raise SystemExit(f"{path}: no voxel of label {label}")
    return mask, img.affine


def target_surface(mask, affine):
    """Marching cubes at 0.5 of the mask (cropped to its box, padded by one empty voxel), mapped
    to world coordinates by the affine; faces oriented so the enclosed volume is positive."""
    idx = np.argwhere(mask)
    lo = idx.min(axis=0)
    hi = idx.max(axis=0) + 1
    crop = mask[lo[0] : hi[0], lo[1] : hi[1], lo[2] : hi[2]]
    pad = np.pad(crop, 1).astype(np.float32)
    v, f, _, _ = marching_cubes(pad, level=0.5)
    ijk = v - 1.0 + lo
    world = ijk @ affine[:3, :3].T + affine[:3, 3]
    surf = trimesh.Trimesh(world, f, process=True)
    if surf.volume < 0:
        surf.invert()
    return surf


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--source", required=True, help="placed mesh, OFF/PLY/OBJ")
    ap.add_argument("--image", required=True)
    ap.add_argument("--label", default=None)
    ap.add_argument("--out", required=True, help="deformed mesh, .off")
    ap.add_argument("--info", required=True, help="JSON with parameters and timings")
    ap.add_argument(
        "--steps",
        default=None,
        help="nricp steps as JSON [[ws, wl, wn, max_iter], ...]; default: trimesh's",
    )
    a = ap.parse_args()

    t = time.perf_counter()
    mask, affine = label_mask(a.image, a.label)
    surf = target_surface(mask, affine)
    t_target = time.perf_counter() - t

    src = trimesh.load(a.source, process=False)
    n_src = len(src.vertices)
    faces = np.asarray(src.faces).copy()
    steps = json.loads(a.steps) if a.steps else None
    t = time.perf_counter()
    out = trimesh.registration.nricp_amberg(src, surf, steps=steps)
    t_nricp = time.perf_counter() - t
    if out.shape != (n_src, 3):
        raise SystemExit(f"nricp returned {out.shape}, expected ({n_src}, 3)")
    write_off(a.out, out, faces)
    info = {
        "trimesh": trimesh.__version__,
        "steps": steps if steps is not None else "trimesh default",
        "eps": 0.0001,
        "gamma": 1,
        "distance_threshold": 0.1,
        "use_faces": True,
        "use_vertex_normals": True,
        "target_vertices": int(len(surf.vertices)),
        "target_faces": int(len(surf.faces)),
        "source_vertices": int(n_src),
        "seconds_import": T_IMPORT,
        "seconds_target": t_target,
        "seconds_nricp": t_nricp,
        "seconds_total_in_process": time.perf_counter() - T0,
    }
    with open(a.info, "w") as f:
        json.dump(info, f, indent=1)


if __name__ == "__main__":
    main()
