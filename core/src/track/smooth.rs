//! Offline tracking of a recorded sequence: every frame is known in advance,
//! so each frame's pose can draw on the frames after it. By default the
//! joint angles and the depth are steadied over the recording
//! ([`steady_recording`]); `Passes` also tracks the hand forward and
//! backward in time and combines the two passes per frame (a two-filter
//! smoother).
//!
//! A causal pass's error is mostly its motion term's lag and the noise of
//! its velocity estimate; the backward pass's comes from the frames after,
//! so the two are largely independent and their mean is better than either.
//! Streaming clients cannot wait for the future, so sessions stay causal.

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use super::correspondence::MIN_PALM_ANCHORS;
use super::{DepthSmoothingConfig, Tracker};
use crate::descriptor::{Descriptor, Params, PerAngle, Status, placed};
use crate::model::kinematics::Kinematics;
use crate::model::{HandGeometry, Joint, NUM_ANGLES, NUM_JOINTS, Pose};
use crate::sequence::{Label, Observation};

/// Passes whose points differ by more than this (mean, metres) are in
/// different basins: the better one is kept rather than their mean.
const MAX_DISAGREEMENT: f64 = 0.05;

/// Frames after which a pass counts half as much as a long-settled one.
const SETTLING_FRAMES: f64 = 10.0;

/// How much of a recording each frame's estimate draws on.
#[derive(Copy, Clone, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Smoothing {
    /// Only the frames up to it, as a live session sees them.
    Causal,
    /// Tracked causally, then the joint angles and the depth steadied over
    /// the whole recording ([`steady_recording`]): next to no extra cost.
    #[default]
    Steadied,
    /// Tracked forward and backward, the passes combined, then steadied
    /// as `Steadied`: twice the cost.
    Passes,
}

impl Smoothing {
    /// The smoothing a `causal` and a `smooth` flag ask for; `None` when
    /// both are set (they exclude each other).
    pub fn from_flags(causal: bool, smooth: bool) -> Option<Smoothing> {
        match (causal, smooth) {
            (true, true) => None,
            (true, false) => Some(Smoothing::Causal),
            (false, true) => Some(Smoothing::Passes),
            (false, false) => Some(Smoothing::Steadied),
        }
    }
}

/// Tracks a recording (each frame's timestamp and candidates) with a fresh
/// copy of `setup`.
pub fn track_recording(
    setup: &Tracker,
    frames: &[(f64, Vec<Observation>)],
    smoothing: Smoothing,
) -> Vec<Descriptor> {
    track_recording_and_hand(setup, frames, smoothing).0
}

/// [`track_recording`], and the hand as the tracker ended with it (what it
/// learned of a hand given by its length).
pub fn track_recording_and_hand(
    setup: &Tracker,
    frames: &[(f64, Vec<Observation>)],
    smoothing: Smoothing,
) -> (Vec<Descriptor>, HandGeometry) {
    let (mut descriptors, tracker) = match smoothing {
        Smoothing::Passes => track_passes(setup, frames),
        Smoothing::Causal | Smoothing::Steadied => {
            let mut tracker = setup.fresh();
            if smoothing == Smoothing::Steadied && setup.learns_glove() {
                // A recording measures the glove first, then is tracked with it.
                for (t, o) in frames {
                    tracker.track(*t, o);
                }
                tracker = tracker.fresh();
            }
            let d = frames.iter().map(|(t, o)| tracker.track(*t, o)).collect();
            (d, tracker)
        }
    };
    if smoothing != Smoothing::Causal {
        steady_recording(&tracker, &mut descriptors, frames);
    }
    (descriptors, tracker.hand().clone())
}

/// Steadies a recording's descriptors in place: the joint angles, then the
/// depth ([`steady_poses`]), then each frame's RMS measured again
/// ([`steady_frame`]). `tracker` is the one that tracked the frames (for
/// the marker model the RMS is measured against); `frames` are their
/// timestamps and candidates.
pub fn steady_recording(
    tracker: &Tracker,
    descriptors: &mut [Descriptor],
    frames: &[(f64, Vec<Observation>)],
) {
    let steady: Vec<SteadyFrame> = descriptors.iter().map(SteadyFrame::of).collect();
    let poses = steady_poses(tracker, &steady);
    for (d, pose) in descriptors.iter_mut().zip(&poses) {
        let observations = frames.get(d.frame as usize).map(|(_, o)| &o[..]);
        steady_frame(tracker, d, pose.as_ref(), observations);
    }
}

