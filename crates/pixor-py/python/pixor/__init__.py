"""PIXOR, the bird's-eye-view LiDAR car detector, for Python and numpy.

The same Rust runtime as the ``pixor`` command, so the same boxes, bit for bit::

    import pixor

    detector = pixor.Detector()                 # the built-in models/pixor-sim.onnx
    cars = detector.detect_file("tests/data/sample.bin")
    print(cars["x"], cars["y"], cars["score"])  # a numpy structured array, best first

    points = pixor.read_velodyne("000000.bin")  # float32 (N, 4): x, y, z, reflectance
    cars = detector.detect(points)
    print(detector.last_timings)                # seconds per stage of that frame

- ``Detector(model=None, *, threads=1, score_threshold=None, nms_iou=None,
  kernels="auto")``: a model from a path, from bytes, or the built-in one.
  ``detect(points)`` and ``detect_file(path)`` return fields x, y, yaw, w, l
  (float64) and score (float32) in the LiDAR frame. The GIL is released while a
  frame runs; a detector pickles (multiprocessing, Ray, Spark) and survives ``fork``.
- ``read_velodyne(path)``: a KITTI ``.bin`` sweep as a float32 (N, 4) array.
- ``export(profile_toml, out, weights=None, seed=0, fold_bn=False)``: ``pixor export``.
- ``format_detections(boxes, "json" | "kitti", calib=..., image_size=...)``: the text of
  ``pixor detect``'s output file; ``parse_velodyne(data, name)`` for sweeps held as
  bytes, ``read_image_sizes(csv)``.
- ``pixor.ray`` (extra ``pixor[ray]``): detection over a dataset on a Ray cluster,
  ``python -m pixor.ray INPUT --out DIR``.

Errors carry the line the ``pixor`` binary prints: ``OSError`` for a file that
cannot be read or written, ``PixorError`` (``ModelError``, ``FrameError``,
``ExportError``) for what the toolchain refuses, ``ValueError`` for an argument
out of range or an array that is not float32 (N, 4).
"""

from ._pixor import (
    DEFAULT_MODEL,
    Detector,
    ExportError,
    FrameError,
    ModelError,
    PixorError,
    __version__,
    export,
    format_detections,
    parse_velodyne,
    read_image_sizes,
    read_velodyne,
)

__all__ = [
    "DEFAULT_MODEL",
    "Detector",
    "ExportError",
    "FrameError",
    "ModelError",
    "PixorError",
    "__version__",
    "export",
    "format_detections",
    "parse_velodyne",
    "read_image_sizes",
    "read_velodyne",
]
