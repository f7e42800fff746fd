//! The `rollwatch-display` binary; its code is the `rollwatch_display` crate (see ARCHITECTURE.md for why the
//! binaries are defined here).

fn main() -> std::process::ExitCode {
    rollwatch_display::cli::main()
}
