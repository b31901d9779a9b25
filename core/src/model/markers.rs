//! Where a glove's markers are seen (SPEC §3.3: "markers on a glove sit
//! near, not on, the joints"). A detector reports the centroid of a marker's
//! visible paint, which lies on the glove's surface: discs on the back of the
//! palm stand above the knuckles, the visible half of a ring leans toward the
//! camera, a fingertip cap sits behind the tip. [`MarkerModel`] turns the
//! posed joints into the points those centroids measure.
//!
//! Each offset has a part fixed in the frame of the link that carries the
//! joint (a disc's height over the palm, a band's place along the forearm)
//! and, for rings and caps, a part toward the camera. The fixed part rides on
//! its link, so `axis × (point − pivot)` differentiates it exactly; the part
//! toward the camera is recomputed at every evaluation and differentiated as
//! if fixed on the link (see [`Kinematics::marker_jacobian`]).

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use super::geometry::HandGeometry;
use super::joints::{Finger, Joint, NUM_JOINTS};
use super::kinematics::Kinematics;

/// Share of a band's radius by which the projected-area centroid of its
/// visible half lies toward the camera: ∫cos²φ / ∫cosφ over the facing half.
const BAND_CENTROID_SHARE: f64 = std::f64::consts::FRAC_PI_4;

/// Entries of a cap's centroid table over the cosine between the bone and
/// the view ray, from −1 to 1.
const CAP_TABLE: usize = 21;

/// Samples of a cap's surface per table entry: along the bone, around it.
const CAP_SAMPLES: [usize; 2] = [12, 24];

/// The glove's shape as the markers ride on it, as shares of hand length:
/// the renderer draws these proportions and the marker model measures them.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GloveSurface {
    /// Radius of each finger's glove tube at its proximal phalanx, thumb first.
    pub finger_radius: [f64; 5],
    /// Radius of the proximal, middle and distal phalanx relative to `finger_radius`.
    pub segment_taper: [f64; 3],
    /// Radius of the tube over the thumb's metacarpal.
    pub thumb_metacarpal_radius: f64,
    /// How far the back of the palm (where the CMC and MCP discs lie) stands
    /// above the highest palm point.
    pub palm_half_thickness: f64,
    /// Radius of the forearm, round which the wrist band goes.
    pub forearm_radius: f64,
}

impl Default for GloveSurface {
    fn default() -> Self {
        GloveSurface {
            finger_radius: [0.052, 0.047, 0.048, 0.045, 0.040],
            segment_taper: [1.0, 0.9, 0.82],
            thumb_metacarpal_radius: 0.065,
            palm_half_thickness: 0.06,
            forearm_radius: 0.095,
        }
    }
}

impl GloveSurface {
    /// Radius of the tube over bone `segment` (0 = metacarpal for the thumb,
    /// proximal phalanx for a finger) of `finger`, share of hand length.
    pub fn bone_radius(&self, finger: Finger, segment: usize) -> f64 {
        if finger == Finger::Thumb && segment == 0 {
            self.thumb_metacarpal_radius
        } else {
            self.finger_radius[finger.index()] * self.segment_taper[segment.min(2)]
        }
    }

    /// Checks that every proportion is a plausible share of hand length.
    pub fn validate(&self) -> Result<(), &'static str> {
        let radii = self
            .finger_radius
            .iter()
            .chain([&self.thumb_metacarpal_radius, &self.forearm_radius]);
        let share = |v: &f64| (0.005..=0.3).contains(v);
        if !radii.clone().all(share) {
            return Err("radii must be between 0.005 and 0.3 of hand length");
        }
        if !self.segment_taper.iter().all(|t| (0.2..=2.0).contains(t)) {
            return Err("segment_taper must be between 0.2 and 2");
        }
        if !(0.0..=0.3).contains(&self.palm_half_thickness) {
            return Err("palm_half_thickness must be between 0 and 0.3 of hand length");
        }
        Ok(())
    }
}

/// Which points a glove's marker centroids measure.
#[derive(Copy, Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MarkerPlacement {
    /// The joints themselves (2D hand points, exact projections).
    Joints,
    /// The visible paint on the glove's surface (what a detector measures).
    Surface,
}

