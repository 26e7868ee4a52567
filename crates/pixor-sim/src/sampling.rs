//! Seeded randomness: one independent generator per frame and per beam, so results do
//! not depend on how work is split across threads.

use rand::Rng;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

/// The generator of everything random in one frame's scene.
pub fn frame_rng(seed: u64, frame: u64) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    // ChaCha's stream selects an independent sequence per frame.
    rng.set_stream(frame);
    rng
}

/// The generator of one beam's noise in a frame: independent of the scene's and of
/// every other beam's draws.
pub fn beam_rng(seed: u64, frame: u64, beam: usize) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5851_f42d_4c95_7f2d);
    rng.set_stream(frame.wrapping_mul(1 << 8) ^ beam as u64);
    rng
}

/// A normal draw redrawn until it falls in `range` (clamped after 16 tries). Panics when
/// `sd` is not finite or `range` is reversed.
pub fn clamped_normal<R: Rng>(rng: &mut R, mean: f64, sd: f64, range: (f64, f64)) -> f64 {
    let normal = Normal::new(mean, sd).expect("finite mean and positive sd");
    let mut value = mean;
    for _ in 0..16 {
        value = normal.sample(rng);
        if (range.0..=range.1).contains(&value) {
            return value;
        }
    }
    value.clamp(range.0, range.1)
}
