//! The harnesses' command line: `--name value` after `cargo bench --bench X --` (shared
//! by `latency`, `fleet_load` and `web_load`).
#![allow(dead_code)]

/// The value after `name` on the command line, if given.
pub fn value(name: &str) -> Option<String> {
    let args: Vec<String> = std::env::args().collect();
    args.iter()
        .position(|a| a == name)
        .and_then(|i| args.get(i + 1))
        .cloned()
}
