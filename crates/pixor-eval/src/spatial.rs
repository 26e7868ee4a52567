//! An R-tree of axis-aligned boxes (the BEV extents of oriented boxes) that finds those
//! touching a query box, so that a frame's matching never forms every detection–ground
//! truth pair.

use std::ops::ControlFlow;

use rstar::primitives::{GeomWithData, Rectangle};
use rstar::{RTree, AABB};

/// Coordinates are clamped into `±COORDINATE_LIMIT` before they enter the tree: clamping
/// is monotone, so boxes that touch still touch, and the tree's sums stay finite.
pub(crate) const COORDINATE_LIMIT: f64 = 1e150;

/// An axis-aligned box `[x0, y0, x1, y1]` with `x0 <= x1`, `y0 <= y1` (or NaN somewhere).
pub(crate) type Extent = [f64; 4];

/// Boxes, each with what its owner keeps with it (an index, say).
pub(crate) struct BoxIndex<T> {
    tree: RTree<GeomWithData<Rectangle<[f64; 2]>, T>>,
    /// Boxes with a NaN coordinate, which the tree cannot order: every query visits them.
    unordered: Vec<T>,
}

impl<T: Copy> BoxIndex<T> {
    /// Indexes `(data, box)` pairs; a box's corners may come in either order.
    pub(crate) fn new(boxes: impl IntoIterator<Item = (T, [f64; 4])>) -> BoxIndex<T> {
        let mut entries = Vec::new();
        let mut unordered = Vec::new();
        for (data, b) in boxes {
            match envelope(&b) {
                Some(e) => entries.push(GeomWithData::new(Rectangle::from_aabb(e), data)),
                None => unordered.push(data),
            }
        }
        BoxIndex {
            tree: RTree::bulk_load(entries),
            unordered,
        }
    }

    /// Calls `visit` on a superset of the indexed boxes that touch `query` (both taken as
    /// closed boxes, corners in either order), with each one's extent as the tree holds it
    /// (clamped; NaN for one the tree could not hold), in no particular order. A query
    /// with a NaN visits every box. (The tree's internal iteration, not its iterator,
    /// which costs more per box.)
    pub(crate) fn visit_touching(&self, query: &[f64; 4], mut visit: impl FnMut(T, Extent)) {
        let everywhere = || {
            AABB::from_corners(
                [-COORDINATE_LIMIT, -COORDINATE_LIMIT],
                [COORDINATE_LIMIT, COORDINATE_LIMIT],
            )
        };
        let query = envelope(query).unwrap_or_else(everywhere);
        let _: ControlFlow<()> = self
            .tree
            .locate_in_envelope_intersecting_int(query, |entry| {
                let ([x0, y0], [x1, y1]) = (entry.geom().lower(), entry.geom().upper());
                visit(entry.data, [x0, y0, x1, y1]);
                ControlFlow::Continue(())
            });
        for &data in &self.unordered {
            visit(data, [f64::NAN; 4]);
        }
    }
}

/// The box as the tree holds it: corners sorted and clamped; `None` with a NaN.
fn envelope(b: &[f64; 4]) -> Option<AABB<[f64; 2]>> {
    if b.iter().any(|v| v.is_nan()) {
        return None;
    }
    let [x0, y0, x1, y1] = b.map(|v| v.clamp(-COORDINATE_LIMIT, COORDINATE_LIMIT));
    Some(AABB::from_corners([x0, y0], [x1, y1]))
}
