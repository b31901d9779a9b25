//! Marker detection: gloves, colour classes, regions, ring decoding (SPEC §4).
//!
//! One frame's way: [`Classifier`] turns each pixel into a class code while
//! the [`regions`] labeller cuts the frame into connected regions of the
//! finger and wrist colours; [`Detector::decode`] then names each region by
//! the joint-type colours met on rays stepping outward from it (unique
//! glove) or by its finger alone (simple glove), and drops what is unclear.

pub mod calibrate;
pub mod classify;
pub mod evaluate;
pub mod glove;
pub mod image;
pub mod regions;

use serde::{Deserialize, Serialize};

pub use classify::Classifier;
pub use glove::{Glove, GloveError, GloveKind, Role};
pub use image::{ImageError, ImageView, PixelFormat, RgbImage};
pub use regions::{Labeller, Region};

use crate::model::Joint;
use crate::sequence::{Marker, Observation};
use classify::{CLASS_MASK, DARK, FIRST_COLOUR};

/// Every threshold of the detector. Defaults follow SPEC §4 (thesis values
/// where it gives them) for 8-bit sRGB frames.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DetectorConfig {
    /// Chromaticity distance to a palette colour that seeds a region (thesis 0.05).
    pub seed_radius: f64,
    /// Chromaticity distance within which a pixel joins a region (thesis 0.15).
    pub grow_radius: f64,
    /// R+G+B below which a pixel is too dark for a chromaticity: it counts as
    /// glove. 100 keeps the chromaticity noise of σ = 4/255 per channel under ~0.05.
    pub min_sum: u32,
    /// R+G+B below which a pixel of no palette colour (or a grey one) is
    /// the glove: black cloth with a highlight.
    pub glove_max_sum: u32,
    /// R+G+B from which an achromatic pixel can seed the white band.
    pub white_min_sum: u32,
    /// R+G+B from which an achromatic pixel can grow a white region seeded
    /// brighter: the band round the forearm turns grey on its side away
    /// from the light, and a centroid of its lit side alone is pulled
    /// toward the light by a third of the band's width. Grey background
    /// with no bright pixel of its own still has no seed, but a band that
    /// touches mid-grey background can merge with it and be dropped as too
    /// large: 400 keeps recall at 98 % (`detect --bench`: 480 gives 98.5 %,
    /// 360 gives 97.4 %) and brings the wrist nearer its band's centroid
    /// (one 640×480 sequence: 2.5 px off at 480, 1.7 at 420, 1.0 at 360).
    pub white_grow_min_sum: u32,
    /// Chromaticity distance within which a pixel can be the (achromatic)
    /// wrist colour: tighter than `grow_radius`, since every pastel or
    /// greyish background lies within 0.15 of grey.
    pub white_radius: f64,
    /// Smallest region kept, pixels.
    pub min_area: u32,
    /// Largest wrist region kept, as a share of the frame's pixels.
    pub max_area_share: f64,
    /// Largest finger-colour region kept, as a share of the frame's pixels
    /// (0.0015: 460 px at 640×480, three times a ring's centre at 0.4 m).
    pub max_marker_area_share: f64,
    /// Fewest seed pixels a region needs.
    pub min_seeds: u32,
    /// Rays cast outward from a region's centroid.
    pub rays: usize,
    /// MAXDEPTH, the steps taken past a region's edge, is this many times
    /// the region's thickness (a band's width: the joint bands are as wide
    /// as the centre band), clamped to the two limits below.
    pub depth_scale: f64,
    /// Smallest MAXDEPTH, pixels.
    pub min_depth: f64,
    /// Largest MAXDEPTH, pixels (thesis: about 10 at 640×480).
    pub max_depth: f64,
    /// Fewest rays voting for a joint type that can name a marker.
    pub min_votes: u32,
    /// Shortest run of one joint-type colour on a ray that votes, pixels:
    /// a single pixel is as likely a blend of the centre with its surroundings.
    pub min_run: u32,
    /// Share of the voting rays the winner needs (SPEC §4.4: a clear majority).
    pub min_share: f64,
    /// Share of all steps past the edge that must land on joint-type
    /// colours: a real ring has its bands close on two sides, a colour
    /// patch in the background that merely touches another has few.
    pub min_joint_step_share: f64,
    /// For markers without joint-type bands (wrist; simple glove): the
    /// share of steps within twice MAXDEPTH past the edge that must land on
    /// the dark glove.
    pub min_glove_share: f64,
    /// A wrist candidate needs another marker within this many of its own
    /// lengths (the wrist to the knuckles is about twice the wrist's width,
    /// to the PIPs three times). Any marker, not only the palm's: with the
    /// palm toward the camera the discs on its back are hidden, and a rule
    /// that asked for them dropped 11 % of the wrists on 640×480 renders.
    pub wrist_context: f64,
    /// ... and must be at least this many times that marker's area.
    pub wrist_min_area_ratio: f64,
    /// Simple glove: other candidates a finger-colour patch needs within
    /// `company_reach` of its lengths, unless it lies that near a patch
    /// that has them (a straight finger's small cap next to its PIP ring).
    /// Chaining raised `detect --bench --glove simple --frames 300` recall
    /// from 97.89 to 98.17 % (wrong labels 0.217 → 0.220 per frame).
    pub min_company: usize,
    pub company_reach: f64,
    /// Simple glove: `min_glove_share` for finger-colour patches. Lower than
    /// the wrist's: a ring has no joint bands, so rays across a finger seen
    /// side-on leave the glove for the background within a few pixels;
    /// `min_company` guards against coloured things in the background.
    pub min_finger_glove_share: f64,
    /// Simple glove: `wrist_context` and `wrist_min_area_ratio` for its
    /// wrist band. Its palm markers are finger-colour discs as large as the
    /// band, and the nearest (the knuckles) lie three to five of the band's
    /// lengths away.
    pub simple_wrist_context: f64,
    pub simple_wrist_min_area_ratio: f64,
    /// The same for three-ring markers, whose bands lie on the glove: a
    /// colour patch in the background has no glove around it. A fingertip
    /// may count only the rays across its one band: its cap ends the finger,
    /// and counted over all rays a quarter of the tips seen (≥ 25 px) fell
    /// short on 640×480 renders.
    pub min_ring_glove_share: f64,
    /// A frame that gives fewer candidates than this is detected once more
    /// after an unsharp mask, and the look that found more kept: blur
    /// blends a ring's narrow bands into one another. Sharpening every
    /// frame lost a tenth of the rings of sharp ones (0: never). The mask
    /// blurs with a Gaussian of σ = 1 px. Gloves with ring codes only.
    pub sharpen_below: usize,
    /// How much of the detail it adds back (1: as much again).
    pub sharpen_amount: f64,
}

