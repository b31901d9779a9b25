//! The glove renderer (SPEC §8): draws a posed hand in a glove, with ground
//! truth of which markers the camera sees.
//!
//! The hand is a black glove of capsules (finger bones, forearm) and a
//! convex prism (palm). Each pixel's ray is intersected with every
//! primitive, far ones first (painter's order), and a per-pixel depth test
//! keeps the nearest surface, so occlusion is real even where capsules
//! interpenetrate at a joint. Markers are paint on those surfaces: bands
//! measured along the bone around each joint, a cap at each tip, discs on
//! the back of the palm, a band round the wrist. Then optics and sensor:
//! blur, gain and colour cast, noise, 8-bit quantisation. Everything is
//! deterministic for a seed.

use nalgebra::{Matrix3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};

use crate::camera::Camera;
use crate::detect::glove::{Glove, GloveKind, Role};
use crate::detect::image::RgbImage;
use crate::model::{Finger, HandGeometry, Joint, NUM_JOINTS, Pose, forward_kinematics};

type V3 = Vector3<f64>;

/// Scene, optics and sensor settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RenderConfig {
    /// Number of background shapes.
    pub clutter: usize,
    /// Share of background shapes painted in palette colours (distractors).
    pub distractor_share: f64,
    /// Gaussian blur, pixels (0: none).
    pub blur_sigma: f64,
    /// Sensor noise per channel, as a share of full scale (4/255 ≈ 0.0157).
    pub noise_sigma: f64,
    /// Overall brightness factor.
    pub gain: f64,
    /// Per-channel factors of a colour cast (white balance off).
    pub colour_cast: [f64; 3],
    /// Direction toward the light, camera frame.
    pub light: [f64; 3],
    /// Light that reaches every surface, share of full.
    pub ambient: f64,
    /// Strength of the white highlight.
    pub specular: f64,
    /// Share of the wrist band a sleeve over the forearm covers, from the
    /// elbow's side (0: no sleeve, 1: the whole band).
    pub sleeve: f64,
}

impl Default for RenderConfig {
    fn default() -> Self {
        RenderConfig {
            clutter: 14,
            distractor_share: 0.5,
            blur_sigma: 0.0,
            noise_sigma: 0.0,
            gain: 1.0,
            colour_cast: [1.0, 1.0, 1.0],
            light: [-0.3, -0.6, -1.0],
            ambient: 0.45,
            specular: 0.06,
            sleeve: 0.0,
        }
    }
}

/// What the camera sees of one marker.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MarkerTruth {
    pub joint: Joint,
    /// Visible pixels of the marker's centre (finger- or wrist-colour) part.
    pub area: u32,
    /// Centroid of those pixels; `None` when hidden.
    pub centroid: Option<[f64; 2]>,
    /// Projection of the joint itself, pixels.
    pub projected: [f64; 2],
}

/// A rendered frame and its ground truth.
#[derive(Clone, Debug)]
pub struct Rendered {
    pub image: RgbImage,
    /// One entry per marker of the glove, in the glove's order.
    pub markers: Vec<MarkerTruth>,
    /// The 21 points in the camera frame.
    pub joints: [V3; NUM_JOINTS],
}

impl Rendered {
    /// Truth of the marker on `joint`, if the glove has one.
    pub fn marker(&self, joint: Joint) -> Option<&MarkerTruth> {
        self.markers.iter().find(|m| m.joint == joint)
    }
}

