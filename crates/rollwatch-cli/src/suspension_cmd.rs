//! `rollwatch suspension`: the front suspension of model C — its static state at the
//! configured tractor's front loads, stiffness and lock, the roll-moment table, and the
//! Figure 15 chart.

use std::io::Write;
use std::path::Path;

use crate::plot::{MomentCurve, write_suspension_chart};
use rollwatch_core::model::suspension::{Heave, HydroPneumatic};
use rollwatch_core::vehicle::{GRAVITY_MPS2, MassProperties, Suspension, VehicleConfig};

use crate::Failure;

/// Front loads drawn and tabulated, as shares of the bare tractor's static front load.
const LOAD_SHARES: [f64; 5] = [0.5, 0.75, 1.0, 1.5, 2.0];
const TABLE_ROLLS_DEG: [f64; 8] = [0.25, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 4.0];

fn static_front_n(
    cfg: &VehicleConfig,
    implement: Option<&rollwatch_core::vehicle::Implement>,
) -> f64 {
    let m = MassProperties::combine(&cfg.tractor, implement);
    m.mass_kg * GRAVITY_MPS2 * m.cg_x_m / cfg.tractor.wheelbase_m
}

pub fn run(cfg: &VehicleConfig, plot: Option<&Path>) -> Result<(), Failure> {
    let s = cfg.suspension.as_ref().ok_or_else(|| {
        Failure::new(
            1,
            "the configuration has no [suspension] table (model C's front suspension)",
        )
    })?;
    if let Some(p) = plot {
        crate::plot::chart_format(p).map_err(|e| Failure::new(2, e.to_string()))?;
    }
    let hp = HydroPneumatic::new(s);
    let mut out = std::io::stdout().lock();
    let _ = writeln!(
        out,
        "Front suspension (model C) — {}\n\
         roll centre {:.3} m; tanks {:.3} L at {:.2} bar, k = {}; piston {:.2} cm², rod {:.2} cm²; \
         actuators at ±{:.3} m; heave {}; end of stroke {:.1}°",
        cfg.name,
        s.roll_centre_height_m,
        s.tank_volume_m3 * 1e3,
        s.tank_precharge_pa / 1e5,
        s.gas_exponent,
        s.piston_area_m2 * 1e4,
        s.rod_area_m2 * 1e4,
        s.actuator_lever_arm_m,
        s.heave.label(),
        s.roll_stop_deg
    );
    let _ = writeln!(
        out,
        "\n{:<14} {:>10} {:>10} {:>11} {:>16} {:>9}",
        "front load", "N_f (N)", "P_stat", "V_stat (L)", "K₀ (kN·m/rad)", "lock"
    );
    let mut loads: Vec<(String, f64)> = vec![];
    for imp in std::iter::once(None).chain(cfg.implements.iter().map(Some)) {
        let name = imp.map_or("static".to_string(), |i| format!("static+{}", i.name));
        loads.push((name, static_front_n(cfg, imp)));
    }
    for (name, n) in &loads {
        let l = hp.at_load(*n);
        let _ = writeln!(
            out,
            "{:<14} {:>10.0} {:>6.2} bar {:>11.4} {:>16.1} {:>8.2}°",
            name,
            n,
            l.static_pressure_pa / 1e5,
            l.static_volume_m3 * 1e3,
            hp.linear_stiffness_nm_per_rad(*n) / 1e3,
            l.lock_rad.to_degrees()
        );
    }
    let bare = static_front_n(cfg, None);
    let _ = writeln!(out, "\nroll moment (kN·m) by relative roll and front load:");
    let _ = write!(out, "{:>10}", "roll");
    for share in LOAD_SHARES {
        let _ = write!(out, " {:>9.0} N", share * bare);
    }
    let _ = writeln!(out);
    for roll in TABLE_ROLLS_DEG {
        let _ = write!(out, "{:>9.2}°", roll);
        for share in LOAD_SHARES {
            let l = hp.at_load(share * bare);
            let cell = if roll.to_radians() > l.lock_rad {
                "locked".to_string()
            } else {
                format!("{:.2}", l.roll(roll.to_radians()).moment_nm / 1e3)
            };
            let _ = write!(out, " {:>11}", cell);
        }
        let _ = writeln!(out);
    }
    if let Some(path) = plot {
        let other = Suspension {
            heave: match s.heave {
                Heave::Free => Heave::Blocked,
                Heave::Blocked => Heave::Free,
            },
            ..s.clone()
        };
        let hp_other = HydroPneumatic::new(&other);
        let mut curves = vec![];
        for share in LOAD_SHARES {
            let n = share * bare;
            for (model, dashed) in [(&hp, false), (&hp_other, true)] {
                let l = model.at_load(n);
                let end = l.lock_rad.min(4f64.to_radians());
                let points: Vec<(f64, f64)> = (0..=200)
                    .map(|i| {
                        let r = end * f64::from(i) / 200.0;
                        (r.to_degrees(), l.roll(r).moment_nm / 1e3)
                    })
                    // The blocked curve rises without bound at its lock: clip for the axes.
                    .take_while(|p| p.1 <= 60.0)
                    .collect();
                curves.push(MomentCurve {
                    label: format!(
                        "{:.1} kN, heave {}{}",
                        n / 1e3,
                        model.heave().label(),
                        if dashed { " (other reading)" } else { "" }
                    ),
                    points,
                    dashed,
                });
            }
        }
        write_suspension_chart(
            "Front suspension roll characteristic (Appendix A1–A4; paper Figure 15)",
            &curves,
            path,
        )
        .map_err(|e| Failure::new(1, e.to_string()))?;
        let _ = writeln!(out, "\nchart: {}", path.display());
    }
    Ok(())
}
