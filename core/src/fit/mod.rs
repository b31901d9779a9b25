//! Fitting the skeleton to 2D points (SPEC §5.1, §5.3): residual blocks for
//! markers, range limits, PIP/DIP coupling, weak stabilisers and motion
//! continuity, minimised by Levenberg–Marquardt on the normal equations.
//!
//! Everything is fixed-size: the 26×26 system, the per-point sparse
//! Jacobians and the marker targets live on the stack or in a [`Fitter`]
//! that is reused across frames, so an iteration never allocates.

mod config;
mod proportions;
mod residuals;

pub use config::{FitConfig, RobustLoss, Stabilisers};
pub use proportions::{
    FactorsFit, FactorsProblem, Keyframe, LogProportions, Shaped, fit_factors, proportions_shape,
};

use nalgebra::{SMatrix, SVector, Vector2};
use serde::{Deserialize, Serialize};

use crate::camera::Camera;
use crate::model::{
    HandGeometry, Kinematics, MarkerModel, NUM_JOINTS, NUM_PARAMS, Pose, PoseDelta,
};

/// Normal-equation matrix of the full problem.
pub type Hessian = SMatrix<f64, NUM_PARAMS, NUM_PARAMS>;
/// Gradient of the full problem.
pub type Gradient = SVector<f64, NUM_PARAMS>;

/// The observed point each joint is fitted to (at most one per joint).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Targets {
    /// Observed pixel per joint.
    pub uv: [Vector2<f64>; NUM_JOINTS],
    /// Weight per joint (0 = no marker); scales the squared residual.
    pub weight: [f64; NUM_JOINTS],
    /// Fingers not to be taken for hidden when no target lies beyond their
    /// MCP (see [`Stabilisers::hidden_curl`]): the frame is a marker list
    /// whose markers name only their finger, or the glove marks nothing there.
    #[serde(default)]
    pub not_hidden: [bool; 5],
}

impl Default for Targets {
    fn default() -> Self {
        Targets {
            uv: [Vector2::zeros(); NUM_JOINTS],
            weight: [0.0; NUM_JOINTS],
            not_hidden: [false; 5],
        }
    }
}

impl Targets {
    /// Sets the marker of joint `j`.
    pub fn set(&mut self, j: usize, uv: Vector2<f64>, weight: f64) {
        self.uv[j] = uv;
        self.weight[j] = weight;
    }

    /// Removes the marker of joint `j`.
    pub fn clear(&mut self, j: usize) {
        self.weight[j] = 0.0;
    }

    /// Whether joint `j` has a marker.
    pub fn has(&self, j: usize) -> bool {
        self.weight[j] > 0.0
    }

    /// Number of joints with a marker.
    pub fn count(&self) -> usize {
        self.weight.iter().filter(|w| **w > 0.0).count()
    }
}

/// The motion-continuity term: where the prediction puts the hand, and how
/// far (one standard deviation, per tangent-space component) it may be off.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Prior {
    pub pose: Pose,
    pub sigma: [f64; NUM_PARAMS],
}

/// Which parameters a fit may change.
pub type ActiveSet = [bool; NUM_PARAMS];

/// All 26 parameters free.
pub const ALL_ACTIVE: ActiveSet = [true; NUM_PARAMS];

/// Only position and orientation free (a rigid fit).
pub const RIGID: ActiveSet = {
    let mut a = [false; NUM_PARAMS];
    let mut i = 0;
    while i < 6 {
        a[i] = true;
        i += 1;
    }
    a
};

/// One fitting problem: the hand, the camera, the targets and the terms.
#[derive(Clone, Copy, Debug)]
pub struct Problem<'a> {
    pub hand: &'a HandGeometry,
    /// Where on the hand each target's marker lies.
    pub markers: &'a MarkerModel,
    pub camera: &'a Camera,
    pub targets: &'a Targets,
    pub prior: Option<&'a Prior>,
    pub active: &'a ActiveSet,
}

