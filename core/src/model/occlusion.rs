//! Occlusion from geometry (SPEC §8, and §6 for the tracker): a marker is hidden when a finger or
//! the palm lies between it and the camera.
//!
//! The hand is a set of capsules (one per bone) and a thick convex slab over
//! the palm (wrist, thumb CMC and the four MCPs). Each marker is taken at the
//! point of its ring (or cap, disc, band) that faces the camera, and the
//! segment from the camera to that point is tested against every solid that
//! is not part of the marker's own joint. The tests are a few dozen dot
//! products per point, written here because no maintained crate on our
//! nalgebra version offers segment–capsule and segment–polytope queries
//! without a full collision-detection stack.

use nalgebra::Vector3;

use crate::model::{Finger, HandGeometry, Joint, NUM_JOINTS};

/// Bone radii per chain, palm outward, as fractions of hand length: about
/// 9 mm at the proximal phalanx and 7 mm at the distal one on an 18.5 cm
/// hand. The thumb metacarpal stands for the thenar eminence.
const BONE_RADII: [[f64; 3]; 5] = [
    [0.070, 0.058, 0.052],
    [0.050, 0.045, 0.040],
    [0.052, 0.046, 0.041],
    [0.049, 0.044, 0.039],
    [0.044, 0.040, 0.036],
];

/// Half the palm's thickness, fraction of hand length (a 2.4 cm palm).
const PALM_HALF_THICKNESS: f64 = 0.065;

/// Half the wrist's width, fraction of hand length (a 5.2 cm wrist).
const WRIST_HALF_WIDTH: f64 = 0.14;

/// Distance from point `j` to the skin of a hand `hand_length` long, metres:
/// the radius of the bone that leaves it toward the tip (at a tip, of the
/// last bone; at the wrist, half the palm's thickness).
pub fn joint_radius(j: usize, hand_length: f64) -> f64 {
    if j == 0 {
        return palm_half_thickness(hand_length);
    }
    BONE_RADII[(j - 1) / 4][((j - 1) % 4).min(2)] * hand_length
}

/// Half the palm's thickness of a hand `hand_length` long, metres.
pub fn palm_half_thickness(hand_length: f64) -> f64 {
    PALM_HALF_THICKNESS * hand_length
}

/// The sight line stops this short of the marker, metres, so that the
/// surface a marker sits on does not hide it.
const SURFACE_MARGIN: f64 = 1e-3;

/// Points nearer the camera plane than this are not seen, metres.
const NEAR_PLANE: f64 = 1e-3;

/// Number of solids that bound the palm slab: up to seven hull edges, the
/// back and the front.
const MAX_PALM_PLANES: usize = 9;

/// Which of the 21 points the camera (at the origin of the points' frame)
/// can see. `points` are the posed joints in the camera frame, metres.
pub fn visible_points(
    hand: &HandGeometry,
    points: &[Vector3<f64>; NUM_JOINTS],
) -> [bool; NUM_JOINTS] {
    visible_among(hand, points, &[true; NUM_JOINTS])
}

/// [`visible_points`] for the points `asked` only (the rest come back `false`).
pub fn visible_among(
    hand: &HandGeometry,
    points: &[Vector3<f64>; NUM_JOINTS],
    asked: &[bool; NUM_JOINTS],
) -> [bool; NUM_JOINTS] {
    visible_from(hand, points, None, asked)
}

/// [`visible_among`] for markers at `markers` (where a
/// [`MarkerModel`](super::MarkerModel) puts them) rather than at this
/// module's own marker geometry: a marker off its joint is seen when no
/// solid lies across the sight line to its point, and a disc on the back of
/// the palm (a chain's base) only while the back faces the camera.
pub fn visible_markers_among(
    hand: &HandGeometry,
    points: &[Vector3<f64>; NUM_JOINTS],
    markers: &[Vector3<f64>; NUM_JOINTS],
    asked: &[bool; NUM_JOINTS],
) -> [bool; NUM_JOINTS] {
    visible_from(hand, points, Some(markers), asked)
}

