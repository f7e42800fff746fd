//! The file as a whole: every table checked (each even after an earlier one failed),
//! what depends on another part checked once that part is right, then the plain
//! [`VehicleConfig`] built.

use rollwatch_core::vehicle::{Implement, ModelKind, VehicleConfig};

use super::check::{check_name, kept};
use super::error::{ConfigError, Locator};
use super::raw::*;
use super::sensors::{validate_layouts, validate_sensors};
use super::vehicle::{check_support, extreme_states, state_words, suspension_holds, tyres_hold};
use rollwatch_core::vehicle::MAX_IMPLEMENTS;

impl RawConfig {
    pub(super) fn validate(self, locate: &Locator<'_>) -> Result<VehicleConfig, ConfigError> {
        // Every problem of the file is collected, each table and item checked even when
        // an earlier one failed; what depends on a bad part is not checked.
        let mut errs: Vec<ConfigError> = Vec::new();
        if let Some(n) = &self.name {
            if let Err(e) = check_name(locate, n.span(), "name", n.get_ref()) {
                errs.push(e);
            }
        }
        let model = match self.model.get_ref().as_str() {
            "A" | "a" => ModelKind::A,
            "B" | "b" => ModelKind::B,
            "C" | "c" => ModelKind::C,
            "triangle" => ModelKind::Triangle,
            other => {
                errs.push(locate.at(
                    self.model.span(),
                    "model",
                    format!("\"{other}\": must be \"A\", \"B\", \"C\" or \"triangle\""),
                ));
                ModelKind::B
            }
        };
        let tractor = kept(&mut errs, self.tractor.validate(locate));
        let tyres_span = self.tyres.as_ref().map(|t| t.front_vertical_n_per_m.span());
        let tyres_given = self.tyres.is_some();
        let tyres = self.tyres.and_then(|t| kept(&mut errs, t.validate(locate)));
        if !tyres_given && matches!(model, ModelKind::B | ModelKind::C) {
            errs.push(locate.at(
                self.model.span(),
                "model",
                format!(
                    "\"{}\" needs the tyre stiffnesses: add a [tyres] table",
                    model.label()
                ),
            ));
        }
        let suspension_span = self
            .suspension
            .as_ref()
            .map(|s| s.roll_centre_height_m.span());
        let suspension_given = self.suspension.is_some();
        let suspension = match (&tractor, self.suspension) {
            (Some(t), Some(s)) => kept(&mut errs, s.validate(t, locate)),
            _ => None,
        };
        if !suspension_given && model == ModelKind::C {
            errs.push(locate.at(
                self.model.span(),
                "model",
                "\"C\" needs the front suspension: add a [suspension] table".to_string(),
            ));
        }

        // Inline `[[implement]]`s, then the implement files, each checked the same way:
        // errors at the table, or at the file's entry in `implement_files`.
        let inline = self.implement.iter().map(|raw| {
            let at = Placed {
                name_span: raw.get_ref().name.span(),
                name_key: "implement.name",
                span: raw.span(),
                key: "implement",
                label: String::new(),
            };
            (raw.get_ref().validate(locate), at)
        });
        let files = self.implement_files.iter().map(|file| {
            let at = Placed {
                name_span: file.span(),
                name_key: "implement_files",
                span: file.span(),
                key: "implement_files",
                label: format!(" ({})", file.get_ref()),
            };
            (implement_file(locate, file), at)
        });
        let mut implements: Vec<Implement> =
            Vec::with_capacity(self.implement.len() + self.implement_files.len());
        let count = self.implement.len() + self.implement_files.len();
        if count > MAX_IMPLEMENTS {
            // Every envelope is generated at start-up, and the status names the
            // implement by an index a client must be able to list.
            let span = self
                .implement
                .get(MAX_IMPLEMENTS)
                .map(|r| r.span())
                .or_else(|| {
                    self.implement_files
                        .get(MAX_IMPLEMENTS.saturating_sub(self.implement.len()))
                        .map(|f| f.span())
                })
                .unwrap_or(0..0);
            errs.push(locate.at(
                span,
                "implement",
                format!(
                    "{count} implements: at most {MAX_IMPLEMENTS} (each one's envelope is generated at every start; split them across configurations)"
                ),
            ));
        }
        // An implement that failed is reported for what is wrong with it; the
        // active_implement naming it is not a second, misleading problem.
        let mut failed_implements = 0;
        for (validated, at) in inline.chain(files) {
            let Some(imp) = kept(&mut errs, validated) else {
                failed_implements += 1;
                continue;
            };
            if implements.iter().any(|i| i.name == imp.name) {
                errs.push(locate.at(
                    at.name_span.clone(),
                    at.name_key,
                    format!(
                        "\"{}\"{}: two implements have this name",
                        imp.name, at.label
                    ),
                ));
            }
            // An implement may hang outside the wheelbase, but the tractor carrying it
            // must still stand on four wheels on level ground, in every state.
            if let Some(t) = &tractor {
                let fails = extreme_states(Some(&imp))
                    .into_iter()
                    .find_map(|st| check_support(t, Some(&imp), st).err().map(|why| (st, why)));
                if let Some((state, why)) = fails {
                    errs.push(locate.at(
                        at.span.clone(),
                        at.key,
                        format!(
                            "\"{}\"{}: with this implement{} {why}",
                            imp.name,
                            at.label,
                            state_words(Some(&imp), state)
                        ),
                    ));
                }
            }
            implements.push(imp);
        }

        let active_implement = match &self.active_implement {
            None => None,
            Some(s) if s.get_ref() == "none" => None,
            Some(s) => {
                if failed_implements == 0 && !implements.iter().any(|i| &i.name == s.get_ref()) {
                    let known: Vec<_> = implements
                        .iter()
                        .map(|i| format!("\"{}\"", i.name))
                        .collect();
                    errs.push(locate.at(
                        s.span(),
                        "active_implement",
                        format!(
                            "\"{}\": no [[implement]] has this name (known: {}; or \"none\")",
                            s.get_ref(),
                            if known.is_empty() {
                                "none defined".to_string()
                            } else {
                                known.join(", ")
                            }
                        ),
                    ));
                }
                Some(s.get_ref().clone())
            }
        };

        // Whether the tyres and the suspension hold the load: only of parts that are
        // themselves right.
        let parts_ok = errs.is_empty();
        if let (true, Some(tractor), Some(t), Some(span)) = (parts_ok, &tractor, &tyres, tyres_span)
        {
            for imp in std::iter::once(None).chain(implements.iter().map(Some)) {
                for state in extreme_states(imp) {
                    if let Err(why) = tyres_hold(tractor, t, imp, state) {
                        let with = imp
                            .map(|i| format!(" with implement \"{}\"", i.name))
                            .unwrap_or_default();
                        let at = state_words(imp, state);
                        errs.push(locate.at(span.clone(), "tyres", format!("{why}{with}{at}")));
                        break;
                    }
                }
            }
        }
        if let (true, Some(tractor), Some(s), Some(span)) =
            (parts_ok, &tractor, &suspension, suspension_span)
        {
            for imp in std::iter::once(None).chain(implements.iter().map(Some)) {
                for state in extreme_states(imp) {
                    if let Err(why) = suspension_holds(tractor, tyres.as_ref(), s, imp, state) {
                        let with = imp
                            .map(|i| format!(" with implement \"{}\"", i.name))
                            .unwrap_or_default();
                        let at = state_words(imp, state);
                        errs.push(locate.at(
                            span.clone(),
                            "suspension",
                            format!("{why}{with}{at}"),
                        ));
                        break;
                    }
                }
            }
        }
        use rollwatch_core::vehicle::AttitudeFilter;
        let attitude_filter = match self
            .estimator
            .as_ref()
            .and_then(|e| e.attitude_filter.as_ref())
        {
            None => AttitudeFilter::Mahony,
            Some(v) => match v.get_ref().as_str() {
                "mahony" => AttitudeFilter::Mahony,
                "eskf" => AttitudeFilter::Eskf,
                other => {
                    errs.push(locate.at(
                        v.span(),
                        "estimator.attitude_filter",
                        format!("{other:?}: must be \"mahony\" or \"eskf\""),
                    ));
                    AttitudeFilter::Mahony
                }
            },
        };
        let tyre_stiffness_tolerance_pct = match self
            .estimator
            .as_ref()
            .and_then(|e| e.tyre_stiffness_tolerance_pct.as_ref())
        {
            None => 25.0,
            Some(v) => {
                let pct = *v.get_ref();
                if !(0.0..=200.0).contains(&pct) {
                    errs.push(locate.at(
                        v.span(),
                        "estimator.tyre_stiffness_tolerance_pct",
                        format!(
                            "{pct}: must be 0..=200 (%: how much stiffer than [tyres] the tyres may be)"
                        ),
                    ));
                }
                pct
            }
        };
        let mut daemon = super::daemon::settings(
            self.daemon.as_ref(),
            self.realtime.as_ref(),
            self.alarm.as_ref(),
            self.recorder.as_ref(),
            locate,
            &mut errs,
        );
        daemon.fleet = super::fleet::settings(self.fleet.as_ref(), locate, &mut errs);
        let layouts = kept(&mut errs, validate_layouts(&self.can_layout, locate));
        let sensors = layouts
            .as_ref()
            .and_then(|l| kept(&mut errs, validate_sensors(&self.sensor, l, locate)));
        ConfigError::combine(errs)?;
        let (Some(tractor), Some(layouts), Some(sensors)) = (tractor, layouts, sensors) else {
            // Each is None only after an error, and there was none.
            return Err(locate.at(0..0, "", "internal: a part without an error".into()));
        };

        Ok(VehicleConfig {
            daemon,
            estimator: rollwatch_core::vehicle::EstimatorSettings {
                tyre_roll_correction: self
                    .estimator
                    .as_ref()
                    .and_then(|e| e.tyre_roll_correction)
                    .unwrap_or(true),
                tyre_stiffness_tolerance_pct,
                attitude_filter,
            },
            sensors,
            layouts,
            name: self
                .name
                .map(|n| n.into_inner())
                .unwrap_or_else(|| "unnamed tractor".to_string()),
            model,
            tractor,
            tyres,
            suspension,
            implements,
            active_implement,
        })
    }
}

