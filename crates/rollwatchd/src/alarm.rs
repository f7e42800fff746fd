//! The overturn alarm's edge in the daemon: when the core's countdown runs out
//! ([`rollwatch_core::alarm`]), the `[alarm] command` is run with the event as JSON on
//! its standard input, on a thread of its own (the loop never waits for it), its exit
//! status logged; and the operator's "alarm cancel" on the control socket.

use std::io::Write;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use rollwatch_core::pipeline::Pipeline;
use rollwatch_core::status::StabilityStatus;
use rollwatch_core::vehicle::VehicleConfig;

use crate::control_socket::Reply;
use crate::switcher::implement_name;
use crate::switching::{Peer, SwitchPolicy};

/// A command that has not exited after this long is killed (and logged so).
const COMMAND_LIMIT: Duration = Duration::from_secs(60);

/// What the alarm has done, for `rollwatch status`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub(crate) struct AlarmCounters {
    pub(crate) raised: u64,
    pub(crate) cancelled: u64,
    /// Cancels refused (not authorised, or nothing to cancel).
    pub(crate) cancel_refused: u64,
}

/// The event an alarm reports, as JSON: what a call for help needs first (where, when,
/// what), then the status itself.
pub(crate) fn event_json(cfg: &VehicleConfig, s: &StabilityStatus, wall_ns: i64) -> String {
    let place = s.latitude_deg.is_finite().then(|| {
        serde_json::json!({
            "latitude_deg": s.latitude_deg,
            "longitude_deg": s.longitude_deg,
            "age_ms": s.position_age_ms,
            "method": s.position_method,
        })
    });
    serde_json::json!({
        "event": "overturn",
        "tractor": cfg.name,
        "implement": implement_name(cfg, usize::from(s.implement)),
        "raised_unix_ns": wall_ns,
        "position": place,
        "status": rollwatch_io::timeline::status_json(s),
        "daemon_pid": std::process::id(),
        "version": env!("CARGO_PKG_VERSION"),
    })
    .to_string()
}

/// Runs `argv` with `stdin_text` on its standard input, on a thread; logs how it ended.
/// The thread, for the daemon to wait for at exit (a stop does not cut a call for help
/// short).
pub(crate) fn run_command(
    argv: &[String],
    stdin_text: String,
) -> Option<std::thread::JoinHandle<()>> {
    let Some((program, args)) = argv.split_first() else {
        tracing::error!("OVERTURN ALARM RAISED: no [alarm] command is configured to call for help");
        return None;
    };
    let (program, args) = (program.clone(), args.to_vec());
    let spawned = std::thread::Builder::new()
        .name("alarm-command".into())
        .spawn(move || {
            let child = Command::new(&program)
                .args(&args)
                .stdin(Stdio::piped())
                .stdout(Stdio::null())
                .stderr(Stdio::piped())
                .spawn();
            let mut child = match child {
                Ok(c) => c,
                Err(e) => {
                    tracing::error!(command = %program, error = %e, "alarm command could not start");
                    return;
                }
            };
            if let Some(mut stdin) = child.stdin.take() {
                // A command that does not read its input is not waited for here.
                let _ = stdin.write_all(stdin_text.as_bytes());
            }
            let end = Instant::now() + COMMAND_LIMIT;
            loop {
                match child.try_wait() {
                    Ok(Some(status)) => {
                        let mut err = String::new();
                        if let Some(mut e) = child.stderr.take() {
                            use std::io::Read;
                            let _ = e.by_ref().take(4096).read_to_string(&mut err);
                        }
                        if status.success() {
                            tracing::warn!(command = %program, "alarm command ran: exit 0");
                        } else {
                            tracing::error!(command = %program, status = %status, stderr = %err.trim(), "alarm command failed");
                        }
                        return;
                    }
                    Ok(None) if Instant::now() < end => {
                        std::thread::sleep(Duration::from_millis(50))
                    }
                    _ => {
                        let _ = child.kill();
                        let _ = child.wait();
                        tracing::error!(command = %program, "alarm command killed after 60 s");
                        return;
                    }
                }
            }
        });
    spawned
        .map_err(|e| tracing::error!(error = %e, "alarm command thread could not start"))
        .ok()
}

/// May `peer` cancel the call for help? Root, the admin group, and the daemon's own user
/// (the cab's display runs as it: the operator at the display is who decides he is fine).
/// No one else: an alarm cancelled by another local user would leave a trapped driver
/// without help.
pub(crate) fn may_cancel(peer: &Peer, policy: &SwitchPolicy, own_uid: u32) -> bool {
    policy.authorised(peer) || peer.uid == own_uid
}

/// "alarm cancel" from `peer` ([`may_cancel`]).
pub(crate) fn answer_cancel(
    peer: &Peer,
    policy: &SwitchPolicy,
    pipeline: &mut Pipeline,
    counters: &mut AlarmCounters,
) -> Reply {
    // SAFETY: geteuid has no failure mode and touches no memory.
    let own_uid = unsafe { libc::geteuid() };
    if !may_cancel(peer, policy, own_uid) {
        counters.cancel_refused += 1;
        tracing::warn!(
            uid = peer.uid,
            pid = peer.pid,
            "overturn alarm cancel denied: not root, the admin group or the display's user"
        );
        return Reply::Now(
            "denied only root, the admin group and the display's user may cancel the alarm".into(),
        );
    }
    if pipeline.cancel_alarm() {
        counters.cancelled += 1;
        tracing::warn!(uid = peer.uid, pid = peer.pid, "overturn alarm cancelled");
        Reply::Now("ok cancelled".into())
    } else {
        counters.cancel_refused += 1;
        Reply::Now("refused no alarm is counting down or raised".into())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_display_user_root_and_the_admin_group_may_cancel_and_no_one_else() {
        let policy = SwitchPolicy::new("rollwatch-admin", Some(990), 1_000_000_000, &[]);
        let peer = |uid, gid, groups: &[u32]| Peer {
            pid: 1,
            uid,
            gid,
            groups: groups.to_vec(),
        };
        let own = 995;
        assert!(may_cancel(&peer(0, 0, &[]), &policy, own));
        assert!(may_cancel(&peer(1000, 1000, &[990]), &policy, own));
        assert!(may_cancel(&peer(995, 995, &[]), &policy, own));
        assert!(!may_cancel(&peer(1001, 1001, &[100]), &policy, own));
        // The display's user may cancel, but switching stays the admins'.
        assert!(!policy.authorised(&peer(995, 995, &[])));
    }
}
