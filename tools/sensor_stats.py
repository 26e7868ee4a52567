"""Sensor and scene statistics of KITTI-format sweeps, for real and simulated folders side by side.

    python3 tools/sensor_stats.py --data real=../shared/data/kitti-extra --data sim=DIR \
        [--json OUT.json] [--plot OUT.png]

Each --data NAME=DIR names a folder with velodyne/*.bin, label_2/*.txt and calib/*.txt
(KITTI's layout, which `pixor simulate` writes). Printed, one column per folder:

- beams: the 64 rings of each sweep, recovered from the point order (each ring is one
  revolution in azimuth order; a new ring starts where the azimuth, read from the sweep's
  cut angle, drops), their elevation (the median of atan2(z, hypot(x, y)) over returns
  beyond 10 m, or beyond 4 m for a ring with under 300 such) and returns per ring; the firing step (median azimuth gap inside a ring) and firings per revolution.
- ray-drop: the fraction of firings that returned, per ring, and by range: a run of
  missing firings between two returns of one surface (ranges within 5 %) counts as that
  many drops at their mean range.
- ground: the spread (std) of z of the road returns 5-15 m ahead (|y| < 3 m), which is
  range noise plus road roughness, and the road's median z ahead of and behind the
  sensor (a forward tilt raises it ahead and lowers it behind).
- reflectance: histograms overall, on labelled cars (points inside a Car box) and on the
  ground (points within 0.3 m above the lowest return of their 2 m cell, outside cars).
- cars: points per labelled car by distance, how high they reach (the 95th percentile of
  their height above the box bottom, as a fraction of the box height: windows and roofs
  that return or not), car sizes (l, w, h), headings relative to the sensor's x axis,
  cars per frame and their distance distribution.

numpy only; --plot needs matplotlib. Reads every frame once; no file is written except
the --json and --plot outputs.
"""

import argparse
import json
import math
import os
import sys

import numpy as np

DIST_BINS = [0, 10, 20, 30, 40, 50, 60, 70, 80]
RANGE_BINS = [0, 5, 10, 20, 30, 40, 50, 60, 80, 120]
# Where the road's height is read (x from, x to), |y| < 4 m: ahead and behind the sensor.
ROAD_Z_SPOTS = {"ahead 5-10": (5, 10), "ahead 25-35": (25, 35), "behind 5-10": (-10, -5),
                "behind 25-35": (-35, -25)}
REFL_BINS = np.linspace(0.0, 1.0, 21)


def read_calib(path):
    rows = {}
    for line in open(path):
        if ":" in line:
            key, values = line.split(":", 1)
            rows[key.strip()] = np.array([float(v) for v in values.split()])
    r0 = np.eye(4)
    r0[:3, :3] = rows["R0_rect"].reshape(3, 3)
    tr = np.eye(4)
    tr[:3, :4] = rows["Tr_velo_to_cam"].reshape(3, 4)
    return np.linalg.inv(r0 @ tr)  # rect camera -> velodyne


def read_cars(path, rect_to_velo):
    """Car labels as (x, y, z_bottom, l, w, h, yaw) in the LiDAR frame."""
    cars = []
    for line in open(path):
        f = line.split()
        if not f or f[0] != "Car":
            continue
        h, w, l = (float(v) for v in f[8:11])
        loc = np.array([float(v) for v in f[11:14]] + [1.0])
        ry = float(f[14])
        x, y, z, _ = rect_to_velo @ loc
        cars.append((x, y, z, l, w, h, -ry - math.pi / 2))
    return cars


def rings(points, cut_deg):
    """Ring index of each point: a new ring where the azimuth from the cut angle drops."""
    az = (np.degrees(np.arctan2(points[:, 1], points[:, 0])) - cut_deg) % 360.0
    return np.concatenate([[0], np.cumsum(np.diff(az) < -180.0)]), az


