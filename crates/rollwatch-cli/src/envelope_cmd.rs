//! `rollwatch envelope`: the envelope generated and shown as a table, CSV, JSON or a plot.

use std::time::Instant;

use rollwatch_core::envelope::EnvelopeFamily;
use rollwatch_core::envelope::{Envelope, EnvelopeRequest};
use rollwatch_core::model::rigid::PivotCase;
use rollwatch_core::vehicle::{ImplementState, MassProperties, ModelKind, VehicleConfig};
use rollwatch_io::exit::ExitStatus;

use crate::args::*;
use crate::failure::*;

pub(crate) fn envelope(args: EnvelopeArgs) -> Result<(), Failure> {
    // Meaningless together: refused before any work (exit 2), as a usage error.
    if args.cbor.as_deref().is_some_and(|p| p.as_os_str() == "-")
        && !matches!(args.format, Format::Table)
    {
        return Err(Failure::new(
            2,
            "--cbor - writes the envelope's CBOR to standard output: a --format has nowhere to go (write the CBOR to a file, or drop --format)",
        ));
    }
    let cfg = load_config(args.config.as_deref())?;
    let model = match args.model {
        None => cfg.model,
        Some(ModelArg::A) => ModelKind::A,
        Some(ModelArg::B) => ModelKind::B,
        Some(ModelArg::C) => ModelKind::C,
        Some(ModelArg::Triangle) => ModelKind::Triangle,
    };
    let implement = match args.implement.as_deref() {
        None => cfg.active_implement.clone(),
        Some("none") => None,
        Some(name) => {
            rollwatch_io::replay::implement_index(&cfg, Some(name))
                .map_err(|e| Failure::new(e.exit_status(), format!("--implement {name}: {e}")))?;
            Some(name.to_string())
        }
    };
    let stateful = implement
        .as_deref()
        .and_then(|n| cfg.implement(n))
        .filter(|i| i.is_stateful());
    if (args.state.is_some() || args.family) && stateful.is_none() {
        let what = if args.family { "--family" } else { "--state" };
        return Err(Failure::new(
            2,
            format!(
                "{what}: implement {} has no hitch and no payload: its envelope has no state",
                implement
                    .as_deref()
                    .map_or("none".into(), |n| format!("\"{n}\""))
            ),
        ));
    }
    let state = match &args.state {
        None => None,
        Some(text) => Some(
            parse_state(text).map_err(|why| Failure::new(2, format!("--state {text}: {why}")))?,
        ),
    };
    let req = EnvelopeRequest {
        model,
        pivot: match args.pivot {
            PivotArg::Stop => PivotCase::Stop,
            PivotArg::Zero => PivotCase::Zero,
        },
        implement,
        state,
        step_deg: args.step,
    };

    if let Some(path) = &args.plot {
        crate::plot::chart_format(path).map_err(|e| Failure::new(2, e.to_string()))?;
    }
    if args.family {
        return family(&cfg, &req, &args);
    }

    let started = Instant::now();
    // A stateful implement without --state: what rollwatchd uses while it does not know
    // the hitch and the fill — the worst of every state of its family — not the most
    // favourable state (lowered and empty), which the envelope was before.
    let (env, shown) = match (stateful, req.state) {
        (Some(imp), None) => {
            if req.pivot != PivotCase::Stop {
                return Err(Failure::new(
                    2,
                    format!(
                        "--pivot zero: implement \"{}\"'s family (its unknown state) is solved at the bump stop; give --state hitch=H,fill=F",
                        imp.name
                    ),
                ));
            }
            let step_deg = if req.step_deg == rollwatch_core::envelope::DEFAULT_STEP_DEG {
                rollwatch_core::envelope::family_step_deg(req.model)
            } else {
                req.step_deg
            };
            eprintln!(
                "rollwatch: generating the model {} envelope of \"{}\" with implement {} in an unknown state (the worst of every hitch × fill state, as rollwatchd until it knows them), σ step {step_deg}°…",
                req.model.label(),
                cfg.name,
                imp.name,
            );
            let grid = rollwatch_core::envelope::StateGrid::for_implement(imp, req.model);
            let fam = EnvelopeFamily::generate(&cfg, req.model, &imp.name, grid, step_deg)
                .map_err(|e| Failure::new(1, e.to_string()))?;
            let range = StateRange::of(&fam);
            (fam.min_envelope().clone(), ShownState::Unknown(range))
        }
        (_, state) => {
            eprintln!(
                "rollwatch: generating the model {} envelope of \"{}\" ({} implement), σ step {}°…",
                req.model.label(),
                cfg.name,
                req.implement.as_deref().unwrap_or("no"),
                req.step_deg
            );
            let env = Envelope::generate(&cfg, &req).map_err(|e| Failure::new(1, e.to_string()))?;
            (env, state.map_or(ShownState::Stateless, ShownState::Known))
        }
    };
    eprintln!(
        "rollwatch: {} σ points in {:.1} ms",
        env.nodes().count(),
        started.elapsed().as_secs_f64() * 1e3
    );

    let cbor_to_stdout = args.cbor.as_deref().is_some_and(|p| p.as_os_str() == "-");
    if let Some(path) = args.cbor.as_deref().filter(|_| !cbor_to_stdout) {
        std::fs::write(path, env.to_cbor()).map_err(|e| {
            Failure::new(
                1,
                format!("{}: cannot write the CBOR envelope: {e}", path.display()),
            )
        })?;
        eprintln!("rollwatch: envelope written to {}", path.display());
    }
    if let Some(path) = &args.plot {
        crate::plot::write_chart(&env, shown.title_words().as_deref(), path)
            .map_err(|e| Failure::new(1, e.to_string()))?;
        eprintln!("rollwatch: chart written to {}", path.display());
    }

    // Standard output carries the blob (`--cbor -`) or the table, CSV or JSON.
    let bytes = if cbor_to_stdout {
        env.to_cbor()
    } else {
        match args.format {
            Format::Table => table(&cfg, &env, &shown),
            Format::Csv => csv(&env),
            Format::Json => json(&env, &shown),
        }
        .into_bytes()
    };
    write_stdout(&bytes)
}

