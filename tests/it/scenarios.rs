//! Every scenario in replay/: the committed log is what `rollwatch simulate` generates
//! (deterministic), and replaying it offline through the daemon's core meets its
//! expected outcome (replay/<name>.expect.toml). Plus a real tractor recording from
//! shared/real-logs: no slope sensor → FAULT throughout, never a margin.

use std::path::{Path, PathBuf};

use rollwatch_io::replay::{pipeline_for, replay};
use rollwatch_io::simulate::{Scenario, simulate};

#[derive(serde::Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct Expect {
    max_level: Option<String>,
    must_reach: Option<String>,
    lead_s: Option<f64>,
    no_fault_after_s: Option<f64>,
    fault_window: Option<[f64; 2]>,
    recovered_by_s: Option<f64>,
    max_terrain_beta_deg: Option<f64>,
    /// At most this level between the two times given (s).
    max_level_between: Option<(String, f64, f64)>,
    /// From this time on the level never rises.
    levels_never_rise_after_s: Option<f64>,
    /// The levels seen from `levels_never_rise_after_s` on, in order, each once.
    level_steps: Option<Vec<String>>,
    /// Mean first-wheel margin over the last 3 s minus the mean over 1–4 s, at least.
    margin_grows_deg: Option<f64>,
    /// The tractor goes over: OVERTURNED within this long after the truth's overturn
    /// (its tilt past β2 + 5°), never before. Absent: OVERTURNED never.
    overturn_within_s: Option<f64>,
}

const LEVELS: [&str; 5] = ["OK", "CAUTION", "WARNING", "DANGER", "FAULT"];

fn level(name: &str) -> u8 {
    LEVELS
        .iter()
        .position(|l| *l == name)
        .unwrap_or_else(|| panic!("level {name}")) as u8
}

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// (t_s since the log start, level, terrain β, margin1, flags) of a status.
type Row = (f64, u8, f64, f64, u32);

/// Every status of a scenario's replay.
fn run(name: &str) -> (Scenario, Vec<Row>) {
    let dir = root().join("replay");
    let sc = Scenario::load(&dir.join(format!("{name}.toml"))).unwrap();
    // The scenario's own vehicle (relative to it), else the default one.
    let cfg = crate::common::replay_scenario_vehicle(&sc);
    // The committed log is exactly what the generator makes.
    let (frames, _) = simulate(&sc, &cfg).unwrap();
    let mut text = Vec::new();
    for f in &frames {
        rollwatch_io::can::candump::write_frame(&mut text, f).unwrap();
    }
    let committed = std::fs::read(dir.join(format!("{name}.log"))).unwrap();
    assert!(
        text == committed,
        "replay/{name}.log is stale or simulate is not deterministic: regenerate with `rollwatch simulate replay/{name}.toml --out replay/{name}.log --truth replay/{name}.truth.csv`"
    );
    let mut p = pipeline_for(&cfg, sc.scenario.implement.as_deref()).unwrap();
    let t0 = (sc.scenario.start_s * 1e9) as i64;
    let mut out = vec![];
    replay(
        &mut p,
        &committed[..],
        |o, t| {
            out.push((
                (t - t0) as f64 * 1e-9,
                o.status.level,
                o.status.beta_deg,
                o.status.margin1_deg,
                o.status.flags,
            ));
            Ok(())
        },
        |l, r| panic!("line {l}: {r}"),
    )
    .unwrap();
    (sc, out)
}

/// First time the truth crosses β1 (max(β, β_eff) ≥ β1), s.
fn truth_crossing(name: &str) -> Option<f64> {
    let text = std::fs::read_to_string(root().join(format!("replay/{name}.truth.csv"))).unwrap();
    text.lines().skip(1).find_map(|l| {
        let f: Vec<f64> = l
            .split(',')
            .take(6)
            .map(|x| x.parse().unwrap_or(f64::NAN))
            .collect();
        (f[1].max(f[3]) >= f[5]).then_some(f[0])
    })
}

