use approx::assert_relative_eq;
use nalgebra::{Matrix4, Vector3};

use super::*;
use crate::model::{NUM_ANGLES, Proportions, forward_kinematics};
use crate::sequence::{Marker, Observation};
use crate::track::{Tracker, TrackerConfig};

const FPS: f64 = 30.0;

/// A hand that turns, travels and curls its fingers, back to the camera.
fn path(i: usize) -> Pose {
    let t = i as f64 / FPS;
    let base = UnitQuaternion::from_basis_unchecked(&[-Vector3::y(), -Vector3::z(), Vector3::x()]);
    let turn = UnitQuaternion::from_euler_angles(0.3 * t, 0.2 * (0.8 * t).sin(), 0.1);
    let mut angles = [0.0; NUM_ANGLES];
    for (k, a) in angles.iter_mut().enumerate() {
        *a = if k % 4 == 0 { 0.05 } else { 0.2 + 0.15 * t };
    }
    Pose::new(
        Vector3::new(0.02 + 0.06 * t, 0.01, 0.5),
        turn * base,
        angles,
    )
}

/// The descriptors of `frames` frames of [`path`], tracked from exact points.
fn tracked(handedness: Handedness, frames: usize) -> (HandGeometry, Camera, Vec<Descriptor>) {
    let mut hand = HandGeometry::from_hand_length(0.18, handedness).unwrap();
    hand.proportions = Proportions::Measured;
    let camera = Camera::vga();
    let mut tracker = Tracker::new(camera.clone(), hand.clone(), TrackerConfig::default());
    let descriptors = (0..frames)
        .map(|i| {
            let observations: Vec<Observation> = forward_kinematics(&hand, &path(i))
                .iter()
                .enumerate()
                .map(|(j, p)| {
                    let uv = camera.project(p);
                    Marker::at(Joint::ALL[j], uv.x, uv.y).observation()
                })
                .collect();
            tracker.track(i as f64 / FPS, &observations)
        })
        .collect();
    (hand, camera, descriptors)
}

/// The camera-frame point of a descriptor in the XR frame.
fn xr(p: [f64; 3]) -> Vector3<f64> {
    Vector3::new(p[0], -p[1], -p[2])
}

const WEBXR_NAMES: [&str; 25] = [
    "wrist",
    "thumb-metacarpal",
    "thumb-phalanx-proximal",
    "thumb-phalanx-distal",
    "thumb-tip",
    "index-finger-metacarpal",
    "index-finger-phalanx-proximal",
    "index-finger-phalanx-intermediate",
    "index-finger-phalanx-distal",
    "index-finger-tip",
    "middle-finger-metacarpal",
    "middle-finger-phalanx-proximal",
    "middle-finger-phalanx-intermediate",
    "middle-finger-phalanx-distal",
    "middle-finger-tip",
    "ring-finger-metacarpal",
    "ring-finger-phalanx-proximal",
    "ring-finger-phalanx-intermediate",
    "ring-finger-phalanx-distal",
    "ring-finger-tip",
    "pinky-finger-metacarpal",
    "pinky-finger-phalanx-proximal",
    "pinky-finger-phalanx-intermediate",
    "pinky-finger-phalanx-distal",
    "pinky-finger-tip",
];