/// Why a frame cannot be rendered.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RenderError {
    #[error("camera: {0}")]
    Camera(#[from] crate::camera::CameraError),
    #[error("{0}")]
    Glove(#[from] crate::detect::GloveError),
    #[error("pose must be finite and in front of the camera")]
    Pose,
    #[error("render config: {0}")]
    Config(&'static str),
}

/// Glove proportions the markers do not depend on, as shares of hand length
/// (the rest are the glove's [`crate::model::GloveSurface`]).
const PALM_MARGIN: f64 = 0.05;
const FOREARM_LENGTH: f64 = 0.9;
/// A sleeve's cloth (dark grey, achromatic) and its radius over the forearm's.
const SLEEVE_RGB: [f64; 3] = [70.0, 70.0, 78.0];
const SLEEVE_RADIUS: f64 = 1.15;
/// Sides of the prism a raised disc is drawn as.
const DISC_SIDES: usize = 16;

/// What paints a surface point.
#[derive(Copy, Clone, Debug)]
enum Paint {
    Glove,
    Colour(usize),
}

/// Paint on a primitive: a band `from ≤ (p − centre)·dir < to` near a
/// centre, or a disc on a plane.
#[derive(Copy, Clone, Debug)]
enum Marking {
    Band {
        centre: V3,
        dir: V3,
        from: f64,
        to: f64,
        reach: f64,
    },
    Disc {
        centre: V3,
        normal: V3,
        from: f64,
        to: f64,
    },
}

#[derive(Copy, Clone, Debug)]
struct Mark {
    shape: Marking,
    colour: usize,
    /// The joint whose marker centre this paint is, for truth.
    centre_of: Option<Joint>,
}

impl Marking {
    fn covers(&self, p: &V3) -> bool {
        match *self {
            Marking::Band {
                centre,
                dir,
                from,
                to,
                reach,
            } => {
                let s = (p - centre).dot(&dir);
                s >= from && s < to && (p - centre).norm() < reach
            }
            Marking::Disc {
                centre,
                normal,
                from,
                to,
            } => {
                let d = p - centre;
                let h = d.dot(&normal);
                let r = (d - normal * h).norm();
                h.abs() < 1e-3 && r >= from && r < to
            }
        }
    }
}

#[derive(Clone, Debug)]
enum Shape {
    Capsule {
        a: V3,
        b: V3,
        r: f64,
    },
    /// Convex: inside where `n·p ≤ d` for every plane.
    Prism {
        planes: Vec<(V3, f64)>,
    },
}

#[derive(Clone, Debug)]
struct Primitive {
    shape: Shape,
    marks: Vec<Mark>,
    /// Axis-aligned box, camera frame.
    lo: V3,
    hi: V3,
}

impl Primitive {
    fn new(shape: Shape, marks: Vec<Mark>) -> Primitive {
        let (lo, hi) = match &shape {
            Shape::Capsule { a, b, r } => (a.inf(b).add_scalar(-r), a.sup(b).add_scalar(*r)),
            Shape::Prism { .. } => (V3::zeros(), V3::zeros()),
        };
        Primitive {
            shape,
            marks,
            lo,
            hi,
        }
    }

    /// Ray `λ·dir` from the camera centre: depth λ (dir.z = 1) and outward normal.
    fn intersect(&self, dir: &V3) -> Option<(f64, V3)> {
        match &self.shape {
            Shape::Capsule { a, b, r } => intersect_capsule(a, b, *r, dir),
            Shape::Prism { planes } => {
                let (mut enter, mut exit, mut normal) = (0.0f64, f64::INFINITY, None);
                for (n, d) in planes {
                    let nr = n.dot(dir);
                    if nr.abs() < 1e-12 {
                        if *d < 0.0 {
                            return None;
                        }
                    } else if nr < 0.0 {
                        let l = d / nr;
                        if l > enter {
                            enter = l;
                            normal = Some(*n);
                        }
                    } else {
                        exit = exit.min(d / nr);
                    }
                }
                (enter <= exit).then_some(())?;
                normal.map(|n| (enter, n))
            }
        }
    }
}

/// Ray–capsule intersection (the closed form of Íñigo Quílez).
fn intersect_capsule(pa: &V3, pb: &V3, r: f64, dir: &V3) -> Option<(f64, V3)> {
    let rd = dir.normalize();
    let ba = pb - pa;
    let oa = -pa;
    let baba = ba.dot(&ba);
    let bard = ba.dot(&rd);
    let baoa = ba.dot(&oa);
    let rdoa = rd.dot(&oa);
    let oaoa = oa.dot(&oa);
    let a = baba - bard * bard;
    let b = baba * rdoa - baoa * bard;
    let c = baba * oaoa - baoa * baoa - r * r * baba;
    let h = b * b - a * c;
    if h < 0.0 {
        return None;
    }
    let mut t = (-b - h.sqrt()) / a;
    let y = baoa + t * bard;
    if !(a > 1e-12 && y > 0.0 && y < baba) {
        let oc = if y <= 0.0 { oa } else { -pb };
        let b = rd.dot(&oc);
        let c = oc.dot(&oc) - r * r;
        let h = b * b - c;
        if h <= 0.0 {
            return None;
        }
        t = -b - h.sqrt();
    }
    if t <= 0.0 {
        return None;
    }
    let p = rd * t;
    let k = ((p - pa).dot(&ba) / baba).clamp(0.0, 1.0);
    let n = (p - (pa + ba * k)) / r;
    Some((t * rd.z, n))
}

/// Reusable buffers and the scene of the last frame.
#[derive(Clone, Debug, Default)]
pub struct Renderer {
    depth: Vec<f64>,
    /// Index of the nearest primitive per pixel (`u16::MAX`: background).
    owner: Vec<u16>,
    normal: Vec<[f32; 3]>,
    radiance: Vec<[f32; 3]>,
    scratch: Vec<[f32; 3]>,
}

const NOBODY: u16 = u16::MAX;

impl Renderer {
    /// Renders one frame. The same inputs and seed give the same bytes.
    pub fn render(
        &mut self,
        camera: &Camera,
        hand: &HandGeometry,
        pose: &Pose,
        glove: &Glove,
        config: &RenderConfig,
        seed: u64,
    ) -> Result<Rendered, RenderError> {
        camera.validate()?;
        glove.validate()?;
        if !(config.gain > 0.0 && config.gain.is_finite())
            || config
                .colour_cast
                .iter()
                .any(|c| !(*c >= 0.0 && c.is_finite()))
            || !(config.noise_sigma >= 0.0 && config.blur_sigma >= 0.0 && config.blur_sigma <= 20.0)
            || !(0.0..=1.0).contains(&config.sleeve)
        {
            return Err(RenderError::Config(
                "gain, colour_cast, noise_sigma, blur_sigma or sleeve out of range",
            ));
        }
        let joints = forward_kinematics(hand, pose);
        if joints.iter().any(|p| !p.iter().all(|c| c.is_finite())) || pose.position.z <= 0.0 {
            return Err(RenderError::Pose);
        }
        let (w, h) = (camera.width as usize, camera.height as usize);
        let n = w * h;
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut albedo: Vec<[f64; 3]> = glove
            .palette
            .iter()
            .map(|c| c.rgb.map(|v| v as f64 / 255.0))
            .collect();
        let glove_albedo = glove.glove_rgb.map(|v| v as f64 / 255.0);

        self.radiance.clear();
        self.radiance.resize(n, [0.0; 3]);
        paint_background(&mut self.radiance, w, h, &albedo, config, &mut rng);
        // The sleeve's cloth, after the palette (the background draws on the palette only).
        albedo.push(SLEEVE_RGB.map(|v| v / 255.0));

        let mut prims = build_scene(hand, pose, glove, &joints);
        if config.sleeve > 0.0 {
            prims.push(sleeve(hand, pose, glove, &joints, config.sleeve));
        }
        // Painter's order: far primitives first; the depth test settles ties.
        prims.sort_by(|a, b| (b.lo.z + b.hi.z).total_cmp(&(a.lo.z + a.hi.z)));
        self.depth.clear();
        self.depth.resize(n, f64::INFINITY);
        self.owner.clear();
        self.owner.resize(n, NOBODY);
        self.normal.clear();
        self.normal.resize(n, [0.0; 3]);
        let ray = |u: usize, v: usize| -> V3 {
            match camera.distortion {
                None => V3::new(
                    (u as f64 - camera.cx) / camera.fx,
                    (v as f64 - camera.cy) / camera.fy,
                    1.0,
                ),
                Some(_) => camera.unproject(&nalgebra::Vector2::new(u as f64, v as f64)),
            }
        };
        for (k, prim) in prims.iter().enumerate() {
            let (x0, y0, x1, y1) = screen_box(camera, prim, &joints);
            for v in y0..y1 {
                for u in x0..x1 {
                    if let Some((z, nrm)) = prim.intersect(&ray(u, v)) {
                        let i = v * w + u;
                        if z < self.depth[i] {
                            self.depth[i] = z;
                            self.owner[i] = k as u16;
                            self.normal[i] = [nrm.x as f32, nrm.y as f32, nrm.z as f32];
                        }
                    }
                }
            }
        }

        // Shade the visible surfaces and count each marker's visible centre pixels.
        let light = V3::from(config.light)
            .try_normalize(1e-12)
            .unwrap_or(-V3::z());
        let mut area = [0u32; NUM_JOINTS];
        let mut sums = [[0.0f64; 2]; NUM_JOINTS];
        for v in 0..h {
            for u in 0..w {
                let i = v * w + u;
                let Some(prim) = prims.get(self.owner[i] as usize) else {
                    continue;
                };
                let p = ray(u, v) * self.depth[i];
                let mark = prim.marks.iter().find(|m| m.shape.covers(&p));
                let paint = mark.map_or(Paint::Glove, |m| Paint::Colour(m.colour));
                if let Some(j) = mark.and_then(|m| m.centre_of) {
                    area[j.index()] += 1;
                    sums[j.index()][0] += u as f64;
                    sums[j.index()][1] += v as f64;
                }
                let a = match paint {
                    Paint::Glove => glove_albedo,
                    Paint::Colour(c) => albedo[c],
                };
                let nrm = V3::new(
                    self.normal[i][0] as f64,
                    self.normal[i][1] as f64,
                    self.normal[i][2] as f64,
                );
                let diffuse = nrm.dot(&light).max(0.0);
                let view = -p.normalize();
                let half = (view + light).normalize();
                let spec = config.specular * nrm.dot(&half).max(0.0).powi(24);
                let shade = config.ambient + (1.0 - config.ambient) * diffuse;
                self.radiance[i] = [0, 1, 2].map(|c| (a[c] * shade + spec) as f32);
            }
        }

        if config.blur_sigma > 0.0 {
            gaussian_blur(
                &mut self.radiance,
                &mut self.scratch,
                w,
                h,
                config.blur_sigma,
            );
        }
        let mut image = RgbImage::new(camera.width, camera.height);
        let noise = Normal::new(0.0, config.noise_sigma.max(0.0))
            .map_err(|_| RenderError::Config("noise_sigma"))?;
        let gains = config.colour_cast.map(|c| c * config.gain);
        for (px, out) in self.radiance.iter().zip(image.data.chunks_exact_mut(3)) {
            for c in 0..3 {
                let mut value = px[c] as f64 * gains[c];
                if config.noise_sigma > 0.0 {
                    value += noise.sample(&mut rng);
                }
                out[c] = (value * 255.0).round().clamp(0.0, 255.0) as u8;
            }
        }

        let markers = glove
            .markers
            .iter()
            .map(|&j| {
                let a = area[j.index()];
                let uv = camera.project(&joints[j.index()]);
                MarkerTruth {
                    joint: j,
                    area: a,
                    centroid: (a > 0)
                        .then(|| [sums[j.index()][0] / a as f64, sums[j.index()][1] / a as f64]),
                    projected: [uv.x, uv.y],
                }
            })
            .collect();
        Ok(Rendered {
            image,
            markers,
            joints,
        })
    }
}

/// Pixel box `[x0, x1) × [y0, y1)` that a primitive can cover.
fn screen_box(
    camera: &Camera,
    prim: &Primitive,
    joints: &[V3; NUM_JOINTS],
) -> (usize, usize, usize, usize) {
    let (w, h) = (camera.width as usize, camera.height as usize);
    let (lo, hi) = match prim.shape {
        Shape::Capsule { .. } => (prim.lo, prim.hi),
        // The palm lies within the box of the wrist, the palm points and a margin.
        Shape::Prism { .. } => {
            let pts = [0, 1, 5, 9, 13, 17].map(|j| joints[j]);
            let (mut lo, mut hi) = (pts[0], pts[0]);
            for p in &pts {
                lo = lo.inf(p);
                hi = hi.sup(p);
            }
            let m = (hi - lo).norm() * 0.4 + 0.02;
            (lo.add_scalar(-m), hi.add_scalar(m))
        }
    };
    let (mut u0, mut v0, mut u1, mut v1) = (
        f64::INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::NEG_INFINITY,
    );
    for k in 0..8 {
        let c = V3::new(
            if k & 1 == 0 { lo.x } else { hi.x },
            if k & 2 == 0 { lo.y } else { hi.y },
            if k & 4 == 0 { lo.z } else { hi.z },
        );
        if c.z < 0.01 {
            return (0, 0, w, h);
        }
        let uv = camera.project(&c);
        u0 = u0.min(uv.x);
        v0 = v0.min(uv.y);
        u1 = u1.max(uv.x);
        v1 = v1.max(uv.y);
    }
    // Lens distortion can bend the box outward: a generous margin.
    let m = if camera.distortion.is_some() {
        0.1 * w as f64
    } else {
        1.0
    };
    let clamp = |x: f64, max: usize| (x.max(0.0) as usize).min(max);
    (
        clamp(u0 - m, w),
        clamp(v0 - m, h),
        clamp(u1 + m + 1.0, w),
        clamp(v1 + m + 1.0, h),
    )
}

/// The glove's primitives and paint for a pose.
fn build_scene(
    hand: &HandGeometry,
    pose: &Pose,
    glove: &Glove,
    joints: &[V3; NUM_JOINTS],
) -> Vec<Primitive> {
    let hl = hand.hand_length();
    let bw = glove.band_width;
    let cap = glove.cap_length();
    let unique = glove.kind == GloveKind::Unique;
    let mirror = hand.mirror_sign();
    let rot: Matrix3<f64> = *pose.orientation.to_rotation_matrix().matrix();
    let to_cam_dir = |v: V3| rot * V3::new(v.x, v.y, mirror * v.z);
    let to_cam = |p: V3| to_cam_dir(p) + pose.position;
    let colour = |role: Role| glove.colour_of(role);
    let mut prims = Vec::new();

    // A ring marker on `joint` along `dir`, with finger colour at its centre.
    let ring = |joint: Joint, dir: V3, radius: f64, marks: &mut Vec<Mark>| {
        if !glove.has_marker(joint) {
            return;
        }
        let (Some(finger), Some(seg)) = (joint.finger(), joint.segment()) else {
            return;
        };
        let Some(fc) = colour(Role::Finger(finger)) else {
            return;
        };
        let centre = joints[joint.index()];
        let reach = radius + 3.0 * bw;
        let band = |from, to, colour, centre_of| Mark {
            shape: Marking::Band {
                centre,
                dir,
                from,
                to,
                reach,
            },
            colour,
            centre_of,
        };
        let jc = colour(Role::JointType(seg));
        match (seg, unique, jc) {
            (3, true, Some(tc)) => {
                marks.push(band(-cap, 1.0, fc, Some(joint)));
                marks.push(band(-cap - bw, -cap, tc, None));
            }
            (3, _, _) => marks.push(band(-cap, 1.0, fc, Some(joint))),
            (_, true, Some(jc)) => {
                marks.push(band(-0.5 * bw, 0.5 * bw, fc, Some(joint)));
                marks.push(band(-1.5 * bw, -0.5 * bw, jc, None));
                marks.push(band(0.5 * bw, 1.5 * bw, jc, None));
            }
            _ => marks.push(band(-1.5 * bw, 1.5 * bw, fc, Some(joint))),
        }
    };

    // Fingers: capsules from the chain's base (MCP; the thumb's CMC, so its
    // metacarpal too) outward, the last one's round end at the tip.
    for f in Finger::ALL {
        let js = f.joints();
        let p = js.map(|j| joints[j.index()]);
        for seg in 0..3 {
            let r = glove.surface.bone_radius(f, seg) * hl;
            let (a, b) = (p[seg], p[seg + 1]);
            let axis = (b - a).try_normalize(1e-9).unwrap_or(V3::x());
            let end = if seg == 2 { b - axis * r } else { b };
            let mut marks = Vec::new();
            for k in [seg, seg + 1] {
                if k == 0 {
                    continue; // the CMC/MCP markers are discs on the palm
                }
                let dir = if k == 3 {
                    axis
                } else {
                    let before = (p[k] - p[k - 1]).try_normalize(1e-9).unwrap_or(axis);
                    let after = (p[k + 1] - p[k]).try_normalize(1e-9).unwrap_or(axis);
                    (before + after).try_normalize(1e-9).unwrap_or(axis)
                };
                ring(js[k], dir, r, &mut marks);
            }
            prims.push(Primitive::new(Shape::Capsule { a, b: end, r }, marks));
        }
    }

    // Palm: a prism over the convex hull of the palm points with margins.
    let m = PALM_MARGIN * hl;
    let palm = &hand.palm;
    let (index, little) = (palm[1], palm[4]);
    let wrist_half = 0.35 * (little.z - index.z).abs().max(0.02);
    let mut outline = vec![[-0.01 * hl, -wrist_half], [-0.01 * hl, wrist_half]];
    for (c, q) in palm.iter().enumerate() {
        outline.push([q.x + m, q.z]);
        outline.push([q.x - m, q.z]);
        if c <= 1 {
            outline.push([q.x, q.z - m]);
        }
        if c == 4 {
            outline.push([q.x, q.z + m]);
        }
    }
    let hull = convex_hull(&outline);
    let mid_y = palm.iter().map(|q| q.y).sum::<f64>() / 5.0;
    let thickness = glove.surface.palm_half_thickness * hl;
    let top = palm.iter().map(|q| q.y).fold(f64::NEG_INFINITY, f64::max) + thickness;
    let bottom = palm.iter().map(|q| q.y).fold(f64::INFINITY, f64::min) - thickness;
    let mut planes = Vec::new();
    let mut plane = |n_hand: V3, p_hand: V3| {
        let n = to_cam_dir(n_hand);
        planes.push((n, n.dot(&to_cam(p_hand))));
    };
    plane(V3::y(), V3::new(0.0, top, 0.0));
    plane(-V3::y(), V3::new(0.0, bottom, 0.0));
    for k in 0..hull.len() {
        let (a, b) = (hull[k], hull[(k + 1) % hull.len()]);
        // Counter-clockwise in (x, z): the outward normal is (dz, −dx).
        let n = V3::new(b[1] - a[1], 0.0, -(b[0] - a[0])).normalize();
        plane(n, V3::new(a[0], mid_y, a[1]));
    }
    let back = to_cam_dir(V3::y());
    let disc_radius = glove.disc_radius();
    let disc_height = glove.surface.disc_height * hl;
    let mut palm_marks = Vec::new();
    for f in Finger::ALL {
        let joint = f.joints()[0];
        let (Some(fc), true) = (colour(Role::Finger(f)), glove.has_marker(joint)) else {
            continue;
        };
        let q = palm[f.index()];
        let centre = to_cam(V3::new(q.x, top + disc_height, q.z));
        let disc = |from, to, colour, centre_of| Mark {
            shape: Marking::Disc {
                centre,
                normal: back,
                from,
                to,
            },
            colour,
            centre_of,
        };
        let marks = match colour(Role::JointType(0)).filter(|_| unique) {
            Some(jc) => vec![
                disc(0.0, 0.5 * disc_radius, fc, Some(joint)),
                disc(0.5 * disc_radius, disc_radius, jc, None),
            ],
            None => vec![disc(0.0, disc_radius, fc, Some(joint))],
        };
        if disc_height > 0.0 {
            // A raised disc: a short prism standing on the palm, its sides
            // the glove's colour.
            let mut sides = vec![
                (back, back.dot(&centre)),
                (-back, -back.dot(&centre) + disc_height + 1e-3),
            ];
            let radial = to_cam_dir(V3::x());
            let tangent = back.cross(&radial);
            for k in 0..DISC_SIDES {
                let a = std::f64::consts::TAU * k as f64 / DISC_SIDES as f64;
                let n = radial * a.cos() + tangent * a.sin();
                sides.push((n, n.dot(&centre) + disc_radius));
            }
            prims.push(Primitive::new(Shape::Prism { planes: sides }, marks));
        } else {
            palm_marks.extend(marks);
        }
    }
    prims.push(Primitive::new(Shape::Prism { planes }, palm_marks));

    // Forearm with the wrist band just behind the wrist.
    let x_axis = to_cam_dir(V3::x());
    let wrist = joints[0];
    let r = glove.surface.forearm_radius * hl;
    let mut marks = Vec::new();
    if let (Some(wc), true) = (colour(Role::Wrist), glove.has_marker(Joint::Wrist)) {
        marks.push(Mark {
            shape: Marking::Band {
                centre: wrist,
                dir: x_axis,
                from: -glove.wrist_band_width(),
                to: 0.0,
                reach: 2.0 * r,
            },
            colour: wc,
            centre_of: Some(Joint::Wrist),
        });
    }
    prims.push(Primitive::new(
        Shape::Capsule {
            a: wrist,
            b: wrist - x_axis * FOREARM_LENGTH * hl,
            r,
        },
        marks,
    ));
    prims
}

/// A sleeve over the forearm covering share `cover` of the wrist band.
fn sleeve(
    hand: &HandGeometry,
    pose: &Pose,
    glove: &Glove,
    joints: &[V3; NUM_JOINTS],
    cover: f64,
) -> Primitive {
    let hl = hand.hand_length();
    let rot: Matrix3<f64> = *pose.orientation.to_rotation_matrix().matrix();
    let x_axis = rot * V3::x();
    let wrist = joints[0];
    let forearm = glove.surface.forearm_radius * hl;
    let r = SLEEVE_RADIUS * forearm;
    let end = wrist - x_axis * ((1.0 - cover) * glove.wrist_band_width());
    // The sleeve's round end meets the forearm's surface at `end`.
    let a = end - x_axis * (r * r - forearm * forearm).sqrt();
    let cloth = Mark {
        shape: Marking::Band {
            centre: end,
            dir: x_axis,
            from: f64::NEG_INFINITY,
            to: f64::INFINITY,
            reach: f64::INFINITY,
        },
        colour: glove.palette.len(),
        centre_of: None,
    };
    Primitive::new(
        Shape::Capsule {
            a,
            b: wrist - x_axis * FOREARM_LENGTH * hl,
            r,
        },
        vec![cloth],
    )
}

/// Counter-clockwise convex hull (Andrew's monotone chain).
fn convex_hull(points: &[[f64; 2]]) -> Vec<[f64; 2]> {
    let mut p = points.to_vec();
    p.sort_by(|a, b| a[0].total_cmp(&b[0]).then(a[1].total_cmp(&b[1])));
    let cross = |o: [f64; 2], a: [f64; 2], b: [f64; 2]| {
        (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])
    };
    let mut hull: Vec<[f64; 2]> = Vec::new();
    for pass in 0..2 {
        let start = hull.len();
        let iter: Box<dyn Iterator<Item = &[f64; 2]>> = if pass == 0 {
            Box::new(p.iter())
        } else {
            Box::new(p.iter().rev())
        };
        for &q in iter {
            while hull.len() >= start + 2
                && cross(hull[hull.len() - 2], hull[hull.len() - 1], q) <= 0.0
            {
                hull.pop();
            }
            hull.push(q);
        }
        hull.pop();
    }
    hull
}

/// A low-saturation gradient with rectangles and ellipses, some of them in
/// palette colours.
fn paint_background(
    out: &mut [[f32; 3]],
    w: usize,
    h: usize,
    palette: &[[f64; 3]],
    config: &RenderConfig,
    rng: &mut ChaCha8Rng,
) {
    let grey = |rng: &mut ChaCha8Rng| -> [f64; 3] {
        let base = rng.random_range(0.15..0.55);
        [0, 1, 2].map(|_| (base + rng.random_range(-0.06f64..0.06)).clamp(0.0, 1.0))
    };
    let (top, bottom) = (grey(rng), grey(rng));
    for v in 0..h {
        let t = v as f64 / h.max(2) as f64;
        let c = [0, 1, 2].map(|k| (top[k] * (1.0 - t) + bottom[k] * t) as f32);
        out[v * w..(v + 1) * w].fill(c);
    }
    for _ in 0..config.clutter {
        let colour =
            if !palette.is_empty() && rng.random_bool(config.distractor_share.clamp(0.0, 1.0)) {
                let c = palette[rng.random_range(0..palette.len())];
                let s = rng.random_range(0.6..1.0);
                c.map(|v| v * s)
            } else {
                grey(rng)
            };
        let (cx, cy) = (
            rng.random_range(0.0..w as f64),
            rng.random_range(0.0..h as f64),
        );
        let (rx, ry) = (rng.random_range(4.0..50.0), rng.random_range(4.0..50.0));
        let ellipse = rng.random_bool(0.5);
        let c = colour.map(|v| v as f32);
        let (y0, y1) = (
            (cy - ry).max(0.0) as usize,
            ((cy + ry).ceil() as usize).min(h),
        );
        let (x0, x1) = (
            (cx - rx).max(0.0) as usize,
            ((cx + rx).ceil() as usize).min(w),
        );
        for v in y0..y1 {
            for u in x0..x1 {
                let (dx, dy) = ((u as f64 - cx) / rx, (v as f64 - cy) / ry);
                if !ellipse || dx * dx + dy * dy <= 1.0 {
                    out[v * w + u] = c;
                }
            }
        }
    }
}

/// Separable Gaussian blur, in place (`scratch` is reused).
fn gaussian_blur(
    img: &mut [[f32; 3]],
    scratch: &mut Vec<[f32; 3]>,
    w: usize,
    h: usize,
    sigma: f64,
) {
    let radius = (3.0 * sigma).ceil() as isize;
    let kernel: Vec<f32> = (-radius..=radius)
        .map(|k| (-(k * k) as f64 / (2.0 * sigma * sigma)).exp() as f32)
        .collect();
    let total: f32 = kernel.iter().sum();
    let kernel: Vec<f32> = kernel.iter().map(|k| k / total).collect();
    scratch.clear();
    scratch.resize(img.len(), [0.0; 3]);
    let pass = |src: &[[f32; 3]], dst: &mut [[f32; 3]], horizontal: bool| {
        for v in 0..h {
            for u in 0..w {
                let mut acc = [0.0f32; 3];
                for (k, weight) in kernel.iter().enumerate() {
                    let o = k as isize - radius;
                    let (x, y) = if horizontal {
                        ((u as isize + o).clamp(0, w as isize - 1) as usize, v)
                    } else {
                        (u, (v as isize + o).clamp(0, h as isize - 1) as usize)
                    };
                    let s = src[y * w + x];
                    for c in 0..3 {
                        acc[c] += weight * s[c];
                    }
                }
                dst[v * w + u] = acc;
            }
        }
    };
    pass(img, scratch, true);
    pass(scratch, img, false);
}

/// A random plausible pose with the back of the hand toward the camera and
/// the fingers up (hand x → camera −y, hand y → camera −z), the wrist 0.4–0.8
/// m away: angles within the hand's limits, DIP near ⅔ of PIP, abduction mild.
pub fn random_pose(hand: &HandGeometry, camera: &Camera, rng: &mut impl Rng) -> Pose {
    use nalgebra::{Rotation3, UnitQuaternion};
    let base =
        Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[-V3::y(), -V3::z(), V3::x()]));
    let tilt = Rotation3::from_euler_angles(
        rng.random_range(-0.35..0.35),
        rng.random_range(-0.35..0.35),
        rng.random_range(-0.35..0.35),
    );
    let mut angles = [0.0; crate::model::NUM_ANGLES];
    for f in 0..5 {
        let l = &hand.limits[4 * f..4 * f + 4];
        let draw = |k: usize, share: f64, rng: &mut dyn rand::RngCore| {
            let (lo, hi) = (l[k][0], l[k][1]);
            let mid = 0.5 * (lo + hi);
            mid + share * rng.random_range(lo - mid..hi - mid)
        };
        angles[4 * f] = draw(0, 0.6, rng);
        angles[4 * f + 1] = draw(1, 0.8, rng);
        angles[4 * f + 2] = draw(2, 0.8, rng);
        let dip = if f == 0 {
            draw(3, 0.8, rng)
        } else {
            (2.0 / 3.0) * angles[4 * f + 2] + rng.random_range(-0.15..0.15)
        };
        angles[4 * f + 3] = dip.clamp(l[3][0], l[3][1]);
    }
    let z = rng.random_range(0.4..0.8);
    let half_h = 0.5 * camera.height as f64 / camera.fy * z;
    let half_w = 0.5 * camera.width as f64 / camera.fx * z;
    let hl = hand.hand_length();
    // The wrist low in the frame so the fingers, up to one hand length above, stay in view.
    let lo = -half_h + 0.9 * hl;
    let y = rng.random_range(lo..(half_h - 0.03).max(lo + 1e-3));
    let x = rng.random_range(-0.6 * half_w..0.6 * half_w);
    let orientation = UnitQuaternion::from_rotation_matrix(&(tilt * base));
    Pose::new(V3::new(x, y, z), orientation, angles)
}