/// When the truth's tractor has gone over (its `overturned` column), s.
fn truth_overturn(name: &str) -> Option<f64> {
    let text = std::fs::read_to_string(root().join(format!("replay/{name}.truth.csv"))).unwrap();
    let mut lines = text.lines();
    let col = lines.next()?.split(',').position(|h| h == "overturned")?;
    lines.find_map(|l| {
        let f: Vec<&str> = l.split(',').collect();
        (f[col] == "1").then(|| f[0].parse().unwrap())
    })
}

fn check(name: &str) {
    let (_, st) = run(name);
    let e: Expect = toml::from_str(
        &std::fs::read_to_string(root().join(format!("replay/{name}.expect.toml"))).unwrap(),
    )
    .unwrap();
    // Overturns: the one the truth has, within its time; none where it has none.
    let overturned = rollwatch_core::status::daemon_flags::OVERTURNED;
    let detected = st.iter().find(|s| s.4 & overturned != 0).map(|s| s.0);
    match (truth_overturn(name), e.overturn_within_s) {
        (Some(tip), Some(within)) => {
            let at =
                detected.unwrap_or_else(|| panic!("{name}: overturn at {tip:.2} s not detected"));
            assert!(
                at >= tip && at - tip <= within,
                "{name}: OVERTURNED at {at:.2} s, the truth's overturn at {tip:.2} s (within {within} s)"
            );
            println!(
                "{name}: OVERTURNED {:.2} s after the truth's overturn",
                at - tip
            );
        }
        (None, None) => assert_eq!(detected, None, "{name}: a false overturn"),
        (t, w) => panic!("{name}: the truth's overturn {t:?} and overturn_within_s {w:?} disagree"),
    }
    let after = |t: f64| st.iter().filter(move |s| s.0 >= t);
    if let Some(max) = &e.max_level {
        let worst = after(1.0)
            .map(|s| s.1)
            .filter(|&l| l < 4)
            .max()
            .unwrap_or(0);
        assert!(
            worst <= level(max),
            "{name}: reached {} (max allowed {max})",
            LEVELS[worst as usize]
        );
    }
    if let Some(t) = e.no_fault_after_s {
        assert!(after(t).all(|s| s.1 != 4), "{name}: FAULT after {t} s");
    }
    if let Some(want) = &e.must_reach {
        let first = st
            .iter()
            .find(|s| s.1 >= level(want) && s.1 < 4)
            .map(|s| s.0);
        let first = first.unwrap_or_else(|| panic!("{name}: never reached {want}"));
        if let Some(lead) = e.lead_s {
            let cross = truth_crossing(name).expect("the truth crosses β1");
            assert!(
                cross - first >= lead,
                "{name}: {want} at {first:.2} s, truth crosses β1 at {cross:.2} s: lead {:.2} s < {lead} s",
                cross - first
            );
            println!(
                "{name}: {want} at {first:.2} s, {:.2} s before the truth crosses β1 ({cross:.2} s)",
                cross - first
            );
        }
    }
    if let Some([a, b]) = e.fault_window {
        let first = st
            .iter()
            .find(|s| s.0 >= 1.0 && s.1 == 4)
            .map(|s| s.0)
            .expect("FAULT");
        assert!(
            first >= a && first <= b,
            "{name}: FAULT at {first:.2} s, expected within [{a}, {b}]"
        );
        if let Some(r) = e.recovered_by_s {
            let back = st
                .iter()
                .find(|s| s.0 > first && s.1 != 4)
                .map(|s| s.0)
                .expect("recovery");
            assert!(
                back <= r,
                "{name}: recovered at {back:.2} s (by {r} s expected)"
            );
        }
    }
    if let Some((max, from, until)) = &e.max_level_between {
        let worst = after(*from)
            .filter(|s| s.0 < *until)
            .map(|s| s.1)
            .max()
            .unwrap_or(0);
        assert!(
            worst <= level(max),
            "{name}: {} between {from} and {until} s (at most {max})",
            LEVELS[worst as usize]
        );
    }
    if let Some(t) = e.levels_never_rise_after_s {
        let levels: Vec<u8> = after(t).map(|s| s.1).collect();
        assert!(
            levels.windows(2).all(|w| w[1] <= w[0]),
            "{name}: the level rose after {t} s"
        );
        if let Some(steps) = &e.level_steps {
            let mut seen: Vec<u8> = levels.clone();
            seen.dedup();
            let want: Vec<u8> = steps.iter().map(|l| level(l)).collect();
            assert_eq!(seen, want, "{name}: levels after {t} s");
        }
        // Each step down after the hold time (2 s) at least since the one before.
        let downs: Vec<f64> = after(t)
            .collect::<Vec<_>>()
            .windows(2)
            .filter(|w| w[1].1 < w[0].1)
            .map(|w| w[1].0)
            .collect();
        assert!(
            downs.windows(2).all(|w| w[1] - w[0] >= 2.0),
            "{name}: levels stepped down at {downs:?}"
        );
        println!("{name}: levels stepped down at {downs:?} s");
    }
    if let Some(g) = e.margin_grows_deg {
        let end = st.last().map_or(0.0, |s| s.0);
        let mean = |a: f64, b: f64| {
            let v: Vec<f64> = st
                .iter()
                .filter(|s| s.0 >= a && s.0 < b && s.3.is_finite())
                .map(|s| s.3)
                .collect();
            v.iter().sum::<f64>() / v.len() as f64
        };
        let (first, last) = (mean(1.0, 4.0), mean(end - 3.0, end));
        assert!(
            last - first >= g,
            "{name}: margin {first:.2}° → {last:.2}°, grew less than {g}°"
        );
        println!("{name}: margin {first:.2}° → {last:.2}°");
    }
    if let Some(m) = e.max_terrain_beta_deg {
        assert!(
            after(1.0).all(|s| s.2.is_nan() || s.2 <= m),
            "{name}: terrain β above {m}°"
        );
    }
}

