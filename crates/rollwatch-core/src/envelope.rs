//! The rollover envelope: β1(σ) and β2(σ) tabulated on a uniform σ grid over
//! [−180°, 180°], generated once at start-up and then looked up in O(1).
//!
//! The tyre contact points shift toward downhill by w/6, so the limits jump where the
//! downhill side changes, at σ = 0° and ±180°. The table keeps both one-sided limits at
//! those nodes: interpolation inside (0, step) uses the σ → 0⁺ value, never a blend
//! across the jump.
//!
//! The envelope travels as CBOR ([`Envelope::to_cbor`]): a versioned wrapper holding the
//! SHA-256 of the vehicle inputs it came from and of its own body, so a cache can be
//! matched to a configuration and a tampered blob is refused.

#[cfg(not(any(test, feature = "std")))]
use crate::math::Float as _;
use alloc::format;
use alloc::string::{String, ToString};
use alloc::vec::Vec;

use core::fmt;

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use crate::model::compliant::CompliantModel;
use crate::model::limit::{crossing_near, first_crossing, is_up};
use crate::model::rigid::{PivotCase, RigidModel};
use crate::model::suspended::SuspendedModel;
use crate::model::triangle::TriangleModel;
use crate::model::{Chassis, FirstLift, LimitModel, Orientation, TyreStiffness, Wheel};
use crate::vehicle::{MassProperties, ModelKind, VehicleConfig};

/// Default σ grid step, degrees.
pub const DEFAULT_STEP_DEG: f64 = 0.1;
/// Identifies rollwatch envelope blobs.
pub const CBOR_FORMAT: &str = "rollwatch.envelope";
/// Bumped whenever the body layout or the physics reading changes.
pub const CBOR_VERSION: u32 = 2;

/// Search range for β: up to just short of a vertical wall.
const BETA_LO_RAD: f64 = 1e-4;
const BETA_HI_RAD: f64 = 89.99 * core::f64::consts::PI / 180.0;
/// Scan step of the cold (unhinted) search.
const SCAN_STEP_RAD: f64 = 0.25 * core::f64::consts::PI / 180.0;
/// Half-width of the warm-start bracket around the neighbour's answer.
const WARM_DELTA_DEG: f64 = 0.3;
const WARM_DELTA_RAD: f64 = WARM_DELTA_DEG * core::f64::consts::PI / 180.0;
/// β tolerance: far below what matters, tight enough for 1e-6° symmetry.
const BETA_XTOL_RAD: f64 = 1e-11;
/// The first-lift guard probes the margin at this many places below the warm β1, in
/// turn from node to node (bit-reversed, so a few nodes already spread them out).
const GUARD_ORDER: [u8; 8] = [0, 4, 2, 6, 1, 5, 3, 7];
/// A full sweep of the guard's probes covers at most this much σ, whatever the grid step
/// (one probe per node at 0.1°, all eight at every node from 0.8°).
const GUARD_SWEEP_DEG: f64 = 0.8;
/// Two β1 closer than this are the same answer (the solver's tolerance is 6e-10°).
const SAME_BETA_DEG: f64 = 1e-7;
/// The grid is split into this many chunks, each solved with its own warm start and on
/// its own thread where there are cores. Fixed, so results do not depend on the machine.
const CHUNKS: usize = 2;

