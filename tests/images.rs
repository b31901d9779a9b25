//! The image commands end to end: `glovetrack detect` and `calibrate-glove`
//! on rendered frames and on bad input.

use std::path::Path;
use std::process::{Command, Output};

use glovetrack::core::detect::{Glove, RgbImage};
use glovetrack::core::render::{RenderConfig, Renderer, random_scene};
use glovetrack::core::{Camera, HandGeometry};
use glovetrack::io::image::write_png;

fn glovetrack(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_glovetrack"))
        .args(args)
        .output()
        .expect("runs")
}

fn render_to(path: &Path, index: u64, config: Option<RenderConfig>) {
    let (camera, hand) = (Camera::vga(), HandGeometry::default());
    let scene = random_scene(&hand, &camera, 909, index, 2.0 / 255.0, 0.4);
    let config = config.unwrap_or(scene.config);
    let out = Renderer::default()
        .render(
            &camera,
            &hand,
            &scene.pose,
            &Glove::unique(),
            &config,
            scene.seed,
        )
        .unwrap();
    write_png(path, &out.image).unwrap();
}

fn one_line_error(out: &Output, code: i32, expect: &str) {
    assert_eq!(out.status.code(), Some(code), "{out:?}");
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(err.trim_end().lines().count(), 1, "{err}");
    assert!(err.contains(expect), "{err:?} lacks {expect:?}");
}

