//! The box pairs whose BEV IoU exceeds a threshold, as sparse lists: matching reads no
//! other pair, so a frame's memory grows with the boxes that overlap well, never with
//! detections × ground truths.

use pixor_geometry::{iou, BevBox};

use crate::spatial::{BoxIndex, Extent, COORDINATE_LIMIT};

/// How far the cheap IoU bound must fall below the threshold before a pair is skipped
/// without its exact IoU: far above the rounding of both, so no pair kept by
/// `iou(a, b) > threshold` is ever skipped.
const BOUND_SLACK: f64 = 1e-6;

/// Relative widening of a box's extent, so that rounding in it cannot cut off a corner.
const EXTENT_PADDING: f64 = 1e-9;

/// The most pairs one metric keeps over a whole evaluation: 2^25 pairs, 512 MiB. Real
/// detections overlap a few ground truths each; only predictions stacked on each other by
/// the thousand (a broken detector, a hostile file) come near it.
pub(crate) const MAX_PAIRS: usize = 1 << 25;

/// The pairs a metric may still keep: [`Overlaps::above`] draws from it.
#[derive(Debug)]
pub(crate) struct PairBudget(usize);

impl PairBudget {
    pub(crate) fn new() -> Self {
        PairBudget(MAX_PAIRS)
    }

    #[cfg(test)]
    pub(crate) fn with_limit(pairs: usize) -> Self {
        PairBudget(pairs)
    }
}

/// [`Overlaps::above`] ran past the [`PairBudget`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct TooManyPairs;

impl TooManyPairs {
    /// The error for frame `frame` of `metric`, where `detections` met `ground_truths`.
    pub(crate) fn in_frame(
        self,
        metric: &str,
        frame: &str,
        detections: usize,
        ground_truths: usize,
        threshold: f64,
    ) -> crate::EvalError {
        crate::EvalError::Invalid(format!(
            "frame {frame}: {metric}: more than {MAX_PAIRS} detection/ground-truth pairs overlap by IoU > {threshold} \
             over the evaluation (this frame has {detections} detections, {ground_truths} ground truths): boxes stacked \
             on each other by the thousand; refused to bound memory"
        ))
    }
}

/// For each row box, the column boxes whose IoU with it exceeds a threshold, with that
/// IoU, columns ascending (compressed sparse rows).
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Overlaps {
    /// Row `r`'s pairs are `pairs[starts[r]..starts[r + 1]]`.
    starts: Vec<usize>,
    pairs: Vec<(usize, f64)>,
}

impl Overlaps {
    /// Every pair with `iou(row, column) > threshold`, the IoU exactly as
    /// [`pixor_geometry::iou`] gives it. `threshold` must be positive: pairs that do not
    /// overlap are then never formed. The pairs kept are taken from `budget`.
    pub(crate) fn above(
        rows: &[BevBox],
        columns: &[BevBox],
        threshold: f64,
        budget: &mut PairBudget,
    ) -> Result<Overlaps, TooManyPairs> {
        assert!(threshold > 0.0, "only pairs that overlap can be listed");
        // The tree holds the fewer boxes: it stays small, and each of the many is looked
        // up in it more cheaply than each of the few in a big one.
        let overlaps = if columns.len() <= rows.len() {
            Overlaps::looked_up(rows, columns, threshold, budget.0)?
        } else {
            Overlaps::looked_up(columns, rows, threshold, budget.0)?.transposed(rows.len())
        };
        budget.0 -= overlaps.pairs.len();
        Ok(overlaps)
    }

    /// [`Overlaps::above`] with the columns in the tree and each row looked up in it.
    fn looked_up(
        rows: &[BevBox],
        columns: &[BevBox],
        threshold: f64,
        max_pairs: usize,
    ) -> Result<Overlaps, TooManyPairs> {
        // An invalid box overlaps nothing (IoU 0), so it is neither indexed nor looked up.
        // What the bound reads rides along in the tree, next to the extent it finds.
        let index = BoxIndex::new(
            columns
                .iter()
                .enumerate()
                .filter(|(_, b)| b.is_valid())
                .map(|(c, b)| ((c, Oriented::new(b)), extent(b))),
        );
        let mut starts = Vec::with_capacity(rows.len() + 1);
        starts.push(0);
        let mut pairs = Vec::new();
        for row in rows {
            if row.is_valid() {
                let (row_extent, row_oriented) = (extent(row), Oriented::new(row));
                let first = pairs.len();
                let mut over_budget = false;
                index.visit_touching(&row_extent, |(c, column_oriented), column_extent| {
                    let bound =
                        iou_bound(&row_oriented, &row_extent, &column_oriented, &column_extent);
                    if bound + BOUND_SLACK <= threshold {
                        return;
                    }
                    let overlap = iou(row, &columns[c]);
                    if overlap > threshold {
                        if pairs.len() == max_pairs {
                            over_budget = true;
                            return;
                        }
                        pairs.push((c, overlap));
                    }
                });
                if over_budget {
                    return Err(TooManyPairs);
                }
                pairs[first..].sort_unstable_by_key(|&(c, _)| c);
            }
            starts.push(pairs.len());
        }
        Ok(Overlaps { starts, pairs })
    }