/// What to generate.
#[derive(Debug, Clone, PartialEq)]
pub struct EnvelopeRequest {
    pub model: ModelKind,
    /// Model A's three-wheel case; ignored by other models.
    pub pivot: PivotCase,
    /// `None`: the bare tractor.
    pub implement: Option<String>,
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

/// Any of the models, behind one type for the generator.
enum AnyModel {
    Rigid(RigidModel),
    Compliant(CompliantModel),
    Triangle(TriangleModel),
    Suspended(SuspendedModel),
}

impl AnyModel {
    /// The model the request names, for the tractor with the requested implement.
    fn build(
        cfg: &VehicleConfig,
        req: &EnvelopeRequest,
    ) -> Result<(AnyModel, EnvelopeMeta), EnvelopeError> {
        let implement = match &req.implement {
            None => None,
            Some(name) => Some(
                cfg.implement(name)
                    .ok_or_else(|| EnvelopeError::UnknownImplement(name.clone()))?,
            ),
        };
        let mass = MassProperties::combine(&cfg.tractor, implement);
        let chassis = Chassis::new(&cfg.tractor, &mass);
        let model = match req.model {
            ModelKind::A => AnyModel::Rigid(RigidModel::new(chassis, req.pivot)),
            ModelKind::B => {
                let tyres = cfg.tyres.as_ref().ok_or_else(|| {
                    EnvelopeError::Unsupported(
                        "model B needs the [tyres] table in the configuration".into(),
                    )
                })?;
                AnyModel::Compliant(CompliantModel::new(chassis, TyreStiffness::from(tyres)))
            }
            ModelKind::Triangle => AnyModel::Triangle(TriangleModel::new(chassis)),
            ModelKind::C => {
                let tyres = cfg.tyres.as_ref().ok_or_else(|| {
                    EnvelopeError::Unsupported(
                        "model C needs the [tyres] table in the configuration".into(),
                    )
                })?;
                let suspension = cfg.suspension.as_ref().ok_or_else(|| {
                    EnvelopeError::Unsupported(
                        "model C needs the [suspension] table in the configuration".into(),
                    )
                })?;
                AnyModel::Suspended(SuspendedModel::for_vehicle(
                    &cfg.tractor,
                    tyres,
                    suspension,
                    &mass,
                ))
            }
        };
        let meta = EnvelopeMeta {
            vehicle_name: cfg.name.clone(),
            model: req.model,
            pivot: req.pivot,
            implement: req.implement.clone(),
            input_hash: input_hash(cfg, req, implement).to_vec(),
        };
        Ok((model, meta))
    }
}

/// Every envelope a configuration needs, generated (never read from disk: a limit that
/// came from a file could have been planted): the bare tractor first, then each
/// `[[implement]]` in order — the index the monitor, the status and the control use.
pub fn for_configuration(
    cfg: &VehicleConfig,
    model: ModelKind,
) -> Result<Vec<Envelope>, EnvelopeError> {
    core::iter::once(None)
        .chain(cfg.implements.iter().map(|i| Some(i.name.as_str())))
        .map(|implement| for_implement(cfg, model, implement))
        .collect()
}

/// The envelope of one implement (`None`: the bare tractor), exactly as
/// [`for_configuration`] generates it.
pub fn for_implement(
    cfg: &VehicleConfig,
    model: ModelKind,
    implement: Option<&str>,
) -> Result<Envelope, EnvelopeError> {
    Envelope::generate(
        cfg,
        &EnvelopeRequest {
            model,
            pivot: PivotCase::Stop,
            implement: implement.map(str::to_string),
            ..EnvelopeRequest::default()
        },
    )
}

impl Envelope {
    /// Generates the envelope the request describes for this configuration.
    pub fn generate(cfg: &VehicleConfig, req: &EnvelopeRequest) -> Result<Envelope, EnvelopeError> {
        let n = grid_intervals(req.step_deg)?;
        let (model, meta) = AnyModel::build(cfg, req)?;
        match &model {
            AnyModel::Rigid(m) => Envelope::tabulate(m, n, req.step_deg, meta),
            AnyModel::Compliant(m) => Envelope::tabulate(m, n, req.step_deg, meta),
            AnyModel::Triangle(m) => Envelope::tabulate(m, n, req.step_deg, meta),
            AnyModel::Suspended(m) => Envelope::tabulate(m, n, req.step_deg, meta),
        }
    }

