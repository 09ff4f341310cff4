"""lapshape: fit a template triangle mesh to segmented 3-D label images.

Every fitted mesh keeps the template's vertex order and faces, so vertex ``i`` corresponds
across subjects (Laplacian deformation with progressive weighting, Kim & Park 2012,
doi:10.5626/JCSE.2012.6.3.219). The work runs in Rust with the GIL released.

Inputs are file paths (read exactly as the ``lapshape`` command line reads them) or in-memory
data:

* a mesh: a path, a ``(vertices, faces)`` tuple of numpy arrays (``(n, 3)`` float32/float64,
  ``(m, 3)`` int32/int64/uint32/uint64), a ``trimesh.Trimesh`` or a triangulated
  ``pyvista.PolyData``;
* an image: a path, a ``(data, affine)`` tuple (``data[i, j, k]`` any numeric or bool dtype,
  ``affine`` the 4x4 voxel -> RAS mm matrix, nibabel's convention) or a nibabel image.

Errors are ``LapshapeError`` subclasses, one per library error kind, with ``kind``, ``path``
and ``message`` attributes. nibabel, trimesh and pyvista are optional.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple

import numpy as np

from . import _lapshape
from ._lapshape import (  # noqa: F401  (re-exported)
    BadInput,
    FitFailed,
    FormatError,
    InvalidImage,
    InvalidMesh,
    IoError,
    LapshapeError,
    NumericalError,
    OutputExists,
    TooLarge,
    UnsupportedFormat,
    __version__,
    config_toml,
    default_config,
    read_image,
    read_mesh,
    write_image,
)

__all__ = [
    "FitResult",
    "fit",
    "template",
    "group_template",
    "eval",
    "batch",
    "stats",
    "read_mesh",
    "write_mesh",
    "read_image",
    "write_image",
    "default_config",
    "config_toml",
    "from_nibabel",
    "to_nibabel",
    "from_trimesh",
    "to_trimesh",
    "from_pyvista",
    "to_pyvista",
    "LapshapeError",
    "IoError",
    "UnsupportedFormat",
    "FormatError",
    "TooLarge",
    "InvalidMesh",
    "InvalidImage",
    "BadInput",
    "NumericalError",
    "FitFailed",
    "OutputExists",
]


# ----------------------------------------------------------------------------- conversions


def _is_path(x: Any) -> bool:
    return isinstance(x, (str, os.PathLike))


def from_nibabel(img: Any) -> Tuple[np.ndarray, np.ndarray]:
    """A nibabel image as ``(data, affine)``: the scaled voxel values (``get_fdata``, float64,
    indexed ``[i, j, k]``) and its voxel -> RAS mm affine (sform, else qform)."""
    data = np.asanyarray(img.dataobj)
    slope, inter = getattr(img.dataobj, "slope", 1.0), getattr(img.dataobj, "inter", 0.0)
    if slope not in (None, 1.0) or inter not in (None, 0.0):
        data = img.get_fdata()
    if data.ndim == 4 and data.shape[3] == 1:
        data = data[..., 0]
    return np.asarray(data), np.asarray(img.affine, dtype=np.float64)


def to_nibabel(data: np.ndarray, affine: np.ndarray) -> Any:
    """``(data, affine)`` as a ``nibabel.Nifti1Image`` (needs nibabel)."""
    import nibabel

    return nibabel.Nifti1Image(np.asarray(data), np.asarray(affine, dtype=np.float64))


def from_trimesh(mesh: Any) -> Tuple[np.ndarray, np.ndarray]:
    """A ``trimesh.Trimesh`` as ``(vertices, faces)`` (vertex order kept; load files with
    ``process=False`` so trimesh does not merge or reorder vertices)."""
    return np.asarray(mesh.vertices, dtype=np.float64), np.asarray(mesh.faces)


def to_trimesh(vertices: np.ndarray, faces: np.ndarray) -> Any:
    """``(vertices, faces)`` as a ``trimesh.Trimesh`` with ``process=False`` (the vertex order,
    hence the correspondence, is kept; needs trimesh)."""
    import trimesh

    return trimesh.Trimesh(vertices=np.asarray(vertices), faces=np.asarray(faces), process=False)


def from_pyvista(poly: Any) -> Tuple[np.ndarray, np.ndarray]:
    """A triangulated ``pyvista.PolyData`` as ``(vertices, faces)``; a mesh with other polygons
    is refused with ``BadInput`` (call ``poly.triangulate()`` first)."""
    faces = np.asarray(poly.faces)
    if faces.size % 4 != 0 or (faces.size and not np.all(faces.reshape(-1, 4)[:, 0] == 3)):
        raise BadInput("pyvista mesh: not all cells are triangles; call .triangulate() first")
    return np.asarray(poly.points, dtype=np.float64), faces.reshape(-1, 4)[:, 1:]


def to_pyvista(
    vertices: np.ndarray, faces: np.ndarray, point_data: Optional[Dict[str, np.ndarray]] = None
) -> Any:
    """``(vertices, faces)`` (and optional per-vertex arrays) as a ``pyvista.PolyData``
    (needs pyvista)."""
    import pyvista

    f = np.asarray(faces, dtype=np.int64)
    cells = np.hstack([np.full((len(f), 1), 3, dtype=np.int64), f]).ravel()
    poly = pyvista.PolyData(np.asarray(vertices, dtype=np.float64), cells)
    for name, values in (point_data or {}).items():
        poly.point_data[name] = values
    return poly


def _mesh_arg(x: Any) -> Any:
    """A path or ``(vertices, faces)`` tuple for the extension module."""
    if x is None or _is_path(x):
        return x
    if isinstance(x, tuple):
        return tuple(np.asarray(a) if not isinstance(a, np.ndarray) else a for a in x)
    if isinstance(x, list) and len(x) == 2:
        return _mesh_arg(tuple(x))
    mod = type(x).__module__.split(".")[0]
    if mod == "trimesh":
        return from_trimesh(x)
    if mod == "pyvista":
        return from_pyvista(x)
    raise BadInput(
        f"mesh: expected a path, a (vertices, faces) tuple, a trimesh.Trimesh or a "
        f"pyvista.PolyData, got {type(x).__name__}"
    )


def _image_arg(x: Any) -> Any:
    """A path or ``(data, affine)`` tuple for the extension module."""
    if _is_path(x):
        return x
    if isinstance(x, (tuple, list)) and len(x) == 2:
        return tuple(np.asarray(a) if not isinstance(a, np.ndarray) else a for a in x)
    if hasattr(x, "dataobj") and hasattr(x, "affine"):
        return from_nibabel(x)
    raise BadInput(
        f"image: expected a path, a (data, affine) tuple or a nibabel image, "
        f"got {type(x).__name__}"
    )


def write_mesh(
    path: "str | os.PathLike[str]",
    vertices: Any,
    faces: Optional[np.ndarray] = None,
    point_data: Optional[Dict[str, np.ndarray]] = None,
) -> None:
    """Write a mesh (VTK, PLY, OBJ, OFF, STL by extension) atomically. ``vertices`` may be an
    ``(n, 3)`` array (with ``faces``) or any mesh input (tuple, trimesh, pyvista);
    ``point_data`` maps names to ``(n,)`` or ``(n, 3)`` float64 arrays (kept by VTK and PLY)."""
    if faces is None:
        vertices, faces = _mesh_arg(vertices)
    pd = None
    if point_data is not None:
        pd = {k: np.asarray(v, dtype=np.float64) for k, v in point_data.items()}
    _lapshape.write_mesh(path, vertices, faces, pd)


# ----------------------------------------------------------------------------- operations


@dataclass
class FitResult:
    """What :func:`fit` returns.

    ``vertices`` (n, 3) float64 are the fitted positions in the template's vertex order;
    ``faces`` (m, 3) int64 the template's faces; ``placed`` the template after placement;
    ``point_data`` the arrays ``lapshape fit`` writes with the mesh (``displacement``,
    ``displacement_mm``, ``constraint_state``); ``report`` the JSON report of ``lapshape fit``
    as a dict, ``qc`` its ``qc`` part; ``flags`` the raised QC flag names; ``landmarks`` the
    fitted landmark positions; ``warnings`` the reader's and template's warnings.
    """

    vertices: np.ndarray
    faces: np.ndarray
    placed: np.ndarray
    point_data: Dict[str, np.ndarray]
    report: Dict[str, Any]
    qc: Dict[str, Any]
    flags: List[str]
    converged: bool
    landmarks: Dict[str, Tuple[float, float, float]] = field(default_factory=dict)
    warnings: List[str] = field(default_factory=list)

    @property
    def dice(self) -> float:
        """The Dice overlap of the fitted mesh's voxelisation with the target (Eq. 6)."""
        return float(self.qc["dice"])

    def save(self, path: "str | os.PathLike[str]") -> None:
        """Write the fitted mesh with its point data (as ``lapshape fit -o PATH``)."""
        write_mesh(path, self.vertices, self.faces, self.point_data)

    def to_trimesh(self) -> Any:
        """The fitted mesh as a ``trimesh.Trimesh`` (vertex order kept)."""
        return to_trimesh(self.vertices, self.faces)

    def to_pyvista(self) -> Any:
        """The fitted mesh as a ``pyvista.PolyData`` with the point data attached."""
        return to_pyvista(self.vertices, self.faces, self.point_data)


