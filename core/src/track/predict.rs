//! Motion state and prediction from timestamps (SPEC §5.4).

use serde::{Deserialize, Serialize};

use super::config::{PredictionConfig, PredictionModel};
use crate::fit::Prior;
use crate::model::{ANGLES, HandGeometry, NUM_PARAMS, ORIENTATION, Pose, PoseDelta};

/// Smallest position gain the velocity update assumes.
const MIN_GAIN: f64 = 0.05;

/// Index, among a finger's four angles, of its distal joint (DIP; the thumb's IP).
const DISTAL: usize = 3;

/// What the tracker knows about the hand's motion.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Motion {
    /// The last fitted pose and its time.
    pub pose: Pose,
    pub t: f64,
    /// Tangent-space velocity per second, and the one before it.
    pub velocity: PoseDelta,
    pub previous_velocity: PoseDelta,
    /// Frames folded in since the start.
    pub updates: u32,
}

impl Motion {
    /// Motion known only from one pose.
    pub fn start(pose: Pose, t: f64) -> Motion {
        Motion {
            pose,
            t,
            velocity: PoseDelta::zeros(),
            previous_velocity: PoseDelta::zeros(),
            updates: 0,
        }
    }

    /// The tangent velocity per second the prediction goes on at: what the
    /// tracker takes the hand's motion to be.
    pub fn rate(&self, config: &PredictionConfig) -> PoseDelta {
        self.step(config, 1.0)
    }

    /// How far the prediction goes on in `dt` seconds.
    fn step(&self, config: &PredictionConfig, dt: f64) -> PoseDelta {
        match config.model {
            PredictionModel::ConstantVelocity => self.velocity * (dt * config.velocity_share),
            PredictionModel::Thesis => (self.velocity * 0.8 + self.previous_velocity * 0.2) * dt,
            PredictionModel::Static => PoseDelta::zeros(),
        }
    }

    /// The pose expected at time `t`, angles kept within the hand's limits.
    pub fn predict(&self, config: &PredictionConfig, hand: &HandGeometry, t: f64) -> Pose {
        let dt = (t - self.t).clamp(0.0, config.max_gap);
        let mut pose = self.pose.retract(&self.step(config, dt));
        for (a, l) in pose.angles.iter_mut().zip(hand.limits.iter()) {
            *a = a.clamp(l[0], l[1]);
        }
        pose
    }

    /// Folds in the pose fitted at time `t`. `gains` says, per parameter,
    /// how far the fit moved from the prediction toward what the markers
    /// alone would say (0: held by the motion term, 1: by the markers): the
    /// velocity is corrected by the innovation that step stands for, with
    /// the Benedict–Bordner α-β relation, so a firm motion term does not
    /// starve the velocity estimate and make the track lag.
    pub fn update(
        &mut self,
        config: &PredictionConfig,
        pose: Pose,
        predicted: &Pose,
        gains: &[f64; NUM_PARAMS],
        t: f64,
    ) {
        let dt = t - self.t;
        if !(dt > 0.0 && dt <= config.max_gap) {
            self.previous_velocity = PoseDelta::zeros();
            self.velocity = PoseDelta::zeros();
        } else if config.model == PredictionModel::ConstantVelocity && self.updates > 0 {
            let innovation = pose.minus(predicted) / dt;
            self.previous_velocity = self.velocity;
            for i in 0..NUM_PARAMS {
                let alpha = gains[i].clamp(MIN_GAIN, 1.0);
                // β/α of Benedict–Bordner (β = α²/(2 − α)) times the step, α·residual.
                self.velocity[i] += config.velocity_gain * alpha / (2.0 - alpha) * innovation[i];
                // An angle the markers barely determine is carried by its
                // velocity alone: let that fade rather than drive it on. Not
                // the distal joints, which move with their neighbour through
                // the coupling (a term the gain does not count).
                if i >= ANGLES && (i - ANGLES) % 4 != DISTAL {
                    self.velocity[i] *= 1.0 - config.velocity_decay * (1.0 - alpha);
                }
            }
        } else {
            self.previous_velocity = self.velocity;
            self.velocity = pose.minus(&self.pose) / dt;
        }
        self.pose = pose;
        self.t = t;
        self.updates += 1;
    }

    /// Keeps only `keep` of the velocity: after a frame the markers hardly
    /// fix, what it moved by is no speed to go on at.
    pub fn damp_velocity(&mut self, keep: f64) {
        self.velocity *= keep;
        self.previous_velocity *= keep;
    }

    /// The motion-continuity term around a predicted pose, with no motion known.
    pub fn base_prior(config: &PredictionConfig, predicted: Pose) -> Prior {
        let mut sigma = [config.sigma_angle; NUM_PARAMS];
        sigma[..ORIENTATION].fill(config.sigma_position);
        sigma[ORIENTATION..ANGLES].fill(config.sigma_orientation);
        Prior {
            pose: predicted,
            sigma,
        }
    }

    /// The motion-continuity term around the pose predicted for time `t`:
    /// a prediction is the less certain the further it extrapolates.
    pub fn prior(&self, config: &PredictionConfig, predicted: Pose, t: f64) -> Prior {
        let mut prior = Motion::base_prior(config, predicted);
        let dt = (t - self.t).clamp(0.0, config.max_gap);
        for (s, v) in prior.sigma.iter_mut().zip(self.velocity.iter()) {
            *s = s.hypot(config.speed_share * v * dt);
        }
        prior
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use nalgebra::{UnitQuaternion, Vector3};

    #[test]
    fn constant_motion_is_predicted_across_uneven_time_steps() {
        let hand = HandGeometry::default();
        let config = PredictionConfig {
            velocity_gain: 1.0,
            velocity_share: 1.0,
            ..PredictionConfig::default()
        };
        let at = |t: f64| {
            let mut angles = [0.2; 20];
            angles[5] = 0.2 + 0.5 * t;
            Pose::new(
                Vector3::new(0.1 * t, 0.0, 0.5),
                UnitQuaternion::from_euler_angles(0.0, 0.0, 0.4 * t),
                angles,
            )
        };
        let mut m = Motion::start(at(0.0), 0.0);
        let all = [1.0; NUM_PARAMS];
        let p = m.predict(&config, &hand, 0.03);
        m.update(&config, at(0.03), &p, &all, 0.03);
        let p = m.predict(&config, &hand, 0.1);
        m.update(&config, at(0.1), &p, &all, 0.1);
        let p = m.predict(&config, &hand, 0.2);
        assert_relative_eq!(p.position, at(0.2).position, epsilon = 1e-9);
        assert_relative_eq!(p.angles[5], at(0.2).angles[5], epsilon = 1e-9);
        assert!(p.orientation.angle_to(&at(0.2).orientation) < 1e-9);
        // A long gap predicts no further than max_gap.
        let far = m.predict(&config, &hand, 10.0);
        assert_relative_eq!(far.position.x, 0.1 * (0.1 + config.max_gap), epsilon = 1e-9);
    }
}