    /// The input hash an envelope of this request would carry, without generating it
    /// (the cache key).
    pub fn expected_input_hash(
        cfg: &VehicleConfig,
        req: &EnvelopeRequest,
    ) -> Result<Vec<u8>, EnvelopeError> {
        grid_intervals(req.step_deg)?;
        Ok(AnyModel::build(cfg, req)?.1.input_hash)
    }

    /// The limits at one σ by a full scan from β = 0, with no warm start: the slow
    /// reference the generator is checked against.
    pub fn solve_cold(
        cfg: &VehicleConfig,
        req: &EnvelopeRequest,
        sigma_deg: f64,
    ) -> Result<NodeLimits, EnvelopeError> {
        let (model, _) = AnyModel::build(cfg, req)?;
        let o = Orientation::new(sigma_deg.to_radians());
        match &model {
            AnyModel::Rigid(m) => solve_limits_cold(m, &o),
            AnyModel::Compliant(m) => solve_limits_cold(m, &o),
            AnyModel::Triangle(m) => solve_limits_cold(m, &o),
            AnyModel::Suspended(m) => solve_limits_cold(m, &o),
        }
        .ok_or(EnvelopeError::NoLimit { sigma_deg })
    }

    /// Solves every node of the grid (warm-started from its neighbour) and the one-sided
    /// limits at the jumps.
    pub fn tabulate<M: LimitModel>(
        model: &M,
        intervals: usize,
        step_deg: f64,
        meta: EnvelopeMeta,
    ) -> Result<Envelope, EnvelopeError> {
        let sigma_deg = |i: usize| node_sigma_deg(i, step_deg);
        let count = intervals + 1;
        let bounds: Vec<usize> = (0..=CHUNKS).map(|c| c * count / CHUNKS).collect();
        let sweep_nodes =
            ((GUARD_SWEEP_DEG / step_deg).round() as usize).clamp(1, GUARD_ORDER.len());
        let probes_per_node = GUARD_ORDER.len().div_ceil(sweep_nodes);
        let solve_range = |lo: usize, hi: usize| -> Result<Vec<NodeLimits>, EnvelopeError> {
            let mut scratch = M::Scratch::default();
            // One per probe place, so each probe is warm-started from the same place eight
            // nodes back.
            let mut probe_scratch: [M::Scratch; GUARD_ORDER.len()] = Default::default();
            let mut hint: Option<NodeLimits> = None;
            let mut out = Vec::with_capacity(hi - lo);
            for i in lo..hi {
                let s = sigma_deg(i);
                let o = Orientation::new(s.to_radians());
                let start = hint.as_ref().map_or(Start::Cold, Start::Near);
                let mut r = solve_limits(model, &o, start, &mut scratch)
                    .ok_or(EnvelopeError::NoLimit { sigma_deg: s })?;
                if let Some(h) = hint {
                    let slots =
                        (0..probes_per_node).map(|p| (i * probes_per_node + p) % GUARD_ORDER.len());
                    let lower = lower_first_lift(model, &o, &r, slots, &mut probe_scratch)
                        // The warm bracket lost the crossing and the scan found a lower
                        // one: it may have been there for a few nodes already.
                        .or_else(|| (r.beta1_deg < h.beta1_deg - WARM_DELTA_DEG).then_some(r));
                    if let Some(lower) = lower {
                        // The march followed a higher branch past the fold where this one
                        // appeared: walk back over those nodes along the lower branch.
                        march_back(model, &sigma_deg, lo, &mut out, lower)?;
                        r = lower;
                    }
                }
                hint = Some(r);
                out.push(r);
            }
            Ok(out)
        };
        #[cfg(feature = "std")]
        let chunks: Vec<Result<Vec<NodeLimits>, EnvelopeError>> = std::thread::scope(|scope| {
            let handles: Vec<_> = bounds
                .windows(2)
                .skip(1)
                .map(|w| {
                    let (lo, hi) = (w[0], w[1]);
                    scope.spawn(move || solve_range(lo, hi))
                })
                .collect();
            let mut all = vec![solve_range(bounds[0], bounds[1])];
            all.extend(
                handles
                    .into_iter()
                    .map(|h| h.join().expect("envelope worker panicked")),
            );
            all
        });
        // No threads: the same chunks, one after the other (the same table).
        #[cfg(not(feature = "std"))]
        let chunks: Vec<Result<Vec<NodeLimits>, EnvelopeError>> =
            bounds.windows(2).map(|w| solve_range(w[0], w[1])).collect();
        let mut nodes = Vec::with_capacity(count);
        for c in chunks {
            nodes.extend(c?);
        }

        // One-sided limits where sign(sin σ) changes: σ = −180 (from above), 0 (both
        // sides), +180 (from below).
        let mut one_sided = Vec::new();
        let mut jump = |node: usize, side: i8| -> Result<(), EnvelopeError> {
            let s = sigma_deg(node);
            let o = Orientation::with_side(s.to_radians(), f64::from(side));
            let mut scratch = M::Scratch::default();
            let limits = solve_limits(model, &o, Start::Cold, &mut scratch)
                .ok_or(EnvelopeError::NoLimit { sigma_deg: s })?;
            one_sided.push(OneSided {
                node: node as u32,
                side,
                limits,
            });
            Ok(())
        };
        jump(0, -1)?;
        if intervals % 2 == 0 {
            jump(intervals / 2, -1)?;
            jump(intervals / 2, 1)?;
        }
        jump(intervals, 1)?;

        Ok(Envelope::assemble(meta, step_deg, nodes, one_sided))
    }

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
        let x = crate::math::rem_euclid(sigma_deg + 180.0, 360.0) / self.step_deg;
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

