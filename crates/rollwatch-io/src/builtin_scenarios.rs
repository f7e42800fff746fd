//! The recorded scenarios of `replay/` for the default vehicle, built into the binaries so
//! that `rollwatch demo` and `rollwatch simulate NAME` work from any folder (those made for
//! a vehicle of their own, `[scenario] config`, are run from their file). Only their definitions are built
//! in: a log is generated from its scenario when needed (the generator is deterministic;
//! tests/it/scenarios.rs checks that the committed logs are exactly what it makes).

use std::path::{Path, PathBuf};

use crate::simulate::{Scenario, ScenarioError};

/// Name and scenario text of each.
pub const SCENARIOS: [(&str, &str); 7] = [
    (
        "contour-15",
        include_str!("../../../replay/contour-15.toml"),
    ),
    (
        "downhill-25",
        include_str!("../../../replay/downhill-25.toml"),
    ),
    (
        "dropout-slope",
        include_str!("../../../replay/dropout-slope.toml"),
    ),
    (
        "fast-turn-flat",
        include_str!("../../../replay/fast-turn-flat.toml"),
    ),
    (
        "level-field-work",
        include_str!("../../../replay/level-field-work.toml"),
    ),
    (
        "overturn-side-slope",
        include_str!("../../../replay/overturn-side-slope.toml"),
    ),
    (
        "turn-uphill-22-sprayer",
        include_str!("../../../replay/turn-uphill-22-sprayer.toml"),
    ),
];

/// The names of the built-in scenarios.
pub fn names() -> Vec<&'static str> {
    SCENARIOS.iter().map(|(n, _)| *n).collect()
}

/// Where a scenario came from.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ScenarioOrigin {
    File(PathBuf),
    BuiltIn(&'static str),
}

impl ScenarioOrigin {
    pub fn describe(&self) -> String {
        match self {
            ScenarioOrigin::File(p) => p.display().to_string(),
            ScenarioOrigin::BuiltIn(n) => format!("{n} (built in)"),
        }
    }
}

/// The scenario `arg` names: an existing file, else a built-in scenario by its name —
/// `contour-15`, `contour-15.toml` and `replay/contour-15.toml` all name the same one.
pub fn resolve(arg: &str) -> Result<(Scenario, ScenarioOrigin), ScenarioError> {
    let path = Path::new(arg);
    if path.is_file() {
        return Ok((
            Scenario::load(path)?,
            ScenarioOrigin::File(path.to_path_buf()),
        ));
    }
    let name = path
        .file_name()
        .and_then(|n| n.to_str())
        .map_or(arg, |n| n.strip_suffix(".toml").unwrap_or(n));
    match SCENARIOS.iter().find(|(n, _)| *n == name) {
        Some((n, text)) => Ok((
            Scenario::parse(text, &Path::new("replay").join(format!("{n}.toml")))?,
            ScenarioOrigin::BuiltIn(n),
        )),
        None => Err(ScenarioError::NotFound {
            arg: arg.to_string(),
            built_in: names(),
        }),
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn every_scenario_of_replay_is_built_in_and_names_resolve_either_way() {
        let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../../replay");
        let mut on_disk: Vec<String> = std::fs::read_dir(dir)
            .unwrap()
            .flatten()
            .filter_map(|e| {
                let n = e.file_name().to_string_lossy().to_string();
                (n.ends_with(".toml") && !n.ends_with(".expect.toml"))
                    .then(|| n.trim_end_matches(".toml").to_string())
            })
            // A scenario made for a vehicle of its own (`[scenario] config`) is not built
            // in: its vehicle is a file beside it.
            .filter(|n| {
                let text = std::fs::read_to_string(format!("{dir}/{n}.toml")).unwrap();
                crate::simulate::Scenario::parse(&text, std::path::Path::new(n))
                    .unwrap()
                    .scenario
                    .config
                    .is_none()
            })
            .collect();
        on_disk.sort();
        assert_eq!(on_disk, super::names());
        for arg in ["contour-15", "contour-15.toml", "replay/contour-15.toml"] {
            let (sc, _) = super::resolve(arg).unwrap();
            assert!(
                sc.scenario.name.contains("15"),
                "{arg}: {}",
                sc.scenario.name
            );
        }
        let e = super::resolve("nowhere").unwrap_err().to_string();
        assert!(e.contains("built in: contour-15, downhill-25"), "{e}");
    }
}