#[test]
fn webxr_joints_come_in_the_spec_order_with_its_axes() {
    for handedness in [Handedness::Right, Handedness::Left] {
        let (_, _, descriptors) = tracked(handedness, 10);
        let d = descriptors.last().unwrap();
        let hand = webxr(d);
        assert_eq!(hand.layout, Layout::Webxr);
        let names: Vec<&str> = hand.joints.iter().map(|j| j.name.as_str()).collect();
        assert_eq!(names, WEBXR_NAMES);
        // Ours at the named joints: the metacarpal ones are added.
        let ours = [
            0, 1, 2, 3, 4, 99, 5, 6, 7, 8, 99, 9, 10, 11, 12, 99, 13, 14, 15, 16, 99, 17, 18, 19,
            20,
        ];
        // Out of the back of the hand: the palm's normal toward its back.
        let palm_back = {
            let (w, i, l) = (xr(d.joints[0]), xr(d.joints[5]), xr(d.joints[17]));
            let n = (i - w).cross(&(l - w));
            if handedness == Handedness::Right {
                -n
            } else {
                n
            }
            .normalize()
        };
        for (k, joint) in hand.joints.iter().enumerate() {
            let m = Matrix4::from_column_slice(&joint.matrix);
            let r = m.fixed_view::<3, 3>(0, 0).into_owned();
            assert_relative_eq!(r.transpose() * r, Matrix3::identity(), epsilon = 1e-9);
            assert_relative_eq!(r.determinant(), 1.0, epsilon = 1e-9);
            let p = Vector3::from(joint.position);
            assert_relative_eq!(m.fixed_view::<3, 1>(0, 3).into_owned(), p, epsilon = 1e-12);
            let [x, y, z, w] = joint.orientation;
            let q = UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z));
            assert_relative_eq!(*q.to_rotation_matrix().matrix(), r, epsilon = 1e-9);
            if ours[k] != 99 {
                assert_relative_eq!(p, xr(d.joints[ours[k]]), epsilon = 1e-12);
            }
            // −Z runs along the bone toward the tip.
            let toward_tip = match k {
                0 => hand.joints[11].position,
                k if k % 5 == 4 => {
                    let before = Vector3::from(hand.joints[k - 1].position);
                    (p + (p - before)).into()
                }
                k => hand.joints[k + 1].position,
            };
            let bone = (Vector3::from(toward_tip) - p).normalize();
            assert_relative_eq!(-r.column(2).into_owned(), bone, epsilon = 1e-6);
            // −Y out of the palm (the thumb's pad), so +Y to the back.
            if k == 0 || k >= 5 {
                assert!(
                    r.column(1).dot(&palm_back) > 0.7,
                    "{handedness:?} {}",
                    joint.name
                );
            }
            assert!((0.004..0.02).contains(&joint.radius), "{}", joint.radius);
        }
        // The metacarpal joints lie between the wrist and their MCP.
        for (k, mcp) in [(5, 5), (10, 9), (15, 13), (20, 17)] {
            let (w, m) = (xr(d.joints[0]), xr(d.joints[mcp]));
            let want = w + (m - w) * METACARPAL_BASE;
            assert_relative_eq!(
                Vector3::from(hand.joints[k].position),
                want,
                epsilon = 1e-12
            );
        }
    }
}

#[test]
fn openxr_joints_carry_the_trackers_velocities() {
    let names = [
        "palm",
        "wrist",
        "thumb_metacarpal",
        "thumb_proximal",
        "thumb_distal",
        "thumb_tip",
        "index_metacarpal",
        "index_proximal",
        "index_intermediate",
        "index_distal",
        "index_tip",
        "middle_metacarpal",
        "middle_proximal",
        "middle_intermediate",
        "middle_distal",
        "middle_tip",
        "ring_metacarpal",
        "ring_proximal",
        "ring_intermediate",
        "ring_distal",
        "ring_tip",
        "little_metacarpal",
        "little_proximal",
        "little_intermediate",
        "little_distal",
        "little_tip",
    ];
    let (_, _, descriptors) = tracked(Handedness::Right, 40);
    let hands: Vec<_> = descriptors.iter().map(openxr).collect();
    let got: Vec<&str> = hands[0].joints.iter().map(|j| j.name.as_str()).collect();
    assert_eq!(got, names);
    for i in 20..39 {
        let (before, now, after) = (&hands[i - 1], &hands[i], &hands[i + 1]);
        assert_eq!(now.status, Status::Tracking);
        for (k, joint) in now.joints.iter().enumerate() {
            assert!(joint.position_valid && joint.position_tracked || k < 2 || k % 5 == 1);
            let moved = (Vector3::from(after.joints[k].position)
                - Vector3::from(before.joints[k].position))
                * (FPS / 2.0);
            let v = Vector3::from(joint.linear_velocity);
            assert!(
                (v - moved).norm() < 0.1 * moved.norm() + 0.005,
                "frame {i} {}: {v} against {moved}",
                joint.name
            );
            let turn = |h: &XrHand<OpenXrJoint>| {
                let [x, y, z, w] = h.joints[k].orientation;
                UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z))
            };
            let spun = (turn(after) * turn(before).inverse()).scaled_axis() * (FPS / 2.0);
            let w = Vector3::from(joint.angular_velocity);
            assert!(
                (w - spun).norm() < 0.15 * spun.norm() + 0.05,
                "frame {i} {}: {w} against {spun}",
                joint.name
            );
        }
    }
    let palm = &hands[30].joints[0];
    let middle = &hands[30].joints[11..13];
    let between = (Vector3::from(middle[0].position) + Vector3::from(middle[1].position)) / 2.0;
    assert_relative_eq!(Vector3::from(palm.position), between, epsilon = 1e-12);
}

