//! Casting a sweep: every beam and firing against the terrain and the objects of its
//! azimuth sector; the nearest surface returns (foliage may let the ray through), and
//! per object it counts the rays that would meet it and those it actually stops.

use std::f64::consts::{PI, TAU};

use pixor_kitti::Point;
use rand::Rng;
use rayon::prelude::*;

use crate::material::Material;
use crate::math::{dot, Ray};
use crate::object::ObjectHit;
use crate::sampling::beam_rng;
use crate::scene::Scene;
use crate::sensor::Sensor;

/// Azimuth sectors of the object index (0.5° each).
const SECTORS: usize = 720;

/// Ray statistics of one object in a sweep.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ObjectRays {
    /// Rays whose path (within range) meets the object, ignoring everything else.
    pub meeting: u32,
    /// Of those, rays whose first surface is this object: the rest were blocked.
    pub stopped: u32,
    /// Returns (points) from the object, after dropouts.
    pub points: u32,
}

impl ObjectRays {
    /// Fraction of the object's rays that something else intercepted; `None` if no ray met it.
    pub fn blocked_fraction(&self) -> Option<f64> {
        (self.meeting > 0).then(|| 1.0 - f64::from(self.stopped) / f64::from(self.meeting))
    }
}

/// One simulated sweep.
#[derive(Debug, Clone, PartialEq)]
pub struct Sweep {
    /// Returns in the LiDAR frame, beam by beam from the top beam, each beam from behind the car
    /// counter-clockwise.
    pub points: Vec<Point>,
    /// The scene object each point came from (`None` for the terrain).
    pub point_objects: Vec<Option<u32>>,
    /// Per scene object, in scene order.
    pub object_rays: Vec<ObjectRays>,
}

/// Object indices by azimuth sector, so that a ray tests only what lies in its direction.
struct SectorIndex {
    sectors: Vec<Vec<u32>>,
}

fn sector_of(azimuth: f64) -> usize {
    (((azimuth + PI) / TAU * SECTORS as f64).floor() as isize).rem_euclid(SECTORS as isize) as usize
}

impl SectorIndex {
    fn new(scene: &Scene) -> SectorIndex {
        let mut sectors = vec![Vec::new(); SECTORS];
        for (index, object) in scene.objects.iter().enumerate() {
            let b = &object.aabb;
            let surrounds_sensor =
                b.min[0] <= 0.0 && b.max[0] >= 0.0 && b.min[1] <= 0.0 && b.max[1] >= 0.0;
            let range = if surrounds_sensor {
                0..SECTORS as isize
            } else {
                let centre = ((b.min[1] + b.max[1]) / 2.0).atan2((b.min[0] + b.max[0]) / 2.0);
                let offsets = b.corners_xy().map(|[x, y]| {
                    let d = y.atan2(x) - centre;
                    d - TAU * ((d + PI) / TAU).floor()
                });
                let lo = offsets.iter().cloned().fold(f64::INFINITY, f64::min);
                let hi = offsets.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
                let first = sector_of(centre + lo) as isize;
                let span = ((hi - lo) / TAU * SECTORS as f64).ceil() as isize + 1;
                first..first + span
            };
            for sector in range {
                sectors[sector.rem_euclid(SECTORS as isize) as usize].push(index as u32);
            }
        }
        SectorIndex { sectors }
    }
}

struct BeamResult {
    points: Vec<Point>,
    point_objects: Vec<Option<u32>>,
    object_rays: Vec<ObjectRays>,
}

/// Simulates one sweep of `sensor` in `scene`; the noise comes from `(seed, frame)` and
/// is drawn per beam, so the result does not depend on the thread count.
///
/// Costs one ray per beam and firing (about 133k for the default sensor), each tested
/// against the terrain and the objects of its 0.5° azimuth sector; beams run in parallel
/// on the current rayon pool.
pub fn cast_sweep(scene: &Scene, sensor: &Sensor, seed: u64, frame: u64) -> Sweep {
    let index = SectorIndex::new(scene);
    let beams: Vec<BeamResult> = (0..sensor.elevations.len())
        .into_par_iter()
        .map(|beam| cast_beam(scene, sensor, &index, beam, beam_rng(seed, frame, beam)))
        .collect();
    let mut sweep = Sweep {
        points: Vec::new(),
        point_objects: Vec::new(),
        object_rays: vec![ObjectRays::default(); scene.objects.len()],
    };
    for beam in beams {
        sweep.points.extend(beam.points);
        sweep.point_objects.extend(beam.point_objects);
        for (total, part) in sweep.object_rays.iter_mut().zip(beam.object_rays) {
            total.meeting += part.meeting;
            total.stopped += part.stopped;
            total.points += part.points;
        }
    }
    sweep
}