/// A scene drawn from a seed: pose, settings and the render seed. Frame
/// `index` of seed `seed` is always the same scene.
#[derive(Clone, Debug)]
pub struct Scene {
    pub pose: Pose,
    pub config: RenderConfig,
    pub seed: u64,
}

impl Scene {
    /// Draws the scene's hand in `glove`.
    pub fn render(
        &self,
        renderer: &mut Renderer,
        camera: &Camera,
        hand: &HandGeometry,
        glove: &Glove,
    ) -> Result<Rendered, RenderError> {
        renderer.render(camera, hand, &self.pose, glove, &self.config, self.seed)
    }
}

/// Scene `index` of a seeded set: a [`random_pose`], noise up to
/// `max_noise` (share of full scale), blur up to `max_blur` pixels, gain
/// 0.85–1.15, default clutter.
pub fn random_scene(
    hand: &HandGeometry,
    camera: &Camera,
    seed: u64,
    index: u64,
    max_noise: f64,
    max_blur: f64,
) -> Scene {
    let mut rng = ChaCha8Rng::seed_from_u64(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ index);
    let pose = random_pose(hand, camera, &mut rng);
    let config = RenderConfig {
        noise_sigma: rng.random_range(0.0..=max_noise.max(0.0)),
        blur_sigma: rng.random_range(0.0..=max_blur.max(0.0)),
        gain: rng.random_range(0.85..1.15),
        ..RenderConfig::default()
    };
    Scene {
        pose,
        config,
        seed: rng.random(),
    }
}