/// What steadying needs of one frame's descriptor: a recording too long to
/// hold as descriptors is steadied from these (a tenth of the size), and
/// each descriptor finished on its own with [`steady_frame`].
#[derive(Clone, Debug)]
pub struct SteadyFrame {
    t: f64,
    params: Params,
    angle_sd: Option<PerAngle>,
    /// The depth measurement's inputs that a new pose leaves alone.
    lost: bool,
    rms_px: f64,
    markers: usize,
    palm_markers: usize,
    unanchored: bool,
    /// The joints' centroid and the image spread as fitted.
    centroid: [f64; 3],
    spread_px: f64,
}

impl SteadyFrame {
    pub fn of(d: &Descriptor) -> SteadyFrame {
        let (centroid, spread_px) = centroid_and_spread(&d.joints, &d.projected);
        SteadyFrame {
            t: d.t,
            params: d.params,
            angle_sd: d.quality.angle_sd,
            lost: d.status == Status::Lost,
            rms_px: d.quality.rms_px,
            markers: d.used.len(),
            palm_markers: d.used.iter().filter(|j| j.is_palm()).count(),
            unanchored: !d.correspondence.is_empty(),
            centroid: centroid.into(),
            spread_px,
        }
    }
}

/// The steadied pose of each frame: the joint angles smoothed over the
/// recording (see [`crate::track::AngleSmoothingConfig`]; each frame
/// counts by the variance its own markers and constraints gave the angle,
/// `quality.angle_sd`, and frames without one, lost, are carried across),
/// then the hand's depth (see [`crate::track::DepthSmoothingConfig`]: each
/// hand moves along its centroid's view ray to the smoothed depth, as a
/// whole, so its shape and its image position stay; each frame counts by
/// its fit's RMS). `None` where a frame keeps its pose.
pub fn steady_poses(tracker: &Tracker, frames: &[SteadyFrame]) -> Vec<Option<Pose>> {
    let mut poses: Vec<Option<Pose>> = vec![None; frames.len()];
    let times: Vec<f64> = frames.iter().map(|f| f.t).collect();
    // What the depth pass sees: the frame's params, centroid and spread
    // after the angle pass.
    let mut params: Vec<Params> = frames.iter().map(|f| f.params).collect();
    let mut shape: Vec<([f64; 3], f64)> =
        frames.iter().map(|f| (f.centroid, f.spread_px)).collect();
    let angles = &tracker.config().angles;
    if angles.enabled && frames.iter().any(|f| f.angle_sd.is_some()) {
        let mut smoothed: Vec<Pose> = frames.iter().map(|f| f.params.to_pose()).collect();
        let mut measured = vec![None; frames.len()];
        for a in 0..NUM_ANGLES {
            for (m, (f, pose)) in measured.iter_mut().zip(frames.iter().zip(&smoothed)) {
                *m = f
                    .angle_sd
                    .as_ref()
                    .map(|sd| (pose.angles[a], sd.0[a] * sd.0[a]));
            }
            let values = rts_scalar(&times, &measured, angles.acceleration, angles.outlier_gate);
            for ((pose, m), value) in smoothed.iter_mut().zip(&measured).zip(values) {
                if let (Some(_), Some(value)) = (m, value) {
                    pose.angles[a] = value;
                }
            }
        }
        let mut kinematics = Kinematics::default();
        for (i, (f, pose)) in frames.iter().zip(smoothed).enumerate() {
            if f.angle_sd.is_some() {
                kinematics.update(tracker.hand(), &pose);
                let (p, joints, projected) = placed(&kinematics, tracker.camera(), &pose);
                let (centroid, spread) = centroid_and_spread(&joints, &projected);
                params[i] = p;
                shape[i] = (centroid.into(), spread);
                poses[i] = Some(pose);
            }
        }
    }
    let depth = &tracker.config().depth;
    let measured: Vec<Option<(f64, f64)>> = frames
        .iter()
        .zip(&shape)
        .map(|(f, (centroid, spread))| depth_measurement(f, centroid, *spread, depth))
        .collect();
    let smoothed = rts_scalar(&times, &measured, depth.acceleration, depth.outlier_gate);
    for (i, (m, z)) in measured.iter().zip(smoothed).enumerate() {
        let (Some((measured_depth, variance)), Some(z)) = (m, z) else {
            continue;
        };
        let limit = depth.max_shift_sigmas * variance.sqrt();
        let shift = Vector3::from(shape[i].0)
            * ((z - measured_depth).clamp(-limit, limit) / measured_depth);
        let mut pose = params[i].to_pose();
        pose.position += shift;
        poses[i] = Some(pose);
    }
    poses
}

