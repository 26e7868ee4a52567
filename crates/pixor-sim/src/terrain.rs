//! The analytic ground: a gently sloped, rippled surface with a straight road, raised
//! curbs, sidewalks and verges, intersected exactly (Newton on the smooth parts).

use crate::material::Material;
use crate::math::{normalize, Ray, SurfaceHit, Vec3};
pub use crate::road::Road;
use crate::sensor::MOUNT_HEIGHT;

/// Height ripple `amplitude · (sin(wave · (x, y) + phase) - sin(phase))`: zero under the sensor.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ripple {
    /// Height amplitude, metres.
    pub amplitude: f64,
    /// Wave vector, radians per metre along x and y (2π over the wavelength).
    pub wave: [f64; 2],
    /// Phase at the sensor's foot, radians.
    pub phase: f64,
}

/// The ground of a scene: a sloped plane with ripples, the road, curbs and raised sides.
#[derive(Debug, Clone, PartialEq)]
pub struct Terrain {
    /// dz/dx and dz/dy of the ground plane.
    pub slope: [f64; 2],
    /// Ripples added to the plane. Their wavelengths should be well over twice the
    /// marching step of [`Terrain::intersect`] (0.4 m), or a crossing can be stepped over.
    pub ripples: Vec<Ripple>,
    /// The road; the ground beyond its curbs is raised by `curb_height`.
    pub road: Road,
}

/// Marching step (metres along the ray) while looking for the first crossing: well
/// under half the shortest ripple wavelength, so no crossing is stepped over.
const MARCH_STEP: f64 = 0.4;
/// Safeguarded Newton iterations once the crossing is bracketed.
const ROOT_ITERATIONS: usize = 30;
const HEIGHT_TOLERANCE: f64 = 1e-10;

impl Terrain {
    /// The smooth ground (road level) at (x, y): -1.73 m under the sensor.
    pub fn base_height(&self, x: f64, y: f64) -> f64 {
        let ripple: f64 = self
            .ripples
            .iter()
            .map(|r| {
                r.amplitude * ((r.wave[0] * x + r.wave[1] * y + r.phase).sin() - r.phase.sin())
            })
            .sum();
        -MOUNT_HEIGHT + self.slope[0] * x + self.slope[1] * y + ripple
    }

    fn base_gradient(&self, x: f64, y: f64) -> [f64; 2] {
        self.ripples.iter().fold(self.slope, |g, r| {
            let c = r.amplitude * (r.wave[0] * x + r.wave[1] * y + r.phase).cos();
            [g[0] + c * r.wave[0], g[1] + c * r.wave[1]]
        })
    }

    fn off_road(&self, x: f64, y: f64) -> bool {
        self.road.to_road(x, y)[1].abs() > self.road.half_width()
    }

    /// Where objects stand: the road, or the raised sidewalk and verge beyond the curbs.
    pub fn height_at(&self, x: f64, y: f64) -> f64 {
        let raise = if self.off_road(x, y) {
            self.road.curb_height
        } else {
            0.0
        };
        self.base_height(x, y) + raise
    }

    fn material_at(&self, p: Vec3) -> Material {
        let [along, lateral] = self.road.to_road(p[0], p[1]);
        let beyond_curb = lateral.abs() - self.road.half_width();
        if beyond_curb < 0.0 {
            if self.road.marking_at(along, lateral) {
                Material::LANE_MARKING
            } else {
                Material::ASPHALT
            }
        } else if beyond_curb < 0.15 {
            Material::CURB_STONE
        } else if beyond_curb < self.road.sidewalk_width {
            Material::CONCRETE
        } else {
            Material::GRASS
        }
    }

    /// Bound on |base_height - plane|: each ripple spans at most twice its amplitude.
    fn ripple_bound(&self) -> f64 {
        self.ripples.iter().map(|r| 2.0 * r.amplitude.abs()).sum()
    }

    /// Height of the ray above the surface `base_height + raise` at t, and its derivative.
    /// `raise` is the level's height above the base surface minus the ripples' constant
    /// terms (`amplitude · sin(phase)`), folded in once per ray.
    fn clearance(&self, ray: &Ray, raise: f64, t: f64) -> (f64, f64) {
        let p = ray.at(t);
        let [dx, dy, dz] = ray.direction;
        let mut height = -MOUNT_HEIGHT + self.slope[0] * p[0] + self.slope[1] * p[1] + raise;
        let mut rate = dz - self.slope[0] * dx - self.slope[1] * dy;
        for r in &self.ripples {
            // One sin_cos per ripple: this is the simulator's innermost loop.
            let (sin, cos) = (r.wave[0] * p[0] + r.wave[1] * p[1] + r.phase).sin_cos();
            height += r.amplitude * sin;
            rate -= r.amplitude * cos * (r.wave[0] * dx + r.wave[1] * dy);
        }
        (p[2] - height, rate)
    }

