//! Tuning of the tracker, one section per stage, every field with its default.
//! A tuning file may give any subset of the fields; an unknown key is an
//! error, so a misspelt one cannot silently leave the default in place.

use serde::{Deserialize, Serialize};

use crate::fit::FitConfig;
use crate::model::MarkerWeights;

/// Tuning of the whole tracker.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TrackerConfig {
    pub fit: FitConfig,
    pub prediction: PredictionConfig,
    pub correspondence: CorrespondenceConfig,
    pub status: StatusConfig,
    pub proportions: ProportionsConfig,
    pub glove: GloveLearningConfig,
    pub depth: DepthSmoothingConfig,
    pub angles: AngleSmoothingConfig,
    pub budget: BudgetConfig,
}

/// What one frame may cost (SPEC §5.6). Every fit of a frame — the fit
/// itself, reassignments, tentative fits, refits and searches — draws its
/// Levenberg–Marquardt iterations from one budget; what it cannot pay for
/// waits for a later frame, so one hard frame cannot stall the frames of
/// the other sessions on its worker.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BudgetConfig {
    /// Iterations one frame may take in all; `null` for no limit.
    pub iterations_per_frame: Option<u32>,
    /// Frames more the hand found by a search may take to settle (the
    /// correspondence sorted out, outliers set aside) before tracking
    /// starts from it, when one frame's budget does not reach.
    pub settle_frames: u32,
}

impl Default for BudgetConfig {
    fn default() -> Self {
        BudgetConfig {
            iterations_per_frame: None,
            settle_frames: 3,
        }
    }
}

/// Zero-lag smoothing of the hand's depth over a recording
/// ([`crate::track::steady_poses`]). Depth is the worst-measured direction:
/// on noisy markers it wanders by centimetres from frame to frame while the
/// image position holds, and a recording has the frames after each one to
/// steady it. A constant-velocity Kalman filter with a Rauch–Tung–Striebel
/// pass runs over the hand's centroid depth, each frame measured as well as
/// its own fit says, and each hand moves along its centroid's view ray.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DepthSmoothingConfig {
    /// A frame's depth is taken as uncertain by this × depth × RMS ÷ (image
    /// spread × √markers): the scale error of its fit, inflated for what
    /// the per-frame fit and its motion term already did with the noise.
    pub noise_scale: f64,
    /// A frame whose markers name only their finger and that uses fewer
    /// than three palm points (wrist, thumb CMC, MCPs) counts its depth as
    /// this many times less certain: its few finger markers fix the depth
    /// only through the fingers' curl, which they leave free, so a fit can
    /// shrink the curl for the depth and ride its own motion away.
    pub unanchored_scale: f64,
    /// Spectral density of the depth's acceleration, m²/s³.
    pub acceleration: f64,
    /// A frame moves at most this many of its own standard deviations.
    pub max_shift_sigmas: f64,
    /// A depth farther from the filter's prediction than this many standard
    /// deviations of the difference counts as if it were only that far (its
    /// variance is widened to match), so one runaway fit that explains its
    /// few markers closely cannot drag the frames before it after it. 0
    /// turns it off.
    pub outlier_gate: f64,
}

impl Default for DepthSmoothingConfig {
    fn default() -> Self {
        DepthSmoothingConfig {
            noise_scale: 10.0,
            unanchored_scale: 30.0,
            acceleration: 0.5,
            max_shift_sigmas: 3.0,
            outlier_gate: 2.0,
        }
    }
}

