//! The analytic terrain: the ground under the sensor, hits on the rippled surface, curb
//! faces and the raised sidewalk.

use pixor_sim::terrain::{Ripple, Road, Terrain};
use pixor_sim::{Material, Ray};

fn rippled_terrain() -> Terrain {
    Terrain {
        slope: [0.012, -0.008],
        ripples: vec![
            Ripple {
                amplitude: 0.02,
                wave: [0.9, 0.3],
                phase: 1.1,
            },
            Ripple {
                amplitude: 0.015,
                wave: [-0.4, 1.3],
                phase: -0.4,
            },
        ],
        road: Road {
            heading: 0.05,
            sensor_lateral: -1.7,
            lane_width: 3.4,
            lanes_per_direction: 1,
            parking_width: 2.2,
            curb_height: 0.14,
            sidewalk_width: 3.0,
        },
    }
}

#[test]
fn ground_at_the_sensor_foot_is_the_mount_height_below() {
    let terrain = rippled_terrain();
    let down = Ray {
        origin: [0.0; 3],
        direction: [0.0, 0.0, -1.0],
    };
    let (hit, material) = terrain.intersect(&down, 100.0).unwrap();
    assert!((hit.t - 1.73).abs() < 1e-12, "{}", hit.t);
    assert_eq!(material, Material::ASPHALT);
    assert!((terrain.base_height(0.0, 0.0) + 1.73).abs() < 1e-15);
}

#[test]
fn hits_lie_on_the_surface_and_curbs_are_steps() {
    let terrain = rippled_terrain();
    for (azimuth, elevation) in [
        (0.3f64, -0.15f64),
        (1.4, -0.3),
        (-1.6, -0.25),
        (2.8, -0.05),
        (2.8, -0.02),
        (0.5, -0.017),
    ] {
        let direction = [
            elevation.cos() * azimuth.cos(),
            elevation.cos() * azimuth.sin(),
            elevation.sin(),
        ];
        let ray = Ray {
            origin: [0.0; 3],
            direction,
        };
        let (hit, _) = terrain.intersect(&ray, 1000.0).unwrap();
        let p = ray.at(hit.t);
        if hit.normal[2] != 0.0 {
            assert!((p[2] - terrain.height_at(p[0], p[1])).abs() < 1e-9, "{p:?}");
        }
    }
    // Level, 1 m from the left curb, 7 cm above the road: the curb face, 1 m away.
    let road = terrain.road;
    assert!((road.half_width() - 5.6).abs() < 1e-12);
    let [x, y] = road.to_lidar(3.0, 4.6);
    let left = [-road.heading.sin(), road.heading.cos(), 0.0];
    let ray = Ray {
        origin: [x, y, terrain.base_height(x, y) + 0.07],
        direction: left,
    };
    let (hit, material) = terrain.intersect(&ray, 1000.0).unwrap();
    assert!((hit.t - 1.0).abs() < 1e-9, "{}", hit.t);
    assert_eq!(material, Material::CURB_STONE);
    assert!((hit.normal[0] + left[0]).abs() < 1e-12 && (hit.normal[1] + left[1]).abs() < 1e-12);
    // Looking down onto the sidewalk, 2 m beyond the curb: the raised level.
    let [x, y] = road.to_lidar(3.0, 7.6);
    let ray = Ray {
        origin: [x, y, 0.0],
        direction: [0.0, 0.0, -1.0],
    };
    let (hit, material) = terrain.intersect(&ray, 1000.0).unwrap();
    assert!(
        (hit.t + terrain.base_height(x, y) + 0.14).abs() < 1e-9,
        "{}",
        hit.t
    );
    assert_eq!(material, Material::CONCRETE);
}