fn visible_from(
    hand: &HandGeometry,
    points: &[Vector3<f64>; NUM_JOINTS],
    markers: Option<&[Vector3<f64>; NUM_JOINTS]>,
    asked: &[bool; NUM_JOINTS],
) -> [bool; NUM_JOINTS] {
    let occluders = Occluders::new(hand, points);
    let (palm, hand_length) = (&occluders.palm, occluders.hand_length);
    let mut visible = [false; NUM_JOINTS];
    for (j, seen) in visible.iter_mut().enumerate().filter(|(j, _)| asked[*j]) {
        let joint = Joint::ALL[j];
        let disc = joint.segment() == Some(0);
        let (marker, on_palm) = match markers {
            Some(m) if m[j] != points[j] => {
                // The disc lies on the palm's back, which cannot hide it.
                if disc && palm.as_ref().is_some_and(|p| p.n.dot(&m[j]) >= 0.0) {
                    continue;
                }
                (m[j], disc)
            }
            _ => match marker_point(joint, points, palm.as_ref(), hand_length) {
                Some(marker) => (marker, false),
                None => continue,
            },
        };
        *seen = occluders.sight_is_clear(j, &marker, on_palm);
    }
    visible
}

/// The solids of one posed hand that can hide its markers: its bones and
/// its palm slab, built once for all the points asked about.
pub struct Occluders<'a> {
    points: &'a [Vector3<f64>; NUM_JOINTS],
    palm: Option<Palm>,
    hand_length: f64,
}

