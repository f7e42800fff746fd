//! `rollwatch simulate`: a scenario driven into a candump log.

use std::io::Write;
use std::path::Path;

use crate::failure::*;

/// `config`: `--config`; without it the scenario's own `config` (relative to its file;
/// built in with a built-in scenario), else the usual search.
pub(crate) fn simulate_cmd(
    config: Option<&Path>,
    scenario: &str,
    out: &Path,
    truth: Option<&Path>,
) -> Result<(), Failure> {
    let (sc, origin) = rollwatch_io::builtin_scenarios::resolve(scenario)?;
    let (cfg, vehicle) = match (config, &sc.scenario.config) {
        (None, Some(_)) => {
            let v = rollwatch_io::builtin_scenarios::vehicle_of(&sc, &origin);
            let cfg = rollwatch_io::builtin_scenarios::load_vehicle(&v)
                .map_err(|e| Failure::new(rollwatch_io::exit::CONFIG, e.to_string()))?;
            (cfg, v.describe())
        }
        _ => load_named_config(config)?,
    };
    let (frames, t) = rollwatch_io::simulate::simulate(&sc, &cfg)?;
    let to_stdout = out.as_os_str() == "-";
    let sink: Box<dyn Write> = if to_stdout {
        Box::new(std::io::stdout().lock())
    } else {
        Box::new(std::fs::File::create(out).map_err(|e| format!("{}: {e}", out.display()))?)
    };
    let mut w = std::io::BufWriter::new(sink);
    let written = frames
        .iter()
        .try_for_each(|f| rollwatch_io::can::candump::write_frame(&mut w, f))
        .and_then(|_| w.flush());
    match written {
        Ok(()) => {}
        // A reader that has seen enough (`| head`) ends the output, not the run.
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => return Ok(()),
        Err(e) => return Err(format!("{}: {e}", out.display()).into()),
    }
    if let Some(p) = truth {
        std::fs::write(p, rollwatch_io::simulate::truth_csv(&t))
            .map_err(|e| format!("{}: {e}", p.display()))?;
    }
    eprintln!(
        "rollwatch: {} ({}, for {vehicle}): {} frames over {:.1} s → {}",
        sc.scenario.name,
        origin.describe(),
        frames.len(),
        sc.duration_s(),
        if to_stdout {
            "standard output".to_string()
        } else {
            out.display().to_string()
        }
    );
    Ok(())
}
