//! The command line, driven as a user would: the real binary on real files.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn glovetrack(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_glovetrack"))
        .args(args)
        .output()
        .expect("the binary runs")
}

fn synth(dir: &Path, name: &str, extra: &[&str]) -> PathBuf {
    let path = dir.join(name);
    let mut args = vec![
        "synth",
        "--frames",
        "60",
        "--seed",
        "17",
        "-o",
        path.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    let out = glovetrack(&args);
    assert!(
        out.status.success(),
        "synth failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    path
}

/// Runs `track` on a sequence and parses its JSON Lines.
fn track_descriptors(seq: &Path, extra: &[&str]) -> Vec<serde_json::Value> {
    let mut args = vec!["track", seq.to_str().unwrap()];
    args.extend_from_slice(extra);
    let out = glovetrack(&args);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

#[test]
fn synth_then_track_prints_one_descriptor_per_frame_in_order() {
    let dir = tempfile::tempdir().unwrap();
    let seq = synth(dir.path(), "seq.json", &["--occlusion"]);
    let lines = track_descriptors(&seq, &[]);
    assert_eq!(lines.len(), 60);
    for (i, d) in lines.iter().enumerate() {
        assert_eq!(d["frame"], i);
        assert_eq!(d["joints"].as_array().unwrap().len(), 21);
        assert_eq!(d["params"]["orientation"].as_array().unwrap().len(), 4);
        assert!(d["params"]["index_pip_flexion"].is_number());
        assert!(["tracking", "uncertain", "lost"].contains(&d["status"].as_str().unwrap()));
    }
}

#[test]
fn eval_scores_a_clean_sequence_to_about_a_millimetre() {
    let dir = tempfile::tempdir().unwrap();
    let seq = synth(dir.path(), "seq.json", &[]);
    let out = glovetrack(&["eval", seq.to_str().unwrap(), "--json"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let report: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(report["frames"], 60);
    assert!(report["mpjpe_mm"].as_f64().unwrap() < 1.5, "{report}");
    assert_eq!(report["lost_share"], 0.0);
}

#[test]
fn eval_scores_descriptors_written_by_track() {
    let dir = tempfile::tempdir().unwrap();
    let seq = synth(dir.path(), "seq.json", &["--noise", "1"]);
    let out = glovetrack(&["track", seq.to_str().unwrap()]);
    let descriptors = dir.path().join("d.jsonl");
    std::fs::write(&descriptors, &out.stdout).unwrap();
    let out = glovetrack(&[
        "eval",
        seq.to_str().unwrap(),
        "--descriptors",
        descriptors.to_str().unwrap(),
        "--json",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let report: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(report["mpjpe_mm"].as_f64().unwrap() > 0.0);
    std::fs::write(&descriptors, "{\"not\": \"a descriptor\"}\n").unwrap();
    let out = glovetrack(&[
        "eval",
        seq.to_str().unwrap(),
        "--descriptors",
        descriptors.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(2));
}

#[test]
fn track_smooth_prints_one_combined_descriptor_per_frame_that_eval_scores() {
    let dir = tempfile::tempdir().unwrap();
    let seq = synth(dir.path(), "seq.json", &["--noise", "2"]);
    let causal = track_descriptors(&seq, &[]);
    let smoothed = track_descriptors(&seq, &["--smooth"]);
    assert_eq!((causal.len(), smoothed.len()), (60, 60));
    for (i, d) in smoothed.iter().enumerate() {
        assert_eq!(d["frame"], i);
        assert_eq!(d["joints"].as_array().unwrap().len(), 21);
    }
    assert!(
        causal
            .iter()
            .zip(&smoothed)
            .any(|(c, s)| c["joints"] != s["joints"]),
        "smoothing changed nothing"
    );
    let out = glovetrack(&["eval", seq.to_str().unwrap(), "--smooth", "--json"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let report: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(report["mpjpe_mm"].as_f64().unwrap() < 30.0, "{report}");
}

/// Runs `track` on a broken copy of a good sequence and expects a one-line
/// error that names what is wrong, exit code 2 and no panic.
fn rejects(
    dir: &Path,
    good: &serde_json::Value,
    name: &str,
    edit: impl Fn(&mut serde_json::Value) -> String,
    expect: &[&str],
) {
    let mut seq = good.clone();
    let text = edit(&mut seq);
    let text = if text.is_empty() {
        seq.to_string()
    } else {
        text
    };
    let path = dir.join(format!("{name}.json"));
    std::fs::write(&path, text).unwrap();
    let out = glovetrack(&["track", path.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{name}: {err}");
    assert!(!err.contains("panicked"), "{name}: {err}");
    assert_eq!(err.trim_end().lines().count(), 1, "{name}: {err}");
    for part in expect {
        assert!(err.contains(part), "{name}: {err:?} lacks {part:?}");
    }
    assert!(
        out.stdout.is_empty(),
        "{name}: nothing is tracked from a bad file"
    );
}

#[test]
fn every_kind_of_bad_sequence_gets_a_one_line_error_naming_frame_and_field() {
    let dir = tempfile::tempdir().unwrap();
    let good: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(synth(dir.path(), "good.json", &[])).unwrap(),
    )
    .unwrap();
    let d = dir.path();
    rejects(
        d,
        &good,
        "malformed",
        |_| "{\"camera\": ".into(),
        &["line 1"],
    );
    // Arrays where objects belong (serde would take them as the fields in order).
    rejects(
        d,
        &good,
        "sequence-as-array",
        |s| {
            let o = s.as_object().unwrap();
            serde_json::json!([o["camera"], o["hand"], o["glove"], o["frames"]]).to_string()
        },
        &["sequence", "expected a JSON object"],
    );
    rejects(
        d,
        &good,
        "frame-as-array",
        |s| {
            let frame = &mut s["frames"][2];
            *frame = serde_json::json!([frame["t"], frame["markers"]]);
            String::new()
        },
        &["frame 2", "frames[2]", "expected a JSON object"],
    );
    rejects(
        d,
        &good,
        "marker-as-array",
        |s| {
            let marker = &mut s["frames"][1]["markers"][0];
            *marker = serde_json::json!([marker["joint"], marker["x"], marker["y"]]);
            String::new()
        },
        &["frame 1", "markers[0]", "expected a JSON object"],
    );
    rejects(
        d,
        &good,
        "no-camera",
        |s| {
            s.as_object_mut().unwrap().remove("camera");
            String::new()
        },
        &["camera"],
    );
    rejects(
        d,
        &good,
        "fx",
        |s| {
            s["camera"]["fx"] = (-1.0).into();
            String::new()
        },
        &["camera", "fx"],
    );
    rejects(
        d,
        &good,
        "zero-size",
        |s| {
            s["camera"]["width"] = 0.into();
            String::new()
        },
        &["camera", "width"],
    );
    rejects(
        d,
        &good,
        "joint",
        |s| {
            s["frames"][3]["markers"][0]["joint"] = "elbow".into();
            String::new()
        },
        &["frame 3", "markers[0].joint", "elbow"],
    );
    rejects(
        d,
        &good,
        "finger",
        |s| {
            s["frames"][2]["markers"][0] = serde_json::json!({"finger": "toe", "x": 1.0, "y": 1.0});
            String::new()
        },
        &["frame 2", "finger", "toe"],
    );
    rejects(
        d,
        &good,
        "nan",
        |s| s.to_string().replacen("\"x\":", "\"x\":NaN,\"_x\":", 1),
        &["frame 0"],
    );
    rejects(
        d,
        &good,
        "infinite",
        |s| s.to_string().replacen("\"x\":", "\"x\":1e999,\"_x\":", 1),
        &["frame 0"],
    );
    rejects(
        d,
        &good,
        "outside",
        |s| {
            s["frames"][5]["markers"][1]["x"] = 1e6.into();
            String::new()
        },
        &["frame 5", "markers[1]", "outside"],
    );
    rejects(
        d,
        &good,
        "time",
        |s| {
            s["frames"][7]["t"] = s["frames"][6]["t"].clone();
            String::new()
        },
        &["frame 7", "t", "increase"],
    );
    rejects(
        d,
        &good,
        "empty",
        |s| {
            s["frames"] = serde_json::json!([]);
            String::new()
        },
        &["frames", "empty"],
    );
    rejects(
        d,
        &good,
        "hand",
        |s| {
            s["hand"] = serde_json::json!({"hand_length": 2.0});
            String::new()
        },
        &["hand_length"],
    );
    rejects(
        d,
        &good,
        "reference",
        |s| {
            s["hand"] = serde_json::json!({"reference_joints": [[0, 0, 0]]});
            String::new()
        },
        &["reference_joints"],
    );
    rejects(
        d,
        &good,
        "unknown-key",
        |s| {
            s["frames"][4]["marker"] = serde_json::json!([]);
            String::new()
        },
        &["frame 4", "unknown field `marker`"],
    );
}

#[test]
fn a_misspelt_key_in_a_tuning_config_is_a_one_line_error_naming_it() {
    let dir = tempfile::tempdir().unwrap();
    let seq = synth(dir.path(), "seq.json", &[]);
    let config = dir.path().join("typo.json");
    std::fs::write(&config, r#"{"fitt": {"marker_sigma_px": 2.0}}"#).unwrap();
    let out = glovetrack(&[
        "track",
        "--config",
        config.to_str().unwrap(),
        seq.to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert_eq!(err.trim_end().lines().count(), 1, "{err}");
    assert!(err.contains("typo.json"), "{err}");
    assert!(err.contains("unknown field `fitt`"), "{err}");
    assert!(
        out.stdout.is_empty(),
        "nothing is tracked with a bad tuning"
    );
}

#[test]
fn a_missing_file_and_a_bad_flag_fail_without_a_panic() {
    let out = glovetrack(&["track", "/nonexistent/seq.json"]);
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).starts_with("glovetrack: "));
    let out = glovetrack(&["synth", "--shapes", "open,banana", "-o", "/dev/null"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("banana"));
}

#[test]
fn a_reader_that_has_gone_away_ends_each_report_with_a_one_line_error_not_a_panic() {
    let dir = tempfile::tempdir().unwrap();
    let seq = synth(dir.path(), "seq.json", &[]);
    let seq = seq.to_str().unwrap();
    for args in [
        vec!["track", seq],
        vec!["eval", seq],
        vec!["eval", seq, "--json"],
    ] {
        let mut child = Command::new(env!("CARGO_BIN_EXE_glovetrack"))
            .args(&args)
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .expect("the binary runs");
        // Closed before the command writes anything: every write fails.
        drop(child.stdout.take());
        let out = child.wait_with_output().unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{args:?}: {stderr}");
        assert!(!stderr.contains("panicked"), "{args:?}: {stderr}");
        assert_eq!(stderr.lines().count(), 1, "{args:?}: {stderr}");
        assert!(stderr.starts_with("glovetrack: "), "{args:?}: {stderr}");
    }
}

#[test]
fn bench_reports_every_case_as_json() {
    let out = glovetrack(&["bench", "--frames", "30", "--repeat", "1", "--json"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let report: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let cases = report["cases"].as_array().unwrap();
    assert_eq!(cases.len(), 4);
    for c in cases {
        assert!(
            c["track_us"].as_f64().unwrap() > 0.0 && c["fit_iterations"].as_f64().unwrap() >= 1.0
        );
    }
}

#[test]
fn synth_with_images_writes_png_frames_that_track_reads_back() {
    let dir = tempfile::tempdir().unwrap();
    let seq = dir.path().join("seq.json");
    let frames = dir.path().join("frames");
    let out = glovetrack(&[
        "synth",
        "--frames",
        "4",
        "--seed",
        "3",
        "--images",
        frames.to_str().unwrap(),
        "-o",
        seq.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let written: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&seq).unwrap()).unwrap();
    let first = &written["frames"][0];
    assert_eq!(first["image"], "frames/000000.png");
    assert!(first.get("markers").is_none());
    assert!(!first["truth"]["visible"].as_array().unwrap().is_empty());
    assert!(frames.join("000003.png").exists());
    let lines = track_descriptors(&seq, &[]);
    assert_eq!(lines.len(), 4);
    assert!(
        lines[0]["used"].as_array().unwrap().len() >= 5,
        "markers detected: {}",
        lines[0]["used"]
    );
}

// The simple glove: `synth --glove simple` writes markers that name only
// their finger, `track` sorts them and says how.

/// A short simple-glove sequence (40 frames, seed 23).
fn synth_simple(dir: &Path, name: &str, extra: &[&str]) -> PathBuf {
    let path = dir.join(name);
    let mut args = vec![
        "synth", "--frames", "40", "--seed", "23", "--glove", "simple",
    ];
    args.extend_from_slice(extra);
    args.extend_from_slice(&["-o", path.to_str().unwrap()]);
    let out = glovetrack(&args);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    path
}

fn json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

#[test]
fn a_simple_glove_sequence_has_finger_labels_and_no_dip_markers_by_default() {
    let dir = tempfile::tempdir().unwrap();
    let seq = json(&synth_simple(dir.path(), "simple.json", &[]));
    assert_eq!(seq["glove"], "simple");
    let frames = seq["frames"].as_array().unwrap();
    for f in frames {
        for m in f["markers"].as_array().unwrap() {
            assert!(m.get("joint").is_none_or(|j| j == "wrist"), "{m}");
        }
        let visible = f["truth"]["visible"].as_array().unwrap();
        assert!(
            visible
                .iter()
                .all(|j| !j.as_str().unwrap().ends_with("_dip"))
        );
        assert!(!visible.iter().any(|j| j == "thumb_ip"));
    }
}

#[test]
fn track_reports_each_fingers_assignment_of_a_simple_glove_sequence() {
    let dir = tempfile::tempdir().unwrap();
    let path = synth_simple(dir.path(), "simple.json", &[]);
    let out = glovetrack(&["track", path.to_str().unwrap()]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let lines: Vec<serde_json::Value> = String::from_utf8(out.stdout)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines.len(), 40);
    let last = &lines[39]["correspondence"];
    let index = last
        .as_array()
        .unwrap()
        .iter()
        .find(|c| c["finger"] == "index")
        .unwrap();
    let joints: Vec<&str> = index["assigned"]
        .as_array()
        .unwrap()
        .iter()
        .map(|a| a["joint"].as_str().unwrap())
        .collect();
    assert_eq!(joints, ["index_mcp", "index_pip", "index_tip"]);
    assert!(index["tentative_fits"].is_u64());
}

#[test]
fn dip_markers_are_written_as_an_inline_glove_that_track_reads() {
    let dir = tempfile::tempdir().unwrap();
    let path = synth_simple(dir.path(), "dip.json", &["--markers", "mcp,pip,dip,tip"]);
    let seq = json(&path);
    assert_eq!(seq["glove"]["kind"], "simple");
    assert_eq!(seq["glove"]["markers"].as_array().unwrap().len(), 21);
    let out = glovetrack(&["track", path.to_str().unwrap()]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let first: serde_json::Value = serde_json::from_str(
        String::from_utf8(out.stdout)
            .unwrap()
            .lines()
            .next()
            .unwrap(),
    )
    .unwrap();
    let most = first["correspondence"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c["assigned"].as_array().unwrap().len())
        .max();
    assert_eq!(most, Some(4));
}

#[test]
fn an_unknown_marker_type_is_a_one_line_input_error() {
    let dir = tempfile::tempdir().unwrap();
    let out_path = dir.path().join("x.json");
    let out = glovetrack(&[
        "synth",
        "--glove",
        "simple",
        "--markers",
        "mcp,knuckle",
        "-o",
        out_path.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8(out.stderr).unwrap();
    assert!(err.contains("knuckle") && err.contains("markers"), "{err}");
    assert_eq!(err.trim_end().lines().count(), 1, "{err}");
}

#[test]
fn recorded_joints_become_a_scored_sequence_and_a_calibrated_hand_and_bad_ones_a_one_line_error() {
    let dir = tempfile::tempdir().unwrap();
    // A recording made of a synthetic sequence's truth joints.
    let seq_path = synth(dir.path(), "seq.json", &["--proportion-jitter", "0.05"]);
    let seq: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&seq_path).unwrap()).unwrap();
    let frames: Vec<serde_json::Value> = seq["frames"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| f["truth"]["joints"].clone())
        .collect();
    let recording = serde_json::json!({"camera": seq["camera"], "fps": 30.0, "frames": frames});
    let rec = dir.path().join("recording.json");
    std::fs::write(&rec, recording.to_string()).unwrap();
    let (hand, projected) = (
        dir.path().join("hand.json"),
        dir.path().join("projected.json"),
    );
    let out = glovetrack(&[
        "calibrate-hand",
        rec.to_str().unwrap(),
        "-o",
        hand.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let args = [
        "project-joints",
        rec.to_str().unwrap(),
        "--all-visible",
        "--hand",
    ];
    let out = glovetrack(
        &[
            &args[..],
            &[hand.to_str().unwrap(), "-o", projected.to_str().unwrap()],
        ]
        .concat(),
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let out = glovetrack(&["eval", projected.to_str().unwrap(), "--causal", "--json"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let report: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(report["frames_with_params"], 0);
    let mpjpe = report["mpjpe_mm"].as_f64().unwrap();
    assert!(mpjpe < 5.0, "{mpjpe} mm");
    // A frame of 20 points is a one-line input error.
    let mut bad = recording.clone();
    bad["frames"][3].as_array_mut().unwrap().pop();
    std::fs::write(&rec, bad.to_string()).unwrap();
    let out = glovetrack(&[
        "project-joints",
        rec.to_str().unwrap(),
        "-o",
        projected.to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("frame 3") && err.lines().count() == 1, "{err}");
}

#[test]
fn a_bad_token_file_stops_serve_with_a_one_line_error() {
    let dir = tempfile::tempdir().unwrap();
    let write = |name: &str, text: &str| {
        let path = dir.path().join(name);
        std::fs::write(&path, text).unwrap();
        path
    };
    let cases = [
        (write("empty", "# nobody yet\n\n"), "no token"),
        (write("odd", "fine\nnot fine\n"), "line 2"),
        (dir.path().join("missing"), "missing"),
    ];
    for (path, expect) in cases {
        let out = glovetrack(&[
            "serve",
            "--addr",
            "127.0.0.1:0",
            "--token-file",
            path.to_str().unwrap(),
        ]);
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{expect}: {err}");
        assert_eq!(err.trim_end().lines().count(), 1, "{err}");
        assert!(err.starts_with("glovetrack: token file"), "{err}");
        assert!(err.contains(expect), "{err}");
        assert!(
            !err.contains("not fine"),
            "the token is not repeated: {err}"
        );
    }
}