    /// The same pairs listed by column: row `c` holds `(r, iou)` for each pair `(r, c)`.
    fn transposed(&self, n_columns: usize) -> Overlaps {
        let mut starts = vec![0; n_columns + 1];
        for &(c, _) in &self.pairs {
            starts[c + 1] += 1;
        }
        for c in 0..n_columns {
            starts[c + 1] += starts[c];
        }
        let mut next = starts.clone();
        let mut pairs = vec![(0, 0.0); self.pairs.len()];
        // Rows in ascending order, so each column's list comes out ascending too.
        for r in 0..self.starts.len() - 1 {
            for &(c, overlap) in self.row(r) {
                pairs[next[c]] = (r, overlap);
                next[c] += 1;
            }
        }
        Overlaps { starts, pairs }
    }

    /// Row `r`'s `(column, iou)` pairs, columns ascending.
    pub(crate) fn row(&self, r: usize) -> &[(usize, f64)] {
        &self.pairs[self.starts[r]..self.starts[r + 1]]
    }
}

/// The box's axis-aligned extent, widened a little.
fn extent(b: &BevBox) -> Extent {
    let (sin, cos) = b.yaw.sin_cos();
    let (half_l, half_w) = (0.5 * b.l, 0.5 * b.w);
    let half_x = (half_l * cos).abs() + (half_w * sin).abs();
    let half_y = (half_l * sin).abs() + (half_w * cos).abs();
    let half_x = half_x + EXTENT_PADDING * (half_x + b.x.abs());
    let half_y = half_y + EXTENT_PADDING * (half_y + b.y.abs());
    [b.x - half_x, b.y - half_y, b.x + half_x, b.y + half_y]
}

/// A box as the bound reads it: centre, heading, half sizes, area.
#[derive(Debug, Clone, Copy)]
struct Oriented {
    x: f64,
    y: f64,
    cos: f64,
    sin: f64,
    half_l: f64,
    half_w: f64,
    area: f64,
}

impl Oriented {
    fn new(b: &BevBox) -> Oriented {
        let (sin, cos) = b.yaw.sin_cos();
        Oriented {
            x: b.x,
            y: b.y,
            cos,
            sin,
            half_l: 0.5 * b.l,
            half_w: 0.5 * b.w,
            area: b.area(),
        }
    }

    /// The area of this box cut down, along each of its own axes, to the span of `other`
    /// on that axis (widened a little): a rectangle holding the two boxes' intersection.
    fn cut_by(&self, other: &Oriented) -> f64 {
        let (dx, dy) = (other.x - self.x, other.y - self.y);
        let along = dx * self.cos + dy * self.sin;
        let across = dy * self.cos - dx * self.sin;
        // The other box's heading relative to this one's.
        let cos = other.cos * self.cos + other.sin * self.sin;
        let sin = other.sin * self.cos - other.cos * self.sin;
        let padding = EXTENT_PADDING * (other.half_l + other.half_w + dx.abs() + dy.abs());
        let reach_along = (other.half_l * cos).abs() + (other.half_w * sin).abs() + padding;
        let reach_across = (other.half_l * sin).abs() + (other.half_w * cos).abs() + padding;
        let span = |centre: f64, reach: f64, half: f64| {
            (half.min(centre + reach) - (-half).max(centre - reach)).max(0.0)
        };
        span(along, reach_along, self.half_l) * span(across, reach_across, self.half_w)
    }
}

/// An upper bound on the IoU of two boxes: their intersection lies in each one cut by the
/// other's span on its axes, and IoU grows with the intersection. 1 (no bound) for boxes
/// whose extents (`a_extent`, `b_extent`) reach the tree's clamp or are not finite, where
/// that arithmetic could overflow.
fn iou_bound(a: &Oriented, a_extent: &Extent, b: &Oriented, b_extent: &Extent) -> f64 {
    let within = |v: &f64| v.abs() < COORDINATE_LIMIT;
    if !(a_extent.iter().all(within) && b_extent.iter().all(within)) {
        return 1.0;
    }
    let intersection = a.cut_by(b).min(b.cut_by(a)).min(a.area).min(b.area);
    let union = a.area + b.area - intersection;
    if intersection == 0.0 {
        0.0
    } else if union > 0.0 && union.is_finite() {
        intersection / union
    } else {
        1.0
    }
}
