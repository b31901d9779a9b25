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
//! its link, so `axis × (point − pivot)` differentiates it; the part toward
//! the camera turns with the view ray and the bones, and
//! [`MarkerModel::jacobian`] differentiates that too.
//!
//! A finger or the palm across part of a ring moves the centroid of its
//! paint toward the part still seen, and a bent joint buries the inside of
//! its ring and spreads the sides along both bones.
//! [`MarkerModel::see_occluders`] finds, for a pose near the truth (the
//! tracker's prediction), where that leaves the paint's centroid.

use nalgebra::{SMatrix, Vector3};
use serde::{Deserialize, Serialize};

use super::geometry::HandGeometry;
use super::joints::{Finger, Joint, NUM_JOINTS, NUM_PARAMS};
use super::kinematics::{Kinematics, SPARSE_COLUMNS};
use super::occlusion;

/// Share of a band's radius by which the projected-area centroid of its
/// visible half lies toward the camera: ∫cos²φ / ∫cosφ over the facing half.
const BAND_CENTROID_SHARE: f64 = std::f64::consts::FRAC_PI_4;

/// A band seen whole: its centroid toward the camera, not sideways, not
/// along its axis.
const WHOLE_BAND: [f64; 3] = [BAND_CENTROID_SHARE, 0.0, 0.0];

/// Points across a band's facing half at which [`MarkerModel::see_occluders`]
/// asks what hides it.
const BAND_SAMPLES: usize = 9;

/// Samples of a band that must be seen for its view to count. A band mostly
/// hidden keeps its whole-band centroid: which sliver of it shows turns on
/// finer geometry than the occluders' capsules, and a wrong guess moves its
/// point by up to its radius (640×480 renders, seeds 911–918: applied from
/// 1, 5, 7 and 8 of 9 samples seen, 11.6, 10.3, 9.8 and 10.9 mm).
const MIN_BAND_SAMPLES_SEEN: usize = 7;

/// Bend beyond which a ring's paint is found by sampling the surface where
/// its bones meet (radians). Below it the straight band's centroid is the
/// closer one and costs nothing: whole rings bent less on 640×480 renders
/// lay 0.17 px from it against 0.24 px from the sampled one on the unique
/// glove, 0.24 against 0.58 px on the simple glove.
const MIN_BENT_RING: f64 = 0.4;

/// Samples of a bent ring's paint per tube and on the knuckle between them:
/// around the bone, and along it across the paint.
const PAINT_SAMPLES: [usize; 2] = [12, 3];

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
    /// How far a disc's face stands above the back of the palm (a disc sewn
    /// or printed flat: 0).
    pub disc_height: f64,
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
            disc_height: 0.0,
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

    /// This surface and `sizes` with `factors` applied: the first added to
    /// the palm's half thickness (where the discs lie, as a share of hand
    /// length; it cannot go below 0), the second the log of a factor on
    /// every tube's radius, the third the log of a factor on the caps'
    /// length. What one disc height, one scale of the fingers and one of
    /// the caps cannot say of a glove, the tracker leaves as the file has it.
    pub fn with_factors(&self, sizes: &MarkerSizes, factors: &GloveFactors) -> (Self, MarkerSizes) {
        let radius = factors[1].exp();
        let surface = GloveSurface {
            finger_radius: self.finger_radius.map(|r| r * radius),
            thumb_metacarpal_radius: self.thumb_metacarpal_radius * radius,
            palm_half_thickness: (self.palm_half_thickness + factors[0]).max(0.0),
            ..self.clone()
        };
        let sizes = MarkerSizes {
            cap_length: sizes.cap_length * factors[2].exp(),
            ..*sizes
        };
        (surface, sizes)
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
        if !(0.0..=0.1).contains(&self.disc_height) {
            return Err("disc_height must be between 0 and 0.1 of hand length");
        }
        Ok(())
    }
}

/// The sizes of a glove's paint that its markers' centroids depend on, metres.
#[derive(Copy, Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MarkerSizes {
    /// Width of the wrist band along the forearm (it lies wholly behind the wrist).
    pub wrist_band_width: f64,
    /// Width along the bone of a ring's centre colour (what a detector's
    /// area counts of it, see [`MarkerModel::ring_area`]).
    pub ring_paint_width: f64,
    /// Length of a fingertip's cap in the centre colour.
    pub cap_length: f64,
    /// A whole ring's detected area over what its paint width and radius
    /// give ([`MarkerModel::ring_area`]).
    #[serde(default = "unit_scale")]
    pub ring_area_scale: f64,
}