impl Default for DetectorConfig {
    fn default() -> Self {
        DetectorConfig {
            seed_radius: 0.05,
            grow_radius: 0.15,
            min_sum: 100,
            glove_max_sum: 150,
            white_min_sum: 480,
            white_grow_min_sum: 400,
            white_radius: 0.06,
            min_area: 10,
            max_area_share: 0.005,
            max_marker_area_share: 0.0015,
            min_seeds: 3,
            rays: 16,
            depth_scale: 1.5,
            min_depth: 3.0,
            max_depth: 30.0,
            min_votes: 3,
            min_run: 1,
            min_share: 0.6,
            min_joint_step_share: 0.12,
            min_glove_share: 0.3,
            min_ring_glove_share: 0.1,
            wrist_context: 3.0,
            wrist_min_area_ratio: 1.5,
            min_company: 2,
            company_reach: 5.0,
            min_finger_glove_share: 0.15,
            simple_wrist_context: 5.0,
            simple_wrist_min_area_ratio: 0.5,
            sharpen_below: 14,
            sharpen_amount: 1.0,
        }
    }
}

/// Why a detector configuration cannot be used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("detector config: {0}")]
pub struct ConfigError(String);

impl DetectorConfig {
    /// Checks ranges that would make the detector meaningless.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let bad = |m: &str| Err(ConfigError(m.to_string()));
        if !(self.seed_radius > 0.0
            && self.seed_radius <= self.grow_radius
            && self.grow_radius < 0.5)
        {
            return bad("need 0 < seed_radius <= grow_radius < 0.5");
        }
        if !(0.0..=10.0).contains(&self.sharpen_amount) {
            return bad("need 0 <= sharpen_amount <= 10");
        }
        if self.min_sum > 765 || self.white_min_sum > 765 {
            return bad("min_sum and white_min_sum are R+G+B sums, at most 765");
        }
        if self.white_grow_min_sum > self.white_min_sum {
            return bad("white_grow_min_sum must not exceed white_min_sum");
        }
        let share_ok = |v: f64| v > 0.0 && v <= 1.0;
        if !(share_ok(self.max_area_share) && share_ok(self.max_marker_area_share)) {
            return bad("max_area_share and max_marker_area_share must be in (0, 1]");
        }
        if !(4..=64).contains(&self.rays) {
            return bad("rays must be between 4 and 64");
        }
        if !(self.depth_scale > 0.0
            && self.min_depth >= 1.0
            && self.max_depth >= self.min_depth
            && self.max_depth <= 1000.0)
        {
            return bad("need depth_scale > 0 and 1 <= min_depth <= max_depth <= 1000");
        }
        let shares = [
            self.min_share,
            self.min_glove_share,
            self.min_ring_glove_share,
            self.min_joint_step_share,
            self.min_finger_glove_share,
        ];
        if shares.iter().any(|s| !(0.0..=1.0).contains(s)) {
            return bad(
                "min_share, min_glove_share, min_ring_glove_share, min_joint_step_share and min_finger_glove_share must be in [0, 1]",
            );
        }
        Ok(())
    }
}

