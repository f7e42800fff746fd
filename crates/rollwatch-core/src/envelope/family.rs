//! The envelope family of a stateful implement: one [`Envelope`] per state of a grid
//! over hitch position × payload fill, solved at start-up, and looked up at the live
//! (σ, h, f) in O(1) by bilinear interpolation between the four envelopes around the
//! state. While the hitch or the fill is unknown, the lookup takes the minimum over
//! that dimension instead (precomputed per σ node, so still O(1)): an unknown state is
//! the worst state.
//!
//! Interpolating between grid states errs by the curvature of β1 in the state, which is
//! small on this grid (the CG moves by a few centimetres a hitch step): the family test
//! bounds it against direct solves (|Δ| ≤ 0.1°, never more than 0.05° above).

use alloc::vec::Vec;

use super::generate::{GROUPS, GroupQuery, NO_LIFT_DEG, groups_lifting, wheel_group_limits};
use super::{
    Envelope, EnvelopeError, EnvelopeRequest, Limits, Minimum, NodeLimits, OneSided, node_sigma_deg,
};
use crate::model::FirstLift;
use crate::model::rigid::PivotCase;
use crate::vehicle::{HitchSide, Implement, ImplementState, ModelKind, VehicleConfig};

/// The state grid: `hitch_nodes` positions from 0 to 100 % (1: the implement has no
/// hitch) × `fill_nodes` fills from 0 to 100 % (1: no payload).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StateGrid {
    pub hitch_nodes: usize,
    pub fill_nodes: usize,
}

/// The σ step of a family's members, degrees: coarser than a single envelope's (55
/// envelopes instead of one; the accuracy test bounds the cost of it), except for model
/// C, whose limit folds in σ where a wider warm bracket can follow the higher branch.
pub fn family_step_deg(model: ModelKind) -> f64 {
    match model {
        ModelKind::C => super::DEFAULT_STEP_DEG,
        _ => 0.25,
    }
}

impl StateGrid {
    /// The daemon's grid for an implement: hitch every 20 % (the CG rises in proportion,
    /// β1 bends little with it: the lookup is as close to a direct solve as on a 10 %
    /// grid, tests/it/envelope_family.rs), fill every 25 % (12.5 % for model C, whose
    /// limit has kinks in the fill that a coarser grid steps over), on the dimensions it
    /// has.
    pub fn for_implement(implement: &Implement, model: ModelKind) -> StateGrid {
        StateGrid {
            hitch_nodes: if implement.lift.is_some() { 6 } else { 1 },
            fill_nodes: match (implement.payload.is_some(), model) {
                (false, _) => 1,
                (true, ModelKind::C) => 9,
                (true, _) => 5,
            },
        }
    }

    /// The state of grid node (i, j).
    pub fn state(&self, i: usize, j: usize) -> ImplementState {
        let pct = |k: usize, n: usize| {
            if n > 1 {
                100.0 * k as f64 / (n - 1) as f64
            } else {
                0.0
            }
        };
        ImplementState {
            hitch_pct: pct(i, self.hitch_nodes),
            fill_pct: pct(j, self.fill_nodes),
        }
    }

