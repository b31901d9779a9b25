//! Reading and writing files: sequences, configuration and descriptors
//! (INTERFACES §1–2).

pub mod image;

use std::path::{Path, PathBuf};

use glovetrack_core::detect::{Detector, DetectorConfig, Glove};
use glovetrack_core::model::MarkerModel;
use glovetrack_core::{
    Frame, HandGeometry, InputError, Observation, Sequence, Tracker, TrackerConfig,
};

/// Why an input file could not be used.
#[derive(Debug, thiserror::Error)]
pub enum ReadError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: {source}")]
    Input { path: PathBuf, source: InputError },
}

fn read_text(path: &Path) -> Result<String, ReadError> {
    std::fs::read_to_string(path).map_err(|source| ReadError::Io {
        path: path.to_path_buf(),
        source,
    })
}

/// Reads, parses and validates a sequence file.
pub fn read_sequence(path: &Path) -> Result<(Sequence, HandGeometry), ReadError> {
    Sequence::from_json(&read_text(path)?).map_err(|source| ReadError::Input {
        path: path.to_path_buf(),
        source,
    })
}

/// Reads a tracker configuration (any subset of its fields); the default without a file.
pub fn read_tracker_config(path: Option<&Path>) -> Result<TrackerConfig, ReadError> {
    match path {
        None => Ok(TrackerConfig::default()),
        Some(p) => glovetrack_core::sequence::parse_json(&read_text(p)?).map_err(|source| {
            ReadError::Input {
                path: p.to_path_buf(),
                source,
            }
        }),
    }
}

/// Where a sequence's frames get their observations: markers directly,
/// images through the detector (one per sequence, so its buffers are reused).
pub struct FrameSources {
    path: PathBuf,
    glove: Glove,
    /// Whether any frame is an image.
    images: bool,
    detector: std::cell::RefCell<Detector>,
    camera_size: (u32, u32),
}

/// Prepares a sequence's frames for tracking: the glove it names or defines.
pub fn frame_sources(seq: &Sequence, path: &Path) -> Result<FrameSources, ReadError> {
    let input = |source| ReadError::Input {
        path: path.to_path_buf(),
        source,
    };
    let glove = Glove::from_spec(&seq.glove).map_err(input)?;
    let detector = Detector::new(&glove, DetectorConfig::default())
        .map_err(|e| input(InputError::new(None, "glove", e.to_string())))?;
    Ok(FrameSources {
        path: path.to_path_buf(),
        images: seq.frames.iter().any(|f| f.markers.is_none()),
        glove,
        detector: std::cell::RefCell::new(detector),
        camera_size: (seq.camera.width, seq.camera.height),
    })
}

impl FrameSources {
    /// Where the markers of these frames lie on `hand`: the glove's surface
    /// when they come from images, unless the glove says otherwise.
    pub fn marker_model(&self, hand: &HandGeometry) -> MarkerModel {
        self.glove.marker_model(hand, self.images)
    }

    /// A tracker for these frames: the sequence's camera, the given hand and
    /// tuning, the points its glove marks and where its markers lie.
    pub fn tracker(&self, seq: &Sequence, hand: HandGeometry, config: TrackerConfig) -> Tracker {
        let model = self.marker_model(&hand);
        let mut tracker =
            Tracker::new(seq.camera.clone(), hand, config).with_markers(&self.glove.markers);
        tracker.set_marker_model(model);
        tracker
    }

    /// The observations of frame `index`: its markers, or the candidates the
    /// detector finds in its image (a path relative to the sequence file, or base64).
    pub fn observations(&self, index: usize, frame: &Frame) -> Result<Vec<Observation>, ReadError> {
        if frame.markers.is_some() {
            return Ok(frame.observations());
        }
        let bad = |message: String| ReadError::Input {
            path: self.path.clone(),
            source: InputError::new(Some(index), "image", message),
        };
        let bytes = match (&frame.image, &frame.image_base64) {
            (Some(relative), _) => {
                let file = self.path.parent().unwrap_or(Path::new(".")).join(relative);
                std::fs::read(&file).map_err(|source| ReadError::Io { path: file, source })?
            }
            (None, Some(text)) => {
                use base64::Engine;
                base64::engine::general_purpose::STANDARD
                    .decode(text.trim())
                    .map_err(|e| bad(format!("image_base64 is not base64: {e}")))?
            }
            (None, None) => return Err(bad("a frame needs markers, image or image_base64".into())),
        };
        let image =
            image::decode(&bytes, image::SizeLimit::default()).map_err(|e| bad(e.to_string()))?;
        if (image.width, image.height) != self.camera_size {
            let (w, h) = self.camera_size;
            return Err(bad(format!(
                "image is {}x{}, the camera {w}x{h}",
                image.width, image.height
            )));
        }
        let mut detector = self.detector.borrow_mut();
        Ok(detector
            .detect(&image.view())
            .iter()
            .map(|c| c.observation())
            .collect())
    }
}

/// Writes a sequence as JSON.
pub fn write_sequence(path: &Path, seq: &Sequence) -> Result<(), ReadError> {
    let io = |source| ReadError::Io {
        path: path.to_path_buf(),
        source,
    };
    let file = std::fs::File::create(path).map_err(io)?;
    let mut out = std::io::BufWriter::new(file);
    serde_json::to_writer(&mut out, seq).map_err(|e| io(e.into()))?;
    std::io::Write::flush(&mut out).map_err(io)
}