/// One detected marker candidate: the marker as the tracker takes it, and
/// the area of its centre region.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Candidate {
    #[serde(flatten)]
    pub marker: Marker,
    /// Pixels of the centre (finger- or wrist-colour) region.
    pub area: u32,
}

impl Candidate {
    /// This candidate as a tracker observation, its area included.
    pub fn observation(&self) -> Observation {
        Observation {
            area: f64::from(self.area),
            ..self.marker.observation()
        }
    }
}

/// What the ray walk found past a region's edge (for tuning tools).
#[derive(Copy, Clone, Debug, Default, PartialEq, Eq)]
pub struct Votes {
    /// Rays whose longest run of one joint-type colour within MAXDEPTH has
    /// each joint-type colour (MCP, PIP, DIP, tip). Runs, not pixels: where
    /// the centre band blurs into a joint band the mixture can look like a
    /// third palette colour (red + lime ≈ orange, green + orange ≈ lime),
    /// but only for a pixel or so.
    pub joint_type: [u32; 4],
    /// Steps within MAXDEPTH landing on any joint-type colour.
    pub joint_steps: u32,
    /// Per joint type, a bit for each ray that voted for it.
    pub rays: [u64; 4],
    /// Steps within MAXDEPTH.
    pub steps: u32,
    /// Steps within twice MAXDEPTH landing on the dark glove.
    pub glove: u32,
    /// Steps within twice MAXDEPTH.
    pub glove_steps: u32,
    /// Per joint type, `glove` and `glove_steps` of the rays that voted for
    /// it: what lies behind a tip's one band.
    pub glove_behind: [[u32; 2]; 4],
}

/// The marker detector for one glove, with buffers reused across frames.
#[derive(Clone, Debug)]
pub struct Detector {
    glove: Glove,
    config: DetectorConfig,
    classifier: Classifier,
    /// Role of each class code.
    roles: [Role; 128],
    /// Which class codes form candidate regions (finger and wrist colours).
    is_region: [bool; 128],
    rays: Vec<[f64; 2]>,
    labeller: Labeller,
    candidates: Vec<Candidate>,
    /// Long-axis length of each candidate's region, pixels.
    lengths: Vec<f64>,
    keep: Vec<bool>,
    /// The sharpened frame and its buffers, reused.
    sharpened: Sharpened,
    /// The first look's candidates while the second is taken.
    first_look: Vec<Candidate>,
}

