//! Gloves as data (SPEC §4.1): a palette of named colours and which colours
//! mark which point. The standard unique and simple gloves are the defaults;
//! any other glove is JSON of the same shape.

use serde::{Deserialize, Serialize};

use crate::model::{
    Finger, GloveSurface, HandGeometry, Joint, MarkerModel, MarkerPlacement, MarkerSizes,
    MarkerWeights,
};
use crate::sequence::{GloveName, GloveSpec, InputError, parse_json};

/// Colours whose chromaticities lie closer than this cannot be told apart
/// reliably: twice the default seed radius of the classifier.
pub const MIN_CHROMA_SEPARATION: f64 = 0.10;
/// A palette colour darker than this (R + G + B) has no reliable chromaticity.
pub const MIN_COLOUR_SUM: u32 = 150;
/// Chromaticity distance from grey within which a colour counts as achromatic.
pub const ACHROMATIC_RADIUS: f64 = 0.06;
/// Farthest the wrist colour may lie from grey: white under a colour cast
/// (a calibrated palette) is tinted.
pub const WRIST_MAX_CHROMA: f64 = 0.12;
/// Width of one band of a ring marker along the bone (SPEC §4.1), metres.
pub const DEFAULT_BAND_WIDTH: f64 = 0.004;

/// Whether markers name their point or only their finger.
#[derive(Copy, Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GloveKind {
    /// Three-ring markers: finger colour between two joint-type bands.
    Unique,
    /// One colour per finger; markers on a finger are indistinguishable.
    Simple,
}

/// A named palette colour, sRGB 0–255.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NamedColour {
    pub name: String,
    pub rgb: [u8; 3],
}

/// Colour names of the five fingers.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FingerColours {
    pub thumb: String,
    pub index: String,
    pub middle: String,
    pub ring: String,
    pub little: String,
}

/// Colour names of the four joint types, palm outward. For the thumb, `mcp`
/// marks its CMC, `pip` its MCP and `dip` its IP.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JointTypeColours {
    pub mcp: String,
    pub pip: String,
    pub dip: String,
    pub tip: String,
}

/// A glove definition (the JSON form, see `gloves/unique.json`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Glove {
    /// A name for messages and files.
    pub name: String,
    pub kind: GloveKind,
    /// Colour of the glove itself; not a marker colour.
    pub glove_rgb: [u8; 3],
    /// The marker colours.
    pub palette: Vec<NamedColour>,
    /// Colour name of the wrist band (achromatic).
    pub wrist: String,
    pub fingers: FingerColours,
    /// Joint-type colours; required for a unique glove, absent for a simple one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub joint_types: Option<JointTypeColours>,
    /// The points that carry a marker.
    pub markers: Vec<Joint>,
    /// Width of one band along the bone, metres.
    #[serde(default = "default_band_width")]
    pub band_width: f64,
    /// The glove's proportions, on which the markers' paint lies.
    #[serde(default)]
    pub surface: GloveSurface,
    /// Outer radius of a palm disc (its joint-type annulus included), metres.
    /// Absent: two band widths.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub disc_radius: Option<f64>,
    /// Length of a fingertip's cap in the finger colour, metres. Absent: one
    /// band width on a unique glove, two on a simple one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cap_length: Option<f64>,
    /// Width of the wrist band along the forearm, metres. Absent: two band
    /// widths.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub wrist_band_width: Option<f64>,
    /// A whole ring's detected area over what its paint width and radius
    /// give, as measured (`calibrate-glove --recording`). Absent: 1.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ring_area_scale: Option<f64>,
    /// How much each kind of marker weighs in the fit, as measured
    /// (`calibrate-glove --recording`). Absent: the tracker's configuration.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub marker_weights: Option<MarkerWeights>,
    /// What the marker centroids measure. Absent: the surface for image
    /// frames (the detector's centroids), the joints for marker lists.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub marker_placement: Option<MarkerPlacement>,
}

fn default_band_width() -> f64 {
    DEFAULT_BAND_WIDTH
}

