//! What a detector would report for a posed hand: projected markers with
//! Gaussian noise, dropped markers and spurious candidates.

use nalgebra::{Vector2, Vector3};
use rand::Rng;
use rand_distr::StandardNormal;

use crate::camera::Camera;
use crate::model::{Joint, NUM_JOINTS};
use crate::sequence::{GloveName, Marker};

/// A spurious candidate lands within the hand's image bounding box grown by
/// this share of its size on every side (and at least `SPURIOUS_MIN_MARGIN_PX`).
const SPURIOUS_MARGIN: f64 = 0.15;
const SPURIOUS_MIN_MARGIN_PX: f64 = 20.0;

/// A duplicate candidate for a seen point lies this far from its true projection, pixels.
const DUPLICATE_DISTANCE_PX: [f64; 2] = [8.0, 30.0];

/// Share of spurious candidates that duplicate a seen point rather than carry a random label.
const DUPLICATE_SHARE: f64 = 0.5;

/// How the detector errs.
pub(crate) struct Observer<'a> {
    pub camera: &'a Camera,
    pub noise_px: f64,
    pub drop_probability: f64,
    pub spurious_probability: f64,
    pub glove: GloveName,
    /// Which points carry a marker on the glove.
    pub marked: [bool; NUM_JOINTS],
}

/// One frame's observation: the candidates, and which points the camera sees.
pub(crate) struct Observed {
    pub markers: Vec<Marker>,
    pub visible: [bool; NUM_JOINTS],
}

impl Observer<'_> {
    /// Observes the posed `points`; `unoccluded` says which are not hidden by
    /// the hand. Every call draws the same number of random values, so one
    /// frame's content never shifts the randomness of the next.
    pub fn observe(
        &self,
        points: &[Vector3<f64>; NUM_JOINTS],
        unoccluded: &[bool; NUM_JOINTS],
        rng: &mut impl Rng,
    ) -> Observed {
        let projected = points.map(|p| self.camera.project(&p));
        let mut visible = [false; NUM_JOINTS];
        let mut markers = Vec::with_capacity(NUM_JOINTS + 1);
        for j in 0..NUM_JOINTS {
            let noise = Vector2::new(
                rng.sample::<f64, _>(StandardNormal),
                rng.sample::<f64, _>(StandardNormal),
            ) * self.noise_px;
            let dropped = rng.random::<f64>() < self.drop_probability;
            visible[j] = self.marked[j]
                && unoccluded[j]
                && points[j].z > 0.0
                && self.in_image(&projected[j]);
            let seen = projected[j] + noise;
            if visible[j] && !dropped && self.in_image(&seen) {
                markers.push(self.marker(Joint::ALL[j], &seen));
            }
        }
        let happens = rng.random::<f64>() < self.spurious_probability;
        let duplicate = rng.random::<f64>() < DUPLICATE_SHARE;
        let (pick, a, b) = (
            rng.random::<f64>(),
            rng.random::<f64>(),
            rng.random::<f64>(),
        );
        let slot = rng.random::<f64>();
        if happens {
            let candidate = if duplicate {
                self.duplicate(&projected, &visible, pick, a, b)
            } else {
                self.stray(points, &projected, pick, a, b)
            };
            if let Some((joint, uv)) = candidate.filter(|(_, uv)| self.in_image(uv)) {
                let at = ((slot * (markers.len() + 1) as f64) as usize).min(markers.len());
                markers.insert(at, self.marker(joint, &uv));
            }
        }
        Observed { markers, visible }
    }

    /// A second candidate for a seen point, a few pixels from its true projection.
    fn duplicate(
        &self,
        projected: &[Vector2<f64>; NUM_JOINTS],
        visible: &[bool; NUM_JOINTS],
        pick: f64,
        a: f64,
        b: f64,
    ) -> Option<(Joint, Vector2<f64>)> {
        let count = visible.iter().filter(|v| **v).count();
        let j = (0..NUM_JOINTS)
            .filter(|j| visible[*j])
            .nth(((pick * count as f64) as usize).min(count.checked_sub(1)?))?;
        let [near, far] = DUPLICATE_DISTANCE_PX;
        let distance = near + (far - near) * a;
        let angle = std::f64::consts::TAU * b;
        Some((
            Joint::ALL[j],
            projected[j] + Vector2::new(angle.cos(), angle.sin()) * distance,
        ))
    }

    /// A candidate with a random label somewhere on or near the hand.
    fn stray(
        &self,
        points: &[Vector3<f64>; NUM_JOINTS],
        projected: &[Vector2<f64>; NUM_JOINTS],
        pick: f64,
        a: f64,
        b: f64,
    ) -> Option<(Joint, Vector2<f64>)> {
        let (mut lo, mut hi) = (
            Vector2::repeat(f64::INFINITY),
            Vector2::repeat(f64::NEG_INFINITY),
        );
        for (p, uv) in points.iter().zip(projected.iter()) {
            if p.z > 0.0 {
                lo = lo.inf(uv);
                hi = hi.sup(uv);
            }
        }
        if lo.x > hi.x {
            return None;
        }
        let margin = ((hi - lo) * SPURIOUS_MARGIN).map(|m| m.max(SPURIOUS_MIN_MARGIN_PX));
        let (lo, hi) = (self.clamp(&(lo - margin)), self.clamp(&(hi + margin)));
        let joint = Joint::ALL[((pick * NUM_JOINTS as f64) as usize).min(NUM_JOINTS - 1)];
        Some((
            joint,
            Vector2::new(lo.x + (hi.x - lo.x) * a, lo.y + (hi.y - lo.y) * b),
        ))
    }

    fn marker(&self, joint: Joint, uv: &Vector2<f64>) -> Marker {
        let mut marker = Marker::at(joint, uv.x, uv.y);
        if self.glove == GloveName::Simple
            && let Some(finger) = joint.finger()
        {
            // A simple glove names only the finger; the wrist keeps its own colour.
            marker.joint = None;
            marker.finger = Some(finger);
        }
        marker
    }

    /// Whether a pixel lies on the image (pixel centres from 0 to size − 1).
    pub fn in_image(&self, uv: &Vector2<f64>) -> bool {
        let (w, h) = (
            self.camera.width as f64 - 1.0,
            self.camera.height as f64 - 1.0,
        );
        (0.0..=w).contains(&uv.x) && (0.0..=h).contains(&uv.y)
    }

    fn clamp(&self, uv: &Vector2<f64>) -> Vector2<f64> {
        let (w, h) = (
            self.camera.width as f64 - 1.0,
            self.camera.height as f64 - 1.0,
        );
        Vector2::new(uv.x.clamp(0.0, w), uv.y.clamp(0.0, h))
    }
}
