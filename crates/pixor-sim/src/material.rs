//! Surface materials: how strongly they return the laser and how often they let it through.

/// Optical behaviour of a surface for a 905 nm laser.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Material {
    /// Reflectance at normal incidence, 0..1 (the KITTI reflectance channel's scale).
    pub albedo: f64,
    /// Probability of no return on top of the sensor's range dropouts (glass mostly
    /// transmits or mirrors the beam away).
    pub extra_dropout: f64,
    /// Probability that a ray passes through the whole object (foliage); a ray that does
    /// not returns from a random depth up to [`Material::scatter_depth`] inside it.
    pub porosity: f64,
    /// Depth (metres) beyond the surface up to which a porous object returns a ray it
    /// does not let through, uniformly.
    pub scatter_depth: f64,
}

impl Material {
    const fn solid(albedo: f64) -> Material {
        Material {
            albedo,
            extra_dropout: 0.0,
            porosity: 0.0,
            scatter_depth: 0.0,
        }
    }

    /// The road surface.
    pub const ASPHALT: Material = Material::solid(0.22);
    /// Retro-reflective paint: the bright stripes of KITTI's roads.
    pub const LANE_MARKING: Material = Material::solid(0.75);
    /// Sidewalks.
    pub const CONCRETE: Material = Material::solid(0.32);
    /// Curb faces and the strip along their top.
    pub const CURB_STONE: Material = Material::solid(0.38);
    /// Verges beyond the sidewalks.
    pub const GRASS: Material = Material::solid(0.18);
    /// Car windows: dark, and nearly half the rays give no return.
    pub const GLASS: Material = Material {
        albedo: 0.06,
        extra_dropout: 0.45,
        porosity: 0.0,
        scatter_depth: 0.0,
    };
    /// Tyres, nearly black.
    pub const TYRE: Material = Material::solid(0.04);
    /// Tree trunks.
    pub const BARK: Material = Material::solid(0.25);
    /// Tree crowns, bushes and hedges: porous, returning from inside.
    pub const FOLIAGE: Material = Material {
        albedo: 0.3,
        extra_dropout: 0.1,
        porosity: 0.45,
        scatter_depth: 0.6,
    };
    /// Poles and bicycle frames.
    pub const METAL_POLE: Material = Material::solid(0.45);
    /// Number plates, reflectors and signs are retro-reflective.
    pub const RETROREFLECTOR: Material = Material::solid(0.95);

    /// Car paint, clothing, façades: an opaque diffuse surface of the given albedo.
    pub fn diffuse(albedo: f64) -> Material {
        Material::solid(albedo)
    }
}
