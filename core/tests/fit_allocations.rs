//! The fit's iterations never touch the heap: counted with a global allocator
//! that tallies every allocation made while a fit runs.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use glovetrack_core::Camera;
use glovetrack_core::detect::Glove;
use glovetrack_core::fit::{ALL_ACTIVE, FitConfig, FitResult, Fitter, Prior, Problem, Targets};
use glovetrack_core::model::{HandGeometry, NUM_PARAMS, Pose, forward_kinematics};
use nalgebra::{UnitQuaternion, Vector3};

struct Counting;

thread_local! {
    /// Per thread, so that tests running side by side do not count each
    /// other's allocations (a const-initialised cell needs no allocation).
    static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
}

/// Allocations made so far on this thread.
fn allocations() -> usize {
    ALLOCATIONS.with(Cell::get)
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        // `try_with`: a thread being torn down may still allocate.
        let _ = ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// Fits `problem` from `start` with default settings, asserting that the
/// fit takes several iterations and allocates nothing on this thread.
fn fit_without_allocating(problem: &Problem, start: &Pose) -> FitResult {
    let config = FitConfig::default();
    let mut fitter = Fitter::default();
    let before = allocations();
    let fit = fitter.fit(&config, problem, start);
    let after = allocations();
    assert!(
        fit.iterations >= 3,
        "a real fit: {} iterations",
        fit.iterations
    );
    assert_eq!(
        after - before,
        0,
        "allocations during a {}-iteration fit",
        fit.iterations
    );
    fit
}

#[test]
fn a_fit_of_many_iterations_allocates_nothing() {
    let hand = HandGeometry::default();
    let camera = Camera::vga();
    let base = UnitQuaternion::from_basis_unchecked(&[-Vector3::y(), -Vector3::z(), Vector3::x()]);
    let truth = Pose::new(Vector3::new(0.01, 0.02, 0.55), base, [0.3; 20]);
    let mut targets = Targets::default();
    for (j, p) in forward_kinematics(&hand, &truth).iter().enumerate() {
        targets.set(j, camera.project(p), 1.0);
    }
    let start = Pose::new(Vector3::new(0.03, 0.0, 0.6), base, [0.0; 20]);
    let prior = Prior {
        pose: start,
        sigma: [0.5; NUM_PARAMS],
    };
    // Surface markers: their offsets are recomputed at every evaluation.
    let markers = Glove::unique().marker_model(&hand, true);
    assert!(!markers.is_on_joints());
    let problem = Problem {
        hand: &hand,
        markers: &markers,
        camera: &camera,
        targets: &targets,
        prior: Some(&prior),
        active: &ALL_ACTIVE,
    };
    fit_without_allocating(&problem, &start);
}

#[test]
fn a_tentative_fit_of_one_finger_with_the_rest_held_allocates_nothing() {
    let hand = HandGeometry::default();
    let camera = Camera::vga();
    let base = UnitQuaternion::from_basis_unchecked(&[-Vector3::y(), -Vector3::z(), Vector3::x()]);
    let truth = Pose::new(Vector3::new(0.01, 0.02, 0.55), base, [0.4; 20]);
    let mut targets = Targets::default();
    for (j, p) in forward_kinematics(&hand, &truth).iter().enumerate() {
        // The simple glove's points: no DIP markers.
        if j == 0 || (j - 1) % 4 != 2 {
            targets.set(j, camera.project(p), 1.0);
        }
    }
    // The six global parameters and the ring finger's four angles.
    let mut active = glovetrack_core::fit::RIGID;
    active[6 + 12..6 + 16].fill(true);
    let start = Pose::new(Vector3::new(0.02, 0.01, 0.57), base, [0.3; 20]);
    let markers = Glove::simple().marker_model(&hand, true);
    let problem = Problem {
        hand: &hand,
        markers: &markers,
        camera: &camera,
        targets: &targets,
        prior: None,
        active: &active,
    };
    let fit = fit_without_allocating(&problem, &start);
    assert_eq!(
        fit.pose.angles[..12],
        start.angles[..12],
        "held fingers stay"
    );
}