impl<'a> Occluders<'a> {
    /// The occluders of `hand` posed at `points` (camera frame, metres).
    pub fn new(hand: &HandGeometry, points: &'a [Vector3<f64>; NUM_JOINTS]) -> Occluders<'a> {
        let hand_length = hand.hand_length();
        Occluders {
            points,
            palm: Palm::new(hand, points, hand_length),
            hand_length,
        }
    }

    /// Whether the camera sees `p`, a point on the paint of point `j`'s ring
    /// or band (not a palm disc): what [`visible_markers_among`] answers for
    /// a marker's own point, for any point of its paint.
    pub fn sees_paint(&self, j: usize, p: &Vector3<f64>) -> bool {
        self.sight_is_clear(j, p, false)
    }

    /// Whether nothing but point `j`'s own joint lies between the camera and
    /// `marker`, a point of `j`'s marker (`on_palm`: a disc on the palm's back).
    fn sight_is_clear(&self, j: usize, marker: &Vector3<f64>, on_palm: bool) -> bool {
        if marker.z <= NEAR_PLANE {
            return false;
        }
        let end = marker * (1.0 - SURFACE_MARGIN / marker.norm());
        let by_bone =
            bones().any(|(chain, k)| bone_hides(self.points, j, chain, k, &end, self.hand_length));
        let by_palm = Joint::ALL[j] != Joint::ThumbCmc
            && !on_palm
            && self
                .palm
                .as_ref()
                .is_some_and(|p| p.crosses(&Vector3::zeros(), &end));
        !by_bone && !by_palm
    }
}

/// Whether bone `k` of `chain` lies across the sight line from the camera
/// to `end`, the marker of point `j`. A marker's own bones never hide it,
/// and the knuckle next to it is part of its joint: a bone of the same
/// chain that meets it there is cut back by a finger's width.
fn bone_hides(
    points: &[Vector3<f64>; NUM_JOINTS],
    j: usize,
    chain: usize,
    k: usize,
    end: &Vector3<f64>,
    hand_length: f64,
) -> bool {
    let (a, b) = bone_ends(chain, k);
    if a == j || b == j {
        return false;
    }
    let radius = BONE_RADII[chain][k] * hand_length;
    let (mut start, mut stop) = (points[a], points[b]);
    if Joint::ALL[j].finger().map(Finger::index) == Some(chain) {
        let length = (stop - start).norm();
        let along = (stop - start)
            .try_normalize(1e-12)
            .unwrap_or_else(Vector3::zeros);
        let cut = (2.0 * radius).min(length);
        if j + 1 == a {
            start += along * cut;
        }
        if b + 1 == j {
            stop -= along * cut;
        }
    }
    segment_distance_squared(Vector3::zeros(), *end, start, stop) < radius * radius
}

/// All 15 bones as (chain, bone index from the palm).
fn bones() -> impl Iterator<Item = (usize, usize)> {
    (0..5).flat_map(|c| (0..3).map(move |k| (c, k)))
}

/// The points at both ends of a bone.
fn bone_ends(chain: usize, k: usize) -> (usize, usize) {
    let base = 1 + 4 * chain;
    (base + k, base + k + 1)
}

/// Where the camera looks at a joint's marker: the camera-facing point of
/// its ring, the tip's cap, the wrist band or, for a finger MCP, the disc on
/// the back of the hand (`None` when that disc faces away).
fn marker_point(
    joint: Joint,
    p: &[Vector3<f64>; NUM_JOINTS],
    palm: Option<&Palm>,
    hand_length: f64,
) -> Option<Vector3<f64>> {
    let j = joint.index();
    let to_camera = -p[j].try_normalize(1e-12)?;
    let (Some(finger), Some(segment)) = (joint.finger(), joint.segment()) else {
        // The wrist band: an ellipse as wide as the wrist and as thick as the palm.
        let Some(palm) = palm else { return Some(p[j]) };
        let across = to_camera - palm.x * palm.x.dot(&to_camera);
        let Some(dir) = across.try_normalize(1e-9) else {
            return Some(p[j]);
        };
        let half_width = WRIST_HALF_WIDTH * hand_length;
        return Some(
            p[j] + palm.z * (dir.dot(&palm.z) * half_width)
                + palm.n * (dir.dot(&palm.n) * palm.half_thickness),
        );
    };
    let c = finger.index();
    if segment == 0 && finger != Finger::Thumb {
        let Some(palm) = palm else { return Some(p[j]) };
        let disc = p[j] + palm.n * (palm.half_thickness - palm.n.dot(&(p[j] - palm.origin)));
        return (palm.n.dot(&disc) < 0.0).then_some(disc);
    }
    if segment == 3 {
        return Some(p[j] + to_camera * (BONE_RADII[c][2] * hand_length));
    }
    // A ring around the bone axis at this joint.
    let out = (p[j + 1] - p[j]).try_normalize(1e-12)?;
    let radius = BONE_RADII[c][segment.saturating_sub(1)] * hand_length;
    if segment == 0 {
        return Some(ring_point(p[j], out, to_camera, radius, None));
    }
    let into = (p[j] - p[j - 1]).try_normalize(1e-12)?;
    let axis = (into + out).try_normalize(1e-9).unwrap_or(out);
    // The inside of a bent joint is a crease: there the ring shows only its side.
    let crease = (out - into).try_normalize(0.2);
    Some(ring_point(p[j], axis, to_camera, radius, crease))
}

/// The point of a ring around `axis` at `centre` that faces the camera,
/// kept out of the `crease` side of a bent joint.
fn ring_point(
    centre: Vector3<f64>,
    axis: Vector3<f64>,
    to_camera: Vector3<f64>,
    radius: f64,
    crease: Option<Vector3<f64>>,
) -> Vector3<f64> {
    let mut across = to_camera - axis * axis.dot(&to_camera);
    if let Some(inner) = crease {
        across -= inner * across.dot(&inner).max(0.0);
    }
    match across.try_normalize(1e-9) {
        Some(dir) => centre + dir * radius,
        None => centre,
    }
}

/// The palm as a slab: the convex hull of the wrist (as wide as the wrist),
/// the thumb CMC and the MCPs in the palm plane, thickened both ways.
struct Palm {
    origin: Vector3<f64>,
    /// Toward the middle MCP.
    x: Vector3<f64>,
    /// Out of the back of the hand.
    n: Vector3<f64>,
    /// Completes the right-handed frame.
    z: Vector3<f64>,
    half_thickness: f64,
    /// Bounding planes `(normal, offset)`: inside where `normal · (q − origin) <= offset`.
    planes: [(Vector3<f64>, f64); MAX_PALM_PLANES],
    count: usize,
}

impl Palm {
    /// The slab of a posed hand; `None` when its palm points are degenerate.
    fn new(hand: &HandGeometry, p: &[Vector3<f64>; NUM_JOINTS], hand_length: f64) -> Option<Palm> {
        let origin = p[Joint::Wrist.index()];
        let x = (p[Joint::MiddleMcp.index()] - origin).try_normalize(1e-9)?;
        // As in `HandGeometry::from_reference_joints`; a mirrored hand flips the cross product.
        let across = p[Joint::LittleMcp.index()] - p[Joint::IndexMcp.index()];
        let n = across.cross(&x) * hand.mirror_sign();
        let n = (n - x * x.dot(&n)).try_normalize(1e-9)?;
        let z = x.cross(&n);
        let half_thickness = PALM_HALF_THICKNESS * hand_length;
        let half_width = WRIST_HALF_WIDTH * hand_length;
        let in_plane = |q: Vector3<f64>| [(q - origin).dot(&x), (q - origin).dot(&z)];
        let mut corners = [
            [0.0, -half_width],
            [0.0, half_width],
            in_plane(p[Joint::ThumbCmc.index()]),
            in_plane(p[Joint::IndexMcp.index()]),
            in_plane(p[Joint::MiddleMcp.index()]),
            in_plane(p[Joint::RingMcp.index()]),
            in_plane(p[Joint::LittleMcp.index()]),
        ];
        let (hull, edges) = convex_hull(&mut corners);
        let mut planes = [(Vector3::zeros(), 0.0); MAX_PALM_PLANES];
        planes[0] = (n, half_thickness);
        planes[1] = (-n, half_thickness);
        for e in 0..edges {
            let (a, b) = (hull[e], hull[(e + 1) % edges]);
            // Outward normal of a counter-clockwise edge.
            let normal2 = [b[1] - a[1], a[0] - b[0]];
            let len = normal2[0].hypot(normal2[1]);
            let (nu, nv) = (normal2[0] / len, normal2[1] / len);
            planes[2 + e] = (x * nu + z * nv, nu * a[0] + nv * a[1]);
        }
        Some(Palm {
            origin,
            x,
            n,
            z,
            half_thickness,
            planes,
            count: 2 + edges,
        })
    }

