use approx::assert_relative_eq;
use nalgebra::{UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::*;
use crate::model::{ANGLES, Handedness, NUM_ANGLES, forward_kinematics};

fn random_pose(rng: &mut impl Rng, hand: &HandGeometry) -> Pose {
    let mut angles = [0.0; NUM_ANGLES];
    for (a, l) in angles.iter_mut().zip(hand.limits.iter()) {
        *a = rng.random_range(l[0]..l[1]) * 0.8;
    }
    // Back of the hand toward the camera, fingers up, then a random turn.
    let base = UnitQuaternion::from_basis_unchecked(&[-Vector3::y(), -Vector3::z(), Vector3::x()]);
    let turn = UnitQuaternion::from_euler_angles(
        rng.random_range(-0.6..0.6),
        rng.random_range(-0.6..0.6),
        rng.random_range(-0.6..0.6),
    );
    Pose::new(
        Vector3::new(
            rng.random_range(-0.05..0.05),
            rng.random_range(-0.02..0.08),
            rng.random_range(0.45..0.7),
        ),
        turn * base,
        angles,
    )
}

fn exact_targets(hand: &HandGeometry, camera: &Camera, pose: &Pose) -> Targets {
    let mut t = Targets::default();
    for (j, p) in forward_kinematics(hand, pose).iter().enumerate() {
        t.set(j, camera.project(p), 1.0);
    }
    t
}

/// A fit of `targets` with every parameter free and no motion term.
fn fit_free(
    fitter: &mut Fitter,
    config: &FitConfig,
    hand: &HandGeometry,
    camera: &Camera,
    targets: &Targets,
    start: &Pose,
) -> FitResult {
    let markers = MarkerModel::on_joints();
    let problem = Problem {
        hand,
        markers: &markers,
        camera,
        targets,
        prior: None,
        active: &ALL_ACTIVE,
    };
    fitter.fit(config, &problem, start)
}

fn perturb(rng: &mut impl Rng, pose: &Pose, size: f64) -> Pose {
    let mut d = PoseDelta::zeros();
    for i in 0..NUM_PARAMS {
        let s = if i < 3 { 0.02 } else { 0.15 };
        d[i] = rng.random_range(-s..s) * size;
    }
    pose.retract(&d)
}

#[test]
fn gradient_of_every_residual_block_matches_central_differences() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let camera = Camera::vga();
    let config = FitConfig {
        stabilisers: Stabilisers {
            mcp_alike: 0.7,
            no_crossing: 1.3,
            mcp_pip: 0.4,
            pip_alike: 0.6,
            dip_two_thirds_pip: 0.5,
            hidden_curl: 0.8,
            ..Stabilisers::default()
        },
        ..FitConfig::default()
    };
    let mut fitter = Fitter::default();
    for trial in 0..40 {
        let hand = HandGeometry::from_hand_length(
            0.18,
            if trial % 2 == 0 {
                Handedness::Right
            } else {
                Handedness::Left
            },
        )
        .unwrap();
        let truth = random_pose(&mut rng, &hand);
        let mut targets = exact_targets(&hand, &camera, &truth);
        // A far-off marker puts the robust loss in its tail.
        targets.uv[8].x += 60.0;
        targets.clear(15);
        // The little finger shows nothing beyond its MCP: `hidden_curl` is live.
        for j in 18..21 {
            targets.clear(j);
        }
        let mut pose = perturb(&mut rng, &truth, 1.0);
        // Push some angles outside their limits so the limit block is live.
        pose.angles[2] = hand.limits[2][1] + 0.2;
        pose.angles[9] = hand.limits[9][0] - 0.1;
        let prior = Prior {
            pose: perturb(&mut rng, &truth, 0.5),
            sigma: [0.05; NUM_PARAMS],
        };
        let problem = Problem {
            hand: &hand,
            markers: &MarkerModel::on_joints(),
            camera: &camera,
            targets: &targets,
            prior: Some(&prior),
            active: &ALL_ACTIVE,
        };
        let mut h = Hessian::zeros();
        let mut g = Gradient::zeros();
        fitter.kin.update(&hand, &pose);
        residuals::evaluate(
            &config,
            &problem,
            &pose,
            &fitter.kin,
            Some((&mut h, &mut g)),
        );
        for i in 0..NUM_PARAMS {
            let eps = 1e-6;
            let mut step = PoseDelta::zeros();
            step[i] = eps;
            let plus = fitter.cost(&config, &problem, &pose.retract(&step)).total();
            let minus = fitter
                .cost(&config, &problem, &pose.retract(&(-step)))
                .total();
            let numeric = (plus - minus) / (2.0 * eps);
            // The motion term's rotation Jacobian is the small-angle one.
            let tolerance = if (3..6).contains(&i) { 0.05 } else { 1e-4 };
            assert_relative_eq!(g[i], numeric, epsilon = 1e-3, max_relative = tolerance);
        }
    }
}