/// Why a glove definition cannot be used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GloveError {
    #[error("glove: {0}")]
    Parse(String),
    #[error("glove palette: colour name {0:?} is used twice")]
    DuplicateName(String),
    #[error("glove palette: {0:?} and {1:?} have the same RGB value")]
    DuplicateColour(String, String),
    #[error(
        "glove palette: {0:?} and {1:?} are too close in chromaticity ({2:.3} < {MIN_CHROMA_SEPARATION})"
    )]
    TooClose(String, String, f64),
    #[error("glove palette: {0:?} is too dark to classify (R+G+B = {1} < {MIN_COLOUR_SUM})")]
    TooDark(String, u32),
    #[error("glove palette: {0:?} must be achromatic (white or grey) to mark the wrist")]
    WristNotAchromatic(String),
    #[error("glove palette: {0:?} is achromatic; only the wrist may be")]
    Achromatic(String),
    #[error("glove: {role} names colour {name:?}, which is not in the palette")]
    UnknownColour { role: String, name: String },
    #[error("glove: colour {0:?} is used for two roles ({1} and {2})")]
    SharedColour(String, String, String),
    #[error("glove: a unique glove needs joint_types")]
    MissingJointTypes,
    #[error("glove: {0} is listed twice in markers")]
    DuplicateMarker(&'static str),
    #[error("glove: markers is empty")]
    NoMarkers,
    #[error("glove: band_width must be between 0.001 and 0.05 m, got {0}")]
    BandWidth(f64),
    #[error("glove: the palette holds {0} colours; at most {MAX_COLOURS} fit the classifier")]
    TooManyColours(usize),
    #[error("glove surface: {0}")]
    Surface(&'static str),
    #[error("glove: {0} must be between 0.001 and 0.05 m, got {1}")]
    MarkerSize(&'static str, f64),
    #[error("glove: ring_area_scale must be between 0.2 and 5, got {0}")]
    RingAreaScale(f64),
    #[error("glove: {0}")]
    MarkerWeights(String),
}

/// Most palette colours a glove may have (the classifier's class codes).
pub const MAX_COLOURS: usize = 16;

/// Chromaticity `(r, g) = (R, G) / (R + G + B)` of an RGB triple.
pub fn chromaticity(rgb: [u8; 3]) -> [f64; 2] {
    let s = (rgb[0] as f64 + rgb[1] as f64 + rgb[2] as f64).max(1.0);
    [rgb[0] as f64 / s, rgb[1] as f64 / s]
}

/// Distance between two chromaticities.
pub fn chroma_distance(a: [f64; 2], b: [f64; 2]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
}

const GREY: [f64; 2] = [1.0 / 3.0, 1.0 / 3.0];

/// What a palette colour marks.
#[derive(Copy, Clone, Debug, PartialEq, Eq)]
pub enum Role {
    Wrist,
    Finger(Finger),
    /// Joint type 0..4 (MCP/CMC, PIP/thumb MCP, DIP/thumb IP, tip).
    JointType(usize),
    /// In the palette but not used by this glove.
    Unused,
}

fn standard_palette() -> Vec<NamedColour> {
    [
        ("white", [245, 245, 245]),
        ("red", [220, 45, 45]),
        ("green", [45, 190, 60]),
        ("blue", [45, 60, 220]),
        ("yellow", [225, 215, 40]),
        ("magenta", [210, 50, 190]),
        ("cyan", [40, 200, 215]),
        ("orange", [245, 140, 40]),
        ("lime", [150, 225, 60]),
        ("violet", [120, 50, 210]),
    ]
    .into_iter()
    .map(|(name, rgb)| NamedColour {
        name: name.into(),
        rgb,
    })
    .collect()
}

fn standard_fingers() -> FingerColours {
    FingerColours {
        thumb: "red".into(),
        index: "green".into(),
        middle: "blue".into(),
        ring: "yellow".into(),
        little: "magenta".into(),
    }
}

impl Glove {
    /// The thesis's unique glove with the standard palette and layout: a
    /// three-ring marker on every one of the 21 points.
    pub fn unique() -> Glove {
        Glove {
            name: "unique".into(),
            kind: GloveKind::Unique,
            glove_rgb: [20, 20, 20],
            palette: standard_palette(),
            wrist: "white".into(),
            fingers: standard_fingers(),
            joint_types: Some(JointTypeColours {
                mcp: "cyan".into(),
                pip: "orange".into(),
                dip: "lime".into(),
                tip: "violet".into(),
            }),
            markers: Joint::ALL.to_vec(),
            band_width: DEFAULT_BAND_WIDTH,
            surface: GloveSurface::default(),
            disc_radius: None,
            cap_length: None,
            wrist_band_width: None,
            ring_area_scale: None,
            marker_weights: None,
            marker_placement: None,
        }
    }

    /// The thesis's simple glove: finger colours only, three markers per
    /// finger (MCP, PIP, tip; thumb CMC, MCP, tip) plus the wrist.
    pub fn simple() -> Glove {
        let mut palette = standard_palette();
        palette.truncate(6);
        let mut markers = vec![Joint::Wrist];
        for f in Finger::ALL {
            let j = f.joints();
            markers.extend([j[0], j[1], j[3]]);
        }
        Glove {
            name: "simple".into(),
            kind: GloveKind::Simple,
            glove_rgb: [20, 20, 20],
            palette,
            wrist: "white".into(),
            fingers: standard_fingers(),
            joint_types: None,
            markers,
            band_width: DEFAULT_BAND_WIDTH,
            surface: GloveSurface::default(),
            disc_radius: None,
            cap_length: None,
            wrist_band_width: None,
            ring_area_scale: None,
            marker_weights: None,
            marker_placement: None,
        }
    }

    /// Parses and validates a glove definition.
    pub fn from_json(text: &str) -> Result<Glove, GloveError> {
        let glove: Glove = parse_json(text).map_err(|e| GloveError::Parse(e.to_string()))?;
        glove.validate()?;
        Ok(glove)
    }

    /// The glove a sequence names or defines inline.
    pub fn from_spec(spec: &GloveSpec) -> Result<Glove, InputError> {
        match spec {
            GloveSpec::Named(GloveName::Unique) => Ok(Glove::unique()),
            GloveSpec::Named(GloveName::Simple) => Ok(Glove::simple()),
            GloveSpec::Inline(value) => {
                let glove: Glove = serde_path_to_error::deserialize(crate::json::MapOnly(value))
                    .map_err(|e| {
                        let field = match e.path().to_string().as_str() {
                            "." => "glove".to_string(),
                            path => format!("glove.{path}"),
                        };
                        InputError::new(None, field, e.into_inner().to_string())
                    })?;
                glove
                    .validate()
                    .map_err(|e| InputError::new(None, "glove", e.to_string()))?;
                Ok(glove)
            }
        }
    }

    /// Index of a named colour in the palette.
    pub fn colour_index(&self, name: &str) -> Option<usize> {
        self.palette.iter().position(|c| c.name == name)
    }

    /// Colour name of a finger.
    pub fn finger_colour(&self, finger: Finger) -> &str {
        let f = &self.fingers;
        [&f.thumb, &f.index, &f.middle, &f.ring, &f.little][finger.index()]
    }

    fn joint_type_names(&self) -> Option<[&str; 4]> {
        self.joint_types
            .as_ref()
            .map(|j| [j.mcp.as_str(), &j.pip, &j.dip, &j.tip])
    }

    /// The role of each palette colour, in palette order.
    pub fn roles(&self) -> Vec<Role> {
        let mut roles = vec![Role::Unused; self.palette.len()];
        let mut set = |name: &str, role: Role| {
            if let Some(i) = self.colour_index(name) {
                roles[i] = role;
            }
        };
        set(&self.wrist, Role::Wrist);
        for f in Finger::ALL {
            set(self.finger_colour(f), Role::Finger(f));
        }
        if self.kind == GloveKind::Unique
            && let Some(names) = self.joint_type_names()
        {
            for (k, n) in names.into_iter().enumerate() {
                set(n, Role::JointType(k));
            }
        }
        roles
    }

    /// Palette index of the colour a role is drawn in.
    pub fn colour_of(&self, role: Role) -> Option<usize> {
        let name = match role {
            Role::Wrist => self.wrist.as_str(),
            Role::Finger(f) => self.finger_colour(f),
            Role::JointType(k) => self.joint_type_names()?.get(k).copied()?,
            Role::Unused => return None,
        };
        self.colour_index(name)
    }

    /// Length of a fingertip's cap in the centre colour: a unique glove's
    /// cap is one band wide with a joint-type band behind it, a simple
    /// glove's runs over both.
    pub fn cap_length(&self) -> f64 {
        self.cap_length.unwrap_or(match self.kind {
            GloveKind::Unique => self.band_width,
            GloveKind::Simple => 2.0 * self.band_width,
        })
    }

    /// Outer radius of a palm disc, metres.
    pub fn disc_radius(&self) -> f64 {
        self.disc_radius.unwrap_or(2.0 * self.band_width)
    }

    /// Width of the wrist band along the forearm, metres.
    pub fn wrist_band_width(&self) -> f64 {
        self.wrist_band_width.unwrap_or(2.0 * self.band_width)
    }

    /// The sizes of this glove's paint that the marker model measures.
    pub fn marker_sizes(&self) -> MarkerSizes {
        MarkerSizes {
            wrist_band_width: self.wrist_band_width(),
            ring_paint_width: self.ring_paint_width(),
            cap_length: self.cap_length(),
            ring_area_scale: self.ring_area_scale.unwrap_or(1.0),
        }
    }

    /// Width along the bone of a ring's centre colour: one band on a unique
    /// glove (joint-type bands either side), three on a simple one.
    pub fn ring_paint_width(&self) -> f64 {
        match self.kind {
            GloveKind::Unique => self.band_width,
            GloveKind::Simple => 3.0 * self.band_width,
        }
    }

    /// The points this glove's marker centroids measure on `hand`: its
    /// `marker_placement`, or else the surface when they come from
    /// `images` and the joints when they come as marker lists.
    pub fn marker_model(&self, hand: &HandGeometry, images: bool) -> MarkerModel {
        let default = if images {
            MarkerPlacement::Surface
        } else {
            MarkerPlacement::Joints
        };
        match self.marker_placement.unwrap_or(default) {
            MarkerPlacement::Joints => MarkerModel::on_joints(),
            MarkerPlacement::Surface => {
                MarkerModel::on_surface(hand, &self.surface, &self.marker_sizes())
                    .with_weights(self.marker_weights)
            }
        }
    }

    /// This glove with its surface and paint sizes as measured
    /// ([`crate::track::GloveMeasurement`]).
    pub fn with_measured(
        &self,
        surface: &GloveSurface,
        sizes: &MarkerSizes,
        weights: Option<&MarkerWeights>,
    ) -> Glove {
        Glove {
            surface: surface.clone(),
            cap_length: Some(sizes.cap_length),
            ring_area_scale: Some(sizes.ring_area_scale),
            marker_weights: weights.copied().or(self.marker_weights),
            ..self.clone()
        }
    }

    /// Whether `joint` carries a marker on this glove.
    pub fn has_marker(&self, joint: Joint) -> bool {
        self.markers.contains(&joint)
    }

    /// Checks names, colours and roles; the error says which colour is wrong.
    pub fn validate(&self) -> Result<(), GloveError> {
        if self.palette.len() > MAX_COLOURS {
            return Err(GloveError::TooManyColours(self.palette.len()));
        }
        if !(0.001..=0.05).contains(&self.band_width) {
            return Err(GloveError::BandWidth(self.band_width));
        }
        self.surface.validate().map_err(GloveError::Surface)?;
        let sizes = [
            ("disc_radius", self.disc_radius),
            ("cap_length", self.cap_length),
            ("wrist_band_width", self.wrist_band_width),
        ];
        for (name, size) in sizes {
            if let Some(v) = size.filter(|v| !(0.001..=0.05).contains(v)) {
                return Err(GloveError::MarkerSize(name, v));
            }
        }
        if let Some(v) = self.ring_area_scale.filter(|v| !(0.2..=5.0).contains(v)) {
            return Err(GloveError::RingAreaScale(v));
        }
        if let Some(weights) = &self.marker_weights {
            weights.validate().map_err(GloveError::MarkerWeights)?;
        }
        for (i, a) in self.palette.iter().enumerate() {
            let sum = a.rgb.iter().map(|&c| c as u32).sum::<u32>();
            if sum < MIN_COLOUR_SUM {
                return Err(GloveError::TooDark(a.name.clone(), sum));
            }
            for b in &self.palette[..i] {
                if a.name == b.name {
                    return Err(GloveError::DuplicateName(a.name.clone()));
                }
                if a.rgb == b.rgb {
                    return Err(GloveError::DuplicateColour(b.name.clone(), a.name.clone()));
                }
            }
        }
        // Roles: every name exists, no colour serves two roles.
        let mut used: Vec<(String, String)> = Vec::new();
        let mut claim = |role: String, name: &str| -> Result<(), GloveError> {
            if self.colour_index(name).is_none() {
                return Err(GloveError::UnknownColour {
                    role,
                    name: name.to_string(),
                });
            }
            if let Some((_, other)) = used.iter().find(|(n, _)| n == name) {
                return Err(GloveError::SharedColour(
                    name.to_string(),
                    other.clone(),
                    role,
                ));
            }
            used.push((name.to_string(), role));
            Ok(())
        };
        claim("wrist".into(), &self.wrist)?;
        for f in Finger::ALL {
            claim(format!("fingers.{}", f.name()), self.finger_colour(f))?;
        }
        match (self.kind, self.joint_type_names()) {
            (GloveKind::Unique, None) => return Err(GloveError::MissingJointTypes),
            (GloveKind::Unique, Some(names)) => {
                for (n, role) in names.into_iter().zip(["mcp", "pip", "dip", "tip"]) {
                    claim(format!("joint_types.{role}"), n)?;
                }
            }
            (GloveKind::Simple, _) => {}
        }
        // Colours in use must be separable by chromaticity; only the wrist may be grey.
        let roles = self.roles();
        for (i, a) in self.palette.iter().enumerate() {
            if roles[i] == Role::Unused {
                continue;
            }
            let ca = chromaticity(a.rgb);
            let grey = chroma_distance(ca, GREY);
            match roles[i] == Role::Wrist {
                true if grey >= WRIST_MAX_CHROMA => {
                    return Err(GloveError::WristNotAchromatic(a.name.clone()));
                }
                false if grey < ACHROMATIC_RADIUS => {
                    return Err(GloveError::Achromatic(a.name.clone()));
                }
                _ => {}
            }
            for (j, b) in self.palette[..i].iter().enumerate() {
                if roles[j] == Role::Unused {
                    continue;
                }
                let d = chroma_distance(ca, chromaticity(b.rgb));
                if d < MIN_CHROMA_SEPARATION {
                    return Err(GloveError::TooClose(b.name.clone(), a.name.clone(), d));
                }
            }
            if roles[i] != Role::Wrist && chroma_distance(ca, GREY) < MIN_CHROMA_SEPARATION {
                return Err(GloveError::TooClose(
                    self.wrist.clone(),
                    a.name.clone(),
                    chroma_distance(ca, GREY),
                ));
            }
        }
        if self.markers.is_empty() {
            return Err(GloveError::NoMarkers);
        }
        for (i, m) in self.markers.iter().enumerate() {
            if self.markers[..i].contains(m) {
                return Err(GloveError::DuplicateMarker(m.name()));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_standard_gloves_are_valid_and_round_trip_through_json() {
        for glove in [Glove::unique(), Glove::simple()] {
            glove.validate().unwrap();
            let text = serde_json::to_string(&glove).unwrap();
            assert_eq!(Glove::from_json(&text).unwrap(), glove);
        }
    }

    #[test]
    fn the_standard_palette_keeps_its_chromaticities_well_apart() {
        let p = standard_palette();
        for (i, a) in p.iter().enumerate() {
            for b in &p[..i] {
                let d = chroma_distance(chromaticity(a.rgb), chromaticity(b.rgb));
                assert!(d >= 0.12, "{} vs {}: {d}", a.name, b.name);
            }
        }
    }

    #[test]
    fn the_glove_files_match_the_built_in_gloves() {
        let unique = include_str!("../../../gloves/unique.json");
        let simple = include_str!("../../../gloves/simple.json");
        assert_eq!(Glove::from_json(unique).unwrap(), Glove::unique());
        assert_eq!(Glove::from_json(simple).unwrap(), Glove::simple());
    }

    fn with(edit: impl FnOnce(&mut Glove)) -> Result<(), GloveError> {
        let mut g = Glove::unique();
        edit(&mut g);
        g.validate()
    }

    #[test]
    fn measured_marker_weights_are_kept_and_ones_out_of_range_refused() {
        let weights = MarkerWeights {
            disc: 5.0,
            mostly_hidden_ring: 0.01,
            cap: 2.0,
            wrist_band: 0.04,
        };
        with(|g| g.marker_weights = Some(weights)).unwrap();
        let measured = Glove::unique().with_measured(
            &GloveSurface::default(),
            &Glove::unique().marker_sizes(),
            Some(&weights),
        );
        let text = serde_json::to_string(&measured).unwrap();
        assert_eq!(
            Glove::from_json(&text).unwrap().marker_weights,
            Some(weights)
        );
        let hand = HandGeometry::default();
        assert_eq!(measured.marker_model(&hand, true).weights(), Some(&weights));
        for bad in [0.0, -1.0, f64::NAN, 1e4] {
            let e = with(|g| {
                g.marker_weights = Some(MarkerWeights {
                    wrist_band: bad,
                    ..weights
                })
            })
            .unwrap_err();
            assert!(e.to_string().contains("marker_weights.wrist_band"), "{e}");
        }
    }

    #[test]
    fn bad_gloves_are_rejected_with_the_colour_named() {
        let e = with(|g| g.palette[2].rgb = g.palette[1].rgb).unwrap_err();
        assert!(matches!(e, GloveError::DuplicateColour(..)), "{e}");
        let e = with(|g| g.palette[2].name = "red".into()).unwrap_err();
        assert_eq!(e, GloveError::DuplicateName("red".into()));
        let e = with(|g| g.palette[2].rgb = [215, 50, 50]).unwrap_err();
        assert!(
            matches!(e, GloveError::TooClose(ref a, ref b, _) if a == "red" && b == "green"),
            "{e}"
        );
        let e = with(|g| g.palette[3].rgb = [10, 10, 60]).unwrap_err();
        assert!(
            matches!(e, GloveError::TooDark(ref n, 80) if n == "blue"),
            "{e}"
        );
        let e = with(|g| g.fingers.ring = "teal".into()).unwrap_err();
        assert!(
            e.to_string().contains("fingers.ring") && e.to_string().contains("teal"),
            "{e}"
        );
        let e = with(|g| g.fingers.ring = "red".into()).unwrap_err();
        assert!(matches!(e, GloveError::SharedColour(..)), "{e}");
        let e = with(|g| g.wrist = "cyan".into()).unwrap_err();
        assert!(
            matches!(
                e,
                GloveError::SharedColour(..) | GloveError::WristNotAchromatic(_)
            ),
            "{e}"
        );
        let e = with(|g| g.joint_types = None).unwrap_err();
        assert_eq!(e, GloveError::MissingJointTypes);
        let e = with(|g| g.markers.push(Joint::Wrist)).unwrap_err();
        assert_eq!(e, GloveError::DuplicateMarker("wrist"));
        let e = with(|g| g.palette[0].rgb = [240, 120, 120]).unwrap_err();
        assert!(matches!(e, GloveError::WristNotAchromatic(_)), "{e}");
    }

    #[test]
    fn malformed_glove_json_names_the_field() {
        let text = serde_json::to_string(&Glove::unique())
            .unwrap()
            .replace("[245,245,245]", "[245,245,300]");
        let e = Glove::from_json(&text).unwrap_err().to_string();
        assert!(e.contains("palette[0].rgb"), "{e}");
        let e = Glove::from_json("{\"name\": 3}").unwrap_err().to_string();
        assert!(e.starts_with("glove: name"), "{e}");
    }

    #[test]
    fn an_inline_glove_in_a_sequence_is_validated() {
        let mut value = serde_json::to_value(Glove::simple()).unwrap();
        assert_eq!(
            Glove::from_spec(&GloveSpec::Inline(value.clone())).unwrap(),
            Glove::simple()
        );
        value["palette"][1]["rgb"] = serde_json::json!([45, 190, 60]);
        let e = Glove::from_spec(&GloveSpec::Inline(value)).unwrap_err();
        assert_eq!(e.field, "glove");
        assert_eq!(
            Glove::from_spec(&GloveSpec::Named(GloveName::Simple)).unwrap(),
            Glove::simple()
        );
    }
}
