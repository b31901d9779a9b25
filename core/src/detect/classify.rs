//! Colour classification by chromaticity (SPEC §4.2).
//!
//! A pixel's class code is one byte: [`BACKGROUND`], [`DARK`] (too dark for a
//! reliable chromaticity: the glove or shadow), or `FIRST_COLOUR + k` for
//! palette colour k, with [`SEED`] set when it lies within the seed radius.
//!
//! The hot path is one load: a 64³ cube over RGB (256 KB) holds the class of
//! each 4×4×4 cell, intensity rules included. It is built from the
//! chromaticity path, which avoids the division and the palette loop with a
//! table of `BINS / (R+G+B)` in fixed point and a `(BINS+1)²` grid of
//! chromaticity cells; the direct float version is the reference. Measured
//! by `glovetrack detect --bench`: cube 0.37 ms, chromaticity grid 1.1 ms,
//! direct 11 ms per 640×480 frame.

use super::DetectorConfig;
use super::glove::{Glove, Role, chroma_distance, chromaticity};

/// Not a marker colour.
pub const BACKGROUND: u8 = 0;
/// Too dark to classify: glove, shadow.
pub const DARK: u8 = 1;
/// Code of palette colour 0; colour k is `FIRST_COLOUR + k`.
pub const FIRST_COLOUR: u8 = 2;
/// Set on pixels within the seed radius of their colour.
pub const SEED: u8 = 0x80;
/// Mask that removes [`SEED`].
pub const CLASS_MASK: u8 = 0x7f;

/// Chromaticity cells per unit along r and g.
const BINS: u32 = 256;
const SHIFT: u32 = 16;

/// Palette colours by chromaticity, with the intensity rules for the achromatic one.
#[derive(Clone, Debug)]
pub struct Classifier {
    /// `(BINS << SHIFT) / sum` for every R+G+B sum (0 for sums below the dark limit).
    reciprocal: Vec<u32>,
    /// Class code per chromaticity cell, `(BINS + 1)²` entries, r major.
    grid: Vec<u8>,
    /// Class code per RGB cell of 4×4×4 values, intensity rules included.
    cube: Vec<u8>,
    /// Chromaticity of each classified colour (`None`: not in use).
    chroma: Vec<Option<[f64; 2]>>,
    /// Code of the achromatic (wrist) colour, if any.
    achromatic: Option<u8>,
    min_sum: u32,
    glove_max_sum: u32,
    white_min_sum: u32,
    white_grow_min_sum: u32,
    seed_radius: f64,
    grow_radius: f64,
    white_radius: f64,
}

impl Classifier {
    /// Builds the tables for a glove's palette and the config's radii.
    pub fn new(glove: &Glove, config: &DetectorConfig) -> Classifier {
        let roles = glove.roles();
        let chroma: Vec<Option<[f64; 2]>> = glove
            .palette
            .iter()
            .zip(&roles)
            .map(|(c, r)| (*r != Role::Unused).then(|| chromaticity(c.rgb)))
            .collect();
        let achromatic = glove.colour_of(Role::Wrist).map(|k| FIRST_COLOUR + k as u8);
        let min_sum = config.min_sum.max(1);
        let reciprocal = (0..=765u32)
            .map(|s| if s < min_sum { 0 } else { (BINS << SHIFT) / s })
            .collect();
        let mut c = Classifier {
            reciprocal,
            grid: Vec::new(),
            cube: Vec::new(),
            chroma,
            achromatic,
            min_sum,
            glove_max_sum: config.glove_max_sum,
            white_min_sum: config.white_min_sum,
            white_grow_min_sum: config.white_grow_min_sum,
            seed_radius: config.seed_radius,
            grow_radius: config.grow_radius,
            white_radius: config.white_radius,
        };
        let n = BINS + 1;
        c.grid = (0..n * n)
            .map(|i| {
                let (r, g) = ((i / n) as f64 / BINS as f64, (i % n) as f64 / BINS as f64);
                if r + g > 1.0 + 1.0 / BINS as f64 {
                    BACKGROUND
                } else {
                    c.nearest([r, g])
                }
            })
            .collect();
        c.cube = (0..1u32 << 18)
            .map(|i| {
                let [r, g, b] =
                    [i >> 12, (i >> 6) & 63, i & 63].map(|v| (4 * v + 2).min(255) as u8);
                c.classify(r, g, b)
            })
            .collect();
        c
    }

    /// Class code of one pixel from the 64³ RGB cube: one load, but the
    /// intensity thresholds blur by ±6 in R+G+B.
    #[inline(always)]
    pub fn classify_cube(&self, r: u8, g: u8, b: u8) -> u8 {
        self.cube[((r as usize >> 2) << 12) | ((g as usize >> 2) << 6) | (b as usize >> 2)]
    }

