//! `rollwatch simulate`: a scenario driven into a candump log.

use std::io::Write;
use std::path::Path;

use crate::failure::*;

/// `config`: `--config`; without it the scenario's own `config` (relative to its file),
/// else the usual search.
pub(crate) fn simulate_cmd(
    config: Option<&Path>,
    scenario: &str,
    out: &Path,
    truth: Option<&Path>,
) -> Result<(), Failure> {
    let (sc, origin) = rollwatch_io::builtin_scenarios::resolve(scenario)?;
    let own = sc.scenario.config.as_ref().map(|c| {
        Path::new(scenario)
            .parent()
            .unwrap_or(Path::new(""))
            .join(c)
    });
    let cfg = load_config(config.or(own.as_deref()))?;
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
        "rollwatch: {} ({}): {} frames over {:.1} s → {}",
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
