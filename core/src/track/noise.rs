//! How far each kind of marker's centroid strays, measured rather than
//! assumed: from the residuals of well-tracked frames (leverage taken
//! out), or, where the true poses are known, from the markers' errors at
//! those poses ([`MarkerErrors`]).

use serde::{Deserialize, Serialize};

use super::Tracker;
use crate::fit::{Keyframe, PointResidual, Targets};
use crate::model::{MarkerKind, MarkerModel, MarkerWeights, NUM_JOINTS, Pose};
use crate::sequence::Observation;

/// The 99th percentile of a χ² variable with two degrees of freedom.
const CHI2_2_99: f64 = 9.21;

/// Median of a χ² variable with two degrees of freedom.
const CHI2_2_MEDIAN: f64 = std::f64::consts::LN_2 * 2.0;

/// Errors of a kind needed before its weight is measured from them.
const MIN_ERRORS: usize = 20;

/// The kinds whose noise is gathered: a whole ring first, against which
/// the others are weighed.
const GATHERED_KINDS: [MarkerKind; 5] = [
    MarkerKind::Ring,
    MarkerKind::Disc,
    MarkerKind::MostlyHiddenRing,
    MarkerKind::Cap,
    MarkerKind::WristBand,
];

/// Where `kind` stands in [`GATHERED_KINDS`].
fn gathered(kind: MarkerKind) -> Option<usize> {
    GATHERED_KINDS.iter().position(|g| *g == kind)
}

/// Each kind of marker's residuals over the well-tracked frames since the
/// marker weights last changed ([`Tracker::gather_marker_noise`]).
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub(super) struct MarkerNoise {
    /// Frames gathered.
    frames: u32,
    /// Per kind of [`GATHERED_KINDS`]: Σ score·r² (pixels²) and the
    /// degrees of freedom the fits left those points (Σ 2·free share).
    sums: [[f64; 2]; 5],
    /// A whole ring's variance per coordinate as last measured, pixels².
    ring_variance: Option<f64>,
}

impl MarkerNoise {
    /// Adds one frame's residuals, fitted to `targets` weighed by `weights`,
    /// each point's marker of the kind `kind_of` says.
    fn add(
        &mut self,
        kind_of: impl Fn(usize) -> MarkerKind,
        targets: &Targets,
        residuals: &[Option<PointResidual>; NUM_JOINTS],
        weights: &MarkerWeights,
    ) {
        for (j, r) in residuals.iter().enumerate() {
            let Some(r) = r else { continue };
            let kind = kind_of(j);
            let Some(k) = gathered(kind) else {
                continue;
            };
            // A target weighs its score times its kind's weight.
            let scored = targets.weight[j] / weights.of(kind) * r.squared_px;
            // A point far beyond its kind's noise is a misplaced marker.
            let bound = self
                .ring_variance
                .map_or(f64::INFINITY, |v| CHI2_2_99 * v / weights.of(kind));
            if scored <= bound {
                self.sums[k][0] += scored;
                self.sums[k][1] += 2.0 * r.free_share;
            }
        }
        self.frames += 1;
    }

    /// Each kind's weight from the gathered residuals: a whole ring's
    /// variance over the kind's, each pooled with `prior_dof` degrees of
    /// freedom at the variance `in_force` gives it. Starts gathering afresh.
    fn measure(&mut self, in_force: &MarkerWeights, prior_dof: f64) -> Option<MarkerWeights> {
        let [squares, dof] = self.sums[0];
        let sums = self.sums;
        *self = MarkerNoise {
            ring_variance: self.ring_variance,
            ..MarkerNoise::default()
        };
        if dof < 1.0 || squares <= 0.0 {
            return None;
        }
        let ring = squares / dof;
        self.ring_variance = Some(ring);
        let mut measured = *in_force;
        for (kind, [squares, dof]) in GATHERED_KINDS.iter().zip(sums).skip(1) {
            let assumed = ring / in_force.of(*kind);
            let variance = (squares + prior_dof * assumed) / (dof + prior_dof);
            if let Some(w) = measured.of_mut(*kind) {
                *w = (ring / variance.max(1e-12))
                    .clamp(*MarkerWeights::RANGE.start(), *MarkerWeights::RANGE.end());
            }
        }
        Some(measured)
    }
}

impl Tracker {
    /// Gathers a well-tracked frame's residuals by marker kind, leverage
    /// taken out ([`PointResidual::free_share`]): a kind that the fit
    /// follows closely, such as the heavily weighed discs, shows small
    /// residuals whatever its noise. Every
    /// [`super::GloveLearningConfig::marker_weight_frames`] frames the marker
    /// weights become what the residuals measured. Each frame is fitted at
    /// the weights then in force, so the measure is that of the weights'
    /// fixed point, reached over a few such windows.
    pub(super) fn gather_marker_noise(
        &mut self,
        targets: &Targets,
        residuals: &[Option<PointResidual>; NUM_JOINTS],
    ) {
        let in_force = self.marker_weights();
        let model = &self.marker_model;
        self.marker_noise
            .add(|j| model.kind(j), targets, residuals, &in_force);
        let config = &self.config.glove;
        if self.marker_noise.frames >= config.marker_weight_frames
            && let Some(measured) = self
                .marker_noise
                .measure(&in_force, config.marker_weight_prior_dof)
        {
            for keyframes in [
                &mut self.learning.keyframes,
                &mut self.glove_learning.keyframes,
            ] {
                reweigh(keyframes, &self.marker_model, &in_force, &measured);
            }
            let model = std::mem::take(&mut self.marker_model);
            self.marker_model = model.with_weights(Some(measured));
            self.model_revision += 1;
        }
    }