    pub fn len(&self) -> usize {
        self.hitch_nodes * self.fill_nodes
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// What the monitor knows of an implement's state: each part `None` while unknown.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct KnownState {
    pub hitch_pct: Option<f64>,
    pub fill_pct: Option<f64>,
}

/// One end of a σ interval of one member: the limit of each wheel group and β2.
#[derive(Debug, Clone, Copy, PartialEq)]
struct End {
    /// β at which the front axle, the rear left and the rear right wheel lift, then β2,
    /// deg: [`NO_LIFT_DEG`] for a group that is not the first to lift anywhere near this
    /// state and σ (only the first is solved there).
    v: [f32; 4],
    first: FirstLift,
}

/// The nearest `f32` at or below `x`: stored limits may only err on the safe side.
fn f32_down(x: f64) -> f32 {
    let y = x as f32;
    if f64::from(y) > x && y > 0.0 {
        f32::from_bits(y.to_bits() - 1)
    } else {
        y
    }
}

/// Envelopes over a grid of implement states, with the minima for unknown states.
#[derive(Debug, Clone, PartialEq)]
pub struct EnvelopeFamily {
    grid: StateGrid,
    /// Between grid states take the lowest of the states around, not their blend: for
    /// model C, whose suspension makes the limit fold in the state, so that a blend can
    /// lie above the direct solve (docs/models.md).
    lowest_of_corners: bool,
    step_deg: f64,
    /// 1 / `step_deg`: a lookup multiplies (exact for the steps of two's powers).
    per_step: f64,
    /// σ intervals of every member's grid.
    segments: usize,
    /// Member `m`'s node `k` at `k * members + m` (σ-major: a lookup's four members are
    /// neighbours in memory); member `i * fill_nodes + j`.
    nodes: Vec<End>,
    /// Member `m`'s interval `k` (its two ends, each taken from inside it, as in
    /// [`Envelope`]) at `k * members + m`.
    intervals: Vec<[End; 2]>,
    /// Each member's smallest β1 and β2 over σ.
    member_minima: Vec<(Minimum, Minimum)>,
    /// Per hitch node, the minimum over the fills (the fill unknown).
    min_over_fill: Vec<Envelope>,
    /// Per fill node, the minimum over the hitch positions (the hitch unknown).
    min_over_hitch: Vec<Envelope>,
    /// The minimum over every state (both unknown).
    min_all: Envelope,
}

/// Where a percentage falls on a uniform grid of `n` nodes over 0–100 %: the lower
/// node and the weight of the upper one. Out-of-range values are clamped, NaN is 0 %
/// (the caller passes known states only).
#[inline(always)]
fn cell(pct: f64, n: usize) -> (usize, f64) {
    if n < 2 {
        return (0, 0.0);
    }
    let x = pct.clamp(0.0, 100.0) * ((n - 1) as f64 * 0.01);
    let x = if x.is_nan() { 0.0 } else { x };
    // Through i32 (one instruction each way; usize ↔ f64 takes several on x86-64).
    let i = (x as i32).min(n as i32 - 2);
    (i as usize, x - f64::from(i))
}

#[inline]
fn lerp(a: f64, b: f64, t: f64) -> f64 {
    if t == 0.0 { a } else { a + t * (b - a) }
}

#[inline]
fn lerp_limits(a: Limits, b: Limits, t: f64) -> Limits {
    Limits {
        beta1_deg: lerp(a.beta1_deg, b.beta1_deg, t),
        beta2_deg: lerp(a.beta2_deg, b.beta2_deg, t),
    }
}

/// The four members around a known state and their bilinear weights.
#[derive(Clone, Copy)]
struct Corners {
    members: [usize; 4],
    weights: [f64; 4],
}

impl EnvelopeFamily {
    /// The family the daemon uses for a stateful implement: [`StateGrid::for_implement`]
    /// at [`family_step_deg`].
    pub fn for_implement(
        cfg: &VehicleConfig,
        model: ModelKind,
        implement: &str,
    ) -> Result<EnvelopeFamily, EnvelopeError> {
        let imp = cfg
            .implement(implement)
            .ok_or_else(|| EnvelopeError::UnknownImplement(implement.into()))?;
        let grid = StateGrid::for_implement(imp, model);
        EnvelopeFamily::generate(cfg, model, implement, grid, family_step_deg(model))
    }

    /// Solves every state of `grid` for the implement named `implement`, each state's σ
    /// march started from its neighbour's solution (the state before it on the grid),
    /// then each axle's own limit where neighbouring states disagree on which axle
    /// lifts first.
    pub fn generate(
        cfg: &VehicleConfig,
        model: ModelKind,
        implement: &str,
        grid: StateGrid,
        step_deg: f64,
    ) -> Result<EnvelopeFamily, EnvelopeError> {
        let imp = cfg
            .implement(implement)
            .ok_or_else(|| EnvelopeError::UnknownImplement(implement.into()))?;
        if !imp.is_stateful() || grid.is_empty() {
            return Err(EnvelopeError::Unsupported(alloc::format!(
                "implement \"{implement}\" has no hitch and no payload: it has one envelope, not a family"
            )));
        }
        let request = |i: usize, j: usize| EnvelopeRequest {
            model,
            pivot: PivotCase::Stop,
            implement: Some(implement.into()),
            state: Some(grid.state(i, j)),
            step_deg,
        };
        let mut members: Vec<Envelope> = Vec::with_capacity(grid.len());
        for i in 0..grid.hitch_nodes {
            for j in 0..grid.fill_nodes {
                // The neighbour: the previous fill at this hitch node, else the previous
                // hitch node's first fill.
                let seed = match (i, j) {
                    (_, j) if j > 0 => Some(&members[i * grid.fill_nodes + j - 1]),
                    (i, _) if i > 0 => Some(&members[(i - 1) * grid.fill_nodes]),
                    _ => None,
                };
                let e = Envelope::generate_seeded(cfg, &request(i, j), seed)?;
                members.push(e);
            }
        }
        let lowest_of_corners = model == ModelKind::C;
        let others = if lowest_of_corners {
            alloc::vec![Vec::new(); members.len()]
        } else {
            group_limits_where_mixed(&members, grid, |m, queries| {
                wheel_group_limits(
                    cfg,
                    &request(m / grid.fill_nodes, m % grid.fill_nodes),
                    queries,
                )
            })?
        };
        let mut family = EnvelopeFamily::assemble(grid, &members, &others);
        family.lowest_of_corners = lowest_of_corners;
        Ok(family)
    }

