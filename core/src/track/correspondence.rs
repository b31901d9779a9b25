//! Correspondence for markers that name only their finger (the simple glove,
//! SPEC §6). Per finger, every assignment of its candidates onto the points
//! the glove marks on it is scored by the distances to the predicted
//! projections; when no assignment clearly wins, tentative fits of that
//! finger alone (its four angles and the six global parameters, the other
//! fingers held) decide. The chosen candidates then become ordinary
//! per-point candidates, so the rest of the tracker treats both gloves alike.

use nalgebra::{Matrix3, Vector2, Vector3};

use super::{Outcome, Tracker, start};
use crate::descriptor::{AssignedMarker, FingerCorrespondence};
use crate::fit::{ActiveSet, FitResult, Prior, Problem, RIGID, Targets};
use crate::model::{ANGLES, Finger, Joint, NUM_JOINTS, Pose};

/// Candidates per finger beyond which the rest are ignored (by score).
pub const MAX_FINGER_CANDIDATES: usize = 6;

/// Most marked points on one finger (MCP, PIP, DIP, tip).
const MAX_FINGER_POINTS: usize = 4;

/// Assignments kept per finger, best first: the chosen one and the
/// alternatives a tentative fit may try (every ordering of three points).
const RANKED: usize = 6;

/// Palm points a frame with finger-labelled candidates needs before a
/// troubled fit may restart elsewhere.
pub(super) const MIN_PALM_ANCHORS: usize = 3;

/// Slot value for a point that takes no candidate.
const NO_CANDIDATE: u8 = u8::MAX;

/// The candidates that name one finger.
#[derive(Clone, Copy, Debug)]
pub(super) struct FingerCandidates {
    uv: [Vector2<f64>; MAX_FINGER_CANDIDATES],
    score: [f64; MAX_FINGER_CANDIDATES],
    /// Position of each candidate among the frame's observations.
    marker: [usize; MAX_FINGER_CANDIDATES],
    count: usize,
}

impl Default for FingerCandidates {
    fn default() -> Self {
        FingerCandidates {
            uv: [Vector2::zeros(); MAX_FINGER_CANDIDATES],
            score: [0.0; MAX_FINGER_CANDIDATES],
            marker: [0; MAX_FINGER_CANDIDATES],
            count: 0,
        }
    }
}

impl FingerCandidates {
    /// Adds a candidate; when full, it replaces the lowest-scored one if it scores higher.
    pub fn push(&mut self, uv: Vector2<f64>, score: f64, marker: usize) {
        let slot = if self.count < MAX_FINGER_CANDIDATES {
            self.count += 1;
            self.count - 1
        } else {
            match (0..self.count).min_by(|&a, &b| self.score[a].total_cmp(&self.score[b])) {
                Some(worst) if self.score[worst] < score => worst,
                _ => return,
            }
        };
        self.uv[slot] = uv;
        self.score[slot] = score;
        self.marker[slot] = marker;
    }

    pub fn clear(&mut self) {
        self.count = 0;
    }

    pub fn is_empty(&self) -> bool {
        self.count == 0
    }
}

/// The points the glove marks on one finger, palm outward.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub(super) struct FingerPoints {
    joints: [usize; MAX_FINGER_POINTS],
    count: usize,
}

impl FingerPoints {
    pub fn of(finger: Finger, marked: &[bool; NUM_JOINTS]) -> FingerPoints {
        let mut points = FingerPoints::default();
        for j in finger.joints().map(|j| j.index()) {
            if marked[j] {
                points.joints[points.count] = j;
                points.count += 1;
            }
        }
        points
    }

    fn joints(&self) -> &[usize] {
        &self.joints[..self.count]
    }
}

/// Which candidate each marked point takes, palm outward.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) struct Assignment {
    slots: [u8; MAX_FINGER_POINTS],
}

impl Default for Assignment {
    fn default() -> Self {
        Assignment {
            slots: [NO_CANDIDATE; MAX_FINGER_POINTS],
        }
    }
}

impl Assignment {
    /// The candidate of point slot `k`.
    fn candidate(&self, k: usize) -> Option<usize> {
        (self.slots[k] != NO_CANDIDATE).then_some(self.slots[k] as usize)
    }

    /// Points left without a candidate while a point farther out takes one.
    fn gaps(&self) -> usize {
        (0..MAX_FINGER_POINTS)
            .filter(|&k| {
                self.candidate(k).is_none()
                    && (k + 1..MAX_FINGER_POINTS).any(|j| self.candidate(j).is_some())
            })
            .count()
    }
}