fn unit_scale() -> f64 {
    1.0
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
    /// A band round the bone's bisector at the joint, seen from the camera,
    /// painted on the tubes of the bone before the joint (`radius`, whose
    /// round end makes the knuckle) and after it (`distal_radius`; 0 in
    /// models saved before it was kept: as `radius`).
    Ring {
        radius: f64,
        #[serde(default)]
        distal_radius: f64,
    },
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
    /// Per ring and band, the projected-area centroid of the part the
    /// camera sees, as shares of its radius: toward the camera, sideways
    /// (along `axis × toward`) and along the axis. [`WHOLE_BAND`] unless
    /// [`MarkerModel::see_occluders`] found a finger or the palm across it
    /// or the ring's joint bent.
    #[serde(skip, default = "whole_bands")]
    band_views: [[f64; 3]; NUM_JOINTS],
    /// Per ring and band, how many of its facing half's samples
    /// [`MarkerModel::see_occluders`] found in view (all unless it looked).
    #[serde(skip, default = "all_samples_seen")]
    band_samples_seen: [u8; NUM_JOINTS],
    /// Width along the bone of a ring's paint that a detector's area
    /// counts, metres (0: unknown).
    #[serde(default)]
    ring_paint_width: f64,
    /// The glove surface and paint sizes a surface model was built from.
    #[serde(default)]
    glove: Option<(GloveSurface, MarkerSizes)>,
    /// How much each kind of marker weighs, where the glove says or the
    /// tracker measured it (`None`: the tracker's configuration says).
    #[serde(default)]
    weights: Option<MarkerWeights>,
}

/// What [`MarkerModel::see_occluders`] found of the rings at one pose.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct MarkerViews {
    band_views: [[f64; 3]; NUM_JOINTS],
    band_samples_seen: [u8; NUM_JOINTS],
}

/// What paint a point's marker is: its centroid strays by an amount of its
/// own ([`MarkerWeights`]).
#[derive(Copy, Clone, Debug, PartialEq, Eq, Hash)]
pub enum MarkerKind {
    /// A point measured on its joint (a marker list).
    Joint,
    /// A disc on the back of the palm.
    Disc,
    /// A finger ring seen whole or in good part.
    Ring,
    /// A finger ring the pose shows mostly hidden
    /// ([`MarkerModel::ring_mostly_hidden`]).
    MostlyHiddenRing,
    /// A fingertip cap.
    Cap,
    /// The wrist band.
    WristBand,
}

/// How much a marker of each kind weighs in a fit, relative to a ring seen
/// whole (and to a point on its joint): 1/σ², with σ the kind's centroid
/// noise over a whole ring's. Each weight scales the squared residual
/// inside the robust loss, times the detection's score.
#[derive(Copy, Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MarkerWeights {
    pub disc: f64,
    pub mostly_hidden_ring: f64,
    pub cap: f64,
    pub wrist_band: f64,
}

impl MarkerWeights {
    /// Every kind weighed as a whole ring.
    pub const EVEN: MarkerWeights = MarkerWeights {
        disc: 1.0,
        mostly_hidden_ring: 1.0,
        cap: 1.0,
        wrist_band: 1.0,
    };

    /// Weights this far from a ring's either way are refused: past them a
    /// kind either decides the fit alone or says nothing.
    pub const RANGE: std::ops::RangeInclusive<f64> = 1e-3..=1e3;

    /// The weight of a marker of `kind`.
    pub fn of(&self, kind: MarkerKind) -> f64 {
        match kind {
            MarkerKind::Joint | MarkerKind::Ring => 1.0,
            MarkerKind::Disc => self.disc,
            MarkerKind::MostlyHiddenRing => self.mostly_hidden_ring,
            MarkerKind::Cap => self.cap,
            MarkerKind::WristBand => self.wrist_band,
        }
    }