/// Finishes one descriptor of a steadied recording: its pose from
/// [`steady_poses`] if it has one (its velocities stay the tracker's),
/// then its RMS measured again against its frame's candidates
/// (`observations`; `None` leaves the RMS).
pub fn steady_frame(
    tracker: &Tracker,
    d: &mut Descriptor,
    pose: Option<&Pose>,
    observations: Option<&[Observation]>,
) {
    if let Some(pose) = pose {
        d.set_pose(tracker.hand(), tracker.camera(), pose);
    }
    if d.status != Status::Lost
        && let Some(observations) = observations
    {
        let markers = tracker.project_all(&d.params.to_pose());
        d.quality.rms_px = rms_to_nearest(&d.used, &markers, observations);
    }
}

/// Tracks a whole sequence forward and backward and combines the passes.
/// `setup` is a tracker set up for the recording (camera, hand, glove,
/// tuning); the forward pass starts from a fresh copy of it, the backward
/// pass from a fresh copy of the forward one (which may have learned the
/// hand's proportions), and the passes are combined with the hand as the
/// backward pass ends. `frames` holds each
/// frame's timestamp (increasing) and candidates.
pub fn track_smoothed(setup: &Tracker, frames: &[(f64, Vec<Observation>)]) -> Vec<Descriptor> {
    track_passes(setup, frames).0
}

/// [`track_smoothed`], and the tracker as the backward pass ended.
fn track_passes(setup: &Tracker, frames: &[(f64, Vec<Observation>)]) -> (Vec<Descriptor>, Tracker) {
    let Some(last_t) = frames.last().map(|f| f.0) else {
        return (Vec::new(), setup.fresh());
    };
    let pass = |tracker: &mut Tracker,
                times: &mut dyn Iterator<Item = (f64, &Vec<Observation>)>| {
        times
            .map(|(t, o)| {
                let d = tracker.track(t, o);
                PassFrame::after(tracker, d)
            })
            .collect::<Vec<_>>()
    };
    let mut tracker = setup.fresh();
    let ahead = pass(&mut tracker, &mut frames.iter().map(|(t, o)| (*t, o)));
    // The backward pass starts with what the forward one learned of the hand.
    let mut tracker = tracker.fresh();
    let mut behind = pass(
        &mut tracker,
        &mut frames
            .iter()
            .rev()
            .map(|(t, o)| (reversed_time(last_t, *t), o)),
    );
    behind.reverse();
    (combine_passes(&tracker, ahead, behind, frames), tracker)
}

/// The time a backward pass gives a frame at `t` of a sequence ending at
/// `last_t`: it increases through the reversed frames.
pub fn reversed_time(last_t: f64, t: f64) -> f64 {
    last_t - t
}

/// One frame of one pass: its descriptor and how many frames the pass had
/// tracked before it.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct PassFrame {
    pub descriptor: Descriptor,
    pub age: u64,
}

impl PassFrame {
    /// The frame `tracker` has just produced `descriptor` for.
    pub fn after(tracker: &Tracker, descriptor: Descriptor) -> PassFrame {
        PassFrame {
            descriptor,
            age: tracker.frames().saturating_sub(1),
        }
    }
}

/// Combines a forward and a backward pass, both given in frame order, over
/// the frames they tracked with trackers set up as `setup`. The descriptors
/// keep the forward pass's frame numbers and timestamps.
pub fn combine_passes(
    setup: &Tracker,
    ahead: Vec<PassFrame>,
    behind: Vec<PassFrame>,
    frames: &[(f64, Vec<Observation>)],
) -> Vec<Descriptor> {
    ahead
        .into_iter()
        .zip(behind)
        .zip(frames)
        .map(|((a, b), (_, observations))| combine_frame(setup, a, b, observations))
        .collect()
}

