//! Shared test inputs: a seeded PRNG, box pairs and NMS scenes, and the CSV files
//! the Python references read.

#![allow(dead_code)] // each test binary uses a different part

use std::f64::consts::{FRAC_PI_2, FRAC_PI_4, PI};
use std::path::PathBuf;

use pixor_geometry::BevBox;

/// SplitMix64: small, seedable, and enough for test inputs.
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Self {
        Rng(seed)
    }

    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1).
    pub fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }

    pub fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.unit()
    }

    /// Roughly normal (sum of four uniforms), mean 0, standard deviation `sigma`.
    pub fn gaussian(&mut self, sigma: f64) -> f64 {
        let sum: f64 = (0..4).map(|_| self.unit()).sum();
        (sum - 2.0) * sigma * 3f64.sqrt()
    }

    pub fn below(&mut self, n: usize) -> usize {
        (self.unit() * n as f64) as usize % n.max(1)
    }
}

/// `b` expressed in `a`'s frame: `a`'s centre moved by `along` metres on its
/// heading and `across` to its left, with `a`'s yaw plus `turn`.
fn offset(a: &BevBox, along: f64, across: f64, turn: f64, w: f64, l: f64) -> BevBox {
    let (sin, cos) = a.yaw.sin_cos();
    BevBox::new(
        a.x + along * cos - across * sin,
        a.y + along * sin + across * cos,
        a.yaw + turn,
        w,
        l,
    )
}

/// A named special case: the pairs every IoU implementation gets wrong first.
pub struct Case {
    pub name: String,
    pub a: BevBox,
    pub b: BevBox,
}

fn case(name: &str, a: BevBox, b: BevBox) -> Case {
    Case {
        name: name.to_string(),
        a,
        b,
    }
}

pub fn special_cases() -> Vec<Case> {
    let mut cases = Vec::new();
    for (k, yaw) in [0.0, 0.37, FRAC_PI_2, -2.2, PI, 1e-9]
        .into_iter()
        .enumerate()
    {
        let a = BevBox::new(12.5 + k as f64, -3.25, yaw, 1.6, 3.9);
        let (w, l) = (a.w, a.l);
        cases.push(case("identical", a, a));
        cases.push(case("half turn", a, offset(&a, 0.0, 0.0, PI, w, l)));
        cases.push(case("full turn", a, offset(&a, 0.0, 0.0, 2.0 * PI, w, l)));
        cases.push(case(
            "quarter turn, sizes swapped",
            a,
            offset(&a, 0.0, 0.0, FRAC_PI_2, l, w),
        ));
        cases.push(case(
            "quarter turn (cross)",
            a,
            offset(&a, 0.0, 0.0, FRAC_PI_2, w, l),
        ));
        cases.push(case(
            "eighth turn",
            a,
            offset(&a, 0.0, 0.0, FRAC_PI_4, w, l),
        ));
        cases.push(case("shared end edge", a, offset(&a, l, 0.0, 0.0, w, l)));
        cases.push(case("shared side edge", a, offset(&a, 0.0, w, 0.0, w, l)));
        cases.push(case(
            "half length shift",
            a,
            offset(&a, 0.5 * l, 0.0, 0.0, w, l),
        ));
        cases.push(case(
            "collinear sides, shifted",
            a,
            offset(&a, 0.3 * l, 0.0, 0.0, 0.5 * w, l),
        ));
        cases.push(case(
            "contained, same yaw",
            a,
            offset(&a, 0.2, -0.1, 0.0, 0.5 * w, 0.5 * l),
        ));
        cases.push(case(
            "contained, rotated",
            a,
            offset(&a, 0.1, 0.0, 0.9, 0.4, 0.5),
        ));
        cases.push(case(
            "contained, sharing the front edge",
            a,
            offset(&a, 0.25 * l, 0.0, 0.0, w, 0.5 * l),
        ));
        cases.push(case(
            "contained, reversed order",
            offset(&a, 0.2, 0.1, 0.3, 0.6, 1.1),
            a,
        ));
        cases.push(case("touching corners", a, offset(&a, l, w, 0.0, w, l)));
        cases.push(case(
            "corner touching an edge",
            a,
            offset(&a, 0.5 * l + 0.5 * 2f64.sqrt(), 0.0, FRAC_PI_4, 1.0, 1.0),
        ));
        cases.push(case(
            "disjoint, close",
            a,
            offset(&a, 0.0, w + 0.01, 0.0, w, l),
        ));
        cases.push(case(
            "disjoint, far",
            a,
            offset(&a, 100.0, -40.0, 0.5, w, l),
        ));
        cases.push(case("near parallel", a, offset(&a, 0.7, 0.2, 1e-9, w, l)));
        cases.push(case(
            "degenerate width vs box",
            a,
            offset(&a, 0.1, 0.0, 0.3, 0.0, l),
        ));
        cases.push(case(
            "degenerate length vs box",
            offset(&a, 0.1, 0.0, 0.3, w, 0.0),
            a,
        ));
        cases.push(case(
            "two degenerate",
            offset(&a, 0.0, 0.0, 0.0, 0.0, l),
            offset(&a, 0.0, 0.0, 0.2, w, 0.0),
        ));
        cases.push(case(
            "two points",
            offset(&a, 0.0, 0.0, 0.0, 0.0, 0.0),
            offset(&a, 0.0, 0.0, 0.0, 0.0, 0.0),
        ));
    }
    // Tiny boxes stay near the origin: shapely works in absolute coordinates, and at
    // 10 m its own rounding (1e-15 m) would already be 1e-9 of a 1e-6 m box.
    for (k, yaw) in [0.0, 0.8, -2.5].into_iter().enumerate() {
        let t = BevBox::new(0.3 + 0.1 * k as f64, -0.2, yaw, 1e-6, 2e-6);
        cases.push(case("tiny identical", t, t));
        cases.push(case(
            "tiny shifted",
            t,
            offset(&t, 0.4e-6, 0.2e-6, 0.3, 1e-6, 2e-6),
        ));
        cases.push(case(
            "tiny inside a car",
            BevBox::new(0.0, 0.0, 0.1, 1.6, 3.9),
            t,
        ));
        cases.push(case(
            "tiny touching",
            t,
            offset(&t, 2e-6, 0.0, 0.0, 1e-6, 2e-6),
        ));
    }
    let far = BevBox::new(69.9, -39.9, 2.0, 1.7, 4.3);
    cases.push(case(
        "far from the origin",
        far,
        offset(&far, 0.5, 0.3, 0.2, 1.6, 4.0),
    ));
    cases
}