/// The unsharp mask and its buffers, reused.
#[derive(Clone, Debug, Default)]
struct Sharpened {
    image: RgbImage,
    /// Rows blurred along x, in sixteenths.
    rows: Vec<u16>,
}

/// The binomial kernel 1 4 6 4 1: a Gaussian of σ = 1 px in integers.
const KERNEL: [u32; 5] = [1, 4, 6, 4, 1];

impl Sharpened {
    /// `image` + `amount` · (`image` − its blur), in `self.image`.
    /// Hand-written in integers over whole rows, which the compiler
    /// vectorises: it runs on every frame that shows few markers, and a
    /// floating-point Gaussian made `track` on 300 frames twice as slow.
    fn run(&mut self, image: &ImageView, amount: f64) {
        let (w, h) = (image.width() as usize, image.height() as usize);
        if (self.image.width, self.image.height) != (image.width(), image.height()) {
            self.image = RgbImage::new(image.width(), image.height());
        }
        let stride = 3 * w;
        for y in 0..h {
            let out = &mut self.image.data[y * stride..(y + 1) * stride];
            match image.format() {
                PixelFormat::Rgb8 => out.copy_from_slice(image.row(y)),
                PixelFormat::Rgba8 => {
                    for (o, px) in out.chunks_exact_mut(3).zip(image.row(y).chunks_exact(4)) {
                        o.copy_from_slice(&px[..3]);
                    }
                }
            }
        }
        self.rows.clear();
        self.rows.resize(stride * h, 0);
        // The pixels two or more from either end (none in a frame under 5 wide).
        let interior = if w >= 5 { 6..stride - 6 } else { 0..0 };
        for (row, blurred) in self
            .image
            .data
            .chunks_exact(stride)
            .zip(self.rows.chunks_exact_mut(stride))
        {
            // The five neighbours along the row, as shifted slices.
            let n = interior.len();
            if n > 0 {
                let taps = [0, 3, 6, 9, 12].map(|at| &row[at..at + n]);
                for (k, b) in blurred[interior.clone()].iter_mut().enumerate() {
                    *b = taps[0][k] as u16
                        + 4 * taps[1][k] as u16
                        + 6 * taps[2][k] as u16
                        + 4 * taps[3][k] as u16
                        + taps[4][k] as u16;
                }
            }
            // The two pixels at each end, their neighbours clamped.
            for i in (0..interior.start).chain(interior.end..stride) {
                let (x, c) = (i / 3, i % 3);
                blurred[i] = KERNEL
                    .iter()
                    .enumerate()
                    .map(|(k, weight)| {
                        let xk = (x + k).saturating_sub(2).min(w - 1);
                        *weight as u16 * row[3 * xk + c] as u16
                    })
                    .sum();
            }
        }
        // Along y, and the detail added back, in 1/256 of a level.
        let gain = (amount * 256.0).round() as i32;
        for y in 0..h {
            let at = |k: usize| {
                let yk = (y + k).saturating_sub(2).min(h - 1);
                &self.rows[yk * stride..(yk + 1) * stride]
            };
            let (r0, r1, r2, r3, r4) = (at(0), at(1), at(2), at(3), at(4));
            let out = &mut self.image.data[y * stride..(y + 1) * stride];
            for (i, v) in out.iter_mut().enumerate() {
                let blur = r0[i] as i32
                    + 4 * r1[i] as i32
                    + 6 * r2[i] as i32
                    + 4 * r3[i] as i32
                    + r4[i] as i32;
                let value = *v as i32;
                let detail = (value << 8) - blur;
                *v = (value + ((gain * detail) >> 16)).clamp(0, 255) as u8;
            }
        }
    }
}

