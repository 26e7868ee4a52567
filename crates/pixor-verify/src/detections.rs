//! The detection stage: two final box sets matched one to one.

use pixor_geometry::{iou, BevBox};
use serde::Serialize;

/// Two boxes are the same detection when their BEV IoU is at least this.
pub const MATCH_IOU: f64 = 0.99;
/// Scores are probabilities: the network stage's tolerance at scale 1.
pub const SCORE_TOL: f64 = 1.1e-4;
/// 1 mm, a hundredth of the paper's 0.1 m cell.
pub const CENTRE_TOL_M: f64 = 1e-3;
/// At most this many unmatched boxes are listed per side.
pub const LISTED_BOXES: usize = 5;

/// A final box with its score, as both pipelines give it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ScoredBox {
    /// The box, LiDAR frame.
    pub bbox: BevBoxData,
    /// The box's score, a probability.
    pub score: f64,
}

/// A box as the report prints it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct BevBoxData {
    /// Centre x, metres.
    pub x: f64,
    /// Centre y, metres.
    pub y: f64,
    /// Heading in radians, counter-clockwise from +x.
    pub yaw: f64,
    /// Width across the heading, metres.
    pub w: f64,
    /// Length along the heading, metres.
    pub l: f64,
}

impl ScoredBox {
    /// The box `b` with `score`, unchecked.
    pub fn new(b: BevBox, score: f64) -> Self {
        ScoredBox {
            bbox: BevBoxData {
                x: b.x,
                y: b.y,
                yaw: b.yaw,
                w: b.w,
                l: b.l,
            },
            score,
        }
    }

    fn bev(&self) -> BevBox {
        let b = self.bbox;
        BevBox {
            x: b.x,
            y: b.y,
            yaw: b.yaw,
            w: b.w,
            l: b.l,
        }
    }
}

/// One pipeline's output: the boxes NMS kept, and the candidates it chose among.
#[derive(Debug, Clone, Copy)]
pub struct BoxSets<'a> {
    /// The final boxes, the ones compared.
    pub kept: &'a [ScoredBox],
    /// Every box given to NMS: a box one side kept and the other never proposed is a
    /// real difference.
    pub candidates: &'a [ScoredBox],
}

/// The decisions both pipelines took with the same thresholds.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Decisions {
    /// The score threshold both pipelines applied before NMS.
    pub score_threshold: f64,
    /// The IoU above which NMS suppressed the lower-scoring of two boxes.
    pub nms_iou: f64,
    /// The most candidates NMS is given; the lowest of a full list is a second threshold.
    pub pre_nms_top_k: usize,
}

impl Decisions {
    /// The score below which a side did not consider a box: the threshold, or the
    /// lowest candidate when the top-k cut filled the list.
    fn floor(&self, candidates: &[ScoredBox]) -> f64 {
        let lowest = candidates
            .iter()
            .map(|c| c.score)
            .fold(f64::INFINITY, f64::min);
        if candidates.len() >= self.pre_nms_top_k {
            lowest.max(self.score_threshold)
        } else {
            self.score_threshold
        }
    }
}

/// The detection stage's verdict.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DetectionsReport {
    /// Boxes we kept.
    pub ours: usize,
    /// Boxes the reference kept.
    pub reference: usize,
    /// Pairs matched one to one at IoU ≥ [`MATCH_IOU`].
    pub matched: usize,
    /// Lowest IoU among matched pairs (1 when none matched).
    pub worst_iou: f64,
    /// Largest score difference among matched pairs (0 when none matched).
    pub max_score_diff: f64,
    /// Largest BEV centre distance among matched pairs, metres (0 when none matched).
    pub max_centre_diff_m: f64,
    /// Unmatched boxes that a difference within tolerance explains (see
    /// [`compare_detections`]); they do not fail the stage.
    pub ambiguous_ours: usize,
    /// The same for the reference's unmatched boxes.
    pub ambiguous_reference: usize,
    /// Our unmatched boxes nothing explains, the first [`LISTED_BOXES`] in our order.
    pub unexplained_ours: Vec<ScoredBox>,
    /// The same for the reference's, in its order.
    pub unexplained_reference: Vec<ScoredBox>,
    /// The verdict: no unexplained box and matched pairs within [`SCORE_TOL`] and
    /// [`CENTRE_TOL_M`].
    pub ok: bool,
}

