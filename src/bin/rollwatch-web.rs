//! The `rollwatch-web` binary; its code is the `rollwatch-web` crate (see
//! ARCHITECTURE.md for why the binaries are defined here).

fn main() -> std::process::ExitCode {
    rollwatch_web::cli::main()
}
