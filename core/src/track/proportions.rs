//! Learning what the tracker assumed while it tracks: the hand's
//! proportions (see [`super::ProportionsConfig`]) and the glove's dimensions (see
//! [`super::GloveLearningConfig`]). Both keep well-fitted frames of varied shape as
//! keyframes and refit their factors over them ([`fit_factors`]).

use serde::{Deserialize, Serialize};

use super::noise::reweigh;
use super::{Outcome, Tracker};
use crate::fit::{FactorsProblem, FitConfig, Keyframe, Shaped, fit_factors, proportions_shape};
use crate::model::{
    Finger, GloveFactors, GloveSurface, HandGeometry, Joint, MarkerModel, MarkerSizes,
    MarkerWeights, NUM_GLOVE_FACTORS, NUM_PROPORTIONS, Pose, Proportions,
};

/// Iteration cap of a keyframe's refit.
const REFIT_ITERATIONS: u32 = 20;

/// What the tracker has learned of one kind of factor so far.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(bound(
    serialize = "B: Serialize, [f64; N]: Serialize",
    deserialize = "B: Deserialize<'de>, [f64; N]: Deserialize<'de>"
))]
pub(super) struct Learning<B, const N: usize> {
    /// What the learned factors apply to (set at the first keyframe).
    base: Option<B>,
    /// Frames of varied shape that fitted well.
    pub(super) keyframes: Vec<Keyframe>,
    /// The learned factors.
    theta: Option<[f64; N]>,
    /// Keyframes at which the last fit ran.
    fitted_at: usize,
}

impl<B, const N: usize> Default for Learning<B, N> {
    fn default() -> Self {
        Learning {
            base: None,
            keyframes: Vec::new(),
            theta: None,
            fitted_at: 0,
        }
    }
}

/// The hand's proportions, as log factors on the assumed hand.
pub(super) type ProportionLearning = Learning<HandGeometry, NUM_PROPORTIONS>;

/// The glove's dimensions, as [`GloveFactors`] on the glove file's.
pub(super) type GloveLearning = Learning<(GloveSurface, MarkerSizes), NUM_GLOVE_FACTORS>;

/// When keyframes are kept and fits run.
struct Schedule {
    first_fit_keyframes: usize,
    max_keyframes: usize,
    min_markers: usize,
    min_spread: f64,
    max_keyframe_rms_mm: f64,
}

/// The schedule of a learning configuration: both carry these fields
/// under the same names.
macro_rules! schedule_of {
    ($config:expr) => {
        Schedule {
            first_fit_keyframes: $config.first_fit_keyframes,
            max_keyframes: $config.max_keyframes,
            min_markers: $config.min_markers,
            min_spread: $config.min_spread,
            max_keyframe_rms_mm: $config.max_keyframe_rms_mm,
        }
    };
}

/// The learned glove factors the tracker uses: the glove file stands for a
/// factor that moved less than `min_change`, since the marker model's own
/// errors move the factors a little on a glove exactly as its file says.
fn factors_in_use(theta: &GloveFactors, min_change: &GloveFactors) -> GloveFactors {
    std::array::from_fn(|i| {
        if theta[i].abs() >= min_change[i] {
            theta[i]
        } else {
            0.0
        }
    })
}

/// How different two poses' shapes and orientations are, radians.
fn spread(a: &Pose, b: &Pose) -> f64 {
    let angles: f64 = a
        .angles
        .iter()
        .zip(&b.angles)
        .map(|(x, y)| (x - y) * (x - y))
        .sum();
    angles.sqrt() + a.orientation.angle_to(&b.orientation)
}

impl<B, const N: usize> Learning<B, N> {
    /// Whether a fit is due (the keyframes doubled since the last).
    fn fit_due(&self, schedule: &Schedule) -> bool {
        let n = self.keyframes.len();
        let next = if self.fitted_at == 0 {
            schedule.first_fit_keyframes
        } else {
            (2 * self.fitted_at).min(schedule.max_keyframes)
        };
        n >= next && n > self.fitted_at
    }

    /// Whether every keyframe has been collected and used.
    fn done(&self, schedule: &Schedule) -> bool {
        self.fitted_at >= schedule.max_keyframes
    }

    /// Keeps `keyframe` if it is new enough; whether a fit is due now.
    fn offer(
        &mut self,
        schedule: &Schedule,
        keyframe: Keyframe,
        base: impl FnOnce() -> B,
    ) -> Option<bool> {
        if self
            .keyframes
            .iter()
            .any(|k| spread(&k.pose, &keyframe.pose) < schedule.min_spread)
        {
            return None;
        }
        self.base.get_or_insert_with(base);
        self.keyframes.push(keyframe);
        Some(self.fit_due(schedule))
    }