/// The best few assignments of one finger, each with its summed squared
/// distance to the projections (pixels²), best first.
#[derive(Clone, Copy, Debug, Default)]
pub(super) struct Ranking {
    entries: [(Assignment, f64); RANKED],
    count: usize,
    /// Most candidates an assignment can place.
    most: usize,
}

impl Ranking {
    /// Candidates assignment `r` leaves out beyond those the counts force.
    fn leaves_out(&self, r: usize) -> usize {
        let a = &self.entries[r].0;
        self.most
            - (0..MAX_FINGER_POINTS)
                .filter(|k| a.candidate(*k).is_some())
                .count()
    }

    fn best(&self) -> Option<(Assignment, f64)> {
        (self.count > 0).then(|| self.entries[0])
    }

    fn offer(&mut self, assignment: Assignment, score: f64) {
        let at = self.entries[..self.count]
            .iter()
            .position(|(_, s)| score < *s)
            .unwrap_or(self.count);
        if at >= RANKED {
            return;
        }
        let end = self.count.min(RANKED - 1);
        self.entries.copy_within(at..end, at + 1);
        self.entries[at] = (assignment, score);
        self.count = (self.count + 1).min(RANKED);
    }

    /// How much farther the runner-up lies than the best, pixels.
    fn margin_px(&self) -> Option<f64> {
        (self.count > 1).then(|| self.entries[1].1.sqrt() - self.entries[0].1.sqrt())
    }
}

/// Every assignment of `candidates` onto `points` that places as many
/// candidates as it can — or, with `leave_out_px`, also one fewer — ranked
/// by the summed squared distance of each placed candidate to its point's
/// projection, plus `leave_out_px`² for a candidate left out beyond the
/// count. (Leaving one out is never decided by the distances alone: see
/// [`Ranking::leaves_out`].) No candidate goes to a point whose projection
/// is farther than `gate_px`, so a finger-coloured blob far from the finger
/// is not forced onto it because the counts allow.
pub(super) fn rank(
    points: &FingerPoints,
    candidates: &FingerCandidates,
    projected: &[Vector2<f64>; NUM_JOINTS],
    leave_out_px: Option<f64>,
    gate_px: f64,
) -> Ranking {
    struct Search<'a> {
        points: &'a FingerPoints,
        candidates: &'a FingerCandidates,
        projected: &'a [Vector2<f64>; NUM_JOINTS],
        gate: f64,
        most: usize,
        spare: usize,
        leave_out: f64,
        ranking: Ranking,
    }
    impl Search<'_> {
        /// Squared distance of candidate `c` to point slot `k`, if within the gate.
        fn reach(&self, k: usize, c: usize) -> Option<f64> {
            let d = (self.candidates.uv[c] - self.projected[self.points.joints[k]]).norm_squared();
            (d <= self.gate).then_some(d)
        }
    }
    /// The most candidates any assignment from slot `k` on can place.
    fn placeable(s: &Search, k: usize, used: u32) -> usize {
        if k == s.points.count {
            return 0;
        }
        let mut most = placeable(s, k + 1, used);
        for c in (0..s.candidates.count).filter(|c| used & (1 << c) == 0) {
            if s.reach(k, c).is_some() {
                most = most.max(1 + placeable(s, k + 1, used | 1 << c));
            }
        }
        most
    }
    fn visit(s: &mut Search, k: usize, used: u32, placed: usize, score: f64, a: Assignment) {
        if k == s.points.count {
            if placed + s.spare >= s.most {
                let left_out = (s.most - placed) as f64;
                s.ranking.offer(a, score + left_out * s.leave_out);
            }
            return;
        }
        visit(s, k + 1, used, placed, score, a);
        if placed == s.most {
            return;
        }
        for c in (0..s.candidates.count).filter(|c| used & (1 << c) == 0) {
            let Some(d) = s.reach(k, c) else {
                continue;
            };
            let mut next = a;
            next.slots[k] = c as u8;
            visit(s, k + 1, used | 1 << c, placed + 1, score + d, next);
        }
    }
    let mut search = Search {
        points,
        candidates,
        projected,
        gate: gate_px * gate_px,
        most: 0,
        spare: usize::from(leave_out_px.is_some()),
        leave_out: leave_out_px.map_or(0.0, |px| px * px),
        ranking: Ranking::default(),
    };
    search.most = placeable(&search, 0, 0);
    search.ranking.most = search.most;
    visit(&mut search, 0, 0, 0, 0.0, Assignment::default());
    search.ranking
}