    /// The family of solved members (`i * fill_nodes + j`) and, per member, every wheel
    /// group's limit at the (node, side) keys where they were computed.
    fn assemble(
        grid: StateGrid,
        members: &[Envelope],
        others: &[Vec<GroupLimitsAt>],
    ) -> EnvelopeFamily {
        let first = &members[0];
        let segments = first.segments.len();
        let end_of = |n: NodeLimits, groups: Option<[f64; GROUPS]>| {
            let lifting = groups_lifting(n.first);
            let groups = groups.unwrap_or_else(|| {
                core::array::from_fn(|g| if lifting[g] { n.beta1_deg } else { NO_LIFT_DEG })
            });
            End {
                v: [
                    f32_down(groups[0]),
                    f32_down(groups[1]),
                    f32_down(groups[2]),
                    f32_down(n.beta2_deg),
                ],
                first: n.first,
            }
        };
        let count = members.len();
        let mut nodes = Vec::with_capacity(count * (segments + 1));
        let mut intervals = Vec::with_capacity(count * segments);
        let mut by_member: Vec<(Vec<End>, Vec<[End; 2]>)> = Vec::with_capacity(count);
        for (m, e) in members.iter().enumerate() {
            let other = |k: usize, side: i8| {
                others[m]
                    .iter()
                    .find(|&&(kk, ss, _)| kk == k && ss == side)
                    .map(|&(_, _, v)| v)
            };
            let at = |k: usize, side: i8| -> End {
                match e
                    .one_sided
                    .iter()
                    .find(|o| o.node as usize == k && o.side == side)
                {
                    Some(o) => end_of(o.limits, other(k, side)),
                    None => end_of(e.nodes[k], other(k, 0)),
                }
            };
            by_member.push((
                (0..=segments)
                    .map(|k| end_of(e.nodes[k], other(k, 0)))
                    .collect(),
                (0..segments).map(|k| [at(k, 1), at(k + 1, -1)]).collect(),
            ));
        }
        // σ-major: the members around a state sit next to each other for one σ.
        for k in 0..=segments {
            nodes.extend(by_member.iter().map(|(n, _)| n[k]));
        }
        for k in 0..segments {
            intervals.extend(by_member.iter().map(|(_, i)| i[k]));
        }
        let at = |i: usize, j: usize| &members[i * grid.fill_nodes + j];
        let min_over_fill = (0..grid.hitch_nodes)
            .map(|i| Envelope::pointwise_min((0..grid.fill_nodes).map(|j| at(i, j))))
            .collect();
        let min_over_hitch = (0..grid.fill_nodes)
            .map(|j| Envelope::pointwise_min((0..grid.hitch_nodes).map(|i| at(i, j))))
            .collect();
        EnvelopeFamily {
            grid,
            lowest_of_corners: false,
            step_deg: first.step_deg,
            per_step: 1.0 / first.step_deg,
            segments,
            nodes,
            intervals,
            member_minima: members.iter().map(|e| (e.min_beta1, e.min_beta2)).collect(),
            min_over_fill,
            min_over_hitch,
            min_all: Envelope::pointwise_min(members.iter()),
        }
    }

    pub fn grid(&self) -> StateGrid {
        self.grid
    }

    /// The σ step of its members, degrees.
    pub fn step_deg(&self) -> f64 {
        self.step_deg
    }

    /// The smallest β1 and β2 over σ at grid node (i, j).
    pub fn member_minima(&self, i: usize, j: usize) -> (Minimum, Minimum) {
        self.member_minima[i * self.grid.fill_nodes + j]
    }

    /// The minimum over every state: the envelope of a wholly unknown state.
    pub fn min_envelope(&self) -> &Envelope {
        &self.min_all
    }

    /// A dimension the implement does not have is known (at 0 %); otherwise as given.
    #[inline(always)]
    fn known(&self, s: KnownState) -> KnownState {
        KnownState {
            hitch_pct: if self.grid.hitch_nodes > 1 {
                s.hitch_pct.filter(|h| !h.is_nan())
            } else {
                Some(0.0)
            },
            fill_pct: if self.grid.fill_nodes > 1 {
                s.fill_pct.filter(|f| !f.is_nan())
            } else {
                Some(0.0)
            },
        }
    }