#[test]
fn exact_markers_are_fitted_back_to_the_true_joints() {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let camera = Camera::vga();
    let config = FitConfig {
        robust_loss: RobustLoss::Squared {},
        coupling_weight: 0.0,
        stabilisers: Stabilisers {
            mcp_alike: 0.0,
            no_crossing: 0.0,
            pip_alike: 0.0,
            dip_two_thirds_pip: 0.0,
            hidden_curl: 0.0,
            ..Stabilisers::default()
        },
        ..FitConfig::default()
    };
    let mut fitter = Fitter::default();
    let (trials, mut exact, mut sum_mpjpe) = (100, 0, 0.0);
    for trial in 0..trials {
        let hand = HandGeometry::from_hand_length(0.17 + 0.0005 * trial as f64, Handedness::Right)
            .unwrap();
        let truth = random_pose(&mut rng, &hand);
        let targets = exact_targets(&hand, &camera, &truth);
        let start = perturb(&mut rng, &truth, 0.5);
        let fit = fit_free(&mut fitter, &config, &hand, &camera, &targets, &start);
        let got = forward_kinematics(&hand, &fit.pose);
        let want = forward_kinematics(&hand, &truth);
        let mpjpe = (0..NUM_JOINTS)
            .map(|j| (got[j] - want[j]).norm())
            .sum::<f64>()
            / NUM_JOINTS as f64;
        sum_mpjpe += mpjpe;
        exact += usize::from(mpjpe < 1e-5);
        // A distal bone whose flexion plane holds the viewing ray can settle
        // on its mirror image (the monocular ambiguity); the image still fits.
        assert!(
            fit.rms_px < 0.5,
            "trial {trial}: rms {} px ({:?})",
            fit.rms_px,
            fit.stop
        );
    }
    assert!(exact >= 90, "{exact}/{trials} exact");
    assert!(
        sum_mpjpe / (trials as f64) < 5e-4,
        "mean MPJPE {} m",
        sum_mpjpe / trials as f64
    );
}

#[test]
fn a_rigid_fit_moves_only_position_and_orientation() {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let camera = Camera::vga();
    let hand = HandGeometry::default();
    let truth = random_pose(&mut rng, &hand);
    let targets = exact_targets(&hand, &camera, &truth);
    let start = perturb(&mut rng, &truth, 0.3);
    let problem = Problem {
        hand: &hand,
        markers: &MarkerModel::on_joints(),
        camera: &camera,
        targets: &targets,
        prior: None,
        active: &RIGID,
    };
    let fit = Fitter::default().fit(&FitConfig::default(), &problem, &start);
    assert_eq!(fit.pose.angles, start.angles);
    assert!((fit.pose.position - start.position).norm() > 1e-4);
}

#[test]
fn hidden_joints_follow_the_prior() {
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let camera = Camera::vga();
    let hand = HandGeometry::default();
    let truth = random_pose(&mut rng, &hand);
    let mut targets = exact_targets(&hand, &camera, &truth);
    // Hide the whole little finger: only the prior says where it is.
    for j in 18..21 {
        targets.clear(j);
    }
    let prior = Prior {
        pose: truth,
        sigma: [0.05; NUM_PARAMS],
    };
    let problem = Problem {
        hand: &hand,
        markers: &MarkerModel::on_joints(),
        camera: &camera,
        targets: &targets,
        prior: Some(&prior),
        active: &ALL_ACTIVE,
    };
    // Without the pull of a hidden finger into a curl (tested below).
    let config = FitConfig {
        stabilisers: Stabilisers {
            hidden_curl: 0.0,
            ..Stabilisers::default()
        },
        ..FitConfig::default()
    };
    let fit = Fitter::default().fit(&config, &problem, &perturb(&mut rng, &truth, 0.3));
    for k in 1..4 {
        assert!(
            (fit.pose.angles[16 + k] - truth.angles[16 + k]).abs() < 0.05,
            "little angle {k}"
        );
    }
}

