//! Generation: the models of the request built for the configuration, every σ node
//! solved (warm-started from its neighbour, the grid in fixed chunks, on threads with
//! `std`), the one-sided limits at the jumps, the table assembled. Start-up work, not
//! the frame path.

use alloc::string::ToString;
use alloc::vec::Vec;

use serde::Serialize;
use sha2::{Digest, Sha256};

use crate::model::compliant::CompliantModel;
use crate::model::limit::{crossing_near, first_crossing, is_up};
use crate::model::rigid::{PivotCase, RigidModel};
use crate::model::suspended::SuspendedModel;
use crate::model::triangle::TriangleModel;
use crate::model::{Chassis, FirstLift, LimitModel, Orientation, TyreStiffness, Wheel};
use crate::vehicle::{ImplementState, MassProperties, ModelKind, VehicleConfig};

use super::*;

/// Search range for β: up to just short of a vertical wall.
const BETA_LO_RAD: f64 = 1e-4;
const BETA_HI_RAD: f64 = 89.99 * core::f64::consts::PI / 180.0;
/// Scan step of the cold (unhinted) search.
const SCAN_STEP_RAD: f64 = 0.25 * core::f64::consts::PI / 180.0;
/// Half-width of the warm-start bracket around the neighbour's answer at the default σ
/// step; a coarser step widens it in proportion (the neighbour is
/// further away).
const WARM_DELTA_DEG: f64 = 0.3;
/// Half-width of the bracket around a prediction from a neighbouring implement state.
const PREDICTED_DELTA_RAD: f64 = 0.01 * core::f64::consts::PI / 180.0;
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
        // A state only means something to a stateful implement.
        // (as configured: lowered and empty, said in the meta)
        let state = implement
            .is_some_and(crate::vehicle::Implement::is_stateful)
            .then(|| req.state.unwrap_or(ImplementState::LOWERED_EMPTY));
        let mass = MassProperties::combine_at(
            &cfg.tractor,
            implement,
            state.unwrap_or(ImplementState::LOWERED_EMPTY),
        );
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
            state,
            input_hash: input_hash(cfg, req, implement, state).to_vec(),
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