def choose_cut(points):
    """The cut angle (0 or 180 degrees) whose rings have the steadiest far elevation."""
    best = None
    rng = np.hypot(points[:, 0], points[:, 1])
    el = np.degrees(np.arctan2(points[:, 2], rng))
    far = rng > 10.0
    for cut in (0.0, 180.0):
        ring, _ = rings(points, cut)
        spread = 0.0
        for r in np.unique(ring[far]):
            e = el[far & (ring == r)]
            if len(e) > 10:
                spread += np.std(e) * len(e)
        if best is None or spread < best[0]:
            best = (spread, cut)
    return best[1]


def inside_boxes(points, cars, margin=0.1):
    """Per point: the index of the car box holding it, or -1."""
    owner = np.full(len(points), -1)
    for k, (x, y, z, l, w, h, yaw) in enumerate(cars):
        c, s = math.cos(yaw), math.sin(yaw)
        dx, dy = points[:, 0] - x, points[:, 1] - y
        u, v = c * dx + s * dy, -s * dx + c * dy
        dz = points[:, 2] - z
        hit = (np.abs(u) <= l / 2 + margin) & (np.abs(v) <= w / 2 + margin) & (dz >= -margin) & (dz <= h + margin)
        owner[hit & (owner < 0)] = k
    return owner


def ground_mask(points, not_car):
    """Returns within 0.3 m of the lowest return of their 2 m x 2 m cell."""
    key = np.floor(points[:, 0] / 2).astype(np.int64) * 100003 + np.floor(points[:, 1] / 2).astype(np.int64)
    order = np.argsort(key)
    low = np.empty(len(points))
    k_sorted = key[order]
    starts = np.concatenate([[0], np.where(np.diff(k_sorted))[0] + 1])
    mins = np.minimum.reduceat(points[order, 2], starts)
    counts = np.diff(np.concatenate([starts, [len(points)]]))
    low[order] = np.repeat(mins, counts)
    return not_car & (points[:, 2] <= low + 0.3) & (points[:, 2] < -1.2)