/// One frame from its two passes (see [`combine_passes`]): their mean when
/// they agree, else the better.
pub fn combine_frame(
    setup: &Tracker,
    PassFrame {
        descriptor: ahead,
        age: ahead_age,
    }: PassFrame,
    PassFrame {
        descriptor: behind,
        age: behind_age,
    }: PassFrame,
    observations: &[Observation],
) -> Descriptor {
    let disagreement = mean_distance(&ahead.joints, &behind.joints);
    let both_held = ahead.status != Status::Lost && behind.status != Status::Lost;
    if !both_held || disagreement > MAX_DISAGREEMENT {
        let mut kept = if rank(&behind) < rank(&ahead) {
            Descriptor {
                frame: ahead.frame,
                t: ahead.t,
                // The backward pass ran in reversed time.
                velocities: behind.velocities.reversed(),
                ..behind
            }
        } else {
            ahead
        };
        kept.quality.deviation = disagreement;
        return kept;
    }
    let (a, b) = (ahead.params.to_pose(), behind.params.to_pose());
    // A pass counts the more the longer it has run: its first frames come
    // from a start without motion, often in a wrong basin that it then
    // leaves. (Weighing by the passes' posterior variances measured worse:
    // they describe the noise, not the lag.)
    let settled = |age: u64| age as f64 / (age as f64 + SETTLING_FRAMES);
    let (wa, wb) = (settled(ahead_age), settled(behind_age));
    let share = if wa + wb > 0.0 { wb / (wa + wb) } else { 0.5 };
    let step = b.minus(&a) * share;
    let mean = a.retract(&step);
    let mut out = ahead;
    out.status = better(out.status, behind.status);
    // The forward pass's velocities: near enough at the mean pose.
    out.set_pose(setup.hand(), setup.camera(), &mean);
    // Against the markers where the marker model puts them, as the passes' own RMS.
    let markers = setup.project_all(&mean);
    out.quality.rms_px = rms_to_nearest(&out.used, &markers, observations);
    out.quality.iterations += behind.quality.iterations;
    out.quality.refits += behind.quality.refits;
    // How far apart the passes were: what the smoothing had to reconcile.
    out.quality.deviation = disagreement;
    for (c, other) in out
        .quality
        .confidence
        .iter_mut()
        .zip(behind.quality.confidence)
    {
        *c = c.max(other);
    }
    out
}

/// Order of preference: status first, then marker RMS.
fn rank(d: &Descriptor) -> (u8, f64) {
    let status = match d.status {
        Status::Tracking => 0,
        Status::Uncertain => 1,
        Status::Lost => 2,
    };
    (status, d.quality.rms_px)
}

fn better(a: Status, b: Status) -> Status {
    match (a, b) {
        (Status::Tracking, _) | (_, Status::Tracking) => Status::Tracking,
        (Status::Uncertain, _) | (_, Status::Uncertain) => Status::Uncertain,
        _ => Status::Lost,
    }
}

fn mean_distance(a: &[[f64; 3]; NUM_JOINTS], b: &[[f64; 3]; NUM_JOINTS]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(p, q)| (Vector3::from(*p) - Vector3::from(*q)).norm())
        .sum::<f64>()
        / NUM_JOINTS as f64
}

/// RMS pixel distance of each used point to its nearest candidate.
fn rms_to_nearest(
    used: &[Joint],
    projected: &[nalgebra::Vector2<f64>; NUM_JOINTS],
    observations: &[Observation],
) -> f64 {
    let mut sum = 0.0;
    let mut n = 0;
    for &joint in used {
        let p = projected[joint.index()];
        let nearest = observations
            .iter()
            .filter(|o| {
                o.label == Label::Joint(joint)
                    || joint.finger().is_some_and(|f| o.label == Label::Finger(f))
            })
            .map(|o| (nalgebra::Vector2::new(o.u, o.v) - p).norm_squared())
            .fold(f64::INFINITY, f64::min);
        if nearest.is_finite() {
            sum += nearest;
            n += 1;
        }
    }
    if n == 0 { 0.0 } else { (sum / n as f64).sqrt() }
}

