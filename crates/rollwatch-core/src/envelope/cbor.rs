//! The envelope as CBOR: a versioned wrapper holding the SHA-256 of the vehicle inputs
//! it came from and of its own body; decoding checks format, version, checksum and the
//! canonical encoding, so a tampered or foreign blob is refused.

use alloc::format;
use alloc::string::{String, ToString};
use alloc::vec::Vec;

use core::fmt;

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use crate::model::FirstLift;

use super::*;

/// Identifies rollwatch envelope blobs.
pub const CBOR_FORMAT: &str = "rollwatch.envelope";
/// Bumped whenever the body layout or the physics reading changes.
pub const CBOR_VERSION: u32 = 2;

impl Envelope {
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
