//! Names and indices of the 21 hand points, the five fingers and the 20 joint
//! angles (SPEC §2, §3.2). The order is the one used by MediaPipe, OpenPose and
//! FreiHAND, and it is the index of every array in the API.

use serde::{Deserialize, Serialize};

/// Number of hand points.
pub const NUM_JOINTS: usize = 21;
/// Number of joint angles (4 per finger).
pub const NUM_ANGLES: usize = 20;
/// Number of model parameters: 3 position + 3 orientation + 20 angles.
pub const NUM_PARAMS: usize = 26;

/// One of the five kinematic chains. Its points are `1 + 4·index ..= 4 + 4·index`.
#[derive(Copy, Clone, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Finger {
    Thumb,
    Index,
    Middle,
    Ring,
    Little,
}

impl Finger {
    /// All fingers, thumb first.
    pub const ALL: [Finger; 5] = [
        Finger::Thumb,
        Finger::Index,
        Finger::Middle,
        Finger::Ring,
        Finger::Little,
    ];

    /// Position in [`Finger::ALL`].
    pub fn index(self) -> usize {
        self as usize
    }

    /// The contract's name (`thumb`, `index`, ...).
    pub fn name(self) -> &'static str {
        ["thumb", "index", "middle", "ring", "little"][self.index()]
    }

    /// Parses a contract name.
    pub fn from_name(name: &str) -> Option<Finger> {
        Finger::ALL.into_iter().find(|f| f.name() == name)
    }

    /// The four points of this finger, from the palm outward.
    pub fn joints(self) -> [Joint; 4] {
        let base = 1 + 4 * self.index();
        [0, 1, 2, 3].map(|k| Joint::ALL[base + k])
    }
}

macro_rules! joints {
    ($($variant:ident = $name:literal),* $(,)?) => {
        /// One of the 21 hand points.
        #[derive(Copy, Clone, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
        #[serde(rename_all = "snake_case")]
        pub enum Joint { $($variant),* }

        impl Joint {
            /// All points in API order.
            pub const ALL: [Joint; NUM_JOINTS] = [$(Joint::$variant),*];
            const NAMES: [&'static str; NUM_JOINTS] = [$($name),*];
        }
    };
}

joints! {
    Wrist = "wrist",
    ThumbCmc = "thumb_cmc", ThumbMcp = "thumb_mcp", ThumbIp = "thumb_ip", ThumbTip = "thumb_tip",
    IndexMcp = "index_mcp", IndexPip = "index_pip", IndexDip = "index_dip", IndexTip = "index_tip",
    MiddleMcp = "middle_mcp", MiddlePip = "middle_pip", MiddleDip = "middle_dip", MiddleTip = "middle_tip",
    RingMcp = "ring_mcp", RingPip = "ring_pip", RingDip = "ring_dip", RingTip = "ring_tip",
    LittleMcp = "little_mcp", LittlePip = "little_pip", LittleDip = "little_dip", LittleTip = "little_tip",
}

impl Joint {
    /// Index in every 21-point array of the API.
    pub fn index(self) -> usize {
        self as usize
    }

    /// The contract's name (`wrist`, `index_tip`, ...).
    pub fn name(self) -> &'static str {
        Self::NAMES[self.index()]
    }

    /// Parses a contract name.
    pub fn from_name(name: &str) -> Option<Joint> {
        Self::NAMES
            .iter()
            .position(|n| *n == name)
            .map(|i| Joint::ALL[i])
    }

    /// The finger this point belongs to (`None` for the wrist).
    pub fn finger(self) -> Option<Finger> {
        match self.index() {
            0 => None,
            i => Some(Finger::ALL[(i - 1) / 4]),
        }
    }

    /// Position along its finger: 0 at the palm (CMC/MCP) to 3 at the tip; `None` for the wrist.
    pub fn segment(self) -> Option<usize> {
        self.finger().map(|_| (self.index() - 1) % 4)
    }

    /// Whether the point is fixed to the rigid palm (wrist, thumb CMC, the four MCPs).
    pub fn is_palm(self) -> bool {
        matches!(self.segment(), None | Some(0))
    }
}

/// The names of the 20 angles, `{finger}_{joint}_{flexion|abduction}`, in parameter order.
pub const ANGLE_NAMES: [&str; NUM_ANGLES] = [
    "thumb_cmc_abduction",
    "thumb_cmc_flexion",
    "thumb_mcp_flexion",
    "thumb_ip_flexion",
    "index_mcp_abduction",
    "index_mcp_flexion",
    "index_pip_flexion",
    "index_dip_flexion",
    "middle_mcp_abduction",
    "middle_mcp_flexion",
    "middle_pip_flexion",
    "middle_dip_flexion",
    "ring_mcp_abduction",
    "ring_mcp_flexion",
    "ring_pip_flexion",
    "ring_dip_flexion",
    "little_mcp_abduction",
    "little_mcp_flexion",
    "little_pip_flexion",
    "little_dip_flexion",
];

/// Index of a named angle in the 20-angle array.
pub fn angle_index(name: &str) -> Option<usize> {
    ANGLE_NAMES.iter().position(|n| *n == name)
}

/// Left or right hand.
#[derive(Copy, Clone, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Handedness {
    #[default]
    Right,
    Left,
}

impl Handedness {
    /// The contract's name.
    pub fn name(self) -> &'static str {
        match self {
            Handedness::Right => "right",
            Handedness::Left => "left",
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn joint_names_round_trip_and_follow_the_finger_layout() {
        for (i, j) in Joint::ALL.into_iter().enumerate() {
            assert_eq!(j.index(), i);
            assert_eq!(Joint::from_name(j.name()), Some(j));
        }
        assert_eq!(Joint::from_name("elbow"), None);
        assert_eq!(Finger::Ring.joints()[3], Joint::RingTip);
        assert_eq!(Joint::ThumbCmc.segment(), Some(0));
        assert!(Joint::LittleMcp.is_palm() && !Joint::LittlePip.is_palm());
        for f in Finger::ALL {
            for (k, j) in f.joints().into_iter().enumerate() {
                assert_eq!(j.finger(), Some(f));
                assert_eq!(j.segment(), Some(k));
                let prefix = f.name();
                assert!(j.name().starts_with(prefix));
                assert!(ANGLE_NAMES[4 * f.index() + k].starts_with(prefix));
            }
        }
    }
}
