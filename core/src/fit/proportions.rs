//! Learning what a tracker assumed from tracked frames: the hand's
//! proportions (the palm's length and width and the 15 bone lengths,
//! relative to an assumed hand, with its length held to the one the user
//! gave), or the glove's surface ([`crate::model::GloveFactors`]).
//!
//! The cost is the tracker's own, summed over keyframes, each at its best
//! pose for the factors tried: F(θ) = Σₖ minₚ Cₖ(p; θ) + ½|θ/σ|². The poses
//! are eliminated (variable projection): each step refits every keyframe
//! with the ordinary [`Fitter`], its gradient is exact by the envelope
//! theorem (Σₖ Jθᵀr at the refitted poses), and its Gauss–Newton matrix
//! uses the reduced Jacobian Jθ − Jₚ·Hₚₚ⁻¹·JₚᵀJθ, so a factor that only
//! trades against a joint angle is not mistaken for a measured one. Jθ is
//! by forward differences: a factor changes every point of the hand at
//! once, and a few forward passes cost less than the bookkeeping of its
//! analytic form.
//!
//! Runs a few times per session, not per frame: it allocates its small
//! buffers once per call.

use nalgebra::{SMatrix, SVector};
use serde::{Deserialize, Serialize};

use super::{ALL_ACTIVE, FitConfig, Fitter, Problem, Targets};
use crate::camera::Camera;
use crate::model::{
    HandGeometry, Kinematics, MarkerModel, MarkerViews, NUM_JOINTS, NUM_PARAMS, NUM_PROPORTIONS,
    Pose,
};

/// Rows of one frame's marker residuals (two per point).
const ROWS: usize = 2 * NUM_JOINTS;

/// Forward-difference step on a factor.
const STEP: f64 = 1e-5;

/// Log proportion factors, in [`HandGeometry::with_proportions`] order.
pub type LogProportions = [f64; NUM_PROPORTIONS];

/// One tracked frame kept for learning: its markers, the pose they were
/// fitted at, and which parts of its rings that pose showed.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Keyframe {
    pub targets: Targets,
    pub pose: Pose,
    #[serde(default)]
    pub views: Option<MarkerViews>,
}

/// What a fit of factors did.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FactorsFit {
    /// The cost F at the start and at the end (σ² units, ½ per unit).
    pub cost_before: f64,
    pub cost_after: f64,
    /// Accepted steps.
    pub steps: u32,
    /// Marker RMS over all keyframes at the start, pixels.
    pub rms_before_px: f64,
    /// Marker RMS over all keyframes at the end, pixels: what the learned
    /// factors leave unexplained.
    pub rms_px: f64,
}

/// The hand and where its markers lie for one value of the factors.
#[derive(Clone, Debug)]
pub struct Shaped {
    pub hand: HandGeometry,
    pub markers: MarkerModel,
}

/// Everything a fit of `N` factors needs besides the keyframes.
#[derive(Clone, Copy)]
pub struct FactorsProblem<'a, const N: usize> {
    /// The hand and marker model the factors give.
    pub shape: &'a dyn Fn(&[f64; N]) -> Shaped,
    pub camera: &'a Camera,
    /// The per-frame fit (marker noise, robust loss, limits, couplings).
    pub fit: &'a FitConfig,
    /// Standard deviation of each factor around the value assumed (0).
    pub prior_sigma: [f64; N],
    /// Which factors may change (one that nothing measures keeps its value).
    pub free: &'a [bool; N],
    /// Cap on Levenberg–Marquardt iterations.
    pub max_iterations: u32,
}

/// The proportions' problem: log factors on `base`, markers where `markers` puts them.
pub fn proportions_shape<'a>(
    base: &'a HandGeometry,
    markers: &'a MarkerModel,
) -> impl Fn(&LogProportions) -> Shaped + 'a {
    move |theta| Shaped {
        hand: base.with_proportions(&theta.map(f64::exp)),
        markers: markers.clone(),
    }
}

