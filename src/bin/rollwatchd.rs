//! The `rollwatchd` binary; its code is the `rollwatchd` crate (see ARCHITECTURE.md for why the
//! binaries are defined here).

fn main() -> std::process::ExitCode {
    rollwatchd::cli::main()
}
