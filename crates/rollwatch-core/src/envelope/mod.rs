//! The rollover envelope: β1(σ) and β2(σ) tabulated on a uniform σ grid over
//! [−180°, 180°], generated once at start-up and then looked up in O(1).
//!
//! The tyre contact points shift toward downhill by w/6, so the limits jump where the
//! downhill side changes, at σ = 0° and ±180°. The table keeps both one-sided limits at
//! those nodes: interpolation inside (0, step) uses the σ → 0⁺ value, never a blend
//! across the jump.
//!
//! Here: the table and its O(1) lookup. `generate`: solving the grid for a configuration
//! (start-up work). `cbor`: the table as a versioned, self-checking blob
//! ([`Envelope::to_cbor`]), so a client can be handed the daemon's table and a tampered
//! blob is refused.

#[cfg(not(any(test, feature = "std")))]
use crate::math::Float as _;
use alloc::string::String;
use alloc::vec::Vec;

use core::fmt;

use serde::{Deserialize, Serialize};

use crate::model::FirstLift;
use crate::model::rigid::PivotCase;
use crate::vehicle::{ImplementState, ModelKind};

mod cbor;
mod family;
mod generate;

pub use cbor::{CBOR_FORMAT, CBOR_VERSION, CborError};
pub use family::{EnvelopeFamily, ImplementEnvelope, KnownState, StateGrid, family_step_deg};
pub use generate::{for_configuration, for_implement, implement_envelopes, solve_limits_cold};

/// Default σ grid step, degrees.
pub const DEFAULT_STEP_DEG: f64 = 0.1;

/// What to generate.
#[derive(Debug, Clone, PartialEq)]
pub struct EnvelopeRequest {
    pub model: ModelKind,
    /// Model A's three-wheel case; ignored by other models.
    pub pivot: PivotCase,
    /// `None`: the bare tractor.
    pub implement: Option<String>,
    /// The implement's live state; `None` (or a rigid implement): as configured, hitch
    /// lowered and payload empty.
    pub state: Option<ImplementState>,
    pub step_deg: f64,
}

/// Why an envelope could not be made.
#[derive(Debug, Clone, PartialEq)]
pub enum EnvelopeError {
    /// The σ step must divide 360° and be in (0, 10].
    BadStep(f64),
    UnknownImplement(String),
    /// The model needs something the configuration does not have.
    Unsupported(String),
    /// No limit angle below 90° (should not happen for a valid vehicle).
    NoLimit {
        sigma_deg: f64,
    },
}

impl fmt::Display for EnvelopeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            EnvelopeError::BadStep(s) => write!(
                f,
                "--step {s}: the σ step must be in (0, 10] degrees and divide 360 evenly"
            ),
            EnvelopeError::UnknownImplement(n) => {
                write!(f, "implement \"{n}\" is not in the configuration")
            }
            EnvelopeError::Unsupported(why) => write!(f, "{why}"),
            EnvelopeError::NoLimit { sigma_deg } => write!(
                f,
                "no first-wheel lift below 90° at σ = {sigma_deg:.2}°: this model has no limit for this vehicle (the stability triangle, for one, never tips forward when the front pivot is above the CG)"
            ),
        }
    }
}

impl core::error::Error for EnvelopeError {}

/// Where an envelope came from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EnvelopeMeta {
    pub vehicle_name: String,
    pub model: ModelKind,
    pub pivot: PivotCase,
    pub implement: Option<String>,
    /// The implement state it was solved at (a stateful implement only); absent from
    /// the blob otherwise, so rigid envelopes' blobs are what they always were.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub state: Option<ImplementState>,
    /// SHA-256 of the inputs (tractor, tyres, implement, model, pivot, step).
    #[serde(with = "serde_bytes")]
    pub input_hash: Vec<u8>,
}

/// Limits at one σ, degrees.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Limits {
    /// First wheel lifts.
    pub beta1_deg: f64,
    /// Second wheel lifts.
    pub beta2_deg: f64,
}

/// One grid node's answer, in degrees.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct NodeLimits {
    pub beta1_deg: f64,
    pub beta2_deg: f64,
    pub first: FirstLift,
}

/// The smallest limit over σ and where it is.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Minimum {
    pub beta_deg: f64,
    pub sigma_deg: f64,
}

/// One-sided limit at a jump node: the value approached from `side` (−1 from below,
/// +1 from above).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
struct OneSided {
    node: u32,
    side: i8,
    limits: NodeLimits,
}

/// Interpolation interval between two nodes: the values at its two ends, each taken
/// from inside the interval (so a jump at a node never leaks into its neighbours).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Segment {
    beta1_deg: [f64; 2],
    beta2_deg: [f64; 2],
}

/// β1/β2 over σ.
#[derive(Debug, Clone, PartialEq)]
pub struct Envelope {
    pub meta: EnvelopeMeta,
    step_deg: f64,
    nodes: Vec<NodeLimits>,
    one_sided: Vec<OneSided>,
    segments: Vec<Segment>,
    min_beta1: Minimum,
    min_beta2: Minimum,
}