    /// A mutable reference to the weight of `kind` (`None` for the
    /// reference kinds, whose weight is 1).
    pub fn of_mut(&mut self, kind: MarkerKind) -> Option<&mut f64> {
        match kind {
            MarkerKind::Joint | MarkerKind::Ring => None,
            MarkerKind::Disc => Some(&mut self.disc),
            MarkerKind::MostlyHiddenRing => Some(&mut self.mostly_hidden_ring),
            MarkerKind::Cap => Some(&mut self.cap),
            MarkerKind::WristBand => Some(&mut self.wrist_band),
        }
    }

    /// Checks each weight lies in [`Self::RANGE`].
    pub fn validate(&self) -> Result<(), String> {
        let weights = [
            ("disc", self.disc),
            ("mostly_hidden_ring", self.mostly_hidden_ring),
            ("cap", self.cap),
            ("wrist_band", self.wrist_band),
        ];
        match weights.iter().find(|(_, w)| !Self::RANGE.contains(w)) {
            Some((name, w)) => Err(format!(
                "marker_weights.{name} must lie in {:?}..={:?}, got {w}",
                Self::RANGE.start(),
                Self::RANGE.end()
            )),
            None => Ok(()),
        }
    }
}

/// How many glove dimensions a tracker learns ([`GloveSurface::with_factors`]).
pub const NUM_GLOVE_FACTORS: usize = 3;

/// Factors on a glove's dimensions, in [`GloveSurface::with_factors`] order.
pub type GloveFactors = [f64; NUM_GLOVE_FACTORS];

fn whole_bands() -> [[f64; 3]; NUM_JOINTS] {
    [WHOLE_BAND; NUM_JOINTS]
}