/// Zero-lag smoothing of the joint angles over a recording
/// ([`crate::track::steady_poses`]). A fit from one image is least sure of
/// the angles its markers barely constrain (a phalanx turning toward or away
/// from the camera moves its marker by little), and those are the ones
/// that wander from frame to frame. Each angle runs through its own
/// constant-velocity Kalman filter and Rauch–Tung–Striebel pass, each
/// frame measured as well as that frame's markers and constraints alone
/// determine the angle (the fit's curvature, without the motion term).
/// Where every marker is seen and noisy it can lose: each angle is
/// steadied alone while the frame's fit had traded angle against
/// orientation error. The orientation is left as tracked.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AngleSmoothingConfig {
    /// Whether `track` and recorded jobs steady the angles at all.
    pub enabled: bool,
    /// Spectral density of each angle's acceleration, rad²/s³. On the
    /// tuning renders 3 to 30 did within 0.05 mm of 10; 100 lost 0.1 mm.
    pub acceleration: f64,
    /// An angle farther from the filter's prediction than this many
    /// standard deviations of the difference counts as only that far, as
    /// [`DepthSmoothingConfig::outlier_gate`]: a frame whose correspondence
    /// went wrong then does not bend its neighbours. 3 against off (0), with
    /// the hidden curl counted at the fit's weight: 9.39 against 9.76 mm
    /// (640×480 simple), 10.20 against 10.41 (1280×720), 5.57 against 5.76
    /// (simple lists); 7.50 against 7.48 (unique). 2 and 5 did within
    /// 0.2 mm of 3. 0 turns it off.
    pub outlier_gate: f64,
    /// Standard deviation (radians) given to an angle that a frame's markers
    /// and constraints leave undetermined: such a frame says next to nothing
    /// about it, and the smoother carries it across from the frames around.
    pub unmeasured_sigma: f64,
    /// Weight of the hidden-curl pull ([`crate::fit::Stabilisers::hidden_curl`],
    /// 5 in the fit) in what a frame counts as measured: the curl is a
    /// guess at where a hidden finger went, and a recording has the frames
    /// that saw it.
    pub hidden_curl: f64,
}

impl Default for AngleSmoothingConfig {
    fn default() -> Self {
        AngleSmoothingConfig {
            enabled: true,
            acceleration: 10.0,
            outlier_gate: 3.0,
            unmeasured_sigma: 1.0,
            hidden_curl: 2.0,
        }
    }
}

/// Learning the hand's proportions while tracking, when they were only
/// assumed (a `hand_length`, or nothing): well-fitted frames of varied shape
/// are kept as keyframes and the palm and bones refitted over them
/// ([`crate::fit::fit_proportions`]). Measured hands are left as they are.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ProportionsConfig {
    /// Learn proportions that were assumed.
    pub learn: bool,
    /// ... from markers on the glove's surface (image detections) too. Off:
    /// what their keyframes leave unexplained is mostly the marker model's
    /// error, which a fit of 17 factors to 8 keyframes takes for
    /// proportions; give such a hand's measurements instead.
    pub learn_from_images: bool,
    /// Keyframes before the first fit; each later fit waits for twice as many.
    pub first_fit_keyframes: usize,
    /// Keyframes kept at most; the last fit uses this many.
    pub max_keyframes: usize,
    /// Used markers a frame needs to become a keyframe.
    pub min_markers: usize,
    /// How far (radians, joint angles and orientation together) a frame's
    /// pose must be from every keyframe to become one.
    pub min_spread: f64,
    /// Standard deviation of each learned factor's logarithm around the assumed hand.
    pub prior_sigma: f64,
    /// Marker noise the fit assumes at least, pixels.
    pub min_sigma_px: f64,
    /// Frames fitted worse than this (marker RMS, millimetres at the hand)
    /// do not become keyframes.
    pub max_keyframe_rms_mm: f64,
    /// Learned proportions are used only if they leave at most this marker
    /// RMS over the keyframes, millimetres at the hand, or explain enough of
    /// it ([`Self::max_rms_share`]). On noisy markers a fit over poses and
    /// proportions together favours the proportions that let the poses
    /// absorb the noise, and does worse than the hand it started from, so
    /// noisy input keeps that; on clean input the learned hand explains the
    /// markers.
    pub max_rms_mm: f64,
    /// ... or if they leave at most this share of the RMS the keyframes had
    /// with the hand the fit started from.
    pub max_rms_share: f64,
    /// Cap on the iterations of one fit.
    pub max_iterations: u32,
}

impl Default for ProportionsConfig {
    fn default() -> Self {
        ProportionsConfig {
            learn: true,
            learn_from_images: false,
            first_fit_keyframes: 8,
            max_keyframes: 32,
            min_markers: 16,
            min_spread: 0.35,
            prior_sigma: 0.1,
            min_sigma_px: 1.0,
            max_keyframe_rms_mm: 2.0,
            max_rms_mm: 0.45,
            max_rms_share: 0.75,
            max_iterations: 6,
        }
    }
}