    /// Mean millimetres per pixel over the keyframes.
    fn mm_per_px(&self, tracker: &Tracker) -> f64 {
        let n = self.keyframes.len().max(1) as f64;
        self.keyframes
            .iter()
            .map(|k| tracker.mm_per_px(&k.pose))
            .sum::<f64>()
            / n
    }
}

impl Tracker {
    /// Keeps a well-tracked frame as a keyframe if its pose is new, and
    /// refits what is learned when enough new keyframes have come in.
    pub(super) fn learn(&mut self, outcome: &Outcome) {
        let on_surface = !self.marker_model.is_on_joints();
        let keyframe = Keyframe {
            targets: outcome.targets,
            pose: outcome.fit.pose,
            views: on_surface.then(|| self.marker_model.views()),
        };
        let rms_mm = outcome.fit.rms_px * self.mm_per_px(&outcome.fit.pose);
        let markers = outcome.targets.count();
        let welcome = |schedule: &Schedule| {
            markers >= schedule.min_markers && rms_mm <= schedule.max_keyframe_rms_mm
        };

        let config = &self.config.proportions;
        let schedule = schedule_of!(config);
        if config.learn
            && (config.learn_from_images || !on_surface)
            && self.hand.proportions != Proportions::Measured
            && !self.learning.done(&schedule)
            && welcome(&schedule)
        {
            let hand = &self.hand;
            if let Some(due) = self.learning.offer(&schedule, keyframe, || hand.clone()) {
                self.model_revision += 1;
                if due {
                    self.refit_proportions();
                }
            }
        }

        let config = &self.config.glove;
        let schedule = schedule_of!(config);
        if let Some(glove) = self.marker_model.glove()
            && config.learn
            && !self.glove_learning.done(&schedule)
            && welcome(&schedule)
            && let Some(due) = self
                .glove_learning
                .offer(&schedule, keyframe, || glove.clone())
        {
            if let Some(ratio) = self.size_ratio(&outcome.fit.pose, &outcome.targets) {
                self.ring_areas.push(ratio * ratio);
            }
            self.model_revision += 1;
            if due {
                self.refit_glove();
            }
        }
    }

    /// The factors the glove's markers measure: the palm's when the wrist
    /// and three chain bases are marked, a bone's when both its ends are.
    fn measurable_proportions(&self) -> [bool; NUM_PROPORTIONS] {
        let marked = |j: Joint| self.is_marked(j);
        let bases = Finger::ALL.iter().filter(|f| marked(f.joints()[0])).count();
        let palm = marked(Joint::Wrist) && bases >= 3;
        std::array::from_fn(|i| match i {
            0 | 1 => palm,
            _ => {
                let (finger, bone) = ((i - 2) / 3, (i - 2) % 3);
                let joints = Finger::ALL[finger].joints();
                marked(joints[bone]) && marked(joints[bone + 1])
            }
        })
    }

    /// The glove factors the marked points measure: the palm's thickness by
    /// its discs, the tubes' radius by the rings, the caps' length by the caps.
    fn measurable_glove_factors(&self) -> [bool; NUM_GLOVE_FACTORS] {
        let marked = |segment: usize| {
            Finger::ALL
                .iter()
                .any(|f| self.is_marked(f.joints()[segment]))
        };
        [marked(0), marked(1) || marked(2), marked(3)]
    }

    /// The fit a keyframe's refit uses while factors are learned.
    fn learning_fit_config(&self, min_sigma_px: f64) -> FitConfig {
        // What keyframes leave unexplained is mostly the model's (what the
        // factors cannot say, where a marker really sits), not sensor noise:
        // weighed as noise, it would set the keyframes' good points aside.
        let mut fit_config = self.scratch.fit_config.clone();
        fit_config.marker_sigma_px = fit_config.marker_sigma_px.max(min_sigma_px);
        // Likeness between fingers and the hidden curl are priors on poses
        // that the factors could satisfy: left in, they would teach the
        // bones to make fingers alike or curled.
        let stabilisers = &mut fit_config.stabilisers;
        (
            stabilisers.mcp_alike,
            stabilisers.pip_alike,
            stabilisers.hidden_curl,
        ) = (0.0, 0.0, 0.0);
        // Refits start from the keyframe's last pose, a small change away.
        fit_config.max_iterations = fit_config.max_iterations.min(REFIT_ITERATIONS);
        fit_config
    }

