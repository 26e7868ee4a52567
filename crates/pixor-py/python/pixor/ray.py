"""Detection over a whole dataset of sweeps on Ray Data, each frame's output as `pixor detect` writes it.

    python -m pixor.ray INPUT --out DIR [--model M] [--format json|kitti] [--calib-dir D]
        [--actors N] [--threads-per-actor T] [--address ADDR]

INPUT is a folder of KITTI velodyne `.bin` sweeps, one file, or any path Ray's file
readers take (`s3://bucket/prefix`, ...). The frames go through a pool of actors
(`Dataset.map_batches` with a stateful class): each actor loads the model once and
detects with `T` threads, and `N × T` is the cluster's CPUs unless both are given. Each
frame's boxes are written to `DIR/<frame>.json` (or `.txt`, KITTI label lines in the
camera frame, with `--calib-dir`), byte for byte what `pixor detect` writes, through a
temporary file and a rename: a frame's output is whole or absent. Frames whose output
exists are skipped, so rerunning a job resumes it. A frame that cannot be read or
detected is recorded with its reason in `DIR/pixor-ray-failures.json` and the job goes
on; the command then exits 1. An actor that dies is restarted by Ray and its frames retried.

From Python: `pixor.ray.run(input, out, ...)` returns a `JobReport`.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
import tempfile
import time
from pathlib import Path
from typing import Optional, Sequence, Union

import numpy as np

import pixor

__all__ = ["FAILURES", "JobReport", "plan_pool", "run", "main"]


@dataclasses.dataclass
class JobReport:
    """What a job did: frames written, skipped (already there) and failed, with reasons."""

    written: int = 0
    skipped: int = 0
    failed: dict = dataclasses.field(default_factory=dict)
    seconds: float = 0.0
    actors: int = 0
    threads_per_actor: int = 0

    @property
    def frames(self) -> int:
        return self.written + self.skipped + len(self.failed)


def plan_pool(cpus: int, actors: Optional[int] = None, threads_per_actor: Optional[int] = None):
    """Actors and threads per actor that add up to `cpus`: what is given is kept, the rest
    derived; by default two threads per actor (the detector scales best to two)."""
    if cpus < 1:
        raise ValueError(f"the cluster has {cpus} CPUs")
    for name, value in (("actors", actors), ("threads_per_actor", threads_per_actor)):
        if value is not None and value < 1:
            raise ValueError(f"{name} is {value}, expected at least 1")
    if actors is None and threads_per_actor is None:
        threads_per_actor = min(2, cpus)
    if actors is None:
        actors = max(1, cpus // threads_per_actor)
    if threads_per_actor is None:
        threads_per_actor = max(1, cpus // actors)
    return actors, threads_per_actor


_EXTENSIONS = {"json": "json", "kitti": "txt"}

#: The file in the output folder that lists the frames that failed, with their reasons.
FAILURES = "pixor-ray-failures.json"


def _frame_name(path: str) -> str:
    name = path.rstrip("/").rsplit("/", 1)[-1]
    return name[: -len(".bin")] if name.endswith(".bin") else name


def _write_atomically(path: Path, text: str) -> None:
    fd, temporary = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as file:
            file.write(text)
        os.replace(temporary, path)
    except BaseException:
        try:
            os.unlink(temporary)
        except FileNotFoundError:
            pass
        raise


class _FrameDetector:
    """The actor: holds one detector (unpickled once per actor: the model loads there),
    then detects and writes the frames of each batch."""

    def __init__(self, detector, out, output_format, calib_dir, image_sizes, die_on=None):
        self.detector = detector
        self.out = Path(out)
        self.format = output_format
        self.calib_dir = Path(calib_dir) if calib_dir else None
        self.image_sizes = image_sizes
        # Test hook: (frame, marker file): the first actor to reach that frame dies.
        self.die_on = die_on

    def _maybe_die(self, frame):
        if self.die_on and frame == self.die_on[0]:
            try:
                fd = os.open(self.die_on[1], os.O_CREAT | os.O_EXCL | os.O_WRONLY)
            except FileExistsError:
                return
            os.close(fd)
            os._exit(1)

    def _one(self, path, data):
        frame = _frame_name(path)
        target = self.out / f"{frame}.{_EXTENSIONS[self.format]}"
        if target.exists():
            return frame, "skipped", ""
        self._maybe_die(frame)
        try:
            if data is None:
                boxes = self.detector.detect_file(path)
            else:
                boxes = self.detector.detect(pixor.parse_velodyne(bytes(data), path))
            if self.format == "json":
                text = pixor.format_detections(boxes, "json")
            else:
                text = pixor.format_detections(
                    boxes, "kitti", calib=self.calib_dir / f"{frame}.txt", image_size=self.image_sizes.get(frame)
                )
            _write_atomically(target, text)
        except (pixor.PixorError, OSError, ValueError) as error:
            reason = str(error)
            return frame, "failed", reason if path in reason else f"{path}: {reason}"
        return frame, "written", ""

    def __call__(self, batch):
        paths = [str(p) for p in batch["path"]]
        data = batch["bytes"] if "bytes" in batch else [None] * len(paths)
        rows = [self._one(p, d) for p, d in zip(paths, data)]
        column = lambda i: np.array([r[i] for r in rows], dtype=object)  # noqa: E731
        return {"frame": column(0), "path": np.array(paths, dtype=object), "status": column(1), "reason": column(2)}


def _local_frames(input_path: Path):
    if input_path.is_dir():
        return sorted(str(p) for p in input_path.glob("*.bin"))
    return [str(input_path)]


def run(
    input: Union[str, os.PathLike],
    out: Union[str, os.PathLike],
    *,
    model: Union[str, os.PathLike, bytes, None] = None,
    format: str = "json",
    calib_dir: Union[str, os.PathLike, None] = None,
    image_sizes: Union[str, os.PathLike, None] = None,
    actors: Optional[int] = None,
    threads_per_actor: Optional[int] = None,
    address: Optional[str] = None,
    score_threshold: Optional[float] = None,
    nms_iou: Optional[float] = None,
    kernels: str = "auto",
    progress: bool = True,
    _die_on: Optional[tuple] = None,
) -> JobReport:
    """Runs the job (see the module's documentation) and returns its report.

    Connects to the Ray cluster at `address`, or uses the one this process already
    joined, or starts a local one. `model` is a path, bytes or None (the built-in model)."""
    import ray

    if format not in ("json", "kitti"):
        raise ValueError(f"format is {format!r}, expected 'json' or 'kitti'")
    if format == "kitti" and calib_dir is None:
        raise ValueError("format 'kitti' needs calib_dir (the KITTI calib files <frame>.txt)")
    started = time.perf_counter()
    sizes = pixor.read_image_sizes(image_sizes) if image_sizes else {}
    out = Path(out)

    if not ray.is_initialized():
        ray.init(address=address, log_to_driver=False, include_dashboard=False)
    cpus = int(ray.cluster_resources().get("CPU", 1))
    actors, threads = plan_pool(cpus, actors, threads_per_actor)
    # Loaded here first, so that a bad model or option fails before any actor starts;
    # each actor gets it by pickle (the model's bytes and these options).
    detector = pixor.Detector(
        model, threads=threads, score_threshold=score_threshold, nms_iou=nms_iou, kernels=kernels
    )
    out.mkdir(parents=True, exist_ok=True)

    report = JobReport(actors=actors, threads_per_actor=threads)
    source = str(input)
    extension = _EXTENSIONS[format]
    if "://" in source:
        # No CPU for the read tasks: the actors hold every CPU the pool was sized to, and
        # reads that waited for one would never run.
        dataset = ray.data.read_binary_files(source, include_paths=True, file_extensions=["bin"], num_cpus=0)
    else:
        frames = _local_frames(Path(source))
        if not frames:
            raise ValueError(f"{source}: no .bin sweeps")
        pending = [p for p in frames if not (out / f"{_frame_name(p)}.{extension}").exists()]
        report.skipped = len(frames) - len(pending)
        if not pending:
            report.seconds = time.perf_counter() - started
            return report
        # The actors read the files: a frame that cannot be read is that frame's failure.
        dataset = ray.data.from_items([{"path": p} for p in pending], override_num_blocks=min(len(pending), 2 * cpus))
    results = dataset.map_batches(
        _FrameDetector,
        fn_constructor_kwargs=dict(
            detector=detector,
            out=str(out),
            output_format=format,
            calib_dir=str(calib_dir) if calib_dir else None,
            image_sizes=sizes,
            die_on=_die_on,
        ),
        batch_size=1,
        compute=ray.data.ActorPoolStrategy(size=actors),
        num_cpus=threads,
        batch_format="numpy",
        # Ray Data restarts a dead actor and retries its tasks by default (max_restarts
        # and max_task_retries -1); a retried frame finds its output whole or absent.
    )
    for batch in results.iter_batches(batch_size=1, batch_format="numpy"):
        for frame, path, status, reason in zip(batch["frame"], batch["path"], batch["status"], batch["reason"]):
            if status == "written":
                report.written += 1
            elif status == "skipped":
                report.skipped += 1
            else:
                report.failed[str(frame)] = {"path": str(path), "reason": str(reason)}
                print(f"pixor.ray: {reason}", file=sys.stderr)
            if progress:
                elapsed = time.perf_counter() - started
                print(
                    f"\rpixor.ray: {report.written} written, {report.skipped} skipped, "
                    f"{len(report.failed)} failed, {report.written / elapsed:.2f} frames/s",
                    end="",
                    file=sys.stderr,
                )
    if progress:
        print(file=sys.stderr)
    # An actor that died while writing left its temporary file; the job is over, so
    # nothing is writing into `out` any more.
    for stale in out.glob(".*.tmp"):
        stale.unlink(missing_ok=True)
    failed_path = out / FAILURES
    if report.failed:
        _write_atomically(failed_path, json.dumps(report.failed, indent=2, sort_keys=True) + "\n")
    elif failed_path.exists():
        failed_path.unlink()
    report.seconds = time.perf_counter() - started
    return report


def _parse_args(argv):
    parser = argparse.ArgumentParser(prog="python -m pixor.ray", description=__doc__.splitlines()[0])
    parser.add_argument("input", help="folder of .bin sweeps, one sweep, or a path Ray's readers take")
    parser.add_argument("--out", required=True, help="output folder")
    parser.add_argument("--model", help="model written by `pixor export` (default: the built-in model)")
    parser.add_argument("--format", choices=["json", "kitti"], default="json")
    parser.add_argument("--calib-dir", help="KITTI calib files <frame>.txt (for --format kitti)")
    parser.add_argument("--image-sizes", help="CSV of image sizes for clipping KITTI 2D boxes")
    parser.add_argument("--actors", type=int, help="actors in the pool (default: CPUs / threads)")
    parser.add_argument("--threads-per-actor", type=int, help="detector threads in each actor")
    parser.add_argument("--address", help="Ray cluster address (default: a local cluster)")
    parser.add_argument("--score-threshold", type=float)
    parser.add_argument("--nms-iou", type=float)
    parser.add_argument("--kernels", default="auto")
    parser.add_argument("--no-progress", action="store_true")
    return parser.parse_args(argv)


def main(argv: Optional[Sequence[str]] = None) -> int:
    """The command line; returns the exit status (1 when a frame failed)."""
    args = _parse_args(argv)
    try:
        report = run(
            args.input,
            args.out,
            model=args.model,
            format=args.format,
            calib_dir=args.calib_dir,
            image_sizes=args.image_sizes,
            actors=args.actors,
            threads_per_actor=args.threads_per_actor,
            address=args.address,
            score_threshold=args.score_threshold,
            nms_iou=args.nms_iou,
            kernels=args.kernels,
            progress=not args.no_progress,
        )
    except ImportError as error:
        print(f"pixor.ray: {error} (install the extra: pip install 'pixor[ray]')", file=sys.stderr)
        return 2
    except (pixor.PixorError, OSError, ValueError) as error:
        print(f"pixor.ray: {error}", file=sys.stderr)
        return 1
    rate = report.written / report.seconds if report.seconds else 0.0
    print(
        f"{report.frames} frame(s) → {args.out}: {report.written} written, {report.skipped} skipped, "
        f"{len(report.failed)} failed; {report.actors} actor(s) × {report.threads_per_actor} thread(s), "
        f"{report.seconds:.1f} s, {rate:.2f} frames/s",
        file=sys.stderr,
    )
    return 1 if report.failed else 0


if __name__ == "__main__":
    sys.exit(main())