fn all_samples_seen() -> [u8; NUM_JOINTS] {
    [BAND_SAMPLES as u8; NUM_JOINTS]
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
            band_views: whole_bands(),
            band_samples_seen: all_samples_seen(),
            ring_paint_width: 0.0,
            glove: None,
            weights: None,
        }
    }

    /// Markers on the surface of a glove of this shape worn on `hand`, their
    /// paint of these sizes.
    pub fn on_surface(
        hand: &HandGeometry,
        surface: &GloveSurface,
        sizes: &MarkerSizes,
    ) -> MarkerModel {
        let hl = hand.hand_length();
        let top = hand
            .palm
            .iter()
            .map(|q| q.y)
            .fold(f64::NEG_INFINITY, f64::max)
            + (surface.palm_half_thickness + surface.disc_height) * hl;
        let offsets = Joint::ALL.map(|joint| {
            let (Some(finger), Some(segment)) = (joint.finger(), joint.segment()) else {
                return Offset::Wrist {
                    along: -0.5 * sizes.wrist_band_width,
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
                    distal_radius: surface.bone_radius(finger, segment) * hl,
                },
            }
        });
        let caps = Finger::ALL.map(|f| cap_table(surface.bone_radius(f, 2) * hl, sizes.cap_length));
        MarkerModel {
            offsets,
            caps,
            band_views: whole_bands(),
            band_samples_seen: all_samples_seen(),
            ring_paint_width: sizes.ring_paint_width,
            glove: Some((surface.clone(), *sizes)),
            weights: None,
        }
    }

    /// This model with the marker weights `weights` (`None`: the tracker's
    /// configuration's).
    pub fn with_weights(mut self, weights: Option<MarkerWeights>) -> MarkerModel {
        self.weights = weights;
        self
    }

    /// The marker weights this model carries, if any.
    pub fn weights(&self) -> Option<&MarkerWeights> {
        self.weights.as_ref()
    }

    /// What paint point `j`'s marker is, as the last
    /// [`MarkerModel::see_occluders`] (or [`MarkerModel::set_views`]) saw it.
    pub fn kind(&self, j: usize) -> MarkerKind {
        match self.offsets[j] {
            Offset::None => MarkerKind::Joint,
            Offset::Hand { .. } => MarkerKind::Disc,
            Offset::Ring { .. } if self.ring_mostly_hidden(j) => MarkerKind::MostlyHiddenRing,
            Offset::Ring { .. } => MarkerKind::Ring,
            Offset::Cap { .. } => MarkerKind::Cap,
            Offset::Wrist { .. } => MarkerKind::WristBand,
        }
    }

    /// Whether every marker is on its joint.
    pub fn is_on_joints(&self) -> bool {
        self.offsets.iter().all(|o| *o == Offset::None)
    }

    /// Fills `kin.markers` from `kin.points`.
    pub fn place(&self, kin: &mut Kinematics) {
        let frame = *kin.hand_axes();
        let p = kin.points;
        for (j, offset) in self.offsets.iter().enumerate() {
            let x = p[j];
            let to_camera = -x.try_normalize(1e-12).unwrap_or_else(Vector3::z);
            kin.markers[j] = match *offset {
                Offset::None => x,
                Offset::Hand { offset } => x + frame * Vector3::from(offset),
                Offset::Ring { .. } | Offset::Wrist { .. } => {
                    let band = self.band(j, kin).unwrap_or_else(|| unreachable!());
                    let (toward, sideways) = band.directions(&to_camera);
                    let [t, s, a] = self.band_views[j];
                    band.centre + (toward * t + sideways * s + band.axis * a) * band.radius
                }
                Offset::Cap { chain } => {
                    let axis = (x - p[j - 1])
                        .try_normalize(1e-12)
                        .unwrap_or_else(Vector3::x);
                    let ([along, radial], _) = lookup(&self.caps[chain], axis.dot(&to_camera));
                    x + axis * along + across(&axis, &to_camera) * radial
                }
            };
        }
    }

    /// d(marker j)/d(parameters) at the pose [`MarkerModel::place`] last put
    /// in `kin`, in the sparse layout of [`Kinematics::point_jacobian`].
    /// Exact: a ring's or cap's offset toward the camera turns with the view
    /// ray and with the bones on either side of its joint, not only with its
    /// link. Held fixed on the link instead, it cost the image path 1.1 mm
    /// and a fifth more iterations (640×480 renders, seeds 911–918), since
    /// the fit then could not see that a ring's centroid tells the bend at
    /// its joint.
    pub fn jacobian(
        &self,
        kin: &Kinematics,
        j: usize,
    ) -> (SMatrix<f64, 3, SPARSE_COLUMNS>, Option<usize>) {
        self.turning_jacobian(kin, j)
            .unwrap_or_else(|| kin.rigid_jacobian(j, &kin.markers[j]))
    }

    /// [`MarkerModel::jacobian`] over all 26 parameters.
    pub fn dense_jacobian(&self, kin: &Kinematics, j: usize) -> SMatrix<f64, 3, NUM_PARAMS> {
        super::kinematics::densify(self.jacobian(kin, j))
    }

    /// [`MarkerModel::jacobian`] of a ring, band or cap; `None` for an offset
    /// fixed on its link (a disc) and where the geometry degenerates (a bone
    /// along the view ray), for which the rigid Jacobian serves.
    fn turning_jacobian(
        &self,
        kin: &Kinematics,
        j: usize,
    ) -> Option<(SMatrix<f64, 3, SPARSE_COLUMNS>, Option<usize>)> {
        let p = &kin.points;
        let x = p[j];
        let distance = x.norm();
        if distance < 1e-9 {
            return None;
        }
        let (dx, chain) = kin.point_jacobian(j);
        let to_camera = -x / distance;
        let d_to_camera = |k: usize| -> Vector3<f64> {
            let d = dx.column(k).into_owned();
            -(d - to_camera * to_camera.dot(&d)) / distance
        };
        let mut jac = dx;
        match self.offsets[j] {
            Offset::None | Offset::Hand { .. } => return None,
            Offset::Ring { .. } | Offset::Wrist { .. } => {
                let band = self.band(j, kin)?;
                let d_axis = self.band_axis_derivative(j, kin, &dx)?;
                let across = Across::new(&band.axis, &to_camera)?;
                let [t, s, a] = self.band_views[j];
                let along = match self.offsets[j] {
                    Offset::Wrist { along, .. } => along,
                    _ => 0.0,
                } + a * band.radius;
                for k in 0..SPARSE_COLUMNS {
                    let (a, da) = (band.axis, d_axis[k]);
                    let d_toward = across.derivative(&a, &da, &to_camera, &d_to_camera(k));
                    let d_sideways = da.cross(&across.toward) + a.cross(&d_toward);
                    let d = da * along + (d_toward * t + d_sideways * s) * band.radius;
                    let mut column = jac.column_mut(k);
                    column += d;
                }
            }
            Offset::Cap { chain: c } => {
                let (dprev, _) = kin.point_jacobian(j - 1);
                let bone = x - p[j - 1];
                let length = bone.norm();
                if length < 1e-12 {
                    return None;
                }
                let a = bone / length;
                let cos = a.dot(&to_camera);
                let ([along, radial], [d_along, d_radial]) = lookup(&self.caps[c], cos);
                // Seen end on, the cap has no part across the bone (`across` is zero).
                let across = Across::new(&a, &to_camera);
                for k in 0..SPARSE_COLUMNS {
                    let db = dx.column(k) - dprev.column(k);
                    let da = (db - a * a.dot(&db)) / length;
                    let dc = d_to_camera(k);
                    let dcos = da.dot(&to_camera) + a.dot(&dc);
                    let mut d = da * along + a * (d_along * dcos);
                    if let Some(across) = &across {
                        let d_toward = across.derivative(&a, &da, &to_camera, &dc);
                        d += d_toward * radial + across.toward * (d_radial * dcos);
                    }
                    let mut column = jac.column_mut(k);
                    column += d;
                }
            }
        }
        Some((jac, chain))
    }

    /// Per sparse column, the derivative of the axis of point `j`'s ring
    /// (the bisector of its two bones) or band (the hand's x axis); `dx` is
    /// the point's own Jacobian.
    fn band_axis_derivative(
        &self,
        j: usize,
        kin: &Kinematics,
        dx: &SMatrix<f64, 3, SPARSE_COLUMNS>,
    ) -> Option<[Vector3<f64>; SPARSE_COLUMNS]> {
        match self.offsets[j] {
            Offset::Ring { .. } => {
                let p = &kin.points;
                let (d_in, d_out) = (p[j] - p[j - 1], p[j + 1] - p[j]);
                let (n_in, n_out) = (d_in.norm(), d_out.norm());
                if n_in < 1e-12 || n_out < 1e-12 {
                    return None;
                }
                let (e_in, e_out) = (d_in / n_in, d_out / n_out);
                let sum = e_in + e_out;
                let n_sum = sum.norm();
                if n_sum < 1e-9 {
                    return None;
                }
                let axis = sum / n_sum;
                let (jp, _) = kin.point_jacobian(j - 1);
                let (jn, _) = kin.point_jacobian(j + 1);
                let perp = |e: &Vector3<f64>, d: Vector3<f64>| d - e * e.dot(&d);
                Some(std::array::from_fn(|k| {
                    let de_in = perp(&e_in, dx.column(k) - jp.column(k)) / n_in;
                    let de_out = perp(&e_out, jn.column(k) - dx.column(k)) / n_out;
                    perp(&axis, de_in + de_out) / n_sum
                }))
            }
            Offset::Wrist { .. } => {
                // The hand's axes turn with the global rotation only (columns 3–5).
                let x_axis = kin.hand_axes().column(0).into_owned();
                Some(std::array::from_fn(|k| match k {
                    3..=5 => Vector3::ith(k - 3, 1.0).cross(&x_axis),
                    _ => Vector3::zeros(),
                }))
            }
            _ => None,
        }
    }

    /// Finds which part of each ring and band the camera sees, for the hand
    /// posed in `kin`: a finger or the palm across part of a ring moves the
    /// centroid of its paint toward the rest. On 640×480 renders (seeds
    /// 911–914) the rings this finds partly hidden lay 2.4 px from their
    /// whole-band centroid on average and 0.9 px from this one. Holds until
    /// called again: the fit then treats which part is hidden as fixed while
    /// the pose moves.
    pub fn see_occluders(&mut self, hand: &HandGeometry, kin: &Kinematics) {
        let occluders = occlusion::Occluders::new(hand, &kin.points);
        let phis: [f64; BAND_SAMPLES] = std::array::from_fn(|k| {
            (k as f64 + 0.5) / BAND_SAMPLES as f64 * std::f64::consts::PI
                - std::f64::consts::FRAC_PI_2
        });
        for j in 0..NUM_JOINTS {
            let Some(band) = self.band(j, kin) else {
                continue;
            };
            let to_camera = -kin.points[j]
                .try_normalize(1e-12)
                .unwrap_or_else(Vector3::z);
            let (toward, sideways) = band.directions(&to_camera);
            // Projected area is cos φ per unit angle on a tube seen from the side.
            let (mut shown, mut area, mut t, mut s) = (0, 0.0, 0.0, 0.0);
            for phi in phis {
                let sample =
                    band.centre + (toward * phi.cos() + sideways * phi.sin()) * band.radius;
                if occluders.sees_paint(j, &sample) {
                    shown += 1;
                    area += phi.cos();
                    t += phi.cos() * phi.cos();
                    s += phi.cos() * phi.sin();
                }
            }
            self.band_samples_seen[j] = shown as u8;
            let bent = (shown >= MIN_BAND_SAMPLES_SEEN)
                .then(|| self.bent_ring_paint(j, kin, &band, &occluders))
                .flatten();
            self.band_views[j] = if let Some(offset) = bent {
                [toward, sideways, band.axis].map(|d| offset.dot(&d) / band.radius)
            } else if (MIN_BAND_SAMPLES_SEEN..BAND_SAMPLES).contains(&shown) {
                [t / area, s / area, 0.0]
            } else {
                WHOLE_BAND
            };
        }
    }

    /// Whether point `j`'s marker is a disc on the back of the palm (the
    /// MCPs and the thumb's CMC), fixed to the rigid palm.
    pub fn is_disc(&self, j: usize) -> bool {
        matches!(self.offsets[j], Offset::Hand { .. })
    }

    /// Whether point `j` has a finger ring that [`MarkerModel::see_occluders`]
    /// found mostly hidden: too little of it in view for its centroid to be
    /// placed, which then lies off the whole ring's by up to its radius.
    pub fn ring_mostly_hidden(&self, j: usize) -> bool {
        matches!(self.offsets[j], Offset::Ring { .. })
            && (self.band_samples_seen[j] as usize) < MIN_BAND_SAMPLES_SEEN
    }

    /// Projected area of point `j`'s ring paint over `fx·fy` (so in pixels
    /// once multiplied by them), for a ring seen whole and from the side
    /// (its axis at least `min_sine` across the view ray): `2·r·w·sin θ / z²`.
    /// `None` for other markers, a ring seen end on or mostly hidden, or
    /// an unknown paint width.
    pub fn ring_area(&self, j: usize, kin: &Kinematics, min_sine: f64) -> Option<f64> {
        if self.ring_paint_width <= 0.0
            || self.ring_mostly_hidden(j)
            || !matches!(self.offsets[j], Offset::Ring { .. })
        {
            return None;
        }
        let band = self.band(j, kin)?;
        let z = band.centre.z;
        let ray = band.centre.try_normalize(1e-12)?;
        let sine = band.axis.cross(&ray).norm();
        let scale = self.glove.as_ref().map_or(1.0, |(_, s)| s.ring_area_scale);
        (z > 0.0 && sine >= min_sine)
            .then(|| scale * 2.0 * band.radius * self.ring_paint_width * sine / (z * z))
    }

    /// Forgets what [`MarkerModel::see_occluders`] found: every band whole.
    pub fn see_whole(&mut self) {
        self.band_views = whole_bands();
        self.band_samples_seen = all_samples_seen();
    }

    /// What the last [`MarkerModel::see_occluders`] found.
    pub fn views(&self) -> MarkerViews {
        MarkerViews {
            band_views: self.band_views,
            band_samples_seen: self.band_samples_seen,
        }
    }

    /// Sees the rings as `views` found them (at another pose).
    pub fn set_views(&mut self, views: &MarkerViews) {
        self.band_views = views.band_views;
        self.band_samples_seen = views.band_samples_seen;
    }

    /// The glove surface and paint sizes this model was built from (none
    /// for markers on the joints).
    pub fn glove(&self) -> Option<&(GloveSurface, MarkerSizes)> {
        self.glove.as_ref()
    }

    /// Where the paint of point `j`'s ring that the camera sees lies from
    /// its joint, for a joint bent more than [`MIN_BENT_RING`]; `None` for a
    /// straighter one, other markers or an unknown paint width. Samples the
    /// surface the renderer paints: a slab of the paint's width across the
    /// bisector, on the two bones' tubes and the knuckle between them, each
    /// sample weighed by its projected area and dropped where the tubes
    /// bury or hide it or `occluders` do. On 640×480 renders the straight
    /// band missed the paint of whole rings bent past 1.2 rad by 2.9 px on
    /// the simple glove (three bands wide) and 1.1 px on the unique one;
    /// this misses by 1.0 and 0.8 px.
    fn bent_ring_paint(
        &self,
        j: usize,
        kin: &Kinematics,
        band: &Band,
        occluders: &occlusion::Occluders,
    ) -> Option<Vector3<f64>> {
        let Offset::Ring {
            radius,
            distal_radius,
        } = self.offsets[j]
        else {
            return None;
        };
        let p = &kin.points;
        let c = p[j];
        let before = (c - p[j - 1]).try_normalize(1e-12)?;
        let after = (p[j + 1] - c).try_normalize(1e-12)?;
        let cos_half = before.dot(&band.axis);
        if self.ring_paint_width <= 0.0 || cos_half > (0.5 * MIN_BENT_RING).cos() {
            return None;
        }
        let cos_half = cos_half.max(0.3);
        let dir = band.axis;
        let half = 0.5 * self.ring_paint_width;
        let radii = [
            radius,
            if distal_radius > 0.0 {
                distal_radius
            } else {
                radius
            },
        ];
        // Inside a bone's tube (the one before the joint ends in a ball at it).
        let inside_before = |q: &Vector3<f64>| {
            let d = q - c;
            let s = -d.dot(&before);
            (d + before * s.max(0.0)).norm() < radii[0] * (1.0 - 1e-6)
        };
        let inside_after = |q: &Vector3<f64>| {
            let d = q - c;
            let s = d.dot(&after);
            s > 0.0 && (d - after * s).norm() < radii[1] * (1.0 - 1e-6)
        };
        let (mut sum, mut weight) = (Vector3::zeros(), 0.0);
        let mut add = |q: Vector3<f64>, normal: Vector3<f64>, area: f64, r: f64| {
            let facing = -normal.dot(&q) / q.norm();
            if facing <= 0.0 {
                return;
            }
            // The sight line leaves the surface: the two tubes may still cross it.
            let lifted = q + normal * (0.05 * r);
            let sight = |a: Vector3<f64>, b: Vector3<f64>| {
                occlusion::segment_distance_squared(lifted, Vector3::zeros(), a, b)
            };
            if sight(p[j - 1], c) < radii[0] * radii[0]
                || sight(c, p[j + 1]) < radii[1] * radii[1]
                || !occluders.sees_paint(j, &q)
            {
                return;
            }
            sum += q * (area * facing);
            weight += area * facing;
        };
        let [around, along] = PAINT_SAMPLES;
        let step = std::f64::consts::TAU / around as f64;
        // The tubes: for each angle round the bone, the stretch of it inside the slab.
        for (bone, sign, r, length) in [
            (before, -1.0, radii[0], (c - p[j - 1]).norm()),
            (after, 1.0, radii[1], (p[j + 1] - c).norm()),
        ] {
            let n1 = perpendicular(&bone, &dir);
            let n2 = bone.cross(&n1);
            for a in 0..around {
                let angle = (a as f64 + 0.5) * step;
                let m = n1 * angle.cos() + n2 * angle.sin();
                // Slab coordinate sign·s·cos_half + r·(m·dir) within ±half.
                let lean = r * m.dot(&dir);
                let (from, to) = (
                    (-half - sign * lean) / cos_half,
                    (half - sign * lean) / cos_half,
                );
                let (from, to) = (from.max(0.0), to.min(length));
                if to <= from {
                    continue;
                }
                let ds = (to - from) / along as f64;
                for k in 0..along {
                    let q = c + bone * (sign * (from + (k as f64 + 0.5) * ds)) + m * r;
                    let buried = if sign < 0.0 {
                        inside_after(&q)
                    } else {
                        inside_before(&q)
                    };
                    if !buried {
                        add(q, m, r * step * ds, r);
                    }
                }
            }
        }
        // The knuckle: the ball ending the bone before the joint, between the tubes.
        let r = radii[0];
        let z_max = (half / r).min(1.0);
        let n1 = perpendicular(&dir, &-c);
        let n2 = dir.cross(&n1);
        let dz = 2.0 * z_max / along as f64;
        for k in 0..along {
            let z = -z_max + (k as f64 + 0.5) * dz;
            let round = (1.0 - z * z).sqrt();
            for a in 0..around {
                let angle = (a as f64 + 0.5) * step;
                let u = dir * z + (n1 * angle.cos() + n2 * angle.sin()) * round;
                let q = c + u * r;
                if u.dot(&before) >= 0.0 && !inside_after(&q) {
                    add(q, u, r * r * step * dz, r);
                }
            }
        }
        (weight > 0.0).then(|| sum / weight - c)
    }

    /// Point `j`'s ring or band as posed in `kin`; `None` for other markers.
    fn band(&self, j: usize, kin: &Kinematics) -> Option<Band> {
        let p = &kin.points;
        match self.offsets[j] {
            Offset::Ring { radius, .. } => {
                let out = (p[j + 1] - p[j]).try_normalize(1e-12);
                let into = (p[j] - p[j - 1]).try_normalize(1e-12);
                let axis = match (into, out) {
                    (Some(a), Some(b)) => (a + b).try_normalize(1e-9).unwrap_or(b),
                    (a, b) => b.or(a).unwrap_or_else(Vector3::x),
                };
                Some(Band {
                    centre: p[j],
                    axis,
                    radius,
                })
            }
            Offset::Wrist { along, radius } => {
                let axis = kin.hand_axes().column(0).into_owned();
                Some(Band {
                    centre: p[j] + axis * along,
                    axis,
                    radius,
                })
            }
            _ => None,
        }
    }
}