    /// Whether the open segment from `a` to `b` passes through the slab's interior
    /// (Cyrus–Beck clipping against its bounding planes).
    fn crosses(&self, a: &Vector3<f64>, b: &Vector3<f64>) -> bool {
        let (mut enter, mut exit) = (0.0f64, 1.0f64);
        let (a, d) = (a - self.origin, b - a);
        for (normal, offset) in &self.planes[..self.count] {
            let room = offset - normal.dot(&a);
            let rate = normal.dot(&d);
            if rate.abs() < 1e-15 {
                if room < 0.0 {
                    return false;
                }
            } else if rate > 0.0 {
                exit = exit.min(room / rate);
            } else {
                enter = enter.max(room / rate);
            }
            if enter >= exit {
                return false;
            }
        }
        exit - enter > 1e-9
    }
}

/// Counter-clockwise convex hull of up to seven 2D points (Andrew's monotone
/// chain), sorting `points` in place; returns the hull and its vertex count.
fn convex_hull(points: &mut [[f64; 2]; 7]) -> ([[f64; 2]; 7], usize) {
    points.sort_unstable_by(|a, b| a[0].total_cmp(&b[0]).then(a[1].total_cmp(&b[1])));
    let cross = |o: [f64; 2], a: [f64; 2], b: [f64; 2]| {
        (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])
    };
    // Lower then upper chain; the stack holds at most 2·7 entries.
    let mut stack = [[0.0; 2]; 14];
    let mut len = 0;
    for pass in 0..2 {
        let floor = len;
        for i in 0..points.len() {
            let q = if pass == 0 {
                points[i]
            } else {
                points[points.len() - 1 - i]
            };
            while len >= floor + 2 && cross(stack[len - 2], stack[len - 1], q) <= 0.0 {
                len -= 1;
            }
            stack[len] = q;
            len += 1;
        }
        // The chain's last point starts the next one.
        len -= 1;
    }
    let mut hull = [[0.0; 2]; 7];
    let count = len.min(7);
    hull[..count].copy_from_slice(&stack[..count]);
    (hull, count)
}

