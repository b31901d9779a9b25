//! The simple glove through the command line: `synth --glove simple` writes
//! markers that name only their finger, `track` sorts them and says how.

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
    let seq = json(&synth(dir.path(), "simple.json", &[]));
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
    let path = synth(dir.path(), "simple.json", &[]);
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
    let path = synth(dir.path(), "dip.json", &["--markers", "mcp,pip,dip,tip"]);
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