/// The state an envelope is shown for: an implement without one, a given state, or
/// the unknown state (the worst of the family) with the range over the states.
pub(crate) enum ShownState {
    Stateless,
    Known(ImplementState),
    Unknown(StateRange),
}

/// The least and the greatest min β1 over a family's states, and where.
pub(crate) struct StateRange {
    states: usize,
    worst: (f64, ImplementState),
    best: (f64, ImplementState),
}

impl StateRange {
    fn of(fam: &EnvelopeFamily) -> StateRange {
        let g = fam.grid();
        let mut worst = (f64::INFINITY, ImplementState::LOWERED_EMPTY);
        let mut best = (f64::NEG_INFINITY, ImplementState::LOWERED_EMPTY);
        for i in 0..g.hitch_nodes {
            for j in 0..g.fill_nodes {
                let b1 = fam.member_minima(i, j).0.beta_deg;
                if b1 < worst.0 {
                    worst = (b1, g.state(i, j));
                }
                if b1 > best.0 {
                    best = (b1, g.state(i, j));
                }
            }
        }
        StateRange {
            states: g.len(),
            worst,
            best,
        }
    }
}

fn state_words(st: &ImplementState) -> String {
    format!("hitch {:.0} %, fill {:.0} %", st.hitch_pct, st.fill_pct)
}

impl ShownState {
    /// What a plot's title says of the state (nothing for an implement without one).
    fn title_words(&self) -> Option<String> {
        match self {
            ShownState::Stateless => None,
            ShownState::Known(st) => Some(state_words(st)),
            ShownState::Unknown(_) => Some("state unknown: the worst of every state".into()),
        }
    }
}

