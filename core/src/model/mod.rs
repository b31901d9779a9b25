//! The hand: joint names, the 26 parameters, per-user geometry, forward
//! kinematics and the analytic Jacobian (SPEC §2, §3, §5.2).

mod geometry;
mod joints;
pub(crate) mod kinematics;
mod markers;
pub mod occlusion;
mod pose;

pub use geometry::{
    BONE_NAMES, DEFAULT_HAND_LENGTH, GeometryError, HandGeometry, NUM_PROPORTIONS, Proportions,
};
pub use joints::{
    ANGLE_NAMES, Finger, Handedness, Joint, NUM_ANGLES, NUM_JOINTS, NUM_PARAMS, angle_index,
};
pub use kinematics::{Kinematics, SPARSE_COLUMNS, forward_kinematics};
pub use markers::{
    GloveFactors, GloveSurface, MarkerKind, MarkerModel, MarkerPlacement, MarkerSizes, MarkerViews,
    MarkerWeights, NUM_GLOVE_FACTORS,
};
pub use occlusion::{visible_among, visible_markers_among, visible_points};
pub use pose::{ANGLES, ORIENTATION, Pose, PoseDelta};