/// One implement file of `implement_files` (a path relative to the vehicle file): read
/// as every configuration file is (a regular file, size-limited), its errors located in
/// it; a file that cannot be read is an error at the list entry.
fn implement_file(
    locate: &Locator<'_>,
    entry: &toml::Spanned<String>,
) -> Result<Implement, ConfigError> {
    let base = locate.file.parent().unwrap_or(std::path::Path::new(""));
    let path = base.join(entry.get_ref());
    let given = locate
        .files
        .iter()
        .find(|(name, _)| *name == entry.get_ref().as_str())
        .map(|(_, text)| text.to_string());
    let text = given
        .map_or_else(|| super::read_text(&path), Ok)
        .map_err(|why| {
            locate.at(
                entry.span(),
                "implement_files",
                format!(
                    "\"{}\": cannot read the implement file {}: {why}",
                    entry.get_ref(),
                    path.display()
                ),
            )
        })?;
    let inner = Locator {
        text: &text,
        file: &path,
        files: &[],
    };
    let raw: RawImplement = toml::from_str(&text).map_err(|e| inner.toml_error(&e))?;
    raw.validate(&inner)
}

/// Where an implement's errors are reported: its table, or its implement file's entry.
struct Placed {
    name_span: std::ops::Range<usize>,
    name_key: &'static str,
    span: std::ops::Range<usize>,
    key: &'static str,
    /// " (implements/x.toml)" for a file, empty inline.
    label: String,
}