/// The joints' centroid (camera frame) and the RMS spread of their image
/// points about their mean, pixels.
fn centroid_and_spread(
    joints: &[[f64; 3]; NUM_JOINTS],
    projected: &[[f64; 2]; NUM_JOINTS],
) -> (Vector3<f64>, f64) {
    let n = NUM_JOINTS as f64;
    let centroid = joints
        .iter()
        .map(|p| Vector3::from(*p))
        .sum::<Vector3<f64>>()
        / n;
    let mean = projected
        .iter()
        .fold([0.0, 0.0], |m, p| [m[0] + p[0] / n, m[1] + p[1] / n]);
    let spread = (projected
        .iter()
        .map(|p| (p[0] - mean[0]).powi(2) + (p[1] - mean[1]).powi(2))
        .sum::<f64>()
        / n)
        .sqrt();
    (centroid, spread)
}

/// A frame's centroid depth and its variance (m²), or `None` for a lost frame.
fn depth_measurement(
    f: &SteadyFrame,
    centroid: &[f64; 3],
    spread: f64,
    config: &DepthSmoothingConfig,
) -> Option<(f64, f64)> {
    if f.lost {
        return None;
    }
    let depth = centroid[2];
    if depth <= 0.0 || spread < 1.0 {
        return None;
    }
    // Below this the RMS says more about the model than about the markers.
    const MIN_RMS_PX: f64 = 0.05;
    let markers = (f.markers.max(1) as f64).sqrt();
    let mut sigma = config.noise_scale * depth * f.rms_px.max(MIN_RMS_PX) / (spread * markers);
    if f.unanchored && f.palm_markers < MIN_PALM_ANCHORS {
        sigma *= config.unanchored_scale;
    }
    Some((depth, sigma * sigma))
}

