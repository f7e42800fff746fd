//! Who may switch the active implement, and when: the rules the daemon applies to every
//! request on its control socket. Pure (the peer's credentials, the speed and the time
//! are passed in), so each rule is tested on its own.
//!
//! - **Who**: root, or a member of the configured admin group (by the peer's primary or
//!   supplementary groups, as the kernel reports them for the socket). Not the daemon's
//!   own user: the display runs as that user, and a display must not loosen the limits.
//! - **What**: a configured implement, or "none"; a switch to the active one is refused
//!   (it would change nothing, yet look like a change in the log).
//! - **How often**: at most one switch per `min_interval` (a flood cannot thrash the
//!   envelope or fill the journal).
//! - **While moving**: implements are hitched and unhitched at a standstill, so a switch
//!   while the tractor moves is refused — unless it only tightens: the new envelope is at
//!   or below the active one at every orientation (β1 and β2), which is always allowed (it
//!   can only warn earlier). With no speed known the switch is allowed (and logged as such).

use rollwatch_core::envelope::ImplementEnvelope;

/// Who asks, as the kernel reports it for the connection (SO_PEERCRED, SO_PEERGROUPS).
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct Peer {
    pub pid: i32,
    pub uid: u32,
    pub gid: u32,
    /// Supplementary groups.
    pub groups: Vec<u32>,
}

/// The answer to one request.
#[derive(Debug, Clone, PartialEq)]
pub enum Decision {
    /// Switch to this envelope index.
    Switch(usize),
    /// The peer may not switch.
    Denied(String),
    /// A valid request refused now (already active, too soon, moving).
    Refused(String),
    /// No such implement.
    Unknown,
}

/// At or above this speed the tractor is moving, m/s (1 km/h: creeping still counts).
pub const MOVING_MPS: f64 = 0.28;

/// The switching rules of one daemon.
#[derive(Debug, Clone)]
pub struct SwitchPolicy {
    admin_gid: Option<u32>,
    admin_group: String,
    min_interval_ns: i64,
    /// `tighter[to][from]`: envelope `to` is at or below `from` everywhere.
    tighter: Vec<Vec<bool>>,
    last_switch_ns: Option<i64>,
}

impl SwitchPolicy {
    /// `admin_gid`: the admin group's id (`None`: the group does not exist, only root may
    /// switch); `envelopes` in index order.
    pub fn new(
        admin_group: &str,
        admin_gid: Option<u32>,
        min_interval_ns: i64,
        envelopes: &[ImplementEnvelope],
    ) -> SwitchPolicy {
        let tighter = envelopes
            .iter()
            .map(|to| envelopes.iter().map(|from| at_or_below(to, from)).collect())
            .collect();
        SwitchPolicy {
            admin_gid,
            admin_group: admin_group.to_string(),
            min_interval_ns,
            tighter,
            last_switch_ns: None,
        }
    }

    /// May `peer` switch at all?
    pub fn authorised(&self, peer: &Peer) -> bool {
        peer.uid == 0
            || self
                .admin_gid
                .is_some_and(|g| peer.gid == g || peer.groups.contains(&g))
    }

