//! A configuration problem and where it is: byte spans turned into `file:line:column`,
//! keys shown as `[table] key`, unknown keys answered with the nearest known one.

use std::fmt;
use std::ops::Range;
use std::path::{Path, PathBuf};

impl crate::exit::ExitStatus for ConfigError {
    fn exit_status(&self) -> u8 {
        crate::exit::CONFIG
    }
}

/// A configuration problem, located in its file; `also` holds the others found in the
/// same file (every one is reported, not only the first).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ConfigError {
    pub file: PathBuf,
    /// 1-based line and column; 0 when the problem has no place (unreadable file).
    pub line: usize,
    pub column: usize,
    /// Dotted key path, e.g. `tractor.cg_height_m`; empty for syntax errors.
    pub key: String,
    /// The offending value as written, when there is one.
    pub value: Option<Box<str>>,
    pub message: String,
    /// Further problems of the same file, in the order found.
    pub also: Box<[ConfigError]>,
}

impl ConfigError {
    /// The first of `errors` in file order, carrying the others; `Ok` when there are
    /// none.
    pub(super) fn combine(errors: Vec<ConfigError>) -> Result<(), ConfigError> {
        let mut errors: Vec<ConfigError> = errors
            .into_iter()
            .flat_map(|mut e| {
                let also = std::mem::take(&mut e.also);
                std::iter::once(e).chain(also.into_vec())
            })
            .collect();
        if errors.is_empty() {
            return Ok(());
        }
        errors.sort_by_key(|e| (e.line, e.column));
        let mut first = errors.remove(0);
        first.also = errors.into_boxed_slice();
        Err(first)
    }

    /// This problem and the others, one per item.
    pub fn all(&self) -> impl Iterator<Item = &ConfigError> {
        std::iter::once(self).chain(self.also.iter())
    }
}

impl fmt::Display for ConfigError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        self.fmt_one(f)?;
        for e in &self.also {
            // The binaries print "error: " before the first line.
            write!(f, "\nerror: ")?;
            e.fmt_one(f)?;
        }
        Ok(())
    }
}

impl ConfigError {
    fn fmt_one(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.file.display())?;
        if self.line > 0 {
            write!(f, ":{}:{}", self.line, self.column)?;
        }
        write!(f, ": ")?;
        if !self.key.is_empty() {
            write!(f, "{}", display_key(&self.key))?;
            if let Some(v) = &self.value {
                write!(f, " = {v}")?;
            }
            write!(f, ": ")?;
        }
        write!(f, "{}", self.message)
    }
}

impl std::error::Error for ConfigError {}

/// `tractor.mass_kg` → `[tractor] mass_kg`; top-level keys stay as they are.
pub(super) fn display_key(key: &str) -> String {
    const TABLES: [&str; 10] = [
        "tractor",
        "tyres",
        "suspension",
        "realtime",
        "implement",
        "sensor",
        "can_layout",
        "daemon",
        "estimator",
        "fleet",
    ];
    match key.split_once('.') {
        Some((table, rest)) => format!("[{table}] {rest}"),
        None if TABLES.contains(&key) => format!("[{key}]"),
        None => key.to_string(),
    }
}

/// Turns byte spans into `file:line:column` errors.
pub(super) struct Locator<'a> {
    pub(super) text: &'a str,
    pub(super) file: &'a Path,
    /// Implement files known without the disk (a built-in vehicle's), by the name its
    /// `implement_files` gives them.
    pub(super) files: &'a [(&'a str, &'a str)],
}

impl Locator<'_> {
    pub(super) fn at(&self, span: Range<usize>, key: &str, message: String) -> ConfigError {
        let (line, column) = line_column(self.text, span.start);
        ConfigError {
            file: self.file.to_path_buf(),
            line,
            column,
            key: key.to_string(),
            value: None,
            message,
            also: Box::default(),
        }
    }

    pub(super) fn toml_error(&self, e: &toml::de::Error) -> ConfigError {
        let (line, column) = e
            .span()
            .map(|s| line_column(self.text, s.start))
            .unwrap_or((0, 0));
        let mut message = e.message().trim().to_string();
        if let Some(hint) = unknown_key_hint(&message) {
            message.push_str(&hint);
        }
        ConfigError {
            file: self.file.to_path_buf(),
            line,
            column,
            key: String::new(),
            value: None,
            message,
            also: Box::default(),
        }
    }
}

pub(super) fn line_column(text: &str, offset: usize) -> (usize, usize) {
    let before = &text[..offset.min(text.len())];
    let line = before.matches('\n').count() + 1;
    let column = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
    (line, column)
}

/// serde says "unknown field `x`, expected one of `a`, `b`"; add "did you mean `a`?".
pub(super) fn unknown_key_hint(message: &str) -> Option<String> {
    let (_, best) = unknown_key(message)?;
    best.map(|b| format!(" (did you mean `{b}`?)"))
}

/// The unknown key of serde's "unknown field `x`, expected one of `a`, `b`", and the
/// known key it nearly is (if one is near enough).
pub(super) fn unknown_key(message: &str) -> Option<(String, Option<String>)> {
    let rest = message.trim().strip_prefix("unknown field `")?;
    let (unknown, expected) = rest.split_once('`')?;
    let best = expected
        .split('`')
        .skip(1)
        .step_by(2)
        .map(|k| (strsim::jaro_winkler(unknown, k), k))
        .max_by(|a, b| a.0.total_cmp(&b.0))
        .filter(|b| b.0 > 0.8)
        .map(|b| b.1.to_string());
    Some((unknown.to_string(), best))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn line_column_counts_from_one() {
        assert_eq!(line_column("a\nbc = 1", 5), (2, 4));
        assert_eq!(line_column("x", 0), (1, 1));
    }

    #[test]
    fn unknown_key_suggests_nearest() {
        let m = "unknown field `cg_heigth_m`, expected one of `mass_kg`, `cg_height_m`";
        assert_eq!(
            unknown_key_hint(m).unwrap(),
            " (did you mean `cg_height_m`?)"
        );
        assert!(unknown_key_hint("unknown field `zzz`, expected `mass_kg`").is_none());
    }
}