impl Detector {
    /// A detector for `glove` (already validated) with `config`.
    pub fn new(glove: &Glove, config: DetectorConfig) -> Result<Detector, ConfigError> {
        config.validate()?;
        let mut roles = [Role::Unused; 128];
        let mut is_region = [false; 128];
        for (k, role) in glove.roles().into_iter().enumerate() {
            let code = (FIRST_COLOUR as usize) + k;
            roles[code] = role;
            is_region[code] = matches!(role, Role::Wrist | Role::Finger(_));
        }
        let rays = (0..config.rays)
            .map(|i| {
                let a = std::f64::consts::TAU * i as f64 / config.rays as f64;
                [a.cos(), a.sin()]
            })
            .collect();
        Ok(Detector {
            classifier: Classifier::new(glove, &config),
            glove: glove.clone(),
            config,
            roles,
            is_region,
            rays,
            labeller: Labeller::default(),
            candidates: Vec::new(),
            lengths: Vec::new(),
            sharpened: Sharpened::default(),
            first_look: Vec::new(),
            keep: Vec::new(),
        })
    }

    pub fn glove(&self) -> &Glove {
        &self.glove
    }

    pub fn config(&self) -> &DetectorConfig {
        &self.config
    }

    pub fn classifier(&self) -> &Classifier {
        &self.classifier
    }

    /// Classifies and labels a frame, then decodes its regions; a frame
    /// that gives few candidates is looked at again sharpened
    /// ([`DetectorConfig::sharpen_below`]).
    pub fn detect(&mut self, image: &ImageView) -> &[Candidate] {
        let (w, h) = (image.width() as usize, image.height() as usize);
        self.label(image);
        self.decode(w, h);
        // The simple glove's patches carry no bands to blend; a second look
        // only added wrong ones (a simple-glove test tracked 11.2 mm
        // against under 10).
        if self.candidates.len() >= self.config.sharpen_below
            || self.glove.kind == GloveKind::Simple
        {
            return &self.candidates;
        }
        std::mem::swap(&mut self.candidates, &mut self.first_look);
        let mut sharpened = std::mem::take(&mut self.sharpened);
        sharpened.run(image, self.config.sharpen_amount);
        self.label(&sharpened.image.view());
        self.decode(w, h);
        self.sharpened = sharpened;
        let weight = |found: &[Candidate]| -> f64 {
            found.iter().map(|c| c.marker.score.unwrap_or(1.0)).sum()
        };
        if weight(&self.first_look) >= weight(&self.candidates) {
            std::mem::swap(&mut self.candidates, &mut self.first_look);
        }
        &self.candidates
    }

    /// Step one: classes and regions (kept in [`Detector::labeller`]).
    pub fn label(&mut self, image: &ImageView) {
        self.labeller.run(image, &self.classifier, &self.is_region);
    }

    /// The labeller's buffers after [`Detector::label`].
    pub fn labeller(&self) -> &Labeller {
        &self.labeller
    }

    /// Step two: names the regions of the last labelled frame of size `w`×`h`.
    pub fn decode(&mut self, w: usize, h: usize) -> &[Candidate] {
        self.candidates.clear();
        self.lengths.clear();
        let pixels = (w * h) as f64;
        let max_wrist = (self.config.max_area_share * pixels) as u32;
        let max_marker = (self.config.max_marker_area_share * pixels) as u32;
        for k in 0..self.labeller.regions.len() {
            let region = self.labeller.regions[k];
            let is_wrist = self.roles[region.class as usize] == Role::Wrist;
            let max_area = if is_wrist { max_wrist } else { max_marker };
            if region.area < self.config.min_area
                || region.area > max_area
                || region.seeds < self.config.min_seeds
            {
                continue;
            }
            let votes = self.walk_rays(&region, w, h);
            if let Some((joint, finger, score)) = self.name(&region, &votes) {
                self.lengths.push(region.length());
                self.candidates.push(Candidate {
                    marker: Marker {
                        joint,
                        finger,
                        x: region.x,
                        y: region.y,
                        score: Some(score),
                    },
                    area: region.area,
                });
            }
        }
        self.keep_supported();
        &self.candidates
    }