/// A ring round a bone or the band round the forearm.
struct Band {
    centre: Vector3<f64>,
    axis: Vector3<f64>,
    radius: f64,
}

impl Band {
    /// Unit vectors across the band toward the camera and sideways.
    fn directions(&self, to_camera: &Vector3<f64>) -> (Vector3<f64>, Vector3<f64>) {
        let toward = across(&self.axis, to_camera);
        (toward, self.axis.cross(&toward))
    }
}

/// [`across`] with what its derivative needs: the unit vector toward the
/// camera perpendicular to an axis, and the length it was normalised from.
struct Across {
    toward: Vector3<f64>,
    norm: f64,
}

impl Across {
    /// `None` where the axis points along the view ray.
    fn new(axis: &Vector3<f64>, to_camera: &Vector3<f64>) -> Option<Across> {
        let w = to_camera - axis * axis.dot(to_camera);
        let norm = w.norm();
        (norm > 1e-6).then(|| Across {
            toward: w / norm,
            norm,
        })
    }

    /// The change of `toward` when the axis `a` changes by `da` and the view
    /// ray `c` by `dc`.
    fn derivative(
        &self,
        a: &Vector3<f64>,
        da: &Vector3<f64>,
        c: &Vector3<f64>,
        dc: &Vector3<f64>,
    ) -> Vector3<f64> {
        let dw = dc - da * a.dot(c) - a * (da.dot(c) + a.dot(dc));
        (dw - self.toward * self.toward.dot(&dw)) / self.norm
    }
}