/// Random pairs that mostly overlap: car-to-pedestrian sizes, any yaw, the second
/// centre within reach of the first.
pub fn random_pairs(rng: &mut Rng, count: usize) -> Vec<(BevBox, BevBox)> {
    (0..count)
        .map(|_| {
            let a = BevBox::new(
                rng.uniform(0.0, 70.0),
                rng.uniform(-40.0, 40.0),
                rng.uniform(-PI, PI),
                rng.uniform(0.3, 3.0),
                rng.uniform(0.3, 6.0),
            );
            let (w, l) = (rng.uniform(0.3, 3.0), rng.uniform(0.3, 6.0));
            let reach = 0.8 * (a.circumradius() + 0.5 * w.hypot(l));
            let b = BevBox::new(
                a.x + rng.uniform(-reach, reach),
                a.y + rng.uniform(-reach, reach),
                rng.uniform(-PI, PI),
                w,
                l,
            );
            (a, b)
        })
        .collect()
}

/// Random pairs near identical boxes: the high-IoU end, where NMS decides.
pub fn near_identical_pairs(rng: &mut Rng, count: usize) -> Vec<(BevBox, BevBox)> {
    (0..count)
        .map(|_| {
            let a = BevBox::new(
                rng.uniform(0.0, 70.0),
                rng.uniform(-40.0, 40.0),
                rng.uniform(-PI, PI),
                rng.uniform(1.4, 2.0),
                rng.uniform(3.2, 5.0),
            );
            let b = BevBox::new(
                a.x + rng.gaussian(0.05),
                a.y + rng.gaussian(0.05),
                a.yaw + rng.gaussian(0.02),
                a.w + rng.gaussian(0.02),
                a.l + rng.gaussian(0.02),
            );
            (a, b)
        })
        .collect()
}

/// Candidates around `centres`, as a detector produces them: many jittered copies
/// of each object. A fraction of the scores are rounded to 1/16 so that exact ties
/// occur, and some candidates are exact duplicates of another with the same score.
pub fn clustered_scene(
    rng: &mut Rng,
    centres: &[BevBox],
    count: usize,
    jitter: f64,
) -> (Vec<BevBox>, Vec<f32>) {
    let mut boxes = Vec::with_capacity(count);
    let mut scores = Vec::with_capacity(count);
    while boxes.len() < count {
        if !boxes.is_empty() && rng.unit() < 0.03 {
            let twin = rng.below(boxes.len());
            boxes.push(boxes[twin]);
            scores.push(scores[twin]);
            continue;
        }
        let c = centres[rng.below(centres.len())];
        boxes.push(BevBox::new(
            c.x + rng.gaussian(jitter),
            c.y + rng.gaussian(jitter),
            c.yaw + rng.gaussian(0.4 * jitter),
            (c.w + rng.gaussian(0.1)).max(0.5),
            (c.l + rng.gaussian(0.2)).max(1.0),
        ));
        let score = rng.unit() as f32;
        scores.push(if rng.unit() < 0.3 {
            (score * 16.0).round() / 16.0
        } else {
            score
        });
    }
    (boxes, scores)
}

/// `count` car-sized objects spread over a KITTI-sized area.
pub fn scattered_cars(rng: &mut Rng, count: usize) -> Vec<BevBox> {
    (0..count)
        .map(|_| {
            BevBox::new(
                rng.uniform(0.0, 70.0),
                rng.uniform(-40.0, 40.0),
                rng.uniform(-PI, PI),
                rng.uniform(1.5, 1.9),
                rng.uniform(3.5, 4.8),
            )
        })
        .collect()
}

/// A file in the integration tests' scratch directory, unique to this process.
pub fn scratch_file(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_TARGET_TMPDIR"))
        .join(format!("pixor-geometry-{}-{name}", std::process::id()))
}

fn box_fields(b: &BevBox) -> String {
    // `{:?}` prints the shortest decimal that reads back as the same f64.
    format!("{:?},{:?},{:?},{:?},{:?}", b.x, b.y, b.yaw, b.w, b.l)
}

pub fn write_pairs_csv(name: &str, pairs: &[(BevBox, BevBox)]) -> PathBuf {
    let mut text = String::from("# ax,ay,ayaw,aw,al,bx,by,byaw,bw,bl\n");
    for (a, b) in pairs {
        text += &format!("{},{}\n", box_fields(a), box_fields(b));
    }
    let path = scratch_file(name);
    std::fs::write(&path, text).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    path
}

pub fn write_candidates_csv(name: &str, boxes: &[BevBox], scores: &[f32]) -> PathBuf {
    let mut text = String::from("# x,y,yaw,w,l,score\n");
    for (b, s) in boxes.iter().zip(scores) {
        text += &format!("{},{s:?}\n", box_fields(b));
    }
    let path = scratch_file(name);
    std::fs::write(&path, text).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    path
}