/// Constant-velocity Kalman filter and Rauch–Tung–Striebel smoother over
/// scalar measurements `(value, variance)` at `times`; `None` where there is
/// none (those frames are predicted). A measurement whose innovation exceeds
/// `gate` of its standard deviations has its variance widened until it does
/// not (0: never). Written out: a 2-state filter is a few lines, and the
/// crates for it are general matrix filters.
fn rts_scalar(
    times: &[f64],
    measured: &[Option<(f64, f64)>],
    acceleration: f64,
    gate: f64,
) -> Vec<Option<f64>> {
    use nalgebra::{Matrix2, Vector2};
    /// Prior velocity spread at the first measurement, per second (m/s for
    /// the depth, rad/s for an angle).
    const INITIAL_SPEED: f64 = 1.0;
    let n = times.len();
    let mut filtered: Vec<Option<(Vector2<f64>, Matrix2<f64>)>> = vec![None; n];
    let mut predicted: Vec<Option<(Vector2<f64>, Matrix2<f64>)>> = vec![None; n];
    let mut state: Option<(Vector2<f64>, Matrix2<f64>)> = None;
    for i in 0..n {
        if let (Some((x, p)), Some(&prev)) = (state, i.checked_sub(1).map(|k| &times[k])) {
            let dt = times[i] - prev;
            let f = Matrix2::new(1.0, dt, 0.0, 1.0);
            let q = Matrix2::new(dt.powi(3) / 3.0, dt * dt / 2.0, dt * dt / 2.0, dt) * acceleration;
            state = Some((f * x, f * p * f.transpose() + q));
            predicted[i] = state;
        }
        if let Some((z, r)) = measured[i] {
            state = Some(match state {
                None => (
                    Vector2::new(z, 0.0),
                    Matrix2::new(r, 0.0, 0.0, INITIAL_SPEED.powi(2)),
                ),
                Some((x, p)) => {
                    let squared_innovation = (z - x[0]).powi(2);
                    let r = if gate > 0.0 && squared_innovation > gate * gate * (p[(0, 0)] + r) {
                        squared_innovation / (gate * gate) - p[(0, 0)]
                    } else {
                        r
                    };
                    let s = p[(0, 0)] + r;
                    let k = p.column(0) / s;
                    let x = x + k * (z - x[0]);
                    let p = p - k * p.row(0);
                    (x, p)
                }
            });
        }
        filtered[i] = state;
    }
    let mut smoothed: Vec<Option<f64>> = vec![None; n];
    let mut next: Option<(Vector2<f64>, Matrix2<f64>)> = None;
    for i in (0..n).rev() {
        let Some((x, p)) = filtered[i] else {
            next = None;
            continue;
        };
        let (x, p) = match (next, predicted.get(i + 1).copied().flatten()) {
            (Some((xs, ps)), Some((xp, pp))) => {
                let dt = times[i + 1] - times[i];
                let f = Matrix2::new(1.0, dt, 0.0, 1.0);
                match pp.try_inverse() {
                    Some(inv) => {
                        let c = p * f.transpose() * inv;
                        (x + c * (xs - xp), p + c * (ps - pp) * c.transpose())
                    }
                    None => (x, p),
                }
            }
            _ => (x, p),
        };
        smoothed[i] = Some(x[0]);
        next = Some((x, p));
    }
    smoothed
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::detect::Glove;
    use crate::sequence::GloveName;
    use crate::synth::{SynthConfig, generate};
    use crate::track::TrackerConfig;

    #[test]
    fn a_simple_glove_frame_without_palm_points_counts_its_depth_as_far_less_certain() {
        let seq = generate(&SynthConfig {
            frames: 1,
            seed: 7,
            glove: GloveName::Simple,
            ..Default::default()
        })
        .unwrap();
        let hand = seq.hand.geometry().unwrap();
        let mut tracker = Tracker::new(seq.camera.clone(), hand, TrackerConfig::default())
            .with_markers(&Glove::simple().markers);
        let frame = &seq.frames[0];
        let anchored = tracker.track(frame.t, &frame.observations());
        assert!(!anchored.correspondence.is_empty());
        assert!(anchored.used.iter().filter(|j| j.is_palm()).count() >= MIN_PALM_ANCHORS);
        let mut unanchored = anchored.clone();
        unanchored.used.retain(|j| !j.is_palm());
        let config = DepthSmoothingConfig::default();
        let variance = |d: &Descriptor| {
            let f = SteadyFrame::of(d);
            depth_measurement(&f, &f.centroid, f.spread_px, &config)
                .unwrap()
                .1
        };
        // The variance goes as 1 / markers, and as the scale² without the palm.
        let fewer = anchored.used.len() as f64 / unanchored.used.len() as f64;
        let ratio = variance(&unanchored) / variance(&anchored);
        approx::assert_relative_eq!(
            ratio,
            config.unanchored_scale.powi(2) * fewer,
            epsilon = 1e-9
        );
        // Markers that name their joint fix the curl: no such penalty.
        unanchored.correspondence.clear();
        let mut labelled = anchored.clone();
        labelled.correspondence.clear();
        let ratio = variance(&unanchored) / variance(&labelled);
        approx::assert_relative_eq!(ratio, fewer, epsilon = 1e-9);
    }

    #[test]
    fn one_runaway_depth_does_not_drag_the_frames_before_it() {
        // A hand receding steadily, measured to 4 cm, whose last fit ran
        // 0.2 m too near and claims 1 cm.
        let times: Vec<f64> = (0..60).map(|i| i as f64 / 30.0).collect();
        let truth = |t: f64| 0.65 + 0.1 * t;
        let mut measured: Vec<Option<(f64, f64)>> = times
            .iter()
            .enumerate()
            .map(|(i, &t)| {
                Some((
                    truth(t) + 0.01 * ((i * 7 % 5) as f64 - 2.0),
                    0.04f64.powi(2),
                ))
            })
            .collect();
        measured[59] = Some((truth(times[59]) - 0.2, 0.01f64.powi(2)));
        let worst = |gate: f64| {
            let smoothed = rts_scalar(&times, &measured, 0.5, gate);
            (50..59)
                .map(|i| (smoothed[i].unwrap() - truth(times[i])).abs())
                .fold(0.0, f64::max)
        };
        let (gated, open) = (worst(2.0), worst(0.0));
        assert!(gated < 0.02, "gated: {gated} m off");
        assert!(
            open > 2.0 * gated,
            "ungated {open} m against gated {gated} m"
        );
    }
}
