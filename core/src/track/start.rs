//! Starting without a prediction (SPEC §5.5): place the hand by its rigid
//! palm points from many orientations, then fit from a few shapes.

use nalgebra::{UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use crate::camera::Camera;
use crate::fit::{FitConfig, FitResult, Fitter, Problem, RIGID, Targets};
use crate::model::{HandGeometry, Joint, NUM_ANGLES, NUM_JOINTS, Pose, forward_kinematics};

/// Shapes the fit starts from when it has nothing better: open, relaxed and a
/// fist (per finger: abduction, then three flexions; thumb first).
pub const START_SHAPES: [[f64; NUM_ANGLES]; 3] = [
    [
        0.6, 0.0, 0.1, 0.1, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
        0.0, 0.0,
    ],
    [
        0.4, 0.2, 0.3, 0.3, 0.0, 0.4, 0.6, 0.4, 0.0, 0.4, 0.6, 0.4, 0.0, 0.4, 0.6, 0.4, 0.0, 0.4,
        0.6, 0.4,
    ],
    [
        0.3, 0.6, 0.6, 0.5, 0.0, 1.4, 1.6, 1.0, 0.0, 1.4, 1.6, 1.0, 0.0, 1.4, 1.6, 1.0, 0.0, 1.4,
        1.6, 1.0,
    ],
];

/// Iteration cap of a rigid placement.
const RIGID_ITERATIONS: u32 = 30;

/// Iterations each start orientation is given before the most promising
/// [`SCREENED`] of them are fitted to the end.
const SCREEN_ITERATIONS: u32 = 4;

/// Start orientations fitted to the end after the screening.
const SCREENED: usize = 6;

/// Rigid placements kept for the full fits.
const KEPT_PLACEMENTS: usize = 3;

/// Placements closer than this (radians) count as one.
const DISTINCT_ORIENTATION: f64 = 0.35;

/// The 24 rotations of the cube, each also turned 45° about the view axis:
/// every orientation is within reach of the rigid fit from one of them.
fn start_orientations() -> impl Iterator<Item = UnitQuaternion<f64>> {
    let axes: [Vector3<f64>; 6] = [
        Vector3::x(),
        Vector3::y(),
        Vector3::z(),
        -Vector3::x(),
        -Vector3::y(),
        -Vector3::z(),
    ];
    let half = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::FRAC_PI_4);
    axes.into_iter().flat_map(move |a| {
        axes.into_iter()
            .filter(move |b| a.dot(b).abs() < 0.5)
            .flat_map(move |b| {
                let c = a.cross(&b);
                let q = UnitQuaternion::from_basis_unchecked(&[a, b, c]);
                [q, half * q]
            })
    })
}

/// Number of start orientations ([`start_orientations`]).
const ORIENTATIONS: usize = 48;

/// Fits of a search before its full fits: the screening and the rigid fits.
const FULL: usize = ORIENTATIONS + SCREENED;

/// A search from scratch: rigid placements from every start orientation,
/// then full fits of the best few from each of [`START_SHAPES`]. A frame's
/// budget may stop it after any fit; the next frame it is given goes on
/// from there with that frame's targets, so a search costs no frame more
/// than its budget (SPEC §5.6).
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub(super) struct Search {
    /// Fits done: the orientations screened, the screened ones fitted to
    /// the end, then (placement, shape) pairs.
    done: usize,
    /// The most promising distinct orientations after a few iterations.
    screened: [Option<(f64, Pose)>; SCREENED],
    /// The best distinct rigid placements so far, by cost.
    kept: [Option<(f64, Pose)>; KEPT_PLACEMENTS],
    /// The best full fit so far: its cost and pose.
    best: Option<(f64, Pose)>,
}

impl Search {
    /// Whether a search is under way (some of its fits done).
    pub(super) fn is_under_way(&self) -> bool {
        self.done > 0
    }

    /// The best hand found so far: the best full fit, else the best rigid
    /// placement fitted to the end (a screened one is no guess yet).
    pub(super) fn best_guess(&self) -> Option<Pose> {
        self.best.or(self.kept[0]).map(|(_, pose)| pose)
    }

    /// The most promising start orientation screened so far, fitted a few
    /// iterations: often near, sometimes far off.
    pub(super) fn rough_guess(&self) -> Option<Pose> {
        self.screened[0].map(|(_, pose)| pose)
    }