#[test]
fn a_lost_hand_has_no_valid_openxr_joints_and_no_velocity() {
    let (_, camera, _) = tracked(Handedness::Right, 1);
    let hand = HandGeometry::from_hand_length(0.18, Handedness::Right).unwrap();
    let mut tracker = Tracker::new(camera, hand, TrackerConfig::default());
    let d = tracker.track(0.0, &[]);
    assert_eq!(d.status, Status::Lost);
    for j in openxr(&d).joints {
        assert!(!j.position_valid && !j.orientation_valid && !j.position_tracked);
        assert_eq!(j.linear_velocity, [0.0; 3]);
    }
}

#[test]
fn mediapipe_landmarks_are_normalised_to_the_image_with_depth_from_the_wrist() {
    let (_, camera, descriptors) = tracked(Handedness::Left, 5);
    let d = &descriptors[4];
    let hand = mediapipe(d, &camera);
    assert_eq!(hand.handedness[0].category_name, "Left");
    assert_eq!(hand.landmarks.len(), 21);
    for (j, l) in hand.landmarks.iter().enumerate() {
        assert_relative_eq!(l.x * 640.0, d.projected[j][0], epsilon = 1e-9);
        assert_relative_eq!(l.y * 480.0, d.projected[j][1], epsilon = 1e-9);
        // Nearer than the wrist is negative, on the scale of x.
        let dz = d.joints[j][2] - d.joints[0][2];
        assert_eq!(l.z < 0.0, dz < 0.0);
        let dx_px = camera.fx * dz / d.joints[0][2];
        assert_relative_eq!(l.z * 640.0, dx_px, epsilon = 1e-9);
    }
    let centre: Vector3<f64> = hand
        .world_landmarks
        .iter()
        .map(|l| Vector3::new(l.x, l.y, l.z))
        .sum();
    assert!(centre.norm() < 1e-12);
    let json = serde_json::to_value(shape(d, Layout::Mediapipe, &camera)).unwrap();
    assert_eq!(json["handedness"][0]["categoryName"], "Left");
    assert_eq!(json["layout"], "mediapipe");
    assert_eq!(json["frame"], 4);
}