class Accumulator:
    def __init__(self):
        self.frames = 0
        self.ring_elev = [[] for _ in range(64)]
        self.ring_elev_near = [[] for _ in range(64)]
        self.ring_returns = np.zeros(64)
        self.ring_sweeps = 0
        self.steps = []
        self.drop_missing = np.zeros(len(RANGE_BINS) - 1)
        self.drop_returned = np.zeros(len(RANGE_BINS) - 1)
        self.ground_z = []
        self.road_z = {k: [] for k in ROAD_Z_SPOTS}
        self.refl = {k: np.zeros(len(REFL_BINS) - 1) for k in ("all", "cars", "ground")}
        self.refl_mean_car_by_dist = [[] for _ in range(len(DIST_BINS) - 1)]
        self.refl_mean_ground_by_range = [[] for _ in range(len(RANGE_BINS) - 1)]
        self.car_points = [[] for _ in range(len(DIST_BINS) - 1)]
        self.car_top = [[] for _ in range(len(DIST_BINS) - 1)]
        self.sizes = []
        self.headings = []
        self.cars_per_frame = []
        self.car_dist = []
        self.points_per_sweep = []
        self.cut = None

    def add(self, points, cars):
        self.frames += 1
        self.points_per_sweep.append(len(points))
        if self.cut is None:
            self.cut = choose_cut(points)
        ring, az = rings(points, self.cut)
        rng = np.hypot(points[:, 0], points[:, 1])
        dist3 = np.linalg.norm(points[:, :3], axis=1)
        el = np.degrees(np.arctan2(points[:, 2], rng))
        n_rings = int(ring.max()) + 1
        same_ring = ring[1:] == ring[:-1]
        gaps = np.diff(az)
        if n_rings == 64:
            self.ring_sweeps += 1
            for r in range(64):
                sel = ring == r
                self.ring_returns[r] += sel.sum()
                self.ring_elev[r].extend(el[sel & (rng > 10.0)].tolist())
                self.ring_elev_near[r].extend(el[sel & (rng > 4.0)].tolist())
            inside = gaps[same_ring]
            self.steps.append(float(np.median(inside[(inside > 0) & (inside < 1.0)])))
        # ray-drop along rings, by the range of the surface the gap lies on
        step = np.median(self.steps) if self.steps else 0.18
        missing = np.rint(gaps / step).astype(np.int64) - 1
        r0, r1 = dist3[:-1], dist3[1:]
        same_surface = same_ring & (np.abs(r0 - r1) < 0.05 * (r0 + r1) / 2) & (missing >= 0) & (missing < 50)
        mean_r = (r0 + r1) / 2
        bins = np.digitize(mean_r, RANGE_BINS) - 1
        ok = same_surface & (bins >= 0) & (bins < len(RANGE_BINS) - 1)
        np.add.at(self.drop_missing, bins[ok], missing[ok])
        np.add.at(self.drop_returned, bins[ok], 1)
        # ground spread ahead
        ahead = (points[:, 0] > 5) & (points[:, 0] < 15) & (np.abs(points[:, 1]) < 3) & (points[:, 2] < -1.3)
        if ahead.sum() > 20:
            z = points[ahead, 2]
            self.ground_z.append(float(np.std(z - np.median(z))))
        # reflectance
        refl = points[:, 3]
        owner = inside_boxes(points, cars)
        on_ground = ground_mask(points, owner < 0)
        for key, (lo, hi) in ROAD_Z_SPOTS.items():
            spot = on_ground & (points[:, 0] >= lo) & (points[:, 0] < hi) & (np.abs(points[:, 1]) < 4)
            if spot.sum() > 30:
                self.road_z[key].append(float(np.median(points[spot, 2])))
        self.refl["all"] += np.histogram(refl, REFL_BINS)[0]
        self.refl["cars"] += np.histogram(refl[owner >= 0], REFL_BINS)[0]
        self.refl["ground"] += np.histogram(refl[on_ground], REFL_BINS)[0]
        gbin = np.digitize(rng, RANGE_BINS) - 1
        for b in range(len(RANGE_BINS) - 1):
            sel = on_ground & (gbin == b)
            if sel.sum() > 20:
                self.refl_mean_ground_by_range[b].append(float(refl[sel].mean()))
        # cars
        for k, (x, y, z, l, w, h, yaw) in enumerate(cars):
            d = math.hypot(x, y)
            n = int((owner == k).sum())
            b = np.digitize([d], DIST_BINS)[0] - 1
            if 0 <= b < len(DIST_BINS) - 1:
                self.car_points[b].append(n)
                if n >= 5:
                    rise = points[owner == k, 2] - z
                    self.car_top[b].append(float(np.percentile(rise, 95) / h))
                if n > 0:
                    self.refl_mean_car_by_dist[b].append(float(refl[owner == k].mean()))
            self.sizes.append((l, w, h))
            self.headings.append(math.degrees(yaw % math.pi))
            self.car_dist.append(d)
        self.cars_per_frame.append(len(cars))

    def summary(self):
        s = {}
        s["frames"] = self.frames
        s["points_per_sweep"] = float(np.mean(self.points_per_sweep))
        s["cut_deg"] = self.cut
        # Far returns where a ring has enough of them (little parallax), else those beyond
        # 4 m (the lower rings see mostly road).
        s["beam_elevation_deg"] = [
            float(np.median(far)) if len(far) >= 300 else (float(np.median(near)) if near else None)
            for far, near in zip(self.ring_elev, self.ring_elev_near)
        ]
        s["returns_per_ring"] = (self.ring_returns / max(self.ring_sweeps, 1)).tolist()
        step = float(np.median(self.steps)) if self.steps else None
        s["firing_step_deg"] = step
        s["firings_per_revolution"] = 360.0 / step if step else None
        if step:
            s["returned_fraction_per_ring"] = (self.ring_returns / max(self.ring_sweeps, 1) / (360.0 / step)).tolist()
        total = self.drop_missing + self.drop_returned
        s["dropped_fraction_by_range"] = {
            f"{RANGE_BINS[b]}-{RANGE_BINS[b + 1]}": (float(self.drop_missing[b] / total[b]) if total[b] else None)
            for b in range(len(RANGE_BINS) - 1)
        }
        s["ground_z_std_m"] = float(np.median(self.ground_z)) if self.ground_z else None
        s["road_z_m"] = {k: (float(np.median(v)) if v else None) for k, v in self.road_z.items()}
        s["reflectance_hist"] = {k: (v / max(v.sum(), 1)).tolist() for k, v in self.refl.items()}
        s["reflectance_mean"] = {
            k: float(np.sum(v * (REFL_BINS[:-1] + REFL_BINS[1:]) / 2) / max(v.sum(), 1)) for k, v in self.refl.items()
        }
        s["reflectance_mean_ground_by_range"] = {
            f"{RANGE_BINS[b]}-{RANGE_BINS[b + 1]}": (float(np.mean(v)) if v else None)
            for b, v in enumerate(self.refl_mean_ground_by_range)
        }
        s["reflectance_mean_car_by_distance"] = {
            f"{DIST_BINS[b]}-{DIST_BINS[b + 1]}": (float(np.mean(v)) if v else None)
            for b, v in enumerate(self.refl_mean_car_by_dist)
        }
        s["car_points_median_by_distance"] = {
            f"{DIST_BINS[b]}-{DIST_BINS[b + 1]}": (float(np.median(v)) if v else None)
            for b, v in enumerate(self.car_points)
        }
        s["car_top_fraction_by_distance"] = {
            f"{DIST_BINS[b]}-{DIST_BINS[b + 1]}": (float(np.median(v)) if v else None)
            for b, v in enumerate(self.car_top)
        }
        s["cars_by_distance"] = {
            f"{DIST_BINS[b]}-{DIST_BINS[b + 1]}": len(v) for b, v in enumerate(self.car_points)
        }
        sizes = np.array(self.sizes) if self.sizes else np.zeros((0, 3))
        s["car_size_mean_lwh"] = sizes.mean(axis=0).tolist() if len(sizes) else None
        s["car_size_std_lwh"] = sizes.std(axis=0).tolist() if len(sizes) else None
        hd = np.array(self.headings)
        along = np.minimum(hd, 180 - hd) < 15 if len(hd) else np.array([])
        across = np.abs(hd - 90) < 15 if len(hd) else np.array([])
        s["heading_along_x_fraction"] = float(along.mean()) if len(hd) else None
        s["heading_across_fraction"] = float(across.mean()) if len(hd) else None
        s["cars_per_frame"] = float(np.mean(self.cars_per_frame))
        s["car_distance_median_m"] = float(np.median(self.car_dist)) if self.car_dist else None
        return s


