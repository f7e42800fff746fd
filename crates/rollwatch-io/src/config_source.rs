//! Where rollwatch's programs find their configuration — one order for all three:
//!
//! 1. `--config FILE`;
//! 2. `$ROLLWATCH_CONFIG` (a path; empty counts as unset);
//! 3. the system file, [`SYSTEM_CONFIG`];
//! 4. the built-in paper tractor (config/rollwatch.toml as it was built), for the programs
//!    that need no more than a vehicle and the default service names: every `rollwatch`
//!    command and `rollwatch-display`; never `rollwatchd`, which must not watch a real
//!    tractor with the paper's.
//!
//! A file named by 1–3 that cannot be read is an error, never a reason to fall back.
//! `rollwatch check-config` prints which one is used.

use std::path::{Path, PathBuf};

use crate::config::{ConfigError, load, parse};
use rollwatch_core::vehicle::VehicleConfig;

/// The system-wide configuration.
pub const SYSTEM_CONFIG: &str = "/etc/rollwatch/rollwatch.toml";
/// The environment variable that names a configuration.
pub const ENV_VAR: &str = "ROLLWATCH_CONFIG";
/// The paper's tractor (Tables 1–3) with its sensors, built into every binary.
pub const BUILT_IN: &str = include_str!("../../../config/rollwatch.toml");

/// Where a configuration came from.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Origin {
    Flag(PathBuf),
    Env(PathBuf),
    System(PathBuf),
    BuiltIn,
}

/// May the search end at the built-in paper tractor?
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Fallback {
    BuiltIn,
    /// No: a configuration file is required (the daemon).
    Required,
}

impl Origin {
    /// The file, if any.
    pub fn path(&self) -> Option<&Path> {
        match self {
            Origin::Flag(p) | Origin::Env(p) | Origin::System(p) => Some(p),
            Origin::BuiltIn => None,
        }
    }

    /// "FILE (from --config)", "the built-in paper tractor (no --config, …)".
    pub fn describe(&self) -> String {
        match self {
            Origin::Flag(p) => format!("{} (--config)", p.display()),
            Origin::Env(p) => format!("{} (${ENV_VAR})", p.display()),
            Origin::System(p) => format!("{} (the system file)", p.display()),
            Origin::BuiltIn => format!(
                "the built-in paper tractor (no --config, no ${ENV_VAR}, no {SYSTEM_CONFIG})"
            ),
        }
    }
}

/// Finds the configuration by the order above (the system file at `system`).
pub fn locate_with(
    flag: Option<&Path>,
    env: Option<&std::ffi::OsStr>,
    system: &Path,
    fallback: Fallback,
) -> Result<Origin, ConfigError> {
    if let Some(p) = flag {
        return Ok(Origin::Flag(p.to_path_buf()));
    }
    if let Some(v) = env.filter(|v| !v.is_empty()) {
        return Ok(Origin::Env(PathBuf::from(v)));
    }
    if std::fs::symlink_metadata(system).is_ok() {
        return Ok(Origin::System(system.to_path_buf()));
    }
    match fallback {
        Fallback::BuiltIn => Ok(Origin::BuiltIn),
        Fallback::Required => Err(ConfigError {
            file: system.to_path_buf(),
            line: 0,
            column: 0,
            key: String::new(),
            value: None,
            message: format!(
                "no configuration: give --config FILE, set ${ENV_VAR}, or install {}",
                system.display()
            ),
            also: Box::default(),
        }),
    }
}

/// [`locate_with`] on this process's `--config`, environment and system file.
pub fn locate(flag: Option<&Path>, fallback: Fallback) -> Result<Origin, ConfigError> {
    locate_with(
        flag,
        std::env::var_os(ENV_VAR).as_deref(),
        Path::new(SYSTEM_CONFIG),
        fallback,
    )
}

/// The configuration `origin` names, read and validated.
pub fn load_from(origin: &Origin) -> Result<VehicleConfig, ConfigError> {
    match origin.path() {
        Some(p) => load(p),
        None => parse(BUILT_IN, Path::new("(built-in)/rollwatch.toml")),
    }
}

/// [`find`] for a client of the daemon: a file with only `[daemon]` (and the other
/// client tables) is taken ([`crate::config::load_client`]).
pub fn find_client(
    flag: Option<&Path>,
    fallback: Fallback,
) -> Result<(VehicleConfig, Origin), ConfigError> {
    let origin = locate(flag, fallback)?;
    let cfg = match origin.path() {
        Some(p) => crate::config::load_client(p, BUILT_IN)?,
        None => load_from(&origin)?,
    };
    Ok((cfg, origin))
}

/// [`locate`] and [`load_from`] in one.
pub fn find(
    flag: Option<&Path>,
    fallback: Fallback,
) -> Result<(VehicleConfig, Origin), ConfigError> {
    let origin = locate(flag, fallback)?;
    Ok((load_from(&origin)?, origin))
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::ffi::OsStr;

    #[test]
    fn the_order_is_flag_environment_system_built_in() {
        let d = std::env::temp_dir().join(format!("rw-cfgsrc-{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        let sys = d.join("system.toml");
        let none = d.join("absent.toml");
        let f = Path::new("/x/flag.toml");
        let e = OsStr::new("/x/env.toml");
        let at = |flag, env, system: &Path, fb| locate_with(flag, env, system, fb);
        assert_eq!(
            at(Some(f), Some(e), &sys, Fallback::Required).unwrap(),
            Origin::Flag(f.into())
        );
        assert_eq!(
            at(None, Some(e), &sys, Fallback::Required).unwrap(),
            Origin::Env("/x/env.toml".into())
        );
        std::fs::write(&sys, BUILT_IN).unwrap();
        assert_eq!(
            at(None, Some(OsStr::new("")), &sys, Fallback::Required).unwrap(),
            Origin::System(sys.clone())
        );
        assert_eq!(
            at(None, None, &none, Fallback::BuiltIn).unwrap(),
            Origin::BuiltIn
        );
        let err = at(None, None, &none, Fallback::Required).unwrap_err();
        assert!(err.message.contains("no configuration"), "{err}");
    }

    #[test]
    fn the_built_in_configuration_is_the_paper_tractor() {
        let cfg = load_from(&Origin::BuiltIn).unwrap();
        assert!(cfg.name.starts_with("Paper tractor"));
        assert!(!cfg.sensors.is_empty());
    }
}