    /// Class code of a chromaticity, ignoring intensity.
    fn nearest(&self, q: [f64; 2]) -> u8 {
        let mut best = (f64::INFINITY, BACKGROUND);
        for (k, c) in self.chroma.iter().enumerate() {
            if let Some(c) = c {
                let d = chroma_distance(q, *c);
                if d < best.0 {
                    best = (d, FIRST_COLOUR + k as u8);
                }
            }
        }
        match best {
            (d, code) if Some(code) == self.achromatic && d >= self.white_radius => BACKGROUND,
            (d, code) if d < self.seed_radius => code | SEED,
            (d, code) if d < self.grow_radius => code,
            _ => BACKGROUND,
        }
    }

    /// The achromatic colour seeds only when bright and grows only when
    /// fairly bright; dim pixels of no colour are the glove (its highlights
    /// lift it above `min_sum`).
    #[inline(always)]
    fn intensity_rule(&self, code: u8, sum: u32) -> u8 {
        let class = code & CLASS_MASK;
        let white = Some(class) == self.achromatic;
        if (white || class == BACKGROUND) && sum < self.glove_max_sum {
            DARK
        } else if white && sum < self.white_grow_min_sum {
            BACKGROUND
        } else if white && sum < self.white_min_sum {
            class
        } else {
            code
        }
    }

    /// Class code of one pixel through the lookup tables.
    #[inline(always)]
    pub fn classify(&self, r: u8, g: u8, b: u8) -> u8 {
        let sum = r as u32 + g as u32 + b as u32;
        if sum < self.min_sum {
            return DARK;
        }
        let inv = self.reciprocal[sum as usize];
        let half = 1 << (SHIFT - 1);
        let cr = (r as u32 * inv + half) >> SHIFT;
        let cg = (g as u32 * inv + half) >> SHIFT;
        let code = self.grid[(cr * (BINS + 1) + cg) as usize];
        self.intensity_rule(code, sum)
    }

    /// Class code of one pixel computed directly in floating point (the reference).
    pub fn classify_direct(&self, r: u8, g: u8, b: u8) -> u8 {
        let sum = r as u32 + g as u32 + b as u32;
        if sum < self.min_sum {
            return DARK;
        }
        self.intensity_rule(self.nearest(chromaticity([r, g, b])), sum)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    #[test]
    fn every_palette_colour_classifies_as_itself_with_a_seed() {
        let glove = Glove::unique();
        let c = Classifier::new(&glove, &DetectorConfig::default());
        for (k, colour) in glove.palette.iter().enumerate() {
            let [r, g, b] = colour.rgb;
            assert_eq!(
                c.classify(r, g, b),
                (FIRST_COLOUR + k as u8) | SEED,
                "{}",
                colour.name
            );
            // Half the brightness keeps the class (white turns grey).
            if colour.name != "white" {
                assert_eq!(
                    c.classify(r / 2, g / 2, b / 2) & CLASS_MASK,
                    FIRST_COLOUR + k as u8,
                    "{}",
                    colour.name
                );
            }
        }
        assert_eq!(c.classify(20, 20, 20), DARK);
        // Mid grey can grow the white band but not seed it; darker grey is background.
        let white = FIRST_COLOUR + glove.colour_index("white").unwrap() as u8;
        assert_eq!(c.classify(140, 140, 140), white);
        assert_eq!(c.classify(90, 90, 90), BACKGROUND);
    }

    #[test]
    fn the_cube_agrees_with_the_direct_computation_on_most_random_pixels() {
        let c = Classifier::new(&Glove::unique(), &DetectorConfig::default());
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(4);
        let n = 200_000;
        let same = (0..n)
            .filter(|_| {
                let [r, g, b] = [rng.random::<u8>(), rng.random::<u8>(), rng.random::<u8>()];
                c.classify_cube(r, g, b) & CLASS_MASK == c.classify_direct(r, g, b) & CLASS_MASK
            })
            .count();
        // A 4×4×4 cell moves chromaticity by up to ~0.02 at R+G+B = 100.
        assert!(same as f64 > 0.95 * n as f64, "{same} of {n}");
    }

    #[test]
    fn the_lookup_agrees_with_the_direct_computation_on_random_pixels() {
        let c = Classifier::new(&Glove::unique(), &DetectorConfig::default());
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let (mut same_class, mut same_code, n) = (0, 0, 200_000);
        for _ in 0..n {
            let [r, g, b] = [rng.random::<u8>(), rng.random::<u8>(), rng.random::<u8>()];
            let (a, d) = (c.classify(r, g, b), c.classify_direct(r, g, b));
            same_code += (a == d) as usize;
            same_class += (a & CLASS_MASK == d & CLASS_MASK) as usize;
        }
        // Only pixels within half a cell (0.002) of a radius boundary may differ.
        assert!(same_class as f64 > 0.98 * n as f64, "{same_class} of {n}");
        assert!(same_code as f64 > 0.97 * n as f64, "{same_code} of {n}");
    }
}