/// How one joint's marker point is found from the posed hand.
#[derive(Copy, Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
enum Offset {
    /// On the joint.
    None,
    /// A fixed vector in the hand frame (a disc on the back of the palm), metres.
    Hand { offset: [f64; 3] },
    /// A band round the bone's bisector at the joint, seen from the camera.
    Ring { radius: f64 },
    /// A band round the forearm, `along` the hand's x axis from the wrist.
    Wrist { along: f64, radius: f64 },
    /// A cap over the fingertip of chain `chain` (see [`MarkerModel::caps`]).
    Cap { chain: usize },
}

/// Per cosine between bone and view ray, a cap's centroid along the bone and
/// toward the camera from the tip, metres.
type CapTable = [[f64; 2]; CAP_TABLE];

/// The points the 21 markers' centroids measure, for one hand in one glove.
/// Plain data, computed once per session.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MarkerModel {
    offsets: [Offset; NUM_JOINTS],
    /// The fingertip caps' centroids, per chain.
    caps: [CapTable; 5],
}

impl Default for MarkerModel {
    fn default() -> Self {
        MarkerModel::on_joints()
    }
}

impl MarkerModel {
    /// Markers on the joints: no offsets.
    pub fn on_joints() -> MarkerModel {
        MarkerModel {
            offsets: [Offset::None; NUM_JOINTS],
            caps: [[[0.0; 2]; CAP_TABLE]; 5],
        }
    }

    /// Markers on the surface of a glove of this shape worn on `hand`:
    /// bands `band_width` wide, fingertip caps `cap_length` long (metres).
    pub fn on_surface(
        hand: &HandGeometry,
        surface: &GloveSurface,
        band_width: f64,
        cap_length: f64,
    ) -> MarkerModel {
        let hl = hand.hand_length();
        let top = hand
            .palm
            .iter()
            .map(|q| q.y)
            .fold(f64::NEG_INFINITY, f64::max)
            + surface.palm_half_thickness * hl;
        let offsets = Joint::ALL.map(|joint| {
            let (Some(finger), Some(segment)) = (joint.finger(), joint.segment()) else {
                return Offset::Wrist {
                    along: -band_width,
                    radius: surface.forearm_radius * hl,
                };
            };
            match segment {
                0 => Offset::Hand {
                    offset: [0.0, top - hand.palm[finger.index()].y, 0.0],
                },
                3 => Offset::Cap {
                    chain: finger.index(),
                },
                // Where two tubes meet the joint lies in the nearer bone's round end.
                _ => Offset::Ring {
                    radius: surface.bone_radius(finger, segment - 1) * hl,
                },
            }
        });
        let caps = Finger::ALL.map(|f| cap_table(surface.bone_radius(f, 2) * hl, cap_length));
        MarkerModel { offsets, caps }
    }

    /// Whether every marker is on its joint.
    pub fn is_on_joints(&self) -> bool {
        self.offsets.iter().all(|o| *o == Offset::None)
    }

    /// Fills `kin.markers` from `kin.points`.
    pub fn place(&self, kin: &mut Kinematics) {
        self.place_parts(kin, true);
    }

    /// [`MarkerModel::place`], optionally without the parts toward the camera.
    pub(crate) fn place_parts(&self, kin: &mut Kinematics, toward_camera: bool) {
        let frame = *kin.hand_axes();
        let p = kin.points;
        for (j, offset) in self.offsets.iter().enumerate() {
            let x = p[j];
            if *offset == Offset::None {
                kin.markers[j] = x;
                continue;
            }
            let to_camera = -x.try_normalize(1e-12).unwrap_or_else(Vector3::z);
            let view = |v: f64| if toward_camera { v } else { 0.0 };
            kin.markers[j] = match *offset {
                Offset::None => x,
                Offset::Hand { offset } => x + frame * Vector3::from(offset),
                Offset::Ring { radius } => {
                    let out = (p[j + 1] - x).try_normalize(1e-12);
                    let into = (x - p[j - 1]).try_normalize(1e-12);
                    let axis = match (into, out) {
                        (Some(a), Some(b)) => (a + b).try_normalize(1e-9).unwrap_or(b),
                        (a, b) => b.or(a).unwrap_or_else(Vector3::x),
                    };
                    x + across(&axis, &to_camera) * view(BAND_CENTROID_SHARE * radius)
                }
                Offset::Wrist { along, radius } => {
                    let axis = frame.column(0).into_owned();
                    x + axis * along
                        + across(&axis, &to_camera) * view(BAND_CENTROID_SHARE * radius)
                }
                Offset::Cap { chain } => {
                    let axis = (x - p[j - 1])
                        .try_normalize(1e-12)
                        .unwrap_or_else(Vector3::x);
                    let [along, radial] = lookup(&self.caps[chain], axis.dot(&to_camera));
                    x + axis * along + across(&axis, &to_camera) * view(radial)
                }
            };
        }
    }
}