def fit(
    template: Any,
    image: Any,
    label: str = "binary",
    config: Any = None,
    landmarks: Any = None,
) -> FitResult:
    """Fit ``template`` to the object of ``image``; the result keeps the template's vertex order.

    ``template``: a mesh path, ``(vertices, faces)``, a trimesh.Trimesh or a pyvista.PolyData.
    ``image``: an image path, ``(data, affine)`` or a nibabel image.
    ``label``: which voxels form the object, as ``lapshape fit --label``: ``"binary"`` (the
    non-zero voxels of an image with one non-zero value), ``"nonzero"``, a label number
    (``"16"`` or ``16``) or a threshold (``">=0.5"``).
    ``config``: None (defaults), a TOML file path or a dict of its keys (see
    :func:`default_config` and :func:`config_toml`).
    ``landmarks``: None, a CSV path (``name,index`` or ``name,x,y,z``) or a dict name -> vertex
    index or (x, y, z).

    The same path inputs give bit-identical vertices to ``lapshape fit``. Raises a
    :class:`LapshapeError` subclass (``BadInput``, ``InvalidMesh``, ``InvalidImage``,
    ``FitFailed``, ...) with the library's message.
    """
    r = _lapshape.fit(_mesh_arg(template), _image_arg(image), str(label), config, landmarks)
    return FitResult(**r)