    #[inline(always)]
    fn corners(&self, h: f64, f: f64) -> Corners {
        let g = self.grid;
        let (i, th) = cell(h, g.hitch_nodes);
        let (j, tf) = cell(f, g.fill_nodes);
        let (i1, j1) = (
            (i + 1).min(g.hitch_nodes - 1),
            (j + 1).min(g.fill_nodes - 1),
        );
        let m = |i: usize, j: usize| i * g.fill_nodes + j;
        Corners {
            members: [m(i, j), m(i, j1), m(i1, j), m(i1, j1)],
            weights: [
                (1.0 - th) * (1.0 - tf),
                (1.0 - th) * tf,
                th * (1.0 - tf),
                th * tf,
            ],
        }
    }

    /// The σ interval and the position in it, as [`Envelope::limits_at`] finds them;
    /// `None` for a σ that is not a number.
    #[inline]
    fn sigma_place(&self, sigma_deg: f64) -> Option<(usize, f64)> {
        // σ is nearly always in [−180°, 180°) already: no remainder to take then.
        let y = sigma_deg + 180.0;
        let y = if (0.0..360.0).contains(&y) {
            y
        } else {
            crate::math::rem_euclid(y, 360.0)
        };
        let x = y * self.per_step;
        if !x.is_finite() {
            return None;
        }
        // Through i32, as `cell` (x is finite and at most 360 / step here).
        let k = (x as i32).min(self.segments as i32 - 1);
        Some((k as usize, x - f64::from(k)))
    }

    /// β1 (the lower of the two axles' blended limits) and β2 at the corners' blend:
    /// `ends(m)` gives member m's two ends of the σ interval and `t` the place in it.
    #[inline(always)]
    fn blend(&self, c: &Corners, t: f64, ends: impl Fn(usize) -> [End; 2]) -> Limits {
        let e = [
            ends(c.members[0]),
            ends(c.members[1]),
            ends(c.members[2]),
            ends(c.members[3]),
        ];
        self.blend_ends([&e[0], &e[1], &e[2], &e[3]], &c.weights, t)
    }

    /// [`EnvelopeFamily::blend`] inside σ interval `seg`, reading the table in place.
    #[inline(always)]
    fn blend_interval(&self, c: &Corners, seg: usize, t: f64) -> Limits {
        let row = &self.intervals[seg * self.grid.len()..(seg + 1) * self.grid.len()];
        let e = [
            &row[c.members[0]],
            &row[c.members[1]],
            &row[c.members[2]],
            &row[c.members[3]],
        ];
        self.blend_ends(e, &c.weights, t)
    }

    /// [`EnvelopeFamily::blend`] of the four corners' interval ends, by reference.
    #[inline(always)]
    fn blend_ends(&self, e: [&[End; 2]; 4], w: &[f64; 4], t: f64) -> Limits {
        // Each wheel group and β2 at σ for each corner, then the corners' weighted sum.
        // (Finite values: a + 0·(b − a) is a, so no branch for t = 0.)
        let mut acc = [0.0f64; 4];
        for k in 0..4 {
            let (a, b) = (&e[k][0].v, &e[k][1].v);
            for q in 0..4 {
                let (a, b) = (f64::from(a[q]), f64::from(b[q]));
                acc[q] += w[k] * (a + t * (b - a));
            }
        }
        let beta1 = if self.lowest_of_corners {
            self.lowest_corner(&e, w, t)
        } else {
            acc[0].min(acc[1]).min(acc[2])
        };
        // β2 jumps where the first lift changes (to β1 when the front pair goes first):
        // blended only between states that agree on it (weight > 0), else the lowest.
        // Branch-free: the corner of most weight names the first lift; any other with
        // weight that disagrees at either end makes them differ.
        let lead = if w[0] >= 0.25 {
            0
        } else if w[1] >= w[2] && w[1] >= w[3] {
            1
        } else if w[2] >= w[3] {
            2
        } else {
            3
        };
        let first = e[lead][0].first as u8;
        let mut differ = false;
        for k in 0..4 {
            let ends_differ = (e[k][0].first as u8 != first) | (e[k][1].first as u8 != first);
            differ |= (w[k] > 0.0) & ends_differ;
        }
        let same_first = !differ;
        let beta2 = if same_first {
            acc[3]
        } else {
            self.lowest_beta2(&e, w, beta1)
        };
        Limits {
            beta1_deg: beta1,
            beta2_deg: beta2,
        }
    }

    /// β2 where the states around disagree on the first lift: the lowest of theirs.
    #[cold]
    fn lowest_beta2(&self, e: &[&[End; 2]; 4], weights: &[f64; 4], beta1: f64) -> f64 {
        let mut lowest = beta1;
        for (corner, &w) in e.iter().zip(weights) {
            if w > 0.0 {
                lowest = lowest.min(f64::from(corner[0].v[3].min(corner[1].v[3])));
            }
        }
        lowest
    }

