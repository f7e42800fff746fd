//! The recorded scenarios of `replay/`, built into the binaries so that `rollwatch demo`,
//! `rollwatch simulate NAME` and `rollwatch replay` work from any folder — with the
//! vehicles those made for a vehicle of their own (`[scenario] config`) name, built in
//! too. Only their definitions are built in: a log is generated from its scenario when
//! needed (the generator is deterministic; tests/it/scenarios.rs checks that the
//! committed logs are exactly what it makes).

use std::path::{Path, PathBuf};

use rollwatch_core::vehicle::VehicleConfig;

use crate::config::ConfigError;
use crate::simulate::{Scenario, ScenarioError};

/// Name and scenario text of each: every scenario of `replay/`.
pub const SCENARIOS: [(&str, &str); 9] = [
    (
        "contour-15",
        include_str!("../../../replay/contour-15.toml"),
    ),
    (
        "downhill-25",
        include_str!("../../../replay/downhill-25.toml"),
    ),
    (
        "draining-tank-contour",
        include_str!("../../../replay/draining-tank-contour.toml"),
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
        "raise-full-sprayer",
        include_str!("../../../replay/raise-full-sprayer.toml"),
    ),
    (
        "turn-uphill-22-sprayer",
        include_str!("../../../replay/turn-uphill-22-sprayer.toml"),
    ),
];

/// A vehicle configuration built in for the scenarios made for it: its path in the
/// source tree (what the scenarios' `config` names, relative to `replay/`), its text,
/// and the implement files it lists, by the name it lists them with.
pub struct BuiltInVehicle {
    pub path: &'static str,
    pub text: &'static str,
    pub files: &'static [(&'static str, &'static str)],
}

/// The vehicles the scenarios of `replay/` name.
pub const VEHICLES: [BuiltInVehicle; 1] = [BuiltInVehicle {
    path: "config/examples/mounted-sprayer-tractor.toml",
    text: include_str!("../../../config/examples/mounted-sprayer-tractor.toml"),
    files: &[(
        "../implements/mounted-sprayer.toml",
        include_str!("../../../config/implements/mounted-sprayer.toml"),
    )],
}];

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

/// The vehicle a scenario is judged against, and where it came from.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ScenarioVehicle {
    /// The scenario names none: the built-in paper tractor.
    PaperTractor,
    /// A file beside the scenario's file (its `config`, relative to it).
    File(PathBuf),
    /// A built-in scenario's vehicle, built in too (its path in the source tree).
    BuiltIn(&'static str),
}

impl ScenarioVehicle {
    /// As a summary names it.
    pub fn describe(&self) -> String {
        match self {
            ScenarioVehicle::PaperTractor => "the built-in paper tractor".into(),
            ScenarioVehicle::File(p) => p.display().to_string(),
            ScenarioVehicle::BuiltIn(p) => format!("{p} (built in)"),
        }
    }
}

/// Why a scenario's vehicle could not be had.
#[derive(Debug)]
pub enum VehicleError {
    Config(ConfigError),
    /// A built-in scenario names a vehicle that is not built in (a build defect: the
    /// unit test below catches it).
    NotBuiltIn(String),
}

impl std::fmt::Display for VehicleError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            VehicleError::Config(e) => write!(f, "{e}"),
            VehicleError::NotBuiltIn(c) => write!(f, "{c}: a vehicle that is not built in"),
        }
    }
}

impl From<ConfigError> for VehicleError {
    fn from(e: ConfigError) -> Self {
        VehicleError::Config(e)
    }
}

/// Where the vehicle of `sc` (from `origin`) is.
pub fn vehicle_of(sc: &Scenario, origin: &ScenarioOrigin) -> ScenarioVehicle {
    match (&sc.scenario.config, origin) {
        (None, _) => ScenarioVehicle::PaperTractor,
        (Some(c), ScenarioOrigin::File(p)) => {
            ScenarioVehicle::File(p.parent().unwrap_or(Path::new("")).join(c))
        }
        (Some(c), ScenarioOrigin::BuiltIn(_)) => {
            let named = Path::new(c).file_name();
            VEHICLES
                .iter()
                .find(|v| Path::new(v.path).file_name() == named)
                .map_or_else(
                    || ScenarioVehicle::File(Path::new("replay").join(c)),
                    |v| ScenarioVehicle::BuiltIn(v.path),
                )
        }
    }
}

/// The vehicle `v`, read and validated.
pub fn load_vehicle(v: &ScenarioVehicle) -> Result<VehicleConfig, VehicleError> {
    match v {
        ScenarioVehicle::PaperTractor => Ok(crate::config_source::load_from(
            &crate::config_source::Origin::BuiltIn,
        )?),
        ScenarioVehicle::File(p) => Ok(crate::config::load(p)?),
        ScenarioVehicle::BuiltIn(path) => {
            let b = VEHICLES
                .iter()
                .find(|b| b.path == *path)
                .ok_or_else(|| VehicleError::NotBuiltIn(path.to_string()))?;
            let label = PathBuf::from(format!("(built-in)/{}", b.path));
            Ok(crate::config::parse_with_files(b.text, &label, b.files)?)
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
    fn every_scenario_of_replay_is_built_in_with_its_vehicle_and_names_resolve_either_way() {
        let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../../replay");
        let mut on_disk: Vec<String> = std::fs::read_dir(dir)
            .unwrap()
            .flatten()
            .filter_map(|e| {
                let n = e.file_name().to_string_lossy().to_string();
                (n.ends_with(".toml") && !n.ends_with(".expect.toml"))
                    .then(|| n.trim_end_matches(".toml").to_string())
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
        // Each built-in scenario's vehicle is built in, loads, and is the file's.
        for (name, _) in super::SCENARIOS {
            let (sc, origin) = super::resolve(name).unwrap();
            let v = super::vehicle_of(&sc, &origin);
            let cfg = super::load_vehicle(&v).unwrap_or_else(|e| panic!("{name}: {e}"));
            match (&sc.scenario.config, &v) {
                (None, super::ScenarioVehicle::PaperTractor) => {}
                (Some(_), super::ScenarioVehicle::BuiltIn(path)) => {
                    let file = concat!(env!("CARGO_MANIFEST_DIR"), "/../../").to_string() + path;
                    let from_disk = crate::config::load(std::path::Path::new(&file)).unwrap();
                    assert_eq!(format!("{cfg:?}"), format!("{from_disk:?}"), "{name}");
                }
                other => panic!("{name}: {other:?}"),
            }
            if let Some(i) = sc.scenario.implement.as_deref().filter(|i| *i != "none") {
                assert!(cfg.implements.iter().any(|x| x.name == i), "{name}: {i}");
            }
        }
    }
}