pub(crate) fn table(cfg: &VehicleConfig, env: &Envelope, shown: &ShownState) -> String {
    use std::fmt::Write as _;
    let mut s = String::new();
    let _ = writeln!(
        s,
        "{}",
        crate::plot::chart_title(env, shown.title_words().as_deref())
    );
    let mass_at = |st: ImplementState| {
        MassProperties::combine_at(
            &cfg.tractor,
            env.meta.implement.as_deref().and_then(|n| cfg.implement(n)),
            st,
        )
    };
    let mass = match shown {
        ShownState::Known(st) => {
            let _ = writeln!(s, "state: {}", state_words(st));
            mass_at(*st)
        }
        ShownState::Unknown(r) => {
            let _ = writeln!(
                s,
                "state: unknown — the envelope rollwatchd uses until it knows the hitch and the fill: the worst of {} states at every σ",
                r.states
            );
            let _ = writeln!(
                s,
                "       known, min β1 would be {:.2}° ({}) to {:.2}° ({}); --state hitch=H,fill=F for one",
                r.worst.0,
                state_words(&r.worst.1),
                r.best.0,
                state_words(&r.best.1)
            );
            mass_at(ImplementState::LOWERED_EMPTY)
        }
        ShownState::Stateless => mass_at(ImplementState::LOWERED_EMPTY),
    };
    let _ = writeln!(
        s,
        "vehicle{}: {:.0} kg, CG {:.3} m ahead of the rear axle, {:+.3} m left, {:.3} m high; wheelbase {} m, half tracks {}/{} m",
        if matches!(shown, ShownState::Unknown(_)) {
            " (lowered and empty)"
        } else {
            ""
        },
        mass.mass_kg,
        mass.cg_x_m,
        mass.cg_y_m,
        mass.cg_height_m,
        cfg.tractor.wheelbase_m,
        cfg.tractor.front_half_track_m,
        cfg.tractor.rear_half_track_m
    );
    let (m1, m2) = (env.min_beta1(), env.min_beta2());
    let _ = writeln!(
        s,
        "min β1 {:6.2}° at σ {:+7.1}°  (first wheel lifts)",
        m1.beta_deg, m1.sigma_deg
    );
    let _ = writeln!(
        s,
        "min β2 {:6.2}° at σ {:+7.1}°  (second wheel lifts)",
        m2.beta_deg, m2.sigma_deg
    );
    let _ = writeln!(s);
    let _ = writeln!(s, "  σ (deg)   β1 (deg)   β2 (deg)   first wheel");
    for sigma in [-135.0, -90.0, -45.0, 0.0, 45.0, 90.0, 135.0, 180.0] {
        let l = env.limits_at(sigma);
        let first = env
            .nodes()
            .min_by(|a, b| (a.0 - sigma).abs().total_cmp(&(b.0 - sigma).abs()))
            .map_or("?", |(_, n)| n.first.label());
        let _ = writeln!(
            s,
            "  {sigma:+7.0}   {:8.2}   {:8.2}   {first}",
            l.beta1_deg, l.beta2_deg
        );
    }
    if let Some(w) = second_lift_below_first(env) {
        let _ = writeln!(s);
        let _ = writeln!(s, "{w}");
    }
    s
}

/// Where β2 < β1 (a ballasted or pivoted tractor): there the three-wheel state cannot
/// hold once the first wheel lifts — said in the output, not only in docs/models.md.
fn second_lift_below_first(env: &Envelope) -> Option<String> {
    let (mut n, mut total) = (0usize, 0usize);
    // The σ ranges where it is so, each as (from, to), in σ order.
    let mut runs: Vec<(f64, f64)> = Vec::new();
    let mut open = false;
    for (sigma, node) in env.nodes() {
        total += 1;
        let below = node.beta2_deg < node.beta1_deg - 1e-9;
        if below {
            n += 1;
            match runs.last_mut() {
                Some(r) if open => r.1 = sigma,
                _ => runs.push((sigma, sigma)),
            }
        }
        open = below;
    }
    if runs.is_empty() {
        return None;
    }
    let shown: Vec<String> = runs
        .iter()
        .take(4)
        .map(|(a, b)| format!("{a:+.1}° … {b:+.1}°"))
        .collect();
    let more = if runs.len() > 4 { ", …" } else { "" };
    Some(format!(
        "β2 < β1 at {n} of {total} σ points (σ {}{more}): there the second wheel's limit is below the first's — once the first wheel lifts nothing holds the tractor on three wheels, it overturns; β1 is the only warning (docs/models.md)",
        shown.join(", ")
    ))
}