    /// Model C's rule: the lowest wheel-group limit of the states around (weight > 0),
    /// each at σ.
    #[cold]
    fn lowest_corner(&self, e: &[&[End; 2]; 4], weights: &[f64; 4], t: f64) -> f64 {
        let mut lowest = f64::INFINITY;
        for (corner, &w) in e.iter().zip(weights) {
            if w > 0.0 {
                for q in 0..GROUPS {
                    let v = lerp(f64::from(corner[0].v[q]), f64::from(corner[1].v[q]), t);
                    lowest = lowest.min(v);
                }
            }
        }
        lowest
    }

    /// β1 and β2 at σ for what is known of the state. O(1), no allocation: the four
    /// states around it blended (each axle apart) when both are known; two minima over
    /// the unknown dimension blended when one is; the overall minimum when neither.
    #[inline]
    pub fn limits_at(&self, sigma_deg: f64, state: KnownState) -> Limits {
        let k = self.known(state);
        match (k.hitch_pct, k.fill_pct) {
            (Some(h), Some(f)) => {
                let Some((seg, t)) = self.sigma_place(sigma_deg) else {
                    return Limits {
                        beta1_deg: f64::NAN,
                        beta2_deg: f64::NAN,
                    };
                };
                let c = self.corners(h, f);
                if t == 0.0 {
                    self.limits_at_node(&c, seg)
                } else {
                    self.blend_interval(&c, seg, t)
                }
            }
            _ => self.limits_partly_known(sigma_deg, k),
        }
    }

    /// β1 alone at σ for what is known of the state: [`EnvelopeFamily::limits_at`]'s
    /// β1 to the bit, without β2's first-lift logic (the safe-heading ring asks 72 of
    /// these at once).
    #[inline]
    pub fn beta1_at(&self, sigma_deg: f64, state: KnownState) -> f64 {
        let k = self.known(state);
        let (Some(h), Some(f)) = (k.hitch_pct, k.fill_pct) else {
            return self.limits_partly_known(sigma_deg, k).beta1_deg;
        };
        let Some((seg, t)) = self.sigma_place(sigma_deg) else {
            return f64::NAN;
        };
        let c = self.corners(h, f);
        if t == 0.0 || self.lowest_of_corners {
            return self.limits_at(sigma_deg, state).beta1_deg;
        }
        let row = &self.intervals[seg * self.grid.len()..(seg + 1) * self.grid.len()];
        let mut acc = [0.0f64; 3];
        for (&m, &w) in c.members.iter().zip(&c.weights) {
            let (a, b) = (&row[m][0].v, &row[m][1].v);
            for q in 0..3 {
                let (a, b) = (f64::from(a[q]), f64::from(b[q]));
                acc[q] += w * (a + t * (b - a));
            }
        }
        acc[0].min(acc[1]).min(acc[2])
    }

    /// [`EnvelopeFamily::limits_at`] on a node itself (σ a multiple of the step: rare in
    /// a drive but for a σ read as whole degrees; kept out of the hot path).
    #[inline(never)]
    fn limits_at_node(&self, c: &Corners, seg: usize) -> Limits {
        let members = self.grid.len();
        self.blend(c, 0.0, |m| {
            let e = self.nodes[seg * members + m];
            [e, e]
        })
    }

    /// [`EnvelopeFamily::limits_at`] with the hitch, the fill or both unknown: the
    /// minima over what is not known (their own tables).
    #[inline]
    fn limits_partly_known(&self, sigma_deg: f64, k: KnownState) -> Limits {
        let g = self.grid;
        match (k.hitch_pct, k.fill_pct) {
            (Some(h), _) => {
                let (i, t) = cell(h, g.hitch_nodes);
                let i1 = (i + 1).min(g.hitch_nodes - 1);
                lerp_limits(
                    self.min_over_fill[i].limits_at(sigma_deg),
                    self.min_over_fill[i1].limits_at(sigma_deg),
                    t,
                )
            }
            (None, Some(f)) => {
                let (j, t) = cell(f, g.fill_nodes);
                let j1 = (j + 1).min(g.fill_nodes - 1);
                lerp_limits(
                    self.min_over_hitch[j].limits_at(sigma_deg),
                    self.min_over_hitch[j1].limits_at(sigma_deg),
                    t,
                )
            }
            (None, None) => self.min_all.limits_at(sigma_deg),
        }
    }