/// Squared distance between segments `[p1, q1]` and `[p2, q2]`
/// (Ericson, Real-Time Collision Detection, §5.1.9).
pub(super) fn segment_distance_squared(
    p1: Vector3<f64>,
    q1: Vector3<f64>,
    p2: Vector3<f64>,
    q2: Vector3<f64>,
) -> f64 {
    let (d1, d2, r) = (q1 - p1, q2 - p2, p1 - p2);
    let (a, e, f) = (d1.norm_squared(), d2.norm_squared(), d2.dot(&r));
    const EPS: f64 = 1e-18;
    let (s, t) = if a <= EPS && e <= EPS {
        (0.0, 0.0)
    } else if a <= EPS {
        (0.0, (f / e).clamp(0.0, 1.0))
    } else {
        let c = d1.dot(&r);
        if e <= EPS {
            ((-c / a).clamp(0.0, 1.0), 0.0)
        } else {
            let b = d1.dot(&d2);
            let denom = a * e - b * b;
            let mut s = if denom > EPS {
                ((b * f - c * e) / denom).clamp(0.0, 1.0)
            } else {
                0.0
            };
            let mut t = (b * s + f) / e;
            if t < 0.0 {
                t = 0.0;
                s = (-c / a).clamp(0.0, 1.0);
            } else if t > 1.0 {
                t = 1.0;
                s = ((b - c) / a).clamp(0.0, 1.0);
            }
            (s, t)
        }
    };
    (p1 + d1 * s - (p2 + d2 * t)).norm_squared()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{Handedness, Pose, forward_kinematics};
    use crate::synth::shape;
    use nalgebra::{Matrix3, Rotation3, UnitQuaternion};

    /// Back of the hand toward the camera, fingers up in the image.
    fn back_view() -> Rotation3<f64> {
        Rotation3::from_matrix_unchecked(Matrix3::new(
            0.0, 0.0, 1.0, -1.0, 0.0, 0.0, 0.0, -1.0, 0.0,
        ))
    }

    fn posed(
        hand: &HandGeometry,
        name: &str,
        rotation: Rotation3<f64>,
    ) -> [Vector3<f64>; NUM_JOINTS] {
        let angles = shape(name).unwrap_or_else(|| panic!("{name} is in the library"));
        let pose = Pose::new(
            Vector3::new(0.0, 0.08, 0.5),
            UnitQuaternion::from_rotation_matrix(&rotation),
            angles,
        );
        forward_kinematics(hand, &pose)
    }

    fn hidden(visible: &[bool; NUM_JOINTS]) -> Vec<&'static str> {
        (0..NUM_JOINTS)
            .filter(|j| !visible[*j])
            .map(|j| Joint::ALL[j].name())
            .collect()
    }

    #[test]
    fn a_fist_seen_from_the_back_hides_its_fingertips_but_not_its_knuckles() {
        let hand = HandGeometry::default();
        let visible = visible_points(&hand, &posed(&hand, "fist", back_view()));
        for j in [
            Joint::IndexTip,
            Joint::MiddleTip,
            Joint::RingTip,
            Joint::LittleTip,
        ] {
            assert!(!visible[j.index()], "{} is hidden", j.name());
        }
        // The knuckles: MCP discs, and the PIP rings of the fingers that top the fist.
        for j in [
            Joint::Wrist,
            Joint::IndexMcp,
            Joint::MiddleMcp,
            Joint::RingMcp,
            Joint::LittleMcp,
            Joint::IndexPip,
            Joint::MiddlePip,
        ] {
            assert!(
                visible[j.index()],
                "{} is seen; hidden: {:?}",
                j.name(),
                hidden(&visible)
            );
        }
    }

    #[test]
    fn an_open_or_relaxed_hand_seen_from_the_back_hides_nothing() {
        for handedness in [Handedness::Right, Handedness::Left] {
            let hand = HandGeometry::from_hand_length(0.185, handedness).unwrap();
            for name in ["open", "relaxed"] {
                let visible = visible_points(&hand, &posed(&hand, name, back_view()));
                assert!(
                    hidden(&visible).is_empty(),
                    "{handedness:?} {name} hides {:?}",
                    hidden(&visible)
                );
            }
        }
    }

    /// The joints of shape `name` and where the unique glove's surface markers put their markers.
    fn surface_markers(
        hand: &HandGeometry,
        rotation: Rotation3<f64>,
        name: &str,
    ) -> ([Vector3<f64>; NUM_JOINTS], [Vector3<f64>; NUM_JOINTS]) {
        let pose = Pose::new(
            Vector3::new(0.0, 0.08, 0.5),
            UnitQuaternion::from_rotation_matrix(&rotation),
            shape(name).unwrap(),
        );
        let mut kin = crate::model::Kinematics::default();
        kin.update(hand, &pose);
        crate::detect::Glove::unique()
            .marker_model(hand, true)
            .place(&mut kin);
        (kin.points, kin.markers)
    }

    #[test]
    fn surface_markers_of_an_open_hand_show_from_the_back_and_their_discs_hide_from_the_front() {
        let hand = HandGeometry::default();
        let all = [true; NUM_JOINTS];
        let (points, markers) = surface_markers(&hand, back_view(), "open");
        let visible = visible_markers_among(&hand, &points, &markers, &all);
        assert!(hidden(&visible).is_empty(), "hides {:?}", hidden(&visible));
        let front =
            Rotation3::from_axis_angle(&Vector3::y_axis(), std::f64::consts::PI) * back_view();
        let (points, markers) = surface_markers(&hand, front, "open");
        let visible = visible_markers_among(&hand, &points, &markers, &all);
        for f in Finger::ALL {
            let disc = f.joints()[0];
            assert!(!visible[disc.index()], "{} is hidden", disc.name());
        }
        assert!(
            visible[Joint::IndexTip.index()],
            "hides {:?}",
            hidden(&visible)
        );
    }

    #[test]
    fn the_palm_seen_from_the_front_hides_the_knuckle_discs() {
        let hand = HandGeometry::default();
        let palm_view =
            back_view() * Rotation3::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
        let visible = visible_points(&hand, &posed(&hand, "open", palm_view));
        for j in [
            Joint::IndexMcp,
            Joint::MiddleMcp,
            Joint::RingMcp,
            Joint::LittleMcp,
        ] {
            assert!(!visible[j.index()], "{} is on the back", j.name());
        }
        for j in [
            Joint::Wrist,
            Joint::IndexTip,
            Joint::MiddlePip,
            Joint::ThumbTip,
        ] {
            assert!(visible[j.index()], "{} faces the camera", j.name());
        }
    }

    #[test]
    fn a_point_behind_the_palm_in_an_oblique_view_is_hidden() {
        let hand = HandGeometry::default();
        let oblique =
            Rotation3::from_axis_angle(&Vector3::y_axis(), 50f64.to_radians()) * back_view();
        let mut points = posed(&hand, "open", oblique);
        let centre = (points[0] + points[5] + points[9] + points[13] + points[17]) / 5.0;
        let back = oblique * Vector3::y();
        let tip = Joint::IndexTip.index();
        points[tip] = centre - back * 0.03;
        assert!(!visible_points(&hand, &points)[tip], "behind the palm");
        points[tip] = centre + back * 0.03;
        assert!(
            visible_points(&hand, &points)[tip],
            "in front of the back of the hand"
        );
    }

    #[test]
    fn a_hand_seen_edge_on_hides_fingers_behind_the_little_finger() {
        let hand = HandGeometry::default();
        // Little-finger side toward the camera.
        let edge_on = back_view()
            * Rotation3::from_axis_angle(&Vector3::x_axis(), -std::f64::consts::FRAC_PI_2);
        let visible = visible_points(&hand, &posed(&hand, "b", edge_on));
        let behind = [Finger::Index, Finger::Middle, Finger::Ring]
            .iter()
            .flat_map(|f| f.joints()[1..].to_vec())
            .filter(|j| !visible[j.index()])
            .count();
        assert!(behind >= 3, "only {behind} hidden: {:?}", hidden(&visible));
        for j in Finger::Little.joints()[1..].iter() {
            assert!(visible[j.index()], "{} is in front", j.name());
        }
    }

    #[test]
    fn points_behind_the_camera_are_not_seen() {
        let hand = HandGeometry::default();
        let mut points = posed(&hand, "open", back_view());
        for p in points.iter_mut() {
            p.z -= 1.0;
        }
        assert!(visible_points(&hand, &points).iter().all(|v| !v));
    }

    #[test]
    fn segment_distance_handles_crossing_parallel_and_degenerate_segments() {
        let v = Vector3::new;
        let d = |a, b, c, e| segment_distance_squared(a, b, c, e).sqrt();
        assert!(
            (d(
                v(-1.0, 0.0, 0.0),
                v(1.0, 0.0, 0.0),
                v(0.0, -1.0, 0.5),
                v(0.0, 1.0, 0.5)
            ) - 0.5)
                .abs()
                < 1e-12
        );
        assert!(
            (d(
                v(0.0, 0.0, 0.0),
                v(1.0, 0.0, 0.0),
                v(0.0, 0.3, 0.0),
                v(1.0, 0.3, 0.0)
            ) - 0.3)
                .abs()
                < 1e-12
        );
        assert!(
            (d(
                v(0.0, 0.0, 0.0),
                v(1.0, 0.0, 0.0),
                v(3.0, 0.0, 0.0),
                v(3.0, 0.0, 0.0)
            ) - 2.0)
                .abs()
                < 1e-12
        );
    }
}