    /// The rigid part of the search, as far as the budget allows: every
    /// start orientation screened, then the most promising fitted to the end.
    fn place_rigidly(&mut self, fitter: &mut Fitter, config: &FitConfig, problem: &Problem) {
        let rigid = RigidStart::new(problem.hand, problem.camera, problem.targets);
        let mut orientations = start_orientations().skip(self.done);
        while self.done < ORIENTATIONS && fitter.has_budget() {
            let Some(q) = orientations.next() else {
                break;
            };
            let start = rigid.start(q);
            if let Some((cost, pose)) =
                rigid.fit(fitter, config, problem, &start, SCREEN_ITERATIONS)
            {
                keep_best(&mut self.screened, cost, pose);
            }
            self.done += 1;
        }
        while (ORIENTATIONS..FULL).contains(&self.done) && fitter.has_budget() {
            let screened = self.screened[self.done - ORIENTATIONS];
            self.done += 1;
            let Some((_, start)) = screened else {
                continue;
            };
            if let Some((cost, pose)) = rigid.fit(fitter, config, problem, &start, RIGID_ITERATIONS)
            {
                keep_best(&mut self.kept, cost, pose);
            }
        }
    }

    /// Goes on with the search for `problem`'s targets (its full fits are
    /// `problem` as given, without a motion term) as far as the fitter's
    /// budget allows. Returns its result once every fit is done, fitted to
    /// these targets, and is then ready for a new search; `None` while fits
    /// remain or when fewer than three points are observed.
    pub(super) fn advance(
        &mut self,
        fitter: &mut Fitter,
        config: &FitConfig,
        problem: &Problem,
    ) -> Option<FitResult> {
        if problem.targets.count() < 3 {
            *self = Search::default();
            return None;
        }
        let full = |placement: &Pose, shape: &[f64; NUM_ANGLES], fitter: &mut Fitter| {
            fitter.fit(config, problem, &placement.with_shape(shape))
        };
        if self.done < FULL {
            self.place_rigidly(fitter, config, problem);
        }
        let fits = FULL + KEPT_PLACEMENTS * START_SHAPES.len();
        let mut latest = None;
        while (FULL..fits).contains(&self.done) && fitter.has_budget() {
            let k = self.done - FULL;
            self.done += 1;
            let Some((_, placement)) = self.kept[k / START_SHAPES.len()] else {
                continue;
            };
            let fit = full(&placement, &START_SHAPES[k % START_SHAPES.len()], fitter);
            if self.best.is_none_or(|(c, _)| fit.cost.total() < c) {
                self.best = Some((fit.cost.total(), fit.pose));
                latest = Some(fit);
            }
        }
        if self.done < fits {
            return None;
        }
        // A best found on an earlier frame is fitted to this one's targets.
        let best = self.best?;
        let result = match latest.filter(|f| f.pose == best.1) {
            Some(fit) => fit,
            None if fitter.has_budget() => full(&best.1, &best.1.angles, fitter),
            None => return None,
        };
        *self = Search::default();
        Some(result)
    }
}

/// What the rigid placements of one frame share: the points they fit and
/// where the model's centroid of them goes.
struct RigidStart {
    used: Targets,
    shape: [f64; NUM_ANGLES],
    centre: Vector3<f64>,
    local_centre: Vector3<f64>,
}

impl RigidStart {
    /// The palm points when at least four show (in the open shape), else
    /// every point (in a relaxed shape).
    fn new(hand: &HandGeometry, camera: &Camera, targets: &Targets) -> RigidStart {
        let mut palm = Targets::default();
        for j in Joint::ALL
            .into_iter()
            .filter(|j| j.is_palm())
            .map(Joint::index)
        {
            if targets.has(j) {
                palm.set(j, targets.uv[j], targets.weight[j]);
            }
        }
        let (used, shape) = if palm.count() >= 4 {
            (palm, START_SHAPES[0])
        } else {
            (*targets, START_SHAPES[1])
        };
        let local = forward_kinematics(
            hand,
            &Pose::new(Vector3::zeros(), UnitQuaternion::identity(), shape),
        );
        let (local_centre, image_centre) =
            (centroid_of(&used, &local), centroid_ray(camera, &used));
        let depth = depth_from_size(camera, &used, &local, &local_centre, &image_centre);
        RigidStart {
            centre: image_centre * depth,
            local_centre,
            used,
            shape,
        }
    }

