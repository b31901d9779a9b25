use super::*;
use crate::detect::{Detector, DetectorConfig, evaluate::score_frame};
use nalgebra::UnitQuaternion;

fn scene(seed: u64) -> (Camera, HandGeometry, Pose) {
    let camera = Camera::vga();
    let hand = HandGeometry::default();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let pose = random_pose(&hand, &camera, &mut rng);
    (camera, hand, pose)
}

#[test]
fn the_same_seed_renders_the_same_bytes_and_another_seed_does_not() {
    let (camera, hand, pose) = scene(1);
    let config = RenderConfig {
        noise_sigma: 4.0 / 255.0,
        blur_sigma: 0.7,
        ..RenderConfig::default()
    };
    let mut r = Renderer::default();
    let a = r
        .render(&camera, &hand, &pose, &Glove::unique(), &config, 5)
        .unwrap();
    let b = r
        .render(&camera, &hand, &pose, &Glove::unique(), &config, 5)
        .unwrap();
    let c = r
        .render(&camera, &hand, &pose, &Glove::unique(), &config, 6)
        .unwrap();
    assert_eq!(a.image, b.image);
    assert_ne!(a.image, c.image);
    assert_eq!(a.markers, b.markers);
}

/// An open hand 0.5 m from the camera, its palm plane across the view, `y` off the axis.
fn open_hand_facing_the_camera(y: f64) -> Pose {
    let rot = nalgebra::Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[
        -V3::y(),
        -V3::z(),
        V3::x(),
    ]));
    Pose::new(
        V3::new(0.0, y, 0.5),
        UnitQuaternion::from_rotation_matrix(&rot),
        [0.0; 20],
    )
}

#[test]
fn an_open_hand_facing_the_camera_shows_every_marker_near_its_joint() {
    let camera = Camera::vga();
    let hand = HandGeometry::default();
    let pose = open_hand_facing_the_camera(0.09);
    let config = RenderConfig {
        clutter: 0,
        ..RenderConfig::default()
    };
    let out = Renderer::default()
        .render(&camera, &hand, &pose, &Glove::unique(), &config, 0)
        .unwrap();
    assert_eq!(out.markers.len(), 21);
    // The thumb tip points away from the camera, behind the thumb.
    for m in out.markers.iter().filter(|m| m.joint != Joint::ThumbTip) {
        let [x, y] = m
            .centroid
            .unwrap_or_else(|| panic!("{} hidden", m.joint.name()));
        assert!(m.area >= 20, "{}: {} px", m.joint.name(), m.area);
        let d = (x - m.projected[0]).hypot(y - m.projected[1]);
        // Markers sit on the surface, a few millimetres from the joint centre.
        assert!(d < 8.0, "{}: {d:.1} px from its joint", m.joint.name());
    }
}

#[test]
fn the_wrist_band_is_found_on_its_side_away_from_the_light_too() {
    let glove = Glove::unique();
    let seq = render_sequence(&glove, 60, 5, 4);
    // Mean distance of the detected wrist from the band's true centroid.
    let offset = |white_grow_min_sum: u32| {
        let config = DetectorConfig {
            white_grow_min_sum,
            ..DetectorConfig::default()
        };
        let mut detector = Detector::new(&glove, config).unwrap();
        let (mut sum, mut found) = (0.0, 0);
        for (_, out) in &seq.frames {
            let Some([x, y]) = out.marker(Joint::Wrist).and_then(|m| m.centroid) else {
                continue;
            };
            let wrist = detector
                .detect(&out.image.view())
                .iter()
                .find(|c| c.marker.joint == Some(Joint::Wrist));
            if let Some(c) = wrist {
                sum += (c.marker.x - x).hypot(c.marker.y - y);
                found += 1;
            }
        }
        assert!(found >= 8, "wrist found in {found} frames");
        sum / found as f64
    };
    let lit_only = offset(DetectorConfig::default().white_min_sum);
    let grown = offset(DetectorConfig::default().white_grow_min_sum);
    assert!(
        grown < 0.6 * lit_only,
        "wrist {grown:.2} px from its centroid when grown, {lit_only:.2} px from the lit side alone"
    );
}