/// The parts of the cost at one pose (each is ½ Σ residual²).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Cost {
    /// Markers, after the robust loss.
    pub markers: f64,
    /// Limits, coupling and stabilisers.
    pub strain: f64,
    /// Motion continuity.
    pub motion: f64,
}

impl Cost {
    pub fn total(&self) -> f64 {
        self.markers + self.strain + self.motion
    }
}

/// Why the solver stopped.
#[derive(Copy, Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Stop {
    SmallGradient,
    SmallStep,
    SmallDecrease,
    NoiseLevel,
    IterationCap,
}

/// The outcome of one fit.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FitResult {
    pub pose: Pose,
    pub cost: Cost,
    /// Linear solves taken.
    pub iterations: u32,
    pub stop: Stop,
    /// Pixel distance from the projected model point to its target, per joint
    /// (0 where there is no target).
    pub residual_px: [f64; NUM_JOINTS],
    /// Root-mean-square of `residual_px` over the targets, pixels.
    pub rms_px: f64,
}

/// One marker's residual at a fitted pose, and how much of it the fit
/// could not absorb.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PointResidual {
    /// Squared pixel distance from the projected marker point to its target.
    pub squared_px: f64,
    /// Share of the point's two residual components the fit left free,
    /// 1 − ½·tr(Jⱼ·H⁻¹·Jⱼᵀ), in [0, 1]: a point that alone settles some
    /// parameters keeps a small residual however far its centroid strays,
    /// so its squared residual over twice this share estimates its noise.
    pub free_share: f64,
}

/// Reusable workspace for fits: kinematics and two sets of normal equations
/// (the current point's and a candidate's), so an iteration never allocates.
/// It also keeps the iteration budget its fits draw from.
#[derive(Clone, Debug)]
pub struct Fitter {
    kin: Kinematics,
    hess: [Hessian; 2],
    grad: [Gradient; 2],
    /// Iterations its fits may take between them (`None`: no limit).
    budget: Option<u32>,
    /// Iterations taken since the budget was set.
    spent: u32,
}

impl Default for Fitter {
    fn default() -> Self {
        Fitter {
            kin: Kinematics::default(),
            hess: [Hessian::zeros(); 2],
            grad: [Gradient::zeros(); 2],
            budget: None,
            spent: 0,
        }
    }
}

impl Fitter {
    /// Caps the iterations of all fits from now on at `iterations` between
    /// them (`None`: no cap; each fit keeps its own `max_iterations`), and
    /// starts counting them afresh.
    pub fn set_budget(&mut self, iterations: Option<u32>) {
        self.budget = iterations;
        self.spent = 0;
    }

    /// Iterations taken since the budget was set.
    pub fn spent(&self) -> u32 {
        self.spent
    }

    /// Whether a fit may still take an iteration.
    pub fn has_budget(&self) -> bool {
        self.budget.is_none_or(|b| self.spent < b)
    }

    /// Runs `work` outside the budget, neither limited nor counted.
    pub fn unbudgeted<R>(&mut self, work: impl FnOnce(&mut Fitter) -> R) -> R {
        let (budget, spent) = (self.budget.take(), self.spent);
        let out = work(self);
        (self.budget, self.spent) = (budget, spent);
        out
    }