impl Envelope {
    /// Builds the lookup table and summary from the solved values.
    fn assemble(
        meta: EnvelopeMeta,
        step_deg: f64,
        nodes: Vec<NodeLimits>,
        one_sided: Vec<OneSided>,
    ) -> Envelope {
        let value_at = |node: usize, side: i8| -> NodeLimits {
            one_sided
                .iter()
                .find(|j| j.node as usize == node && j.side == side)
                .map_or(nodes[node], |j| j.limits)
        };
        let segments: Vec<Segment> = (0..nodes.len() - 1)
            .map(|i| {
                let (a, b) = (value_at(i, 1), value_at(i + 1, -1));
                Segment {
                    beta1_deg: [a.beta1_deg, b.beta1_deg],
                    beta2_deg: [a.beta2_deg, b.beta2_deg],
                }
            })
            .collect();
        let candidates = nodes
            .iter()
            .enumerate()
            .map(|(i, n)| (node_sigma_deg(i, step_deg), *n))
            .chain(
                one_sided
                    .iter()
                    .map(|j| (node_sigma_deg(j.node as usize, step_deg), j.limits)),
            );
        let mut min_beta1 = Minimum {
            beta_deg: f64::INFINITY,
            sigma_deg: 0.0,
        };
        let mut min_beta2 = min_beta1;
        for (s, n) in candidates {
            if n.beta1_deg < min_beta1.beta_deg {
                min_beta1 = Minimum {
                    beta_deg: n.beta1_deg,
                    sigma_deg: s,
                };
            }
            if n.beta2_deg < min_beta2.beta_deg {
                min_beta2 = Minimum {
                    beta_deg: n.beta2_deg,
                    sigma_deg: s,
                };
            }
        }
        Envelope {
            meta,
            step_deg,
            nodes,
            one_sided,
            segments,
            min_beta1,
            min_beta2,
        }
    }

    /// β1 and β2 at any σ (degrees, wrapped), by linear interpolation. O(1), no
    /// allocation. NaN in, NaN out.
    #[inline]
    pub fn limits_at(&self, sigma_deg: f64) -> Limits {
        // σ is nearly always in [−180°, 180°) already: no remainder to take then (the
        // same value: the remainder of a number in [0, 360) is itself).
        let y = sigma_deg + 180.0;
        let y = if (0.0..360.0).contains(&y) {
            y
        } else {
            crate::math::rem_euclid(y, 360.0)
        };
        let x = y / self.step_deg;
        if !x.is_finite() {
            return Limits {
                beta1_deg: f64::NAN,
                beta2_deg: f64::NAN,
            };
        }
        let i = (x as usize).min(self.segments.len() - 1);
        let t = x - i as f64;
        if t == 0.0 {
            let n = &self.nodes[i];
            return Limits {
                beta1_deg: n.beta1_deg,
                beta2_deg: n.beta2_deg,
            };
        }
        let s = &self.segments[i];
        Limits {
            beta1_deg: s.beta1_deg[0] + t * (s.beta1_deg[1] - s.beta1_deg[0]),
            beta2_deg: s.beta2_deg[0] + t * (s.beta2_deg[1] - s.beta2_deg[0]),
        }
    }

    /// The grid step, degrees.
    pub fn step_deg(&self) -> f64 {
        self.step_deg
    }

    /// The grid nodes with their σ, from −180° to +180°.
    pub fn nodes(&self) -> impl Iterator<Item = (f64, &NodeLimits)> + '_ {
        self.nodes
            .iter()
            .enumerate()
            .map(|(i, n)| (node_sigma_deg(i, self.step_deg), n))
    }

    /// The value at a node approached from one side (−1 below, +1 above): differs from
    /// the node itself only at the jumps (σ = 0°, ±180°).
    pub fn one_sided(&self, sigma_deg: f64, side: i8) -> Option<NodeLimits> {
        let node = ((sigma_deg + 180.0) / self.step_deg).round() as u32;
        self.one_sided
            .iter()
            .find(|j| j.node == node && j.side == side)
            .map(|j| j.limits)
    }

    pub fn min_beta1(&self) -> Minimum {
        self.min_beta1
    }

    pub fn min_beta2(&self) -> Minimum {
        self.min_beta2
    }

    /// The input hash as hex, for cache file names and logs.
    pub fn input_hash_hex(&self) -> String {
        hex::encode(&self.meta.input_hash)
    }
}

/// σ of grid node `i`, rounded to 1e-9° so that printed grids read −87.9, not −87.89999….
fn node_sigma_deg(i: usize, step_deg: f64) -> f64 {
    ((-180.0 + i as f64 * step_deg) * 1e9).round() / 1e9
}

/// Whether `step_deg` is a σ step an envelope can be made with (a command line checks
/// it before any work).
pub fn check_step(step_deg: f64) -> Result<(), EnvelopeError> {
    grid_intervals(step_deg).map(|_| ())
}

/// Number of grid intervals for a step that divides 360°.
fn grid_intervals(step_deg: f64) -> Result<usize, EnvelopeError> {
    if !(step_deg > 0.0 && step_deg <= 10.0) {
        return Err(EnvelopeError::BadStep(step_deg));
    }
    let n = (360.0 / step_deg).round();
    if ((n * step_deg) - 360.0).abs() > 1e-9 {
        return Err(EnvelopeError::BadStep(step_deg));
    }
    Ok(n as usize)
}

impl Default for EnvelopeRequest {
    fn default() -> Self {
        EnvelopeRequest {
            model: ModelKind::B,
            pivot: PivotCase::Stop,
            implement: None,
            state: None,
            step_deg: DEFAULT_STEP_DEG,
        }
    }
}