def template(
    image: Any,
    label: str = "binary",
    smooth: Optional[float] = None,
    vertices: Optional[int] = None,
    genus: Optional[int] = None,
) -> Dict[str, Any]:
    """A template surface from one segmentation (``lapshape template --image``): Gaussian
    smoothing (``smooth`` sigma mm, default 1.5), marching cubes, decimation and isotropic
    remeshing to about ``vertices`` vertices (default 3000), ``genus`` enforced if given.
    Returns ``{"vertices", "faces", "report"}``."""
    return _lapshape.template(_image_arg(image), str(label), smooth, vertices, genus)


def group_template(
    manifest: "str | os.PathLike[str]",
    label: str = "binary",
    smooth: Optional[float] = None,
    vertices: Optional[int] = None,
    genus: Optional[int] = None,
    rounds: int = 0,
    tolerance: Optional[float] = None,
    reference: str = "closest",
    config: Any = None,
) -> Dict[str, Any]:
    """The group template of a manifest's subjects (``lapshape template --manifest``): moment
    alignment to a reference (``"closest"`` to the mean volume, or ``"first"``), the mean shape
    image thresholded at 1/2, its surface as in :func:`template`; ``rounds`` of fit-and-average
    refinement (fits by ``config``) until the mean surface moves less than ``tolerance`` mm.
    Returns ``{"vertices", "faces", "report", "template_report", "mean_image", "subjects"}``
    (``mean_image`` is ``(data, affine)``, the fraction of subjects inside)."""
    return _lapshape.group_template(
        manifest, str(label), smooth, vertices, genus, rounds, tolerance, reference, config
    )