/// A random pose whose chain `f` (0 the thumb, 4 the little finger) shows
/// nothing beyond its MCP (the thumb's CMC), and a motion term that
/// remembers the chain open and holds it loosely.
fn chain_hidden_and_remembered_open(f: usize) -> (HandGeometry, Camera, Pose, Targets, Prior) {
    let camera = Camera::vga();
    let hand = HandGeometry::default();
    let mut rng = ChaCha8Rng::seed_from_u64(10);
    let truth = random_pose(&mut rng, &hand);
    let mut targets = exact_targets(&hand, &camera, &truth);
    for j in 4 * f + 2..4 * f + 5 {
        targets.clear(j);
    }
    let mut prior = Prior {
        pose: truth,
        sigma: [0.05; NUM_PARAMS],
    };
    for k in 4 * f + 1..4 * f + 4 {
        prior.pose.angles[k] = 0.0;
        prior.sigma[ANGLES + k] = 0.5;
    }
    (hand, camera, truth, targets, prior)
}

/// Fits `targets` from `start` with the hidden-finger pull at `hidden_curl`.
fn fit_with_curl(hidden_curl: f64, problem: &Problem, start: &Pose) -> FitResult {
    let config = FitConfig {
        stabilisers: Stabilisers {
            hidden_curl,
            ..Stabilisers::default()
        },
        ..FitConfig::default()
    };
    Fitter::default().fit(&config, problem, start)
}

/// The fits of chain `f` hidden and remembered open (see
/// [`chain_hidden_and_remembered_open`]), without the pull and with it.
fn fits_of_a_hidden_chain(f: usize) -> (Pose, Pose) {
    let (hand, camera, truth, targets, prior) = chain_hidden_and_remembered_open(f);
    let problem = Problem {
        hand: &hand,
        markers: &MarkerModel::on_joints(),
        camera: &camera,
        targets: &targets,
        prior: Some(&prior),
        active: &ALL_ACTIVE,
    };
    (
        fit_with_curl(0.0, &problem, &truth).pose,
        fit_with_curl(3.0, &problem, &truth).pose,
    )
}

/// The chains other than `f`, all seen, keep the shape they have without the pull.
fn assert_the_seen_chains_kept(alone: &Pose, pulled: &Pose, f: usize) {
    for k in (0..NUM_ANGLES).filter(|k| k / 4 != f) {
        assert!(
            (pulled.angles[k] - alone.angles[k]).abs() < 0.02,
            "angle {k}: {} vs {}",
            pulled.angles[k],
            alone.angles[k]
        );
    }
}

#[test]
fn a_hidden_finger_settles_into_a_curl_and_a_seen_one_does_not() {
    let (alone, curling) = fits_of_a_hidden_chain(4);
    let target = Stabilisers::default().hidden_curl_target;
    assert!(
        alone.angles[18].abs() < 0.05 && curling.angles[18] > 0.5 * target[1],
        "little PIP {} toward {} (without the pull: {})",
        curling.angles[18],
        target[1],
        alone.angles[18]
    );
    assert_the_seen_chains_kept(&alone, &curling, 4);
}

#[test]
fn a_thumb_that_shows_nothing_beyond_its_cmc_folds_over_the_fingers() {
    let (alone, folding) = fits_of_a_hidden_chain(0);
    let target = Stabilisers::default().hidden_thumb_target;
    // The thumb's MCP and IP, held open without the pull, fold with it.
    for (k, want) in [(2, target[1]), (3, target[2])] {
        assert!(
            alone.angles[k].abs() < 0.05 && folding.angles[k] > 0.5 * want,
            "thumb angle {k}: {} toward {want} (without the pull: {})",
            folding.angles[k],
            alone.angles[k]
        );
    }
    assert_the_seen_chains_kept(&alone, &folding, 0);
}

#[test]
fn a_finger_the_frame_shows_or_the_fit_holds_still_is_not_pulled_into_a_curl() {
    let (hand, camera, truth, mut targets, prior) = chain_hidden_and_remembered_open(4);
    // Markers that name only the little finger are in the frame, though
    // none is a target of this fit.
    targets.not_hidden[4] = true;
    let mut problem = Problem {
        hand: &hand,
        markers: &MarkerModel::on_joints(),
        camera: &camera,
        targets: &targets,
        prior: Some(&prior),
        active: &ALL_ACTIVE,
    };
    let shown = fit_with_curl(3.0, &problem, &truth).pose;
    assert!(
        shown.angles[18].abs() < 0.05,
        "little PIP {}",
        shown.angles[18]
    );
    // A rigid fit holds the fingers: the pull would only add a constant.
    let mut hidden = targets;
    hidden.not_hidden[4] = false;
    problem.targets = &hidden;
    problem.active = &RIGID;
    let start = perturb(&mut ChaCha8Rng::seed_from_u64(11), &truth, 0.5);
    let (without, with) = (
        fit_with_curl(0.0, &problem, &start),
        fit_with_curl(3.0, &problem, &start),
    );
    assert_eq!(with.cost, without.cost);
    assert_eq!(with.iterations, without.iterations);
}