    /// The first crossing of the ray with the surface `base_height + raise`, if any.
    ///
    /// The ripples keep the surface within `ripple_bound` of its plane, which brackets
    /// the crossings between two plane hits; marching finds the first sign change and a
    /// bisection-guarded Newton iteration pins it down.
    fn intersect_level(&self, ray: &Ray, raise: f64, t_max: f64) -> Option<(f64, Vec3)> {
        let [dx, dy, dz] = ray.direction;
        let [ox, oy, oz] = ray.origin;
        let descent = dz - self.slope[0] * dx - self.slope[1] * dy;
        if descent >= 0.0 {
            return None;
        }
        let plane_height = -MOUNT_HEIGHT + self.slope[0] * ox + self.slope[1] * oy + raise;
        let offset: f64 = self
            .ripples
            .iter()
            .map(|r| r.amplitude * r.phase.sin())
            .sum();
        let raise = raise - offset;
        let bound = self.ripple_bound();
        let t_first = ((plane_height + bound - oz) / descent).max(0.0);
        let t_last = ((plane_height - bound - oz) / descent).min(t_max);
        if t_last <= 0.0 || !t_last.is_finite() || t_first > t_max {
            return None;
        }
        let mut low = t_first;
        let high = loop {
            let next = (low + MARCH_STEP).min(t_last);
            if self.clearance(ray, raise, next).0 <= 0.0 {
                break next;
            }
            if next >= t_last {
                return None;
            }
            low = next;
        };
        let mut high = high;
        let mut t = high;
        for _ in 0..ROOT_ITERATIONS {
            let (value, slope) = self.clearance(ray, raise, t);
            if value.abs() < HEIGHT_TOLERANCE {
                break;
            }
            if value > 0.0 {
                low = t;
            } else {
                high = t;
            }
            let newton = t - value / slope;
            t = if newton > low && newton < high {
                newton
            } else {
                (low + high) / 2.0
            };
        }
        (t > 0.0).then(|| {
            let p = ray.at(t);
            let g = self.base_gradient(p[0], p[1]);
            (t, normalize([-g[0], -g[1], 1.0]))
        })
    }

    /// The ray's first hit on road, curb face or raised ground within `t_max`, with its
    /// material; `None` when the ray meets no ground that near (e.g. when it points up).
    ///
    /// Costs, per level (road and raised ground), a march in 0.4 m steps over the span
    /// of the ray the ripples can reach, then at most 30 Newton steps; a ray that starts
    /// on the road and lands on it skips the raised level.
    pub fn intersect(&self, ray: &Ray, t_max: f64) -> Option<(SurfaceHit, Material)> {
        let road = &self.road;
        let half_width = road.half_width();
        let mut best: Option<SurfaceHit> = None;
        let mut consider = |hit: SurfaceHit| {
            if best.is_none_or(|b| hit.t < b.t) {
                best = Some(hit);
            }
        };
        if let Some((t, normal)) = self.intersect_level(ray, 0.0, t_max) {
            let p = ray.at(t);
            if !self.off_road(p[0], p[1]) {
                // A ray from the road that lands on it never crossed a curb: the lateral
                // coordinate is linear along the ray. Most rays end here.
                if !self.off_road(ray.origin[0], ray.origin[1]) {
                    return Some((SurfaceHit { t, normal }, self.material_at(p)));
                }
                consider(SurfaceHit { t, normal });
            }
        }
        if let Some((t, normal)) = self.intersect_level(ray, road.curb_height, t_max) {
            let p = ray.at(t);
            if self.off_road(p[0], p[1]) {
                consider(SurfaceHit { t, normal });
            }
        }
        // The vertical curb faces, seen from the road side.
        let (sin, cos) = road.heading.sin_cos();
        let lateral_rate = -sin * ray.direction[0] + cos * ray.direction[1];
        let origin_lateral = road.to_road(ray.origin[0], ray.origin[1])[1];
        for side in [-1.0f64, 1.0] {
            if lateral_rate * side <= 0.0 {
                continue;
            }
            let t = (side * half_width - origin_lateral) / lateral_rate;
            let p = ray.at(t);
            let foot = self.base_height(p[0], p[1]);
            if t > 0.0 && t <= t_max && (foot..=foot + road.curb_height).contains(&p[2]) {
                consider(SurfaceHit {
                    t,
                    normal: [sin * side, -cos * side, 0.0],
                });
            }
        }
        best.map(|hit| {
            let material = self.material_at(ray.at(hit.t));
            let on_face = hit.normal[2] == 0.0;
            (
                hit,
                if on_face {
                    Material::CURB_STONE
                } else {
                    material
                },
            )
        })
    }
}
