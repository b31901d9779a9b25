//! Scoring descriptors against ground truth (SPEC §9).

use serde::Serialize;

use crate::descriptor::{Descriptor, Status};
use crate::model::{ANGLE_NAMES, NUM_ANGLES, NUM_JOINTS};
use crate::sequence::Truth;

/// Running sums over the frames of one or more sequences.
#[derive(Clone, Debug, Default)]
pub struct Evaluation {
    frames: usize,
    lost: usize,
    uncertain: usize,
    mpjpe: Vec<f64>,
    mpjpe_wrist: Vec<f64>,
    /// Mean point confidence of each frame, beside `mpjpe`.
    confidence: Vec<f64>,
    /// Whether each frame's status was `tracking`, beside `mpjpe`.
    tracking: Vec<bool>,
    /// Frames whose truth carries parameters (synthetic ones).
    param_frames: usize,
    position: f64,
    orientation: f64,
    angles: [f64; NUM_ANGLES],
    /// LM iterations of each frame.
    iterations: Vec<u32>,
}

/// The summary of an [`Evaluation`]. Distances in millimetres, angles in
/// degrees (as the field names say).
#[derive(Clone, Debug, Serialize)]
pub struct EvalReport {
    pub frames: usize,
    /// Mean per-joint position error, camera frame.
    pub mpjpe_mm: f64,
    /// Same, after moving both wrists to the origin.
    pub mpjpe_wrist_relative_mm: f64,
    /// 95th percentile of the per-frame MPJPE.
    pub mpjpe_p95_mm: f64,
    pub lost_share: f64,
    pub uncertain_share: f64,
    /// Mean per-joint position error over the frames whose status is
    /// `tracking` (0 when there are none).
    pub mpjpe_tracking_mm: f64,
    /// Spearman's rank correlation between a frame's mean point confidence
    /// and its MPJPE: −1 when the least confident frames are exactly the
    /// worst ones, 0 when confidence says nothing about the error.
    pub confidence_error_rank_correlation: f64,
    /// Frames whose truth has parameters: the parameter errors below are
    /// over these only (a real recording's truth is joints alone).
    pub frames_with_params: usize,
    /// Mean wrist position error, centimetres.
    pub position_error_cm: f64,
    /// Mean orientation error, degrees.
    pub orientation_error_deg: f64,
    /// Mean absolute error per named angle, degrees.
    pub angle_error_deg: Vec<(String, f64)>,
    /// Mean over all angles, degrees.
    pub mean_angle_error_deg: f64,
    pub iterations_per_frame: f64,
    /// Median, 99th percentile and largest of the LM iterations one frame spent.
    pub iterations_p50: u32,
    pub iterations_p99: u32,
    pub iterations_max: u32,
}

impl Evaluation {
    /// Adds one frame.
    pub fn add(&mut self, d: &Descriptor, truth: &Truth) {
        self.frames += 1;
        self.lost += usize::from(d.status == Status::Lost);
        self.uncertain += usize::from(d.status == Status::Uncertain);
        self.iterations.push(d.quality.iterations);
        let dist = |a: [f64; 3], b: [f64; 3]| {
            ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
        };
        let (w, tw) = (d.joints[0], truth.joints[0]);
        let mut abs = 0.0;
        let mut rel = 0.0;
        for j in 0..NUM_JOINTS.min(truth.joints.len()) {
            let (p, q) = (d.joints[j], truth.joints[j]);
            abs += dist(p, q);
            rel += dist(
                [p[0] - w[0], p[1] - w[1], p[2] - w[2]],
                [q[0] - tw[0], q[1] - tw[1], q[2] - tw[2]],
            );
        }
        self.mpjpe.push(abs / NUM_JOINTS as f64);
        self.mpjpe_wrist.push(rel / NUM_JOINTS as f64);
        self.confidence
            .push(d.quality.confidence.iter().sum::<f64>() / NUM_JOINTS as f64);
        self.tracking.push(d.status == Status::Tracking);
        let Some(params) = &truth.params else {
            return;
        };
        self.param_frames += 1;
        let (pose, want) = (d.params.to_pose(), params.to_pose());
        self.position += (pose.position - want.position).norm();
        self.orientation += pose.orientation.angle_to(&want.orientation);
        for (i, e) in self.angles.iter_mut().enumerate() {
            *e += (pose.angles[i] - want.angles[i]).abs();
        }
    }

    /// Folds another evaluation in.
    pub fn merge(&mut self, other: &Evaluation) {
        self.frames += other.frames;
        self.lost += other.lost;
        self.uncertain += other.uncertain;
        self.mpjpe.extend_from_slice(&other.mpjpe);
        self.mpjpe_wrist.extend_from_slice(&other.mpjpe_wrist);
        self.confidence.extend_from_slice(&other.confidence);
        self.tracking.extend_from_slice(&other.tracking);
        self.param_frames += other.param_frames;
        self.position += other.position;
        self.orientation += other.orientation;
        for i in 0..NUM_ANGLES {
            self.angles[i] += other.angles[i];
        }
        self.iterations.extend_from_slice(&other.iterations);
    }