    /// Context rules, judged on the whole frame's candidates at once:
    /// * a white patch is only a wrist band if another marker lies within
    ///   `wrist_context` of its lengths, and the band is larger than that
    ///   marker: the band goes round the wrist, a disc is a few millimetres
    ///   across; of several such patches only the likeliest is kept;
    /// * on the simple glove, whose markers carry no code, a finger-colour
    ///   patch counts only with `min_company` other candidates within
    ///   `company_reach` of its lengths: a glove's markers come in a hand,
    ///   a coloured thing in the background mostly alone.
    fn keep_supported(&mut self) {
        let mut keep = std::mem::take(&mut self.keep);
        keep.clear();
        let simple = self.glove.kind == GloveKind::Simple;
        let (wrist_context, wrist_min_area_ratio) = if simple {
            let c = &self.config;
            (c.simple_wrist_context, c.simple_wrist_min_area_ratio)
        } else {
            (self.config.wrist_context, self.config.wrist_min_area_ratio)
        };
        for (i, c) in self.candidates.iter().enumerate() {
            let length = self.lengths[i];
            let near = |o: &Candidate, reach: f64| {
                (o.marker.x - c.marker.x).hypot(o.marker.y - c.marker.y) <= reach
            };
            let ok = if c.marker.joint == Some(Joint::Wrist) {
                self.candidates.iter().any(|o| {
                    let marker = match o.marker.joint {
                        Some(j) => j != Joint::Wrist,
                        None => o.marker.finger.is_some(),
                    };
                    marker
                        && near(o, wrist_context * length)
                        && c.area as f64 >= wrist_min_area_ratio * o.area as f64
                })
            } else if simple {
                let company = self
                    .candidates
                    .iter()
                    .enumerate()
                    .filter(|(k, o)| *k != i && near(o, self.config.company_reach * length))
                    .count();
                company >= self.config.min_company
            } else {
                true
            };
            keep.push(ok);
        }
        if simple {
            self.keep_chained(&mut keep);
        }
        // A hand has one wrist: of several bands the one with the most glove
        // around it (the others are white things near the hand; keeping
        // only one halved the wrong labels of 1000 bench frames).
        let best_wrist = (0..self.candidates.len())
            .filter(|&i| keep[i] && self.candidates[i].marker.joint == Some(Joint::Wrist))
            .max_by(|&a, &b| {
                let score = |i: usize| self.candidates[i].marker.score.unwrap_or(0.0);
                score(a).total_cmp(&score(b))
            });
        for (i, c) in self.candidates.iter().enumerate() {
            if c.marker.joint == Some(Joint::Wrist) && Some(i) != best_wrist {
                keep[i] = false;
            }
        }
        let mut k = 0;
        self.candidates.retain(|_| {
            k += 1;
            keep[k - 1]
        });
        self.keep = keep;
    }

    /// Simple glove: a finger-colour patch short of company of its own is
    /// kept when it lies within `company_reach` of its lengths of a kept
    /// one. The tip of a straight finger is a small cap whose nearest
    /// markers (its PIP, then its MCP) lie four and eight of its lengths
    /// away: it had only one companion, and the fingertips a frame showed
    /// were dropped.
    fn keep_chained(&self, keep: &mut [bool]) {
        let reach = self.config.company_reach;
        loop {
            let mut grew = false;
            for (i, c) in self.candidates.iter().enumerate() {
                if keep[i] || c.marker.finger.is_none() {
                    continue;
                }
                let length = self.lengths[i];
                let chained = self.candidates.iter().enumerate().any(|(k, o)| {
                    keep[k]
                        && o.marker.finger.is_some()
                        && (o.marker.x - c.marker.x).hypot(o.marker.y - c.marker.y)
                            <= reach * length
                });
                if chained {
                    keep[i] = true;
                    grew = true;
                }
            }
            if !grew {
                return;
            }
        }
    }

