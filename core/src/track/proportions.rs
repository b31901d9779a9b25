//! Learning the hand's proportions while tracking (see [`ProportionsConfig`]).

use serde::{Deserialize, Serialize};

use super::{Outcome, ProportionsConfig, Tracker};
use crate::fit::{Keyframe, LogProportions, ProportionsProblem, fit_proportions};
use crate::model::{Finger, HandGeometry, Joint, NUM_PROPORTIONS, Pose, Proportions};

/// Iteration cap of a keyframe's refit.
const REFIT_ITERATIONS: u32 = 20;

/// What the tracker has learned of the hand so far.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub(super) struct ProportionLearning {
    /// The assumed hand the learned factors apply to (set at the first keyframe).
    base: Option<HandGeometry>,
    /// Frames of varied shape that fitted well.
    keyframes: Vec<Keyframe>,
    /// The learned log factors.
    theta: Option<LogProportions>,
    /// Keyframes at which the last fit ran.
    fitted_at: usize,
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

impl ProportionLearning {
    /// Whether a fit is due with `config` (the keyframes doubled since the last).
    fn fit_due(&self, config: &ProportionsConfig) -> bool {
        let n = self.keyframes.len();
        let next = if self.fitted_at == 0 {
            config.first_fit_keyframes
        } else {
            (2 * self.fitted_at).min(config.max_keyframes)
        };
        n >= next && n > self.fitted_at
    }

    /// Whether every keyframe has been collected and used.
    fn done(&self, config: &ProportionsConfig) -> bool {
        self.fitted_at >= config.max_keyframes
    }
}

impl Tracker {
    /// Keeps a well-tracked frame as a keyframe if its pose is new, and
    /// refits the proportions when enough new keyframes have come in.
    pub(super) fn learn_proportions(&mut self, outcome: &Outcome) {
        let config = &self.config.proportions;
        if !config.learn
            || (!config.learn_from_images && !self.marker_model().is_on_joints())
            || self.hand.proportions == Proportions::Measured
            || self.learning.done(config)
            || outcome.targets.count() < config.min_markers
            || outcome.fit.rms_px * self.mm_per_px(&outcome.fit.pose) > config.max_keyframe_rms_mm
        {
            return;
        }
        let pose = outcome.fit.pose;
        if self
            .learning
            .keyframes
            .iter()
            .any(|k| spread(&k.pose, &pose) < config.min_spread)
        {
            return;
        }
        if self.learning.base.is_none() {
            self.learning.base = Some(self.hand.clone());
        }
        self.learning.keyframes.push(Keyframe {
            targets: outcome.targets,
            pose,
        });
        self.model_revision += 1;
        if self.learning.fit_due(config) {
            self.refit_proportions();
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

    fn refit_proportions(&mut self) {
        let Some(base) = &self.learning.base else {
            return;
        };
        let config = &self.config.proportions;
        // What keyframes leave unexplained is mostly the model's (what the
        // factors cannot say, where a marker really sits), not sensor noise:
        // weighed as noise, it would set the keyframes' good points aside.
        let mut fit_config = self.scratch.fit_config.clone();
        fit_config.marker_sigma_px = fit_config.marker_sigma_px.max(config.min_sigma_px);
        // Likeness between fingers and the hidden curl are priors on poses
        // that shapes could satisfy: left in, they would teach the bones
        // to make fingers alike or curled.
        let stabilisers = &mut fit_config.stabilisers;
        (
            stabilisers.mcp_alike,
            stabilisers.pip_alike,
            stabilisers.hidden_curl,
        ) = (0.0, 0.0, 0.0);
        // Refits start from the keyframe's last pose, a small change away.
        fit_config.max_iterations = fit_config.max_iterations.min(REFIT_ITERATIONS);
        let free = self.measurable_proportions();
        let problem = ProportionsProblem {
            base,
            markers: &self.marker_model,
            camera: &self.camera,
            fit: &fit_config,
            prior_sigma: config.prior_sigma,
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
            .unbudgeted(|fitter| fit_proportions(fitter, &problem, keyframes, &mut theta));
        let keyframes = self.learning.keyframes.len().max(1) as f64;
        let mm_per_px = self
            .learning
            .keyframes
            .iter()
            .map(|k| self.mm_per_px(&k.pose))
            .sum::<f64>()
            / keyframes;
        if fit.rms_px * mm_per_px <= config.max_rms_mm
            || fit.rms_px <= config.max_rms_share * fit.rms_before_px
        {
            self.learning.theta = Some(theta);
            self.hand = base.with_proportions(&theta.map(f64::exp));
        }
        self.learning.fitted_at = self.learning.keyframes.len();
    }
}