def measure(folder, limit):
    acc = Accumulator()
    velodyne = os.path.join(folder, "velodyne")
    try:
        names = sorted(n[:-4] for n in os.listdir(velodyne) if n.endswith(".bin"))
    except OSError as e:
        sys.exit(f"{velodyne}: cannot list this folder: {e.strerror}")
    if limit:
        names = names[:limit]
    if not names:
        sys.exit(f"{folder}/velodyne: no .bin files")
    for name in names:
        try:
            points = np.fromfile(os.path.join(folder, "velodyne", name + ".bin"), dtype=np.float32).reshape(-1, 4)
            calib = read_calib(os.path.join(folder, "calib", name + ".txt"))
            cars = read_cars(os.path.join(folder, "label_2", name + ".txt"), calib)
        except (OSError, ValueError, KeyError) as e:
            print(f"{folder}: frame {name} skipped: {e}", file=sys.stderr)
            continue
        acc.add(points.astype(np.float64), cars)
    return acc.summary()


def fmt(v):
    if v is None:
        return "-"
    if isinstance(v, float):
        return f"{v:.3f}" if abs(v) < 100 else f"{v:.0f}"
    return str(v)


def print_table(results):
    names = list(results)
    width = 12

    def row(label, values):
        print(f"{label:<34}" + "".join(f"{fmt(v):>{width}}" for v in values))

    print(f"{'':<34}" + "".join(f"{n:>{width}}" for n in names))
    first = results[names[0]]
    for key in ("frames", "points_per_sweep", "firing_step_deg", "firings_per_revolution", "ground_z_std_m",
                "cars_per_frame", "car_distance_median_m", "heading_along_x_fraction", "heading_across_fraction"):
        row(key, [results[n][key] for n in names])
    for k in range(3):
        row(f"car size {'lwh'[k]} mean (std)", [
            f"{results[n]['car_size_mean_lwh'][k]:.2f} ({results[n]['car_size_std_lwh'][k]:.2f})"
            if results[n]["car_size_mean_lwh"] else None for n in names])
    for key in ("reflectance_mean",):
        for sub in first[key]:
            row(f"{key} {sub}", [results[n][key][sub] for n in names])
    for key in ("road_z_m", "dropped_fraction_by_range", "reflectance_mean_ground_by_range", "reflectance_mean_car_by_distance",
                "car_points_median_by_distance", "car_top_fraction_by_distance", "cars_by_distance"):
        print(key)
        for sub in first[key]:
            row(f"  {sub} m", [results[n][key][sub] for n in names])
    print("beam elevation (deg) / returned fraction, every 4th ring")
    for r in range(0, 64, 4):
        row(f"  ring {r}", [
            f"{fmt(results[n]['beam_elevation_deg'][r])}/{fmt((results[n].get('returned_fraction_per_ring') or [None] * 64)[r])}"
            for n in names])
    print("reflectance histogram (fraction per 0.05), all / cars / ground")
    for b in range(len(REFL_BINS) - 1):
        row(f"  {REFL_BINS[b]:.2f}-{REFL_BINS[b + 1]:.2f}", [
            "/".join(f"{results[n]['reflectance_hist'][k][b]:.2f}" for k in ("all", "cars", "ground")) for n in names])


