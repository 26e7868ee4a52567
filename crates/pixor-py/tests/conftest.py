"""Fixtures of the `pixor` package's tests: the repository, the `pixor` binary whose
output the package must equal, and the shared KITTI frames.

The package is installed beforehand (tools/test_python.sh: `pip install ./crates/pixor-py`).
What a host lacks (the binary, the frames) skips the tests that need it, named and
appended to `PIXOR_SKIP_LOG` as pixor_testkit does; with `PIXOR_REQUIRE_PYTHON=1` (the
test command's setting) it fails them instead.
"""

import json
import os
import subprocess
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[3]
SAMPLE = ROOT / "tests" / "data" / "sample.bin"
MODEL = ROOT / "models" / "pixor-sim.onnx"


def skip_or_fail(check, missing, detail):
    """Skips `check` (recording it for the test command's summary), or fails it where
    PIXOR_REQUIRE_PYTHON=1 says the Python checks must run."""
    if os.environ.get("PIXOR_REQUIRE_PYTHON") == "1":
        pytest.fail(f"{check}: {missing} is required (PIXOR_REQUIRE_PYTHON) but missing: {detail}")
    log = os.environ.get("PIXOR_SKIP_LOG")
    if log:
        with open(log, "a") as f:
            f.write(f"{check}\t{missing}\t{detail}\n")
    pytest.skip(f"{check}: needs {missing}: {detail}")


def pixor_bin_path():
    """`PIXOR_BIN`, else the test build's binary, else the release one."""
    if os.environ.get("PIXOR_BIN"):
        return Path(os.environ["PIXOR_BIN"])
    debug = ROOT / "target" / "debug" / "pixor"
    return debug if debug.exists() else ROOT / "target" / "release" / "pixor"


def kitti_dir():
    """`PIXOR_KITTI_DIR`, else `../shared/data/kitti` beside the repository."""
    return Path(os.environ.get("PIXOR_KITTI_DIR") or ROOT.parent / "shared" / "data" / "kitti")


def kitti_files():
    """The shared KITTI sweeps, full and camera-cropped, sorted (empty if absent)."""
    files = []
    for sub in ("velodyne", "velodyne_reduced"):
        folder = kitti_dir() / sub
        if folder.is_dir():
            files += sorted(folder.glob("*.bin"))
    return files


@pytest.fixture(scope="session")
def pixor_bin():
    path = pixor_bin_path()
    if not path.exists():
        skip_or_fail(
            "pixor-py against the pixor binary",
            "pixor binary",
            f"no {path} (build it with cargo, or set PIXOR_BIN)",
        )
    return path


class Cli:
    """Runs `pixor detect` once per folder of sweeps and returns its JSON per frame."""

    def __init__(self, binary, out, kernels, threads):
        self.binary, self.out, self.kernels, self.threads = binary, out, kernels, threads
        self.done = set()

    def detections(self, path):
        path = Path(path)
        out = self.out / path.parent.name
        if path.parent not in self.done:
            files = sorted(str(p) for p in path.parent.glob("*.bin"))
            subprocess.run(
                [
                    str(self.binary), "detect", "--out", str(out), "--kernels", self.kernels,
                    "--threads", str(self.threads), *files,
                ],
                check=True,
                capture_output=True,
            )
            self.done.add(path.parent)
        return json.loads((out / f"{path.stem}.json").read_text())

    def error_line(self, *args):
        """The message `pixor` prints for a failing command, without its `pixor: error: `."""
        run = subprocess.run([str(self.binary), *args], capture_output=True, text=True)
        assert run.returncode != 0, run
        lines = [line for line in run.stderr.splitlines() if line.startswith("pixor: error: ")]
        assert lines, run.stderr
        return lines[0][len("pixor: error: "):]


@pytest.fixture(scope="session")
def cli(pixor_bin, tmp_path_factory, detector):
    # The same kernel path and threads as the detector: the runtime chooses nothing else.
    return Cli(pixor_bin, tmp_path_factory.mktemp("cli"), detector.kernels, detector.threads)


@pytest.fixture(scope="session")
def detector():
    import pixor

    return pixor.Detector(threads=2)


def assert_bitwise_equal(actual, expected):
    """Two detection arrays (or an array and `pixor detect`'s JSON list) hold the same
    boxes in the same order, every field bit for bit in its own dtype."""
    import pixor

    if isinstance(expected, list):
        expected = np.array(
            [tuple(d[f] for f in pixor.Detector.dtype.names) for d in expected],
            dtype=pixor.Detector.dtype,
        )
    assert actual.dtype == expected.dtype
    assert len(actual) == len(expected), (len(actual), len(expected))
    for field in actual.dtype.names:
        a = np.ascontiguousarray(actual[field])
        e = np.ascontiguousarray(expected[field])
        bits = np.uint64 if a.dtype.itemsize == 8 else np.uint32
        differ = np.flatnonzero(a.view(bits) != e.view(bits))
        assert differ.size == 0, f"{field} differs at {differ[:5]}: {a[differ[:5]]} vs {e[differ[:5]]}"
