"""`pixor.ray` on a local Ray cluster of 2 CPUs: every output equal to `pixor detect`'s
byte for byte, a corrupt frame reported while the rest are written, a rerun resuming,
and an actor killed mid-job costing nothing but its retry."""

import json
import os
import shutil
import subprocess
import sys

import pytest

from conftest import skip_or_fail

FRAMES = 20

try:
    import ray
except ImportError:
    ray = None


@pytest.fixture(scope="module")
def cluster():
    if ray is None:
        if os.environ.get("PIXOR_REQUIRE_RAY") == "1":
            pytest.fail("pixor.ray: ray is required (PIXOR_REQUIRE_RAY) but not installed")
        skip_or_fail("pixor.ray on a local cluster", "ray", "pip install 'ray[data]'")
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield
    ray.shutdown()


@pytest.fixture(scope="module")
def frames(pixor_bin, tmp_path_factory):
    """20 simulated sweeps with a truncated one among them, and `pixor detect`'s output."""
    root = tmp_path_factory.mktemp("ray")
    subprocess.run(
        [str(pixor_bin), "simulate", "--out", str(root / "sim"), "--frames", str(FRAMES), "--seed", "31"],
        check=True, capture_output=True,
    )
    inputs = root / "inputs"
    shutil.copytree(root / "sim" / "velodyne", inputs)
    expected = root / "expected"
    subprocess.run(
        [str(pixor_bin), "detect", "--out", str(expected), str(inputs)], check=True, capture_output=True
    )
    (inputs / "broken.bin").write_bytes((inputs / "000000.bin").read_bytes()[:100])
    return inputs, expected


def assert_same_outputs(out, expected):
    names = sorted(p.name for p in expected.glob("*.json"))
    assert len(names) == FRAMES
    written = sorted(p.name for p in out.glob("*.json") if p.name != "pixor-ray-failures.json")
    assert written == names
    for name in names:
        assert (out / name).read_bytes() == (expected / name).read_bytes(), name
    hidden = [p.name for p in out.iterdir() if p.name.startswith(".")]
    assert hidden == [], f"temporary files left: {hidden}"


def test_outputs_are_pixor_detects_and_a_bad_frame_is_reported(cluster, frames, tmp_path):
    import pixor.ray

    inputs, expected = frames
    out = tmp_path / "out"
    report = pixor.ray.run(inputs, out, actors=2, threads_per_actor=1, progress=False)
    assert (report.written, report.skipped, list(report.failed)) == (FRAMES, 0, ["broken"])
    reason = report.failed["broken"]["reason"]
    assert "broken.bin" in reason and "100" in reason, reason
    assert_same_outputs(out, expected)
    assert json.loads((out / pixor.ray.FAILURES).read_text()) == report.failed

    again = pixor.ray.run(inputs, out, actors=2, threads_per_actor=1, progress=False)
    assert (again.written, again.skipped, list(again.failed)) == (0, FRAMES, ["broken"])


def test_a_killed_actor_is_replaced_and_every_frame_written_once(cluster, frames, tmp_path):
    import pixor.ray

    inputs, expected = frames
    whole = tmp_path / "whole"
    shutil.copytree(inputs, whole, ignore=shutil.ignore_patterns("broken.bin"))
    out = tmp_path / "out"
    marker = tmp_path / "died"
    report = pixor.ray.run(
        whole, out, actors=2, threads_per_actor=1, progress=False, _die_on=("000007", str(marker))
    )
    assert marker.exists(), "the hook killed an actor"
    assert report.failed == {}
    # The dead actor's batch is retried: what it had written before dying is found whole
    # and skipped, the rest written.
    assert report.written + report.skipped == FRAMES, report
    assert_same_outputs(out, expected)


def test_the_command_exits_1_past_a_bad_frame(cluster, frames, tmp_path):
    inputs, expected = frames
    out = tmp_path / "out"
    run = subprocess.run(
        [sys.executable, "-m", "pixor.ray", str(inputs), "--out", str(out),
         "--actors", "1", "--threads-per-actor", "2", "--no-progress"],
        capture_output=True, text=True,
    )
    assert run.returncode == 1, run.stderr
    assert "broken.bin" in run.stderr
    assert_same_outputs(out, expected)


def test_pools_add_up_to_the_cluster():
    from pixor.ray import plan_pool

    assert plan_pool(8) == (4, 2)
    assert plan_pool(8, actors=8) == (8, 1)
    assert plan_pool(8, threads_per_actor=4) == (2, 4)
    assert plan_pool(1) == (1, 1)
    with pytest.raises(ValueError, match="actors is 0"):
        plan_pool(4, actors=0)


def test_a_uri_is_read_by_rays_readers_with_the_same_outputs(cluster, frames, tmp_path):
    import pixor.ray

    inputs, expected = frames
    out = tmp_path / "out"
    report = pixor.ray.run(f"file://{inputs}", out, actors=2, threads_per_actor=1, progress=False)
    # Through Ray's reader the bytes arrive in the actor: the same outputs, the same failure.
    assert (report.written, list(report.failed)) == (FRAMES, ["broken"])
    assert "broken.bin" in report.failed["broken"]["reason"]
    assert_same_outputs(out, expected)
    again = pixor.ray.run(f"file://{inputs}", out, actors=2, threads_per_actor=1, progress=False)
    assert (again.written, again.skipped) == (0, FRAMES)