pub(crate) fn csv(env: &Envelope) -> String {
    use std::fmt::Write as _;
    let decimals = decimals_for(env.step_deg());
    let mut s = String::from("sigma_deg,beta1_deg,beta2_deg,first_wheel\n");
    for (sigma, n) in env.nodes() {
        let _ = writeln!(
            s,
            "{sigma:.decimals$},{:.4},{:.4},{}",
            n.beta1_deg,
            n.beta2_deg,
            n.first.label()
        );
    }
    s
}

/// Enough decimals to print every grid σ exactly (0.1 → 1, 0.25 → 2).
pub(crate) fn decimals_for(step: f64) -> usize {
    (0..6)
        .find(|&d| {
            let scale = 10f64.powi(d as i32);
            ((step * scale).round() - step * scale).abs() < 1e-9
        })
        .unwrap_or(6)
}

pub(crate) fn json(env: &Envelope, shown: &ShownState) -> String {
    let (m1, m2) = (env.min_beta1(), env.min_beta2());
    let state_json = |st: &ImplementState| serde_json::json!({"hitch_pct": st.hitch_pct, "fill_pct": st.fill_pct});
    let (state, range) = match shown {
        ShownState::Stateless => (serde_json::Value::Null, serde_json::Value::Null),
        ShownState::Known(st) => {
            let mut v = state_json(st);
            v["known"] = true.into();
            (v, serde_json::Value::Null)
        }
        ShownState::Unknown(r) => (
            serde_json::json!({"known": false, "hitch_pct": null, "fill_pct": null}),
            serde_json::json!({
                "states": r.states,
                "worst_min_beta1_deg": r.worst.0,
                "worst_state": state_json(&r.worst.1),
                "best_min_beta1_deg": r.best.0,
                "best_state": state_json(&r.best.1),
            }),
        ),
    };
    let below = env
        .nodes()
        .filter(|(_, n)| n.beta2_deg < n.beta1_deg - 1e-9)
        .count();
    let v = serde_json::json!({
        "vehicle": env.meta.vehicle_name,
        "model": env.meta.model.label(),
        "pivot": match env.meta.pivot { PivotCase::Stop => "stop", PivotCase::Zero => "zero" },
        "implement": env.meta.implement,
        "state": state,
        "state_range": range,
        "beta2_below_beta1_points": below,
        "min_beta1_deg": m1.beta_deg,
        "min_beta1_sigma_deg": m1.sigma_deg,
        "min_beta2_deg": m2.beta_deg,
        "min_beta2_sigma_deg": m2.sigma_deg,
        "step_deg": env.step_deg(),
        "input_hash": env.input_hash_hex(),
    });
    format!("{v}\n")
}

/// `hitch=H,fill=F` (percent, each 0–100, either may be left out: 0).
fn parse_state(text: &str) -> Result<ImplementState, String> {
    let mut state = ImplementState::LOWERED_EMPTY;
    for part in text.split(',').map(str::trim).filter(|p| !p.is_empty()) {
        let (key, value) = part
            .split_once('=')
            .ok_or_else(|| format!("\"{part}\": expected hitch=PERCENT or fill=PERCENT"))?;
        let v: f64 = value
            .trim()
            .parse()
            .ok()
            .filter(|v: &f64| (0.0..=100.0).contains(v))
            .ok_or_else(|| format!("\"{part}\": the value must be a percentage 0–100"))?;
        match key.trim() {
            "hitch" => state.hitch_pct = v,
            "fill" => state.fill_pct = v,
            other => return Err(format!("\"{other}\": the state has `hitch` and `fill`")),
        }
    }
    Ok(state)
}

