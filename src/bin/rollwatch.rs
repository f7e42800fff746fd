//! The `rollwatch` binary; its code is the `rollwatch_cli` crate (see ARCHITECTURE.md for why the
//! binaries are defined here).

fn main() -> std::process::ExitCode {
    rollwatch_cli::main()
}