/// Minimises F from `theta`, updating `theta` and the keyframes' poses in
/// place. Never makes F worse: a step is taken only if the refits confirm it.
pub fn fit_factors<const N: usize>(
    fitter: &mut Fitter,
    problem: &FactorsProblem<N>,
    keyframes: &mut [Keyframe],
    theta: &mut [f64; N],
) -> FactorsFit {
    let mut shaped = (problem.shape)(theta);
    let mut poses: Vec<Pose> = keyframes.iter().map(|k| k.pose).collect();
    let mut cost =
        refit_all(fitter, problem, &shaped, keyframes, &mut poses) + prior_cost(problem, theta);
    let cost_before = cost;
    for (k, pose) in keyframes.iter_mut().zip(&poses) {
        k.pose = *pose;
    }
    let rms_before_px = keyframe_rms(fitter, problem, &shaped, keyframes);
    let mut lambda = 1e-3;
    let mut steps = 0;
    let mut kin = Kinematics::default();
    for _ in 0..problem.max_iterations {
        let (a, g) = normal_equations(fitter, &mut kin, problem, &shaped, keyframes, theta);
        let mut damped = a;
        for i in 0..N {
            damped[(i, i)] += lambda * a[(i, i)].max(1e-9);
        }
        let Some(chol) = damped.cholesky() else {
            lambda *= 4.0;
            continue;
        };
        let mut step = -chol.solve(&g);
        for (s, free) in step.iter_mut().zip(problem.free) {
            if !free {
                *s = 0.0;
            }
        }
        let candidate: [f64; N] = std::array::from_fn(|i| theta[i] + step[i]);
        let candidate_shape = (problem.shape)(&candidate);
        let new_cost = refit_all(fitter, problem, &candidate_shape, keyframes, &mut poses)
            + prior_cost(problem, &candidate);
        if new_cost < cost {
            let decrease = cost - new_cost;
            *theta = candidate;
            shaped = candidate_shape;
            for (k, pose) in keyframes.iter_mut().zip(&poses) {
                k.pose = *pose;
            }
            cost = new_cost;
            steps += 1;
            lambda = (lambda / 3.0).max(1e-7);
            if decrease < 1e-4 * cost || step.amax() < 1e-4 {
                break;
            }
        } else {
            lambda *= 4.0;
            if lambda > 1e6 {
                break;
            }
        }
    }
    FactorsFit {
        cost_before,
        cost_after: cost,
        steps,
        rms_before_px,
        rms_px: keyframe_rms(fitter, problem, &shaped, keyframes),
    }
}

/// Marker RMS over all keyframes at their poses, pixels.
fn keyframe_rms<const N: usize>(
    fitter: &mut Fitter,
    problem: &FactorsProblem<N>,
    shaped: &Shaped,
    keyframes: &[Keyframe],
) -> f64 {
    let (mut sum, mut count) = (0.0, 0);
    let mut markers = shaped.markers.clone();
    for k in keyframes {
        let frame = frame_problem(problem, shaped, &mut markers, k);
        let (_, rms) = fitter.residuals_px(&frame, &k.pose);
        let n = k.targets.count();
        sum += rms * rms * n as f64;
        count += n;
    }
    (sum / count.max(1) as f64).sqrt()
}

/// ½|θ/σ|².
fn prior_cost<const N: usize>(problem: &FactorsProblem<N>, theta: &[f64; N]) -> f64 {
    0.5 * theta
        .iter()
        .zip(&problem.prior_sigma)
        .map(|(t, s)| (t / s) * (t / s))
        .sum::<f64>()
}

/// Refits every keyframe for `shaped`, starting from the keyframe's pose;
/// writes the poses to `poses` and returns Σₖ Cₖ.
fn refit_all<const N: usize>(
    fitter: &mut Fitter,
    problem: &FactorsProblem<N>,
    shaped: &Shaped,
    keyframes: &[Keyframe],
    poses: &mut [Pose],
) -> f64 {
    let mut markers = shaped.markers.clone();
    keyframes
        .iter()
        .zip(poses.iter_mut())
        .map(|(k, pose)| {
            let frame = frame_problem(problem, shaped, &mut markers, k);
            let fit = fitter.fit(problem.fit, &frame, &k.pose);
            *pose = fit.pose;
            fit.cost.total()
        })
        .sum()
}

