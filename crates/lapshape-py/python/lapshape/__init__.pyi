"""Type stubs of the lapshape package (see __init__.py and docs/python.md)."""

import os
from dataclasses import dataclass
from typing import Any, Callable, Dict, List, Mapping, Optional, Sequence, Tuple, Union

import numpy as np
import numpy.typing as npt

PathLike = Union[str, "os.PathLike[str]"]
Vertices = npt.NDArray[Union[np.float64, np.float32]]
Faces = npt.NDArray[Union[np.int32, np.int64, np.uint32, np.uint64]]
MeshInput = Union[PathLike, Tuple[Vertices, Faces], Any]  # also trimesh.Trimesh, pyvista.PolyData
ImageInput = Union[PathLike, Tuple[npt.NDArray[Any], npt.NDArray[np.float64]], Any]  # also nibabel
ConfigInput = Union[None, PathLike, Mapping[str, Any]]
LandmarksInput = Union[None, PathLike, Mapping[str, Union[int, Tuple[float, float, float]]]]

__version__: str

class LapshapeError(Exception):
    """Base class of every lapshape error."""

    kind: str
    path: Optional[str]
    message: str

class IoError(LapshapeError): ...
class UnsupportedFormat(LapshapeError): ...
class FormatError(LapshapeError): ...
class TooLarge(LapshapeError): ...
class InvalidMesh(LapshapeError): ...
class InvalidImage(LapshapeError): ...
class BadInput(LapshapeError): ...
class NumericalError(LapshapeError): ...
class FitFailed(LapshapeError): ...
class OutputExists(LapshapeError): ...

@dataclass
class FitResult:
    """What fit() returns: fitted vertices in the template's order, report, QC and flags."""

    vertices: npt.NDArray[np.float64]
    faces: npt.NDArray[np.int64]
    placed: npt.NDArray[np.float64]
    point_data: Dict[str, npt.NDArray[np.float64]]
    report: Dict[str, Any]
    qc: Dict[str, Any]
    flags: List[str]
    converged: bool
    landmarks: Dict[str, Tuple[float, float, float]]
    warnings: List[str]
    @property
    def dice(self) -> float:
        """Dice overlap of the fitted mesh with the target (Eq. 6)."""
    def save(self, path: PathLike) -> None:
        """Write the fitted mesh with its point data (as `lapshape fit -o PATH`)."""
    def to_trimesh(self) -> Any:
        """The fitted mesh as a trimesh.Trimesh (vertex order kept)."""
    def to_pyvista(self) -> Any:
        """The fitted mesh as a pyvista.PolyData with its point data."""

def fit(
    template: MeshInput,
    image: ImageInput,
    label: Union[str, int] = "binary",
    config: ConfigInput = None,
    landmarks: LandmarksInput = None,
) -> FitResult:
    """Fit the template to the object of the image (bit-identical to `lapshape fit`)."""

def template(
    image: ImageInput,
    label: Union[str, int] = "binary",
    smooth: Optional[float] = None,
    vertices: Optional[int] = None,
    genus: Optional[int] = None,
) -> Dict[str, Any]:
    """A template surface from one segmentation: {"vertices", "faces", "report"}."""

def group_template(
    manifest: PathLike,
    label: Union[str, int] = "binary",
    smooth: Optional[float] = None,
    vertices: Optional[int] = None,
    genus: Optional[int] = None,
    rounds: int = 0,
    tolerance: Optional[float] = None,
    reference: str = "closest",
    config: ConfigInput = None,
) -> Dict[str, Any]:
    """The group template of a manifest's subjects (`lapshape template --manifest`)."""

def eval(
    mesh: MeshInput,
    image: ImageInput,
    label: Union[str, int] = "binary",
    template: Optional[MeshInput] = None,
    truth: Optional[MeshInput] = None,
) -> Dict[str, Any]:
    """The measures of `lapshape eval` (Dice, surface distances, relative SD, ...)."""

def batch(
    manifest: PathLike,
    template: PathLike,
    output: PathLike,
    config: ConfigInput = None,
    landmarks: Optional[PathLike] = None,
    label: Union[str, int] = "binary",
    jobs: Optional[int] = None,
    dice_threshold: Optional[float] = None,
    force: bool = False,
    progress: Optional[Callable[[int, int, Dict[str, Any]], Any]] = None,
) -> Dict[str, Any]:
    """`lapshape batch` with a progress callback; Ctrl-C stops it between subjects."""

def stats(
    output: PathLike,
    meshes: Optional[PathLike] = None,
    manifest: Optional[PathLike] = None,
    variables: Optional[PathLike] = None,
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
    """`lapshape stats`: alignment, shape model and permutation inference, written to output."""

def read_mesh(
    path: PathLike,
) -> Tuple[npt.NDArray[np.float64], npt.NDArray[np.int64], Dict[str, npt.NDArray[np.float64]]]:
    """Read a mesh file: (vertices, faces, point_data)."""

def write_mesh(
    path: PathLike,
    vertices: Union[Vertices, MeshInput],
    faces: Optional[Faces] = None,
    point_data: Optional[Mapping[str, npt.NDArray[Any]]] = None,
) -> None:
    """Write a mesh (format by extension) with optional point data, atomically."""

def read_image(path: PathLike) -> Tuple[npt.NDArray[np.float32], npt.NDArray[np.float64]]:
    """Read an image: (data [i, j, k] float32, affine voxel -> RAS mm)."""

def write_image(path: PathLike, data: npt.NDArray[Any], affine: npt.NDArray[np.float64]) -> None:
    """Write a 3-D array and its affine as an image (format by extension), atomically."""

def default_config() -> Dict[str, Any]:
    """The default fit configuration as a dict of its TOML keys."""

def config_toml(config: ConfigInput = None) -> str:
    """The configuration as documented TOML (`lapshape fit --print-config`)."""

def from_nibabel(img: Any) -> Tuple[npt.NDArray[Any], npt.NDArray[np.float64]]:
    """A nibabel image as (data, affine)."""

def to_nibabel(data: npt.NDArray[Any], affine: npt.NDArray[np.float64]) -> Any:
    """(data, affine) as a nibabel.Nifti1Image."""

def from_trimesh(mesh: Any) -> Tuple[npt.NDArray[np.float64], npt.NDArray[Any]]:
    """A trimesh.Trimesh as (vertices, faces)."""

def to_trimesh(vertices: Vertices, faces: Faces) -> Any:
    """(vertices, faces) as a trimesh.Trimesh (process=False: vertex order kept)."""

def from_pyvista(poly: Any) -> Tuple[npt.NDArray[np.float64], npt.NDArray[Any]]:
    """A triangulated pyvista.PolyData as (vertices, faces)."""

def to_pyvista(
    vertices: Vertices, faces: Faces, point_data: Optional[Mapping[str, npt.NDArray[Any]]] = None
) -> Any:
    """(vertices, faces) and point data as a pyvista.PolyData."""