/// Which unmatched boxes a score difference within [`SCORE_TOL`] explains, returned
/// as (ours, reference) flags.
///
/// Unmatched boxes of the two sides that overlap above the NMS threshold could not
/// both have survived one NMS: they are linked, and a chain of such links is how one
/// flipped decision cascades through greedy NMS. A linked group is explained when it
/// holds a seed that tolerance can flip: a box whose score is that close to the floor
/// (the threshold, or the lowest candidate of a list the top-k cut filled), or a
/// linked pair whose scores are that close. Every box above the floor must also have
/// been among the other side's candidates: a box the other side never proposed is a
/// real difference, however it overlaps.
fn explain(
    ours: &[ScoredBox],
    theirs: &[ScoredBox],
    sets: (BoxSets, BoxSets),
    decisions: &Decisions,
) -> (Vec<bool>, Vec<bool>) {
    let floor = decisions
        .floor(sets.0.candidates)
        .max(decisions.floor(sets.1.candidates));
    let at_floor = |b: &ScoredBox| b.score <= floor + SCORE_TOL;
    let proposed = |b: &ScoredBox, candidates: &[ScoredBox]| {
        candidates
            .iter()
            .any(|c| (c.score - b.score).abs() <= SCORE_TOL && iou(&c.bev(), &b.bev()) >= MATCH_IOU)
    };
    // Union-find over ours (0..n) then theirs (n..n+m).
    let n = ours.len();
    let mut parent: Vec<usize> = (0..n + theirs.len()).collect();
    fn root(parent: &mut [usize], mut i: usize) -> usize {
        while parent[i] != i {
            parent[i] = parent[parent[i]];
            i = parent[i];
        }
        i
    }
    let mut seeded = vec![false; parent.len()];
    for (i, b) in ours.iter().chain(theirs).enumerate() {
        seeded[i] = at_floor(b);
    }
    for (i, a) in ours.iter().enumerate() {
        for (j, b) in theirs.iter().enumerate() {
            if iou(&a.bev(), &b.bev()) > decisions.nms_iou {
                let (ra, rb) = (root(&mut parent, i), root(&mut parent, n + j));
                parent[ra] = rb;
                let tie = (a.score - b.score).abs() <= SCORE_TOL;
                seeded[rb] = seeded[rb] || seeded[ra] || tie;
            }
        }
    }
    let mut group_seeded = vec![false; parent.len()];
    for (i, &seed) in seeded.iter().enumerate() {
        let r = root(&mut parent, i);
        group_seeded[r] |= seed;
    }
    let mut ok = |i: usize, b: &ScoredBox, other: &[ScoredBox]| {
        let r = root(&mut parent, i);
        at_floor(b) || (group_seeded[r] && proposed(b, other))
    };
    let ours_ok = ours
        .iter()
        .enumerate()
        .map(|(i, b)| ok(i, b, sets.1.candidates))
        .collect();
    let theirs_ok = theirs
        .iter()
        .enumerate()
        .map(|(j, b)| ok(n + j, b, sets.0.candidates))
        .collect();
    (ours_ok, theirs_ok)
}