#[test]
fn a_finger_in_front_of_another_hides_its_markers() {
    let camera = Camera::vga();
    let hand = HandGeometry::default();
    // Seen edge-on from the little-finger side, the index markers lie behind the others.
    let rot = nalgebra::Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[
        -V3::y(),
        -V3::x(),
        -V3::z(),
    ]));
    let pose = Pose::new(
        V3::new(0.0, 0.09, 0.5),
        UnitQuaternion::from_rotation_matrix(&rot),
        [0.0; 20],
    );
    let config = RenderConfig {
        clutter: 0,
        ..RenderConfig::default()
    };
    let out = Renderer::default()
        .render(&camera, &hand, &pose, &Glove::unique(), &config, 0)
        .unwrap();
    let little = out.marker(Joint::LittlePip).unwrap().area;
    let index = out.marker(Joint::IndexPip).unwrap().area;
    assert!(little > 20, "little PIP {little}");
    assert!(
        index < little / 4,
        "index PIP {index} vs little PIP {little}"
    );
}

#[test]
fn the_detector_finds_the_markers_of_a_clean_render() {
    let glove = Glove::unique();
    let mut detector = Detector::new(&glove, DetectorConfig::default()).unwrap();
    let mut renderer = Renderer::default();
    let mut total = crate::detect::evaluate::DetectionScore::default();
    for seed in 0..6 {
        let (camera, hand, pose) = scene(100 + seed);
        let out = renderer
            .render(
                &camera,
                &hand,
                &pose,
                &glove,
                &RenderConfig::default(),
                seed,
            )
            .unwrap();
        let found = detector.detect(&out.image.view());
        total.add(&score_frame(found, &out.markers, 20));
    }
    assert!(total.recall() > 0.95, "{total:?}");
    assert!(total.wrong_per_frame() < 0.5, "{total:?}");
}

#[test]
fn calibration_recovers_the_detections_a_colour_cast_costs() {
    use crate::detect::calibrate::{CalibrationConfig, calibrate_palette};
    let glove = Glove::unique();
    let camera = Camera::vga();
    let hand = HandGeometry::default();
    let cast = RenderConfig {
        colour_cast: [1.15, 1.0, 0.8],
        noise_sigma: 2.0 / 255.0,
        ..RenderConfig::default()
    };
    let mut renderer = Renderer::default();
    let frames: Vec<Rendered> = (0..8)
        .map(|i| {
            let scene = random_scene(&hand, &camera, 31, i, 0.0, 0.0);
            renderer
                .render(&camera, &hand, &scene.pose, &glove, &cast, scene.seed)
                .unwrap()
        })
        .collect();
    let recall = |g: &Glove| {
        let mut detector = Detector::new(g, DetectorConfig::default()).unwrap();
        let mut total = crate::detect::evaluate::DetectionScore::default();
        for f in &frames {
            total.add(&score_frame(
                detector.detect(&f.image.view()),
                &f.markers,
                20,
            ));
        }
        total
    };
    // Calibrate on the first half, score on all.
    let views: Vec<_> = frames[..4].iter().map(|f| f.image.view()).collect();
    let (calibrated, fits) =
        calibrate_palette(&glove, &views, &CalibrationConfig::default()).unwrap();
    assert!(fits.iter().all(|f| f.pixels > 0), "{fits:?}");
    let (before, after) = (recall(&glove), recall(&calibrated));
    assert!(
        after.recall() > before.recall() + 0.05,
        "before {before:?} after {after:?}"
    );
    assert!(after.recall() > 0.9, "{after:?}");
    assert!(after.wrong_per_frame() <= 0.25, "{after:?}");
}

#[test]
fn a_frame_without_a_glove_gives_no_candidates() {
    let camera = Camera::vga();
    let hand = HandGeometry::default();
    // The hand behind the camera: only background and clutter are drawn.
    let mut pose = scene(3).2;
    pose.position.z = -1.0;
    assert_eq!(
        Renderer::default()
            .render(
                &camera,
                &hand,
                &pose,
                &Glove::unique(),
                &RenderConfig::default(),
                1
            )
            .unwrap_err(),
        RenderError::Pose
    );
    let mut detector = Detector::new(&Glove::unique(), DetectorConfig::default()).unwrap();
    let black = crate::detect::RgbImage::new(64, 48);
    assert!(detector.detect(&black.view()).is_empty());
    let mut grey = crate::detect::RgbImage::new(64, 48);
    grey.data.fill(128);
    assert!(detector.detect(&grey.view()).is_empty());
}