fn cast_beam<R: Rng>(
    scene: &Scene,
    sensor: &Sensor,
    index: &SectorIndex,
    beam: usize,
    mut rng: R,
) -> BeamResult {
    let mut result = BeamResult {
        points: Vec::with_capacity(sensor.azimuth_steps),
        point_objects: Vec::with_capacity(sensor.azimuth_steps),
        object_rays: vec![ObjectRays::default(); scene.objects.len()],
    };
    let mut candidates: Vec<(u32, ObjectHit)> = Vec::new();
    for step in 0..sensor.azimuth_steps {
        let direction = sensor.direction(beam, step);
        let ray = Ray {
            origin: [0.0; 3],
            direction,
        };
        let terrain = scene.terrain.intersect(&ray, sensor.max_range);
        candidates.clear();
        for &object_index in &index.sectors[sector_of(direction[1].atan2(direction[0]))] {
            let object = &scene.objects[object_index as usize];
            if object.aabb.clip(&ray, sensor.max_range).is_none() {
                continue;
            }
            if let Some(hit) = object.intersect(&ray, true) {
                if hit.hit.t <= sensor.max_range {
                    result.object_rays[object_index as usize].meeting += 1;
                    candidates.push((object_index, hit));
                }
            }
        }
        let (surface, object) = first_surface(scene, &ray, terrain, &mut candidates, &mut rng);
        let Some((t, normal, material)) = surface else {
            continue;
        };
        if let Some(object) = object {
            result.object_rays[object as usize].stopped += 1;
        }
        let cos_incidence = dot(normal, direction).abs();
        if let Some((range, reflectance)) = sensor.measure(t, &material, cos_incidence, &mut rng) {
            let p = ray.at(range);
            result
                .points
                .push([p[0] as f32, p[1] as f32, p[2] as f32, reflectance as f32]);
            result.point_objects.push(object);
            if let Some(object) = object {
                result.object_rays[object as usize].points += 1;
            }
        }
    }
    result
}

type Surface = Option<(f64, [f64; 3], Material)>;

/// The surface that returns the ray: the nearest hit, except that foliage lets the ray
/// through with its porosity (then the object's solid parts, if any, still count).
fn first_surface<R: Rng>(
    scene: &Scene,
    ray: &Ray,
    terrain: Option<(crate::math::SurfaceHit, Material)>,
    candidates: &mut Vec<(u32, ObjectHit)>,
    rng: &mut R,
) -> (Surface, Option<u32>) {
    let terrain_t = terrain.map_or(f64::INFINITY, |(hit, _)| hit.t);
    loop {
        let nearest = candidates.iter().enumerate().min_by(|a, b| {
            a.1 .1
                .hit
                .t
                .total_cmp(&b.1 .1.hit.t)
                .then(a.1 .0.cmp(&b.1 .0))
        });
        let Some((slot, &(object, hit))) = nearest else {
            break;
        };
        if hit.hit.t >= terrain_t {
            break;
        }
        let material = hit.material;
        if material.porosity == 0.0 {
            return (Some((hit.hit.t, hit.hit.normal, material)), Some(object));
        }
        if rng.gen::<f64>() >= material.porosity {
            let depth = rng.gen::<f64>() * material.scatter_depth;
            return (
                Some((hit.hit.t + depth, hit.hit.normal, material)),
                Some(object),
            );
        }
        match scene.objects[object as usize].intersect(ray, false) {
            Some(solid) => candidates[slot].1 = solid,
            None => {
                candidates.swap_remove(slot);
            }
        }
    }
    (
        terrain.map(|(hit, material)| (hit.t, hit.normal, material)),
        None,
    )
}
