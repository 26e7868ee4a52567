//! A LiDAR simulator for PIXOR: procedurally generated street scenes seen by a
//! Velodyne HDL-64E mounted as on KITTI's car, with exact KITTI labels.
//!
//! - [`Scene::generate`] (`scene`): a straight road with lanes, parking strips, curbs and
//!   sidewalks on gently sloped, rippled ground ([`terrain`]); parked and moving cars
//!   ([`car`]: body, bumpers, sills, wheels in arches, glass greenhouse), cyclists and
//!   pedestrians ([`people`]), poles, trees, hedges and buildings ([`scenery`]).
//! - [`Sensor`] (`sensor`): 64 beams from +2° to -24.8° in two blocks, 2084 firings a
//!   revolution, 120 m range, range noise, reflectance by material and incidence angle,
//!   dropouts growing with range.
//! - [`cast_sweep`] (`raycast`): exact ray casting against analytic terrain and the
//!   objects of each ray's azimuth sector, beams in parallel; per object it counts the
//!   rays that meet it and those it stops, for occlusion.
//! - [`label_sweep`] (`labels`): KITTI labels through pixor-kitti's
//!   [`Calib::lidar_to_label`](pixor_kitti::Calib::lidar_to_label) (2D box, truncation, alpha)
//!   with occlusion from blocked rays.
//! - [`kitti_files`]: the bytes and texts of `velodyne/`, `label_2/`, `calib/` and the image
//!   sizes CSV.
//!
//! Everything is a function of `(seed, frame index)`: scenes draw from a per-frame
//! ChaCha8 stream, sensor noise from a per-beam one, so frames are identical whatever the
//! thread count or the order frames are made in.

#![deny(missing_docs)]

pub mod car;
pub mod kitti_files;
pub mod labels;
mod material;
mod math;
mod object;
pub mod people;
mod raycast;
mod road;
mod sampling;
mod scene;
pub mod scenery;
mod sensor;
mod shapes;
pub mod terrain;

pub use labels::{label_sweep, occlusion_level, MIN_LABEL_POINTS, OCCLUSION_THRESHOLDS};
pub use material::Material;
pub use math::{Aabb, Ray, SurfaceHit, Vec3};
pub use object::{LocalFrame, ObjectClass, Part, SceneObject};
pub use raycast::{cast_sweep, ObjectRays, Sweep};
pub use sampling::frame_rng;
pub use scene::Scene;
pub use sensor::{beam_elevations, Sensor, BEAMS, LOWER_BLOCK_DEG, MOUNT_HEIGHT, UPPER_BLOCK_DEG};
pub use shapes::Shape;

use pixor_kitti::Label;

/// One simulated frame: the scene, what the sensor returned, and the labels.
#[derive(Debug, Clone, PartialEq)]
pub struct SimulatedFrame {
    /// The generated street.
    pub scene: Scene,
    /// What the sensor returned from it.
    pub sweep: Sweep,
    /// KITTI labels with the index of the scene object each describes.
    pub labels: Vec<(usize, Label)>,
}

impl SimulatedFrame {
    /// The frame's files: velodyne `.bin` bytes, `label_2` text and `calib` text. Copies
    /// the sweep into bytes (16 per point).
    pub fn files(&self) -> FrameFiles {
        let labels: Vec<Label> = self.labels.iter().map(|(_, l)| l.clone()).collect();
        FrameFiles {
            velodyne: kitti_files::velodyne_bytes(&self.sweep.points),
            label: kitti_files::label_text(&labels),
            calib: kitti_files::calib_text(),
        }
    }
}

/// The contents of one frame's KITTI files, as [`SimulatedFrame::files`] writes them.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FrameFiles {
    /// `velodyne/*.bin`: little-endian float32 (x, y, z, reflectance) records.
    pub velodyne: Vec<u8>,
    /// `label_2/*.txt`: one line per label, in the order of [`SimulatedFrame::labels`].
    pub label: String,
    /// `calib/*.txt`: the same for every frame ([`kitti_files::calib_text`]).
    pub calib: String,
}

/// Frame `frame` of the data set `seed`, seen by the default sensor.
///
/// The same `(seed, frame)` gives the same frame on any thread count. Costs one scene
/// generation, one [`cast_sweep`] (the bulk of the work, on the current rayon pool) and
/// the labelling of the scene's road users.
pub fn simulate_frame(seed: u64, frame: u64) -> SimulatedFrame {
    let scene = Scene::generate(&mut frame_rng(seed, frame));
    let sweep = cast_sweep(&scene, &Sensor::default(), seed, frame);
    let labels = label_sweep(
        &scene,
        &sweep,
        &kitti_files::calib(),
        kitti_files::IMAGE_SIZE,
    );
    SimulatedFrame {
        scene,
        sweep,
        labels,
    }
}
