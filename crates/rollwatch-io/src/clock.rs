//! The two clocks rollwatch reads, in one place (adapters only: the core is given its
//! times). The wall clock stamps frames, as SocketCAN's receive stamps and candump logs
//! do; it can be stepped (NTP, GNSS, an operator), so nothing judges freshness with it.
//! The monotonic clock (CLOCK_MONOTONIC) is shared by every process of one host and
//! never steps: the daemon stamps each status with it and clients judge its age on it.

use std::time::{SystemTime, UNIX_EPOCH};

/// ns since the Unix epoch of a `SystemTime` (negative before 1970).
pub fn system_time_ns(t: SystemTime) -> i64 {
    match t.duration_since(UNIX_EPOCH) {
        Ok(d) => d.as_nanos() as i64,
        Err(e) => -(e.duration().as_nanos() as i64),
    }
}

/// The wall clock now, ns since the Unix epoch.
pub fn wall_ns() -> i64 {
    system_time_ns(SystemTime::now())
}

/// CLOCK_MONOTONIC now, ns: comparable between the processes of one host (one time
/// namespace), unaffected by steps of the wall clock.
pub fn monotonic_ns() -> i64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: a valid timespec for the duration of the call; CLOCK_MONOTONIC always
    // exists on Linux.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec * 1_000_000_000 + ts.tv_nsec
}

#[cfg(test)]
mod tests {
    #[test]
    fn monotonic_never_goes_back_and_matches_instant() {
        let a = super::monotonic_ns();
        let i = std::time::Instant::now();
        std::thread::sleep(std::time::Duration::from_millis(5));
        let b = super::monotonic_ns();
        let el = i.elapsed().as_nanos() as i64;
        assert!(b > a);
        assert!((b - a - el).abs() < 2_000_000, "{} vs {el}", b - a);
    }
}
