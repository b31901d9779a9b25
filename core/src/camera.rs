//! Pinhole camera with optional OpenCV-style lens distortion (SPEC §3.1).

use nalgebra::{Matrix2x3, Vector2, Vector3};
use serde::{Deserialize, Serialize};

/// Intrinsics of a pinhole camera. Camera frame: x right, y down, z forward,
/// metres; the top-left pixel's centre is (0, 0).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Camera {
    /// Focal length along u, pixels.
    pub fx: f64,
    /// Focal length along v, pixels.
    pub fy: f64,
    /// Principal point u, pixels.
    pub cx: f64,
    /// Principal point v, pixels.
    pub cy: f64,
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    /// Lens distortion `[k1, k2, p1, p2]` as in OpenCV; absent means none.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub distortion: Option<[f64; 4]>,
}

/// Why a camera is not usable.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CameraError {
    #[error("{0} must be a finite number greater than 0")]
    NotPositive(&'static str),
    #[error("{0} must be a finite number")]
    NotFinite(&'static str),
    #[error("{0} must be at least 1 pixel")]
    ZeroSize(&'static str),
    #[error("{0} must lie between {1} and {2} pixels for this image size")]
    OutOfRange(&'static str, f64, f64),
    #[error("distortion {0}")]
    Distortion(String),
}

/// A focal length may be this share of the image size at least (a field of
/// view of 169°, past what the distortion model describes) and this many
/// times it at most (0.06°).
const FOCAL_RANGE: [f64; 2] = [0.05, 1000.0];

/// Largest tangential coefficient a lens has (real ones are below 0.01).
const MAX_TANGENTIAL: f64 = 0.1;

/// How far lens distortion may scale a radius within the image.
const RADIAL_RANGE: [f64; 2] = [0.25, 4.0];

/// Points closer than this to the camera plane are clamped so projection stays finite.
const MIN_DEPTH: f64 = 1e-4;

impl Camera {
    /// A 640×480 camera with a 525-pixel focal length (the Kinect-class default).
    pub fn vga() -> Camera {
        Camera {
            fx: 525.0,
            fy: 525.0,
            cx: 319.5,
            cy: 239.5,
            width: 640,
            height: 480,
            distortion: None,
        }
    }

    /// A camera of the given size whose horizontal field of view is `hfov_deg`.
    pub fn with_fov(width: u32, height: u32, hfov_deg: f64) -> Camera {
        let f = 0.5 * width as f64 / (0.5 * hfov_deg.to_radians()).tan();
        Camera {
            fx: f,
            fy: f,
            cx: (width as f64 - 1.0) / 2.0,
            cy: (height as f64 - 1.0) / 2.0,
            width,
            height,
            distortion: None,
        }
    }

    /// Checks that every intrinsic is usable and that together they are a
    /// camera a pinhole with this distortion can be: a field of view below
    /// 169°, the principal point near the image, and a lens model that maps
    /// the image one to one.
    pub fn validate(&self) -> Result<(), CameraError> {
        for (name, v) in [("fx", self.fx), ("fy", self.fy)] {
            if !(v.is_finite() && v > 0.0) {
                return Err(CameraError::NotPositive(name));
            }
        }
        for (name, v) in [("cx", self.cx), ("cy", self.cy)] {
            if !v.is_finite() {
                return Err(CameraError::NotFinite(name));
            }
        }
        if self.width == 0 {
            return Err(CameraError::ZeroSize("width"));
        }
        if self.height == 0 {
            return Err(CameraError::ZeroSize("height"));
        }
        let (w, h) = (f64::from(self.width), f64::from(self.height));
        for (name, v, size) in [("fx", self.fx, w), ("fy", self.fy, h)] {
            let [lo, hi] = FOCAL_RANGE.map(|k| k * size);
            if !(lo..=hi).contains(&v) {
                return Err(CameraError::OutOfRange(name, lo, hi));
            }
        }
        for (name, v, size) in [("cx", self.cx, w), ("cy", self.cy, h)] {
            if !(-size..=2.0 * size).contains(&v) {
                return Err(CameraError::OutOfRange(name, -size, 2.0 * size));
            }
        }
        if let Some(d) = self.distortion {
            if d.iter().any(|k| !k.is_finite()) {
                return Err(CameraError::NotFinite("distortion"));
            }
            self.check_distortion(d)?;
        }
        Ok(())
    }

    /// Whether the lens model maps the image one to one and scales no
    /// radius in it out of [`RADIAL_RANGE`]: checked on rays toward 24
    /// directions out to the image's corners.
    fn check_distortion(&self, k: [f64; 4]) -> Result<(), CameraError> {
        if k[2].abs() > MAX_TANGENTIAL || k[3].abs() > MAX_TANGENTIAL {
            return Err(CameraError::Distortion(format!(
                "p1 and p2 must be within ±{MAX_TANGENTIAL}"
            )));
        }
        let (w, h) = (f64::from(self.width), f64::from(self.height));
        let reach = [(0.0, 0.0), (w, 0.0), (0.0, h), (w, h)]
            .iter()
            .map(|(u, v)| ((u - self.cx) / self.fx).hypot((v - self.cy) / self.fy))
            .fold(0.0, f64::max);
        for step in 1..=32 {
            let r = reach * f64::from(step) / 32.0;
            for a in 0..24 {
                let (sin, cos) = (f64::from(a) * std::f64::consts::PI / 12.0).sin_cos();
                let (x, y) = (r * cos, r * sin);
                let (xd, yd, jacobian) = distort_with_jacobian(k, x, y);
                let scale = xd.hypot(yd) / r;
                if !(RADIAL_RANGE[0]..=RADIAL_RANGE[1]).contains(&scale) {
                    return Err(CameraError::Distortion(format!(
                        "scales the image's radius {r:.3} by {scale:.3}, outside {:?}",
                        RADIAL_RANGE
                    )));
                }
                if jacobian.determinant() <= 0.0 {
                    return Err(CameraError::Distortion(format!(
                        "folds the image over at radius {r:.3}: it is not a lens within this image"
                    )));
                }
            }
        }
        Ok(())
    }

    /// Projects a camera-frame point to pixels.
    pub fn project(&self, p: &Vector3<f64>) -> Vector2<f64> {
        let z = p.z.max(MIN_DEPTH);
        let (x, y) = self.distort(p.x / z, p.y / z);
        Vector2::new(self.fx * x + self.cx, self.fy * y + self.cy)
    }

    /// Projects a point and returns d(u, v)/d(X, Y, Z) as well.
    pub fn project_with_jacobian(&self, p: &Vector3<f64>) -> (Vector2<f64>, Matrix2x3<f64>) {
        let z = p.z.max(MIN_DEPTH);
        let iz = 1.0 / z;
        let (x, y) = (p.x * iz, p.y * iz);
        // d(x, y)/d(X, Y, Z) of the normalised coordinates.
        let dn = Matrix2x3::new(iz, 0.0, -x * iz, 0.0, iz, -y * iz);
        let (xd, yd, dd) = match self.distortion {
            None => (x, y, nalgebra::Matrix2::identity()),
            Some(k) => distort_with_jacobian(k, x, y),
        };
        let f = nalgebra::Matrix2::new(self.fx, 0.0, 0.0, self.fy);
        (
            Vector2::new(self.fx * xd + self.cx, self.fy * yd + self.cy),
            f * dd * dn,
        )
    }

    /// Back-projects a pixel to the ray direction with z = 1 (undistorting iteratively).
    pub fn unproject(&self, uv: &Vector2<f64>) -> Vector3<f64> {
        let xd = (uv.x - self.cx) / self.fx;
        let yd = (uv.y - self.cy) / self.fy;
        let (mut x, mut y) = (xd, yd);
        if let Some(k) = self.distortion {
            // Fixed-point iteration, as OpenCV's undistortPoints.
            for _ in 0..20 {
                let (dx, dy, _) = distort_with_jacobian(k, x, y);
                x += xd - dx;
                y += yd - dy;
            }
        }
        Vector3::new(x, y, 1.0)
    }

    fn distort(&self, x: f64, y: f64) -> (f64, f64) {
        match self.distortion {
            None => (x, y),
            Some(k) => {
                let (xd, yd, _) = distort_with_jacobian(k, x, y);
                (xd, yd)
            }
        }
    }

    /// Whether a pixel lies within `margin` image sizes of the image.
    pub fn is_near_image(&self, u: f64, v: f64, margin: f64) -> bool {
        let (w, h) = (self.width as f64, self.height as f64);
        u >= -margin * w && u <= (1.0 + margin) * w && v >= -margin * h && v <= (1.0 + margin) * h
    }
}

/// OpenCV's radial-tangential model and its 2×2 derivative.
fn distort_with_jacobian(k: [f64; 4], x: f64, y: f64) -> (f64, f64, nalgebra::Matrix2<f64>) {
    let [k1, k2, p1, p2] = k;
    let r2 = x * x + y * y;
    let radial = 1.0 + k1 * r2 + k2 * r2 * r2;
    let xd = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x);
    let yd = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y;
    let drad = k1 + 2.0 * k2 * r2; // d radial / d r2
    let dxd_dx = radial + x * drad * 2.0 * x + 2.0 * p1 * y + p2 * 6.0 * x;
    let dxd_dy = x * drad * 2.0 * y + 2.0 * p1 * x + p2 * 2.0 * y;
    let dyd_dx = y * drad * 2.0 * x + p1 * 2.0 * x + 2.0 * p2 * y;
    let dyd_dy = radial + y * drad * 2.0 * y + p1 * 6.0 * y + 2.0 * p2 * x;
    (
        xd,
        yd,
        nalgebra::Matrix2::new(dxd_dx, dxd_dy, dyd_dx, dyd_dy),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    fn distorted() -> Camera {
        Camera {
            distortion: Some([-0.21, 0.05, 0.001, -0.0015]),
            ..Camera::vga()
        }
    }

    #[test]
    fn projection_jacobian_matches_central_differences() {
        for cam in [Camera::vga(), distorted()] {
            for p in [
                Vector3::new(0.05, -0.03, 0.6),
                Vector3::new(-0.2, 0.15, 0.45),
                Vector3::new(0.0, 0.0, 1.0),
            ] {
                let (uv, j) = cam.project_with_jacobian(&p);
                assert_relative_eq!(uv, cam.project(&p), epsilon = 1e-12);
                let h = 1e-6;
                for k in 0..3 {
                    let mut a = p;
                    let mut b = p;
                    a[k] += h;
                    b[k] -= h;
                    let d = (cam.project(&a) - cam.project(&b)) / (2.0 * h);
                    assert_relative_eq!(
                        d,
                        j.column(k).into_owned(),
                        epsilon = 1e-4,
                        max_relative = 1e-6
                    );
                }
            }
        }
    }

    #[test]
    fn unproject_inverts_project_with_distortion() {
        let cam = distorted();
        let p = Vector3::new(0.12, -0.08, 0.5);
        let ray = cam.unproject(&cam.project(&p));
        assert_relative_eq!(ray * p.z, p, epsilon = 1e-9);
    }

    #[test]
    fn cameras_no_pinhole_with_that_lens_can_be_are_refused() {
        let with = |tweak: fn(&mut Camera)| {
            let mut c = Camera::vga();
            tweak(&mut c);
            c.validate().map_err(|e| e.to_string())
        };
        assert!(with(|c| c.distortion = Some([-0.21, 0.05, 0.001, -0.0015])).is_ok());
        assert!(with(|c| c.distortion = Some([0.12, -0.25, 0.0, 0.0])).is_ok());
        let e = with(|c| c.distortion = Some([10.0, 10.0, 10.0, 10.0])).unwrap_err();
        assert!(e.contains("p1 and p2"), "{e}");
        let e = with(|c| c.distortion = Some([10.0, 10.0, 0.0, 0.0])).unwrap_err();
        assert!(e.contains("scales"), "{e}");
        let e = with(|c| c.distortion = Some([-1.5, 0.0, 0.0, 0.0])).unwrap_err();
        assert!(e.contains("distortion"), "{e}");
        let e = with(|c| c.fx = 5e-324).unwrap_err();
        assert!(e.contains("fx") && e.contains("between"), "{e}");
        let e = with(|c| c.fy = 1e9).unwrap_err();
        assert!(e.contains("fy"), "{e}");
        let e = with(|c| c.cx = 1e6).unwrap_err();
        assert!(e.contains("cx"), "{e}");
        // A 1280×720 camera with a real calibration's numbers.
        let real = Camera {
            fx: 923.648,
            fy: 923.759,
            cx: 640.047,
            cy: 362.336,
            width: 1280,
            height: 720,
            distortion: None,
        };
        assert!(real.validate().is_ok());
    }

    #[test]
    fn invalid_intrinsics_are_named() {
        let mut c = Camera::vga();
        c.fx = -1.0;
        assert_eq!(c.validate(), Err(CameraError::NotPositive("fx")));
        let mut c = Camera::vga();
        c.height = 0;
        assert_eq!(c.validate(), Err(CameraError::ZeroSize("height")));
        let mut c = Camera::vga();
        c.cy = f64::NAN;
        assert_eq!(c.validate(), Err(CameraError::NotFinite("cy")));
        assert_eq!(Camera::vga().validate(), Ok(()));
    }
}