    /// Judges a request from `peer` to switch to `wanted` (`None`: no such implement)
    /// while `active` is active, at `speed_mps` (NaN: unknown) and monotonic time `now_ns`.
    pub fn decide(
        &self,
        peer: &Peer,
        wanted: Option<usize>,
        active: usize,
        speed_mps: f64,
        now_ns: i64,
    ) -> Decision {
        if !self.authorised(peer) {
            return Decision::Denied(match self.admin_gid {
                Some(_) => format!(
                    "uid {} (pid {}) is neither root nor in group {}",
                    peer.uid, peer.pid, self.admin_group
                ),
                None => format!(
                    "uid {} (pid {}) is not root (group {} does not exist)",
                    peer.uid, peer.pid, self.admin_group
                ),
            });
        }
        let Some(to) = wanted else {
            return Decision::Unknown;
        };
        if to == active {
            return Decision::Refused("already active".into());
        }
        if let Some(last) = self.last_switch_ns {
            let wait_ns = last + self.min_interval_ns - now_ns;
            if wait_ns > 0 {
                return Decision::Refused(format!(
                    "too soon after the last switch: wait {} ms",
                    (wait_ns + 999_999) / 1_000_000
                ));
            }
        }
        let tightens = self
            .tighter
            .get(to)
            .and_then(|row| row.get(active))
            .copied()
            .unwrap_or(false);
        if speed_mps >= MOVING_MPS && !tightens {
            return Decision::Refused(format!(
                "the tractor is moving ({:.1} km/h): stop to switch the implement (on the move \
                 only a switch to tighter limits is allowed)",
                speed_mps * 3.6
            ));
        }
        Decision::Switch(to)
    }

    /// A switch was made at `now_ns`.
    pub fn switched(&mut self, now_ns: i64) {
        self.last_switch_ns = Some(now_ns);
    }

    /// Is envelope `to` at or below `from` at every orientation?
    pub fn tightens(&self, to: usize, from: usize) -> bool {
        self.tighter[to][from]
    }
}

