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

/// `YYYY-MM-DD HH:MM:SS` (UTC) of a time in ns since the Unix epoch: for lists and
/// `watch -t A` (civil date from days since 1970, Howard Hinnant's algorithm).
pub fn utc_text(t_ns: i64) -> String {
    let s = t_ns.div_euclid(1_000_000_000);
    let (days, rem) = (s.div_euclid(86_400), s.rem_euclid(86_400));
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!(
        "{y:04}-{m:02}-{d:02} {:02}:{:02}:{:02}",
        rem / 3600,
        rem / 60 % 60,
        rem % 60
    )
}

#[cfg(test)]
mod tests {
    #[test]
    fn utc_text_gives_the_civil_date() {
        assert_eq!(super::utc_text(0), "1970-01-01 00:00:00");
        assert_eq!(
            super::utc_text(1_700_000_000_000_000_000),
            "2023-11-14 22:13:20"
        );
        assert_eq!(
            super::utc_text(951_782_400_000_000_000),
            "2000-02-29 00:00:00"
        );
        assert_eq!(super::utc_text(-1_000_000_000), "1969-12-31 23:59:59");
    }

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
