//! Starting without a prediction (SPEC §5.5): place the hand by its rigid
//! palm points from many orientations, then fit from a few shapes.

use nalgebra::{UnitQuaternion, Vector3};

use crate::camera::Camera;
use crate::fit::{ALL_ACTIVE, FitConfig, FitResult, Fitter, Problem, RIGID, Targets};
use crate::model::{
    HandGeometry, Joint, MarkerModel, NUM_ANGLES, NUM_JOINTS, Pose, forward_kinematics,
};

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

/// Fits from scratch: rigid placements first, then full fits from
/// [`START_SHAPES`]. `None` when fewer than three points are observed.
pub fn fit_from_scratch(
    fitter: &mut Fitter,
    config: &FitConfig,
    hand: &HandGeometry,
    markers: &MarkerModel,
    camera: &Camera,
    targets: &Targets,
    iterations: &mut u32,
) -> Option<FitResult> {
    if targets.count() < 3 {
        return None;
    }
    let mut best: Option<FitResult> = None;
    for placement in rigid_placements(fitter, config, hand, markers, camera, targets, iterations)
        .into_iter()
        .flatten()
    {
        for shape in &START_SHAPES {
            let problem = Problem {
                hand,
                markers,
                camera,
                targets,
                prior: None,
                active: &ALL_ACTIVE,
            };
            let fit = fitter.fit(config, &problem, &placement.with_shape(shape));
            *iterations += fit.iterations;
            if best
                .as_ref()
                .is_none_or(|b| fit.cost.total() < b.cost.total())
            {
                best = Some(fit);
            }
        }
    }
    best
}

/// The best few rigid placements of the hand, fitted to the palm points (or
/// to all points in a relaxed shape when fewer than four palm points show).
fn rigid_placements(
    fitter: &mut Fitter,
    config: &FitConfig,
    hand: &HandGeometry,
    markers: &MarkerModel,
    camera: &Camera,
    targets: &Targets,
    iterations: &mut u32,
) -> [Option<Pose>; KEPT_PLACEMENTS] {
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
        (&palm, &START_SHAPES[0])
    } else {
        (targets, &START_SHAPES[1])
    };
    let depth = depth_from_size(hand, camera, used, shape);
    let centre = centroid_ray(camera, used);
    let local = forward_kinematics(
        hand,
        &Pose::new(Vector3::zeros(), UnitQuaternion::identity(), *shape),
    );
    let local_centre = centroid_of(used, &local);
    let rigid_config = FitConfig {
        max_iterations: 30,
        ..config.clone()
    };
    let mut kept: [Option<(f64, Pose)>; KEPT_PLACEMENTS] = [None; KEPT_PLACEMENTS];
    for q in start_orientations() {
        // Put the observed points' model centroid on their image centroid's ray.
        let start = Pose::new(centre * depth - q * local_centre, q, *shape);
        let problem = Problem {
            hand,
            markers,
            camera,
            targets: used,
            prior: None,
            active: &RIGID,
        };
        let fit = fitter.fit(&rigid_config, &problem, &start);
        *iterations += fit.iterations;
        if fit.pose.position.z <= 0.0 {
            continue;
        }
        keep_best(&mut kept, fit.cost.total(), fit.pose);
    }
    kept.map(|k| k.map(|(_, pose)| pose))
}

/// Inserts a placement into the sorted list of the best distinct ones.
fn keep_best(kept: &mut [Option<(f64, Pose)>; KEPT_PLACEMENTS], cost: f64, pose: Pose) {
    if let Some(slot) = kept.iter().position(|k| {
        k.is_some_and(|(_, p)| p.orientation.angle_to(&pose.orientation) < DISTINCT_ORIENTATION)
    }) {
        if kept[slot].is_some_and(|(c, _)| cost < c) {
            kept[slot] = Some((cost, pose));
            kept.sort_by(order);
        }
        return;
    }
    if kept[KEPT_PLACEMENTS - 1].is_none_or(|(c, _)| cost < c) {
        kept[KEPT_PLACEMENTS - 1] = Some((cost, pose));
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
fn depth_from_size(
    hand: &HandGeometry,
    camera: &Camera,
    targets: &Targets,
    shape: &[f64; NUM_ANGLES],
) -> f64 {
    let local = forward_kinematics(
        hand,
        &Pose::new(Vector3::zeros(), UnitQuaternion::identity(), *shape),
    );
    let model_centre = centroid_of(targets, &local);
    let image_centre = centroid_ray(camera, targets);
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
