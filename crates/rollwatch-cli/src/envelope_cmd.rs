//! `rollwatch envelope`: the envelope generated and shown as a table, CSV, JSON or a plot.

use std::time::Instant;

use rollwatch_core::envelope::{Envelope, EnvelopeRequest};
use rollwatch_core::model::rigid::PivotCase;
use rollwatch_core::vehicle::{MassProperties, ModelKind, VehicleConfig};
use rollwatch_io::exit::ExitStatus;

use crate::args::*;
use crate::failure::*;

pub(crate) fn envelope(args: EnvelopeArgs) -> Result<(), Failure> {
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
    let req = EnvelopeRequest {
        model,
        pivot: match args.pivot {
            PivotArg::Stop => PivotCase::Stop,
            PivotArg::Zero => PivotCase::Zero,
        },
        implement,
        state: None,
        step_deg: args.step,
    };

    if let Some(path) = &args.plot {
        crate::plot::chart_format(path).map_err(|e| Failure::new(2, e.to_string()))?;
    }

    let started = Instant::now();
    eprintln!(
        "rollwatch: generating the model {} envelope of \"{}\" ({} implement), σ step {}°…",
        req.model.label(),
        cfg.name,
        req.implement.as_deref().unwrap_or("no"),
        req.step_deg
    );
    let env = Envelope::generate(&cfg, &req).map_err(|e| Failure::new(1, e.to_string()))?;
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
        crate::plot::write_chart(&env, path).map_err(|e| Failure::new(1, e.to_string()))?;
        eprintln!("rollwatch: chart written to {}", path.display());
    }

    // Standard output carries the blob (`--cbor -`) or the table, CSV or JSON.
    let bytes = if cbor_to_stdout {
        env.to_cbor()
    } else {
        match args.format {
            Format::Table => table(&cfg, &env),
            Format::Csv => csv(&env),
            Format::Json => json(&env),
        }
        .into_bytes()
    };
    write_stdout(&bytes)
}

pub(crate) fn table(cfg: &VehicleConfig, env: &Envelope) -> String {
    use std::fmt::Write as _;
    let mut s = String::new();
    let mass = MassProperties::combine(
        &cfg.tractor,
        env.meta.implement.as_deref().and_then(|n| cfg.implement(n)),
    );
    let _ = writeln!(s, "{}", crate::plot::chart_title(env));
    let _ = writeln!(
        s,
        "vehicle: {:.0} kg, CG {:.3} m ahead of the rear axle, {:+.3} m left, {:.3} m high; wheelbase {} m, half tracks {}/{} m",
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
    s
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

pub(crate) fn json(env: &Envelope) -> String {
    let (m1, m2) = (env.min_beta1(), env.min_beta2());
    let v = serde_json::json!({
        "vehicle": env.meta.vehicle_name,
        "model": env.meta.model.label(),
        "pivot": match env.meta.pivot { PivotCase::Stop => "stop", PivotCase::Zero => "zero" },
        "implement": env.meta.implement,
        "min_beta1_deg": m1.beta_deg,
        "min_beta1_sigma_deg": m1.sigma_deg,
        "min_beta2_deg": m2.beta_deg,
        "min_beta2_sigma_deg": m2.sigma_deg,
        "step_deg": env.step_deg(),
        "input_hash": env.input_hash_hex(),
    });
    format!("{v}\n")
}