    /// The start from orientation `q`: the observed points' model
    /// centroid on their image centroid's ray.
    fn start(&self, q: UnitQuaternion<f64>) -> Pose {
        Pose::new(self.centre - q * self.local_centre, q, self.shape)
    }

    /// The rigid fit from `start` within `iterations`, its cost and pose;
    /// `None` behind the camera.
    fn fit(
        &self,
        fitter: &mut Fitter,
        config: &FitConfig,
        problem: &Problem,
        start: &Pose,
        iterations: u32,
    ) -> Option<(f64, Pose)> {
        let rigid_config = FitConfig {
            max_iterations: iterations,
            ..config.clone()
        };
        let problem = Problem {
            targets: &self.used,
            active: &RIGID,
            ..*problem
        };
        let fit = fitter.fit(&rigid_config, &problem, start);
        (fit.pose.position.z > 0.0).then_some((fit.cost.total(), fit.pose))
    }
}

/// Inserts a placement into the sorted list of the best distinct ones.
fn keep_best<const N: usize>(kept: &mut [Option<(f64, Pose)>; N], cost: f64, pose: Pose) {
    if let Some(slot) = kept.iter().position(|k| {
        k.is_some_and(|(_, p)| p.orientation.angle_to(&pose.orientation) < DISTINCT_ORIENTATION)
    }) {
        if kept[slot].is_some_and(|(c, _)| cost < c) {
            kept[slot] = Some((cost, pose));
            kept.sort_by(order);
        }
        return;
    }
    if kept[N - 1].is_none_or(|(c, _)| cost < c) {
        kept[N - 1] = Some((cost, pose));
        kept.sort_by(order);
    }
}

fn order(a: &Option<(f64, Pose)>, b: &Option<(f64, Pose)>) -> std::cmp::Ordering {
    match (a, b) {
        (Some((x, _)), Some((y, _))) => x.total_cmp(y),
        (Some(_), None) => std::cmp::Ordering::Less,
        (None, Some(_)) => std::cmp::Ordering::Greater,
        (None, None) => std::cmp::Ordering::Equal,
    }
}

/// Mean of the model points that have targets.
fn centroid_of(targets: &Targets, points: &[Vector3<f64>; NUM_JOINTS]) -> Vector3<f64> {
    let (mut sum, mut n) = (Vector3::zeros(), 0.0f64);
    for (_, p) in points.iter().enumerate().filter(|(j, _)| targets.has(*j)) {
        sum += p;
        n += 1.0;
    }
    sum / n.max(1.0)
}

/// Mean viewing ray (z = 1) of the targets.
fn centroid_ray(camera: &Camera, targets: &Targets) -> Vector3<f64> {
    let (mut sum, mut n) = (Vector3::zeros(), 0.0f64);
    for j in (0..NUM_JOINTS).filter(|j| targets.has(*j)) {
        sum += camera.unproject(&targets.uv[j]);
        n += 1.0;
    }
    sum / n.max(1.0)
}

/// Depth at which the model's spread of the observed points matches their
/// spread in the image (exact for a view square to the palm, a start otherwise).
/// `local` holds the model's points at the origin, `model_centre` and
/// `image_centre` the centroids of the observed ones ([`centroid_of`],
/// [`centroid_ray`]).
fn depth_from_size(
    camera: &Camera,
    targets: &Targets,
    local: &[Vector3<f64>; NUM_JOINTS],
    model_centre: &Vector3<f64>,
    image_centre: &Vector3<f64>,
) -> f64 {
    let (mut model, mut image) = (0.0, 0.0);
    for j in (0..NUM_JOINTS).filter(|j| targets.has(*j)) {
        model += (local[j] - model_centre).norm_squared();
        image += (camera.unproject(&targets.uv[j]) - image_centre).norm_squared();
    }
    if image <= 1e-12 {
        0.6
    } else {
        (model / image).sqrt().clamp(0.05, 20.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_search_counts_every_start_orientation_and_they_are_distinct() {
        let all: Vec<_> = start_orientations().collect();
        assert_eq!(all.len(), ORIENTATIONS);
        for (i, a) in all.iter().enumerate() {
            for b in &all[i + 1..] {
                assert!(a.angle_to(b) > 0.1);
            }
        }
    }
}