#[test]
fn the_simple_glove_labels_candidates_by_finger_only() {
    let glove = Glove::simple();
    let mut detector = Detector::new(&glove, DetectorConfig::default()).unwrap();
    let mut renderer = Renderer::default();
    let mut total = crate::detect::evaluate::DetectionScore::default();
    for seed in 0..6 {
        let (camera, hand, pose) = scene(200 + seed);
        let out = renderer
            .render(
                &camera,
                &hand,
                &pose,
                &glove,
                &RenderConfig::default(),
                seed,
            )
            .unwrap();
        let found = detector.detect(&out.image.view());
        for c in found {
            assert!(
                c.marker.finger.is_some() != (c.marker.joint == Some(Joint::Wrist)),
                "{c:?}"
            );
        }
        total.add(&score_frame(found, &out.markers, 20));
    }
    assert!(total.recall() > 0.85, "{total:?}");
}

mod fuzz {
    use super::*;
    use crate::detect::RgbImage;
    use proptest::prelude::{ProptestConfig, any, prop_assert, prop_assert_eq, proptest};
    use rand::Rng;

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]

        #[test]
        fn the_detector_takes_any_pixels_without_panicking(
            w in 1u32..48, h in 1u32..48, seed in any::<u64>(), simple in any::<bool>()
        ) {
            let glove = if simple { Glove::simple() } else { Glove::unique() };
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            let mut img = RgbImage::new(w, h);
            // Blocks of palette colours and noise so that regions and rays occur.
            for y in 0..h as usize {
                for x in 0..w as usize {
                    let i = 3 * (y * w as usize + x);
                    let block = (x / 3 + y / 3 * 7) as u64 ^ seed;
                    let rgb = if block % 3 == 0 {
                        glove.palette[(block / 3) as usize % glove.palette.len()].rgb
                    } else {
                        [rng.random(), rng.random(), rng.random()]
                    };
                    img.data[i..i + 3].copy_from_slice(&rgb);
                }
            }
            let mut detector = Detector::new(&glove, DetectorConfig::default()).unwrap();
            for c in detector.detect(&img.view()) {
                prop_assert!(c.marker.x >= 0.0 && c.marker.x <= (w - 1) as f64);
                prop_assert!(c.marker.y >= 0.0 && c.marker.y <= (h - 1) as f64);
                prop_assert!(c.marker.score.is_some_and(|s| (0.0..=1.0).contains(&s)));
            }
            let rgba: Vec<u8> = img.data.chunks_exact(3).flat_map(|p| [p[0], p[1], p[2], 255]).collect();
            let view = crate::detect::ImageView::new(&rgba, w, h, crate::detect::PixelFormat::Rgba8).unwrap();
            let from_rgba = detector.detect(&view).to_vec();
            prop_assert_eq!(from_rgba, detector.detect(&img.view()).to_vec());
        }
    }
}

#[test]
fn fingertips_and_wrist_bands_in_view_are_found_whichever_way_the_hand_faces() {
    // This sequence turns the palm toward the camera (its discs hidden)
    // and shows caps that end fingers against the background.
    let glove = Glove::unique();
    let seq = render_sequence(&glove, 160, 4, 2);
    let mut detector = Detector::new(&glove, DetectorConfig::default()).unwrap();
    let (mut tips, mut wrists) = ([0u32; 2], [0u32; 2]);
    for (_, out) in &seq.frames {
        let found: Vec<Joint> = detector
            .detect(&out.image.view())
            .iter()
            .filter_map(|c| c.marker.joint)
            .collect();
        for m in out.markers.iter().filter(|m| m.area >= 25) {
            let count = match m.joint.segment() {
                None => &mut wrists,
                Some(3) => &mut tips,
                _ => continue,
            };
            count[0] += 1;
            count[1] += u32::from(found.contains(&m.joint));
        }
    }
    let recall = |[seen, found]: [u32; 2]| found as f64 / seen.max(1) as f64;
    eprintln!("tips {tips:?}, wrists {wrists:?}");
    assert!(
        tips[0] >= 20 && wrists[0] >= 60,
        "tips {tips:?}, wrists {wrists:?}"
    );
    // Before tips were judged by the glove behind their band, and wrists by
    // any marker near them, 25 of 75 tips and 49 of 80 wrists were found.
    assert!(recall(tips) >= 0.7, "tips found: {tips:?}");
    assert!(recall(wrists) >= 0.9, "wrists found: {wrists:?}");
}

