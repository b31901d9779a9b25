//! glovetrack-core: the pure, synchronous part of glovetrack — hand model,
//! camera, fit, tracking and synthetic data. No async, no I/O, no global state.

// Index loops over the 21 points and 26 parameters read as the maths does.
#![allow(clippy::needless_range_loop)]

pub mod camera;
pub mod model;

pub use camera::Camera;
pub use model::{Finger, HandGeometry, Handedness, Joint, Pose};
pub mod descriptor;
pub mod json;
pub mod layout;
pub mod sequence;

pub use descriptor::{Descriptor, Params, PerAngle, Quality, Status, Velocities};
pub use sequence::{Frame, InputError, Label, Marker, Observation, Sequence, SequenceHead};
pub mod detect;
pub mod eval;
pub mod fit;
pub mod render;
pub mod synth;
pub mod track;

pub use track::{Tracker, TrackerConfig};