    /// Minimises the cost from `start`, changing only the active parameters,
    /// within `config.max_iterations` and what is left of the budget.
    pub fn fit(&mut self, config: &FitConfig, problem: &Problem, start: &Pose) -> FitResult {
        let left = self
            .budget
            .map_or(u32::MAX, |b| b.saturating_sub(self.spent));
        let cap = config.max_iterations.min(left);
        let Fitter {
            kin, hess, grad, ..
        } = self;
        let [hess, hess_new] = hess;
        let [grad, grad_new] = grad;
        let mut pose = *start;
        let mut cost = linearize(kin, config, problem, &pose, Some((hess, grad)));
        let target_cost = config.noise_stop * problem.targets.count() as f64;
        // Damping is relative to diag(JᵀJ) (Marquardt's scaling), so it starts dimensionless.
        let mut lambda = config.initial_damping;
        let mut nu = 2.0;
        let mut iterations = 0;
        let mut stop = Stop::IterationCap;
        while iterations < cap {
            if grad.amax() < config.gradient_tolerance {
                stop = Stop::SmallGradient;
                break;
            }
            iterations += 1;
            let Some(step) = damped_step(hess, grad, lambda) else {
                lambda *= nu;
                nu *= 2.0;
                continue;
            };
            if step.norm() < config.step_tolerance {
                stop = Stop::SmallStep;
                break;
            }
            let candidate = pose.retract(&step);
            let new_cost = linearize(kin, config, problem, &candidate, Some((hess_new, grad_new)));
            // Decrease predicted by the damped linear model: ½ hᵀ(λ·D·h − g).
            let predicted: f64 = (0..NUM_PARAMS)
                .map(|i| step[i] * (lambda * damping_diag(hess, i) * step[i] - grad[i]))
                .sum::<f64>()
                * 0.5;
            let decrease = cost.total() - new_cost.total();
            let gain = decrease / predicted.max(1e-300);
            if gain > 0.0 {
                let old = cost.total();
                pose = candidate;
                cost = new_cost;
                std::mem::swap(hess, hess_new);
                std::mem::swap(grad, grad_new);
                lambda *= (1.0 - (2.0 * gain - 1.0).powi(3)).max(1.0 / 3.0);
                nu = 2.0;
                if cost.total() <= target_cost {
                    stop = Stop::NoiseLevel;
                    break;
                }
                if decrease <= config.relative_decrease * old {
                    stop = Stop::SmallDecrease;
                    break;
                }
            } else {
                lambda *= nu;
                nu *= 2.0;
            }
        }
        self.spent += iterations;
        let (residual_px, rms_px) = self.residuals_px(problem, &pose);
        FitResult {
            pose,
            cost,
            iterations,
            stop,
            residual_px,
            rms_px,
        }
    }

    /// The cost at `pose` without linearising.
    pub fn cost(&mut self, config: &FitConfig, problem: &Problem, pose: &Pose) -> Cost {
        linearize(&mut self.kin, config, problem, pose, None)
    }

    /// Pixel residual per joint (projected marker point to target) and
    /// their RMS over the targets.
    pub fn residuals_px(&mut self, problem: &Problem, pose: &Pose) -> ([f64; NUM_JOINTS], f64) {
        pose_kinematics(&mut self.kin, problem, pose);
        let mut out = [0.0; NUM_JOINTS];
        let (mut sum, mut n) = (0.0, 0);
        for (j, r) in out.iter_mut().enumerate() {
            if problem.targets.has(j) {
                *r = (problem.camera.project(&self.kin.markers[j]) - problem.targets.uv[j]).norm();
                sum += *r * *r;
                n += 1;
            }
        }
        (out, if n > 0 { (sum / n as f64).sqrt() } else { 0.0 })
    }

    /// The Gauss–Newton normal equations (JᵀJ, Jᵀr) of the whole cost at `pose`.
    pub fn normal_equations(
        &mut self,
        config: &FitConfig,
        problem: &Problem,
        pose: &Pose,
    ) -> (&Hessian, &Gradient) {
        let [hess, _] = &mut self.hess;
        let [grad, _] = &mut self.grad;
        linearize(&mut self.kin, config, problem, pose, Some((hess, grad)));
        (hess, grad)
    }

    /// Posterior variance of each tangent-space parameter at `pose`: the
    /// diagonal of (JᵀJ)⁻¹, in the units the problem's residuals assume.
    /// `None` where the system is singular.
    pub fn posterior_variance(
        &mut self,
        config: &FitConfig,
        problem: &Problem,
        pose: &Pose,
    ) -> Option<[f64; NUM_PARAMS]> {
        let (hess, _) = self.normal_equations(config, problem, pose);
        Some(inverse_diagonal(&hess.cholesky()?.unpack()))
    }