#[test]
fn scenario_level_field_work() {
    check("level-field-work");
}

#[test]
fn scenario_contour_15() {
    check("contour-15");
}

#[test]
fn scenario_turn_uphill_22_sprayer() {
    check("turn-uphill-22-sprayer");
}

#[test]
fn scenario_downhill_25() {
    check("downhill-25");
}

#[test]
fn scenario_dropout_slope() {
    check("dropout-slope");
}

#[test]
fn scenario_fast_turn_flat() {
    check("fast-turn-flat");
}

#[test]
fn scenario_raise_full_sprayer() {
    check("raise-full-sprayer");
}

#[test]
fn scenario_overturn_side_slope() {
    check("overturn-side-slope");
}

#[test]
fn scenario_draining_tank_contour() {
    check("draining-tank-contour");
}

/// The scenarios' example vehicle is the default one with the mounted sprayer and its
/// tank sensor, nothing else: it cannot drift from the tractor the others use.
#[test]
fn the_mounted_sprayer_example_is_the_default_plus_the_sprayer() {
    let example =
        std::fs::read_to_string(root().join("config/examples/mounted-sprayer-tractor.toml"))
            .unwrap();
    let default = std::fs::read_to_string(root().join("config/rollwatch.toml")).unwrap();
    let body = example
        .split_once("\n\n")
        .map(|(_, rest)| rest)
        .unwrap()
        .replacen(
            "active_implement = \"mounted-sprayer\"\nimplement_files = [\"../implements/mounted-sprayer.toml\"]",
            "active_implement = \"none\"         # the name of an [[implement]] below, or \"none\"",
            1,
        );
    let (head, tail) = body.split_at(default.len());
    assert_eq!(head, default);
    assert!(tail.contains("role = \"fill_level\"") && !tail.contains("[tractor]"));
}