    /// Encodes the envelope as a versioned, self-checking CBOR blob.
    pub fn to_cbor(&self) -> Vec<u8> {
        let body = CborBody {
            meta: self.meta.clone(),
            step_deg: self.step_deg,
            beta1_deg: self.nodes.iter().map(|n| n.beta1_deg).collect(),
            beta2_deg: self.nodes.iter().map(|n| n.beta2_deg).collect(),
            first_lift: self
                .nodes
                .iter()
                .map(|n| first_lift_code(n.first))
                .collect(),
            one_sided: self.one_sided.clone(),
        };
        let mut body_bytes = Vec::new();
        ciborium::into_writer(&body, &mut body_bytes)
            .expect("CBOR encoding into a Vec cannot fail");
        let file = CborFile {
            format: CBOR_FORMAT.to_string(),
            version: CBOR_VERSION,
            input_hash: self.meta.input_hash.clone(),
            body_sha256: Sha256::digest(&body_bytes).to_vec(),
            body: body_bytes,
        };
        let mut out = Vec::new();
        ciborium::into_writer(&file, &mut out).expect("CBOR encoding into a Vec cannot fail");
        out
    }

    /// Decodes and checks a blob made by [`Envelope::to_cbor`]: format, version, body
    /// checksum, and that every value is a plausible limit angle.
    pub fn from_cbor(bytes: &[u8]) -> Result<Envelope, CborError> {
        let file: CborFile =
            ciborium::from_reader(bytes).map_err(|e| CborError::Malformed(e.to_string()))?;
        if file.format != CBOR_FORMAT {
            return Err(CborError::NotAnEnvelope(file.format));
        }
        if file.version != CBOR_VERSION {
            return Err(CborError::WrongVersion {
                found: file.version,
                expected: CBOR_VERSION,
            });
        }
        if Sha256::digest(&file.body).as_slice() != file.body_sha256.as_slice() {
            return Err(CborError::ChecksumMismatch);
        }
        let body: CborBody = ciborium::from_reader(file.body.as_slice())
            .map_err(|e| CborError::Malformed(e.to_string()))?;
        if body.meta.input_hash != file.input_hash {
            return Err(CborError::Invalid(
                "input hash of wrapper and body differ".into(),
            ));
        }
        let intervals = grid_intervals(body.step_deg)
            .map_err(|_| CborError::Invalid(format!("step {}", body.step_deg)))?;
        let count = intervals + 1;
        if body.beta1_deg.len() != count
            || body.beta2_deg.len() != count
            || body.first_lift.len() != count
        {
            return Err(CborError::Invalid(format!(
                "{count} grid nodes expected for step {}°",
                body.step_deg
            )));
        }
        let plausible = |b: f64| b.is_finite() && b > 0.0 && b < 90.0;
        let mut nodes = Vec::with_capacity(count);
        for i in 0..count {
            let first = first_lift_from_code(body.first_lift[i])
                .ok_or_else(|| CborError::Invalid(format!("node {i}: unknown first-lift code")))?;
            let (b1, b2) = (body.beta1_deg[i], body.beta2_deg[i]);
            if !plausible(b1) || !plausible(b2) {
                return Err(CborError::Invalid(format!(
                    "node {i}: β1 {b1}, β2 {b2} not in (0°, 90°)"
                )));
            }
            nodes.push(NodeLimits {
                beta1_deg: b1,
                beta2_deg: b2,
                first,
            });
        }
        for j in &body.one_sided {
            let ok = (j.node as usize) < count
                && (j.side == -1 || j.side == 1)
                && plausible(j.limits.beta1_deg)
                && plausible(j.limits.beta2_deg);
            if !ok {
                return Err(CborError::Invalid(format!(
                    "one-sided limit at node {}",
                    j.node
                )));
            }
        }
        let env = Envelope::assemble(body.meta, body.step_deg, nodes, body.one_sided);
        // Only the exact bytes we write are accepted: CBOR admits other encodings of the
        // same values (semantic tags, longer length forms), and a blob that is not ours
        // byte for byte has been through something we do not know (found by cargo-fuzz:
        // a tag inserted before the input hash was decoded as if absent).
        if env.to_cbor() != bytes {
            return Err(CborError::Invalid(
                "not in rollwatch's canonical encoding".into(),
            ));
        }
        Ok(env)
    }
}

/// Why a CBOR blob was refused.
#[derive(Debug, Clone, PartialEq)]
pub enum CborError {
    Malformed(String),
    NotAnEnvelope(String),
    WrongVersion { found: u32, expected: u32 },
    ChecksumMismatch,
    Invalid(String),
}

impl fmt::Display for CborError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            CborError::Malformed(e) => write!(f, "not valid envelope CBOR: {e}"),
            CborError::NotAnEnvelope(fmt) => {
                write!(f, "not a rollwatch envelope (format \"{fmt}\")")
            }
            CborError::WrongVersion { found, expected } => write!(
                f,
                "envelope format version {found}, this rollwatch reads version {expected}"
            ),
            CborError::ChecksumMismatch => {
                write!(
                    f,
                    "envelope body checksum mismatch: the blob was altered or damaged"
                )
            }
            CborError::Invalid(why) => write!(f, "envelope content is invalid: {why}"),
        }
    }
}