/// Forward kinematics of a BVH file: per frame, each joint's and End
/// Site's position, in the order they appear.
fn bvh_positions(text: &str) -> Vec<Vec<Vector3<f64>>> {
    struct Node {
        parent: Option<usize>,
        offset: Vector3<f64>,
        channels: Vec<String>,
    }
    let mut nodes: Vec<Node> = Vec::new();
    let mut stack: Vec<usize> = Vec::new();
    let mut lines = text.lines();
    for line in lines.by_ref() {
        let words: Vec<&str> = line.split_whitespace().collect();
        match words.first().copied() {
            Some("ROOT" | "JOINT" | "End") => nodes.push(Node {
                parent: stack.last().copied(),
                offset: Vector3::zeros(),
                channels: vec![],
            }),
            Some("{") => stack.push(nodes.len() - 1),
            Some("}") => {
                stack.pop();
            }
            Some("OFFSET") => {
                let v: Vec<f64> = words[1..].iter().map(|w| w.parse().unwrap()).collect();
                nodes.last_mut().unwrap().offset = Vector3::new(v[0], v[1], v[2]);
            }
            Some("CHANNELS") => {
                nodes.last_mut().unwrap().channels =
                    words[2..].iter().map(|w| w.to_string()).collect();
            }
            Some("MOTION") => break,
            _ => {}
        }
    }
    let mut out = Vec::new();
    for line in lines.skip(2) {
        let mut values = line.split_whitespace().map(|w| w.parse::<f64>().unwrap());
        let mut global: Vec<(Rotation3<f64>, Vector3<f64>)> = Vec::new();
        for node in &nodes {
            let mut r = Rotation3::identity();
            let mut t = node.offset;
            for c in &node.channels {
                let v = values.next().unwrap();
                let k = "XYZ".find(&c[..1]).unwrap();
                if c.ends_with("position") {
                    t[k] = v;
                } else {
                    let axis = nalgebra::Unit::new_unchecked(Vector3::ith(k, 1.0));
                    r *= Rotation3::from_axis_angle(&axis, v.to_radians());
                }
            }
            global.push(match node.parent {
                Some(p) => (global[p].0 * r, global[p].1 + global[p].0 * t),
                None => (r, t),
            });
        }
        out.push(global.into_iter().map(|(_, p)| p).collect());
    }
    out
}

#[test]
fn bvh_forward_kinematics_reproduces_the_descriptors_joints() {
    for handedness in [Handedness::Right, Handedness::Left] {
        let (hand, _, descriptors) = tracked(handedness, 20);
        let text = String::from_utf8(write_recording(
            &descriptors,
            Layout::Bvh,
            &Camera::vga(),
            &hand,
        ))
        .unwrap();
        assert!(
            text.contains("Frames: 20\nFrame Time: 0.033333\n"),
            "{text}"
        );
        let frames = bvh_positions(&text);
        assert_eq!(frames.len(), 20);
        for (d, positions) in descriptors.iter().zip(&frames) {
            // Nodes in file order: wrist, then per finger three joints and a tip.
            assert_eq!(positions.len(), NUM_JOINTS);
            for (j, p) in positions.iter().enumerate() {
                let err = (p - xr(d.joints[j])).norm();
                assert!(
                    err < 1e-4,
                    "{handedness:?} frame {} point {j}: {err}",
                    d.frame
                );
            }
        }
    }
}

#[test]
fn csv_rows_have_a_value_for_every_documented_column() {
    let (hand, camera, descriptors) = tracked(Handedness::Right, 3);
    let text =
        String::from_utf8(write_recording(&descriptors, Layout::Csv, &camera, &hand)).unwrap();
    let rows: Vec<Vec<&str>> = text.lines().map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len(), 4);
    let header = &rows[0];
    assert_eq!(header.len(), 4 + 63 + 7 + NUM_ANGLES + 1);
    assert_eq!(header[4..7], ["wrist_x", "wrist_y", "wrist_z"]);
    for (row, d) in rows[1..].iter().zip(&descriptors) {
        assert_eq!(row.len(), header.len());
        assert_eq!(row[2], d.status.name());
        let column = |name: &str| row[header.iter().position(|h| *h == name).unwrap()];
        assert_eq!(
            column("index_tip_y").parse::<f64>().unwrap(),
            d.joints[8][1]
        );
        assert_eq!(
            column("ring_pip_flexion").parse::<f64>().unwrap(),
            d.params.angles[14]
        );
    }
}

#[test]
fn every_layout_name_round_trips() {
    for layout in Layout::ALL {
        assert_eq!(Layout::from_name(layout.name()), Some(layout));
        assert_eq!(
            serde_json::to_value(layout).unwrap(),
            serde_json::json!(layout.name())
        );
    }
    assert_eq!(Layout::from_name("fbx"), None);
    assert!(Layout::Bvh.is_recording() && !Layout::Webxr.is_recording());
}