    /// Each target's residual at `pose` (a fitted one) and the share of it
    /// the fit left free; `None` for points without a target, and for all
    /// where the system is singular.
    pub fn point_residuals(
        &mut self,
        config: &FitConfig,
        problem: &Problem,
        pose: &Pose,
    ) -> [Option<PointResidual>; NUM_JOINTS] {
        let mut out = [None; NUM_JOINTS];
        let hess = *self.normal_equations(config, problem, pose).0;
        let Some(chol) = hess.cholesky() else {
            return out;
        };
        let kin = &self.kin;
        let inv_sigma = 1.0 / config.marker_sigma_px;
        for (j, out) in out.iter_mut().enumerate() {
            let w = problem.targets.weight[j];
            if w <= 0.0 {
                continue;
            }
            // The rows as the fit weighs them (weight, noise, robust loss).
            let (uv, proj) = problem.camera.project_with_jacobian(&kin.markers[j]);
            let scale = w.sqrt() * inv_sigma;
            let offset = uv - problem.targets.uv[j];
            let (_, drho) = config.robust_loss.apply((offset * scale).norm_squared());
            let mut rows = proj * problem.markers.dense_jacobian(kin, j) * (scale * drho.sqrt());
            for i in (0..NUM_PARAMS).filter(|&i| !problem.active[i]) {
                rows.column_mut(i).fill(0.0);
            }
            let leverage = (rows * chol.solve(&rows.transpose())).trace();
            *out = Some(PointResidual {
                squared_px: offset.norm_squared(),
                free_share: (1.0 - 0.5 * leverage).clamp(0.0, 1.0),
            });
        }
        out
    }

    /// The kinematics of the last evaluated pose.
    pub fn kinematics(&self) -> &Kinematics {
        &self.kin
    }
}

fn linearize(
    kin: &mut Kinematics,
    config: &FitConfig,
    problem: &Problem,
    pose: &Pose,
    normal: Option<(&mut Hessian, &mut Gradient)>,
) -> Cost {
    pose_kinematics(kin, problem, pose);
    residuals::evaluate(config, problem, pose, kin, normal)
}

/// Joints and marker points of `pose`, in place.
fn pose_kinematics(kin: &mut Kinematics, problem: &Problem, pose: &Pose) {
    kin.update(problem.hand, pose);
    problem.markers.place(kin);
}

/// The diagonal of (L·Lᵀ)⁻¹ from the Cholesky factor `l`: with X = L⁻¹
/// (lower triangular, by forward substitution) it is the column sums of X².
/// A third of the work of a full inverse, which the tracker would pay every frame.
fn inverse_diagonal(l: &Hessian) -> [f64; NUM_PARAMS] {
    let mut x = Hessian::zeros();
    for j in 0..NUM_PARAMS {
        x[(j, j)] = 1.0 / l[(j, j)];
        for i in j + 1..NUM_PARAMS {
            let s: f64 = (j..i).map(|k| l[(i, k)] * x[(k, j)]).sum();
            x[(i, j)] = -s / l[(i, i)];
        }
    }
    std::array::from_fn(|i| (i..NUM_PARAMS).map(|k| x[(k, i)] * x[(k, i)]).sum())
}

/// Marquardt's scaling of the damping: the diagonal of JᵀJ, floored so that
/// parameters nothing constrains still get a well-posed step.
fn damping_diag(hess: &Hessian, i: usize) -> f64 {
    hess[(i, i)].max(1e-9)
}

/// Solves (H + λ·D) h = −g by Cholesky; `None` when not positive definite.
fn damped_step(hess: &Hessian, grad: &Gradient, lambda: f64) -> Option<PoseDelta> {
    let mut a = *hess;
    for i in 0..NUM_PARAMS {
        a[(i, i)] += lambda * damping_diag(hess, i);
    }
    let chol = a.cholesky()?;
    Some(-chol.solve(grad))
}

#[cfg(test)]
mod tests;
