//! What the harnesses read of a process from /proc (shared by `latency` and
//! `fleet_load`).
#![allow(dead_code)]

/// CPU time a process has run, ns: the scheduler's own accounting of every thread
/// (/proc/PID/task/*/schedstat), finer than the clock-tick counters of /proc/PID/stat.
pub fn cpu_ns(pid: u32) -> u64 {
    std::fs::read_dir(format!("/proc/{pid}/task")).map_or(0, |d| {
        d.flatten()
            .filter_map(|t| std::fs::read_to_string(t.path().join("schedstat")).ok())
            .filter_map(|s| s.split_whitespace().next()?.parse::<u64>().ok())
            .sum()
    })
}

/// A line of /proc/PID/status in kB (`VmRSS:`, `VmHWM:`).
pub fn rss_kb(pid: u32, key: &str) -> u64 {
    std::fs::read_to_string(format!("/proc/{pid}/status"))
        .unwrap_or_default()
        .lines()
        .find(|l| l.starts_with(key))
        .and_then(|l| l.split_whitespace().nth(1).and_then(|v| v.parse().ok()))
        .unwrap_or(0)
}