#[test]
fn detect_prints_named_candidates_and_writes_an_overlay() {
    let dir = tempfile::tempdir().unwrap();
    let (frame, overlay) = (dir.path().join("f.png"), dir.path().join("o.png"));
    render_to(&frame, 0, None);
    let out = glovetrack(&[
        "detect",
        frame.to_str().unwrap(),
        "--overlay",
        overlay.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{out:?}");
    let json: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(json["width"], 640);
    let candidates = json["candidates"].as_array().unwrap();
    assert!(candidates.len() >= 8, "{json}");
    for c in candidates {
        assert!(
            c["joint"].is_string() && c["x"].is_number() && c["area"].is_number(),
            "{c}"
        );
    }
    assert!(glovetrack::io::image::read(&overlay, Default::default()).is_ok());
}

#[test]
fn a_frame_without_a_glove_gives_an_empty_list() {
    let dir = tempfile::tempdir().unwrap();
    let frame = dir.path().join("grey.png");
    let mut grey = RgbImage::new(64, 48);
    grey.data.fill(120);
    write_png(&frame, &grey).unwrap();
    let out = glovetrack(&["detect", frame.to_str().unwrap()]);
    assert!(out.status.success(), "{out:?}");
    let json: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(json["candidates"], serde_json::json!([]));
}

#[test]
fn bad_frames_and_gloves_give_one_line_errors() {
    let dir = tempfile::tempdir().unwrap();
    let frame = dir.path().join("f.png");
    render_to(&frame, 1, None);
    let bytes = std::fs::read(&frame).unwrap();
    let truncated = dir.path().join("t.png");
    std::fs::write(&truncated, &bytes[..bytes.len() / 2]).unwrap();
    one_line_error(
        &glovetrack(&["detect", truncated.to_str().unwrap()]),
        2,
        "corrupt or truncated",
    );
    let text = dir.path().join("t.jpg");
    std::fs::write(&text, b"not an image at all").unwrap();
    one_line_error(
        &glovetrack(&["detect", text.to_str().unwrap()]),
        2,
        "not a PNG or JPEG",
    );
    one_line_error(
        &glovetrack(&["detect", frame.to_str().unwrap(), "--max-side", "100"]),
        2,
        "larger than the limit",
    );
    one_line_error(
        &glovetrack(&["detect", "no/such/file.png"]),
        1,
        "no/such/file.png",
    );
    let mut glove = serde_json::to_value(Glove::unique()).unwrap();
    glove["palette"][2]["rgb"] = glove["palette"][1]["rgb"].clone();
    let glove_file = dir.path().join("g.json");
    std::fs::write(&glove_file, glove.to_string()).unwrap();
    one_line_error(
        &glovetrack(&[
            "detect",
            frame.to_str().unwrap(),
            "--glove",
            glove_file.to_str().unwrap(),
        ]),
        2,
        "same RGB value",
    );
}

#[test]
fn calibrate_glove_writes_a_usable_glove_for_a_colour_cast() {
    let dir = tempfile::tempdir().unwrap();
    let cast = RenderConfig {
        colour_cast: [1.15, 1.0, 0.8],
        ..RenderConfig::default()
    };
    let mut args = vec!["calibrate-glove".to_string()];
    for i in 0..3 {
        let frame = dir.path().join(format!("{i}.png"));
        render_to(&frame, 10 + i, Some(cast.clone()));
        args.push(frame.to_str().unwrap().to_string());
    }
    let glove_file = dir.path().join("calibrated.json");
    args.extend(["-o".to_string(), glove_file.to_str().unwrap().to_string()]);
    let out = glovetrack(&args.iter().map(String::as_str).collect::<Vec<_>>());
    assert!(out.status.success(), "{out:?}");
    let glove = Glove::from_json(&std::fs::read_to_string(&glove_file).unwrap()).unwrap();
    assert_eq!(glove.name, "unique-calibrated");
    // A cast toward red and away from blue moves the white that way.
    let white = glove.palette[glove.colour_index("white").unwrap()].rgb;
    assert!(white[0] > white[2] + 30, "{white:?}");
}

#[test]
fn calibrate_glove_measures_discs_standing_proud_of_the_palm_from_a_recording() {
    let dir = tempfile::tempdir().unwrap();
    let path = |name: &str| dir.path().join(name).to_str().unwrap().to_string();
    // The glove as sewn: its discs 0.02 hand lengths (3.7 mm) above the palm.
    let mut sewn = Glove::unique();
    sewn.surface.disc_height = 0.02;
    std::fs::write(path("sewn.json"), serde_json::to_string(&sewn).unwrap()).unwrap();
    let out = glovetrack(&[
        "synth",
        "--frames",
        "150",
        "--seed",
        "1103",
        "--images",
        &path("frames"),
        "--glove-file",
        &path("sewn.json"),
        "-o",
        &path("recording.json"),
    ]);
    assert!(out.status.success(), "{out:?}");
    // Measured against the glove file, which has them flat.
    let out = glovetrack(&[
        "calibrate-glove",
        "--recording",
        &path("recording.json"),
        "--glove",
        "unique",
        "-o",
        &path("measured.json"),
    ]);
    assert!(out.status.success(), "{out:?}");
    let measured =
        Glove::from_json(&std::fs::read_to_string(path("measured.json")).unwrap()).unwrap();
    let nominal = Glove::unique().surface;
    let change = measured.surface.palm_half_thickness + measured.surface.disc_height
        - nominal.palm_half_thickness;
    assert!(
        (0.01..0.03).contains(&change),
        "the discs measured {change} above the file's"
    );
    // Whole rings show about the area their paint gives (1.02× on these renders).
    let areas = measured.ring_area_scale.unwrap();
    assert!((0.85..1.2).contains(&areas), "ring area scale {areas}");
    assert!(measured.marker_weights.is_none(), "weights written unasked");

    // Asked, it weighs each kind by its errors at the recording's true
    // poses: the wrist band's stray far more than a whole ring's.
    let out = glovetrack(&[
        "calibrate-glove",
        "--recording",
        &path("recording.json"),
        "--marker-weights",
        "-o",
        &path("weighed.json"),
    ]);
    assert!(out.status.success(), "{out:?}");
    let errors = String::from_utf8_lossy(&out.stderr);
    assert!(
        errors.contains("marker errors at the true poses"),
        "{errors}"
    );
    let weighed =
        Glove::from_json(&std::fs::read_to_string(path("weighed.json")).unwrap()).unwrap();
    let weights = weighed.marker_weights.expect("marker weights written");
    assert!(weights.wrist_band < 0.5, "{weights:?}");
    // Measured, not the configuration's 0.1 kept: such rings stray most.
    assert!(weights.mostly_hidden_ring < 0.05, "{weights:?}");

    // Marker lists measure nothing of a glove: a one-line error.
    let out = glovetrack(&["synth", "--frames", "5", "-o", &path("markers.json")]);
    assert!(out.status.success(), "{out:?}");
    let out = glovetrack(&[
        "calibrate-glove",
        "--recording",
        &path("markers.json"),
        "-o",
        &path("none.json"),
    ]);
    one_line_error(&out, 2, "no image frames");
}

/// Renders a short smooth motion and tracks it three ways: through the
/// images, through the rendered markers' true centres (as surface points),
/// and through the joints' own projections (for the visible markers).
/// Returns the MPJPEs (m).
fn track_three_ways(dir: &Path, frames: usize) -> [f64; 3] {
    use glovetrack::core::model::forward_kinematics;
    let (camera, hand) = (Camera::vga(), HandGeometry::default());
    let start = random_scene(&hand, &camera, 4242, 0, 0.0, 0.0).pose;
    let end = random_scene(&hand, &camera, 4242, 1, 0.0, 0.0).pose;
    let config = RenderConfig {
        noise_sigma: 2.0 / 255.0,
        blur_sigma: 0.4,
        ..RenderConfig::default()
    };
    let mut renderer = Renderer::default();
    let mut sequences = [Vec::new(), Vec::new(), Vec::new()];
    let mut truth = Vec::new();
    for i in 0..frames {
        let s = i as f64 / frames as f64 * 0.3;
        let mut pose = start;
        for k in 0..20 {
            pose.angles[k] = start.angles[k] * (1.0 - s) + end.angles[k] * s;
        }
        let out = renderer
            .render(&camera, &hand, &pose, &Glove::unique(), &config, i as u64)
            .unwrap();
        let name = format!("{i:03}.png");
        write_png(&dir.join(&name), &out.image).unwrap();
        let t = i as f64 / 30.0;
        sequences[0].push(serde_json::json!({"t": t, "image": name}));
        let visible = || out.markers.iter().filter(|m| m.area >= 20);
        let at = |m: &glovetrack::core::render::MarkerTruth, p: [f64; 2]| serde_json::json!({"joint": m.joint.name(), "x": p[0], "y": p[1]});
        let centres: Vec<_> = visible()
            .filter_map(|m| m.centroid.map(|c| at(m, c)))
            .collect();
        let joints: Vec<_> = visible().map(|m| at(m, m.projected)).collect();
        sequences[1].push(serde_json::json!({"t": t, "markers": centres}));
        sequences[2].push(serde_json::json!({"t": t, "markers": joints}));
        truth.push(forward_kinematics(&hand, &pose));
    }
    // The true centres are surface points too: the glove says so.
    let on_surface = Glove {
        marker_placement: Some(glovetrack::core::model::MarkerPlacement::Surface),
        ..Glove::unique()
    };
    let gloves = [
        serde_json::json!("unique"),
        serde_json::to_value(&on_surface).unwrap(),
        serde_json::json!("unique"),
    ];
    let mpjpe = |k: usize, file: &str| -> f64 {
        let seq = serde_json::json!({"camera": camera, "glove": gloves[k], "frames": sequences[k]});
        let path = dir.join(file);
        std::fs::write(&path, seq.to_string()).unwrap();
        let out = glovetrack(&["track", path.to_str().unwrap()]);
        assert!(out.status.success(), "{out:?}");
        let text = String::from_utf8(out.stdout).unwrap();
        assert_eq!(text.lines().count(), truth.len());
        let mut total = 0.0;
        for (line, joints) in text.lines().zip(&truth) {
            let d: serde_json::Value = serde_json::from_str(line).unwrap();
            for (j, p) in joints.iter().enumerate() {
                let q = &d["joints"][j];
                let e = [0, 1, 2].map(|k| q[k].as_f64().unwrap() - p[k]);
                total += (e[0] * e[0] + e[1] * e[1] + e[2] * e[2]).sqrt();
            }
        }
        total / (21 * truth.len()) as f64
    };
    [
        mpjpe(0, "images.json"),
        mpjpe(1, "centres.json"),
        mpjpe(2, "joints.json"),
    ]
}

#[test]
fn track_on_image_frames_is_as_good_as_on_the_true_marker_centres() {
    let dir = tempfile::tempdir().unwrap();
    let [images, centres, joints] = track_three_ways(dir.path(), 12);
    eprintln!(
        "MPJPE through images {:.1} mm, true marker centres {:.1} mm, joint projections {:.1} mm",
        1e3 * images,
        1e3 * centres,
        1e3 * joints
    );
    // Detection adds little to what the markers' place on the glove costs,
    // and the marker model leaves little of that. One scene with a finger
    // the others hide: sub-pixel changes to the model swing it. Placing bent
    // rings by their paint took it from 6.0 to 7.4 mm (joints 4.9 mm) while
    // 30 such scenes went 14.7 → 14.8 mm and 36 rendered motions 8.7 → 8.5
    // (640×480) and 8.6 → 7.9 mm (1280×720).
    assert!(images <= 1.2 * centres + 0.002, "{images} vs {centres}");
    assert!(
        images <= 1.6 * joints && images <= 0.008,
        "{images} vs {joints}"
    );
}
