//! The straight road: lanes, parking strips and its painted lines, in road coordinates.

/// A straight road in the LiDAR frame; "lateral" is measured from its centre line, to the left.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Road {
    /// Direction of the road (radians from LiDAR +x).
    pub heading: f64,
    /// The sensor's lateral position on the road.
    pub sensor_lateral: f64,
    /// Width of one lane, metres.
    pub lane_width: f64,
    /// Lanes each way, on either side of the centre line.
    pub lanes_per_direction: usize,
    /// Parking strip between the outer lane and the curb, each side.
    pub parking_width: f64,
    /// Height of the curbs above the road; the ground beyond them is raised as much.
    pub curb_height: f64,
    /// Width beyond each curb of its stone strip and the concrete sidewalk; grass follows.
    pub sidewalk_width: f64,
}

impl Road {
    /// Curb to centre line.
    pub fn half_width(&self) -> f64 {
        self.lane_width * self.lanes_per_direction as f64 + self.parking_width
    }

    /// (along, lateral) road coordinates of a LiDAR-frame point.
    pub fn to_road(&self, x: f64, y: f64) -> [f64; 2] {
        let (sin, cos) = self.heading.sin_cos();
        [cos * x + sin * y, -sin * x + cos * y + self.sensor_lateral]
    }

    /// LiDAR-frame (x, y) of road coordinates.
    pub fn to_lidar(&self, along: f64, lateral: f64) -> [f64; 2] {
        let (sin, cos) = self.heading.sin_cos();
        let lateral = lateral - self.sensor_lateral;
        [cos * along - sin * lateral, sin * along + cos * lateral]
    }

    pub(crate) fn marking_at(&self, along: f64, lateral: f64) -> bool {
        const HALF_LINE: f64 = 0.075;
        let edge = self.half_width() - self.parking_width;
        if (lateral.abs() - edge).abs() < HALF_LINE {
            return true;
        }
        let dashed = along.rem_euclid(9.0) < 3.0;
        (0..self.lanes_per_direction).any(|lane| {
            let line = lane as f64 * self.lane_width;
            dashed && (lateral.abs() - line).abs() < HALF_LINE
        })
    }
}