#[cfg(test)]
mod tests;

/// Every `step`-th frame of a synthetic sequence (`synth` defaults, `seed`)
/// drawn in `glove` with the default render settings: the poses tests check
/// the detector and the marker model on.
#[cfg(test)]
pub(crate) struct RenderedSequence {
    pub camera: Camera,
    pub hand: HandGeometry,
    pub frames: Vec<(Pose, Rendered)>,
}

#[cfg(test)]
pub(crate) fn render_sequence(
    glove: &Glove,
    frames: usize,
    seed: u64,
    step: usize,
) -> RenderedSequence {
    let seq = crate::synth::generate(&crate::synth::SynthConfig {
        frames,
        seed,
        ..Default::default()
    })
    .unwrap();
    let hand = seq.hand.geometry().unwrap();
    let mut renderer = Renderer::default();
    let frames = seq
        .frames
        .iter()
        .enumerate()
        .step_by(step)
        .map(|(i, frame)| {
            let pose = frame.truth.as_ref().unwrap().params.unwrap().to_pose();
            let config = RenderConfig::default();
            let out = renderer
                .render(&seq.camera, &hand, &pose, glove, &config, i as u64)
                .unwrap();
            (pose, out)
        })
        .collect();
    RenderedSequence {
        camera: seq.camera,
        hand,
        frames,
    }
}
