//! The `rollwatch-fleet` binary; its code is the `rollwatch-fleet` crate (see
//! ARCHITECTURE.md for why the binaries are defined here).

fn main() -> std::process::ExitCode {
    rollwatch_fleet::cli::main()
}
