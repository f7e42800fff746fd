//! The checks every table shares: numbers against ranges with their unit explained,
//! names, and the rule that every problem is kept and reported.

use std::ops::Range;

use toml::Spanned;

use super::MAX_NAME_CHARS;
use super::error::{ConfigError, Locator};

/// Checks the numbers of one table against open or closed ranges and explains the unit;
/// `num_*` record a problem and go on (NaN for the value), so that every bad value of
/// the table is reported; a range whose bound is NaN (its own value was bad) is not
/// checked, so one mistake does not cause others.
pub(super) struct Check<'a, 'b> {
    locate: &'a Locator<'b>,
    table: &'a str,
    errors: std::cell::RefCell<Vec<ConfigError>>,
}

impl<'a, 'b> Check<'a, 'b> {
    pub(super) fn new(locate: &'a Locator<'b>, table: &'a str) -> Check<'a, 'b> {
        Check {
            locate,
            table,
            errors: Default::default(),
        }
    }

    pub(super) fn note(&self, e: ConfigError) {
        self.errors.borrow_mut().push(e);
    }

    pub(super) fn num_range(
        &self,
        name: &str,
        v: &Spanned<f64>,
        lo: f64,
        lo_inclusive: bool,
        hi: f64,
        what: &str,
    ) -> f64 {
        let checked = if lo.is_nan() || hi.is_nan() {
            self.range(name, v, f64::MIN, true, f64::MAX, what)
        } else {
            self.range(name, v, lo, lo_inclusive, hi, what)
        };
        checked.unwrap_or_else(|e| {
            self.note(e);
            f64::NAN
        })
    }

    pub(super) fn num_positive(&self, name: &str, v: &Spanned<f64>, hi: f64, what: &str) -> f64 {
        self.num_range(name, v, 0.0, false, hi, what)
    }

    /// Every problem noted, or `Ok`.
    pub(super) fn done(self) -> Result<(), ConfigError> {
        ConfigError::combine(self.errors.into_inner())
    }
}

impl Check<'_, '_> {
    pub(super) fn key(&self, name: &str) -> String {
        format!("{}.{}", self.table, name)
    }

    pub(super) fn fail(&self, name: &str, v: &Spanned<f64>, why: String) -> ConfigError {
        let mut e = self.locate.at(v.span(), &self.key(name), why);
        e.value = Some(v.get_ref().to_string().into());
        e
    }

    /// `lo < v <= hi` (or `lo <= v` when `lo_inclusive`).
    pub(super) fn range(
        &self,
        name: &str,
        v: &Spanned<f64>,
        lo: f64,
        lo_inclusive: bool,
        hi: f64,
        what: &str,
    ) -> Result<f64, ConfigError> {
        let x = *v.get_ref();
        if !x.is_finite() {
            return Err(self.fail(name, v, format!("must be a finite number ({what})")));
        }
        let low_ok = if lo_inclusive { x >= lo } else { x > lo };
        if !low_ok {
            let op = if lo_inclusive { ">=" } else { ">" };
            return Err(self.fail(name, v, format!("must be {op} {lo} ({what})")));
        }
        if x > hi {
            return Err(self.fail(
                name,
                v,
                format!("must be <= {hi} ({what}); is the unit right?"),
            ));
        }
        Ok(x)
    }
}

/// The value of `r`, or `None` with its error kept in `errs`.
pub(super) fn kept<T>(errs: &mut Vec<ConfigError>, r: Result<T, ConfigError>) -> Option<T> {
    r.map_err(|e| errs.push(e)).ok()
}

/// A vehicle, sensor or layout name: at most [`MAX_NAME_CHARS`] characters, none of them
/// control characters (names go into every blob, log line and screen).
pub(super) fn check_name(
    locate: &Locator<'_>,
    span: Range<usize>,
    key: &str,
    name: &str,
) -> Result<(), ConfigError> {
    let n = name.chars().count();
    if n > MAX_NAME_CHARS || name.chars().any(char::is_control) {
        return Err(locate.at(
            span,
            key,
            format!(
                "{n} characters: a name has at most {MAX_NAME_CHARS} and no control characters"
            ),
        ));
    }
    Ok(())
}
