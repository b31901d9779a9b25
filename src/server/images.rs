//! Image frames: media types, the raw RGBA header, the size checks made
//! before any decoding, and the one hook where marker detection plugs in.
//!
//! Raw RGBA (`application/octet-stream` over REST, or any binary WebSocket
//! message starting with the magic) has a 24-byte little-endian header:
//! `b"GTRGBA01"`, width `u32`, height `u32`, timestamp `t` `f64` (seconds),
//! followed by `width × height × 4` bytes of 8-bit RGBA, rows top to bottom.

use std::io::Cursor;

use axum::body::Bytes;

use glovetrack_core::detect::{Detector, DetectorConfig, Glove};
use glovetrack_core::sequence::GloveSpec;
use glovetrack_core::{Camera, Observation};

use super::error::ApiError;
use crate::io::image::SizeLimit;

/// Magic of a raw RGBA frame.
pub const RGBA_MAGIC: &[u8; 8] = b"GTRGBA01";
/// Length of the raw RGBA header.
pub const RGBA_HEADER_LEN: usize = 24;

/// An image frame as it arrived.
pub enum ImageFrame<'a> {
    /// PNG or JPEG bytes.
    Encoded(&'a [u8]),
    /// Raw 8-bit RGBA pixels.
    Rgba {
        width: u32,
        height: u32,
        pixels: &'a [u8],
    },
}

/// Splits a raw RGBA message into its timestamp and image.
pub fn parse_rgba(bytes: &[u8]) -> Result<(f64, ImageFrame<'_>), ApiError> {
    let (t, width, height) = rgba_header(bytes)?;
    Ok((
        t,
        ImageFrame::Rgba {
            width,
            height,
            pixels: &bytes[RGBA_HEADER_LEN..],
        },
    ))
}

/// The timestamp, width and height of a raw RGBA message, checked against
/// the length of its pixels.
fn rgba_header(bytes: &[u8]) -> Result<(f64, u32, u32), ApiError> {
    let header = bytes
        .get(..RGBA_HEADER_LEN)
        .filter(|h| h.starts_with(RGBA_MAGIC))
        .ok_or_else(|| {
            ApiError::Malformed(format!(
                "a raw RGBA frame starts with a {RGBA_HEADER_LEN}-byte header beginning GTRGBA01"
            ))
        })?;
    let u32_at =
        |i: usize| u32::from_le_bytes([header[i], header[i + 1], header[i + 2], header[i + 3]]);
    let (width, height) = (u32_at(8), u32_at(12));
    let mut t = [0u8; 8];
    t.copy_from_slice(&header[16..24]);
    let t = f64::from_le_bytes(t);
    let pixels = &bytes[RGBA_HEADER_LEN..];
    // u128: a hostile header may claim u32::MAX × u32::MAX pixels.
    let expected = width as u128 * height as u128 * 4;
    if pixels.len() as u128 != expected {
        return Err(ApiError::Malformed(format!(
            "a {width}x{height} RGBA frame has {expected} bytes of pixels, this one {}",
            pixels.len()
        )));
    }
    Ok((t, width, height))
}

/// An image frame owned for its trip to a fitting worker: slices of the
/// message it came in, not copies.
pub enum OwnedImage {
    Encoded(Bytes),
    Rgba {
        width: u32,
        height: u32,
        pixels: Bytes,
    },
}

impl OwnedImage {
    pub fn view(&self) -> ImageFrame<'_> {
        match self {
            OwnedImage::Encoded(bytes) => ImageFrame::Encoded(bytes),
            OwnedImage::Rgba {
                width,
                height,
                pixels,
            } => ImageFrame::Rgba {
                width: *width,
                height: *height,
                pixels,
            },
        }
    }

    /// A binary message: raw RGBA with its own timestamp, or PNG/JPEG
    /// (which carries none: `None`).
    pub fn from_message(bytes: Bytes) -> Result<(Option<f64>, OwnedImage), ApiError> {
        if !is_rgba(&bytes) {
            return Ok((None, OwnedImage::Encoded(bytes)));
        }
        let (t, image) = OwnedImage::rgba(bytes)?;
        Ok((Some(t), image))
    }

    /// A raw RGBA message (an error when it is not one): its timestamp and pixels.
    pub fn rgba(bytes: Bytes) -> Result<(f64, OwnedImage), ApiError> {
        let (t, width, height) = rgba_header(&bytes)?;
        let pixels = bytes.slice(RGBA_HEADER_LEN..);
        Ok((
            t,
            OwnedImage::Rgba {
                width,
                height,
                pixels,
            },
        ))
    }
}

/// Whether bytes look like a raw RGBA frame rather than PNG or JPEG.
pub fn is_rgba(bytes: &[u8]) -> bool {
    bytes.starts_with(RGBA_MAGIC)
}

/// Reads an image's size without decoding it, so a header that claims
/// 100000×100000 pixels costs nothing.
fn dimensions(image: &ImageFrame<'_>) -> Result<(u32, u32), ApiError> {
    match image {
        ImageFrame::Rgba { width, height, .. } => Ok((*width, *height)),
        ImageFrame::Encoded(bytes) => image::ImageReader::new(Cursor::new(bytes))
            .with_guessed_format()
            .ok()
            .filter(|r| {
                matches!(
                    r.format(),
                    Some(image::ImageFormat::Png | image::ImageFormat::Jpeg)
                )
            })
            .ok_or_else(|| {
                ApiError::UnsupportedMedia("an image frame must be PNG, JPEG or raw RGBA".into())
            })?
            .into_dimensions()
            .map_err(|e| ApiError::Malformed(format!("unreadable image: {e}"))),
    }
}

