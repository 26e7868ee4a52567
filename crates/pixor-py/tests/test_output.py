"""`format_detections` writes what `pixor detect` writes (JSON and KITTI result lines),
`parse_velodyne` reads bytes as `read_velodyne` reads files."""

import subprocess

import numpy as np
import pytest

import pixor


@pytest.fixture(scope="module")
def scenes(pixor_bin, tmp_path_factory):
    """Three simulated frames with calib and image sizes, and both of `pixor detect`'s outputs."""
    root = tmp_path_factory.mktemp("output")
    subprocess.run([str(pixor_bin), "simulate", "--out", str(root), "--frames", "3", "--seed", "7"],
                   check=True, capture_output=True)
    velodyne = root / "velodyne"
    subprocess.run([str(pixor_bin), "detect", "--out", str(root / "json"), str(velodyne)],
                   check=True, capture_output=True)
    subprocess.run([str(pixor_bin), "detect", "--format", "kitti", "--calib-dir", str(root / "calib"),
                    "--image-sizes", str(root / "image_2_sizes.csv"), "--out", str(root / "kitti"),
                    str(velodyne)], check=True, capture_output=True)
    return root


def test_both_formats_are_pixor_detects_byte_for_byte(scenes, detector):
    sizes = pixor.read_image_sizes(scenes / "image_2_sizes.csv")
    frames = sorted(p.stem for p in (scenes / "velodyne").glob("*.bin"))
    assert len(frames) == 3 and set(frames) <= set(sizes)
    lines = 0
    for frame in frames:
        boxes = detector.detect_file(scenes / "velodyne" / f"{frame}.bin")
        assert pixor.format_detections(boxes) == (scenes / "json" / f"{frame}.json").read_text()
        kitti = pixor.format_detections(boxes, "kitti", calib=scenes / "calib" / f"{frame}.txt",
                                        image_size=sizes[frame])
        assert kitti == (scenes / "kitti" / f"{frame}.txt").read_text()
        lines += kitti.count("\n")
    assert lines > 0, "the frames have cars in the camera's view"


def test_bytes_read_as_the_file_and_bad_arguments_say_why(scenes):
    path = scenes / "velodyne" / "000000.bin"
    data = path.read_bytes()
    assert np.array_equal(pixor.parse_velodyne(data, "x.bin"), pixor.read_velodyne(path))
    with pytest.raises(pixor.FrameError, match=r"^cut\.bin: .*100"):
        pixor.parse_velodyne(data[:100], "cut.bin")
    with pytest.raises(ValueError, match="boxes must be the array Detector.detect returns"):
        pixor.format_detections(np.zeros((3, 6)))
    empty = np.zeros(0, dtype=pixor.Detector.dtype)
    assert pixor.format_detections(empty) == "[]"
    with pytest.raises(ValueError, match='format is "xml"'):
        pixor.format_detections(empty, "xml")
    with pytest.raises(ValueError, match="needs calib"):
        pixor.format_detections(empty, "kitti")
