"""Type stubs of the native module ``pixor._pixor`` (re-exported by ``pixor``)."""

import os
from typing import Any, ClassVar, Optional, Union

import numpy as np
import numpy.typing as npt

__version__: str

DEFAULT_MODEL: str
"""How errors and reports name the built-in model: ``models/pixor-sim.onnx (built in)``."""

StrPath = Union[str, "os.PathLike[str]"]

class PixorError(Exception):
    """What the PIXOR toolchain refuses; the message is the line ``pixor`` prints."""

class ModelError(PixorError):
    """A model that cannot be loaded: not ONNX, no valid pixor.config, or a graph the
    runtime cannot run."""

class FrameError(PixorError):
    """A sweep that cannot be detected; the detector stays usable for the next frame."""

class ExportError(PixorError):
    """A profile, weights file or network that ``export`` refuses."""

class Detector:
    """A loaded model that detects cars in sweep after sweep.

    ``model`` is a path, the bytes of an ``.onnx`` file, or None for the built-in
    ``models/pixor-sim.onnx``. ``threads`` workers run every stage;
    ``score_threshold`` and ``nms_iou`` override the model's thresholds; ``kernels``
    forces an instruction set (``"auto"``, ``"avx512"``, ``"avx2"``, ``"neon"``,
    ``"portable"``). Raises OSError for a model file that cannot be read,
    ModelError for one that cannot be loaded, ValueError for options out of range
    or kernels this CPU lacks.
    """

    dtype: ClassVar[np.dtype[np.void]]
    """The structured dtype of detections: x, y, yaw, w, l (float64), score (float32)."""

    def __init__(
        self,
        model: Union[StrPath, bytes, bytearray, None] = None,
        *,
        threads: int = 1,
        score_threshold: Optional[float] = None,
        nms_iou: Optional[float] = None,
        kernels: str = "auto",
    ) -> None: ...
    def detect(self, points: npt.NDArray[np.float32]) -> npt.NDArray[np.void]:
        """Detects cars in one sweep, a float32 (N, 4) array of x, y, z, reflectance
        (read in place when C-contiguous, copied once otherwise); returns a structured
        array of ``Detector.dtype``, best first. Raises ValueError for another dtype or
        shape, FrameError for a frame the detector refuses."""
    def detect_file(self, path: StrPath) -> npt.NDArray[np.void]:
        """Reads a KITTI velodyne ``.bin`` file and detects cars in it, as ``pixor
        detect`` does; errors name the file."""
    @property
    def last_timings(self) -> Optional[dict[str, float]]:
        """The last frame's seconds per stage: voxelize, network, decode_nms, total."""
    @property
    def config(self) -> dict[str, Any]:
        """The model's ``pixor.config`` as a new dict."""
    @property
    def threads(self) -> int:
        """Worker threads of the detector's pool."""
    @property
    def kernels(self) -> str:
        """The kernel path that runs: avx512, avx2, neon or portable (never auto)."""
    @property
    def score_threshold(self) -> float:
        """The score threshold in effect."""
    @property
    def nms_iou(self) -> float:
        """The NMS IoU threshold in effect."""
    @property
    def model_name(self) -> str:
        """How errors name the model: its path, the built-in name, or <model bytes>."""
    def __reduce__(self) -> tuple[Any, ...]: ...

def read_velodyne(path: StrPath) -> npt.NDArray[np.float32]:
    """Reads a KITTI velodyne ``.bin`` sweep as a float32 (N, 4) array: x, y, z,
    reflectance, exactly as stored. Raises OSError for a file that cannot be read,
    FrameError for one that is not a whole number of 16-byte records."""

def export(
    profile_toml: StrPath,
    out: StrPath,
    weights: Optional[StrPath] = None,
    seed: int = 0,
    fold_bn: bool = False,
    with_preprocess: bool = False,
    with_decode: bool = False,
) -> dict[str, Any]:
    """Builds the network of an architecture profile and writes it to ``out`` as ONNX
    with its ``pixor.config``, as ``pixor export`` does (``with_preprocess`` and
    ``with_decode``: the voxelizer and the decoder inside the graph); returns a summary (path,
    profile, input_shape, parameters, macs, batch_norms_folded). Raises OSError for a
    file that cannot be read or written, ExportError for what the builder refuses."""

def format_detections(
    boxes: npt.NDArray[Any],
    format: str = "json",
    *,
    calib: Optional[StrPath] = None,
    image_size: Optional[tuple[int, int]] = None,
) -> str:
    """The text of ``pixor detect``'s output file for ``boxes`` (``Detector.detect``'s
    array), byte for byte: ``"json"`` (``<frame>.json``) or ``"kitti"`` (``<frame>.txt``,
    result lines in the camera frame; needs ``calib``, the frame's calib file, and clips
    to ``image_size``, default 1242 × 375). Raises ValueError for another format or array,
    OSError or FrameError for a calib file that cannot be read."""

def parse_velodyne(data: bytes, name: StrPath) -> npt.NDArray[np.float32]:
    """A KITTI velodyne sweep from its bytes, as ``read_velodyne`` reads a file; ``name``
    names it in errors. Raises FrameError for a length that is not whole records."""

def read_image_sizes(path: StrPath) -> dict[str, tuple[int, int]]:
    """KITTI image sizes from a CSV (``frame,width,height,...``): frame → (width, height)."""