    /// Whether this tracker measures its marker weights: markers on a
    /// glove's surface, learning on.
    pub(super) fn learns_marker_weights(&self) -> bool {
        self.config.glove.learn_marker_weights && self.marker_model.glove().is_some()
    }
}

/// The kind of each keyframe target's marker, as the keyframe's pose saw it.
fn kinds(keyframe: &Keyframe, model: &MarkerModel) -> [Option<MarkerKind>; NUM_JOINTS] {
    let mut model = model.clone();
    match &keyframe.views {
        Some(views) => model.set_views(views),
        None => model.see_whole(),
    }
    std::array::from_fn(|j| keyframe.targets.has(j).then(|| model.kind(j)))
}

/// Rescales the keyframes' target weights from the marker weights `from`
/// to `to` (a target weighs its score times its kind's weight).
pub(super) fn reweigh(
    keyframes: &mut [Keyframe],
    model: &MarkerModel,
    from: &MarkerWeights,
    to: &MarkerWeights,
) {
    for keyframe in keyframes {
        for (j, kind) in kinds(keyframe, model).into_iter().enumerate() {
            if let Some(kind) = kind {
                keyframe.targets.weight[j] *= to.of(kind) / from.of(kind);
            }
        }
    }
}

/// Each kind of marker's errors at known poses: the detected centroid
/// against where the marker model puts it at the true pose. Unlike
/// residuals, they include what a pose change could explain: a ring whose
/// centroid strays along its finger moves the fitted finger, not the
/// residual.
#[derive(Clone, Debug, Default)]
pub struct MarkerErrors {
    /// Squared errors in pixels, per kind of [`GATHERED_KINDS`].
    squared_px: [Vec<f64>; 5],
}

impl MarkerErrors {
    /// Each kind's error per coordinate, pixels: the RMS of its errors
    /// within [`CHI2_2_99`] of their median's level (a misplaced marker
    /// left out); `None` for a kind with fewer than [`MIN_ERRORS`].
    pub fn sigma_px(&self) -> [Option<f64>; 5] {
        self.squared_px.clone().map(|mut squared| {
            if squared.len() < MIN_ERRORS {
                return None;
            }
            let level = super::proportions::median(&mut squared) / CHI2_2_MEDIAN;
            let kept: Vec<f64> = squared
                .into_iter()
                .filter(|s| *s <= CHI2_2_99 * level)
                .collect();
            Some((0.5 * kept.iter().sum::<f64>() / kept.len().max(1) as f64).sqrt())
        })
    }

    /// The kinds in [`Self::sigma_px`] order.
    pub fn kinds() -> [MarkerKind; 5] {
        GATHERED_KINDS
    }

    /// Points measured per kind, in [`Self::sigma_px`] order.
    pub fn counts(&self) -> [usize; 5] {
        self.squared_px.each_ref().map(Vec::len)
    }

    /// The marker weights these errors give: a whole ring's variance over
    /// each kind's; `fallback`'s for a kind with too few errors. `None`
    /// without enough errors of whole rings.
    pub fn weights(&self, fallback: &MarkerWeights) -> Option<MarkerWeights> {
        let sigma = self.sigma_px();
        let ring = sigma[0].filter(|s| *s > 0.0)?;
        let mut weights = *fallback;
        for (kind, sigma) in GATHERED_KINDS.iter().zip(sigma).skip(1) {
            if let (Some(w), Some(s)) = (weights.of_mut(*kind), sigma.filter(|s| *s > 0.0)) {
                *w = ((ring / s).powi(2))
                    .clamp(*MarkerWeights::RANGE.start(), *MarkerWeights::RANGE.end());
            }
        }
        Some(weights)
    }
}

impl Tracker {
    /// Adds to `errors` each observed marker's error at the true `pose`:
    /// the candidate nearest the point the marker model places there,
    /// with the rings seen as that pose shows them.
    pub fn add_marker_errors(
        &mut self,
        pose: &Pose,
        observations: &[Observation],
        errors: &mut MarkerErrors,
    ) {
        self.see_occluders(pose);
        let projected = self.project_all(pose);
        self.gather(observations);
        let targets = self.choose(Some(&projected));
        for j in (0..NUM_JOINTS).filter(|&j| targets.has(j)) {
            if let Some(k) = gathered(self.marker_model.kind(j)) {
                errors.squared_px[k].push((targets.uv[j] - projected[j]).norm_squared());
            }
        }
    }
}