    fn refit_proportions(&mut self) {
        let Some(base) = &self.learning.base else {
            return;
        };
        let config = &self.config.proportions;
        let fit_config = self.learning_fit_config(config.min_sigma_px);
        let free = self.measurable_proportions();
        let shape = proportions_shape(base, &self.marker_model);
        let problem = FactorsProblem {
            shape: &shape,
            camera: &self.camera,
            fit: &fit_config,
            prior_sigma: [config.prior_sigma; NUM_PROPORTIONS],
            free: &free,
            max_iterations: config.max_iterations,
        };
        let mut theta = self.learning.theta.unwrap_or([0.0; NUM_PROPORTIONS]);
        // Learning is not the frame's own work and runs a handful of times
        // per session: it does not draw on the frame's budget.
        let keyframes = &mut self.learning.keyframes;
        let fit = self
            .scratch
            .fitter
            .unbudgeted(|fitter| fit_factors(fitter, &problem, keyframes, &mut theta));
        let mm_per_px = self.learning.mm_per_px(self);
        if fit.rms_px * mm_per_px <= config.max_rms_mm
            || fit.rms_px <= config.max_rms_share * fit.rms_before_px
        {
            self.learning.theta = Some(theta);
            self.hand = base.with_proportions(&theta.map(f64::exp));
        }
        self.learning.fitted_at = self.learning.keyframes.len();
    }

    fn refit_glove(&mut self) {
        let Some((surface, sizes)) = &self.glove_learning.base else {
            return;
        };
        let config = &self.config.glove;
        let fit_config = self.learning_fit_config(config.min_sigma_px);
        let free = self.measurable_glove_factors();
        let hand = &self.hand;
        let shape = |factors: &GloveFactors| {
            let (surface, sizes) = surface.with_factors(sizes, factors);
            Shaped {
                hand: hand.clone(),
                markers: MarkerModel::on_surface(hand, &surface, &sizes),
            }
        };
        let problem = FactorsProblem {
            shape: &shape,
            camera: &self.camera,
            fit: &fit_config,
            prior_sigma: config.prior_sigma,
            free: &free,
            max_iterations: config.max_iterations,
        };
        let mut theta = self
            .glove_learning
            .theta
            .unwrap_or([0.0; NUM_GLOVE_FACTORS]);
        let in_force = self.marker_weights();
        let learning = MarkerWeights {
            wrist_band: config.wrist_band_weight,
            ..in_force
        };
        let keyframes = &mut self.glove_learning.keyframes;
        let reweighed = learning != in_force;
        if reweighed {
            reweigh(keyframes, &self.marker_model, &in_force, &learning);
        }
        self.scratch
            .fitter
            .unbudgeted(|fitter| fit_factors(fitter, &problem, keyframes, &mut theta));
        if reweighed {
            reweigh(keyframes, &self.marker_model, &learning, &in_force);
        }
        let in_use = factors_in_use(&theta, &config.min_change);
        let weights = self.marker_model.weights().copied();
        let views = self.marker_model.views();
        let mut markers = shape(&in_use).markers.with_weights(weights);
        markers.set_views(&views);
        self.marker_model = markers;
        self.glove_learning.theta = Some(theta);
        self.glove_learning.fitted_at = self.glove_learning.keyframes.len();
    }

    /// Whether this tracker learns the glove's dimensions (markers on a
    /// glove's surface, learning on). A steadied recording is then tracked
    /// twice: the first time measures the glove, the second uses it.
    pub fn learns_glove(&self) -> bool {
        self.config.glove.learn && self.marker_model.glove().is_some()
    }

    /// What the tracker has measured of the glove: `None` until a fit has
    /// run (and for markers on the joints).
    pub fn glove_measurement(&self) -> Option<GloveMeasurement> {
        let (surface, mut sizes) = self.marker_model.glove()?.clone();
        let first_fit = self.config.glove.first_fit_keyframes;
        let ring_area_scale = (self.ring_areas.len() >= first_fit.max(1))
            .then(|| sizes.ring_area_scale * median(&mut self.ring_areas.clone()));
        if let Some(scale) = ring_area_scale {
            sizes.ring_area_scale = scale;
        }
        Some(GloveMeasurement {
            ring_area_scale,
            surface,
            sizes,
            factors: factors_in_use(&self.glove_learning.theta?, &self.config.glove.min_change),
            keyframes: self.glove_learning.keyframes.len(),
            marker_weights: self.learns_marker_weights().then(|| self.marker_weights()),
        })
    }
}

/// The median of `values` (reordered), which must not be empty.
pub(super) fn median(values: &mut [f64]) -> f64 {
    values.sort_by(f64::total_cmp);
    let n = values.len();
    0.5 * (values[(n - 1) / 2] + values[n / 2])
}

/// The glove's dimensions as tracking measured them.
#[derive(Clone, Debug, PartialEq)]
pub struct GloveMeasurement {
    pub surface: GloveSurface,
    pub sizes: MarkerSizes,
    /// The factors on the glove file's dimensions
    /// ([`GloveSurface::with_factors`]).
    pub factors: GloveFactors,
    /// The keyframes they were measured from.
    pub keyframes: usize,
    /// A whole ring's detected area over the model's, the median over the
    /// keyframes (`sizes` carries it); `None` with too few rings seen
    /// whole. Measured, not used while tracking.
    pub ring_area_scale: Option<f64>,
    /// How much each kind of marker weighs, measured from the keyframes'
    /// residuals (`None` when not measured).
    pub marker_weights: Option<MarkerWeights>,
}
