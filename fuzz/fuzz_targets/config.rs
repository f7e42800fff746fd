//! The configuration loader on arbitrary text: an error or a configuration, never a
//! panic; an accepted configuration passes the whole-vehicle checks.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    if let Ok(cfg) = rollwatch_io::config::parse(text, std::path::Path::new("fuzz.toml")) {
        rollwatch_io::config::check_vehicle(&cfg).expect("an accepted vehicle is physical");
    }
});