/// `--family`: min β1 (and where) at every state of the daemon's grid, as a table, CSV or
/// JSON; `--plot` draws min β1 against the hitch position, one line per fill.
fn family(cfg: &VehicleConfig, req: &EnvelopeRequest, args: &EnvelopeArgs) -> Result<(), Failure> {
    let name = req.implement.as_deref().unwrap_or_default();
    let started = Instant::now();
    eprintln!(
        "rollwatch: generating the model {} envelope family of \"{name}\" on \"{}\"…",
        req.model.label(),
        cfg.name
    );
    let fam = EnvelopeFamily::for_implement(cfg, req.model, name)
        .map_err(|e| Failure::new(1, e.to_string()))?;
    let g = fam.grid();
    eprintln!(
        "rollwatch: {} states × {} σ points in {:.1} ms",
        g.len(),
        (360.0 / fam.step_deg()).round() as usize + 1,
        started.elapsed().as_secs_f64() * 1e3
    );
    if let Some(path) = &args.plot {
        crate::plot::write_family_chart(&fam, &family_title(cfg, req), path)
            .map_err(|e| Failure::new(1, e.to_string()))?;
        eprintln!("rollwatch: chart written to {}", path.display());
    }
    let states = (0..g.hitch_nodes).flat_map(|i| (0..g.fill_nodes).map(move |j| (i, j)));
    let text = match args.format {
        Format::Csv => {
            let mut s = String::from(
                "hitch_pct,fill_pct,min_beta1_deg,min_beta1_sigma_deg,min_beta2_deg\n",
            );
            for (i, j) in states {
                let st = g.state(i, j);
                let (m1, m2) = fam.member_minima(i, j);
                s += &format!(
                    "{:.1},{:.1},{:.4},{:.2},{:.4}\n",
                    st.hitch_pct, st.fill_pct, m1.beta_deg, m1.sigma_deg, m2.beta_deg
                );
            }
            s
        }
        Format::Json => {
            let rows: Vec<_> = states
                .map(|(i, j)| {
                    let st = g.state(i, j);
                    let (m1, m2) = fam.member_minima(i, j);
                    serde_json::json!({
                        "hitch_pct": st.hitch_pct,
                        "fill_pct": st.fill_pct,
                        "min_beta1_deg": m1.beta_deg,
                        "min_beta1_sigma_deg": m1.sigma_deg,
                        "min_beta2_deg": m2.beta_deg,
                    })
                })
                .collect();
            let worst = fam.min_envelope().min_beta1();
            let v = serde_json::json!({
                "vehicle": cfg.name,
                "model": req.model.label(),
                "implement": name,
                "hitch_nodes": g.hitch_nodes,
                "fill_nodes": g.fill_nodes,
                "step_deg": fam.step_deg(),
                "states": rows,
                "unknown_state_min_beta1_deg": worst.beta_deg,
                "unknown_state_min_beta1_sigma_deg": worst.sigma_deg,
            });
            format!("{v}\n")
        }
        Format::Table => {
            use std::fmt::Write as _;
            let mut s = String::new();
            let _ = writeln!(s, "{}", family_title(cfg, req));
            let _ = writeln!(
                s,
                "min β1 (deg) over σ, by hitch position (rows) and fill (columns)"
            );
            let _ = write!(s, "  hitch \\ fill");
            for j in 0..g.fill_nodes {
                let _ = write!(s, " {:>7.0} %", g.state(0, j).fill_pct);
            }
            let _ = writeln!(s);
            for i in 0..g.hitch_nodes {
                let _ = write!(s, "  {:>10.0} %", g.state(i, 0).hitch_pct);
                for j in 0..g.fill_nodes {
                    let _ = write!(s, " {:>9.2}", fam.member_minima(i, j).0.beta_deg);
                }
                let _ = writeln!(s);
            }
            let (best, worst) = (fam.member_minima(0, 0).0, fam.min_envelope().min_beta1());
            let _ = writeln!(
                s,
                "lowered and empty: {:.2}°; the worst state (also the envelope while the state is unknown): {:.2}° — {:.1}° of slope lost",
                best.beta_deg,
                worst.beta_deg,
                best.beta_deg - worst.beta_deg
            );
            s
        }
    };
    write_stdout(text.as_bytes())
}

fn family_title(cfg: &VehicleConfig, req: &EnvelopeRequest) -> String {
    format!(
        "{}, model {}, implement \"{}\"",
        cfg.name,
        req.model.label(),
        req.implement.as_deref().unwrap_or_default()
    )
}