def eval(  # noqa: A001  (the command's name)
    mesh: Any,
    image: Any,
    label: str = "binary",
    template: Any = None,
    truth: Any = None,
) -> Dict[str, Any]:
    """The measures of ``lapshape eval``: Dice (Eq. 6) and surface distances between ``mesh``
    and the object of ``image``; with ``template`` (the mesh it was fitted from) the relative
    SD (Eq. 7) and flipped faces; with ``truth`` (a mesh in the template's vertex order) the
    correspondence error. Mesh and image inputs as for :func:`fit`."""
    return _lapshape.eval(
        _mesh_arg(mesh), _image_arg(image), str(label), _mesh_arg(template), _mesh_arg(truth)
    )


def batch(
    manifest: "str | os.PathLike[str]",
    template: "str | os.PathLike[str]",
    output: "str | os.PathLike[str]",
    config: Any = None,
    landmarks: "Optional[str | os.PathLike[str]]" = None,
    label: str = "binary",
    jobs: Optional[int] = None,
    dice_threshold: Optional[float] = None,
    force: bool = False,
    progress: Optional[Callable[[int, int, Dict[str, Any]], Any]] = None,
) -> Dict[str, Any]:
    """``lapshape batch``: fit ``template`` to every subject of ``manifest`` (CSV ``id,image``
    with optional ``label``, ``group`` and covariate columns) on ``jobs`` threads, writing
    ``output/<id>/`` and ``output/summary.csv``/``summary.json``; subjects whose ``done.json``
    matches their inputs are reused unless ``force``. ``progress(done, total, subject)`` is
    called after each subject with its summary row. Ctrl-C (KeyboardInterrupt) or an exception
    raised by ``progress`` stops the batch after the subjects running at that moment: they
    keep their outputs, the summary lists the subjects finished, and a rerun resumes. Returns
    the summary (``summary.json``) as a dict."""
    return _lapshape.batch(
        manifest, template, output, config, landmarks, str(label), jobs, dice_threshold, force,
        progress,
    )


def stats(
    output: "str | os.PathLike[str]",
    meshes: "Optional[str | os.PathLike[str]]" = None,
    manifest: "Optional[str | os.PathLike[str]]" = None,
    variables: "Optional[str | os.PathLike[str]]" = None,
    model: Optional[str] = None,
    contrasts: Sequence[str] = (),
    responses: Sequence[str] = ("normal", "vector"),
    permutations: int = 5000,
    seed: int = 0,
    tfce: bool = True,
    tfce_e: float = 1.0,
    tfce_h: float = 2.0,
    cluster_p: float = 0.001,
    scale: bool = False,
    modes: int = 10,
    specificity_samples: int = 1000,
    mode_sd: float = 2.0,
    figures: bool = True,
    force: bool = False,
    progress: Optional[Callable[[str, Any], Any]] = None,
) -> Dict[str, Any]:
    """``lapshape stats`` (docs/stats.md): generalised Procrustes alignment, the shape model
    and per-vertex permutation inference on corresponded meshes (``meshes`` a batch output or
    mesh folder, or ``manifest`` a CSV ``id,mesh``), written to ``output``. ``progress(event,
    value)`` receives ``("step", text)``, ``("permutations", label)``,
    ``("permutations_done", (k, total))`` and ``("tested", line)``. Returns ``{"output", "n_subjects",
    "excluded", "model", "tests", "seconds"}``."""
    return _lapshape.stats(
        output, meshes, manifest, variables, model, list(contrasts), list(responses),
        permutations, seed, tfce, tfce_e, tfce_h, cluster_p, scale, modes, specificity_samples,
        mode_sd, figures, force, progress,
    )