/// Unit vector toward `to_camera` perpendicular to `axis` (zero when they are parallel).
fn across(axis: &Vector3<f64>, to_camera: &Vector3<f64>) -> Vector3<f64> {
    (to_camera - axis * axis.dot(to_camera))
        .try_normalize(1e-6)
        .unwrap_or_else(Vector3::zeros)
}

/// Linear interpolation in a table over the cosine `c` in [−1, 1].
fn lookup(table: &CapTable, c: f64) -> [f64; 2] {
    let s = (c.clamp(-1.0, 1.0) + 1.0) * 0.5 * (CAP_TABLE - 1) as f64;
    let i = (s.floor() as usize).min(CAP_TABLE - 2);
    let f = s - i as f64;
    [0, 1].map(|k| table[i][k] * (1.0 - f) + table[i + 1][k] * f)
}

/// The projected-area centroid of the visible part of a fingertip cap, from
/// the tip, per cosine between bone and view ray: along the bone and toward
/// the camera. The cap covers the last `length` of a tube of `radius` that
/// ends in a half sphere; surfaces facing away from the camera do not show.
/// Integrated numerically once per model (no closed form covers a cap that
/// runs past the half sphere onto the tube).
fn cap_table(radius: f64, length: f64) -> CapTable {
    let [nu, nphi] = CAP_SAMPLES;
    std::array::from_fn(|k| {
        let c = -1.0 + 2.0 * k as f64 / (CAP_TABLE - 1) as f64;
        let s = (1.0 - c * c).max(0.0).sqrt();
        // Bone along x, the camera in the x–y plane: view = (c, s, 0).
        let (mut weight, mut along, mut radial) = (0.0, 0.0, 0.0);
        let mut add = |p: [f64; 3], n: [f64; 3], area: f64| {
            let facing = n[0] * c + n[1] * s;
            if facing > 0.0 {
                let w = facing * area;
                weight += w;
                along += w * p[0];
                radial += w * p[1];
            }
        };
        // The half sphere's zone from its centre (x = −radius from the tip):
        // area is uniform in the axial coordinate u.
        let u0 = (1.0 - length / radius).max(0.0);
        for a in 0..nu {
            let u = u0 + (1.0 - u0) * (a as f64 + 0.5) / nu as f64;
            let ring = (1.0 - u * u).sqrt();
            for b in 0..nphi {
                let phi = std::f64::consts::TAU * (b as f64 + 0.5) / nphi as f64;
                let n = [u, ring * phi.cos(), ring * phi.sin()];
                add(
                    [radius * (u - 1.0), radius * n[1], radius * n[2]],
                    n,
                    (1.0 - u0) / nu as f64,
                );
            }
        }
        // The tube behind it, where the cap is longer than the radius.
        let tube = (length - radius).max(0.0);
        for a in 0..nu {
            let x = -radius - tube * (a as f64 + 0.5) / nu as f64;
            for b in 0..nphi {
                let phi = std::f64::consts::TAU * (b as f64 + 0.5) / nphi as f64;
                let n = [0.0, phi.cos(), phi.sin()];
                add(
                    [x, radius * n[1], radius * n[2]],
                    n,
                    tube / (radius * nu as f64),
                );
            }
        }
        if weight > 0.0 {
            [along / weight, radial / weight]
        } else {
            [0.0, 0.0]
        }
    })
}

#[cfg(test)]
mod tests;
