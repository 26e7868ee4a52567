//! Sutherland–Hodgman clipping of a convex polygon by an axis-aligned rectangle
//! centred on the origin, and the shoelace area of the result.
//!
//! The caller moves the subject into the clipping box's own frame first, so the
//! four clip edges are `x = ±half_l`, `y = ±half_w`: each crossing point can be put
//! exactly on its edge, and every coordinate is small (box-sized), which keeps the
//! area accurate far from the origin.

/// A pass over an n-gon keeps its k inside vertices and adds one point per
/// inside/outside transition, of which there are at most 2·min(k, n − k); so it
/// returns at most ⌊1.5 n⌋ vertices, whatever rounding does to convexity:
/// 4 → 6 → 9 → 13 → 19 over the four passes. (Convex input never exceeds 8.)
const CAPACITY: usize = 19;

type Polygon = [[f64; 2]; CAPACITY];

/// Vertex buffers reused across clippings, so NMS does not reinitialise them per pair.
pub(crate) struct ClipScratch {
    front: Polygon,
    back: Polygon,
}

impl ClipScratch {
    pub(crate) fn new() -> Self {
        ClipScratch {
            front: [[0.0; 2]; CAPACITY],
            back: [[0.0; 2]; CAPACITY],
        }
    }

    /// Area of `quad ∩ [-half_l, half_l] × [-half_w, half_w]`; `quad` must be convex
    /// and counter-clockwise. Never negative; not clamped above.
    pub(crate) fn clipped_area(&mut self, quad: &[[f64; 2]; 4], half_l: f64, half_w: f64) -> f64 {
        let (mut current, mut next) = (&mut self.front, &mut self.back);
        current[..4].copy_from_slice(quad);
        let mut len = 4;
        for (sign, limit) in [(1.0, half_l), (-1.0, half_l)] {
            len = clip_half_plane::<0>(current.get(..len).unwrap_or_default(), next, sign, limit);
            if len < 3 {
                return 0.0;
            }
            // Swap the references, not the buffers.
            std::mem::swap(&mut current, &mut next);
        }
        for (sign, limit) in [(1.0, half_w), (-1.0, half_w)] {
            len = clip_half_plane::<1>(current.get(..len).unwrap_or_default(), next, sign, limit);
            if len < 3 {
                return 0.0;
            }
            std::mem::swap(&mut current, &mut next);
        }
        shoelace_area(current.get(..len).unwrap_or_default()).max(0.0)
    }
}

/// Keeps the part of `input` where `sign * p[AXIS] <= limit`, writing it to `output`;
/// returns the vertex count. Points on the line count as inside.
fn clip_half_plane<const AXIS: usize>(
    input: &[[f64; 2]],
    output: &mut Polygon,
    sign: f64,
    limit: f64,
) -> usize {
    let slack = |p: &[f64; 2]| limit - sign * p[AXIS];
    let mut len = 0;
    let mut push = |p: [f64; 2]| {
        if let Some(slot) = output.get_mut(len) {
            *slot = p;
            len += 1;
        }
    };
    let Some(&last) = input.last() else { return 0 };
    let (mut prev, mut prev_slack) = (last, slack(&last));
    for &cur in input {
        let cur_slack = slack(&cur);
        if cur_slack >= 0.0 {
            if prev_slack < 0.0 {
                push(crossing::<AXIS>(
                    prev,
                    prev_slack,
                    cur,
                    cur_slack,
                    sign * limit,
                ));
            }
            push(cur);
        } else if prev_slack >= 0.0 {
            push(crossing::<AXIS>(
                prev,
                prev_slack,
                cur,
                cur_slack,
                sign * limit,
            ));
        }
        (prev, prev_slack) = (cur, cur_slack);
    }
    len
}

/// Where segment `p`–`q` meets the clip line; the slacks have opposite signs, so the
/// denominator is never zero and the parameter stays in [0, 1].
fn crossing<const AXIS: usize>(
    p: [f64; 2],
    p_slack: f64,
    q: [f64; 2],
    q_slack: f64,
    on_line: f64,
) -> [f64; 2] {
    let t = p_slack / (p_slack - q_slack);
    let mut point = [p[0] + t * (q[0] - p[0]), p[1] + t * (q[1] - p[1])];
    point[AXIS] = on_line;
    point
}

fn shoelace_area(polygon: &[[f64; 2]]) -> f64 {
    let Some(&last) = polygon.last() else {
        return 0.0;
    };
    let mut prev = last;
    let mut twice_area = 0.0;
    for &cur in polygon {
        twice_area += prev[0] * cur[1] - cur[0] * prev[1];
        prev = cur;
    }
    0.5 * twice_area
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_square_shifted_by_half_keeps_half_its_area() {
        let quad = [[2.0, 1.0], [0.0, 1.0], [0.0, -1.0], [2.0, -1.0]];
        let area = ClipScratch::new().clipped_area(&quad, 1.0, 1.0);
        assert_eq!(area, 2.0);
    }

    #[test]
    fn a_diamond_inside_the_square_is_untouched() {
        let quad = [[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0]];
        assert_eq!(ClipScratch::new().clipped_area(&quad, 1.0, 1.0), 2.0);
    }

    #[test]
    fn a_polygon_outside_one_edge_vanishes() {
        let quad = [[3.0, 1.0], [2.0, 1.0], [2.0, -1.0], [3.0, -1.0]];
        assert_eq!(ClipScratch::new().clipped_area(&quad, 1.0, 1.0), 0.0);
    }
}
