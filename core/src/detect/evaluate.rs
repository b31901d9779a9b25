//! Detection against rendered truth (SPEC §9): recall of visible markers and
//! wrong labels.

use serde::{Deserialize, Serialize};

use super::Candidate;
use crate::model::Joint;
use crate::render::MarkerTruth;

/// Counts over one or more frames.
#[derive(Copy, Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct DetectionScore {
    pub frames: usize,
    /// Truth markers with at least the minimum visible area.
    pub visible: usize,
    /// Of those, how many a correctly labelled candidate found.
    pub found: usize,
    /// Candidates reported.
    pub candidates: usize,
    /// Candidates whose label does not match a visible marker where they lie.
    pub wrong: usize,
    /// Visible and found markers by kind.
    #[serde(default)]
    pub by_kind: KindCounts,
}

/// Visible and found markers of each kind.
#[derive(Copy, Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct KindCounts {
    /// The discs on the back of the palm (MCPs, the thumb's CMC).
    pub disc: [usize; 2],
    /// The rings round the finger joints.
    pub ring: [usize; 2],
    /// The fingertip caps.
    pub cap: [usize; 2],
    pub wrist: [usize; 2],
}

impl KindCounts {
    fn of(&mut self, joint: Joint) -> &mut [usize; 2] {
        match joint.segment() {
            None => &mut self.wrist,
            Some(0) => &mut self.disc,
            Some(3) => &mut self.cap,
            Some(_) => &mut self.ring,
        }
    }

    fn add(&mut self, other: &KindCounts) {
        for (a, b) in [
            (&mut self.disc, other.disc),
            (&mut self.ring, other.ring),
            (&mut self.cap, other.cap),
            (&mut self.wrist, other.wrist),
        ] {
            a[0] += b[0];
            a[1] += b[1];
        }
    }
}

impl DetectionScore {
    /// Share of visible markers found.
    pub fn recall(&self) -> f64 {
        self.found as f64 / self.visible.max(1) as f64
    }

    /// Wrong labels per frame.
    pub fn wrong_per_frame(&self) -> f64 {
        self.wrong as f64 / self.frames.max(1) as f64
    }

    /// Adds another frame's counts.
    pub fn add(&mut self, other: &DetectionScore) {
        self.frames += other.frames;
        self.visible += other.visible;
        self.found += other.found;
        self.candidates += other.candidates;
        self.wrong += other.wrong;
        self.by_kind.add(&other.by_kind);
    }
}

/// How far a candidate may lie from a marker's visible centre and still be
/// that marker: the marker's own size, at least `MIN_MATCH_PX`.
const MIN_MATCH_PX: f64 = 4.0;

fn matches(c: &Candidate, t: &MarkerTruth) -> bool {
    let label_ok = match (c.marker.joint, c.marker.finger) {
        (Some(j), _) => j == t.joint,
        (None, Some(f)) => t.joint.finger() == Some(f),
        (None, None) => false,
    };
    let Some([x, y]) = t.centroid else {
        return false;
    };
    let radius = (t.area as f64).sqrt().max(MIN_MATCH_PX);
    label_ok && (c.marker.x - x).hypot(c.marker.y - y) <= radius
}

/// Scores one frame's candidates against its truth; only markers of at
/// least `min_area` visible pixels count toward recall.
pub fn score_frame(
    candidates: &[Candidate],
    truth: &[MarkerTruth],
    min_area: u32,
) -> DetectionScore {
    let visible: Vec<&MarkerTruth> = truth.iter().filter(|t| t.area >= min_area).collect();
    let mut by_kind = KindCounts::default();
    let mut found = 0;
    for t in &visible {
        let seen = candidates.iter().any(|c| matches(c, t));
        let kind = by_kind.of(t.joint);
        kind[0] += 1;
        kind[1] += usize::from(seen);
        found += usize::from(seen);
    }
    let wrong = candidates
        .iter()
        .filter(|c| !truth.iter().any(|t| matches(c, t)))
        .count();
    DetectionScore {
        frames: 1,
        visible: visible.len(),
        found,
        candidates: candidates.len(),
        wrong,
        by_kind,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sequence::Marker;

    fn truth(joint: Joint, area: u32, at: [f64; 2]) -> MarkerTruth {
        MarkerTruth {
            joint,
            area,
            centroid: Some(at),
            projected: at,
        }
    }

    fn candidate(joint: Joint, at: [f64; 2]) -> Candidate {
        Candidate {
            marker: Marker {
                joint: Some(joint),
                finger: None,
                x: at[0],
                y: at[1],
                score: None,
            },
            area: 30,
        }
    }

    #[test]
    fn recall_is_counted_by_the_kind_of_marker_seen() {
        let truths = [
            truth(Joint::Wrist, 200, [100.0, 100.0]),
            truth(Joint::IndexMcp, 80, [200.0, 100.0]),
            truth(Joint::IndexPip, 40, [200.0, 150.0]),
            truth(Joint::IndexTip, 30, [200.0, 220.0]),
            truth(Joint::MiddleTip, 30, [260.0, 220.0]),
            // Too small to count toward recall.
            truth(Joint::MiddlePip, 5, [260.0, 150.0]),
        ];
        let candidates = [
            candidate(Joint::Wrist, [101.0, 99.0]),
            candidate(Joint::IndexPip, [201.0, 151.0]),
            candidate(Joint::IndexTip, [200.0, 221.0]),
            // The right label far from its marker, and a wrong label on one.
            candidate(Joint::IndexMcp, [400.0, 400.0]),
            candidate(Joint::RingTip, [260.0, 220.0]),
        ];
        let score = score_frame(&candidates, &truths, 20);
        let k = score.by_kind;
        assert_eq!(
            (k.wrist, k.disc, k.ring, k.cap),
            ([1, 1], [1, 0], [1, 1], [2, 1])
        );
        assert_eq!((score.visible, score.found, score.wrong), (5, 3, 2));
        let mut total = score;
        total.add(&score);
        assert_eq!((total.by_kind.cap, total.frames), ([4, 2], 2));
    }
}