/// Without a prediction: the `palm` candidate (when known) on the point
/// nearest the palm, the others ordered by their distance from `origin`,
/// as an open hand would show them.
pub(super) fn by_reach(
    points: &FingerPoints,
    candidates: &FingerCandidates,
    origin: Vector2<f64>,
    palm: Option<usize>,
) -> Assignment {
    let mut order = [0usize; MAX_FINGER_CANDIDATES];
    for (i, o) in order.iter_mut().enumerate() {
        *o = i;
    }
    let order = &mut order[..candidates.count];
    // The best-scored candidates are placed; spurious ones score lower.
    order.sort_by(|&a, &b| candidates.score[b].total_cmp(&candidates.score[a]));
    let placed = &mut order[..points.count.min(candidates.count)];
    let reach = |c: usize| match palm {
        Some(p) if p == c => f64::NEG_INFINITY,
        _ => (candidates.uv[c] - origin).norm_squared(),
    };
    placed.sort_by(|&a, &b| reach(a).total_cmp(&reach(b)));
    let mut assignment = Assignment::default();
    for (k, &c) in placed.iter().enumerate() {
        assignment.slots[k] = c as u8;
    }
    assignment
}

/// Running sums of a least-squares affine map from palm-plane points (x, z
/// of the hand frame) to pixels.
#[derive(Clone, Copy)]
struct AffineSums {
    normal: Matrix3<f64>,
    u: Vector3<f64>,
    v: Vector3<f64>,
    squares: f64,
}

impl AffineSums {
    fn add(mut self, model: &Vector3<f64>, uv: &Vector2<f64>) -> AffineSums {
        let x = Vector3::new(model.x, model.z, 1.0);
        self.normal += x * x.transpose();
        self.u += x * uv.x;
        self.v += x * uv.y;
        self.squares += uv.norm_squared();
        self
    }

    /// Residual sum of squares of the best affine map (`None` when degenerate).
    fn residual(&self) -> Option<f64> {
        let chol = self.normal.cholesky()?;
        let r = self.squares - self.u.dot(&chol.solve(&self.u)) - self.v.dot(&chol.solve(&self.v));
        Some(r.max(0.0))
    }
}

/// Without a prediction: which candidate of each finger is its palm point
/// (thumb CMC, MCPs). The palm is rigid and nearly flat, so its points
/// (with the wrist) must be one affine image of the model's palm plane:
/// every combination is scored by its affine residual and the best wins.
/// `None` for a finger without a marked palm point or candidate, or when
/// the palm is seen edge-on.
pub(super) fn palm_choice(
    palm: &[Vector3<f64>; 5],
    marked: &[bool; NUM_JOINTS],
    fingers: &[FingerCandidates; 5],
    wrist: Option<Vector2<f64>>,
) -> [Option<usize>; 5] {
    let mut sums = AffineSums {
        normal: Matrix3::zeros(),
        u: Vector3::zeros(),
        v: Vector3::zeros(),
        squares: 0.0,
    };
    if let Some(w) = wrist {
        sums = sums.add(&Vector3::zeros(), &w);
    }
    let open: [bool; 5] = std::array::from_fn(|f| {
        marked[Finger::ALL[f].joints()[0].index()] && !fingers[f].is_empty()
    });
    let points = open.iter().filter(|o| **o).count() + usize::from(wrist.is_some());
    let mut best = (f64::INFINITY, [None; 5]);
    if points < 4 {
        return best.1;
    }
    type Context<'a> = (
        &'a [Vector3<f64>; 5],
        &'a [bool; 5],
        &'a [FingerCandidates; 5],
    );
    fn visit(
        f: usize,
        sums: AffineSums,
        choice: [Option<usize>; 5],
        ctx: Context,
        best: &mut (f64, [Option<usize>; 5]),
    ) {
        let (palm, open, fingers) = ctx;
        if f == 5 {
            if let Some(r) = sums.residual()
                && r < best.0
            {
                *best = (r, choice);
            }
            return;
        }
        if !open[f] {
            return visit(f + 1, sums, choice, ctx, best);
        }
        for c in 0..fingers[f].count {
            let mut next = choice;
            next[f] = Some(c);
            visit(
                f + 1,
                sums.add(&palm[f], &fingers[f].uv[c]),
                next,
                ctx,
                best,
            );
        }
    }
    visit(0, sums, [None; 5], (palm, &open, fingers), &mut best);
    best.1
}