/// Learning the glove's dimensions while tracking markers on its surface
/// (image frames): well-fitted frames of varied shape are kept as
/// keyframes and the glove's disc height, tube radius and cap length
/// ([`crate::model::GloveSurface::with_factors`]) refitted over them, so a
/// glove sewn or printed otherwise than its file says is measured, not
/// taken for a pose.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GloveLearningConfig {
    /// Learn the glove's dimensions.
    pub learn: bool,
    /// Keyframes before the first fit; each later fit waits for twice as many.
    pub first_fit_keyframes: usize,
    /// Keyframes kept at most; the last fit uses this many.
    pub max_keyframes: usize,
    /// Used markers a frame needs to become a keyframe.
    pub min_markers: usize,
    /// How far (radians, joint angles and orientation together) a frame's
    /// pose must be from every keyframe to become one.
    pub min_spread: f64,
    /// Standard deviation of each factor around the glove file: the palm's
    /// half thickness (share of hand length), the logs of the tubes' radius
    /// and of the caps' length.
    pub prior_sigma: [f64; 3],
    /// Marker noise the fit assumes at least, pixels.
    pub min_sigma_px: f64,
    /// Frames fitted worse than this (marker RMS, millimetres at the hand)
    /// do not become keyframes.
    pub max_keyframe_rms_mm: f64,
    /// Cap on the iterations of one fit.
    pub max_iterations: u32,
    /// Smallest change of each factor that is used; a smaller one leaves
    /// the glove file's value. On renders of a glove exactly as its file
    /// says, the factors came out within about half of these.
    pub min_change: [f64; 3],
    /// Weight of the wrist band, against a whole ring, in the refits of
    /// the glove's dimensions. It is their witness of where the palm lies
    /// below the discs, and its errors, mostly the light's at each pose,
    /// partly cancel over keyframes of many poses. Weighed at 0.04, as a
    /// glove's measured `marker_weights` may weigh it, discs 0.02 hand
    /// lengths proud were measured as flat.
    pub wrist_band_weight: f64,
    /// Measure each kind of marker's weight from the residuals of the
    /// well-tracked frames (leverage taken out), in place of the glove
    /// file's or the configuration's.
    pub learn_marker_weights: bool,
    /// Well-tracked frames gathered for each measurement of the marker weights.
    pub marker_weight_frames: u32,
    /// Degrees of freedom, at its weight in force, that each kind's
    /// measured variance is pooled with: a kind seen at few points keeps
    /// about the weight it had.
    pub marker_weight_prior_dof: f64,
}

impl Default for GloveLearningConfig {
    fn default() -> Self {
        GloveLearningConfig {
            learn: true,
            first_fit_keyframes: 8,
            max_keyframes: 32,
            min_markers: 12,
            min_spread: 0.35,
            prior_sigma: [0.02, 0.2, 0.3],
            min_sigma_px: 1.0,
            max_keyframe_rms_mm: 3.0,
            max_iterations: 6,
            min_change: [0.01, 0.1, 0.1],
            wrist_band_weight: 0.3,
            learn_marker_weights: false,
            marker_weight_frames: 50,
            marker_weight_prior_dof: 4.0,
        }
    }
}

/// How the next frame's parameters are predicted (SPEC §5.4).
#[derive(Copy, Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PredictionModel {
    /// Constant velocity with an α-β velocity estimate, from timestamps.
    ConstantVelocity,
    /// The 1994 tracker's `α + 0.8·v(t) + 0.2·v(t−1)`, scaled by time steps.
    Thesis,
    /// No motion: the last pose is the prediction.
    Static,
}

