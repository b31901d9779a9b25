//! The per-session tracker (SPEC §5.4–§6): prediction, start, correspondence,
//! status and recovery. The only stateful type of the core.

mod config;
mod correspondence;
mod noise;
mod predict;
mod proportions;
mod smooth;
mod start;

pub use config::{
    AngleSmoothingConfig, BudgetConfig, CorrespondenceConfig, DepthSmoothingConfig,
    GloveLearningConfig, PredictionConfig, PredictionModel, ProportionsConfig, StatusConfig,
    TrackerConfig,
};
pub use noise::MarkerErrors;
pub use predict::Motion;
pub use proportions::GloveMeasurement;
pub use smooth::{
    PassFrame, Smoothing, SteadyFrame, combine_frame, combine_passes, reversed_time, steady_frame,
    steady_poses, steady_recording, track_recording, track_recording_and_hand, track_smoothed,
};
pub use start::START_SHAPES;

use std::borrow::Cow;

use nalgebra::{UnitQuaternion, Vector2, Vector3};
use serde::{Deserialize, Serialize};

use crate::camera::Camera;
use crate::descriptor::{Descriptor, Params, PerAngle, Quality, Status, Velocities};
use crate::fit::{ALL_ACTIVE, FitConfig, FitResult, Fitter, Prior, Problem, Targets};
use crate::model::{
    ANGLES, Finger, HandGeometry, Joint, Kinematics, MarkerModel, MarkerWeights, NUM_ANGLES,
    NUM_JOINTS, NUM_PARAMS, Pose, forward_kinematics, visible_among, visible_markers_among,
};
use crate::sequence::{Label, Observation};
use correspondence::{FingerCandidates, FingerChoice, FingerPoints};

/// Flexions (MCP, PIP, DIP) tried for a finger whose unmarked points the
/// fit would show: half curled, curled, a fist and a hook.
const HIDDEN_CURLS: [[f64; 3]; 4] = [
    [0.5, 0.8, 0.5],
    [1.0, 1.2, 0.8],
    [1.5, 1.8, 1.1],
    [0.3, 1.5, 1.0],
];

/// Frames before a finger whose curl did not explain its hidden points is tried again.
const HIDDEN_RETRY_FRAMES: u64 = 5;

/// Standard deviation that stands for "not held" in a motion term, radians or metres.
const UNHELD_SIGMA: f64 = 1e3;

/// Rings seen more end on than this sine (axis against view ray) give no size.
const MIN_RING_SINE: f64 = 0.6;

/// Rings smaller than this, pixels, give no size.
const MIN_RING_AREA_PX: f64 = 20.0;

/// Candidates per point beyond which the rest are ignored (by score).
const MAX_CANDIDATES: usize = 8;

/// Tracks one hand through a stream of frames. Plain data: cheap to create,
/// `Send`, and serialisable so a session can be saved, replayed or moved.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Tracker {
    camera: Camera,
    hand: HandGeometry,
    /// Where on the hand the markers lie (default: on the joints).
    #[serde(default)]
    marker_model: MarkerModel,
    config: TrackerConfig,
    /// Which points carry a marker on the glove (its `markers`): where a
    /// finger's candidates may go, and which unmarked points say anything.
    #[serde(default = "every_point_marked")]
    marked: [bool; NUM_JOINTS],
    /// Frames tracked so far.
    frames: u64,
    /// The motion so far; `None` before the first fit and after a loss.
    motion: Option<Motion>,
    /// The last pose whose status was `tracking`.
    last_good: Option<Pose>,
    /// When each point last had a used marker.
    last_seen: [f64; NUM_JOINTS],
    /// When the hand last had enough markers.
    last_supported: f64,
    /// Per finger, when a curl last failed to explain its unmarked points,
    /// and which of them were unmarked then.
    hidden_tried: [(u64, u8); 5],
    /// Troubled frames still to pass without a search from scratch, and the
    /// wait the last failed search set (see [`StatusConfig::max_search_wait`]).
    #[serde(default)]
    search_wait: (u32, u32),
    /// The search for the hand without a prediction, while it lasts.
    #[serde(default)]
    acquisition: start::Search,
    /// The hand the acquisition found, while frames with the budget to
    /// settle it are still to come, and how many have tried.
    #[serde(default)]
    acquired: Option<(Pose, u32)>,
    /// The search from scratch of a troubled frame, while it lasts.
    #[serde(default)]
    recovery: start::Search,
    /// Running estimate of the marker RMS while tracking, pixels: the
    /// frame's own noise level, against which trouble is judged.
    noise_px: Option<f64>,
    /// Residuals by marker kind gathered toward the next measure of the
    /// marker weights.
    #[serde(default)]
    marker_noise: noise::MarkerNoise,
    /// Keyframes and factors for learning assumed proportions.
    #[serde(default)]
    learning: proportions::ProportionLearning,
    /// Keyframes and factors for learning the glove's dimensions.
    #[serde(default)]
    glove_learning: proportions::GloveLearning,
    /// At each of those keyframes, its rings' detected area over the
    /// marker model's (the median over its rings).
    #[serde(default)]
    ring_areas: Vec<f64>,
    /// Counts the changes of the model part ([`Tracker::model_part`]), so a
    /// saver writes it only when it changed.
    #[serde(skip)]
    model_revision: u64,
    #[serde(skip)]
    scratch: Scratch,
}

/// What a tracker knows of the camera, the hand and the glove: it changes
/// rarely (when the hand's proportions are learned, when a detector places
/// the markers). With [`TrackerState`], a tracker in two parts, so that one
/// saved after every frame need not write the part that did not change.
#[derive(Debug, Serialize, Deserialize)]
pub struct TrackerModel<'a> {
    camera: Cow<'a, Camera>,
    hand: Cow<'a, HandGeometry>,
    marker_model: Cow<'a, MarkerModel>,
    config: Cow<'a, TrackerConfig>,
    marked: [bool; NUM_JOINTS],
    learning: Cow<'a, proportions::ProportionLearning>,
    #[serde(default)]
    glove_learning: Cow<'a, proportions::GloveLearning>,
    #[serde(default)]
    ring_areas: Cow<'a, [f64]>,
}

