"""A `pixor.Detector` where Python runs it beside other work: pickled to another process,
inherited through `fork` after its pool has run, and run while other threads run."""

import multiprocessing
import pickle
import threading
import time

import numpy as np
import pytest

import pixor
from conftest import MODEL, SAMPLE, assert_bitwise_equal, kitti_files

# Inherited by forked children: made, and run, in the parent.
_PARENT_DETECTOR = None


def _detect_inherited(path):
    return _PARENT_DETECTOR.detect_file(path)


def _detect_shipped(detector, path):
    return detector.detect_file(path), detector.threads, detector.model_name


def test_pickle_round_trip_gives_the_same_detector():
    for original in (
        pixor.Detector(),
        pixor.Detector(MODEL, threads=2, score_threshold=0.4, nms_iou=0.3),
        pixor.Detector(MODEL.read_bytes(), kernels="portable"),
    ):
        copy = pickle.loads(pickle.dumps(original))
        assert type(copy) is pixor.Detector
        for attribute in ("model_name", "threads", "kernels", "score_threshold", "nms_iou", "config"):
            assert getattr(copy, attribute) == getattr(original, attribute), attribute
        assert_bitwise_equal(copy.detect_file(SAMPLE), original.detect_file(SAMPLE))
    # Errors come back from worker processes by pickle too.
    for error in (pixor.PixorError("a"), pixor.ModelError("b"), pixor.FrameError("c"), pixor.ExportError("d")):
        back = pickle.loads(pickle.dumps(error))
        assert type(back) is type(error) and str(back) == str(error)
    # The built-in model travels by name: every pixor carries it.
    assert len(pickle.dumps(pixor.Detector())) < 1000
    assert len(pickle.dumps(pixor.Detector(MODEL))) > MODEL.stat().st_size


@pytest.mark.filterwarnings("ignore:.*fork.*:DeprecationWarning")
def test_a_forked_pool_uses_the_parents_detector_after_it_ran():
    global _PARENT_DETECTOR
    frames = [SAMPLE] + kitti_files()[:3]
    _PARENT_DETECTOR = pixor.Detector(threads=2)
    # The parent's pool has started its threads before the fork.
    expected = [_PARENT_DETECTOR.detect_file(f) for f in frames]
    with multiprocessing.get_context("fork").Pool(2) as pool:
        got = pool.map_async(_detect_inherited, frames).get(timeout=120)
    for a, e in zip(got, expected):
        assert_bitwise_equal(a, e)
    # And the parent's detector still works in the parent.
    assert_bitwise_equal(_PARENT_DETECTOR.detect_file(SAMPLE), expected[0])


def test_a_spawned_process_gets_a_pickled_detector():
    detector = pixor.Detector(MODEL, threads=2)
    expected = detector.detect_file(SAMPLE)
    with multiprocessing.get_context("spawn").Pool(1) as pool:
        cars, threads, name = pool.apply_async(_detect_shipped, (detector, SAMPLE)).get(timeout=120)
    assert_bitwise_equal(cars, expected)
    assert (threads, name) == (2, str(MODEL))


def test_other_threads_run_while_a_frame_runs():
    detector = pixor.Detector()
    points = pixor.read_velodyne(SAMPLE)
    detector.detect(points)
    ticks = []
    stop = threading.Event()

    def tick():
        while not stop.is_set():
            ticks.append(time.perf_counter())

    ticker = threading.Thread(target=tick)
    ticker.start()
    try:
        time.sleep(0.05)
        start = time.perf_counter()
        detector.detect(points)
        end = time.perf_counter()
    finally:
        stop.set()
        ticker.join()
    inside = [t for t in ticks if start < t < end]
    # With the GIL held for the frame, the ticker would stop for its whole length.
    assert len(inside) > 100, f"{len(inside)} ticks in a {end - start:.3f} s frame"


def test_threads_share_one_detector_and_each_their_own():
    shared = pixor.Detector()
    points = pixor.read_velodyne(SAMPLE)
    expected = shared.detect(points)
    results, errors = [], []

    def work(detector):
        try:
            for _ in range(3):
                results.append(detector.detect(points))
        except Exception as e:  # reported below, not lost in the thread
            errors.append(e)

    threads = [threading.Thread(target=work, args=(d,)) for d in (shared, shared, pixor.Detector())]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=120)
    assert not errors and len(results) == 9
    for r in results:
        assert_bitwise_equal(r, expected)
    assert np.all(np.isfinite(expected["x"]))
