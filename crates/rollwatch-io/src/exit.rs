//! Exit statuses: one table for the three programs (sysexits where one fits), and the
//! trait that derives a status from an error's type, so a binary never picks a number
//! from a message. README's "Exit statuses" lists the same.

/// Done.
pub const OK: u8 = 0;
/// Failed otherwise (the message says why).
pub const FAILED: u8 = 1;
/// Usage: an option or argument that cannot work (clap's own status).
pub const USAGE: u8 = 2;
/// No such implement (EX_USAGE).
pub const NO_SUCH_IMPLEMENT: u8 = 64;
/// The input is invalid: not a candump log, a scenario that does not parse (EX_DATAERR).
pub const DATA_ERROR: u8 = 65;
/// An input file (log, scenario) does not exist or cannot be read (EX_NOINPUT).
pub const NO_INPUT: u8 = 66;
/// No daemon: nothing on the control socket, no rollwatchd publishing or answering
/// (EX_UNAVAILABLE).
pub const UNAVAILABLE: u8 = 69;
/// iceoryx2 cannot be set up (EX_OSERR).
pub const OS_ERROR: u8 = 71;
/// Another rollwatchd or a foreign service holds the services (EX_CANTCREAT).
pub const CANNOT_CREATE: u8 = 73;
/// An output could not be written: the black box lost frames (EX_IOERR).
pub const IO_ERROR: u8 = 74;
/// A switch refused by the rules (EX_TEMPFAIL).
pub const TEMPORARY: u8 = 75;
/// A switch not authorised (EX_NOPERM).
pub const NO_PERMISSION: u8 = 77;
/// The configuration is unreadable or invalid (EX_CONFIG).
pub const CONFIG: u8 = 78;

/// An error that knows the exit status it ends a program with. Implemented beside each
/// error type (`config`, `simulate`, `daemon`), so this table imports nothing.
pub trait ExitStatus: std::fmt::Display {
    fn exit_status(&self) -> u8;
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_table_has_one_meaning_per_status() {
        let all = [
            OK,
            FAILED,
            USAGE,
            NO_SUCH_IMPLEMENT,
            DATA_ERROR,
            NO_INPUT,
            UNAVAILABLE,
            OS_ERROR,
            CANNOT_CREATE,
            IO_ERROR,
            TEMPORARY,
            NO_PERMISSION,
            CONFIG,
        ];
        let mut sorted = all.to_vec();
        sorted.sort();
        sorted.dedup();
        assert_eq!(sorted.len(), all.len());
        // README's table lists exactly these.
        let readme = include_str!("../../../README.md");
        let table = &readme[readme.find("### Exit statuses").unwrap()..];
        for s in all {
            assert!(
                table.contains(&format!("\n| {s} |")),
                "README lacks status {s}"
            );
        }
    }
}
