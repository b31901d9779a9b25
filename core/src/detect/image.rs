//! Plain pixel buffers: the core's image types. Decoding files is the shells'
//! job; these only check that a buffer is as long as its size says. Our own
//! two small types rather than the `image` crate keep the core dependency-free.

use serde::{Deserialize, Serialize};

/// Channel layout of a pixel buffer.
#[derive(Copy, Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PixelFormat {
    /// 3 bytes per pixel.
    Rgb8,
    /// 4 bytes per pixel; alpha is ignored.
    Rgba8,
}

impl PixelFormat {
    /// Bytes per pixel.
    pub fn channels(self) -> usize {
        match self {
            PixelFormat::Rgb8 => 3,
            PixelFormat::Rgba8 => 4,
        }
    }
}

/// Why a buffer is not an image.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ImageError {
    #[error("image size {width}x{height} is empty")]
    Empty { width: u32, height: u32 },
    #[error("image buffer holds {actual} bytes, but {width}x{height} {format:?} needs {expected}")]
    Length {
        width: u32,
        height: u32,
        format: PixelFormat,
        expected: usize,
        actual: usize,
    },
}

/// A borrowed row-major image, top row first.
#[derive(Copy, Clone, Debug)]
pub struct ImageView<'a> {
    data: &'a [u8],
    width: u32,
    height: u32,
    format: PixelFormat,
}

impl<'a> ImageView<'a> {
    /// Wraps a buffer after checking its length against the size.
    pub fn new(
        data: &'a [u8],
        width: u32,
        height: u32,
        format: PixelFormat,
    ) -> Result<Self, ImageError> {
        if width == 0 || height == 0 {
            return Err(ImageError::Empty { width, height });
        }
        let expected = (width as usize)
            .checked_mul(height as usize)
            .and_then(|n| n.checked_mul(format.channels()))
            .unwrap_or(usize::MAX);
        if data.len() != expected {
            return Err(ImageError::Length {
                width,
                height,
                format,
                expected,
                actual: data.len(),
            });
        }
        Ok(ImageView {
            data,
            width,
            height,
            format,
        })
    }

    pub fn width(&self) -> u32 {
        self.width
    }

    pub fn height(&self) -> u32 {
        self.height
    }

    pub fn format(&self) -> PixelFormat {
        self.format
    }

    /// The raw bytes.
    pub fn data(&self) -> &'a [u8] {
        self.data
    }

    /// One row's bytes.
    pub fn row(&self, y: usize) -> &'a [u8] {
        let stride = self.width as usize * self.format.channels();
        &self.data[y * stride..(y + 1) * stride]
    }

    /// The RGB value at (x, y).
    pub fn rgb(&self, x: usize, y: usize) -> [u8; 3] {
        let c = self.format.channels();
        let i = (y * self.width as usize + x) * c;
        [self.data[i], self.data[i + 1], self.data[i + 2]]
    }
}

/// An owned RGB image, row-major, top row first.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct RgbImage {
    pub width: u32,
    pub height: u32,
    /// `3 · width · height` bytes.
    pub data: Vec<u8>,
}

impl RgbImage {
    /// A black image. Panics only if the size overflows memory.
    pub fn new(width: u32, height: u32) -> RgbImage {
        RgbImage {
            width,
            height,
            data: vec![0; 3 * width as usize * height as usize],
        }
    }

    /// A view for the detector.
    pub fn view(&self) -> ImageView<'_> {
        ImageView {
            data: &self.data,
            width: self.width,
            height: self.height,
            format: PixelFormat::Rgb8,
        }
    }

    /// Sets the pixel at (x, y) when it lies inside the image.
    pub fn put(&mut self, x: i64, y: i64, rgb: [u8; 3]) {
        if x >= 0 && y >= 0 && (x as u32) < self.width && (y as u32) < self.height {
            let i = 3 * (y as usize * self.width as usize + x as usize);
            self.data[i..i + 3].copy_from_slice(&rgb);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_buffer_of_the_wrong_length_is_refused() {
        let data = vec![0u8; 4 * 10 * 10 - 1];
        let e = ImageView::new(&data, 10, 10, PixelFormat::Rgba8).unwrap_err();
        assert!(e.to_string().contains("needs 400"), "{e}");
        assert!(matches!(
            ImageView::new(&[], 0, 10, PixelFormat::Rgb8),
            Err(ImageError::Empty { .. })
        ));
        let huge = ImageView::new(&data, u32::MAX, u32::MAX, PixelFormat::Rgba8);
        assert!(matches!(huge, Err(ImageError::Length { .. })));
        let ok = vec![7u8; 3 * 4 * 2];
        let v = ImageView::new(&ok, 4, 2, PixelFormat::Rgb8).unwrap();
        assert_eq!(v.rgb(3, 1), [7, 7, 7]);
        assert_eq!(v.row(1).len(), 12);
    }
}