    /// Candidates of the last decoded frame.
    pub fn candidates(&self) -> &[Candidate] {
        &self.candidates
    }

    /// SPEC §4.4: from the centroid along each ray, cross the region, then
    /// take up to MAXDEPTH steps and count the joint-type colours they land
    /// on; the walk goes on for another MAXDEPTH counting only the glove,
    /// which lies beyond the joint bands. A ray stops when it leaves the
    /// frame or re-enters the region's own colour.
    pub fn walk_rays(&self, region: &Region, w: usize, h: usize) -> Votes {
        let classes = &self.labeller.classes;
        let depth = (self.config.depth_scale * region.thickness())
            .clamp(self.config.min_depth, self.config.max_depth) as u32;
        let extent = (region.max[0] - region.min[0]) + (region.max[1] - region.min[1]) + 2;
        let mut votes = Votes::default();
        let at = |t: f64, d: &[f64; 2]| -> Option<u8> {
            let x = (region.x + t * d[0]).round();
            let y = (region.y + t * d[1]).round();
            (x >= 0.0 && y >= 0.0 && (x as usize) < w && (y as usize) < h)
                .then(|| classes[y as usize * w + x as usize] & CLASS_MASK)
        };
        for (ray, d) in self.rays.iter().enumerate() {
            let mut t = 0.0;
            let mut inside = 0;
            while inside < extent && at(t, d) == Some(region.class) {
                t += 1.0;
                inside += 1;
            }
            // The ray's vote is the joint type of its longest run of one
            // joint-type colour; counting stops once such a run of at least
            // two pixels has given way to the glove (the next marker's bands
            // lie beyond).
            let (mut run, mut best): ((usize, u32), (usize, u32)) = ((0, 0), (0, 0));
            let mut counting = true;
            let mut glove = [0u32; 2];
            for step in 0..2 * depth {
                let Some(class) = at(t, d) else { break };
                if class == region.class {
                    break;
                }
                glove[1] += 1;
                if class == DARK {
                    glove[0] += 1;
                    if best.1 >= 2 {
                        counting = false;
                    }
                }
                if step < depth && counting {
                    votes.steps += 1;
                    match self.roles[class as usize] {
                        Role::JointType(j) => {
                            votes.joint_steps += 1;
                            run = if run.0 == j && run.1 > 0 {
                                (j, run.1 + 1)
                            } else {
                                (j, 1)
                            };
                            if run.1 > best.1 {
                                best = run;
                            }
                        }
                        _ => run = (0, 0),
                    }
                }
                t += 1.0;
            }
            votes.glove += glove[0];
            votes.glove_steps += glove[1];
            if best.1 >= self.config.min_run {
                votes.joint_type[best.0] += 1;
                votes.rays[best.0] |= 1 << ray;
                let behind = &mut votes.glove_behind[best.0];
                behind[0] += glove[0];
                behind[1] += glove[1];
            }
        }
        votes
    }