/// Prediction and the motion-continuity term.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PredictionConfig {
    pub model: PredictionModel,
    /// Scale of the velocity correction (1: the α-β filter's own).
    pub velocity_gain: f64,
    /// Share of the estimated velocity the prediction extrapolates. Below 1 it
    /// trades a little lag for much less noise from the velocity estimate; the
    /// motion term widens with speed instead ([`Self::speed_share`]).
    pub velocity_share: f64,
    /// Share of a finger angle's velocity lost each frame, times the share
    /// of the angle the markers leave undetermined (1 − its gain): a hidden
    /// finger stops drifting. 0 turns it off.
    pub velocity_decay: f64,
    /// Share of the velocity kept after an `uncertain` frame (too few
    /// markers, a poor fit, or many set aside). Such a fit's change from
    /// the last one is as likely a drift as a motion; carried on at full
    /// speed, it can run a hand seen by four or five markers away along
    /// the view ray.
    pub uncertain_velocity_keep: f64,
    /// Gaps longer than this (seconds) predict no motion across them.
    pub max_gap: f64,
    /// Motion-term standard deviation of the wrist position, metres.
    pub sigma_position: f64,
    /// Motion-term standard deviation of the orientation, radians.
    pub sigma_orientation: f64,
    /// Motion-term standard deviation of each joint angle, radians.
    pub sigma_angle: f64,
    /// Share of each parameter's predicted change added (in quadrature) to
    /// its standard deviation: fast motion is predicted less surely.
    pub speed_share: f64,
}

impl Default for PredictionConfig {
    fn default() -> Self {
        PredictionConfig {
            model: PredictionModel::ConstantVelocity,
            velocity_gain: 1.5,
            velocity_share: 0.6,
            velocity_decay: 0.51,
            uncertain_velocity_keep: 0.0,
            max_gap: 0.5,
            sigma_position: 0.01,
            sigma_orientation: 0.1,
            sigma_angle: 0.15,
            speed_share: 0.3,
        }
    }
}

/// Choosing among several candidates for one point (SPEC §6).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CorrespondenceConfig {
    /// The nearest candidate wins outright when the next is farther by this
    /// factor plus [`Self::ambiguity_px`]; otherwise tentative fits decide.
    pub ambiguity_ratio: f64,
    /// See [`Self::ambiguity_ratio`], pixels.
    pub ambiguity_px: f64,
    /// At most this many tentative fits per frame.
    pub max_tentative_fits: usize,
    /// A used marker farther than this from the fitted model (millimetres at
    /// the hand's depth) is set aside as an outlier and the fit redone.
    pub outlier_mm: f64,
    /// A candidate that names only its finger may take a point only within
    /// this distance of the point's projection (millimetres at the hand's
    /// depth); farther ones are left out as spurious. 0 (the default) sets
    /// no bound. Without it a finger-coloured blob across the frame is
    /// forced onto the finger whenever the finger has a point to spare, so
    /// it suits scenes with clutter in the glove's colours. It is off by
    /// default because a finger the prediction has wrong by more than the
    /// gate cannot get its markers back.
    pub gate_mm: f64,
    /// Cost (in squared marker σ) of each point the fitted hand would show
    /// but that has no marker; 0 turns off reasoning about hidden points.
    pub hidden_weight: f64,
    /// Markers that name only their finger: cost (in squared marker σ) of
    /// an assignment that leaves a point without a candidate while a point
    /// farther out on the finger takes one — a seen tip with its PIP
    /// hidden — and such a best assignment is always weighed against the
    /// others by tentative fits. A finger hides its tip long before its PIP,
    /// yet without this cost the tracker often chose "tip seen, PIP
    /// hidden". Off (0) by default for now: with noise, spurious and
    /// dropped markers together some lists then run away along the view ray.
    pub skipped_point_cost: f64,
    /// Markers that name only their finger: let a finger's assignment leave
    /// one candidate out as spurious (beyond those the counts force) when
    /// its tentative fit says so. Off by default: on exact markers with
    /// occlusion it left real candidates out more often than it caught
    /// spurious ones.
    pub leave_out_spurious: bool,
    /// Weight of a wrist band found in an image, times its score: its
    /// centroid moves with the light (the band's dim side is not told from
    /// grey) and with what the hand hides of it: at the true poses of
    /// renders 0.8–1.8 px where a whole ring's strays 0.2 px. The weight
    /// those errors give, 0.04, tracked no better (docs/TUNING.md).
    pub image_wrist_weight: f64,
    /// Weight, times its score, of a disc on the back of the palm (MCPs and
    /// the thumb's CMC) found in an image. A disc's centroid strays 0.1 px
    /// where a ring's strays 0.5 px and more when bent or cut, so the
    /// discs, not the finger markers, should say where the palm is. The
    /// weight scales the squared residual inside the robust loss: 20 treats
    /// a disc as a 0.22 px measurement that gives way past a pixel.
    pub image_disc_weight: f64,
    /// Weight, times its score, of a ring the prediction shows mostly
    /// hidden ([`crate::model::MarkerModel::ring_mostly_hidden`]): such
    /// rings' centroids lie several pixels from the model's, against under
    /// a pixel for rings seen whole.
    pub mostly_hidden_ring_weight: f64,
    /// Weight, times its score, of a fingertip cap found in an image.
    pub image_cap_weight: f64,
}