/// Whether `targets` hold enough palm points (wrist, thumb CMC, MCPs) to
/// place the hand without the prediction.
pub(super) fn palm_anchored(targets: &Targets) -> bool {
    Joint::ALL
        .into_iter()
        .filter(|j| j.is_palm() && targets.has(j.index()))
        .count()
        >= MIN_PALM_ANCHORS
}

/// The parameters a tentative fit of one finger may change: the six global
/// ones and the finger's four angles.
fn finger_active(finger: Finger) -> ActiveSet {
    let mut active = RIGID;
    let first = ANGLES + 4 * finger.index();
    active[first..first + 4].fill(true);
    active
}

/// What was decided for one finger this frame.
#[derive(Clone, Copy, Debug, Default)]
pub(super) struct FingerChoice {
    pub assignment: Assignment,
    pub margin_px: Option<f64>,
    pub tentative_fits: u32,
    pub fit_margin: Option<f64>,
}

impl Tracker {
    /// Whether any candidate of this frame names only its finger.
    pub(super) fn has_finger_candidates(&self) -> bool {
        self.scratch.fingers.iter().any(|f| !f.is_empty())
    }

    /// Sorts each finger's candidates onto its marked points by the
    /// distances to `pose`'s projections; tentative fits (from `pose`, with
    /// `prior`) decide where no assignment clearly wins — or, when
    /// `thorough`, for every finger with a choice, over all its ranked
    /// assignments. The chosen candidates become the points' candidate
    /// lists. Returns the fits run.
    pub(super) fn resolve_fingers(
        &mut self,
        pose: &Pose,
        prior: Option<&Prior>,
        thorough: bool,
    ) -> u32 {
        let projected = self.project_all(pose);
        let leave_out_px = self.leave_out_px(pose);
        let gate_px = self.gate_px(pose);
        let mut rankings = [Ranking::default(); 5];
        for f in Finger::ALL {
            let points = FingerPoints::of(f, &self.marked);
            rankings[f.index()] = rank(
                &points,
                &self.scratch.fingers[f.index()],
                &projected,
                leave_out_px,
                gate_px,
            );
            let choice = &mut self.scratch.finger_choices[f.index()];
            *choice = FingerChoice {
                assignment: rankings[f.index()].best().map(|b| b.0).unwrap_or_default(),
                margin_px: rankings[f.index()].margin_px(),
                ..FingerChoice::default()
            };
        }
        self.apply_finger_choices();
        let mut fits = 0;
        for f in Finger::ALL {
            let ranking = &rankings[f.index()];
            if ranking.count < 2 || (!thorough && self.clearly_wins(ranking)) {
                continue;
            }
            fits += self.decide_by_fits(f, ranking, pose, prior, thorough);
        }
        fits
    }

    /// With [`super::CorrespondenceConfig::leave_out_spurious`], the distance
    /// beyond which a candidate may be left out: the outlier distance, in
    /// pixels at the hand.
    fn leave_out_px(&self, pose: &Pose) -> Option<f64> {
        let c = &self.config.correspondence;
        c.leave_out_spurious
            .then(|| c.outlier_mm / self.mm_per_px(pose))
    }

    /// How far from a point's projection a candidate may be and still take
    /// it: [`super::CorrespondenceConfig::gate_mm`], in pixels at the hand
    /// (unbounded when that is not positive).
    fn gate_px(&self, pose: &Pose) -> f64 {
        match self.config.correspondence.gate_mm {
            mm if mm > 0.0 => mm / self.mm_per_px(pose),
            _ => f64::INFINITY,
        }
    }

    /// [`super::CorrespondenceConfig::skipped_point_cost`].
    fn gap_cost(&self) -> f64 {
        self.config.correspondence.skipped_point_cost
    }

    /// The fit cost of leaving one candidate out: what a marker at the
    /// outlier distance costs.
    fn leave_out_cost(&self, pose: &Pose) -> f64 {
        let sigma = self.scratch.fit_config.marker_sigma_px;
        let s = (self.leave_out_px(pose).unwrap_or(0.0) / sigma).powi(2);
        0.5 * self.scratch.fit_config.robust_loss.apply(s).0
    }