/// A keyframe's problem: `markers` (a copy of the shape's) shows what the
/// keyframe's own pose showed of its rings.
fn frame_problem<'a, const N: usize>(
    problem: &FactorsProblem<'a, N>,
    shaped: &'a Shaped,
    markers: &'a mut MarkerModel,
    key: &'a Keyframe,
) -> Problem<'a> {
    match &key.views {
        Some(views) => markers.set_views(views),
        None => markers.see_whole(),
    }
    Problem {
        hand: &shaped.hand,
        markers,
        camera: problem.camera,
        targets: &key.targets,
        prior: None,
        active: &ALL_ACTIVE,
    }
}

/// The damped system's parts: Σ JrᵀJr + I/σ² and Σ Jθᵀr + θ/σ².
fn normal_equations<const N: usize>(
    fitter: &mut Fitter,
    kin: &mut Kinematics,
    problem: &FactorsProblem<N>,
    shaped: &Shaped,
    keyframes: &[Keyframe],
    theta: &[f64; N],
) -> (SMatrix<f64, N, N>, SVector<f64, N>) {
    let nudged: Vec<Shaped> = (0..N)
        .map(|i| {
            let mut t = *theta;
            t[i] += STEP;
            (problem.shape)(&t)
        })
        .collect();
    let inv_var = problem.prior_sigma.map(|s| 1.0 / (s * s));
    let mut a = SMatrix::<f64, N, N>::from_diagonal(&SVector::from(inv_var));
    let mut g = SVector::<f64, N>::from_fn(|i, _| theta[i] * inv_var[i]);
    let inv_sigma = 1.0 / problem.fit.marker_sigma_px;
    let mut markers = shaped.markers.clone();
    let mut nudged_markers = shaped.markers.clone();
    for key in keyframes {
        let frame = frame_problem(problem, shaped, &mut markers, key);
        let (hess, _) = fitter.normal_equations(problem.fit, &frame, &key.pose);
        let markers = frame.markers;
        let mut h_pp = *hess;
        for i in 0..NUM_PARAMS {
            h_pp[(i, i)] += 1e-9;
        }
        let Some(h_pp) = h_pp.cholesky() else {
            continue;
        };
        // Marker residuals and their pose Jacobian at the keyframe, weighted
        // as the fit weighs them (target weight, noise, robust loss).
        kin.update(&shaped.hand, &key.pose);
        markers.place(kin);
        let mut r = SVector::<f64, ROWS>::zeros();
        let mut j_pose = SMatrix::<f64, ROWS, NUM_PARAMS>::zeros();
        let mut row_scale = [0.0; NUM_JOINTS];
        let mut uv0 = [nalgebra::Vector2::zeros(); NUM_JOINTS];
        for j in (0..NUM_JOINTS).filter(|&j| key.targets.has(j)) {
            let (uv, proj) = problem.camera.project_with_jacobian(&kin.markers[j]);
            let scale = key.targets.weight[j].sqrt() * inv_sigma;
            let res = (uv - key.targets.uv[j]) * scale;
            let (_, drho) = problem.fit.robust_loss.apply(res.norm_squared());
            let s = scale * drho.sqrt();
            row_scale[j] = s;
            uv0[j] = uv;
            r.fixed_rows_mut::<2>(2 * j)
                .copy_from(&((uv - key.targets.uv[j]) * s));
            j_pose
                .fixed_view_mut::<2, NUM_PARAMS>(2 * j, 0)
                .copy_from(&(proj * markers.dense_jacobian(kin, j) * s));
        }
        let mut j_shape = SMatrix::<f64, ROWS, N>::zeros();
        for (i, nudged) in nudged.iter().enumerate() {
            nudged_markers.clone_from(&nudged.markers);
            match &key.views {
                Some(views) => nudged_markers.set_views(views),
                None => nudged_markers.see_whole(),
            }
            kin.update(&nudged.hand, &key.pose);
            nudged_markers.place(kin);
            for j in (0..NUM_JOINTS).filter(|&j| key.targets.has(j)) {
                let d = (problem.camera.project(&kin.markers[j]) - uv0[j]) * (row_scale[j] / STEP);
                j_shape.fixed_view_mut::<2, 1>(2 * j, i).copy_from(&d);
            }
        }
        // The poses follow the factors: dp/dθ = −Hₚₚ⁻¹·JₚᵀJθ.
        let follow = h_pp.solve(&(j_pose.transpose() * j_shape));
        let reduced = j_shape - j_pose * follow;
        a += reduced.transpose() * reduced;
        g += j_shape.transpose() * r;
    }
    for i in (0..N).filter(|&i| !problem.free[i]) {
        a.row_mut(i).fill(0.0);
        a.column_mut(i).fill(0.0);
        a[(i, i)] = 1.0;
        g[i] = 0.0;
    }
    (a, g)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{GloveFactors, Handedness, NUM_ANGLES};
    use nalgebra::{UnitQuaternion, Vector3};
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// Keyframes of `truth` seen exactly, each fitted (as a tracker would have)
    /// with the `assumed` hand.
    fn keyframes_of(truth: &HandGeometry, assumed: &HandGeometry, n: usize) -> Vec<Keyframe> {
        let on_joints = MarkerModel::on_joints();
        let truth = Shaped {
            hand: truth.clone(),
            markers: on_joints.clone(),
        };
        let assumed = Shaped {
            hand: assumed.clone(),
            markers: on_joints,
        };
        keyframes_seen(&truth, &assumed, n)
    }

    /// Keyframes of markers where `truth` puts them, seen exactly, each
    /// fitted with `assumed`.
    fn keyframes_seen(truth: &Shaped, assumed: &Shaped, n: usize) -> Vec<Keyframe> {
        let camera = Camera::vga();
        let mut kin = Kinematics::default();
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let mut fitter = Fitter::default();
        (0..n)
            .map(|_| {
                // Natural shapes: DIP flexion follows ⅔ of PIP, as the fit's stabiliser expects.
                let mut angles = [0.0; NUM_ANGLES];
                for finger in angles.chunks_mut(4) {
                    finger[0] = rng.random_range(-0.15..0.15);
                    finger[1] = rng.random_range(0.0..0.9);
                    finger[2] = rng.random_range(0.0..1.2);
                    finger[3] = finger[2] * 2.0 / 3.0;
                }
                let q = UnitQuaternion::from_euler_angles(
                    rng.random_range(-0.6..0.6) - 1.57,
                    rng.random_range(-0.6..0.6),
                    rng.random_range(-0.6..0.6),
                );
                let pose = Pose::new(Vector3::new(0.0, 0.0, 0.45), q, angles);
                let mut targets = Targets::default();
                kin.update(&truth.hand, &pose);
                truth.markers.place(&mut kin);
                for (j, p) in kin.markers.iter().enumerate() {
                    targets.set(j, camera.project(p), 1.0);
                }
                let problem = Problem {
                    hand: &assumed.hand,
                    markers: &assumed.markers,
                    camera: &camera,
                    targets: &targets,
                    prior: None,
                    active: &ALL_ACTIVE,
                };
                let fitted = fitter.fit(&FitConfig::default(), &problem, &pose).pose;
                Keyframe {
                    targets,
                    pose: fitted,
                    views: None,
                }
            })
            .collect()
    }

    /// Runs the fit over `keyframes` from `theta`, on a VGA camera with markers on the joints.
    fn learn(
        assumed: &HandGeometry,
        keyframes: &mut [Keyframe],
        free: &[bool; NUM_PROPORTIONS],
        max_iterations: u32,
        theta: &mut LogProportions,
    ) -> FactorsFit {
        let markers = MarkerModel::on_joints();
        let problem = FactorsProblem {
            shape: &proportions_shape(assumed, &markers),
            camera: &Camera::vga(),
            fit: &FitConfig::default(),
            prior_sigma: [0.1; NUM_PROPORTIONS],
            free,
            max_iterations,
        };
        fit_factors(&mut Fitter::default(), &problem, keyframes, theta)
    }

    #[test]
    fn proportions_are_learned_from_exact_keyframes_of_another_hand() {
        let assumed = HandGeometry::from_hand_length(0.185, Handedness::Right).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let true_factors: [f64; NUM_PROPORTIONS] =
            std::array::from_fn(|_| 1.0 + rng.random_range(-0.08..0.08));
        let truth = assumed.with_proportions(&true_factors);
        let mut keyframes = keyframes_of(&truth, &assumed, 12);
        let mut theta = [0.0; NUM_PROPORTIONS];
        let before = assumed.largest_bone_difference(&truth);
        let fit = learn(
            &assumed,
            &mut keyframes,
            &[true; NUM_PROPORTIONS],
            20,
            &mut theta,
        );
        let learned = assumed.with_proportions(&theta.map(f64::exp));
        let after = learned.largest_bone_difference(&truth);
        assert!(fit.cost_after < 0.1 * fit.cost_before, "{fit:?}");
        assert!(
            after < 0.25 * before && after < 1.5e-3,
            "bones off by {after} m (assumed: {before} m)"
        );
        assert!((learned.hand_length() - assumed.hand_length()).abs() < 1e-12);
    }

    #[test]
    fn a_gloves_disc_height_and_cap_length_are_learned_from_its_markers() {
        let hand = HandGeometry::from_hand_length(0.185, Handedness::Right).unwrap();
        let glove = crate::detect::Glove::unique();
        let sizes = glove.marker_sizes();
        let shape = |factors: &GloveFactors| {
            let (surface, sizes) = glove.surface.with_factors(&sizes, factors);
            Shaped {
                hand: hand.clone(),
                markers: MarkerModel::on_surface(&hand, &surface, &sizes),
            }
        };
        let truth = [0.02, 0.0, 1.3f64.ln()];
        let mut keyframes = keyframes_seen(&shape(&truth), &shape(&[0.0; 3]), 12);
        let problem = FactorsProblem {
            shape: &shape,
            camera: &Camera::vga(),
            fit: &FitConfig::default(),
            prior_sigma: [0.02, 0.2, 0.3],
            free: &[true; 3],
            max_iterations: 20,
        };
        let mut theta = [0.0; 3];
        let fit = fit_factors(&mut Fitter::default(), &problem, &mut keyframes, &mut theta);
        assert!(fit.cost_after < 0.2 * fit.cost_before, "{fit:?}");
        assert!((theta[0] - truth[0]).abs() < 0.004, "{theta:?}");
        assert!(theta[1].abs() < 0.05, "{theta:?}");
        assert!((theta[2] - truth[2]).abs() < 0.08, "{theta:?}");
    }

    #[test]
    fn keyframes_of_the_assumed_hand_teach_nothing() {
        let assumed = HandGeometry::from_hand_length(0.17, Handedness::Left).unwrap();
        let mut keyframes = keyframes_of(&assumed, &assumed, 6);
        let mut theta = [0.0; NUM_PROPORTIONS];
        learn(
            &assumed,
            &mut keyframes,
            &[true; NUM_PROPORTIONS],
            10,
            &mut theta,
        );
        // Only the fit's weak stabilisers, which exact shapes do not quite
        // satisfy, may move it, and by well under 1 %.
        assert!(theta.iter().all(|t| t.abs() < 0.01), "{theta:?}");
    }

    #[test]
    fn factors_that_are_not_free_keep_their_value() {
        let assumed = HandGeometry::from_hand_length(0.185, Handedness::Right).unwrap();
        let truth = assumed.with_proportions(&[1.06; NUM_PROPORTIONS]);
        let mut keyframes = keyframes_of(&truth, &assumed, 8);
        let mut free = [true; NUM_PROPORTIONS];
        free[4] = false;
        free[10] = false;
        let mut theta = [0.0; NUM_PROPORTIONS];
        theta[10] = 0.02;
        let fit = learn(&assumed, &mut keyframes, &free, 10, &mut theta);
        assert!(fit.steps > 0 && fit.cost_after < fit.cost_before, "{fit:?}");
        assert_eq!((theta[4], theta[10]), (0.0, 0.02));
    }
}
