"""KITTI-format scenes as training samples: points, car boxes in the LiDAR frame, augmentation,
the BEV tensor (tools/voxelize_reference.py, bit-equal to the Rust voxelizer) and the targets."""

import math
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
import eval_reference  # noqa: E402  (KITTI label and calib readers, label -> LiDAR box)
import voxelize_reference  # noqa: E402

from .targets import Encoder  # noqa: E402

# Height in the LiDAR frame at which the camera's view is tested for the ignore mask:
# about a car's centre (the sensor is 1.73 m above the ground).
VIEW_TEST_Z = -1.0
TRAINED_KINDS = {"car"}


class Scene:
    """One frame of a KITTI-format folder: velodyne/, label_2/, calib/, image_2_sizes.csv."""

    def __init__(self, root, frame, image_size):
        root = Path(root)
        self.name = frame
        self.points = voxelize_reference.read_bin(root / "velodyne" / f"{frame}.bin")
        self.calib = eval_reference.read_calib(root / "calib" / f"{frame}.txt")
        self.image_size = image_size
        labels = eval_reference.read_labels(root / "label_2" / f"{frame}.txt")
        self.boxes = [eval_reference.to_lidar(l, self.calib)[1] for l in labels if l["kind"].lower() in TRAINED_KINDS]

    def in_view(self, x, y):
        """Whether LiDAR points (x, y, VIEW_TEST_Z) project inside the image."""
        p2, rot, trans = self.calib
        xyz = np.stack([x.ravel(), y.ravel(), np.full(x.size, VIEW_TEST_Z)])
        cam = rot @ xyz + trans[:, None]
        h = p2 @ np.vstack([cam, np.ones(x.size)])
        depth = h[2]
        with np.errstate(divide="ignore", invalid="ignore"):
            u, v = h[0] / depth, h[1] / depth
        ok = (depth > eval_reference.MIN_DEPTH) & (u >= 0) & (u < self.image_size[0]) & (v >= 0) & (v < self.image_size[1])
        return ok.reshape(x.shape)


def read_image_sizes(root):
    """Image 2 sizes by frame from image_2_sizes.csv; empty (so 1242 x 375) without one."""
    sizes = {}
    path = Path(root) / "image_2_sizes.csv"
    if not path.exists():
        return sizes
    for line in path.read_text().splitlines()[1:]:
        frame, width, height = line.split(",")[:3]
        sizes[frame] = (int(width), int(height))
    return sizes


def list_frames(root):
    sizes = read_image_sizes(root)
    frames = sorted(p.stem for p in (Path(root) / "velodyne").glob("*.bin"))
    if not frames:
        raise SystemExit(f"train: {root}/velodyne has no .bin frames")
    return [(f, sizes.get(f, (1242, 375))) for f in frames]


class Augmentation:
    """Flip across the x axis (y -> -y), then rotate by `angle` about z: p' = R F p."""

    def __init__(self, flip, angle):
        self.flip, self.angle = flip, angle
        self.cos, self.sin = math.cos(angle), math.sin(angle)

    @staticmethod
    def random(rng, max_degrees):
        return Augmentation(bool(rng.integers(2)), math.radians(rng.uniform(-max_degrees, max_degrees)))

    def points(self, pts):
        out = pts.copy()
        y = -pts[:, 1] if self.flip else pts[:, 1]
        x = pts[:, 0]
        out[:, 0] = (self.cos * x - self.sin * y).astype(np.float32)
        out[:, 1] = (self.sin * x + self.cos * y).astype(np.float32)
        return out

    def box(self, box):
        x, y, yaw, w, l = box
        if self.flip:
            y, yaw = -y, -yaw
        return (self.cos * x - self.sin * y, self.sin * x + self.cos * y, yaw + self.angle, w, l)

    def inverse_xy(self, x, y):
        ox = self.cos * x + self.sin * y
        oy = -self.sin * x + self.cos * y
        return ox, (-oy if self.flip else oy)


IDENTITY = Augmentation(False, 0.0)


class SampleMaker:
    """BEV input and targets of a scene under an augmentation, for one model config."""

    def __init__(self, config, ignore_scale):
        self.grid = voxelize_reference.Grid(config)
        self.encoder = Encoder(config)
        self.ignore_scale = ignore_scale

    def raw_targets(self, scene, aug=IDENTITY):
        boxes = [aug.box(b) for b in scene.boxes]
        ref_x, ref_y = self.encoder.reference_points()
        out_of_view = ~scene.in_view(*aug.inverse_xy(ref_x, ref_y))
        return self.encoder.label_maps(boxes, self.ignore_scale, out_of_view)

    def sample(self, scene, aug):
        bev, _ = self.grid.voxelize(aug.points(scene.points))
        score, valid, raw, positive = self.raw_targets(scene, aug)
        reg = self.encoder.normalize(raw.reshape(6, -1)).reshape(raw.shape)
        reg[:, ~positive] = 0.0
        return bev[0], score, valid, reg, positive
