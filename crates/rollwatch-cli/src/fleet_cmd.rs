//! `rollwatch fleet`: the office's view of a fleet (the code is rollwatch-fleet's
//! `office_run`; here the options and the defaults from a configuration's [fleet]).

use crate::Failure;
use crate::args::FleetArgs;
use crate::load_client_config;

pub fn run(args: FleetArgs) -> Result<(), Failure> {
    let FleetArgs {
        fleet,
        connect,
        tls_root_ca,
        tls_cert,
        tls_key,
        config,
        json,
        on_alarm,
        for_s,
    } = args;
    let from_file = if config.is_some() || fleet.is_none() || connect.is_empty() {
        Some(load_client_config(config.as_deref())?.daemon.fleet)
    } else {
        None
    };
    let f = from_file.unwrap_or_default();
    let fleet = fleet.unwrap_or_else(|| f.fleet.clone());
    if fleet.is_empty() {
        return Err(Failure::new(
            rollwatch_io::exit::USAGE,
            "--fleet NAME, or a configuration with a [fleet] table",
        ));
    }
    rollwatch_io::config::check_key_name(&fleet)
        .map_err(|e| Failure::new(rollwatch_io::exit::USAGE, format!("--fleet {e}")))?;
    let endpoints = if connect.is_empty() {
        f.endpoints.clone()
    } else {
        connect
    };
    if endpoints.is_empty() {
        return Err(Failure::new(
            rollwatch_io::exit::USAGE,
            "--connect ENDPOINT (e.g. tcp/127.0.0.1:7447), or a [fleet] table with endpoints",
        ));
    }
    let file_tls = rollwatch_fleet::link::TlsFiles::of(&f);
    let opts = rollwatch_fleet::office_run::OfficeOptions {
        fleet,
        mode: f.mode,
        endpoints,
        tls: rollwatch_fleet::link::TlsFiles {
            root_ca: tls_root_ca.or(file_tls.root_ca),
            cert: tls_cert.or(file_tls.cert),
            key: tls_key.or(file_tls.key),
        },
        json,
        on_alarm,
        for_s,
    };
    rollwatch_fleet::office_run::run(&opts, crate::fleet_screen::run_screen)
        .map_err(|e| Failure::new(rollwatch_io::exit::UNAVAILABLE, e.to_string()))
}