    /// The smallest β1 and β2 over σ for what is known of the state (the lookup for σ
    /// undefined): the blend of the corners' minima, a lower bound of the blended
    /// envelope (each corner's minimum is at most its value at any σ).
    pub fn minima(&self, state: KnownState) -> (f64, f64) {
        let g = self.grid;
        let mins = |e: &Envelope| Limits {
            beta1_deg: e.min_beta1.beta_deg,
            beta2_deg: e.min_beta2.beta_deg,
        };
        let k = self.known(state);
        let l = match (k.hitch_pct, k.fill_pct) {
            (Some(h), Some(f)) => {
                let c = self.corners(h, f);
                let (mut b1, mut b2) = (0.0, 0.0);
                for (&m, &w) in c.members.iter().zip(&c.weights) {
                    let (m1, m2) = self.member_minima[m];
                    b1 += w * m1.beta_deg;
                    b2 += w * m2.beta_deg;
                }
                Limits {
                    beta1_deg: b1,
                    beta2_deg: b2,
                }
            }
            (Some(h), None) => {
                let (i, t) = cell(h, g.hitch_nodes);
                let i1 = (i + 1).min(g.hitch_nodes - 1);
                lerp_limits(
                    mins(&self.min_over_fill[i]),
                    mins(&self.min_over_fill[i1]),
                    t,
                )
            }
            (None, Some(f)) => {
                let (j, t) = cell(f, g.fill_nodes);
                let j1 = (j + 1).min(g.fill_nodes - 1);
                lerp_limits(
                    mins(&self.min_over_hitch[j]),
                    mins(&self.min_over_hitch[j1]),
                    t,
                )
            }
            (None, None) => mins(&self.min_all),
        };
        (l.beta1_deg, l.beta2_deg)
    }