/// What a tracker carries from frame to frame: motion, searches, the
/// marker noise (see [`TrackerModel`]).
#[derive(Debug, Serialize, Deserialize)]
pub struct TrackerState<'a> {
    frames: u64,
    motion: Cow<'a, Option<Motion>>,
    last_good: Option<Pose>,
    last_seen: [f64; NUM_JOINTS],
    last_supported: f64,
    hidden_tried: [(u64, u8); 5],
    search_wait: (u32, u32),
    acquisition: Cow<'a, start::Search>,
    acquired: Option<(Pose, u32)>,
    recovery: Cow<'a, start::Search>,
    noise_px: Option<f64>,
    #[serde(default)]
    marker_noise: Cow<'a, noise::MarkerNoise>,
}

/// Per-frame buffers, reused.
#[derive(Clone, Debug, Default)]
struct Scratch {
    fitter: Fitter,
    /// The fit configuration in force for this frame (marker noise adapted).
    fit_config: FitConfig,
    /// Candidates per point: pixel and score.
    candidates: Vec<[(Vector2<f64>, f64); MAX_CANDIDATES]>,
    counts: [usize; NUM_JOINTS],
    /// How many of each point's candidates name the point itself (the rest
    /// were placed there by the finger correspondence).
    labelled_counts: [usize; NUM_JOINTS],
    /// Candidates that name only their finger, per finger.
    fingers: [FingerCandidates; 5],
    /// How each finger's candidates are placed this frame.
    finger_choices: [FingerChoice; 5],
    /// Fingers this frame's targets do not take for hidden ([`Targets::not_hidden`]).
    not_hidden: [bool; 5],
    /// The frame's observations: pixel and area.
    observed: Vec<(Vector2<f64>, f64)>,
}

fn every_point_marked() -> [bool; NUM_JOINTS] {
    [true; NUM_JOINTS]
}

/// What one frame's fitting produced, before it becomes a descriptor.
#[derive(Clone, Copy)]
struct Outcome {
    fit: FitResult,
    targets: Targets,
    rejected: [bool; NUM_JOINTS],
    refits: u32,
    predicted: Option<Pose>,
    /// Whether the fit is no measure of the markers' noise (then it does
    /// not teach the noise estimate): the first fit looked wrong, or it
    /// had no motion term.
    troubled: bool,
    /// Whether recovery moved to another basin (then the motion restarts from it).
    restarted: bool,
}

impl Outcome {
    fn new(fit: FitResult, targets: Targets, refits: u32, predicted: Option<Pose>) -> Outcome {
        Outcome {
            fit,
            targets,
            rejected: [false; NUM_JOINTS],
            refits,
            predicted,
            troubled: false,
            restarted: false,
        }
    }
}

impl Tracker {
    /// A tracker for one camera and one user's hand.
    pub fn new(camera: Camera, hand: HandGeometry, config: TrackerConfig) -> Tracker {
        Tracker {
            camera,
            hand,
            marker_model: MarkerModel::on_joints(),
            config,
            marked: every_point_marked(),
            frames: 0,
            motion: None,
            last_good: None,
            last_seen: [f64::MIN; NUM_JOINTS],
            last_supported: f64::MIN,
            noise_px: None,
            marker_noise: Default::default(),
            hidden_tried: [(0, 0); 5],
            search_wait: (0, 0),
            acquisition: Default::default(),
            acquired: None,
            recovery: Default::default(),
            learning: Default::default(),
            glove_learning: Default::default(),
            ring_areas: Vec::new(),
            model_revision: 0,
            scratch: Scratch::default(),
        }
    }