/// Marker candidates in an image frame: the detection step (SPEC §4),
/// after the size checks that make a hostile header cost nothing.
pub fn detect_markers(
    camera: &Camera,
    detector: &mut Detector,
    image: &ImageFrame<'_>,
    max_pixels: u64,
) -> Result<Vec<Observation>, ApiError> {
    check_size(camera, image, max_pixels)?;
    decode_and_detect(detector, image)
}

/// Checks the size an image claims against the pixel limit and the camera,
/// reading only its header: cheap enough for the request's own task.
pub fn check_size(
    camera: &Camera,
    image: &ImageFrame<'_>,
    max_pixels: u64,
) -> Result<(), ApiError> {
    let (width, height) = dimensions(image)?;
    if width as u64 * height as u64 > max_pixels {
        return Err(ApiError::TooLarge(format!(
            "a {width}x{height} image exceeds the limit of {max_pixels} pixels"
        )));
    }
    if (width, height) != (camera.width, camera.height) {
        return Err(ApiError::Invalid(format!(
            "the image is {width}x{height} but the camera is {}x{}",
            camera.width, camera.height
        )));
    }
    Ok(())
}

/// Decodes an image already checked by [`check_size`] and finds its markers:
/// the CPU-heavy part, for a fitting worker.
pub fn decode_and_detect(
    detector: &mut Detector,
    image: &ImageFrame<'_>,
) -> Result<Vec<Observation>, ApiError> {
    let (width, height) = dimensions(image)?;
    let limit = SizeLimit {
        max_width: width,
        max_height: height,
    };
    let decoded = match image {
        ImageFrame::Encoded(bytes) => crate::io::image::decode(bytes, limit),
        ImageFrame::Rgba {
            width,
            height,
            pixels,
        } => crate::io::image::from_raw_rgba(pixels.to_vec(), *width, *height, limit),
    }
    .map_err(|e| ApiError::Malformed(format!("unreadable image: {e}")))?;
    Ok(detector
        .detect(&decoded.view())
        .iter()
        .map(|c| c.observation())
        .collect())
}

/// A detector for a glove; bad glove definitions are 422.
pub fn detector_for(glove: &GloveSpec) -> Result<Detector, ApiError> {
    let glove = Glove::from_spec(glove).map_err(|e| ApiError::Invalid(e.to_string()))?;
    Detector::new(&glove, DetectorConfig::default())
        .map_err(|e| ApiError::Invalid(format!("glove: {e}")))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rgba(width: u32, height: u32, t: f64, pixels: usize) -> Vec<u8> {
        let mut b = RGBA_MAGIC.to_vec();
        b.extend_from_slice(&width.to_le_bytes());
        b.extend_from_slice(&height.to_le_bytes());
        b.extend_from_slice(&t.to_le_bytes());
        b.resize(RGBA_HEADER_LEN + pixels, 7);
        b
    }

    #[test]
    fn a_raw_rgba_frame_is_read_from_its_header_and_checked_against_its_size() {
        let bytes = rgba(4, 2, 0.25, 32);
        let (t, image) = parse_rgba(&bytes).unwrap();
        assert_eq!(t, 0.25);
        assert!(
            matches!(image, ImageFrame::Rgba { width: 4, height: 2, pixels } if pixels.len() == 32)
        );
        assert!(matches!(
            parse_rgba(&rgba(4, 2, 0.0, 31)),
            Err(ApiError::Malformed(_))
        ));
        assert!(matches!(
            parse_rgba(&bytes[..10]),
            Err(ApiError::Malformed(_))
        ));
        // A header claiming 2^32 × 2^32 pixels is refused without allocating.
        assert!(matches!(
            parse_rgba(&rgba(u32::MAX, u32::MAX, 0.0, 0)),
            Err(ApiError::Malformed(_))
        ));
    }

    #[test]
    fn image_size_is_checked_before_detection_and_a_blank_frame_has_no_markers() {
        let camera = Camera::vga();
        let mut glove = detector_for(&GloveSpec::default()).unwrap();
        let glove = &mut glove;
        let big = rgba(5000, 5000, 0.0, 0);
        let big = ImageFrame::Rgba {
            width: 5000,
            height: 5000,
            pixels: &big[RGBA_HEADER_LEN..],
        };
        assert!(matches!(
            detect_markers(&camera, glove, &big, 1000),
            Err(ApiError::TooLarge(_))
        ));
        let pixels = vec![0u8; 640 * 480 * 4];
        let right = ImageFrame::Rgba {
            width: 640,
            height: 480,
            pixels: &pixels,
        };
        assert!(matches!(
            detect_markers(&camera, glove, &right, 1 << 24),
            Ok(markers) if markers.is_empty()
        ));
        let wrong = ImageFrame::Rgba {
            width: 320,
            height: 240,
            pixels: &pixels[..320 * 240 * 4],
        };
        assert!(matches!(
            detect_markers(&camera, glove, &wrong, 1 << 24),
            Err(ApiError::Invalid(_))
        ));
        assert!(matches!(
            detect_markers(&camera, glove, &ImageFrame::Encoded(b"GIF89a...."), 1 << 24),
            Err(ApiError::UnsupportedMedia(_))
        ));
    }
}