/// Compares the kept boxes of two pipelines that ran with the same `decisions`.
///
/// Matches greedily by descending IoU, each box at most once, pairs below
/// [`MATCH_IOU`] never. Greedy is exact here: at IoU ≥ 0.99 a box can overlap
/// another candidate that much only if NMS let two near-duplicates through.
///
/// An unmatched box is ambiguous, and does not fail the stage, when a score difference
/// within [`SCORE_TOL`] could have decided its fate: its score is that close to the floor
/// (the threshold, or the lowest candidate of a list the top-k cut filled), or it was
/// among the other side's candidates and is linked, through unmatched boxes of the two
/// sides overlapping above `nms_iou`, to a box that close to the floor or to such an
/// overlapping pair whose scores are that close.
///
/// Never fails: every difference is in the report. Computes the IoU of every pair of
/// kept boxes, and of every unmatched box with the other side's unmatched boxes and
/// candidates: quadratic in the box counts, which NMS keeps small.
pub fn compare_detections(
    ours_sets: BoxSets,
    reference_sets: BoxSets,
    decisions: &Decisions,
) -> DetectionsReport {
    let (ours, reference) = (ours_sets.kept, reference_sets.kept);
    let mut pairs: Vec<(f64, usize, usize)> = Vec::new();
    for (i, a) in ours.iter().enumerate() {
        for (j, b) in reference.iter().enumerate() {
            let v = iou(&a.bev(), &b.bev());
            if v >= MATCH_IOU {
                pairs.push((v, i, j));
            }
        }
    }
    pairs.sort_by(|p, q| q.0.total_cmp(&p.0).then(p.1.cmp(&q.1)).then(p.2.cmp(&q.2)));
    let (mut used_ours, mut used_ref) = (vec![false; ours.len()], vec![false; reference.len()]);
    let mut report = DetectionsReport {
        ours: ours.len(),
        reference: reference.len(),
        matched: 0,
        worst_iou: 1.0,
        max_score_diff: 0.0,
        max_centre_diff_m: 0.0,
        ambiguous_ours: 0,
        ambiguous_reference: 0,
        unexplained_ours: Vec::new(),
        unexplained_reference: Vec::new(),
        ok: false,
    };
    for (v, i, j) in pairs {
        if used_ours[i] || used_ref[j] {
            continue;
        }
        used_ours[i] = true;
        used_ref[j] = true;
        report.matched += 1;
        report.worst_iou = report.worst_iou.min(v);
        report.max_score_diff = report
            .max_score_diff
            .max((ours[i].score - reference[j].score).abs());
        let (a, b) = (ours[i].bbox, reference[j].bbox);
        report.max_centre_diff_m = report.max_centre_diff_m.max((a.x - b.x).hypot(a.y - b.y));
    }
    let unmatched = |boxes: &'_ [ScoredBox], used: &[bool]| -> Vec<ScoredBox> {
        boxes
            .iter()
            .zip(used)
            .filter(|(_, &u)| !u)
            .map(|(b, _)| *b)
            .collect()
    };
    let (lone_ours, lone_ref) = (unmatched(ours, &used_ours), unmatched(reference, &used_ref));
    let (ours_ok, ref_ok) = explain(
        &lone_ours,
        &lone_ref,
        (ours_sets, reference_sets),
        decisions,
    );
    let keep_unexplained = |lone: Vec<ScoredBox>, ok: Vec<bool>| -> Vec<ScoredBox> {
        lone.into_iter()
            .zip(ok)
            .filter(|(_, ok)| !ok)
            .map(|(b, _)| b)
            .collect()
    };
    let bad_ours = keep_unexplained(lone_ours.clone(), ours_ok);
    let bad_ref = keep_unexplained(lone_ref.clone(), ref_ok);
    report.ambiguous_ours = lone_ours.len() - bad_ours.len();
    report.ambiguous_reference = lone_ref.len() - bad_ref.len();
    report.ok = bad_ours.is_empty()
        && bad_ref.is_empty()
        && report.max_score_diff <= SCORE_TOL
        && report.max_centre_diff_m <= CENTRE_TOL_M;
    report.unexplained_ours = bad_ours.into_iter().take(LISTED_BOXES).collect();
    report.unexplained_reference = bad_ref.into_iter().take(LISTED_BOXES).collect();
    report
}

#[cfg(test)]
mod tests {
    use super::*;

    const DECISIONS: Decisions = Decisions {
        score_threshold: 0.5,
        nms_iou: 0.1,
        pre_nms_top_k: 1000,
    };

    /// Each side proposed the union of both kept sets.
    fn compare(a: &[ScoredBox], b: &[ScoredBox]) -> DetectionsReport {
        let candidates: Vec<ScoredBox> = a.iter().chain(b).copied().collect();
        compare_detections(
            BoxSets {
                kept: a,
                candidates: &candidates,
            },
            BoxSets {
                kept: b,
                candidates: &candidates,
            },
            &DECISIONS,
        )
    }

    fn car(x: f64, y: f64, score: f64) -> ScoredBox {
        ScoredBox::new(
            BevBox {
                x,
                y,
                yaw: 0.3,
                w: 1.6,
                l: 3.9,
            },
            score,
        )
    }

    #[test]
    fn the_same_set_in_another_order_matches() {
        let a = [car(10.0, 0.0, 0.9), car(20.0, 5.0, 0.8)];
        let b = [a[1], a[0]];
        let r = compare(&a, &b);
        assert!(r.ok, "{r:?}");
        assert_eq!(r.matched, 2);
        assert!(r.worst_iou > 1.0 - 1e-12);
    }

    #[test]
    fn a_missing_box_fails_and_is_listed() {
        let a = [car(10.0, 0.0, 0.9), car(20.0, 5.0, 0.8)];
        let r = compare(&a, &a[..1]);
        assert!(!r.ok);
        assert_eq!((r.ours, r.reference, r.matched), (2, 1, 1));
        assert_eq!(r.unexplained_ours, vec![a[1]]);
    }

    #[test]
    fn a_box_moved_by_a_decimetre_is_no_match() {
        // Shifting a 3.9 m box 0.1 m along its length leaves IoU 3.8/4.0 = 0.95.
        let a = [car(10.0, 0.0, 0.9)];
        let b = [ScoredBox::new(
            BevBox {
                x: 10.0 + 0.1 * 0.3f64.cos(),
                y: 0.1 * 0.3f64.sin(),
                yaw: 0.3,
                w: 1.6,
                l: 3.9,
            },
            0.9,
        )];
        let r = compare_detections(
            BoxSets {
                kept: &a,
                candidates: &a,
            },
            BoxSets {
                kept: &b,
                candidates: &b,
            },
            &DECISIONS,
        );
        assert_eq!(r.matched, 0);
        assert!(!r.ok);
    }