    /// Whether the best assignment beats the runner-up by the configured
    /// ratio and offset (the same test as for labelled candidates). Leaving
    /// a candidate out is for the fit to judge, never the distances alone.
    fn clearly_wins(&self, ranking: &Ranking) -> bool {
        if ranking.leaves_out(0) > 0 || self.gap_cost() > 0.0 && ranking.entries[0].0.gaps() > 0 {
            return false;
        }
        let c = &self.config.correspondence;
        let best = ranking.entries[0].1.sqrt();
        let next = ranking.entries[1].1.sqrt();
        next >= c.ambiguity_ratio * best + c.ambiguity_px
    }

    /// Tentative fits of finger `f` alone, one per close assignment; the
    /// lowest total cost wins.
    fn decide_by_fits(
        &mut self,
        f: Finger,
        ranking: &Ranking,
        pose: &Pose,
        prior: Option<&Prior>,
        thorough: bool,
    ) -> u32 {
        let active = finger_active(f);
        let leave_out_cost = self.leave_out_cost(pose);
        let c = &self.config.correspondence;
        let limit = c.ambiguity_ratio * ranking.entries[0].1.sqrt() + c.ambiguity_px;
        let gap_cost = self.gap_cost();
        // A best that leaves a point empty inside the finger is weighed against all.
        let thorough = thorough || gap_cost > 0.0 && ranking.entries[0].0.gaps() > 0;
        let mut costs = [f64::INFINITY; RANKED];
        let mut fits = 0;
        for (r, (assignment, score)) in ranking.entries[..ranking.count].iter().enumerate() {
            if r > 0 && (!thorough && score.sqrt() >= limit || !self.can_fit()) {
                break;
            }
            self.scratch.finger_choices[f.index()].assignment = *assignment;
            self.apply_finger_choices();
            let targets = self.choose(Some(&self.project_all(pose)));
            let fit = self.fit_masked(&targets, prior, pose, &active);
            fits += 1;
            costs[r] = fit.cost.total()
                + ranking.leaves_out(r) as f64 * leave_out_cost
                + assignment.gaps() as f64 * gap_cost
                + self.hidden_contradictions(f, &targets, &fit.pose);
        }
        let (winner, cost) = costs
            .iter()
            .copied()
            .enumerate()
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .unwrap_or((0, 0.0));
        let runner_up = costs
            .iter()
            .enumerate()
            .filter(|(r, c)| *r != winner && c.is_finite())
            .map(|(_, c)| *c)
            .min_by(f64::total_cmp);
        let choice = &mut self.scratch.finger_choices[f.index()];
        choice.assignment = ranking.entries[winner].0;
        choice.tentative_fits = fits;
        choice.fit_margin = runner_up.map(|r| r - cost);
        self.apply_finger_choices();
        fits
    }

    /// The cost of the finger's marked points that have no candidate but
    /// that `pose` would show (as [`Tracker::explain_hidden`] weighs them):
    /// with a point hidden, whether the one seen is the PIP or the tip is
    /// often for the occlusion to tell.
    fn hidden_contradictions(&self, f: Finger, targets: &Targets, pose: &Pose) -> f64 {
        let weight = self.config.correspondence.hidden_weight;
        let mut asked = [false; NUM_JOINTS];
        for j in f.joints().map(|j| j.index()) {
            asked[j] = self.marked[j] && !targets.has(j);
        }
        if weight <= 0.0 || !asked.iter().any(|a| *a) {
            return 0.0;
        }
        let shown = self.visible_markers(pose, &asked);
        weight * shown.iter().filter(|v| **v).count() as f64
    }

    fn fit_masked(
        &mut self,
        targets: &Targets,
        prior: Option<&Prior>,
        start: &Pose,
        active: &ActiveSet,
    ) -> FitResult {
        let problem = Problem {
            hand: &self.hand,
            camera: &self.camera,
            markers: &self.marker_model,
            targets,
            prior,
            active,
        };
        self.scratch
            .fitter
            .fit(&self.scratch.fit_config, &problem, start)
    }