/// Unit vector toward `to_camera` perpendicular to `axis` (zero when they are parallel).
fn across(axis: &Vector3<f64>, to_camera: &Vector3<f64>) -> Vector3<f64> {
    Across::new(axis, to_camera).map_or_else(Vector3::zeros, |a| a.toward)
}

/// A unit vector perpendicular to `axis`: toward `hint` where it can be.
fn perpendicular(axis: &Vector3<f64>, hint: &Vector3<f64>) -> Vector3<f64> {
    Across::new(axis, &hint.normalize())
        .map(|a| a.toward)
        .or_else(|| Across::new(axis, &Vector3::x()).map(|a| a.toward))
        .unwrap_or_else(Vector3::y)
}

/// Linear interpolation in a table over the cosine `c` in [−1, 1], and its
/// slope there.
fn lookup(table: &CapTable, c: f64) -> ([f64; 2], [f64; 2]) {
    let per_unit = 0.5 * (CAP_TABLE - 1) as f64;
    let s = (c.clamp(-1.0, 1.0) + 1.0) * per_unit;
    let i = (s.floor() as usize).min(CAP_TABLE - 2);
    let f = s - i as f64;
    (
        [0, 1].map(|k| table[i][k] * (1.0 - f) + table[i + 1][k] * f),
        [0, 1].map(|k| (table[i + 1][k] - table[i][k]) * per_unit),
    )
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