#[test]
fn white_things_near_the_hand_are_not_taken_for_a_second_wrist() {
    // Bench scenes: clutter includes white and grey patches beside the hand.
    let (camera, hand, glove) = (Camera::vga(), HandGeometry::default(), Glove::unique());
    let mut detector = Detector::new(&glove, DetectorConfig::default()).unwrap();
    let mut renderer = Renderer::default();
    let (mut wrong_wrists, mut frames) = (0, 0);
    for index in 0..300 {
        let scene = random_scene(&hand, &camera, 3, index, 4.0 / 255.0, 0.5);
        let out = scene.render(&mut renderer, &camera, &hand, &glove).unwrap();
        let found = detector.detect(&out.image.view());
        let wrists: Vec<_> = found
            .iter()
            .filter(|c| c.marker.joint == Some(Joint::Wrist))
            .cloned()
            .collect();
        assert!(wrists.len() <= 1, "frame {index}: {} wrists", wrists.len());
        let truth: Vec<_> = out
            .markers
            .iter()
            .filter(|m| m.joint == Joint::Wrist)
            .cloned()
            .collect();
        wrong_wrists += score_frame(&wrists, &truth, 20).wrong;
        frames += 1;
    }
    // Keeping every supported white patch, these frames had 10 wrong
    // wrists; keeping the likeliest, 3.
    assert!(
        wrong_wrists <= 5,
        "{wrong_wrists} wrong wrists in {frames} frames"
    );
}

#[test]
fn a_sleeve_hides_the_share_of_the_wrist_band_it_covers() {
    let camera = Camera::vga();
    let hand = HandGeometry::default();
    let pose = open_hand_facing_the_camera(0.0);
    let wrist_area = |sleeve: f64| {
        let config = RenderConfig {
            clutter: 0,
            sleeve,
            ..RenderConfig::default()
        };
        let out = Renderer::default()
            .render(&camera, &hand, &pose, &Glove::unique(), &config, 0)
            .unwrap();
        out.marker(Joint::Wrist).map_or(0, |m| m.area) as f64
    };
    let whole = wrist_area(0.0);
    assert!(whole > 100.0, "{whole}");
    let half = wrist_area(0.5) / whole;
    assert!((0.3..0.7).contains(&half), "{half}");
    assert_eq!(wrist_area(1.0), 0.0);
}

#[test]
fn a_blurred_frame_is_looked_at_again_sharpened_and_a_sharp_one_loses_nothing() {
    let glove = Glove::unique();
    let camera = Camera::vga();
    let hand = HandGeometry::default();
    let mut renderer = Renderer::default();
    let recall = |blur: f64, sharpen_below: usize, renderer: &mut Renderer| {
        let config = DetectorConfig {
            sharpen_below,
            ..DetectorConfig::default()
        };
        let mut detector = Detector::new(&glove, config).unwrap();
        let mut total = crate::detect::evaluate::DetectionScore::default();
        for i in 0..8 {
            let scene = random_scene(&hand, &camera, 41, i, 0.0, 0.0);
            let render = RenderConfig {
                blur_sigma: blur,
                noise_sigma: 2.0 / 255.0,
                ..RenderConfig::default()
            };
            let out = renderer
                .render(&camera, &hand, &scene.pose, &glove, &render, scene.seed)
                .unwrap();
            total.add(&score_frame(
                detector.detect(&out.image.view()),
                &out.markers,
                20,
            ));
        }
        total
    };
    let default = DetectorConfig::default().sharpen_below;
    assert!(default > 0, "sharpening is on by default");
    let (blurred, sharpened) = (
        recall(1.2, 0, &mut renderer),
        recall(1.2, default, &mut renderer),
    );
    assert!(
        sharpened.recall() > blurred.recall() + 0.05,
        "{blurred:?} against {sharpened:?}"
    );
    let (sharp, sharp_sharpened) = (
        recall(0.3, 0, &mut renderer),
        recall(0.3, default, &mut renderer),
    );
    assert!(
        sharp_sharpened.recall() >= sharp.recall(),
        "{sharp:?} against {sharp_sharpened:?}"
    );
}