    /// Without a prediction: each finger's candidates by their distance
    /// from the wrist (or, with no wrist marker, from their common centre).
    pub(super) fn assign_by_reach(&mut self) {
        let s = &self.scratch;
        let wrist = (s.counts[0] > 0).then(|| s.candidates[0][0].0);
        let origin = wrist.unwrap_or_else(|| {
            let (mut sum, mut n) = (Vector2::zeros(), 0.0);
            for f in &s.fingers {
                for uv in &f.uv[..f.count] {
                    sum += uv;
                    n += 1.0;
                }
            }
            sum / f64::max(n, 1.0)
        });
        let palm = palm_choice(&self.hand.palm, &self.marked, &s.fingers, wrist);
        for f in Finger::ALL {
            let points = FingerPoints::of(f, &self.marked);
            let candidates = &self.scratch.fingers[f.index()];
            // Past the palm point the finger reaches outward from it.
            let from = palm[f.index()].map_or(origin, |c| candidates.uv[c]);
            self.scratch.finger_choices[f.index()] = FingerChoice {
                assignment: by_reach(&points, candidates, from, palm[f.index()]),
                ..FingerChoice::default()
            };
        }
        self.apply_finger_choices();
    }

    /// Whether a troubled frame may sort its finger candidates afresh.
    /// They anchor the hand's place only through the palm (wrist, thumb
    /// CMC, MCPs): with fewer than three palm points many hands explain the
    /// few finger markers, and the prediction is the better guide.
    pub(super) fn may_reconsider_fingers(&self, targets: &Targets) -> bool {
        self.has_finger_candidates() && palm_anchored(targets)
    }

    /// On trouble the correspondence may be what is wrong (after a wrong
    /// frame the prediction is): sort the candidates afresh as on a first
    /// frame — palm first, a fit from scratch, tentative fits of every
    /// finger — and keep that when it explains the markers clearly better.
    pub(super) fn reconsider_fingers(&mut self, outcome: &mut Outcome) {
        let score = |f: &FitResult| f.cost.markers + f.cost.strain;
        let kept = self.scratch.finger_choices;
        self.assign_by_reach();
        let mut targets = self.choose(None);
        // Only a search this frame can pay for in full: a finger's
        // candidates sorted afresh hold for this frame alone.
        let Some(mut fit) = self.advance(&mut start::Search::default(), &targets) else {
            self.restore_finger_choices(&kept);
            return;
        };
        outcome.refits += 1 + self.resolve_fingers(&fit.pose, None, true);
        let again = self.choose(Some(&self.project_all(&fit.pose)));
        if again != targets {
            fit = self.fit(&again, None, &fit.pose);
            outcome.refits += 1;
            targets = again;
        }
        let mut refits = 0;
        self.refine_fingers(&mut targets, &mut fit, None, &mut refits);
        outcome.refits += refits;
        let here = score(&outcome.fit);
        let margin = self.config.status.recovery_margin * here.max(1.0);
        if score(&fit) < here - margin && !self.misfit(&fit) {
            outcome.fit = fit;
            outcome.targets = targets;
            outcome.restarted = true;
        } else {
            self.restore_finger_choices(&kept);
        }
    }

    /// Re-sorts each finger by the distances to a fitted pose (no tentative
    /// fits); whether any finger's assignment changed.
    pub(super) fn reassign_fingers(&mut self, pose: &Pose) -> bool {
        let projected = self.project_all(pose);
        let mut changed = false;
        for f in Finger::ALL {
            let points = FingerPoints::of(f, &self.marked);
            let ranking = rank(
                &points,
                &self.scratch.fingers[f.index()],
                &projected,
                self.leave_out_px(pose),
                self.gate_px(pose),
            );
            let Some((best, _)) = ranking.best() else {
                continue;
            };
            let choice = &mut self.scratch.finger_choices[f.index()];
            if choice.assignment != best {
                choice.assignment = best;
                choice.margin_px = ranking.margin_px();
                choice.tentative_fits = 0;
                choice.fit_margin = None;
                changed = true;
            }
        }
        if changed {
            self.apply_finger_choices();
        }
        changed
    }

    /// Sets a choice back (after a reassignment that did not pay).
    pub(super) fn restore_finger_choices(&mut self, choices: &[FingerChoice; 5]) {
        self.scratch.finger_choices = *choices;
        self.apply_finger_choices();
    }

    /// The points' candidate lists: the labelled candidates, plus the one
    /// each finger's choice places on the point.
    fn apply_finger_choices(&mut self) {
        let s = &mut self.scratch;
        s.counts = s.labelled_counts;
        for f in Finger::ALL {
            let points = FingerPoints::of(f, &self.marked);
            let candidates = &s.fingers[f.index()];
            let choice = &s.finger_choices[f.index()];
            for (k, &j) in points.joints().iter().enumerate() {
                let Some(c) = choice.assignment.candidate(k) else {
                    continue;
                };
                if s.counts[j] < s.candidates[j].len() {
                    s.candidates[j][s.counts[j]] = (candidates.uv[c], candidates.score[c]);
                    s.counts[j] += 1;
                }
            }
        }
    }

