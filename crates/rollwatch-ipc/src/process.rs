//! Which process a port belongs to, and whether it is rollwatchd: iceoryx2 admits one
//! publisher on rollwatch's services, but any process of the daemon's user can create
//! them first and be that one. A client believes a publisher, and the daemon treats a
//! live holder as "another rollwatchd", only when the holder's executable is rollwatchd
//! (the file installed beside this program, compared by device and inode, not by name)
//! and, for a status, when the sample names that process (its pid and start time).
//! Linux /proc; where it cannot be read, nothing is believed.

use std::os::unix::fs::MetadataExt;
use std::path::{Path, PathBuf};

/// A process as /proc shows it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ProcessInfo {
    pub pid: i32,
    /// Its executable (the target of /proc/PID/exe).
    pub exe: PathBuf,
    /// The executable's file: (device, inode).
    pub exe_file: (u64, u64),
    /// Its short name (/proc/PID/comm).
    pub comm: String,
    /// When it started: clock ticks since boot (/proc/PID/stat, field 22).
    pub start_ticks: u64,
}

impl ProcessInfo {
    pub fn of(pid: i32) -> Option<ProcessInfo> {
        if pid <= 0 {
            return None;
        }
        let exe = std::fs::read_link(format!("/proc/{pid}/exe")).ok()?;
        let m = std::fs::metadata(format!("/proc/{pid}/exe")).ok()?;
        let comm = std::fs::read_to_string(format!("/proc/{pid}/comm"))
            .map(|c| c.trim().to_string())
            .unwrap_or_default();
        let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
        // Fields after the command name (which may hold spaces, in parentheses).
        let rest = &stat[stat.rfind(')')? + 2..];
        let start_ticks = rest.split_whitespace().nth(19)?.parse().ok()?;
        Some(ProcessInfo {
            pid,
            exe,
            exe_file: (m.dev(), m.ino()),
            comm,
            start_ticks,
        })
    }

    /// "pid N (comm, /path/to/exe)".
    pub fn describe(&self) -> String {
        format!("pid {} ({}, {})", self.pid, self.comm, self.exe.display())
    }
}

/// This process's start time (ticks since boot), which the daemon publishes beside its pid.
pub fn own_start_ticks() -> u64 {
    ProcessInfo::of(std::process::id() as i32).map_or(0, |p| p.start_ticks)
}

/// The executables that are rollwatchd: `rollwatchd` beside this program (an install puts
/// the three binaries side by side, as does cargo in target/), and /usr/bin/rollwatchd.
fn rollwatchd_files() -> Vec<(u64, u64)> {
    let mut paths: Vec<PathBuf> = vec![PathBuf::from("/usr/bin/rollwatchd")];
    if let Some(dir) = std::env::current_exe()
        .ok()
        .and_then(|e| e.parent().map(Path::to_path_buf))
    {
        paths.push(dir.join("rollwatchd"));
    }
    paths
        .iter()
        .filter_map(|p| std::fs::metadata(p).ok())
        .map(|m| (m.dev(), m.ino()))
        .collect()
}

/// Is `pid` rollwatchd (or this very process: the demo runs the daemon in process)?
/// `Err` says what it is instead.
pub fn is_rollwatchd(pid: i32) -> Result<ProcessInfo, String> {
    let Some(p) = ProcessInfo::of(pid) else {
        return Err(format!("pid {pid} (its process cannot be read)"));
    };
    if pid == std::process::id() as i32 || rollwatchd_files().contains(&p.exe_file) {
        Ok(p)
    } else {
        Err(p.describe())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn this_process_is_read_and_counts_as_the_daemon_it_runs() {
        let me = std::process::id() as i32;
        let p = ProcessInfo::of(me).unwrap();
        assert!(p.start_ticks > 0);
        assert_eq!(p.start_ticks, own_start_ticks());
        assert!(is_rollwatchd(me).is_ok());
        // Another program (pid 1, init) is not rollwatchd.
        if let Err(why) = is_rollwatchd(1) {
            assert!(why.starts_with("pid 1 "), "{why}");
        }
        assert!(is_rollwatchd(-5).is_err());
    }
}
