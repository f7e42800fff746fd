//! `rollwatch check-config`: where the configuration was found, and whether it holds.

use std::io::Write;
use std::path::Path;

use rollwatch_core::vehicle::MassProperties;
use rollwatch_io::config_source::{self, Fallback};

use crate::failure::*;

pub(crate) fn check_config(flag: Option<&Path>, against: Option<&Path>) -> Result<(), Failure> {
    let origin = config_source::locate(flag, Fallback::BuiltIn)?;
    let cfg = config_source::load_from(&origin)?;
    // Valid, but perhaps not a configuration a tractor can be judged by.
    let problems = rollwatch_io::config::judging_problems(&cfg);
    let file = origin
        .path()
        .map_or("(built-in)".into(), |p| p.display().to_string());
    let mut out = std::io::stdout().lock();
    let _ = writeln!(out, "using {}", origin.describe());
    let _ = writeln!(
        out,
        "{file}: {}",
        if problems.is_empty() {
            "ok"
        } else {
            "valid, but not one a tractor can be judged by (below)"
        }
    );
    let _ = writeln!(out, "vehicle: {}", cfg.name);
    let _ = writeln!(out, "model: {}", cfg.model.label());
    for imp in std::iter::once(None).chain(cfg.implements.iter().map(Some)) {
        let m = MassProperties::combine(&cfg.tractor, imp);
        let active = imp.map(|i| i.name.as_str()) == cfg.active_implement.as_deref();
        let _ = writeln!(
            out,
            "{} {:<12} mass {:.0} kg, CG {:.3} m ahead of the rear axle, {:+.3} m left, {:.3} m high",
            if active { "*" } else { " " },
            imp.map_or("(none)", |i| i.name.as_str()),
            m.mass_kg,
            m.cg_x_m,
            m.cg_y_m,
            m.cg_height_m
        );
        // A stateful implement: the other end of its states too.
        if let Some(i) = imp.filter(|i| i.is_stateful()) {
            let full = rollwatch_core::vehicle::ImplementState {
                hitch_pct: 100.0,
                fill_pct: 100.0,
            };
            let m = MassProperties::combine_at(&cfg.tractor, Some(i), full);
            let what = match (i.lift, i.payload) {
                (Some(l), Some(_)) => format!("{} hitch raised, payload full", l.hitch.name()),
                (Some(l), None) => format!("{} hitch raised", l.hitch.name()),
                _ => "payload full".to_string(),
            };
            let _ = writeln!(
                out,
                "  {:<12} mass {:.0} kg, CG {:.3} m ahead of the rear axle, {:+.3} m left, {:.3} m high ({what})",
                "", m.mass_kg, m.cg_x_m, m.cg_y_m, m.cg_height_m
            );
        }
    }
    let _ = writeln!(out, "sensors:");
    for s in &cfg.sensors {
        let _ = writeln!(
            out,
            "  {:<16} {:<13} {:<20} SA 0x{:02X}  PGN {}",
            s.name,
            s.role.name(),
            s.layout.name(),
            s.source_address,
            s.layout.pgn()
        );
    }
    for w in rollwatch_io::config::warnings(&cfg) {
        let _ = writeln!(out, "warning: {w}");
    }
    if let Some(first) = problems.first() {
        let _ = out.flush();
        return Err(Failure::new(
            rollwatch_io::exit::CONFIG,
            format!("{file}: {first}"),
        ));
    }
    let Some(log) = against else {
        return Ok(());
    };
    // The configuration against a recording of the bus: decode's summary of it.
    let _ = writeln!(out);
    let _ = writeln!(out, "against {}:", log.display());
    let _ = out.flush();
    drop(out);
    let f = std::fs::File::open(log).map_err(|e| {
        Failure::new(
            rollwatch_io::exit::NO_INPUT,
            format!("{}: cannot open the log: {e}", log.display()),
        )
    })?;
    let opts = crate::decode::DecodeOptions {
        format: crate::decode::DecodeFormat::Table,
        summary: true,
        si: false,
    };
    let name = log.display().to_string();
    let missing = crate::decode::run(
        Box::new(std::io::BufReader::with_capacity(1 << 16, f)),
        &name,
        Some(&cfg),
        Some(&origin.describe()),
        opts,
    )
    .map_err(|e| match e {
        crate::decode::DecodeError::Io(e) => Failure::new(1, format!("{name}: {e}")),
        crate::decode::DecodeError::NotALog(m) => Failure::new(rollwatch_io::exit::DATA_ERROR, m),
    })?;
    if !missing.is_empty() {
        return Err(Failure::new(
            1,
            format!(
                "{name}: configured sensors that sent nothing: {} (see above for what on the bus could serve)",
                missing.join(", ")
            ),
        ));
    }
    Ok(())
}