    /// The envelope the lookup uses at this state, as a table of its own (for clients
    /// that draw it, and tests): the lookup at every node, and at the jumps from each
    /// side. Allocates: not for the frame path.
    pub fn envelope_at(&self, state: KnownState) -> Envelope {
        let k = self.known(state);
        let (Some(h), Some(f)) = (k.hitch_pct, k.fill_pct) else {
            let e = match (k.hitch_pct, k.fill_pct) {
                (Some(h), None) => {
                    let (i, t) = cell(h, self.grid.hitch_nodes);
                    let i1 = (i + 1).min(self.grid.hitch_nodes - 1);
                    Envelope::blend_nodes(&[
                        (&self.min_over_fill[i], 1.0 - t),
                        (&self.min_over_fill[i1], t),
                    ])
                }
                (None, Some(f)) => {
                    let (j, t) = cell(f, self.grid.fill_nodes);
                    let j1 = (j + 1).min(self.grid.fill_nodes - 1);
                    Envelope::blend_nodes(&[
                        (&self.min_over_hitch[j], 1.0 - t),
                        (&self.min_over_hitch[j1], t),
                    ])
                }
                _ => self.min_all.clone(),
            };
            return e;
        };
        let c = self.corners(h, f);
        let (n, members) = (self.segments, self.grid.len());
        let to_node = |l: Limits, first: FirstLift| NodeLimits {
            beta1_deg: l.beta1_deg,
            beta2_deg: l.beta2_deg,
            first,
        };
        let heaviest = c.members[(0..4)
            .max_by(|&a, &b| c.weights[a].total_cmp(&c.weights[b]))
            .unwrap_or(0)];
        let nodes = (0..=n)
            .map(|seg| {
                let l = self.blend(&c, 0.0, |m| {
                    let e = self.nodes[seg * members + m];
                    [e, e]
                });
                to_node(l, self.nodes[seg * members + heaviest].first)
            })
            .collect();
        let template = &self.min_all;
        let one_sided = template
            .one_sided
            .iter()
            .map(|o| {
                let seg = o.node as usize;
                // From above: the start of the interval after the node; from below: the
                // end of the one before it. The grid's ends (−180° from below, +180°
                // from above) begin or end no interval: the node itself.
                let end = |m: usize| -> End {
                    match (o.side > 0, seg) {
                        (true, s) if s < n => self.intervals[s * members + m][0],
                        (false, s) if s > 0 => self.intervals[(s - 1) * members + m][1],
                        _ => self.nodes[seg * members + m],
                    }
                };
                let l = self.blend(&c, 0.0, |m| [end(m), end(m)]);
                OneSided {
                    limits: to_node(l, end(heaviest).first),
                    ..*o
                }
            })
            .collect();
        let mut meta = template.meta.clone();
        meta.state = Some(ImplementState {
            hitch_pct: h.clamp(0.0, 100.0),
            fill_pct: f.clamp(0.0, 100.0),
        });
        Envelope::assemble(meta, self.step_deg, nodes, one_sided)
    }
}

/// A member's wheel group limits at one (node, side) key.
type GroupLimitsAt = (usize, i8, [f64; GROUPS]);

/// Per member, every wheel group's limit at each (node, side) of a σ interval where the
/// states around it (the grid cell's four corners, at both ends of the interval)
/// disagree on which wheel lifts first; `solve(member, queries)` computes them.
fn group_limits_where_mixed(
    members: &[Envelope],
    grid: StateGrid,
    solve: impl Fn(usize, &[GroupQuery]) -> Result<Vec<[f64; GROUPS]>, EnvelopeError>,
) -> Result<Vec<Vec<GroupLimitsAt>>, EnvelopeError> {
    let segments = members[0].segments.len();
    // The (node, side) whose value starts (side +1) or ends (−1) interval k, as
    // `Envelope::assemble` takes them.
    let key = |e: &Envelope, node: usize, side: i8| -> (usize, i8, NodeLimits) {
        match e
            .one_sided
            .iter()
            .find(|o| o.node as usize == node && o.side == side)
        {
            Some(o) => (node, side, o.limits),
            None => (node, 0, e.nodes[node]),
        }
    };
    let mut marked: Vec<Vec<(usize, i8, NodeLimits)>> = alloc::vec![Vec::new(); members.len()];
    let hi = |i: usize, n: usize| (i + 1).min(n - 1);
    for i in 0..grid.hitch_nodes.max(2) - 1 {
        for j in 0..grid.fill_nodes.max(2) - 1 {
            let cell = [
                i * grid.fill_nodes + j,
                i * grid.fill_nodes + hi(j, grid.fill_nodes),
                hi(i, grid.hitch_nodes) * grid.fill_nodes + j,
                hi(i, grid.hitch_nodes) * grid.fill_nodes + hi(j, grid.fill_nodes),
            ];
            for k in 0..segments {
                let ends = |m: usize| [key(&members[m], k, 1), key(&members[m], k + 1, -1)];
                let first = groups_lifting(ends(cell[0])[0].2.first);
                let mixed = cell
                    .iter()
                    .any(|&m| ends(m).iter().any(|q| groups_lifting(q.2.first) != first));
                if !mixed {
                    continue;
                }
                for &m in &cell {
                    let e = &members[m];
                    for q in ends(m).into_iter().chain([key(e, k, 0), key(e, k + 1, 0)]) {
                        if !marked[m].iter().any(|p| p.0 == q.0 && p.1 == q.1) {
                            marked[m].push(q);
                        }
                    }
                }
            }
        }
    }
    let sigma = |e: &Envelope, node: usize| node_sigma_deg(node, e.step_deg);
    marked
        .iter()
        .enumerate()
        .map(|(m, keys)| {
            let queries: Vec<GroupQuery> = keys
                .iter()
                .map(|&(node, side, limits)| (sigma(&members[m], node), side, limits))
                .collect();
            let values = solve(m, &queries)?;
            Ok(keys
                .iter()
                .zip(values)
                .map(|(&(node, side, _), v)| (node, side, v))
                .collect())
        })
        .collect()
}

impl Envelope {
    /// The per-node minimum of envelopes on the same σ grid (β1 and β2 each; the first
    /// lift of the member with the lowest β1). Its linear interpolation is at most each
    /// member's at every σ, so it is conservative for all of them. Meta of the first.
    fn pointwise_min<'a>(envelopes: impl Iterator<Item = &'a Envelope> + Clone) -> Envelope {
        let first = envelopes.clone().next().expect("a family has members");
        let min_of = |vals: &mut dyn Iterator<Item = NodeLimits>| -> NodeLimits {
            let mut best: Option<NodeLimits> = None;
            for n in vals {
                best = Some(match best {
                    None => n,
                    Some(b) => NodeLimits {
                        beta1_deg: b.beta1_deg.min(n.beta1_deg),
                        beta2_deg: b.beta2_deg.min(n.beta2_deg),
                        first: if n.beta1_deg < b.beta1_deg {
                            n.first
                        } else {
                            b.first
                        },
                    },
                });
            }
            best.expect("a family has members")
        };
        let nodes = (0..first.nodes.len())
            .map(|k| min_of(&mut envelopes.clone().map(|e| e.nodes[k])))
            .collect();
        let one_sided = (0..first.one_sided.len())
            .map(|k| OneSided {
                limits: min_of(&mut envelopes.clone().map(|e| e.one_sided[k].limits)),
                ..first.one_sided[k]
            })
            .collect();
        let mut meta = first.meta.clone();
        meta.state = None;
        Envelope::assemble(meta, first.step_deg, nodes, one_sided)
    }

