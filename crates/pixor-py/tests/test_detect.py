"""`pixor.Detector` and `pixor.read_velodyne` against `pixor detect` and numpy: the same
boxes bit for bit, inputs of every layout, refusals that say what was expected."""

import numpy as np
import pytest

import pixor
from conftest import MODEL, SAMPLE, assert_bitwise_equal, kitti_dir, kitti_files, skip_or_fail

FRAMES = [SAMPLE] + kitti_files()


@pytest.mark.parametrize("path", FRAMES, ids=lambda p: f"{p.parent.name}/{p.name}")
def test_detect_file_equals_pixor_detect_bit_for_bit(path, detector, cli):
    expected = cli.detections(path)
    assert_bitwise_equal(detector.detect_file(path), expected)
    assert_bitwise_equal(detector.detect(pixor.read_velodyne(path)), expected)


def test_the_real_frames_are_there(request):
    # The comparison above runs on the shared frames only if they are found.
    if len(FRAMES) == 1:
        skip_or_fail(request.node.name, "KITTI frames", f"no .bin files under {kitti_dir()}")
    assert len(FRAMES) >= 11


def test_the_sample_has_cars(detector):
    # A comparison of empty lists would prove nothing.
    cars = detector.detect_file(SAMPLE)
    assert len(cars) > 0
    assert list(cars.dtype.names) == ["x", "y", "yaw", "w", "l", "score"]
    assert cars.dtype["x"] == np.float64 and cars.dtype["score"] == np.float32
    assert np.all(np.diff(cars["score"]) <= 0), "best first"


def test_every_layout_gives_the_same_boxes(detector):
    points = pixor.read_velodyne(SAMPLE)
    expected = detector.detect(points)
    wide = np.zeros((len(points), 8), dtype=np.float32)
    wide[:, ::2] = points
    layouts = {
        "fortran": np.asfortranarray(points),
        "strided columns": wide[:, ::2],
        "read-only buffer": np.frombuffer(points.tobytes(), dtype=np.float32).reshape(-1, 4),
        "little-endian spelled out": points.astype("<f4"),
    }
    for name, array in layouts.items():
        assert_bitwise_equal(detector.detect(array), expected), name
    assert len(detector.detect(np.zeros((0, 4), dtype=np.float32))) == 0


@pytest.mark.parametrize(
    "points, given",
    [
        (np.zeros((10, 4), dtype=np.float64), "a float64 array of shape (10, 4)"),
        (np.zeros((10, 3), dtype=np.float32), "a float32 array of shape (10, 3)"),
        (np.zeros(40, dtype=np.float32), "a float32 array of shape (40,)"),
        (np.zeros((2, 10, 4), dtype=np.float32), "a float32 array of shape (2, 10, 4)"),
        (np.zeros((10, 4), dtype=">f4"), "a >f4 array of shape (10, 4)"),
    ],
)
def test_other_dtypes_and_shapes_are_refused(detector, points, given):
    with pytest.raises(ValueError) as raised:
        detector.detect(points)
    message = str(raised.value)
    assert "points must be a float32 array of shape (N, 4)" in message, message
    assert given in message, message


def test_a_list_is_refused_with_the_fix(detector):
    with pytest.raises(TypeError, match=r"got list .*numpy\.asarray"):
        detector.detect([[1.0, 2.0, 0.0, 0.5]])


def test_a_missing_model_names_the_file_as_pixor_does(tmp_path, cli):
    missing = tmp_path / "missing.onnx"
    with pytest.raises(FileNotFoundError) as raised:
        pixor.Detector(missing)
    assert str(missing) in str(raised.value)
    out = str(tmp_path / "out")
    assert str(raised.value) == cli.error_line("detect", "--model", str(missing), "--out", out, str(SAMPLE))


def test_a_model_that_is_not_onnx_names_the_file_as_pixor_does(tmp_path, cli):
    bad = tmp_path / "bad.onnx"
    bad.write_bytes(b"\x08\x01 not a protobuf \xff\xff")
    with pytest.raises(pixor.ModelError) as raised:
        pixor.Detector(str(bad))
    assert isinstance(raised.value, pixor.PixorError)
    assert str(raised.value).startswith(f"{bad}: ")
    out = str(tmp_path / "out")
    assert str(raised.value) == cli.error_line("detect", "--model", str(bad), "--out", out, str(SAMPLE))
    with pytest.raises(pixor.ModelError, match=r"^<model bytes>: "):
        pixor.Detector(bad.read_bytes())