    #[test]
    fn score_and_centre_tolerances_are_applied() {
        let a = [car(10.0, 0.0, 0.9)];
        assert!(compare(&a, &[car(10.0, 0.0, 0.9 + 1e-4)]).ok);
        assert!(!compare(&a, &[car(10.0, 0.0, 0.9 + 1e-3)]).ok);
        let r = compare(&a, &[car(10.0, 0.002, 0.9)]);
        assert_eq!(r.matched, 1, "2 mm still overlaps at IoU > 0.99");
        assert!(!r.ok, "but is past the 1 mm centre tolerance");
    }

    #[test]
    fn empty_sets_agree() {
        assert!(compare(&[], &[]).ok);
    }

    #[test]
    fn a_box_at_the_threshold_may_be_on_one_side_only() {
        let a = [car(10.0, 0.0, 0.9), car(20.0, 5.0, 0.5 + 5e-5)];
        let r = compare(&a, &a[..1]);
        assert!(r.ok, "{r:?}");
        assert_eq!(r.ambiguous_ours, 1);
    }

    #[test]
    fn a_box_at_a_full_top_k_cut_may_be_on_one_side_only() {
        let decisions = Decisions {
            pre_nms_top_k: 2,
            ..DECISIONS
        };
        let (a, b, c) = (
            car(10.0, 0.0, 0.9),
            car(20.0, 5.0, 0.7),
            car(30.0, 5.0, 0.7 + 1e-6),
        );
        let r = compare_detections(
            BoxSets {
                kept: &[a, b],
                candidates: &[a, b],
            },
            BoxSets {
                kept: &[a, c],
                candidates: &[a, c],
            },
            &decisions,
        );
        assert!(r.ok, "{r:?}");
        let r = compare_detections(
            BoxSets {
                kept: &[a, b],
                candidates: &[a, b],
            },
            BoxSets {
                kept: &[a, c],
                candidates: &[a, c],
            },
            &DECISIONS,
        );
        assert!(!r.ok, "with room for more candidates, 0.7 is no threshold");
    }

    #[test]
    fn a_tie_between_overlapping_boxes_may_go_either_way() {
        // Two cars 1 m apart along their length (IoU 2.9/4.9 > 0.1) with scores 1e-6
        // apart: one pipeline keeps the first, the other the second.
        let (first, second) = (
            car(10.0, 0.0, 0.8),
            car(10.0 + 0.3f64.cos(), 0.3f64.sin(), 0.8 + 1e-6),
        );
        let r = compare(&[first], &[second]);
        assert!(r.ok, "{r:?}");
        assert_eq!((r.ambiguous_ours, r.ambiguous_reference), (1, 1));
        // The same pair with clearly different scores is a real difference.
        let r = compare(&[first], &[car(10.0 + 0.3f64.cos(), 0.3f64.sin(), 0.7)]);
        assert!(!r.ok);
        // And so is a tie with a box the other side never proposed.
        let only = |b: &ScoredBox| vec![*b];
        let r = compare_detections(
            BoxSets {
                kept: &[first],
                candidates: &only(&first),
            },
            BoxSets {
                kept: &[second],
                candidates: &only(&second),
            },
            &DECISIONS,
        );
        assert!(!r.ok);
    }

    #[test]
    fn a_flipped_tie_may_cascade_through_nms() {
        // A, B, C 2.5 m apart along x (neighbours overlap, A and C do not). Ours ranks
        // B first and keeps only B; the reference ranks A a hair above B, keeps A, and
        // so keeps C too, which B suppressed in ours.
        let at = |x: f64, score: f64| {
            ScoredBox::new(
                BevBox {
                    x,
                    y: 0.0,
                    yaw: 0.0,
                    w: 1.6,
                    l: 3.9,
                },
                score,
            )
        };
        let (b, c) = (at(12.5, 0.8 + 1e-6), at(15.0, 0.6));
        let (a_ours, a_ref) = (at(10.0, 0.8), at(10.0, 0.8 + 2e-6));
        let r = compare_detections(
            BoxSets {
                kept: &[b],
                candidates: &[b, a_ours, c],
            },
            BoxSets {
                kept: &[a_ref, c],
                candidates: &[a_ref, b, c],
            },
            &DECISIONS,
        );
        assert!(r.ok, "{r:?}");
        assert_eq!((r.ambiguous_ours, r.ambiguous_reference), (1, 2));
        // C alone in the reference, with no tie to start the cascade, is a real difference.
        let r = compare_detections(
            BoxSets {
                kept: &[b],
                candidates: &[b, c],
            },
            BoxSets {
                kept: &[b, c],
                candidates: &[b, c],
            },
            &DECISIONS,
        );
        assert!(!r.ok);
    }
}