    /// The weighted sum (weights summing to 1) of envelopes on the same σ grid, node by
    /// node: the lookup's linear blend of two minima. First lift of the heaviest.
    fn blend_nodes(weighted: &[(&Envelope, f64)]) -> Envelope {
        let (heaviest, _) = weighted
            .iter()
            .copied()
            .fold(weighted[0], |a, b| if b.1 > a.1 { b } else { a });
        let mix = |get: &dyn Fn(&Envelope) -> NodeLimits| -> NodeLimits {
            let (mut b1, mut b2) = (0.0, 0.0);
            for (e, w) in weighted {
                let n = get(e);
                b1 += w * n.beta1_deg;
                b2 += w * n.beta2_deg;
            }
            NodeLimits {
                beta1_deg: b1,
                beta2_deg: b2,
                first: get(heaviest).first,
            }
        };
        let nodes = (0..heaviest.nodes.len())
            .map(|k| mix(&|e: &Envelope| e.nodes[k]))
            .collect();
        let one_sided = (0..heaviest.one_sided.len())
            .map(|k| OneSided {
                limits: mix(&|e: &Envelope| e.one_sided[k].limits),
                ..heaviest.one_sided[k]
            })
            .collect();
        Envelope::assemble(heaviest.meta.clone(), heaviest.step_deg, nodes, one_sided)
    }
}

/// The limits of one implement configuration as the monitor looks them up: one envelope
/// for a rigid implement (or the bare tractor), a family for a stateful one.
#[derive(Debug, Clone, PartialEq)]
pub enum ImplementEnvelope {
    Rigid(Envelope),
    Stateful {
        family: EnvelopeFamily,
        /// The hitch its CG rides on (`None`: no lift, only a payload).
        hitch: Option<HitchSide>,
        /// It carries a measured payload.
        payload: bool,
    },
}

impl From<Envelope> for ImplementEnvelope {
    fn from(e: Envelope) -> ImplementEnvelope {
        ImplementEnvelope::Rigid(e)
    }
}

impl ImplementEnvelope {
    /// The envelope (or family) of one implement (`None`: the bare tractor), as the
    /// daemon uses it.
    pub fn for_implement(
        cfg: &VehicleConfig,
        model: ModelKind,
        implement: Option<&str>,
    ) -> Result<ImplementEnvelope, EnvelopeError> {
        let imp = match implement {
            Some(name) => Some(
                cfg.implement(name)
                    .ok_or_else(|| EnvelopeError::UnknownImplement(name.into()))?,
            ),
            None => None,
        };
        match imp.filter(|i| i.is_stateful()) {
            Some(i) => Ok(ImplementEnvelope::Stateful {
                family: EnvelopeFamily::for_implement(cfg, model, &i.name)?,
                hitch: i.lift.map(|l| l.hitch),
                payload: i.payload.is_some(),
            }),
            None => Ok(super::for_implement(cfg, model, implement)?.into()),
        }
    }

    /// β1/β2 at σ for what is known of the implement's state (ignored when rigid).
    #[inline]
    pub fn limits_at(&self, sigma_deg: f64, state: KnownState) -> Limits {
        match self {
            ImplementEnvelope::Rigid(e) => e.limits_at(sigma_deg),
            ImplementEnvelope::Stateful { family, .. } => family.limits_at(sigma_deg, state),
        }
    }

    /// β1 alone at σ (the same value as `limits_at(..).beta1_deg`).
    #[inline]
    pub fn beta1_at(&self, sigma_deg: f64, state: KnownState) -> f64 {
        match self {
            ImplementEnvelope::Rigid(e) => e.limits_at(sigma_deg).beta1_deg,
            ImplementEnvelope::Stateful { family, .. } => family.beta1_at(sigma_deg, state),
        }
    }

    /// The smallest β1 and β2 over σ for what is known of the state.
    #[inline]
    pub fn minima(&self, state: KnownState) -> (f64, f64) {
        match self {
            ImplementEnvelope::Rigid(e) => (e.min_beta1().beta_deg, e.min_beta2().beta_deg),
            ImplementEnvelope::Stateful { family, .. } => family.minima(state),
        }
    }

    /// The table a client draws for this state: the rigid envelope itself, or the
    /// family's at the state (allocates).
    pub fn envelope_at(&self, state: KnownState) -> alloc::borrow::Cow<'_, Envelope> {
        match self {
            ImplementEnvelope::Rigid(e) => alloc::borrow::Cow::Borrowed(e),
            ImplementEnvelope::Stateful { family, .. } => {
                alloc::borrow::Cow::Owned(family.envelope_at(state))
            }
        }
    }

    /// Where it came from (for a family: its unknown-state minimum's).
    pub fn meta(&self) -> &super::EnvelopeMeta {
        match self {
            ImplementEnvelope::Rigid(e) => &e.meta,
            ImplementEnvelope::Stateful { family, .. } => &family.min_envelope().meta,
        }
    }
}