    /// The summary so far.
    pub fn report(&self) -> EvalReport {
        let n = self.frames.max(1) as f64;
        let np = self.param_frames.max(1) as f64;
        let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len().max(1) as f64;
        let mut sorted = self.mpjpe.clone();
        sorted.sort_by(f64::total_cmp);
        let p95 = percentile(&sorted, 0.95);
        let mut iterations = self.iterations.clone();
        iterations.sort_unstable();
        let angle_error_deg: Vec<(String, f64)> = ANGLE_NAMES
            .iter()
            .zip(self.angles.iter())
            .map(|(name, e)| (name.to_string(), (e / np).to_degrees()))
            .collect();
        EvalReport {
            frames: self.frames,
            mpjpe_mm: 1000.0 * mean(&self.mpjpe),
            mpjpe_wrist_relative_mm: 1000.0 * mean(&self.mpjpe_wrist),
            mpjpe_p95_mm: 1000.0 * p95.unwrap_or(0.0),
            lost_share: self.lost as f64 / n,
            uncertain_share: self.uncertain as f64 / n,
            mpjpe_tracking_mm: {
                let seen: Vec<f64> = self
                    .mpjpe
                    .iter()
                    .zip(&self.tracking)
                    .filter(|(_, t)| **t)
                    .map(|(e, _)| *e)
                    .collect();
                1000.0 * mean(&seen)
            },
            confidence_error_rank_correlation: rank_correlation(&self.confidence, &self.mpjpe),
            frames_with_params: self.param_frames,
            position_error_cm: 100.0 * self.position / np,
            orientation_error_deg: (self.orientation / np).to_degrees(),
            mean_angle_error_deg: angle_error_deg.iter().map(|(_, e)| e).sum::<f64>()
                / NUM_ANGLES as f64,
            angle_error_deg,
            iterations_per_frame: self.iterations.iter().map(|&i| u64::from(i)).sum::<u64>() as f64
                / n,
            iterations_p50: percentile(&iterations, 0.5).unwrap_or(0),
            iterations_p99: percentile(&iterations, 0.99).unwrap_or(0),
            iterations_max: iterations.last().copied().unwrap_or(0),
        }
    }
}

/// The value below which a share `q` of the `sorted` values lie (nearest
/// rank); `None` for no values.
pub fn percentile<T: Copy>(sorted: &[T], q: f64) -> Option<T> {
    let i = ((sorted.len() as f64 * q) as usize).min(sorted.len().saturating_sub(1));
    sorted.get(i).copied()
}

/// Spearman's rank correlation of two equally long samples (ties share
/// their mean rank); 0 when either is constant or there are fewer than two.
pub fn rank_correlation(a: &[f64], b: &[f64]) -> f64 {
    let (ra, rb) = (ranks(a), ranks(b));
    let n = ra.len().min(rb.len());
    if n < 2 {
        return 0.0;
    }
    let mean = (n as f64 - 1.0) / 2.0;
    let (mut sab, mut saa, mut sbb) = (0.0, 0.0, 0.0);
    for i in 0..n {
        let (x, y) = (ra[i] - mean, rb[i] - mean);
        sab += x * y;
        saa += x * x;
        sbb += y * y;
    }
    if saa == 0.0 || sbb == 0.0 {
        0.0
    } else {
        sab / (saa * sbb).sqrt()
    }
}

/// Rank of each value from 0, ties given the mean of their ranks.
fn ranks(values: &[f64]) -> Vec<f64> {
    let mut order: Vec<usize> = (0..values.len()).collect();
    order.sort_by(|&i, &j| values[i].total_cmp(&values[j]));
    let mut out = vec![0.0; values.len()];
    let mut start = 0;
    while start < order.len() {
        let mut end = start + 1;
        while end < order.len() && values[order[end]] == values[order[start]] {
            end += 1;
        }
        let rank = (start + end - 1) as f64 / 2.0;
        for &i in &order[start..end] {
            out[i] = rank;
        }
        start = end;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::rank_correlation;
    use approx::assert_relative_eq;

    #[test]
    fn rank_correlation_is_one_for_any_increasing_relation_and_minus_one_for_decreasing() {
        let a = [1.0, 2.0, 3.0, 10.0, 11.0];
        let up = a.map(|x: f64| x.exp());
        let down = a.map(|x| -x * x);
        assert_relative_eq!(rank_correlation(&a, &up), 1.0, epsilon = 1e-12);
        assert_relative_eq!(rank_correlation(&a, &down), -1.0, epsilon = 1e-12);
        assert_eq!(rank_correlation(&a, &[4.0; 5]), 0.0);
    }

    #[test]
    fn tied_values_share_their_rank() {
        // Ranks 0.5, 0.5, 2 against 0, 1, 2: Pearson's r is 1.5 / √3.
        let r = rank_correlation(&[1.0, 1.0, 2.0], &[1.0, 2.0, 3.0]);
        assert_relative_eq!(r, 1.5 / 3f64.sqrt(), epsilon = 1e-12);
    }
}