#[test]
fn the_inverse_diagonal_matches_a_full_inverse() {
    let mut rng = ChaCha8Rng::seed_from_u64(21);
    let a = Hessian::from_fn(|_, _| rng.random_range(-1.0..1.0));
    let spd = a * a.transpose() + Hessian::identity() * 0.5;
    let full = spd.try_inverse().unwrap();
    let diag = inverse_diagonal(&spd.cholesky().unwrap().unpack());
    for i in 0..NUM_PARAMS {
        assert_relative_eq!(diag[i], full[(i, i)], max_relative = 1e-9);
    }
}

#[test]
fn fits_share_the_budget_and_unbudgeted_work_is_neither_capped_nor_counted() {
    let hand = HandGeometry::from_hand_length(0.18, Handedness::Right).unwrap();
    let camera = Camera::vga();
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let truth = random_pose(&mut rng, &hand);
    let targets = exact_targets(&hand, &camera, &truth);
    let start = perturb(&mut rng, &truth, 0.3);
    let config = FitConfig::default();
    let fit = |fitter: &mut Fitter| fit_free(fitter, &config, &hand, &camera, &targets, &start);
    let mut fitter = Fitter::default();
    let free = fit(&mut fitter);
    assert!(free.iterations > 3, "{} iterations", free.iterations);
    fitter.set_budget(Some(3));
    let first = fit(&mut fitter);
    assert_eq!((first.iterations, first.stop), (3, Stop::IterationCap));
    assert!(!fitter.has_budget());
    let second = fit(&mut fitter);
    assert_eq!(second.iterations, 0);
    let outside = fitter.unbudgeted(fit);
    assert_eq!(outside.iterations, free.iterations);
    assert_eq!(fitter.spent(), 3);
}

#[test]
fn a_points_free_share_is_what_its_fit_leaves_of_a_nudge_to_its_target() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let (hand, camera) = (HandGeometry::default(), Camera::vga());
    let pose = random_pose(&mut rng, &hand);
    let mut targets = exact_targets(&hand, &camera, &pose);
    // Some points weigh more, some are missing: their leverages differ.
    targets.weight[5] = 20.0;
    targets.weight[0] = 0.3;
    for j in [3, 12, 16] {
        targets.clear(j);
    }
    let prior = Prior {
        pose,
        sigma: [0.05; NUM_PARAMS],
    };
    let config = FitConfig {
        robust_loss: RobustLoss::Squared {},
        gradient_tolerance: 1e-14,
        step_tolerance: 1e-12,
        relative_decrease: 0.0,
        ..FitConfig::default()
    };
    let markers = MarkerModel::on_joints();
    let problem = Problem {
        hand: &hand,
        markers: &markers,
        camera: &camera,
        targets: &targets,
        prior: Some(&prior),
        active: &ALL_ACTIVE,
    };
    let mut fitter = Fitter::default();
    let shares = fitter.point_residuals(&config, &problem, &pose);
    let nudge = 0.05;
    for j in [0, 5, 8, 10, 20] {
        // How far the fitted point follows its target, per axis.
        let mut followed = 0.0;
        for axis in 0..2 {
            let mut nudged = targets;
            nudged.uv[j][axis] += nudge;
            let nudged = Problem {
                targets: &nudged,
                ..problem
            };
            let fit = fitter.fit(&config, &nudged, &pose);
            fitter.residuals_px(&nudged, &fit.pose);
            let moved = camera.project(&fitter.kinematics().markers[j]) - targets.uv[j];
            followed += moved[axis] / nudge;
        }
        let free_share = shares[j].unwrap().free_share;
        assert!(
            (free_share - (1.0 - 0.5 * followed)).abs() < 0.02,
            "point {j}: free share {free_share:.3}, the fit followed {followed:.3} of 2"
        );
    }
    assert!(shares[3].is_none() && shares[5].unwrap().free_share < shares[0].unwrap().free_share);
}