impl CorrespondenceConfig {
    /// The image weights as [`MarkerWeights`]: the weights of a glove that
    /// neither says nor has measured its own.
    pub fn marker_weights(&self) -> MarkerWeights {
        MarkerWeights {
            disc: self.image_disc_weight,
            mostly_hidden_ring: self.mostly_hidden_ring_weight,
            cap: self.image_cap_weight,
            wrist_band: self.image_wrist_weight,
        }
    }
}

impl Default for CorrespondenceConfig {
    fn default() -> Self {
        CorrespondenceConfig {
            ambiguity_ratio: 2.0,
            ambiguity_px: 3.0,
            max_tentative_fits: 4,
            outlier_mm: 15.0,
            gate_mm: 0.0,
            hidden_weight: 4.0,
            skipped_point_cost: 0.0,
            leave_out_spurious: false,
            image_wrist_weight: 0.3,
            image_disc_weight: 20.0,
            mostly_hidden_ring_weight: 0.1,
            image_cap_weight: 1.0,
        }
    }
}

/// Quality thresholds and recovery (SPEC §5.5). Residuals are measured in
/// millimetres at the hand's depth, so they mean the same for any camera.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct StatusConfig {
    /// Fewer used markers than this make a frame `uncertain`.
    pub min_markers: usize,
    /// Marker RMS above this triggers the multi-start refit.
    pub trouble_rms_mm: f64,
    /// Mean 3D jump from the prediction above this triggers it too, metres.
    pub trouble_jump: f64,
    /// So does a marker RMS this many times the running noise estimate.
    pub trouble_noise_ratio: f64,
    /// The noise estimate is taken as at least this, pixels.
    pub noise_floor_px: f64,
    /// Share of each tracked frame's RMS in the running noise estimate.
    pub noise_rate: f64,
    /// Frames whose RMS exceeds the estimate by this factor do not update it.
    pub noise_gate: f64,
    /// Take the fit's marker noise from the running estimate (`None`: the
    /// fit configuration's fixed value).
    pub adaptive_sigma: Option<AdaptiveSigma>,
    /// A refit from other starts replaces the fit only when it lowers the
    /// marker and constraint cost by this share of it (at least 1 σ²).
    pub recovery_margin: f64,
    /// Troubled frames at most that pass without a search from scratch (and
    /// without sorting a simple glove's candidates afresh) after such a
    /// search left the frame in trouble: the wait starts at 1 and doubles
    /// while searches fail; refits from nearby shapes still run on every
    /// troubled frame. 0 searches on every one. On the tuning sets 4 cut
    /// the iterations of rendered frames by a quarter and of the simple
    /// glove's marker lists by a third, at the same error.
    pub max_search_wait: u32,
    /// With markers that name only their finger and fewer than three palm
    /// points among them, the search from other shapes or from scratch may
    /// not move the hand's depth by more than this share (as a log ratio)
    /// of the predicted depth: a hand seen by a few PIPs and tips fits
    /// them exactly at many depths. 0 turns it off.
    pub unanchored_depth_jump: f64,
    /// A frame that set aside more than this share of its markers as
    /// outliers is `uncertain` (as many as it kept: `lost`).
    pub rejected_share: f64,
    /// Marker RMS up to this is `tracking`.
    pub uncertain_rms_mm: f64,
    /// So is an RMS up to this many times the running noise estimate: a
    /// fit its refits left that far above the frame's noise explains the
    /// markers no better than a wrong pose would, and its velocity is
    /// dropped like any `uncertain` frame's.
    pub uncertain_noise_ratio: f64,
    /// A fit puts the hand at a depth its rings' areas contradict by more
    /// than this share (the median, over rings seen whole from the side,
    /// of the depth each one's area gives): it is tried again at their
    /// depth and moved there if the markers allow, its motion restarted.
    /// With few markers a wrong pose can explain them at the wrong depth
    /// and ride its own velocity away; the areas say how far away the hand
    /// is. On 36 tuning renders (20 at 640×480, 16 at 1280×720) the depth
    /// the rings give was within 5 % of the truth on most frames, and MPJPE
    /// went 8.87 → 8.66 and 9.30 → 8.59 mm (0.1: 8.82 and 8.49; 0.15: 8.62
    /// and 8.74). 0 turns the check off.
    pub ring_size_tolerance: f64,
    /// Rings the check needs before it speaks.
    pub ring_size_min_rings: usize,
    /// A whole ring's detected area over the model's `2·r·w·sin θ·f²/z²`
    /// (paint width `w` along the bone, the finger's radius `r`): about 1
    /// on the renders. Not positive: the check is off.
    pub ring_area_scale: f64,
    /// Marker RMS above this is `lost`.
    pub lost_rms_mm: f64,
    /// How long the hand may go without enough markers before it is `lost`, seconds.
    pub max_coast: f64,
}

