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
use crate::vehicle::{MassProperties, ModelKind, VehicleConfig};

use super::*;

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
