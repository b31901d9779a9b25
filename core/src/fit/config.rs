//! Weights and tolerances of the fit. Residuals are in units of marker noise:
//! a marker 1 σ off costs as much as a constraint residual of 1.

use serde::{Deserialize, Serialize};

/// Loss applied to each marker's squared, σ-normalised distance.
#[derive(Copy, Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "kind", deny_unknown_fields)]
pub enum RobustLoss {
    /// Plain least squares. Braces, not a unit variant: serde ignores any
    /// key beside the tag of a unit variant, so a stray `scale` would pass.
    Squared {},
    /// Quadratic up to `scale` σ, linear beyond.
    Huber { scale: f64 },
    /// Logarithmic beyond `scale` σ: a far-off wrong marker barely pulls.
    Cauchy { scale: f64 },
}

impl RobustLoss {
    /// `(ρ(s), ρ'(s))` for a squared residual `s`.
    pub fn apply(self, s: f64) -> (f64, f64) {
        match self {
            RobustLoss::Squared {} => (s, 1.0),
            RobustLoss::Huber { scale } => {
                let k2 = scale * scale;
                if s <= k2 {
                    (s, 1.0)
                } else {
                    let r = s.sqrt();
                    (2.0 * scale * r - k2, scale / r)
                }
            }
            RobustLoss::Cauchy { scale } => {
                let c2 = scale * scale;
                (c2 * (s / c2).ln_1p(), 1.0 / (1.0 + s / c2))
            }
        }
    }
}

/// Weak priors between angles (SPEC §5.1 item 4). They worsen fully seen
/// exact input a little and steady noisy or half-hidden input, so each has
/// its own weight (per radian). The likeness terms are off by default: on
/// rendered frames (0.25, 0.25, 0.5) lowered the error about 6 %, but they
/// slowed the simple glove's tentative fits about twofold.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Stabilisers {
    /// Neighbouring fingers' MCP flexions alike.
    pub mcp_alike: f64,
    /// Neighbouring abductions keep their order (fingers do not cross).
    pub no_crossing: f64,
    /// Each finger's MCP flexion close to its PIP flexion.
    pub mcp_pip: f64,
    /// Neighbouring fingers' PIP flexions alike.
    pub pip_alike: f64,
    /// DIP flexion close to ⅔ of PIP flexion (the common anatomical coupling).
    pub dip_two_thirds_pip: f64,
    /// Pull of a finger that has no marker beyond its MCP toward
    /// [`Self::hidden_curl_target`], and of a thumb with none beyond its CMC
    /// toward [`Self::hidden_thumb_target`]. Its rings go all round a
    /// finger, so one that shows none of them is most likely curled behind
    /// the hand; with only its past to go by it would hold whatever shape it
    /// was last seen in. Marker lists whose markers name only their finger
    /// (the simple glove) are exempt ([`crate::fit::Targets::not_hidden`]):
    /// there the correspondence, not the frame, leaves points empty. The
    /// simple glove's image frames are not.
    pub hidden_curl: f64,
    /// MCP, PIP and DIP flexion (radians) a hidden finger curls toward: a
    /// loose fist, its DIP at about ⅔ of its PIP.
    pub hidden_curl_target: [f64; 3],
    /// CMC flexion, MCP and IP flexion (radians) a hidden thumb folds
    /// toward: over the fingers, as in a fist. Its CMC abduction is left
    /// to the motion term.
    pub hidden_thumb_target: [f64; 3],
}

impl Default for Stabilisers {
    fn default() -> Self {
        Stabilisers {
            mcp_alike: 0.0,
            no_crossing: 2.0,
            mcp_pip: 0.0,
            pip_alike: 0.0,
            dip_two_thirds_pip: 0.5,
            hidden_curl: 5.0,
            hidden_curl_target: [85f64.to_radians(), 100f64.to_radians(), 65f64.to_radians()],
            hidden_thumb_target: [0.0, 50f64.to_radians(), 55f64.to_radians()],
        }
    }
}

/// Everything that tunes one fit.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FitConfig {
    /// Marker position noise, pixels (one standard deviation).
    pub marker_sigma_px: f64,
    /// Loss on marker residuals.
    pub robust_loss: RobustLoss,
    /// Weight of a range-limit violation, per radian outside the range.
    pub limit_weight: f64,
    /// Weight of the PIP/DIP coupling `exp(k·(DIP − PIP)) − 1` (thesis eq. 4.15).
    pub coupling_weight: f64,
    /// Steepness `k` of the coupling, per radian.
    pub coupling_steepness: f64,
    pub stabilisers: Stabilisers,
    /// Iteration cap (thesis: 120).
    pub max_iterations: u32,
    /// Stop when the largest gradient component falls below this.
    pub gradient_tolerance: f64,
    /// Stop when the step's norm falls below this (metres/radians).
    pub step_tolerance: f64,
    /// Stop when an accepted step lowers the cost by less than this fraction.
    pub relative_decrease: f64,
    /// Stop when the cost per marker falls below this (in σ², ½ per unit):
    /// below the noise there is nothing left to explain.
    pub noise_stop: f64,
    /// Initial damping λ of (JᵀJ + λ·diag(JᵀJ)).
    pub initial_damping: f64,
}

impl Default for FitConfig {
    fn default() -> Self {
        FitConfig {
            marker_sigma_px: 1.0,
            robust_loss: RobustLoss::Cauchy { scale: 4.0 },
            limit_weight: 100.0,
            coupling_weight: 0.5,
            coupling_steepness: 3.0,
            stabilisers: Stabilisers::default(),
            max_iterations: 120,
            gradient_tolerance: 1e-9,
            step_tolerance: 1e-5,
            relative_decrease: 1e-4,
            noise_stop: 1e-8,
            initial_damping: 1e-3,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn robust_losses_agree_with_squares_near_zero_and_their_derivatives_are_right() {
        for loss in [
            RobustLoss::Squared {},
            RobustLoss::Huber { scale: 2.0 },
            RobustLoss::Cauchy { scale: 3.0 },
        ] {
            let (r, d) = loss.apply(1e-6);
            assert!((r - 1e-6).abs() < 1e-9 && (d - 1.0).abs() < 1e-6);
            for s in [0.5, 3.9, 4.1, 30.0, 900.0] {
                let h = 1e-6 * s;
                let numeric = (loss.apply(s + h).0 - loss.apply(s - h).0) / (2.0 * h);
                assert!((numeric - loss.apply(s).1).abs() < 1e-6, "{loss:?} at {s}");
            }
        }
        assert!(RobustLoss::Cauchy { scale: 3.0 }.apply(400.0).1 < 0.03);
    }
}