/// `a` at or below `b` at every grid node and one-sided limit (same grid). A stateful
/// implement's limits move with its state, so neither side of a comparison can be one:
/// switching to or from it on the move is refused (implements are hitched at a
/// standstill).
fn at_or_below(a: &ImplementEnvelope, b: &ImplementEnvelope) -> bool {
    const EPS: f64 = 1e-9;
    let (ImplementEnvelope::Rigid(a), ImplementEnvelope::Rigid(b)) = (a, b) else {
        return false;
    };
    a.step_deg() == b.step_deg()
        && a.nodes().zip(b.nodes()).all(|((_, x), (_, y))| {
            x.beta1_deg <= y.beta1_deg + EPS && x.beta2_deg <= y.beta2_deg + EPS
        })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn envelopes() -> Vec<ImplementEnvelope> {
        let cfg = rollwatch_io::config::load(std::path::Path::new(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../config/rollwatch.toml"
        )))
        .unwrap();
        rollwatch_core::envelope::implement_envelopes(&cfg, cfg.model).unwrap()
    }

    fn peer(uid: u32, gid: u32, groups: &[u32]) -> Peer {
        Peer {
            pid: 42,
            uid,
            gid,
            groups: groups.to_vec(),
        }
    }

    const S: i64 = 1_000_000_000;

    #[test]
    fn only_root_and_the_admin_group_may_switch() {
        let p = SwitchPolicy::new("rollwatch-admin", Some(990), S, &envelopes());
        assert!(p.authorised(&peer(0, 0, &[])));
        assert!(p.authorised(&peer(1000, 990, &[])));
        assert!(p.authorised(&peer(1000, 1000, &[27, 990])));
        let d = p.decide(&peer(1000, 1000, &[27]), Some(1), 0, 0.0, 0);
        assert!(
            matches!(&d, Decision::Denied(m) if m.contains("uid 1000 (pid 42)") && m.contains("rollwatch-admin")),
            "{d:?}"
        );
        // Without the group on this system, only root.
        let p = SwitchPolicy::new("rollwatch-admin", None, S, &envelopes());
        assert!(!p.authorised(&peer(1000, 990, &[990])));
        assert!(p.authorised(&peer(0, 0, &[])));
    }

    #[test]
    fn unknown_and_no_op_switches_are_refused() {
        let p = SwitchPolicy::new("a", None, S, &envelopes());
        let root = peer(0, 0, &[]);
        assert_eq!(p.decide(&root, None, 0, 0.0, 0), Decision::Unknown);
        assert_eq!(
            p.decide(&root, Some(1), 1, 0.0, 0),
            Decision::Refused("already active".into())
        );
        assert_eq!(p.decide(&root, Some(1), 0, 0.0, 0), Decision::Switch(1));
    }

    #[test]
    fn one_switch_per_interval() {
        let mut p = SwitchPolicy::new("a", None, S, &envelopes());
        let root = peer(0, 0, &[]);
        p.switched(10 * S);
        let d = p.decide(&root, Some(0), 1, 0.0, 10 * S + S / 4);
        assert!(
            matches!(&d, Decision::Refused(m) if m.contains("wait 750 ms")),
            "{d:?}"
        );
        assert_eq!(
            p.decide(&root, Some(0), 1, 0.0, 11 * S),
            Decision::Switch(0)
        );
    }

    #[test]
    fn on_the_move_only_a_switch_to_tighter_limits() {
        let envs = envelopes();
        let p = SwitchPolicy::new("a", None, S, &envs);
        let root = peer(0, 0, &[]);
        // The paper's sprayer (600 kg at y = +0.6 m) lowers some limits and raises
        // others: neither envelope is below the other everywhere.
        let (bare, sprayer) = (0, 1);
        assert!(p.tightens(bare, bare) && p.tightens(sprayer, sprayer));
        let mixed = !p.tightens(sprayer, bare) && !p.tightens(bare, sprayer);
        assert!(mixed, "the sprayer's envelope crosses the bare tractor's");
        let d = p.decide(&root, Some(sprayer), bare, 2.0, 0);
        assert!(
            matches!(&d, Decision::Refused(m) if m.contains("moving (7.2 km/h)")),
            "{d:?}"
        );
        // Standing, or creeping below 1 km/h, or with no speed known: allowed.
        assert_eq!(
            p.decide(&root, Some(sprayer), bare, 0.1, 0),
            Decision::Switch(1)
        );
        assert_eq!(
            p.decide(&root, Some(sprayer), bare, f64::NAN, 0),
            Decision::Switch(1)
        );
    }

    /// The paper's tractor, rigid tyres (model A), with a ballast under its own centre of
    /// gravity: the combined centre is lower, every limit higher — so the bare tractor is
    /// tighter everywhere. (With deformable tyres, model B, the heavier tractor sinks
    /// more and some β2 fall by up to 2.6°: which is why the rule compares the envelopes
    /// node by node rather than trusting intuition.)
    fn with_ballast() -> Vec<ImplementEnvelope> {
        let text = include_str!("../../../config/rollwatch.toml")
            .replacen("model = \"B\"", "model = \"A\"", 1)
            .replacen(
            "\n[[implement]]\nname = \"sprayer\"",
            "\n[[implement]]\nname = \"ballast\"\nmass_kg = 800.0\ncg_x_from_rear_axle_m = 1.0\n\
             cg_y_m = 0.0\ncg_height_m = 0.3\n\n[[implement]]\nname = \"sprayer\"",
            1,
        );
        let cfg = rollwatch_io::config::parse(&text, std::path::Path::new("ballast.toml")).unwrap();
        rollwatch_core::envelope::implement_envelopes(&cfg, cfg.model).unwrap()
    }

    #[test]
    fn a_ballast_low_under_the_centre_loosens_every_limit_so_dropping_it_only_tightens() {
        let envs = with_ballast();
        let p = SwitchPolicy::new("a", None, S, &envs);
        let (bare, ballast) = (0, 1);
        assert!(
            p.tightens(bare, ballast),
            "bare is at or below the ballasted tractor"
        );
        assert!(!p.tightens(ballast, bare));
        let root = peer(0, 0, &[]);
        // On the move: dropping the ballast from the envelope (tighter) is allowed, adding
        // it (looser) is not.
        assert_eq!(
            p.decide(&root, Some(bare), ballast, 3.0, 0),
            Decision::Switch(bare)
        );
        assert!(matches!(
            p.decide(&root, Some(ballast), bare, 3.0, 0),
            Decision::Refused(_)
        ));
    }
}