impl core::error::Error for CborError {}

#[derive(Serialize, Deserialize)]
struct CborFile {
    format: String,
    version: u32,
    #[serde(with = "serde_bytes")]
    input_hash: Vec<u8>,
    #[serde(with = "serde_bytes")]
    body_sha256: Vec<u8>,
    #[serde(with = "serde_bytes")]
    body: Vec<u8>,
}

#[derive(Serialize, Deserialize)]
struct CborBody {
    meta: EnvelopeMeta,
    step_deg: f64,
    beta1_deg: Vec<f64>,
    beta2_deg: Vec<f64>,
    /// 0 front pair, 1 FL, 2 FR, 3 RL, 4 RR, 5 rear pair.
    #[serde(with = "serde_bytes")]
    first_lift: Vec<u8>,
    one_sided: Vec<OneSided>,
}

fn first_lift_code(f: FirstLift) -> u8 {
    match f {
        FirstLift::FrontPair => 0,
        FirstLift::FrontLeft => 1,
        FirstLift::FrontRight => 2,
        FirstLift::RearLeft => 3,
        FirstLift::RearRight => 4,
        FirstLift::RearPair => 5,
    }
}

fn first_lift_from_code(c: u8) -> Option<FirstLift> {
    Some(match c {
        0 => FirstLift::FrontPair,
        1 => FirstLift::FrontLeft,
        2 => FirstLift::FrontRight,
        3 => FirstLift::RearLeft,
        4 => FirstLift::RearRight,
        5 => FirstLift::RearPair,
        _ => return None,
    })
}