/// Every implement configuration's limits as the monitor holds them: as
/// [`for_configuration`], a family for each stateful implement.
pub fn implement_envelopes(
    cfg: &VehicleConfig,
    model: ModelKind,
) -> Result<Vec<ImplementEnvelope>, EnvelopeError> {
    core::iter::once(None)
        .chain(cfg.implements.iter().map(|i| Some(i.name.as_str())))
        .map(|implement| ImplementEnvelope::for_implement(cfg, model, implement))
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
        Envelope::generate_seeded(cfg, req, None)
    }

    /// As [`Envelope::generate`], each chunk's σ march started from `seed`'s answer at
    /// its first node (a neighbouring implement state's envelope on the same grid)
    /// instead of a cold scan.
    pub(super) fn generate_seeded(
        cfg: &VehicleConfig,
        req: &EnvelopeRequest,
        seed: Option<&Envelope>,
    ) -> Result<Envelope, EnvelopeError> {
        let n = grid_intervals(req.step_deg)?;
        let (model, meta) = AnyModel::build(cfg, req)?;
        let seed = seed
            .filter(|s| s.nodes.len() == n + 1)
            .map(|s| &s.nodes[..]);
        match &model {
            AnyModel::Rigid(m) => Envelope::tabulate_seeded(m, n, req.step_deg, meta, seed),
            AnyModel::Compliant(m) => Envelope::tabulate_seeded(m, n, req.step_deg, meta, seed),
            AnyModel::Triangle(m) => Envelope::tabulate_seeded(m, n, req.step_deg, meta, seed),
            AnyModel::Suspended(m) => Envelope::tabulate_seeded(m, n, req.step_deg, meta, seed),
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
        Envelope::tabulate_seeded(model, intervals, step_deg, meta, None)
    }

    /// [`Envelope::tabulate`] with each chunk's first node warm-started from `seed`.
    fn tabulate_seeded<M: LimitModel>(
        model: &M,
        intervals: usize,
        step_deg: f64,
        meta: EnvelopeMeta,
        seed: Option<&[NodeLimits]>,
    ) -> Result<Envelope, EnvelopeError> {
        let sigma_deg = |i: usize| node_sigma_deg(i, step_deg);
        let warm_delta_deg = WARM_DELTA_DEG * (step_deg / DEFAULT_STEP_DEG).max(1.0);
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
            let mut hint: Option<NodeLimits> = seed.map(|s| s[lo]);
            let mut out = Vec::with_capacity(hi - lo);
            for i in lo..hi {
                let s = sigma_deg(i);
                let o = Orientation::new(s.to_radians());
                // With a neighbouring state's envelope: this σ step's change there, added
                // to this state's previous node (exact when the two states differ by a
                // constant), which a tight bracket then holds.
                let predicted = match (seed, hint) {
                    (Some(nb), Some(h)) if i > lo && nb[i].first == nb[i - 1].first => {
                        Some(NodeLimits {
                            beta1_deg: h.beta1_deg + (nb[i].beta1_deg - nb[i - 1].beta1_deg),
                            beta2_deg: h.beta2_deg + (nb[i].beta2_deg - nb[i - 1].beta2_deg),
                            first: h.first,
                        })
                    }
                    _ => None,
                };
                let start = hint.as_ref().map_or(Start::Cold, |h| {
                    Start::Near(h, warm_delta_deg * core::f64::consts::PI / 180.0, predicted)
                });
                let mut r = solve_limits(model, &o, start, &mut scratch)
                    .ok_or(EnvelopeError::NoLimit { sigma_deg: s })?;
                if let Some(h) = hint {
                    let slots =
                        (0..probes_per_node).map(|p| (i * probes_per_node + p) % GUARD_ORDER.len());
                    let lower = lower_first_lift(model, &o, &r, slots, &mut probe_scratch)
                        // The warm bracket lost the crossing and the scan found a lower
                        // one: it may have been there for a few nodes already.
                        .or_else(|| (r.beta1_deg < h.beta1_deg - warm_delta_deg).then_some(r));
                    if let Some(lower) = lower {
                        // The march followed a higher branch past the fold where this one
                        // appeared: walk back over those nodes along the lower branch.
                        march_back(model, &sigma_deg, lo, &mut out, lower, warm_delta_deg)?;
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
}

/// SHA-256 over what determines the envelope, CBOR-encoded in a fixed order.
fn input_hash(
    cfg: &VehicleConfig,
    req: &EnvelopeRequest,
    implement: Option<&crate::vehicle::Implement>,
    state: Option<ImplementState>,
) -> [u8; 32] {
    #[derive(Serialize)]
    struct Inputs<'a> {
        format_version: u32,
        tractor: &'a crate::vehicle::Tractor,
        tyres: &'a Option<crate::vehicle::Tyres>,
        #[serde(skip_serializing_if = "Option::is_none")]
        suspension: Option<&'a crate::vehicle::Suspension>,
        implement: Option<&'a crate::vehicle::Implement>,
        #[serde(skip_serializing_if = "Option::is_none")]
        state: Option<ImplementState>,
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
        state,
        model: req.model,
        pivot: req.pivot,
        step_deg: req.step_deg,
    };
    let mut bytes = Vec::new();
    ciborium::into_writer(&inputs, &mut bytes).expect("CBOR encoding into a Vec cannot fail");
    Sha256::digest(&bytes).into()
}

/// One query of [`wheel_group_limits`]: the node's σ, the side it is approached from (0:
/// the node itself), and its solved limits.
pub(super) type GroupQuery = (f64, i8, NodeLimits);

/// The wheel groups that can lift first: the front axle (a front wheel or the pair),
/// the rear left wheel, the rear right wheel.
pub(super) const GROUPS: usize = 3;

/// The groups lifting at β1 for this first lift (the rear pair is both rear wheels).
pub(super) fn groups_lifting(first: FirstLift) -> [bool; GROUPS] {
    match first {
        FirstLift::FrontPair | FirstLift::FrontLeft | FirstLift::FrontRight => [true, false, false],
        FirstLift::RearLeft => [false, true, false],
        FirstLift::RearRight => [false, false, true],
        FirstLift::RearPair => [false, true, true],
    }
}

/// For each query, the slope at which each wheel group would lift, on the four-wheel
/// loads continued past β1 (models A and B compute them without clamping): β1 for the
/// group that lifts first, at most β1 + [`GROUP_SCAN_DEG`] for the others. β1 is
/// the smallest of the three, each smooth in the implement state and in σ, so an
/// envelope family interpolates them apart where its states disagree on which wheel
/// lifts first, instead of blending across the kink.
pub(super) fn wheel_group_limits(
    cfg: &VehicleConfig,
    req: &EnvelopeRequest,
    queries: &[GroupQuery],
) -> Result<Vec<[f64; GROUPS]>, EnvelopeError> {
    let (model, _) = AnyModel::build(cfg, req)?;
    Ok(match &model {
        AnyModel::Rigid(m) => queries.iter().map(|q| group_limits(m, q)).collect(),
        AnyModel::Compliant(m) => queries.iter().map(|q| group_limits(m, q)).collect(),
        AnyModel::Triangle(m) => queries.iter().map(|q| group_limits(m, q)).collect(),
        AnyModel::Suspended(m) => queries.iter().map(|q| group_limits(m, q)).collect(),
    })
}

/// What an envelope family says of a group it did not solve (not the first to lift
/// anywhere near): no lift below 90°.
pub(super) const NO_LIFT_DEG: f64 = 90.0;
/// How far above β1 [`wheel_group_limits`] looks for the other groups' limits.
const GROUP_SCAN_DEG: f64 = 10.0;

fn group_limits<M: LimitModel>(model: &M, &(sigma_deg, side, n): &GroupQuery) -> [f64; GROUPS] {
    let o = if side == 0 {
        Orientation::new(sigma_deg.to_radians())
    } else {
        Orientation::with_side(sigma_deg.to_radians(), f64::from(side))
    };
    let lifting = groups_lifting(n.first);
    let mut scratch = M::Scratch::default();
    let mut out = [NO_LIFT_DEG; GROUPS];
    for g in 0..GROUPS {
        if lifting[g] {
            out[g] = n.beta1_deg;
            continue;
        }
        let mut f = |b: f64| {
            let m = model.first_margin(b, &o, &mut scratch);
            if m.value.is_nan() {
                return f64::NAN;
            }
            let l = m.loads_n;
            match g {
                0 => l[0].min(l[1]),
                1 => l[2],
                _ => l[3],
            }
        };
        // Up at β1 (it did not lift there), so the scan starts there; it ends
        // GROUP_SCAN_DEG above, and a group still down there is given that bound: lower
        // than its true limit, so the safe side, and far above any β1 of the states around.
        let lo = n.beta1_deg.to_radians();
        let hi = (n.beta1_deg + GROUP_SCAN_DEG).min(NO_LIFT_DEG).to_radians();
        out[g] = first_crossing(
            &mut f,
            lo,
            hi.min(BETA_HI_RAD),
            SCAN_STEP_RAD,
            BETA_XTOL_RAD,
        )
        .unwrap_or(hi)
        .to_degrees();
    }
    out
}

/// Where [`solve_limits`] looks for β1.
#[derive(Clone, Copy)]
enum Start<'a> {
    /// A full scan from β = 0.
    Cold,
    /// Within this many radians of the neighbouring σ's answer first, then a full scan;
    /// before both, within [`PREDICTED_DELTA_RAD`] of a prediction if there is one.
    Near(&'a NodeLimits, f64, Option<NodeLimits>),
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
    let delta_rad = match start {
        Start::Near(_, d, _) => d,
        Start::Cold | Start::Below(_) => 0.0,
    };
    let (hint, predicted) = match start {
        Start::Near(h, _, p) => (Some(h), p),
        Start::Cold | Start::Below(_) => (None, None),
    };
    let mut f1 = |b: f64| model.first_margin(b, o, scratch).value;
    let scan_to = |f1: &mut dyn FnMut(f64) -> f64, hi: f64| {
        first_crossing(f1, BETA_LO_RAD, hi, SCAN_STEP_RAD, BETA_XTOL_RAD)
    };
    let beta1 = match start {
        Start::Near(h, delta_rad, _) => predicted
            .and_then(|p| {
                crossing_near(
                    &mut f1,
                    p.beta1_deg.to_radians(),
                    PREDICTED_DELTA_RAD,
                    BETA_LO_RAD,
                    BETA_HI_RAD,
                    BETA_XTOL_RAD,
                )
            })
            .or_else(|| {
                crossing_near(
                    &mut f1,
                    h.beta1_deg.to_radians(),
                    delta_rad,
                    BETA_LO_RAD,
                    BETA_HI_RAD,
                    BETA_XTOL_RAD,
                )
            }),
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
                .and(predicted.filter(|p| p.first == first))
                .and_then(|p| {
                    crossing_near(
                        &mut f2,
                        p.beta2_deg.to_radians().max(lo),
                        PREDICTED_DELTA_RAD,
                        lo,
                        BETA_HI_RAD,
                        BETA_XTOL_RAD,
                    )
                })
                .or_else(|| {
                    stands
                        .then_some(())
                        .and(hint.filter(|h| h.first == first))
                        .and_then(|h| {
                            crossing_near(
                                &mut f2,
                                h.beta2_deg.to_radians().max(lo),
                                delta_rad,
                                lo,
                                BETA_HI_RAD,
                                BETA_XTOL_RAD,
                            )
                        })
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
    warm_delta_deg: f64,
) -> Result<(), EnvelopeError> {
    let mut scratch = M::Scratch::default();
    let mut hint = lower;
    for (j, node) in solved.iter_mut().enumerate().rev() {
        let s = sigma_deg(first_node + j);
        let back = solve_limits(
            model,
            &Orientation::new(s.to_radians()),
            Start::Near(&hint, warm_delta_deg * core::f64::consts::PI / 180.0, None),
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
            estimator: Default::default(),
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
