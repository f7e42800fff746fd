//! Overturn detection (issue #27, item 4): a tractor that goes over its downhill wheels
//! (the simulator's rigid-body roll over the contact line) is OVERTURNED within 1 s of
//! its tilt passing β2 + 5°, with the inclinometer or the IMU alone; rough field work
//! (ditches and bumps throwing the body 25° for 0.5 s at speed, 14 Hz vibration) and a
//! FAULT never are. The replay/ scenarios are held to the same in tests/it/scenarios.rs.

use std::path::Path;

use rollwatch_core::can::profile::Role;
use rollwatch_core::status::daemon_flags::OVERTURNED;
use rollwatch_io::replay::pipeline_for;
use rollwatch_io::simulate::{Scenario, simulate};

use crate::estimator_drives::sensors;

/// (t_s, flags, level, β) of a status.
type Row = (f64, u32, u8, f64);

/// Every status of `scenario` with the sensor model, and the truth's overturn
/// time.
fn drive(scenario: &str, inclinometer: bool) -> (Vec<Row>, Option<f64>) {
    let body = crate::common::paper_config();
    let mut judge = body.clone();
    if !inclinometer {
        judge.sensors.retain(|s| s.role != Role::Inclination);
    }
    let text = format!("{scenario}\n{}\n", sensors(inclinometer));
    let sc = Scenario::parse(&text, Path::new("drive.toml")).unwrap();
    let (frames, truth) = simulate(&sc, &body).unwrap();
    let mut p = pipeline_for(&judge, None).unwrap();
    let t0 = (sc.scenario.start_s * 1e9) as i64;
    let mut rows = vec![];
    for lf in &frames {
        if let Some(o) = p.handle_frame(&lf.frame) {
            let s = o.status;
            rows.push((
                (lf.frame.t_ns - t0) as f64 * 1e-9,
                s.flags,
                s.level,
                s.beta_deg,
            ));
        }
    }
    (rows, truth.iter().find(|t| t.overturned).map(|t| t.t_s))
}

fn first_overturned(rows: &[Row]) -> Option<f64> {
    rows.iter().find(|r| r.1 & OVERTURNED != 0).map(|r| r.0)
}

#[test]
fn an_overturn_is_detected_within_a_second_with_either_sensor_set() {
    let sc = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("replay/overturn-side-slope.toml"),
    )
    .unwrap();
    // The sensor model replaces the scenario's own.
    let sc = sc.replace("[sensors]", "[ignored]");
    for inclinometer in [true, false] {
        let (rows, tip) = drive(&sc, inclinometer);
        let tip = tip.expect("the truth goes over");
        let at = first_overturned(&rows).expect("detected");
        println!(
            "{}: tilt past β2 + 5° at {tip:.2} s, OVERTURNED at {at:.2} s (+{:.2} s)",
            if inclinometer {
                "inclinometer"
            } else {
                "IMU alone"
            },
            at - tip
        );
        assert!(at >= tip && at - tip <= 1.0, "{at} vs {tip}");
        // It stays overturned while it lies there, and the level is DANGER.
        let after: Vec<_> = rows.iter().filter(|r| r.0 >= at).collect();
        assert!(after.iter().all(|r| r.1 & OVERTURNED != 0));
        assert!(after.iter().all(|r| r.2 == 3), "DANGER while overturned");
    }
}

/// Field work at 3 m/s on a 15° side slope: bumps throwing the body 25° (either way)
/// for 0.5 s every 4 s, ditches of 18° for 0.8 s, 14 Hz engine vibration: never
/// OVERTURNED (the spikes pass β2 + 5° for a moment: the hold is what tells them apart).
#[test]
fn rough_field_work_with_ditches_and_bumps_is_never_an_overturn() {
    let mut sc = String::from(
        "[scenario]\nname = \"rough\"\nseed = 21\n[terrain]\nslope_deg = 15.0\naspect_deg = 90.0\n\
         [[path]]\nkind = \"stop\"\nduration_s = 5\nheading_deg = 0.0\n\
         [[path]]\nkind = \"straight\"\nduration_s = 60\nspeed_mps = 3.0\n",
    );
    for k in 0..14 {
        let sign = if k % 2 == 0 { 1.0 } else { -1.0 };
        sc += &format!(
            "[[bump]]\nat_s = {}\nduration_s = 0.5\nroll_deg = {}\n",
            8.0 + 4.0 * k as f64,
            25.0 * sign
        );
        sc += &format!(
            "[[bump]]\nat_s = {}\nduration_s = 0.8\nroll_deg = {}\n",
            10.0 + 4.0 * k as f64,
            -18.0 * sign
        );
    }
    for inclinometer in [true, false] {
        let (rows, tip) = drive(&sc, inclinometer);
        assert_eq!(tip, None);
        let peak = rows
            .iter()
            .map(|r| r.3)
            .filter(|b| b.is_finite())
            .fold(0.0, f64::max);
        println!(
            "rough field ({}): β peaks at {peak:.1}° (threshold β2 + 5° = 37.4° on this side)",
            if inclinometer {
                "inclinometer"
            } else {
                "IMU alone"
            }
        );
        // The spikes are real in the estimate: above the threshold for a moment.
        assert!(peak > 37.5, "{peak}");
        assert_eq!(first_overturned(&rows), None, "a false overturn");
    }
}

/// Every sensor silent (FAULT) on a 25° slope, then a garbled inclinometer frame
/// stream: FAULT, never OVERTURNED.
#[test]
fn a_fault_is_never_an_overturn() {
    let sc = "[scenario]\nname = \"fault\"\nseed = 22\n[terrain]\nslope_deg = 25.0\naspect_deg = 90.0\n\
              [[path]]\nkind = \"stop\"\nduration_s = 5\nheading_deg = 0.0\n\
              [[path]]\nkind = \"straight\"\nduration_s = 30\nspeed_mps = 2.0\n\
              [[fault]]\nkind = \"dropout\"\nsensor = \"all\"\nfrom_s = 10.0\nto_s = 20.0\n\
              [[fault]]\nkind = \"degraded\"\nsensor = \"inclination\"\nfrom_s = 22.0\nto_s = 30.0\n";
    for inclinometer in [true, false] {
        let (rows, _) = drive(sc, inclinometer);
        let faults = rows.iter().filter(|r| r.2 == 4 && r.0 >= 10.0).count();
        assert!(faults > 0, "the dropout is a FAULT");
        assert_eq!(first_overturned(&rows), None);
    }
    // A bus that goes down while the tractor stands on 25°: FAULT, not an overturn.
    let cfg = crate::common::paper_config();
    let mut p = pipeline_for(&cfg, None).unwrap();
    p.set_bus_down(true);
    for k in 0..200 {
        let o = p.handle_tick(rollwatch_core::time::Timestamp::from_ns(k * 100_000_000));
        assert_eq!(o.status.level, 4);
        assert_eq!(o.status.flags & OVERTURNED, 0);
    }
}