/// σ of grid node `i`, rounded to 1e-9° so that printed grids read −87.9, not −87.89999….
fn node_sigma_deg(i: usize, step_deg: f64) -> f64 {
    ((-180.0 + i as f64 * step_deg) * 1e9).round() / 1e9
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

/// SHA-256 over what determines the envelope, CBOR-encoded in a fixed order.
fn input_hash(
    cfg: &VehicleConfig,
    req: &EnvelopeRequest,
    implement: Option<&crate::vehicle::Implement>,
) -> [u8; 32] {
    #[derive(Serialize)]
    struct Inputs<'a> {
        format_version: u32,
        tractor: &'a crate::vehicle::Tractor,
        tyres: &'a Option<crate::vehicle::Tyres>,
        #[serde(skip_serializing_if = "Option::is_none")]
        suspension: Option<&'a crate::vehicle::Suspension>,
        implement: Option<&'a crate::vehicle::Implement>,
        model: ModelKind,
        pivot: PivotCase,
        step_deg: f64,
    }
    let inputs = Inputs {
        format_version: CBOR_VERSION,
        tractor: &cfg.tractor,
        tyres: &cfg.tyres,
        // Only model C reads it: other models' cache keys do not change with it.
        suspension: cfg
            .suspension
            .as_ref()
            .filter(|_| req.model == ModelKind::C),
        implement,
        model: req.model,
        pivot: req.pivot,
        step_deg: req.step_deg,
    };
    let mut bytes = Vec::new();
    ciborium::into_writer(&inputs, &mut bytes).expect("CBOR encoding into a Vec cannot fail");
    Sha256::digest(&bytes).into()
}

/// Where [`solve_limits`] looks for β1.
#[derive(Clone, Copy)]
enum Start<'a> {
    /// A full scan from β = 0.
    Cold,
    /// Near the neighbouring σ's answer first, then a full scan.
    Near(&'a NodeLimits),
    /// A scan from β = 0 up to this β (rad), where a wheel is known to be off the ground.
    Below(f64),
}