    /// The descriptor's view of this frame's choices.
    pub(super) fn describe_fingers(&self) -> Vec<FingerCorrespondence> {
        let s = &self.scratch;
        Finger::ALL
            .into_iter()
            .filter(|f| !s.fingers[f.index()].is_empty())
            .map(|f| {
                let candidates = &s.fingers[f.index()];
                let choice = &s.finger_choices[f.index()];
                let points = FingerPoints::of(f, &self.marked);
                let assigned = points
                    .joints()
                    .iter()
                    .enumerate()
                    .map(|(k, &j)| AssignedMarker {
                        joint: Joint::ALL[j],
                        marker: choice.assignment.candidate(k).map(|c| candidates.marker[c]),
                    })
                    .collect();
                let spurious = (0..candidates.count)
                    .filter(|c| {
                        !(0..points.count).any(|k| choice.assignment.candidate(k) == Some(*c))
                    })
                    .map(|c| candidates.marker[c])
                    .collect();
                FingerCorrespondence {
                    finger: f,
                    assigned,
                    spurious,
                    margin_px: choice.margin_px,
                    tentative_fits: choice.tentative_fits,
                    fit_margin: choice.fit_margin,
                }
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::Joint;

    fn candidates(points: &[(f64, f64)]) -> FingerCandidates {
        let mut c = FingerCandidates::default();
        for (i, &(u, v)) in points.iter().enumerate() {
            c.push(Vector2::new(u, v), 1.0, i);
        }
        c
    }

    fn projected_index_finger(points: [(f64, f64); 3]) -> [Vector2<f64>; NUM_JOINTS] {
        let mut p = [Vector2::new(-1e3, -1e3); NUM_JOINTS];
        for (j, (u, v)) in [Joint::IndexMcp, Joint::IndexPip, Joint::IndexTip]
            .into_iter()
            .zip(points)
        {
            p[j.index()] = Vector2::new(u, v);
        }
        p
    }

    fn simple_marks() -> [bool; NUM_JOINTS] {
        std::array::from_fn(|j| Joint::ALL[j].segment() != Some(2))
    }

    #[test]
    fn the_assignment_nearest_the_prediction_ranks_first_whatever_the_candidate_order() {
        let points = FingerPoints::of(Finger::Index, &simple_marks());
        let projected = projected_index_finger([(100.0, 100.0), (100.0, 60.0), (100.0, 30.0)]);
        let c = candidates(&[(101.0, 31.0), (99.0, 101.0), (100.0, 62.0)]);
        let ranking = rank(&points, &c, &projected, Some(20.0), f64::INFINITY);
        let (best, score) = ranking.best().unwrap();
        assert_eq!(best.slots[..3], [1, 2, 0]);
        assert!((score - (1.0 + 1.0 + 4.0 + 1.0 + 1.0)).abs() < 1e-9);
        assert!(ranking.margin_px().unwrap() > 10.0);
        assert_eq!(ranking.count, RANKED);
    }

    #[test]
    fn a_spurious_candidate_is_left_out_and_a_missing_point_left_empty() {
        let points = FingerPoints::of(Finger::Index, &simple_marks());
        let projected = projected_index_finger([(100.0, 100.0), (100.0, 60.0), (100.0, 30.0)]);
        let extra = candidates(&[(100.0, 30.0), (160.0, 80.0), (100.0, 100.0), (100.0, 60.0)]);
        let (best, _) = rank(&points, &extra, &projected, Some(20.0), f64::INFINITY)
            .best()
            .unwrap();
        assert_eq!(best.slots[..3], [2, 3, 0]);
        let fewer = candidates(&[(100.0, 31.0), (100.0, 99.0)]);
        let (best, _) = rank(&points, &fewer, &projected, Some(20.0), f64::INFINITY)
            .best()
            .unwrap();
        assert_eq!(best.candidate(0), Some(1));
        assert_eq!(best.candidate(1), None);
        assert_eq!(best.candidate(2), Some(0));
    }

    #[test]
    fn at_most_one_candidate_is_left_out_and_only_the_fit_may_confirm_it() {
        let points = FingerPoints::of(Finger::Index, &simple_marks());
        let projected = projected_index_finger([(100.0, 100.0), (100.0, 60.0), (100.0, 30.0)]);
        let far = candidates(&[(400.0, 400.0), (420.0, 380.0), (100.0, 31.0)]);
        let ranking = rank(&points, &far, &projected, Some(20.0), f64::INFINITY);
        let (best, _) = ranking.best().unwrap();
        let placed = (0..3).filter(|k| best.candidate(*k).is_some()).count();
        assert_eq!(placed, 2);
        assert_eq!(ranking.leaves_out(0), 1);
        let ranking = rank(&points, &far, &projected, None, f64::INFINITY);
        assert_eq!(ranking.leaves_out(0), 0);
    }

    #[test]
    fn a_candidate_beyond_the_gate_is_not_forced_onto_a_point_the_finger_has_to_spare() {
        let points = FingerPoints::of(Finger::Index, &simple_marks());
        let projected = projected_index_finger([(100.0, 100.0), (100.0, 60.0), (100.0, 30.0)]);
        // The tip is hidden; a finger-coloured blob lies 150 px off.
        let c = candidates(&[(100.0, 61.0), (250.0, 100.0), (101.0, 99.0)]);
        let (open, _) = rank(&points, &c, &projected, None, f64::INFINITY)
            .best()
            .unwrap();
        assert!(open.slots[..3].contains(&1), "{:?}", open.slots);
        let gated = rank(&points, &c, &projected, None, 40.0);
        let (best, _) = gated.best().unwrap();
        assert_eq!(best.slots[..3], [2, 0, NO_CANDIDATE]);
        assert_eq!(gated.leaves_out(0), 0);
        // Nothing within reach: nothing placed.
        let far = candidates(&[(400.0, 400.0)]);
        let (none, _) = rank(&points, &far, &projected, None, 40.0).best().unwrap();
        assert!((0..3).all(|k| none.candidate(k).is_none()));
    }

    #[test]
    fn a_point_left_empty_inside_the_finger_counts_as_a_gap_and_one_past_its_end_does_not() {
        let with = |slots: [u8; MAX_FINGER_POINTS]| Assignment { slots }.gaps();
        let n = NO_CANDIDATE;
        assert_eq!(with([0, 1, 2, n]), 0);
        assert_eq!(with([0, 1, n, n]), 0);
        assert_eq!(with([0, n, 1, n]), 1);
        assert_eq!(with([n, n, 0, n]), 2);
        assert_eq!(with([n, 0, n, 1]), 2);
    }

    #[test]
    fn without_a_prediction_candidates_are_placed_outward_from_the_wrist() {
        let points = FingerPoints::of(Finger::Index, &simple_marks());
        let c = candidates(&[(100.0, 30.0), (100.0, 100.0), (100.0, 60.0)]);
        let a = by_reach(&points, &c, Vector2::new(100.0, 200.0), None);
        assert_eq!(a.slots[..3], [1, 2, 0]);
        let a = by_reach(&points, &c, Vector2::new(100.0, 200.0), Some(0));
        assert_eq!(a.slots[..3], [0, 1, 2]);
    }

    #[test]
    fn a_full_finger_list_keeps_its_best_scored_candidates() {
        let mut c = FingerCandidates::default();
        for i in 0..MAX_FINGER_CANDIDATES + 2 {
            c.push(Vector2::new(i as f64, 0.0), 0.1 * (i + 1) as f64, i);
        }
        assert_eq!(c.count, MAX_FINGER_CANDIDATES);
        assert!(!c.marker[..c.count].contains(&0) && !c.marker[..c.count].contains(&1));
    }

    #[test]
    fn four_marked_points_rank_all_twenty_four_orderings() {
        let all = [true; NUM_JOINTS];
        let points = FingerPoints::of(Finger::Ring, &all);
        assert_eq!(points.count, 4);
        let c = candidates(&[(0.0, 0.0), (1.0, 0.0), (2.0, 0.0), (3.0, 0.0)]);
        let mut projected = [Vector2::zeros(); NUM_JOINTS];
        for (k, j) in Finger::Ring.joints().into_iter().enumerate() {
            projected[j.index()] = Vector2::new(3.0 - k as f64, 0.0);
        }
        let (best, score) = rank(&points, &c, &projected, Some(20.0), f64::INFINITY)
            .best()
            .unwrap();
        assert_eq!(best.slots, [3, 2, 1, 0]);
        assert!(score < 1e-12);
    }
}