def test_bad_frames_name_the_file(tmp_path, detector, cli):
    short = tmp_path / "short.bin"
    short.write_bytes(b"\0" * 20)
    for call in (detector.detect_file, pixor.read_velodyne):
        with pytest.raises(pixor.FrameError, match="short.bin: size 20 bytes is not a multiple of 16"):
            call(short)
        with pytest.raises(FileNotFoundError, match="nothing.bin"):
            call(tmp_path / "nothing.bin")
    # As `pixor detect` reports it for that frame.
    message = cli.error_line("detect", "--out", str(tmp_path / "out"), str(short))
    with pytest.raises(pixor.FrameError) as raised:
        detector.detect_file(short)
    assert str(raised.value) == message
    # The detector goes on.
    assert len(detector.detect_file(SAMPLE)) > 0


def test_bytes_path_and_built_in_models_are_the_same_detector():
    expected = pixor.Detector().detect_file(SAMPLE)
    for model in (MODEL, str(MODEL), MODEL.read_bytes(), bytearray(MODEL.read_bytes())):
        assert_bitwise_equal(pixor.Detector(model).detect_file(SAMPLE), expected)
    assert pixor.Detector().model_name == pixor.DEFAULT_MODEL == "models/pixor-sim.onnx (built in)"
    assert pixor.Detector(MODEL).model_name == str(MODEL)
    assert pixor.Detector(MODEL.read_bytes()).model_name == "<model bytes>"
    with pytest.raises(TypeError, match="model must be a path"):
        pixor.Detector(42)


def test_options_are_checked_and_reported():
    detector = pixor.Detector(threads=2, score_threshold=0.9, nms_iou=0.2, kernels="portable")
    assert detector.threads == 2
    assert detector.kernels == "portable"
    assert detector.score_threshold == pytest.approx(0.9)
    assert detector.nms_iou == pytest.approx(0.2)
    assert np.all(detector.detect_file(SAMPLE)["score"] >= np.float32(0.9))
    assert pixor.Detector().kernels in ("avx512", "avx2", "neon", "portable")
    assert "threads=2" in repr(detector) and "portable" in repr(detector)
    with pytest.raises(ValueError, match="unknown kernel path"):
        pixor.Detector(kernels="avx-512")
    with pytest.raises(ValueError, match="at least one thread"):
        pixor.Detector(threads=0)
    with pytest.raises(ValueError, match=r"score threshold 1\.5 is not in \[0, 1\]"):
        pixor.Detector(score_threshold=1.5)


def test_stage_timings_of_the_last_frame():
    detector = pixor.Detector()
    assert detector.last_timings is None
    detector.detect_file(SAMPLE)
    t = detector.last_timings
    assert set(t) == {"voxelize", "network", "decode_nms", "total"}
    assert all(v >= 0 for v in t.values()) and t["network"] > 0
    assert t["total"] == pytest.approx(t["voxelize"] + t["network"] + t["decode_nms"])


def test_config_is_the_models_pixor_config(detector):
    config = detector.config
    assert set(config) >= {
        "format_version", "profile", "roi", "resolution", "channels", "input_shape",
        "output_stride", "target_mean", "target_std", "cell_anchor", "yaw_convention",
        "score_threshold", "nms_iou", "pre_nms_top_k",
    }
    assert config["input_shape"][0] == 1 and len(config["channels"]) == config["input_shape"][1]
    assert config["score_threshold"] == pytest.approx(detector.score_threshold)
    config["profile"] = "changed"
    assert detector.config["profile"] != "changed", "a new dict each time"


def test_read_velodyne_is_the_file_as_float32(tmp_path):
    points = pixor.read_velodyne(SAMPLE)
    assert points.dtype == np.float32 and points.shape[1] == 4 and points.flags.c_contiguous
    np.testing.assert_array_equal(points, np.fromfile(SAMPLE, dtype="<f4").reshape(-1, 4))
    empty = tmp_path / "empty.bin"
    empty.write_bytes(b"")
    assert pixor.read_velodyne(empty).shape == (0, 4)