    /// The model part of this tracker, borrowed.
    pub fn model_part(&self) -> TrackerModel<'_> {
        TrackerModel {
            camera: Cow::Borrowed(&self.camera),
            hand: Cow::Borrowed(&self.hand),
            marker_model: Cow::Borrowed(&self.marker_model),
            config: Cow::Borrowed(&self.config),
            marked: self.marked,
            learning: Cow::Borrowed(&self.learning),
            glove_learning: Cow::Borrowed(&self.glove_learning),
            ring_areas: Cow::Borrowed(&self.ring_areas),
        }
    }

    /// The state part of this tracker, borrowed.
    pub fn state_part(&self) -> TrackerState<'_> {
        TrackerState {
            frames: self.frames,
            motion: Cow::Borrowed(&self.motion),
            last_good: self.last_good,
            last_seen: self.last_seen,
            last_supported: self.last_supported,
            hidden_tried: self.hidden_tried,
            search_wait: self.search_wait,
            acquisition: Cow::Borrowed(&self.acquisition),
            acquired: self.acquired,
            recovery: Cow::Borrowed(&self.recovery),
            noise_px: self.noise_px,
            marker_noise: Cow::Borrowed(&self.marker_noise),
        }
    }

    /// The tracker whose parts these are.
    pub fn from_parts(model: TrackerModel<'_>, state: TrackerState<'_>) -> Tracker {
        Tracker {
            camera: model.camera.into_owned(),
            hand: model.hand.into_owned(),
            marker_model: model.marker_model.into_owned(),
            config: model.config.into_owned(),
            marked: model.marked,
            learning: model.learning.into_owned(),
            glove_learning: model.glove_learning.into_owned(),
            ring_areas: model.ring_areas.into_owned(),
            frames: state.frames,
            motion: state.motion.into_owned(),
            last_good: state.last_good,
            last_seen: state.last_seen,
            last_supported: state.last_supported,
            hidden_tried: state.hidden_tried,
            search_wait: state.search_wait,
            acquisition: state.acquisition.into_owned(),
            acquired: state.acquired,
            recovery: state.recovery.into_owned(),
            noise_px: state.noise_px,
            marker_noise: state.marker_noise.into_owned(),
            model_revision: 0,
            scratch: Scratch::default(),
        }
    }

    /// Changes whenever the model part does.
    pub fn model_revision(&self) -> u64 {
        self.model_revision
    }

    /// Measures the markers where `model` puts them from now on (see
    /// [`crate::detect::Glove::marker_model`]).
    pub fn set_marker_model(&mut self, model: MarkerModel) {
        self.marker_model = model;
        self.model_revision += 1;
    }

    /// Where the tracker takes the markers to lie.
    pub fn marker_model(&self) -> &MarkerModel {
        &self.marker_model
    }

    /// The points the glove carries markers on (a glove's `markers`; by
    /// default every point). Candidates that name only their finger are
    /// sorted onto that finger's listed points.
    pub fn with_markers(mut self, markers: &[Joint]) -> Tracker {
        self.marked = [false; NUM_JOINTS];
        for j in markers {
            self.marked[j.index()] = true;
        }
        self
    }

    /// A tracker with the same camera, hand, glove markers, marker model and
    /// tuning, and no history but what it learned of the glove.
    pub fn fresh(&self) -> Tracker {
        Tracker {
            marked: self.marked,
            marker_model: self.marker_model.clone(),
            glove_learning: self.glove_learning.clone(),
            ring_areas: self.ring_areas.clone(),
            ..Tracker::new(self.camera.clone(), self.hand.clone(), self.config.clone())
        }
    }

    /// Whether `joint` carries a marker on the glove.
    pub fn is_marked(&self, joint: Joint) -> bool {
        self.marked[joint.index()]
    }

    pub fn camera(&self) -> &Camera {
        &self.camera
    }

    /// The hand as tracked: the one given, or with the proportions learned so far.
    pub fn hand(&self) -> &HandGeometry {
        &self.hand
    }

    pub fn config(&self) -> &TrackerConfig {
        &self.config
    }

    /// Number of frames tracked so far.
    pub fn frames(&self) -> u64 {
        self.frames
    }

    /// Forgets the motion: the next frame starts from scratch.
    pub fn reset(&mut self) {
        self.motion = None;
        self.acquisition = Default::default();
        self.acquired = None;
    }

    /// Fits one frame's candidates (timestamp `t`, seconds) and returns its
    /// descriptor. Never fails: a frame with nothing usable yields the
    /// prediction, flagged `uncertain` or `lost`.
    pub fn track(&mut self, t: f64, observations: &[Observation]) -> Descriptor {
        let frame = self.frames;
        self.frames += 1;
        self.gather(observations);
        self.scratch
            .fitter
            .set_budget(self.config.budget.iterations_per_frame);
        self.scratch.fit_config.clone_from(&self.config.fit);
        if let (Some(noise), Some(c)) = (self.noise_px, self.config.status.adaptive_sigma) {
            // Weigh markers by the noise they actually show, so the motion
            // term counts for more on noisy input and for little on exact input.
            self.scratch.fit_config.marker_sigma_px =
                (noise * c.rms_to_sigma).clamp(c.min_px, c.max_px);
        }
        let predicted = self
            .motion
            .as_ref()
            .map(|m| m.predict(&self.config.prediction, &self.hand, t));
        let outcome = match predicted {
            Some(pred) => self.follow(pred, t),
            None => self.start(),
        };
        // A fit that left the numbers (input no camera could have made)
        // is no fit.
        let Some(outcome) = outcome.filter(|o| o.fit.pose.is_finite()) else {
            return self.unsupported(frame, t, predicted.filter(Pose::is_finite));
        };
        let status = self.status_of(&outcome, t);
        self.remember(&outcome, status, t);
        let mut descriptor = self.describe(frame, t, status, &outcome);
        if status != Status::Lost {
            descriptor.quality.angle_sd = self.angle_sd(&outcome);
        }
        descriptor
    }

    /// Each angle's standard deviation from the frame's markers and
    /// constraints alone, without the motion term: what the frame itself
    /// measured. A weak prior ([`AngleSmoothingConfig::unmeasured_sigma`])
    /// stands for the angles they leave free, which would leave the system
    /// singular.
    fn angle_sd(&mut self, outcome: &Outcome) -> Option<PerAngle> {
        let c = &self.config.angles;
        if !c.enabled {
            return None;
        }
        let weak = Prior {
            pose: outcome.fit.pose,
            sigma: [c.unmeasured_sigma; NUM_PARAMS],
        };
        let problem = Problem {
            hand: &self.hand,
            markers: &self.marker_model,
            camera: &self.camera,
            targets: &outcome.targets,
            prior: Some(&weak),
            active: &ALL_ACTIVE,
        };
        // The curl's weight as a measurement, not as the fit's pull.
        let fit_curl = std::mem::replace(
            &mut self.scratch.fit_config.stabilisers.hidden_curl,
            c.hidden_curl,
        );
        let variance = self.scratch.fitter.posterior_variance(
            &self.scratch.fit_config,
            &problem,
            &outcome.fit.pose,
        );
        self.scratch.fit_config.stabilisers.hidden_curl = fit_curl;
        let variance = variance?;
        let sd: [f64; NUM_ANGLES] = std::array::from_fn(|a| variance[ANGLES + a].sqrt());
        // JSON has no NaN or infinity.
        sd.iter().all(|x| x.is_finite()).then_some(PerAngle(sd))
    }

    /// Tracks a marker frame of a sequence (image frames carry no observations
    /// until a detector has turned them into markers).
    pub fn track_frame(&mut self, frame: &crate::sequence::Frame) -> Descriptor {
        self.track(frame.t, &frame.observations())
    }

    /// Sorts the frame's observations into candidate lists per point.
    fn gather(&mut self, observations: &[Observation]) {
        let s = &mut self.scratch;
        s.candidates
            .resize(NUM_JOINTS, [(Vector2::zeros(), 0.0); MAX_CANDIDATES]);
        s.counts = [0; NUM_JOINTS];
        s.fingers.iter_mut().for_each(FingerCandidates::clear);
        s.finger_choices = Default::default();
        s.observed.clear();
        s.observed.extend(
            observations
                .iter()
                .map(|o| (Vector2::new(o.u, o.v), o.area)),
        );
        for (i, o) in observations.iter().enumerate() {
            // A candidate at no number is no candidate.
            if !(o.u.is_finite() && o.v.is_finite() && o.score.is_finite()) {
                continue;
            }
            let joint = match o.label {
                Label::Joint(joint) => joint,
                Label::Finger(finger) => {
                    // Sorted onto the finger's points by the correspondence.
                    if FingerPoints::of(finger, &self.marked) != FingerPoints::default() {
                        s.fingers[finger.index()].push(Vector2::new(o.u, o.v), o.score, i);
                    }
                    continue;
                }
            };
            let j = joint.index();
            let list = &mut s.candidates[j];
            let n = s.counts[j];
            let entry = (Vector2::new(o.u, o.v), o.score);
            if n < MAX_CANDIDATES {
                list[n] = entry;
                s.counts[j] += 1;
            } else if let Some(worst) = (0..n).min_by(|&a, &b| list[a].1.total_cmp(&list[b].1))
                && list[worst].1 < o.score
            {
                list[worst] = entry;
            }
        }
        s.labelled_counts = s.counts;
        // With listed markers that name only their finger, the correspondence,
        // not the frame, decides which points stay empty. A simple glove's
        // image shows the finger's rings wherever they face the camera, so
        // there a finger showing none beyond its MCP is taken for curled as
        // on the unique glove; in a marker list it is not (docs/TUNING.md).
        let by_finger = self.marker_model.is_on_joints() && s.fingers.iter().any(|f| !f.is_empty());
        for finger in Finger::ALL {
            let unmarked = finger.joints()[1..].iter().all(|j| !self.marked[j.index()]);
            s.not_hidden[finger.index()] = unmarked || by_finger;
        }
    }

    /// Targets taking, per point, the candidate nearest `projected` (or the
    /// best-scored one where `projected` is `None`).
    fn choose(&self, projected: Option<&[Vector2<f64>; NUM_JOINTS]>) -> Targets {
        let s = &self.scratch;
        let mut targets = Targets {
            not_hidden: s.not_hidden,
            ..Targets::default()
        };
        for j in 0..NUM_JOINTS {
            let list = &s.candidates[j][..s.counts[j]];
            let best = match projected {
                Some(p) => list
                    .iter()
                    .min_by(|a, b| (a.0 - p[j]).norm().total_cmp(&(b.0 - p[j]).norm())),
                None => list.iter().max_by(|a, b| a.1.total_cmp(&b.1)),
            };
            if let Some(&(uv, score)) = best {
                targets.set(j, uv, self.target_weight(j, score));
            }
        }
        targets
    }

    /// How much a candidate of point `j` scored `score` weighs in the fit:
    /// in images, by how far its kind of marker's centroid strays.
    fn target_weight(&self, j: usize, score: f64) -> f64 {
        score * self.marker_weights().of(self.marker_model.kind(j))
    }

    /// How much each kind of marker weighs: as the marker model says (the
    /// glove file, or what the tracker measured), else the configuration.
    pub fn marker_weights(&self) -> MarkerWeights {
        self.marker_model
            .weights()
            .copied()
            .unwrap_or_else(|| self.config.correspondence.marker_weights())
    }

    /// Points whose nearest candidate does not clearly beat the next one.
    fn ambiguous(
        &self,
        projected: &[Vector2<f64>; NUM_JOINTS],
        targets: &Targets,
    ) -> Vec<(usize, Vector2<f64>, f64)> {
        let c = &self.config.correspondence;
        let s = &self.scratch;
        let mut out = Vec::new();
        for j in 0..NUM_JOINTS {
            let list = &s.candidates[j][..s.counts[j]];
            if list.len() < 2 || !targets.has(j) {
                continue;
            }
            let chosen = (targets.uv[j] - projected[j]).norm();
            for &(uv, score) in list {
                let d = (uv - projected[j]).norm();
                if uv != targets.uv[j] && d < c.ambiguity_ratio * chosen + c.ambiguity_px {
                    out.push((j, uv, score));
                }
            }
        }
        out.sort_by(|a, b| {
            (a.1 - projected[a.0])
                .norm()
                .total_cmp(&(b.1 - projected[b.0]).norm())
        });
        out.truncate(c.max_tentative_fits);
        out
    }

    /// Without a prediction every other candidate is a real alternative.
    fn all_alternatives(&self, targets: &Targets) -> Vec<(usize, Vector2<f64>, f64)> {
        let s = &self.scratch;
        let mut out: Vec<_> = (0..NUM_JOINTS)
            .flat_map(|j| {
                s.candidates[j][..s.counts[j]]
                    .iter()
                    .map(move |&(uv, score)| (j, uv, score))
            })
            .filter(|(j, uv, _)| targets.uv[*j] != *uv)
            .collect();
        out.sort_by(|a, b| b.2.total_cmp(&a.2));
        out.truncate(self.config.correspondence.max_tentative_fits);
        out
    }

    /// Where the markers of `pose` project: the candidates are compared with these.
    fn project_all(&self, pose: &Pose) -> [Vector2<f64>; NUM_JOINTS] {
        let mut kin = Kinematics::default();
        kin.update(&self.hand, pose);
        self.marker_model.place(&mut kin);
        kin.markers.map(|p| self.camera.project(&p))
    }

    /// Finds which parts of the rings the fingers and palm hide at `pose`.
    fn see_occluders(&mut self, pose: &Pose) {
        if self.marker_model.is_on_joints() {
            return;
        }
        let mut kin = Kinematics::default();
        kin.update(&self.hand, pose);
        self.marker_model.see_occluders(&self.hand, &kin);
    }

    /// Goes on with `search` on `targets` within the frame's budget (see
    /// [`start::Search::advance`]).
    fn advance(&mut self, search: &mut start::Search, targets: &Targets) -> Option<FitResult> {
        let problem = Problem {
            hand: &self.hand,
            markers: &self.marker_model,
            camera: &self.camera,
            targets,
            prior: None,
            active: &ALL_ACTIVE,
        };
        search.advance(&mut self.scratch.fitter, &self.scratch.fit_config, &problem)
    }

    /// Whether the frame's budget allows another fit.
    fn can_fit(&self) -> bool {
        self.scratch.fitter.has_budget()
    }

    fn fit(&mut self, targets: &Targets, prior: Option<&Prior>, start: &Pose) -> FitResult {
        let problem = Problem {
            hand: &self.hand,
            markers: &self.marker_model,
            camera: &self.camera,
            targets,
            prior,
            active: &ALL_ACTIVE,
        };
        self.scratch
            .fitter
            .fit(&self.scratch.fit_config, &problem, start)
    }

    /// Tracking with a prediction: nearest candidates, fit with the motion
    /// term, reassignment and tentative fits, outliers set aside.
    fn follow(&mut self, predicted: Pose, t: f64) -> Option<Outcome> {
        let prior = self
            .motion
            .as_ref()?
            .prior(&self.config.prediction, predicted, t);
        self.see_occluders(&predicted);
        let mut refits = 0;
        if self.has_finger_candidates() {
            refits += self.resolve_fingers(&predicted, Some(&prior), false);
        }
        let mut targets = self.choose(Some(&self.project_all(&predicted)));
        if targets.count() == 0 {
            return None;
        }
        let mut fit = self.fit(&targets, Some(&prior), &predicted);
        self.refine_fingers(&mut targets, &mut fit, Some(&prior), &mut refits);
        self.settle(&mut targets, &mut fit, Some(&prior), &mut refits);
        let mut outcome = Outcome::new(fit, targets, refits, Some(predicted));
        self.explain_hidden(&mut outcome, Some(&prior));
        outcome.troubled = self.in_trouble(&outcome);
        if !outcome.troubled {
            self.search_wait = (0, 0);
            self.recovery = Default::default();
        } else if self.search_wait.0 > 0 {
            self.search_wait.0 -= 1;
            self.refit_from_many(&mut outcome, false);
        } else if self.refit_from_many(&mut outcome, true) {
            // The search goes on on the next troubled frame.
        } else {
            if self.in_trouble(&outcome) && self.may_reconsider_fingers(&outcome.targets) {
                self.reconsider_fingers(&mut outcome);
            }
            // A search that left the frame in trouble is not repeated on
            // every troubled frame after it: the wait doubles while they fail.
            let max = self.config.status.max_search_wait;
            let wait = (2 * self.search_wait.1).clamp(1, max.max(1));
            self.search_wait = if max > 0 && self.in_trouble(&outcome) {
                (wait, wait)
            } else {
                (0, 0)
            };
        }
        // After a restart the prediction is known to be wrong.
        let prior = (!outcome.restarted).then_some(&prior);
        self.reject_outliers(&mut outcome, prior);
        if outcome.restarted {
            self.explain_hidden(&mut outcome, None);
        }
        self.check_size(&mut outcome, prior);
        Some(outcome)
    }

    /// No prediction: start from scratch.
    fn start(&mut self) -> Option<Outcome> {
        self.marker_model.see_whole();
        let fingers = self.has_finger_candidates();
        if fingers {
            self.assign_by_reach();
        }
        let mut targets = self.choose(None);
        let near_last = match self.last_good {
            // Lost a moment ago, the hand is most often found where it was.
            Some(last) if !self.acquisition.is_under_way() && self.acquired.is_none() => {
                Some(self.fit(&targets, None, &last)).filter(|f| !self.misfit(f))
            }
            _ => None,
        };
        let tries = self.acquired.map_or(0, |(_, n)| n + 1);
        let mut fit = match near_last.or_else(|| {
            let (pose, _) = self.acquired.take()?;
            Some(self.fit(&targets, None, &pose))
        }) {
            Some(fit) => fit,
            None => {
                let mut acquisition = std::mem::take(&mut self.acquisition);
                let found = self.advance(&mut acquisition, &targets);
                self.acquisition = acquisition;
                let fit = found?;
                if !self.can_fit() {
                    // What follows the search is worth a frame of its own.
                    self.acquired = Some((fit.pose, 0));
                    return None;
                }
                fit
            }
        };
        let mut refits = 0;
        if fingers {
            // The open-hand guess placed the candidates; the fit knows better.
            refits += self.resolve_fingers(&fit.pose, None, true);
            let again = self.choose(Some(&self.project_all(&fit.pose)));
            if again != targets {
                let refit = self.fit(&again, None, &fit.pose);
                refits += 1;
                (targets, fit) = (again, refit);
            }
            self.refine_fingers(&mut targets, &mut fit, None, &mut refits);
        }
        self.settle(&mut targets, &mut fit, None, &mut refits);
        let mut outcome = Outcome::new(fit, targets, refits, None);
        self.reject_outliers(&mut outcome, None);
        self.explain_hidden(&mut outcome, None);
        self.check_size(&mut outcome, None);
        if !self.can_fit() && tries < self.config.budget.settle_frames {
            // Cut short, the settling goes on from here on the next frame.
            self.acquired = Some((outcome.fit.pose, tries));
            return None;
        }
        // Without a motion term the fit explains the markers as closely as
        // the hand can bend (exactly, for a reference pose given as the
        // hand): its residual is no measure of their noise, which the
        // frames tracked after it teach instead.
        outcome.troubled = true;
        Some(outcome)
    }

    /// How much farther the fit puts the hand than its rings' areas say:
    /// the median, over the rings seen whole from the side, of the fitted
    /// depth over the depth at which the ring would show the area it has.
    fn size_ratio(&self, pose: &Pose, targets: &Targets) -> Option<f64> {
        let c = &self.config.status;
        let pixels = self.camera.fx * self.camera.fy * c.ring_area_scale;
        if !(pixels.is_finite() && pixels > 0.0) {
            return None;
        }
        let mut kin = Kinematics::default();
        kin.update(&self.hand, pose);
        let mut ratios = [0.0; NUM_JOINTS];
        let mut n = 0;
        for j in (0..NUM_JOINTS).filter(|&j| targets.has(j)) {
            let Some(model) = self.marker_model.ring_area(j, &kin, MIN_RING_SINE) else {
                continue;
            };
            // The target is a copy of its observation's pixel.
            let area = self.scratch.observed.iter().find(|o| o.0 == targets.uv[j]);
            if let Some(&(_, area)) = area.filter(|o| o.1 >= MIN_RING_AREA_PX) {
                ratios[n] = (area / (model * pixels)).sqrt();
                n += 1;
            }
        }
        if n < c.ring_size_min_rings.max(1) {
            return None;
        }
        let r = &mut ratios[..n];
        r.sort_by(f64::total_cmp);
        Some(if n % 2 == 1 {
            r[n / 2]
        } else {
            0.5 * (r[n / 2 - 1] + r[n / 2])
        })
    }

    /// A fit whose depth its rings' areas contradict is tried again at the
    /// depth they give ([`StatusConfig::ring_size_tolerance`]).
    fn check_size(&mut self, outcome: &mut Outcome, prior: Option<&Prior>) {
        let tolerance = self.config.status.ring_size_tolerance;
        if tolerance <= 0.0 || !self.can_fit() {
            return;
        }
        let Some(ratio) = self.size_ratio(&outcome.fit.pose, &outcome.targets) else {
            return;
        };
        if ratio.ln().abs() < tolerance.ln_1p() {
            return;
        }
        // Along the ray through the wrist, which keeps the hand's place in the image.
        let mut start = outcome.fit.pose;
        start.position /= ratio;
        let moved = prior.map(|p| Prior {
            pose: start,
            sigma: p.sigma,
        });
        let refit = self.fit(&outcome.targets, moved.as_ref(), &start);
        outcome.refits += 1;
        let Some(after) = self.size_ratio(&refit.pose, &outcome.targets) else {
            return;
        };
        if !self.misfit(&refit) && after.ln().abs() < ratio.ln().abs() {
            outcome.fit = refit;
            // The velocity that carried the fit off is no speed to go on at.
            outcome.restarted = true;
        }
    }

    /// Re-sorts the fingers' candidates by the fitted projection and refits
    /// while that lowers the cost (the finger counterpart of [`Self::settle`]).
    fn refine_fingers(
        &mut self,
        targets: &mut Targets,
        fit: &mut FitResult,
        prior: Option<&Prior>,
        refits: &mut u32,
    ) {
        if !self.has_finger_candidates() {
            return;
        }
        for _ in 0..2 {
            if !self.can_fit() {
                break;
            }
            let kept = self.scratch.finger_choices;
            if !self.reassign_fingers(&fit.pose) {
                break;
            }
            let again = self.choose(Some(&self.project_all(&fit.pose)));
            let refit = self.fit(&again, prior, &fit.pose);
            *refits += 1;
            if refit.cost.total() < fit.cost.total() {
                *targets = again;
                *fit = refit;
            } else {
                self.restore_finger_choices(&kept);
                break;
            }
        }
    }

    /// Re-chooses candidates by the fitted projection until the choice is
    /// stable, then tries the ambiguous alternatives one tentative fit each.
    fn settle(
        &mut self,
        targets: &mut Targets,
        fit: &mut FitResult,
        prior: Option<&Prior>,
        refits: &mut u32,
    ) {
        for _ in 0..2 {
            let again = self.choose(Some(&self.project_all(&fit.pose)));
            if again == *targets || !self.can_fit() {
                break;
            }
            let refit = self.fit(&again, prior, &fit.pose);
            *refits += 1;
            if refit.cost.total() < fit.cost.total() {
                *targets = again;
                *fit = refit;
            } else {
                break;
            }
        }
        let projected = self.project_all(&fit.pose);
        let alternatives = if prior.is_none() {
            self.all_alternatives(targets)
        } else {
            self.ambiguous(&projected, targets)
        };
        for (j, uv, score) in alternatives {
            if !self.can_fit() {
                break;
            }
            let mut alternative = *targets;
            alternative.set(j, uv, self.target_weight(j, score));
            let tentative = self.fit(&alternative, prior, &fit.pose);
            *refits += 1;
            if tentative.cost.total() < fit.cost.total() {
                *targets = alternative;
                *fit = tentative;
            }
        }
    }

    /// Millimetres per pixel at the depth of a pose's wrist.
    fn mm_per_px(&self, pose: &Pose) -> f64 {
        1000.0 * pose.position.z.max(0.05) / self.camera.fx.max(self.camera.fy)
    }

    fn reject_outliers(&mut self, outcome: &mut Outcome, prior: Option<&Prior>) {
        let limit_px = self.config.correspondence.outlier_mm / self.mm_per_px(&outcome.fit.pose);
        let mut any = false;
        for j in 0..NUM_JOINTS {
            if outcome.targets.has(j) && outcome.fit.residual_px[j] > limit_px {
                outcome.targets.clear(j);
                outcome.rejected[j] = true;
                any = true;
            }
        }
        if any && outcome.targets.count() > 0 && self.can_fit() {
            let start = outcome.fit.pose;
            outcome.fit = self.fit(&outcome.targets, prior, &start);
            outcome.refits += 1;
        }
    }

    /// Points without a marker that the fitted hand would show contradict the
    /// fit: most often the finger is curled behind the palm or its
    /// neighbours. For each finger with such points, try it curled and keep
    /// whichever explains both the markers and their absence best.
    fn explain_hidden(&mut self, outcome: &mut Outcome, prior: Option<&Prior>) {
        let weight = self.config.correspondence.hidden_weight;
        // Only unmarked points can contradict; rejected markers were seen.
        // Points the glove does not mark say nothing by their absence.
        let unmarked: [bool; NUM_JOINTS] = std::array::from_fn(|j| {
            self.marked[j] && !outcome.targets.has(j) && !outcome.rejected[j]
        });
        if weight <= 0.0 || !unmarked.iter().any(|u| *u) {
            return;
        }
        let contradictions = |tracker: &Tracker, pose: &Pose, finger: Finger| {
            let mut asked = [false; NUM_JOINTS];
            for j in finger.joints() {
                asked[j.index()] = unmarked[j.index()];
            }
            let visible = tracker.visible_markers(pose, &asked);
            visible.iter().filter(|v| **v).count()
        };
        let visible_now = self.visible_markers(&outcome.fit.pose, &unmarked);
        for finger in Finger::ALL {
            let now = finger
                .joints()
                .iter()
                .filter(|j| visible_now[j.index()])
                .count();
            // The same finger, hidden the same way, was tried a moment ago in
            // vain: the answer will not have changed.
            let hidden = finger
                .joints()
                .iter()
                .fold(0u8, |m, j| m << 1 | u8::from(unmarked[j.index()]));
            let f = finger.index();
            let recent = self.frames.saturating_sub(self.hidden_tried[f].0) <= HIDDEN_RETRY_FRAMES;
            if now == 0 || (recent && self.hidden_tried[f].1 == hidden) {
                continue;
            }
            // Nothing but the motion term holds a hidden finger, so the
            // alternative gets a motion term of its own that holds it curled.
            let sigma_angle = self.config.prediction.sigma_angle;
            let base = outcome.fit.pose;
            let held = |curl: &[f64]| {
                let mut p = prior.copied().unwrap_or(Prior {
                    pose: base,
                    sigma: [UNHELD_SIGMA; NUM_PARAMS],
                });
                let c = 4 * finger.index();
                p.pose.angles[c + 1..c + 4].copy_from_slice(curl);
                p.sigma[ANGLES + c + 1..ANGLES + c + 4].fill(sigma_angle);
                p
            };
            let score =
                |f: &FitResult, n: usize| f.cost.markers + f.cost.strain + weight * n as f64;
            let mut best = (score(&outcome.fit, now), None);
            for curl in &HIDDEN_CURLS {
                if !self.can_fit() {
                    break;
                }
                let mut start = outcome.fit.pose;
                let c = 4 * finger.index();
                start.angles[c + 1..c + 4].copy_from_slice(curl);
                let fit = self.fit(&outcome.targets, Some(&held(curl)), &start);
                outcome.refits += 1;
                let s = score(&fit, contradictions(self, &fit.pose, finger));
                if s < best.0 {
                    best = (s, Some(fit));
                }
            }
            match best {
                (_, Some(fit)) => outcome.fit = fit,
                (_, None) => self.hidden_tried[f] = (self.frames, hidden),
            }
        }
    }

    /// Which of the `asked` markers the camera would see at `pose`, at the
    /// points the marker model puts them.
    fn visible_markers(&self, pose: &Pose, asked: &[bool; NUM_JOINTS]) -> [bool; NUM_JOINTS] {
        let mut kin = Kinematics::default();
        kin.update(&self.hand, pose);
        if self.marker_model.is_on_joints() {
            return visible_among(&self.hand, &kin.points, asked);
        }
        self.marker_model.place(&mut kin);
        visible_markers_among(&self.hand, &kin.points, &kin.markers, asked)
    }

    fn in_trouble(&self, outcome: &Outcome) -> bool {
        self.misfit(&outcome.fit)
            || deviation(&self.hand, &outcome.fit.pose, outcome.predicted.as_ref())
                > self.config.status.trouble_jump
    }

    /// Whether `fit` leaves the markers unexplained: its RMS above
    /// `trouble_rms_mm` or `trouble_noise_ratio` times the running noise.
    /// A search that ends in such a fit has found no better place for the
    /// hand, only another wrong one: taken, it can jump a hand whose finger
    /// has just come out of the fist far along the view ray.
    pub(super) fn misfit(&self, fit: &FitResult) -> bool {
        let s = &self.config.status;
        let rms_mm = fit.rms_px * self.mm_per_px(&fit.pose);
        rms_mm > s.trouble_rms_mm || self.above_noise(fit, s.trouble_noise_ratio)
    }

    /// Whether `fit`'s marker RMS exceeds `ratio` times the running noise
    /// estimate (none yet: no).
    fn above_noise(&self, fit: &FitResult, ratio: f64) -> bool {
        let floor = self.config.status.noise_floor_px;
        self.noise_px
            .is_some_and(|n| fit.rms_px > ratio * n.max(floor))
    }

    /// The thesis's cure for false minima: refit from several shapes and
    /// keep the one that explains the markers best; `from_scratch`, also
    /// search from scratch when none of them explains the markers. Whether
    /// that search is still under way (the frame's budget ran out).
    fn refit_from_many(&mut self, outcome: &mut Outcome, from_scratch: bool) -> bool {
        // Finger-labelled markers without the palm's place the hand loosely
        // enough that a basin far along the view ray can explain them as
        // well as the right one: such a basin is not one to go to.
        let jump = self.config.status.unanchored_depth_jump;
        let loose = jump > 0.0
            && self.has_finger_candidates()
            && !correspondence::palm_anchored(&outcome.targets);
        let predicted_z = outcome.predicted.map(|p| p.position.z);
        let eligible = |f: &FitResult| {
            !loose || predicted_z.is_none_or(|z| (f.pose.position.z / z).ln().abs() <= jump)
        };
        // Compare basins without the motion term: the prediction is what may be wrong.
        let score = |f: &FitResult| {
            if eligible(f) {
                f.cost.markers + f.cost.strain
            } else {
                f64::INFINITY
            }
        };
        let here = self.fit(&outcome.targets, None, &outcome.fit.pose);
        let mut starts: Vec<Pose> = START_SHAPES
            .iter()
            .map(|s| here.pose.with_shape(s))
            .collect();
        if let Some(good) = self.last_good {
            starts.push(here.pose.with_shape(&good.angles));
        }
        // The fit without the motion term may itself have been dragged off
        // by what put the frame in trouble (a finger reappearing far from
        // its hidden shape): then the same shapes also at the predicted
        // placement. (On every troubled frame they cost the simple glove's
        // marker lists half again their tracking time, to no gain there.)
        if let Some(predicted) = outcome.predicted
            && deviation(&self.hand, &here.pose, Some(&predicted)) > self.config.status.trouble_jump
        {
            starts.extend(START_SHAPES.iter().map(|s| predicted.with_shape(s)));
        }
        let mut best = here;
        for start in starts {
            if !self.can_fit() {
                break;
            }
            let fit = self.fit(&outcome.targets, None, &start);
            outcome.refits += 1;
            if score(&fit) < score(&best) {
                best = fit;
            }
        }
        // Starting from scratch is dear: only when no nearby start explains the markers.
        if score(&best) < score(&here) && !self.misfit(&best) {
            outcome.fit = best;
            outcome.restarted = true;
            self.recovery = Default::default();
            return false;
        }
        if !from_scratch {
            return false;
        }
        let mut recovery = std::mem::take(&mut self.recovery);
        let found = self.advance(&mut recovery, &outcome.targets);
        self.recovery = recovery;
        if let Some(fresh) = found {
            outcome.refits += 1;
            if score(&fresh) < score(&best) {
                best = fresh;
            }
        }
        let margin = self.config.status.recovery_margin * score(&here).max(1.0);
        if score(&best) < score(&here) - margin && !self.misfit(&best) {
            // A clearly better basin: the prediction was wrong, so the
            // motion starts again from here.
            outcome.fit = best;
            outcome.restarted = true;
        }
        self.recovery.is_under_way()
    }

    fn status_of(&self, outcome: &Outcome, t: f64) -> Status {
        let s = &self.config.status;
        let rms_mm = outcome.fit.rms_px * self.mm_per_px(&outcome.fit.pose);
        let supported = outcome.targets.count() >= s.min_markers;
        // Markers the fit had to set aside speak against it too.
        let used = outcome.targets.count() as f64;
        let rejected = outcome.rejected.iter().filter(|r| **r).count() as f64;
        let contested = rejected > s.rejected_share * (used + rejected);
        // Written so that a residual that is no number is lost too.
        if !(rms_mm <= s.lost_rms_mm && outcome.fit.cost.total().is_finite())
            || rejected >= used
            || (!supported && t - self.last_supported > s.max_coast)
        {
            Status::Lost
        } else if rms_mm > s.uncertain_rms_mm
            || self.above_noise(&outcome.fit, s.uncertain_noise_ratio)
            || !supported
            || contested
        {
            Status::Uncertain
        } else {
            Status::Tracking
        }
    }

    fn remember(&mut self, outcome: &Outcome, status: Status, t: f64) {
        for j in 0..NUM_JOINTS {
            if outcome.targets.has(j) {
                self.last_seen[j] = t;
            }
        }
        if outcome.targets.count() >= self.config.status.min_markers {
            self.last_supported = t;
        }
        if status == Status::Tracking && !outcome.troubled {
            self.last_good = Some(outcome.fit.pose);
            let rms = outcome.fit.rms_px;
            let rate = self.config.status.noise_rate;
            // Only frames near the estimate teach it: a fit that drifts off
            // must not raise the noise it is judged against.
            self.noise_px = match self.noise_px {
                None => Some(rms),
                Some(n) if rms < self.config.status.noise_gate * n => Some(n + rate * (rms - n)),
                keep => keep,
            };
            self.learn(outcome);
        }
        if status == Status::Lost {
            self.motion = None;
            return;
        }
        let gathers =
            status == Status::Tracking && !outcome.troubled && self.learns_marker_weights();
        let mut residuals = None;
        match (&mut self.motion, outcome.predicted) {
            (Some(m), Some(predicted)) if !outcome.restarted => {
                // Each parameter's gain: the share of its prior information
                // that the markers added, 1 − σ²(posterior)/σ²(prior).
                let prior = m.prior(&self.config.prediction, predicted, t);
                let problem = Problem {
                    hand: &self.hand,
                    markers: &self.marker_model,
                    camera: &self.camera,
                    targets: &outcome.targets,
                    prior: Some(&prior),
                    active: &ALL_ACTIVE,
                };
                // Only the constant-velocity model uses the gains.
                let variance = match self.config.prediction.model {
                    PredictionModel::ConstantVelocity => self.scratch.fitter.posterior_variance(
                        &self.scratch.fit_config,
                        &problem,
                        &outcome.fit.pose,
                    ),
                    PredictionModel::Thesis | PredictionModel::Static => None,
                };
                // Fitted with the motion term, as every tracked frame is.
                if gathers {
                    residuals = Some(self.scratch.fitter.point_residuals(
                        &self.scratch.fit_config,
                        &problem,
                        &outcome.fit.pose,
                    ));
                }
                let gains = match variance {
                    Some(v) => {
                        std::array::from_fn(|i| 1.0 - v[i] / (prior.sigma[i] * prior.sigma[i]))
                    }
                    None => [1.0; NUM_PARAMS],
                };
                m.update(
                    &self.config.prediction,
                    outcome.fit.pose,
                    &predicted,
                    &gains,
                    t,
                );
            }
            _ => self.motion = Some(Motion::start(outcome.fit.pose, t)),
        }
        if let Some(residuals) = residuals {
            self.gather_marker_noise(&outcome.targets, &residuals);
        }
        if status == Status::Uncertain
            && let Some(m) = &mut self.motion
        {
            m.damp_velocity(self.config.prediction.uncertain_velocity_keep);
        }
    }

    /// A frame with no usable markers: the prediction, flagged.
    fn unsupported(&mut self, frame: u64, t: f64, predicted: Option<Pose>) -> Descriptor {
        let coasting =
            predicted.is_some() && t - self.last_supported <= self.config.status.max_coast;
        let status = if coasting {
            Status::Uncertain
        } else {
            Status::Lost
        };
        // While the hand is being searched for, its best guess so far.
        let guess = self
            .acquired
            .map(|(pose, _)| pose)
            .or_else(|| self.acquisition.best_guess());
        let pose = predicted
            .or(guess)
            .or(self.last_good)
            .or_else(|| self.acquisition.rough_guess())
            .filter(Pose::is_finite)
            .unwrap_or_else(|| self.default_pose());
        if status == Status::Lost {
            self.motion = None;
        }
        let targets = Targets::default();
        let problem = Problem {
            hand: &self.hand,
            markers: &self.marker_model,
            camera: &self.camera,
            targets: &targets,
            prior: None,
            active: &ALL_ACTIVE,
        };
        let cost = self
            .scratch
            .fitter
            .cost(&self.scratch.fit_config, &problem, &pose);
        let fit = FitResult {
            pose,
            cost,
            iterations: 0,
            stop: crate::fit::Stop::SmallStep,
            residual_px: [0.0; NUM_JOINTS],
            rms_px: 0.0,
        };
        let outcome = Outcome::new(fit, targets, 0, predicted);
        self.describe(frame, t, status, &outcome)
    }

    /// An open hand, back to the camera, fingers up, half a metre away.
    fn default_pose(&self) -> Pose {
        let q = UnitQuaternion::from_basis_unchecked(&[-Vector3::y(), -Vector3::z(), Vector3::x()]);
        Pose::new(Vector3::new(0.0, 0.08, 0.5), q, START_SHAPES[0])
    }

    fn describe(&self, frame: u64, t: f64, status: Status, outcome: &Outcome) -> Descriptor {
        let pose = &outcome.fit.pose;
        let mm_per_px = self.mm_per_px(pose);
        let status_factor = match status {
            Status::Tracking => 1.0,
            Status::Uncertain => 0.6,
            Status::Lost => 0.2,
        };
        let mut confidence = [0.0; NUM_JOINTS];
        let (mut used, mut missing, mut rejected) = (Vec::new(), Vec::new(), Vec::new());
        for (j, joint) in Joint::ALL.into_iter().enumerate() {
            if outcome.targets.has(j) {
                used.push(joint);
                let r_mm = outcome.fit.residual_px[j] * mm_per_px;
                confidence[j] = 1.0 / (1.0 + (r_mm / 5.0).powi(2));
            } else {
                // Hidden points are only as good as the motion that carries them.
                let unseen = (t - self.last_seen[j]).max(0.0);
                confidence[j] = 0.5 * (-unseen / 0.5).exp();
                if outcome.rejected[j] {
                    rejected.push(joint);
                } else {
                    missing.push(joint);
                }
            }
            confidence[j] *= status_factor;
        }
        let mut descriptor = Descriptor {
            frame,
            t,
            status,
            handedness: self.hand.handedness,
            joints: Default::default(),
            projected: Default::default(),
            orientations: Default::default(),
            velocities: Default::default(),
            params: Params::from_pose(pose),
            used,
            missing,
            rejected,
            quality: Quality {
                rms_px: outcome.fit.rms_px,
                iterations: self.scratch.fitter.spent(),
                cost: outcome.fit.cost.total(),
                strain: outcome.fit.cost.strain,
                deviation: deviation(&self.hand, &outcome.fit.pose, outcome.predicted.as_ref()),
                confidence,
                refits: outcome.refits,
                angle_sd: None,
            },
            correspondence: self.describe_fingers(),
        };
        let kinematics = descriptor.set_pose(&self.hand, &self.camera, pose);
        if let Some(motion) = &self.motion {
            let rate = motion.rate(&self.config.prediction);
            descriptor.velocities = Velocities::of(&kinematics, &rate);
        }
        descriptor
    }
}

/// Mean 3D distance of `pose`'s points from the `predicted` ones (none: 0), metres.
fn deviation(hand: &HandGeometry, pose: &Pose, predicted: Option<&Pose>) -> f64 {
    let Some(pred) = predicted else {
        return 0.0;
    };
    let a = forward_kinematics(hand, pose);
    let b = forward_kinematics(hand, pred);
    a.iter()
        .zip(b.iter())
        .map(|(p, q)| (p - q).norm())
        .sum::<f64>()
        / NUM_JOINTS as f64
}

#[cfg(test)]
mod tests;