/// β1, β2 and the first lifted wheel at one orientation. With a hint (the neighbouring
/// σ's answer) each limit is first sought in a narrow bracket around it; without one, or
/// when the bracket does not hold a crossing, by a full scan from β = 0.
fn solve_limits<M: LimitModel>(
    model: &M,
    o: &Orientation,
    start: Start<'_>,
    scratch: &mut M::Scratch,
) -> Option<NodeLimits> {
    let hint = match start {
        Start::Near(h) => Some(h),
        Start::Cold | Start::Below(_) => None,
    };
    let mut f1 = |b: f64| model.first_margin(b, o, scratch).value;
    let scan_to = |f1: &mut dyn FnMut(f64) -> f64, hi: f64| {
        first_crossing(f1, BETA_LO_RAD, hi, SCAN_STEP_RAD, BETA_XTOL_RAD)
    };
    let beta1 = match start {
        Start::Near(h) => crossing_near(
            &mut f1,
            h.beta1_deg.to_radians(),
            WARM_DELTA_RAD,
            BETA_LO_RAD,
            BETA_HI_RAD,
            BETA_XTOL_RAD,
        ),
        Start::Below(hi) => scan_to(&mut f1, hi),
        Start::Cold => None,
    }
    .or_else(|| scan_to(&mut f1, BETA_HI_RAD))?;

    let at_limit = model.first_margin(beta1, o, scratch);
    let first = first_lift_of(&at_limit.loads_n, at_limit.wheel);

    let beta2 = match first.lifted_rear() {
        Some(lifted) if model.has_second_limit() => {
            let lo = if model.second_limit_above_first() {
                beta1
            } else {
                BETA_LO_RAD
            };
            let mut f2 = |b: f64| model.second_margin(b, o, lifted, scratch).value;
            // Where the three-wheel state only exists above β1 and does not stand just
            // above it, the tractor goes over as the first wheel lifts.
            let stands = !model.second_limit_above_first() || is_up(f2(lo + BETA_XTOL_RAD));
            stands
                .then_some(())
                .and(hint.filter(|h| h.first == first))
                .and_then(|h| {
                    crossing_near(
                        &mut f2,
                        h.beta2_deg.to_radians().max(lo),
                        WARM_DELTA_RAD,
                        lo,
                        BETA_HI_RAD,
                        BETA_XTOL_RAD,
                    )
                })
                .or_else(|| {
                    stands
                        .then(|| {
                            first_crossing(&mut f2, lo, BETA_HI_RAD, SCAN_STEP_RAD, BETA_XTOL_RAD)
                        })
                        .flatten()
                })
                // No three-wheel equilibrium at all: the tractor goes over as soon as the
                // first wheel lifts.
                .unwrap_or(beta1)
        }
        _ => beta1,
    };
    Some(NodeLimits {
        beta1_deg: beta1.to_degrees(),
        beta2_deg: beta2.to_degrees(),
        first,
    })
}

/// Names the wheel that lifts at β1. A wheel whose axle partner is (nearly) unloaded too
/// is a pair: the pivoting front axle lifts both together (zone I); the rear pair goes
/// together when the tractor pitches forward.
fn first_lift_of(loads_n: &[f64; 4], wheel: Wheel) -> FirstLift {
    let total: f64 = loads_n.iter().map(|f| f.abs()).sum();
    let vanishing = |w: Wheel| loads_n[w.index()].abs() <= 1e-4 * total;
    match wheel {
        Wheel::FrontLeft | Wheel::FrontRight
            if vanishing(Wheel::FrontLeft) && vanishing(Wheel::FrontRight) =>
        {
            FirstLift::FrontPair
        }
        Wheel::FrontLeft => FirstLift::FrontLeft,
        Wheel::FrontRight => FirstLift::FrontRight,
        Wheel::RearLeft | Wheel::RearRight
            if vanishing(Wheel::RearLeft) && vanishing(Wheel::RearRight) =>
        {
            FirstLift::RearPair
        }
        Wheel::RearLeft => FirstLift::RearLeft,
        Wheel::RearRight => FirstLift::RearRight,
    }
}

/// The cold path only (a full scan at every σ), for checking the warm-started generator.
pub fn solve_limits_cold<M: LimitModel>(model: &M, o: &Orientation) -> Option<NodeLimits> {
    solve_limits(model, o, Start::Cold, &mut M::Scratch::default())
}