impl Default for StatusConfig {
    fn default() -> Self {
        StatusConfig {
            min_markers: 5,
            trouble_rms_mm: 5.0,
            trouble_jump: 0.04,
            trouble_noise_ratio: 2.5,
            noise_floor_px: 0.5,
            noise_rate: 0.03,
            noise_gate: 1.5,
            adaptive_sigma: Some(AdaptiveSigma::default()),
            recovery_margin: 0.2,
            max_search_wait: 4,
            unanchored_depth_jump: 0.1,
            rejected_share: 0.25,
            uncertain_rms_mm: 7.0,
            uncertain_noise_ratio: 4.0,
            ring_size_tolerance: 0.12,
            ring_size_min_rings: 3,
            ring_area_scale: 1.0,
            lost_rms_mm: 20.0,
            max_coast: 0.5,
        }
    }
}

/// How the running marker RMS becomes the fit's marker noise.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AdaptiveSigma {
    /// σ = this × RMS. Below 1 the markers count for a little more than
    /// their scatter says, which keeps a noisy track from lagging its prediction.
    pub rms_to_sigma: f64,
    /// Lower bound, pixels.
    pub min_px: f64,
    /// Upper bound, pixels.
    pub max_px: f64,
}

impl Default for AdaptiveSigma {
    fn default() -> Self {
        AdaptiveSigma {
            rms_to_sigma: 0.7,
            min_px: 0.3,
            max_px: 5.0,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sequence::parse_json;

    fn error_of(text: &str) -> String {
        parse_json::<TrackerConfig>(text).unwrap_err().to_string()
    }

    #[test]
    fn a_partial_tuning_parses_and_the_default_round_trips() {
        let config: TrackerConfig = parse_json(
            r#"{"fit": {"marker_sigma_px": 2.0}, "budget": {"iterations_per_frame": 90}}"#,
        )
        .unwrap();
        assert_eq!(config.fit.marker_sigma_px, 2.0);
        assert_eq!(config.budget.iterations_per_frame, Some(90));
        let text = serde_json::to_string(&TrackerConfig::default()).unwrap();
        assert_eq!(
            parse_json::<TrackerConfig>(&text).unwrap(),
            TrackerConfig::default()
        );
    }

    #[test]
    fn a_misspelt_key_anywhere_in_a_tuning_is_an_error_naming_it() {
        let e = error_of(r#"{"fitt": {"marker_sigma_px": 2.0}}"#);
        assert!(e.contains("unknown field `fitt`"), "{e}");
        let e = error_of(r#"{"fit": {"stabilisers": {"hiden_curl": 0.0}}}"#);
        assert!(e.contains("fit.stabilisers"), "{e}");
        assert!(e.contains("unknown field `hiden_curl`"), "{e}");
        let e = error_of(r#"{"status": {"adaptive_sigma": {"min": 0.5}}}"#);
        assert!(e.contains("unknown field `min`"), "{e}");
        let e = error_of(r#"{"fit": {"robust_loss": {"kind": "squared", "scale": 2.0}}}"#);
        assert!(e.contains("unknown field `scale`"), "{e}");
        assert!(!e.contains('\n'), "one line: {e:?}");
    }
}
