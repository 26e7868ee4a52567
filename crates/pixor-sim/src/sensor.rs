//! The simulated Velodyne HDL-64E as KITTI mounts it: beam table, scan pattern and the
//! return model (range noise, reflectance, dropouts).

use rand::Rng;
use rand_distr::{Distribution, Normal};

use crate::material::Material;
use crate::math::Vec3;

/// Lasers of the HDL-64E.
pub const BEAMS: usize = 64;
/// The upper block's 32 lasers, evenly from +2° down to -8.33° (about 1/3° apart).
pub const UPPER_BLOCK_DEG: (f64, f64) = (2.0, -8.33);
/// The lower block's 32 lasers, evenly from -8.83° down to -24.8° (about 1/2° apart).
pub const LOWER_BLOCK_DEG: (f64, f64) = (-8.83, -24.8);
/// KITTI's Velodyne is 1.73 m above the road (Geiger et al., IJRR 2013).
pub const MOUNT_HEIGHT: f64 = 1.73;

/// Scan pattern and return model.
#[derive(Debug, Clone, PartialEq)]
pub struct Sensor {
    /// Beam elevations in radians, top beam first.
    pub elevations: Vec<f64>,
    /// Firings per revolution: 2084 gives 0.1727° steps, about 133k rays a sweep.
    pub azimuth_steps: usize,
    /// Returns beyond this (metres) are lost.
    pub max_range: f64,
    /// Returns nearer than this are suppressed by the sensor (and would be the ego car).
    pub min_range: f64,
    /// Standard deviation of the range error, metres.
    pub range_noise: f64,
    /// Standard deviation of the reflectance error.
    pub reflectance_noise: f64,
    /// Dropout probability near the sensor, growing quadratically to
    /// `dropout_at_max_range` at `max_range`.
    pub dropout_near: f64,
    /// Dropout probability at `max_range`.
    pub dropout_at_max_range: f64,
}

impl Default for Sensor {
    /// KITTI's HDL-64E: [`beam_elevations`], 2084 firings, 2 to 120 m, 2 cm range noise.
    fn default() -> Self {
        Sensor {
            elevations: beam_elevations(),
            azimuth_steps: 2084,
            max_range: 120.0,
            min_range: 2.0,
            range_noise: 0.02,
            reflectance_noise: 0.03,
            dropout_near: 0.01,
            dropout_at_max_range: 0.4,
        }
    }
}

/// The 64 elevations, top first: two evenly spaced blocks, the upper one denser.
pub fn beam_elevations() -> Vec<f64> {
    let block = |(top, bottom): (f64, f64)| {
        (0..BEAMS / 2).map(move |i| top + (bottom - top) * i as f64 / (BEAMS / 2 - 1) as f64)
    };
    block(UPPER_BLOCK_DEG)
        .chain(block(LOWER_BLOCK_DEG))
        .map(f64::to_radians)
        .collect()
}

impl Sensor {
    /// The unit direction of beam `beam` at firing `step` (step 0 looks backwards, as a
    /// KITTI sweep starts behind the car, and azimuth grows counter-clockwise). Panics
    /// when `beam` is not below `elevations.len()`.
    pub fn direction(&self, beam: usize, step: usize) -> Vec3 {
        let azimuth = -std::f64::consts::PI
            + std::f64::consts::TAU * (step as f64 + 0.5) / self.azimuth_steps as f64;
        let elevation = self.elevations[beam];
        let (sin_e, cos_e) = elevation.sin_cos();
        let (sin_a, cos_a) = azimuth.sin_cos();
        [cos_e * cos_a, cos_e * sin_a, sin_e]
    }

    /// The measured (range, reflectance) of a surface at true distance `t`, or `None`
    /// for a dropout. `cos_incidence` is |cos| of the angle between ray and normal.
    ///
    /// `None` without drawing when `t` is outside `min_range..=max_range`; otherwise the
    /// draws are made before the dropout is decided, so a dropout consumes them too.
    pub fn measure<R: Rng>(
        &self,
        t: f64,
        material: &Material,
        cos_incidence: f64,
        rng: &mut R,
    ) -> Option<(f64, f64)> {
        if !(self.min_range..=self.max_range).contains(&t) {
            return None;
        }
        let relative = t / self.max_range;
        let mut dropout = self.dropout_near
            + (self.dropout_at_max_range - self.dropout_near) * relative * relative
            + material.extra_dropout;
        // A dark surface seen at a grazing angle far away is too weak to register.
        let signal = material.albedo * cos_incidence / (1.0 + relative * 4.0);
        if signal < 0.01 {
            dropout += 0.5;
        }
        let draw: f64 = rng.gen();
        let noise = Normal::new(0.0, 1.0).expect("unit normal");
        let range_error = self.range_noise * noise.sample(rng);
        let reflectance_error = self.reflectance_noise * noise.sample(rng);
        if draw < dropout {
            return None;
        }
        // Lambertian with a floor: even grazing returns keep some intensity.
        let reflectance = material.albedo * (0.35 + 0.65 * cos_incidence) + reflectance_error;
        // KITTI stores reflectance in steps of 0.01.
        let reflectance = (reflectance.clamp(0.0, 0.99) * 100.0).round() / 100.0;
        Some((t + range_error, reflectance))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn beam_table_matches_the_hdl64e() {
        let elevations: Vec<f64> = beam_elevations().into_iter().map(f64::to_degrees).collect();
        assert_eq!(elevations.len(), 64);
        assert!(
            (elevations[0] - 2.0).abs() < 1e-9,
            "top beam {}",
            elevations[0]
        );
        assert!(
            (elevations[63] + 24.8).abs() < 1e-9,
            "bottom beam {}",
            elevations[63]
        );
        assert!(
            elevations.windows(2).all(|w| w[1] < w[0]),
            "not sorted top to bottom"
        );
        let gap = |i: usize| elevations[i] - elevations[i + 1];
        // About 1/3° in the upper block, about 1/2° in the lower one.
        assert!(
            (gap(0) - 1.0 / 3.0).abs() < 0.01,
            "upper spacing {}",
            gap(0)
        );
        assert!((gap(40) - 0.515).abs() < 0.01, "lower spacing {}", gap(40));
        let upper = elevations.iter().filter(|e| **e > -8.5).count();
        assert_eq!(upper, 32);
    }

    #[test]
    fn azimuth_steps_are_about_a_sixth_of_a_degree() {
        let sensor = Sensor::default();
        let a = sensor.direction(0, 100);
        let b = sensor.direction(0, 101);
        let step = (a[1].atan2(a[0]) - b[1].atan2(b[0])).abs().to_degrees();
        assert!((step - 0.17).abs() < 0.01, "{step}");
    }
}