/// The first-lift guard of the σ march. A warm start follows one crossing of the margin;
/// where the margin is not monotone in β (a suspension whose roll stop takes load back,
/// say) a second, lower crossing can appear at a fold in σ while the march stays on the
/// higher one, and β1 would be too high — the unsafe side. So at every warm node the
/// margin is probed at some of eight places below β1 (`slots`; a full sweep every
/// [`GUARD_SWEEP_DEG`] of σ); a wheel found off the ground there means a lower first
/// lift, which a scan up to that probe then finds. Returns it when it is lower than
/// `warm`. A dip narrower than the probes' spacing (β1/8) for the whole march is not seen
/// (the cold scan's own resolution is 0.25°).
fn lower_first_lift<M: LimitModel>(
    model: &M,
    o: &Orientation,
    warm: &NodeLimits,
    slots: impl Iterator<Item = usize>,
    probe_scratch: &mut [M::Scratch; GUARD_ORDER.len()],
) -> Option<NodeLimits> {
    let beta1 = warm.beta1_deg.to_radians();
    let places = GUARD_ORDER.len() as f64;
    let lifted = slots.into_iter().find_map(|slot| {
        let k = f64::from(GUARD_ORDER[slot]);
        let probe = BETA_LO_RAD + (k + 0.5) / places * (beta1 - BETA_LO_RAD);
        // Each place has its own scratch: warm-started from the same place a sweep ago.
        let v = model.first_margin(probe, o, &mut probe_scratch[slot]).value;
        (!is_up(v)).then_some(probe)
    })?;
    solve_limits(model, o, Start::Below(lifted), &mut M::Scratch::default())
        .filter(|lower| lower.beta1_deg < warm.beta1_deg - SAME_BETA_DEG)
}

/// After the guard found a lower first lift at the node after `solved`, re-solves the
/// nodes before it backwards along that lower branch, keeping each answer that is lower,
/// until the branch ends (its fold) or meets what the march found.
fn march_back<M: LimitModel>(
    model: &M,
    sigma_deg: &impl Fn(usize) -> f64,
    first_node: usize,
    solved: &mut [NodeLimits],
    lower: NodeLimits,
) -> Result<(), EnvelopeError> {
    let mut scratch = M::Scratch::default();
    let mut hint = lower;
    for (j, node) in solved.iter_mut().enumerate().rev() {
        let s = sigma_deg(first_node + j);
        let back = solve_limits(
            model,
            &Orientation::new(s.to_radians()),
            Start::Near(&hint),
            &mut scratch,
        )
        .ok_or(EnvelopeError::NoLimit { sigma_deg: s })?;
        if back.beta1_deg >= node.beta1_deg - SAME_BETA_DEG {
            break;
        }
        *node = back;
        hint = back;
    }
    Ok(())
}

impl Default for EnvelopeRequest {
    fn default() -> Self {
        EnvelopeRequest {
            model: ModelKind::B,
            pivot: PivotCase::Stop,
            implement: None,
            step_deg: DEFAULT_STEP_DEG,
        }
    }
}

#[cfg(test)]
mod tests {
    //! The generator as the core builds it in either configuration: with `std` on two
    //! threads, without it (`cargo test -p rollwatch-core --no-default-features`, as CI
    //! runs it) the same chunks one after the other. Both must give the paper's numbers.
    use super::*;
    use crate::daemon_settings::DaemonSettings;
    use crate::vehicle::tests::paper_tractor;

    fn paper() -> VehicleConfig {
        VehicleConfig {
            name: "paper tractor".into(),
            model: ModelKind::A,
            tractor: paper_tractor(),
            tyres: None,
            suspension: None,
            implements: Vec::new(),
            active_implement: None,
            sensors: Vec::new(),
            layouts: Vec::new(),
            daemon: DaemonSettings::default(),
        }
    }

    #[test]
    fn the_generator_gives_the_papers_model_a_minimum_in_this_configuration() {
        let e = for_implement(&paper(), ModelKind::A, None).unwrap();
        let m = e.min_beta1();
        assert!((m.beta_deg - 30.8).abs() < 0.2, "min β1 {}", m.beta_deg);
        assert!(
            (m.sigma_deg.abs() - 105.0).abs() < 1.5,
            "at σ {}",
            m.sigma_deg
        );
        // The table is whole and symmetric (the tractor is): both chunks were solved.
        for s in [-170.0, -105.0, -30.0] {
            let (a, b) = (e.limits_at(s), e.limits_at(-s));
            assert!(
                (a.beta1_deg - b.beta1_deg).abs() < 1e-6,
                "σ {s}: {a:?} {b:?}"
            );
        }
    }
}