def plot(results, out):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 3, figsize=(16, 9))
    centres = (REFL_BINS[:-1] + REFL_BINS[1:]) / 2
    for name, s in results.items():
        axes[0, 0].plot(range(64), s["beam_elevation_deg"], ".", label=name)
        if s.get("returned_fraction_per_ring"):
            axes[0, 1].plot(range(64), s["returned_fraction_per_ring"], label=name)
        for k, style in (("all", "-"), ("cars", "--"), ("ground", ":")):
            axes[0, 2].plot(centres, s["reflectance_hist"][k], style, label=f"{name} {k}")
        keys = list(s["dropped_fraction_by_range"])
        axes[1, 0].plot(keys, [v if v is not None else np.nan for v in s["dropped_fraction_by_range"].values()],
                        "o-", label=name)
        keys = list(s["car_points_median_by_distance"])
        axes[1, 1].semilogy(keys, [v if v else np.nan for v in s["car_points_median_by_distance"].values()],
                            "o-", label=name)
        axes[1, 2].plot(keys, [v for v in s["cars_by_distance"].values()], "o-", label=name)
    titles = ["beam elevation (deg) by ring", "returned fraction by ring", "reflectance histograms",
              "dropped fraction by range (m)", "median points per car by distance (m)", "cars by distance (m)"]
    for ax, title in zip(axes.flat, titles):
        ax.set_title(title)
        ax.legend(fontsize=7)
        ax.grid(alpha=0.3)
    for ax in (axes[1, 0], axes[1, 1], axes[1, 2]):
        ax.tick_params(axis="x", rotation=45)
    fig.tight_layout()
    tmp = out + ".tmp.png"
    fig.savefig(tmp, dpi=80)
    os.replace(tmp, out)


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--data", action="append", required=True, metavar="NAME=DIR")
    parser.add_argument("--frames", type=int, default=0, help="at most this many frames a folder (0: all)")
    parser.add_argument("--json")
    parser.add_argument("--plot")
    args = parser.parse_args()
    results = {}
    for item in args.data:
        name, sep, folder = item.partition("=")
        if not sep:
            sys.exit(f"--data {item}: expected NAME=DIR")
        results[name] = measure(folder, args.frames)
    print_table(results)
    if args.json:
        tmp = args.json + ".tmp"
        with open(tmp, "w") as f:
            json.dump(results, f, indent=1)
        os.replace(tmp, args.json)
    if args.plot:
        plot(results, args.plot)


if __name__ == "__main__":
    main()
