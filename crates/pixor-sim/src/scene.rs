//! Street scenes drawn from a seed: the road and its surroundings, parked and moving
//! cars, cyclists, pedestrians, poles, trees and buildings.

use std::f64::consts::{PI, TAU};

use rand::Rng;

use crate::car::{car, CarSpec};
use crate::object::SceneObject;
use crate::people::{cyclist, pedestrian};
use crate::scenery::{building, bush, hedge, pole, tree};
use crate::terrain::{Ripple, Road, Terrain};

/// How far along the road (each way, metres) objects are placed.
const SCENE_REACH: f64 = 85.0;

/// A street: the ground and everything standing on it.
#[derive(Debug, Clone, PartialEq)]
pub struct Scene {
    /// The ground, road included.
    pub terrain: Terrain,
    /// Road users and scenery; sweeps and labels refer to them by index.
    pub objects: Vec<SceneObject>,
}

/// Footprint discs of placed road users and street furniture, to keep them apart.
struct Footprints(Vec<([f64; 2], f64)>);

impl Footprints {
    fn free(&self, centre: [f64; 2], radius: f64) -> bool {
        self.0
            .iter()
            .all(|(c, r)| (c[0] - centre[0]).hypot(c[1] - centre[1]) > r + radius)
    }
}

impl Scene {
    /// A scene drawn from `rng`: the same generator state gives the same scene.
    ///
    /// Road users, poles, trees and bushes are kept apart by footprint discs (the ego car
    /// around the sensor among them); buildings and hedges, behind the sidewalks, are
    /// placed without that check.
    /// Cheap next to [`cast_sweep`](crate::cast_sweep): no ray is cast.
    pub fn generate<R: Rng>(rng: &mut R) -> Scene {
        let terrain = random_terrain(rng);
        let mut builder = SceneBuilder {
            terrain,
            objects: Vec::new(),
            // The ego car around the sensor.
            footprints: Footprints(vec![([0.0, 0.0], 3.0)]),
        };
        builder.parked_cars(rng);
        builder.moving_traffic(rng);
        builder.people(rng);
        builder.street_furniture(rng);
        builder.buildings(rng);
        Scene {
            terrain: builder.terrain,
            objects: builder.objects,
        }
    }
}

fn random_terrain<R: Rng>(rng: &mut R) -> Terrain {
    let lane_width = rng.gen_range(3.0..3.6);
    let lanes_per_direction = if rng.gen_bool(0.6) { 1 } else { 2 };
    let ego_lane = rng.gen_range(0..lanes_per_direction) as f64;
    let ripples = (0..3)
        .map(|_| {
            let wavelength: f64 = rng.gen_range(2.0..20.0);
            let direction: f64 = rng.gen_range(0.0..TAU);
            let k = TAU / wavelength;
            Ripple {
                amplitude: rng.gen_range(0.003..0.015),
                wave: [k * direction.cos(), k * direction.sin()],
                phase: rng.gen_range(0.0..TAU),
            }
        })
        .collect();
    Terrain {
        slope: [rng.gen_range(-0.015..0.015), rng.gen_range(-0.01..0.01)],
        ripples,
        road: Road {
            heading: rng.gen_range(-0.06..0.06),
            sensor_lateral: -(ego_lane + 0.5) * lane_width + rng.gen_range(-0.3..0.3),
            lane_width,
            lanes_per_direction,
            parking_width: rng.gen_range(2.0..2.6),
            curb_height: rng.gen_range(0.1..0.16),
            sidewalk_width: rng.gen_range(1.8..4.0),
        },
    }
}

struct SceneBuilder {
    terrain: Terrain,
    objects: Vec<SceneObject>,
    footprints: Footprints,
}

impl SceneBuilder {
    fn ground(&self, along: f64, lateral: f64) -> [f64; 3] {
        let [x, y] = self.terrain.road.to_lidar(along, lateral);
        [x, y, self.terrain.height_at(x, y)]
    }

    /// Places the object if its footprint disc is free; returns whether it did.
    fn try_place(
        &mut self,
        along: f64,
        lateral: f64,
        radius: f64,
        make: impl FnOnce([f64; 3]) -> SceneObject,
    ) -> bool {
        let ground = self.ground(along, lateral);
        if !self.footprints.free([ground[0], ground[1]], radius) {
            return false;
        }
        self.footprints.0.push(([ground[0], ground[1]], radius));
        self.objects.push(make(ground));
        true
    }

    fn heading(&self, forward: bool) -> f64 {
        self.terrain.road.heading + if forward { 0.0 } else { PI }
    }

    fn parked_cars<R: Rng>(&mut self, rng: &mut R) {
        let road = self.terrain.road;
        for side in [-1.0, 1.0] {
            let occupancy = rng.gen_range(0.2..0.85);
            let mut along = -SCENE_REACH + rng.gen_range(0.0..5.0);
            while along < SCENE_REACH {
                let spec = CarSpec::random(rng);
                let gap = rng.gen_range(0.6..2.5);
                if rng.gen_bool(occupancy) {
                    let lateral = side * (road.half_width() - road.parking_width / 2.0)
                        + rng.gen_range(-0.15..0.15);
                    let yaw =
                        self.heading(side < 0.0 || rng.gen_bool(0.2)) + rng.gen_range(-0.05..0.05);
                    let centre = along + spec.length / 2.0;
                    self.try_place(centre, lateral, spec.length / 2.0, |g| car(&spec, g, yaw));
                }
                along += spec.length + gap;
            }
        }
    }