#[test]
fn every_scenario_file_has_a_test() {
    let mut names: Vec<String> = std::fs::read_dir(root().join("replay"))
        .unwrap()
        .flatten()
        .filter_map(|e| {
            e.file_name()
                .to_str()
                .and_then(|n| n.strip_suffix(".expect.toml"))
                .map(str::to_string)
        })
        .collect();
    names.sort();
    assert_eq!(
        names,
        [
            "contour-15",
            "downhill-25",
            "draining-tank-contour",
            "dropout-slope",
            "fast-turn-flat",
            "level-field-work",
            "overturn-side-slope",
            "raise-full-sprayer",
            "turn-uphill-22-sprayer"
        ]
    );
}

#[test]
fn real_tractor_recording_is_blind_fault_never_a_margin() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../shared/real-logs/john-deere-in-gear-20s.candump.log");
    let Ok(bytes) = std::fs::read(&path) else {
        eprintln!(
            "SKIPPED: {} not found (needs shared/ beside the repository)",
            path.display()
        );
        return;
    };
    let cfg = rollwatch_io::config::load(&root().join("config/rollwatch.toml")).unwrap();
    let mut p = pipeline_for(&cfg, None).unwrap();
    let mut n = 0;
    let sum = replay(
        &mut p,
        &bytes[..],
        |o, _| {
            n += 1;
            assert_eq!(o.status.level, 4, "not FAULT");
            assert!(
                o.status.margin1_deg.is_nan() && o.status.beta_deg.is_nan(),
                "a margin on a blind bus"
            );
            Ok(())
        },
        |l, r| panic!("line {l}: {r}"),
    )
    .unwrap();
    // Nothing from the bus is used, so every status is a heartbeat: FAULT every 100 ms.
    assert!(
        sum.heartbeats > 100 && n as u64 == sum.statuses + sum.heartbeats,
        "{sum:?}"
    );
    // One heartbeat per 100 ms of log time, not more.
    let span_s = 43.8;
    assert!((sum.heartbeats as f64) < span_s * 10.0 + 2.0, "{sum:?}");
    println!(
        "john-deere-in-gear: {} frames, {} FAULT heartbeats, no margin",
        sum.frames, sum.heartbeats
    );
}

/// Today's monitor before #18 read the mounted sprayer as rigid at its configured state
/// (hitch lowered, tank empty): on the same drive it says DANGER only after the truth has
/// crossed β1 — the failure the live state fixes.
#[test]
fn a_rigid_reading_of_the_raised_full_sprayer_warns_too_late() {
    let dir = root().join("replay");
    let mut cfg =
        rollwatch_io::config::load(&root().join("config/examples/mounted-sprayer-tractor.toml"))
            .unwrap();
    for imp in &mut cfg.implements {
        imp.lift = None;
        imp.payload = None;
    }
    let mut p = pipeline_for(&cfg, Some("mounted-sprayer")).unwrap();
    let log = std::fs::read(dir.join("raise-full-sprayer.log")).unwrap();
    let t0 = 1_700_000_000_000_000_000i64;
    let mut danger = None;
    replay(
        &mut p,
        &log[..],
        |o, t| {
            if o.status.level == 3 && danger.is_none() {
                danger = Some((t - t0) as f64 * 1e-9);
            }
            Ok(())
        },
        |l, r| panic!("line {l}: {r}"),
    )
    .unwrap();
    let cross = truth_crossing("raise-full-sprayer").unwrap();
    assert!(
        danger.is_none_or(|d| d > cross),
        "rigid: DANGER at {danger:?} s, the truth crosses β1 at {cross:.2} s"
    );
    println!("rigid reading: DANGER at {danger:?} s, truth crosses β1 at {cross:.2} s");
}