    /// The label a region's votes support, or `None` when they are unclear.
    fn name(
        &self,
        region: &Region,
        votes: &Votes,
    ) -> Option<(Option<Joint>, Option<crate::Finger>, f64)> {
        let glove_share = votes.glove as f64 / votes.glove_steps.max(1) as f64;
        match self.roles[region.class as usize] {
            Role::Wrist => (glove_share >= self.config.min_glove_share
                && self.glove.has_marker(Joint::Wrist))
            .then_some((Some(Joint::Wrist), None, glove_share.min(1.0))),
            Role::Finger(finger) if self.glove.kind == GloveKind::Simple => (glove_share
                >= self.config.min_finger_glove_share)
                .then_some((None, Some(finger), glove_share.min(1.0))),
            Role::Finger(finger) => {
                let total: u32 = votes.joint_type.iter().sum();
                let (best, &count) = votes
                    .joint_type
                    .iter()
                    .enumerate()
                    .max_by_key(|(_, c)| **c)?;
                let share = count as f64 / total.max(1) as f64;
                let step_share = votes.joint_steps as f64 / votes.steps.max(1) as f64;
                // A tip's cap ends the finger: only the rays across its one
                // band need find glove beyond it.
                let glove_share = if best == 3 {
                    let [glove, steps] = votes.glove_behind[3];
                    glove_share.max(glove as f64 / steps.max(1) as f64)
                } else {
                    glove_share
                };
                if total < self.config.min_votes
                    || share < self.config.min_share
                    || step_share < self.config.min_joint_step_share
                    || glove_share < self.config.min_ring_glove_share
                {
                    return None;
                }
                // A ring or disc has its joint colour on opposite sides; only
                // a tip has it on one.
                if best != 3 && !opposite(votes.rays[best], self.rays.len()) {
                    return None;
                }
                let joint = finger.joints()[best];
                self.glove
                    .has_marker(joint)
                    .then_some((Some(joint), None, share))
            }
            _ => None,
        }
    }
}

/// Whether two of the rays in `mask` point at least 135° apart.
fn opposite(mask: u64, rays: usize) -> bool {
    let apart = (3 * rays).div_ceil(8);
    (0..rays).any(|i| {
        mask >> i & 1 == 1
            && (0..rays).any(|j| {
                let d = i.abs_diff(j);
                mask >> j & 1 == 1 && d.min(rays - d) >= apart
            })
    })
}

/// One-shot detection for the shells: builds a detector and returns the
/// candidates of one frame. Reuse a [`Detector`] for a stream of frames.
pub fn detect_markers(
    glove: &Glove,
    config: &DetectorConfig,
    image: &ImageView,
) -> Result<Vec<Candidate>, ConfigError> {
    let mut detector = Detector::new(glove, config.clone())?;
    Ok(detector.detect(image).to_vec())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sharpening_leaves_flat_colour_alone_and_steepens_an_edge() {
        let mut image = RgbImage::new(9, 7);
        for (i, px) in image.data.chunks_exact_mut(3).enumerate() {
            let x = i % 9;
            px.copy_from_slice(&if x < 4 { [40, 90, 200] } else { [200, 90, 40] });
        }
        let mut sharpened = Sharpened::default();
        sharpened.run(&image.view(), 1.0);
        let at = |x: usize, y: usize| {
            let i = 3 * (y * 9 + x);
            [0, 1, 2].map(|c| sharpened.image.data[i + c])
        };
        for y in 0..7 {
            assert_eq!(at(0, y), [40, 90, 200], "far from the edge, as it was");
            assert_eq!(at(8, y), [200, 90, 40]);
            // Either side of the edge pushed apart; the flat channel kept.
            assert!(
                at(3, y)[0] < 40 && at(4, y)[0] > 200,
                "{:?} {:?}",
                at(3, y),
                at(4, y)
            );
            assert_eq!(at(3, y)[1], 90);
        }
    }

    #[test]
    fn meaningless_thresholds_are_refused_with_the_rule_they_break() {
        let glove = Glove::unique();
        let refused = |config: DetectorConfig| match Detector::new(&glove, config) {
            Err(e) => e.to_string(),
            Ok(_) => String::from("accepted"),
        };
        let grow_above_seed = refused(DetectorConfig {
            white_grow_min_sum: 500,
            ..DetectorConfig::default()
        });
        assert!(
            grow_above_seed.contains("white_grow_min_sum"),
            "{grow_above_seed}"
        );
        let radii = refused(DetectorConfig {
            seed_radius: 0.2,
            ..DetectorConfig::default()
        });
        assert!(radii.contains("seed_radius"), "{radii}");
        let sharpen = refused(DetectorConfig {
            sharpen_amount: -1.0,
            ..DetectorConfig::default()
        });
        assert!(sharpen.contains("sharpen_amount"), "{sharpen}");
        assert!(Detector::new(&glove, DetectorConfig::default()).is_ok());
    }
}