    fn moving_traffic<R: Rng>(&mut self, rng: &mut R) {
        let road = self.terrain.road;
        for lane in 0..2 * road.lanes_per_direction {
            let forward = lane < road.lanes_per_direction;
            let index = (lane % road.lanes_per_direction) as f64;
            let lateral = if forward { -1.0 } else { 1.0 } * (index + 0.5) * road.lane_width;
            for _ in 0..rng.gen_range(0..4) {
                let spec = CarSpec::random(rng);
                let along = rng.gen_range(-60.0..60.0);
                let yaw = self.heading(forward) + rng.gen_range(-0.04..0.04);
                let lateral = lateral + rng.gen_range(-0.35..0.35);
                self.try_place(along, lateral, spec.length / 2.0 + 1.5, |g| {
                    car(&spec, g, yaw)
                });
            }
        }
        for _ in 0..rng.gen_range(0..3) {
            // Cyclists ride at the right edge of the outer lane, with the traffic.
            let forward = rng.gen_bool(0.5);
            let edge = road.half_width() - road.parking_width - 0.7;
            let lateral = if forward { -edge } else { edge };
            let along = rng.gen_range(-50.0..50.0);
            let yaw = self.heading(forward) + rng.gen_range(-0.1..0.1);
            self.try_place(along, lateral, 1.2, |g| cyclist(rng, g, yaw));
        }
    }

    fn people<R: Rng>(&mut self, rng: &mut R) {
        let road = self.terrain.road;
        for _ in 0..rng.gen_range(0..9) {
            let along = rng.gen_range(-50.0..50.0);
            let side = if rng.gen_bool(0.5) { 1.0 } else { -1.0 };
            let (lateral, yaw) = if rng.gen_bool(0.15) {
                // Crossing the road.
                let lateral = rng.gen_range(-road.half_width()..road.half_width());
                (
                    lateral,
                    self.heading(true) + side * PI / 2.0 + rng.gen_range(-0.3..0.3),
                )
            } else {
                let lateral =
                    side * (road.half_width() + rng.gen_range(0.4..road.sidewalk_width - 0.3));
                (
                    lateral,
                    self.heading(rng.gen_bool(0.5)) + rng.gen_range(-0.4..0.4),
                )
            };
            self.try_place(along, lateral, 0.6, |g| pedestrian(rng, g, yaw));
        }
    }

    fn street_furniture<R: Rng>(&mut self, rng: &mut R) {
        let road = self.terrain.road;
        for side in [-1.0, 1.0] {
            let curb_side = side * (road.half_width() + 0.4);
            let mut along = -SCENE_REACH + rng.gen_range(0.0..20.0);
            let spacing = rng.gen_range(18.0..35.0);
            while along < SCENE_REACH {
                self.try_place(along, curb_side, 0.3, |g| pole(rng, g, 0.0));
                along += spacing + rng.gen_range(-2.0..2.0);
            }
            let tree_line = side * (road.half_width() + road.sidewalk_width - 0.5);
            let tree_density = rng.gen_range(0.0..0.8);
            let mut along = -SCENE_REACH + rng.gen_range(0.0..8.0);
            while along < SCENE_REACH {
                if rng.gen_bool(tree_density) {
                    self.try_place(along, tree_line, 0.4, |g| tree(rng, g));
                }
                along += rng.gen_range(7.0..16.0);
            }
        }
    }

    fn buildings<R: Rng>(&mut self, rng: &mut R) {
        let road = self.terrain.road;
        for side in [-1.0, 1.0] {
            let setback = rng.gen_range(0.0..8.0);
            let front = road.half_width() + road.sidewalk_width + setback;
            let built_up = rng.gen_bool(0.8);
            let mut along = -110.0 + rng.gen_range(0.0..10.0);
            while along < 110.0 {
                let frontage = rng.gen_range(8.0..35.0);
                let centre = along + frontage / 2.0;
                if built_up && rng.gen_bool(0.8) {
                    let depth = rng.gen_range(8.0..20.0);
                    let ground = self.ground(centre, side * (front + depth / 2.0));
                    let yaw = road.heading;
                    self.objects
                        .push(building(rng, ground, yaw, frontage, depth));
                } else {
                    let ground = self.ground(centre, side * (front + 0.6));
                    self.objects
                        .push(hedge(rng, ground, road.heading, frontage * 0.8));
                }
                if setback > 2.5 {
                    for _ in 0..rng.gen_range(0..3) {
                        let lateral = side * (front - rng.gen_range(1.0..setback - 1.0));
                        let along = centre + rng.gen_range(-frontage / 2.0..frontage / 2.0);
                        self.try_place(along, lateral, 1.0, |g| bush(rng, g));
                    }
                }
                along += frontage
                    + if rng.gen_bool(0.5) {
                        rng.gen_range(2.0..12.0)
                    } else {
                        0.5
                    };
            }
        }
    }
}
