//! Live implement state (#18): the configuration of a stateful implement, its sensors,
//! and the monitor judging the tractor at the state the sensors report — or, while they
//! do not, at the worst one.

use std::path::Path;

use rollwatch_core::vehicle::{HitchSide, ImplementState, MassProperties};
use rollwatch_io::config::{ConfigError, parse, warnings};

const DEFAULT: &str = include_str!("../../config/rollwatch.toml");
const SPRAYER: &str = include_str!("../../config/implements/mounted-sprayer.toml");

/// The default configuration with the mounted sprayer inline (`[[implement]]`), its
/// payload table renamed to the array's.
pub fn with_inline_sprayer(extra_sensors: &str) -> String {
    let table = SPRAYER
        .lines()
        .filter(|l| !l.trim_start().starts_with('#'))
        .collect::<Vec<_>>()
        .join("\n")
        .replace("[payload]", "[implement.payload]");
    format!("{DEFAULT}\n{extra_sensors}\n[[implement]]\n{table}\n")
}

/// A tank level sensor on Proprietary B 65281 from SA 0x80: fill in 0.4 % per bit.
pub const FILL_SENSOR: &str = r#"
[[sensor]]
name = "tank-level"
role = "fill_level"
source_address = 0x80
message = "tank-level"

[[can_layout]]
name = "tank-level"
pgn = 65281

[[can_layout.signal]]
quantity = "fill_pct"
byte_offset = 0
bit_length = 8
scale = 0.4
"#;

fn error(text: &str) -> ConfigError {
    parse(text, Path::new("test.toml")).expect_err("configuration should be refused")
}

#[test]
fn the_issues_schema_loads_and_moves_the_cg() {
    let cfg = parse(&with_inline_sprayer(FILL_SENSOR), Path::new("test.toml")).unwrap();
    let imp = cfg.implement("mounted-sprayer").unwrap();
    let lift = imp.lift.unwrap();
    assert_eq!(
        (lift.hitch, lift.lift_m, lift.lift_x_m),
        (HitchSide::Rear, 0.7, 0.0)
    );
    let p = imp.payload.unwrap();
    assert_eq!(
        (
            p.capacity_kg,
            p.cg_x_from_rear_axle_m,
            p.cg_y_m,
            p.cg_height_m
        ),
        (600.0, -1.1, 0.1, 0.8)
    );
    let full = MassProperties::combine_at(
        &cfg.tractor,
        Some(imp),
        ImplementState {
            hitch_pct: 100.0,
            fill_pct: 100.0,
        },
    );
    assert_eq!(full.mass_kg, 4000.0);
    assert!((full.cg_height_m - 0.945).abs() < 1e-12, "{full:?}");
    // The rigid sprayer of Table 3 is what it was.
    let rigid = cfg.implement("sprayer").unwrap();
    assert!(!rigid.is_stateful());
    assert!(warnings(&cfg).is_empty(), "{:?}", warnings(&cfg));
}

#[test]
fn bad_state_keys_are_located_and_explained() {
    let base = with_inline_sprayer(FILL_SENSOR);
    let cases = [
        (
            "lift_m = 0.7",
            "lift_m = -0.2",
            "implement.lift_m",
            "must be >= 0",
        ),
        (
            "capacity_kg = 600.0",
            "capacity_kg = 0.0",
            "implement.payload.capacity_kg",
            "must be > 0",
        ),
        (
            "hitch = \"rear\"",
            "hitch = \"side\"",
            "implement.hitch",
            "must be \"rear\" or \"front\"",
        ),
        (
            "lift_m = 0.7",
            "lift_m = 7.0",
            "implement.lift_m",
            "is the unit right?",
        ),
        (
            "cg_height_m = 0.8 ",
            "cg_height_m = 80.0 ",
            "implement.payload.cg_height_m",
            "is the unit right?",
        ),
    ];
    for (from, to, key, why) in cases {
        // The last occurrence: the mounted sprayer is appended after the default file.
        let i = base.rfind(from).unwrap_or_else(|| panic!("{from}"));
        let text = format!("{}{to}{}", &base[..i], &base[i + from.len()..]);
        let e = error(&text);
        assert_eq!(e.key, key, "{e}");
        let line = text[..text.rfind(to).unwrap()].lines().count() + 1;
        assert_eq!(e.line, line, "{e}");
        assert!(e.to_string().contains(why), "{e}");
    }
    // A lift without a hitch, and a hitch without its lift.
    let no_hitch = base.replace("hitch = \"rear\"", "");
    assert!(
        error(&no_hitch)
            .to_string()
            .contains("needs `hitch = \"rear\"`"),
        "{}",
        error(&no_hitch)
    );
    let no_lift = base.replace("lift_m = 0.7", "");
    assert!(
        error(&no_lift).to_string().contains("needs `lift_m`"),
        "{}",
        error(&no_lift)
    );
    // An unknown key in the payload table.
    let typo = base.replace(
        "capacity_kg = 600.0",
        "capacity_kg = 600.0\ncapacity_l = 600.0",
    );
    assert!(
        error(&typo).to_string().contains("capacity_l"),
        "{}",
        error(&typo)
    );
    // Full and raised, a tank far behind tips the tractor back on level ground.
    let heavy = base.replace("capacity_kg = 600.0", "capacity_kg = 9000.0");
    let e = error(&heavy);
    assert!(
        e.to_string().contains("(hitch lowered, payload full)")
            || e.to_string().contains("payload full"),
        "{e}"
    );
}

#[test]
fn a_hitch_implement_without_its_sensor_is_a_warning_not_an_error() {
    let no_rhs = with_inline_sprayer(FILL_SENSOR).replace(
        "[[sensor]]\nname = \"rear-hitch\"\nrole = \"hitch\"\nsource_address = 0xF0\nmessage = \"RHS\"",
        "",
    );
    let cfg = parse(&no_rhs, Path::new("test.toml")).unwrap();
    let w = warnings(&cfg);
    assert_eq!(w.len(), 1, "{w:?}");
    assert!(
        w[0].contains("\"mounted-sprayer\" rides on the rear hitch") && w[0].contains("RHS"),
        "{w:?}"
    );
    let no_fill = parse(&with_inline_sprayer(""), Path::new("test.toml")).unwrap();
    let w = warnings(&no_fill);
    assert!(w.len() == 1 && w[0].contains("fill_level"), "{w:?}");
    // On the front hitch, the rear hitch's sensor does not count.
    let front = parse(
        &with_inline_sprayer(FILL_SENSOR).replace("hitch = \"rear\"", "hitch = \"front\""),
        Path::new("test.toml"),
    )
    .unwrap();
    assert!(
        warnings(&front)[0].contains("FHS"),
        "{:?}",
        warnings(&front)
    );
}

#[test]
fn implements_in_files_of_their_own_relative_to_the_vehicle_file() {
    let root = std::env::temp_dir().join(format!("rollwatch-impfiles-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    std::fs::create_dir_all(root.join("implements")).unwrap();
    struct Dir(std::path::PathBuf);
    impl Dir {
        fn path(&self) -> &Path {
            &self.0
        }
    }
    impl Drop for Dir {
        fn drop(&mut self) {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }
    let dir = Dir(root);
    std::fs::write(dir.path().join("implements/mounted-sprayer.toml"), SPRAYER).unwrap();
    let vehicle = DEFAULT.replacen(
        "active_implement = \"none\"",
        "active_implement = \"mounted-sprayer\"\nimplement_files = [\"implements/mounted-sprayer.toml\"]",
        1,
    );
    let path = dir.path().join("tractor.toml");
    std::fs::write(&path, &vehicle).unwrap();
    let cfg = rollwatch_io::config::load(&path).unwrap();
    assert_eq!(cfg.implements.len(), 2);
    assert!(cfg.implement("mounted-sprayer").unwrap().is_stateful());
    assert_eq!(cfg.active_implement.as_deref(), Some("mounted-sprayer"));

    // From here the vehicle does not use it (its errors come first otherwise).
    let vehicle = vehicle.replacen(
        "active_implement = \"mounted-sprayer\"",
        "active_implement = \"none\"",
        1,
    );
    std::fs::write(&path, &vehicle).unwrap();
    // A missing file: named, at the list entry of the vehicle file.
    std::fs::remove_file(dir.path().join("implements/mounted-sprayer.toml")).unwrap();
    let e = rollwatch_io::config::load(&path).unwrap_err().to_string();
    let entry = vehicle
        .lines()
        .position(|l| l.starts_with("implement_files"))
        .unwrap()
        + 1;
    assert!(e.contains(&format!("tractor.toml:{entry}:20: implement_files: \"implements/mounted-sprayer.toml\": cannot read the implement file")), "{e}");
    // A bad value in it: located in the implement file, line and key.
    let bad = SPRAYER.replace("lift_m = 0.7", "lift_m = -1.0");
    std::fs::write(dir.path().join("implements/mounted-sprayer.toml"), &bad).unwrap();
    let e = rollwatch_io::config::load(&path).unwrap_err();
    assert!(e.file.ends_with("implements/mounted-sprayer.toml"), "{e}");
    assert_eq!(
        e.line,
        bad.lines()
            .position(|l| l.contains("lift_m = -1.0"))
            .unwrap()
            + 1
    );
    assert_eq!(e.key, "implement.lift_m");
    // A directory, not a file.
    std::fs::remove_file(dir.path().join("implements/mounted-sprayer.toml")).unwrap();
    std::fs::create_dir(dir.path().join("implements/mounted-sprayer.toml")).unwrap();
    let e = rollwatch_io::config::load(&path).unwrap_err();
    assert!(e.to_string().contains("not a regular file"), "{e}");
}

mod live {
    use super::*;
    use rollwatch_core::can::encode;
    use rollwatch_core::can::frame::Frame;
    use rollwatch_core::envelope::{EnvelopeFamily, KnownState};
    use rollwatch_core::estimator::flags;
    use rollwatch_core::monitor::Level;
    use rollwatch_core::pipeline::Pipeline;
    use rollwatch_core::status::StabilityStatus;

    const S: i64 = 1_000_000_000;
    const SIGMA: f64 = 90.0;

    /// The frames these tests stand the tractor on are the ground's slope itself (no
    /// body roll), so the tyre roll correction is off.
    pub fn config() -> rollwatch_core::vehicle::VehicleConfig {
        let text = with_inline_sprayer(FILL_SENSOR)
            .replacen(
                "active_implement = \"none\"",
                "active_implement = \"mounted-sprayer\"",
                1,
            )
            .replacen(
                "tyre_roll_correction = true",
                "tyre_roll_correction = false",
                1,
            );
        parse(&text, Path::new("test.toml")).unwrap()
    }

    /// The tank level sensor's frame (PGN 65281, SA 0x80): fill in 0.4 % per bit.
    pub fn fill(pct: f64, t_ns: i64) -> Frame {
        let raw = (pct / 0.4).round() as u8;
        Frame::data(
            (6 << 26) | (65281 << 8) | 0x80,
            true,
            &[raw, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF],
            t_ns,
        )
        .unwrap()
    }

    /// Standing on a slope of `beta` at σ = 90° (left side uphill) from `t0` to `t1`, SSI2 at
    /// 100 Hz; `each(t)` adds other frames at 10 Hz. The last status.
    fn stand(
        p: &mut Pipeline,
        beta: f64,
        t0: i64,
        t1: i64,
        each: &dyn Fn(i64) -> Vec<Frame>,
    ) -> StabilityStatus {
        let (pitch, roll) = crate::common::euler_pitch_roll(crate::common::up(beta, SIGMA));
        let mut last = None;
        let mut t = t0;
        while t < t1 {
            let mut frames = vec![encode::ssi2(0xE2, pitch, roll, 0, t)];
            if (t - t0) % (S / 10) == 0 {
                frames.extend(each(t));
            }
            for f in frames {
                if let Some(o) = p.handle_frame(&f) {
                    last = Some(o.status);
                }
            }
            t += S / 100;
        }
        last.expect("statuses")
    }

    #[test]
    fn the_monitor_follows_the_hitch_and_the_fill_and_assumes_the_worst_while_unknown() {
        let cfg = config();
        let fam = EnvelopeFamily::for_implement(&cfg, cfg.model, "mounted-sprayer").unwrap();
        let b1 = |h: Option<f64>, f: Option<f64>| {
            fam.limits_at(
                SIGMA,
                KnownState {
                    hitch_pct: h,
                    fill_pct: f,
                },
            )
            .beta1_deg
        };
        let (lowered, raised) = (b1(Some(0.0), Some(100.0)), b1(Some(100.0), Some(100.0)));
        assert!(
            lowered - raised > 3.0,
            "raising the full sprayer costs {}°",
            lowered - raised
        );
        // On a slope just short of DANGER raised and full (ratio 0.96): lowered it is not.
        let beta = 0.96 * raised;
        let mut p = rollwatch_io::replay::pipeline_for(&cfg, None).unwrap();
        let rhs =
            |h: Option<f64>| move |t: i64| vec![encode::hitch(0xF0, false, h, t), fill(100.0, t)];

        // Before any hitch or fill frame: both unknown, the worst state of all.
        let s = stand(&mut p, beta, 0, S, &|_| vec![]);
        assert_eq!(
            s.flags & (flags::HITCH_UNKNOWN | flags::FILL_UNKNOWN),
            flags::HITCH_UNKNOWN | flags::FILL_UNKNOWN
        );
        assert!(s.hitch_pct.is_nan() && s.fill_pct.is_nan());
        assert!(
            (s.beta1_deg - b1(None, None)).abs() < 1e-9,
            "{} {}",
            s.beta1_deg,
            b1(None, None)
        );
        assert_eq!(s.level(), Level::Danger);

        // Lowered and full: looked up at that state; below DANGER (the hold keeps the
        // level for 2 s, so give it 5).
        let s = stand(&mut p, beta, S, 6 * S, &rhs(Some(0.0)));
        assert_eq!(
            s.flags & (flags::HITCH_UNKNOWN | flags::FILL_UNKNOWN),
            0,
            "{:?}",
            rollwatch_core::status::flag_words(s.flags)
        );
        assert_eq!((s.hitch_pct, s.fill_pct), (0.0, 100.0));
        assert!((s.beta1_deg - lowered).abs() < 1e-9);
        assert!(s.level() < Level::Danger, "{:?}", s.level());

        // Raised: DANGER at once, as a rigid reading of the configured state would not say.
        let s = stand(&mut p, beta, 6 * S, 7 * S, &rhs(Some(100.0)));
        assert_eq!(s.hitch_pct, 100.0);
        assert!((s.beta1_deg - raised).abs() < 1e-9);
        assert_eq!(s.level(), Level::Danger);

        // The hitch sensor falls silent: unknown once its reading is 1 s old.
        let s = stand(&mut p, beta, 7 * S, 7 * S + 900_000_000, &|t| {
            vec![fill(100.0, t)]
        });
        assert_eq!(s.flags & flags::HITCH_UNKNOWN, 0);
        let s = stand(
            &mut p,
            beta,
            7 * S + 900_000_000,
            8 * S + 200_000_000,
            &|t| vec![fill(100.0, t)],
        );
        assert_ne!(s.flags & flags::HITCH_UNKNOWN, 0);
        assert!(s.hitch_pct.is_nan());
        assert!((s.beta1_deg - b1(None, Some(100.0))).abs() < 1e-9);
        // Back, then "not available": unknown at the next frame.
        stand(&mut p, beta, 9 * S, 10 * S, &rhs(Some(40.0)));
        let s = stand(&mut p, beta, 10 * S, 10 * S + S / 20, &rhs(None));
        assert_ne!(s.flags & flags::HITCH_UNKNOWN, 0);
        // The words clients show.
        assert!(rollwatch_core::status::flag_words(s.flags).contains(&"HITCH UNKNOWN"));
    }
}

/// The daemon end to end: with the mounted sprayer active, the envelope it publishes for
/// drawing follows the hitch (each blob says its state), and its statuses carry the state.
#[test]
fn the_daemon_publishes_the_envelope_of_the_current_state() {
    use crate::common::{iox, rig};
    use iceoryx2::prelude::*;
    use rollwatch_core::envelope::Envelope;
    let d = rig::test_dir("drawn-state");
    let prefix = rig::prefix("drawnst");
    let root = env!("CARGO_MANIFEST_DIR");
    let vehicle = std::fs::read_to_string(format!(
        "{root}/config/examples/mounted-sprayer-tractor.toml"
    ))
    .unwrap()
    .replace("\"../implements/", &format!("\"{root}/config/implements/"));
    let cfg = d.join("vehicle.toml");
    std::fs::write(
        &cfg,
        format!("{vehicle}\n[daemon]\niceoryx2_prefix = \"{prefix}\"\nheartbeat_ms = 50\n"),
    )
    .unwrap();
    // 8 s on a 12° slope, right side uphill: the hitch rises 0 → 100 % from 2 s to 4 s,
    // the tank stays full; frames timed from now so the daemon replays them live.
    let (pitch, roll) = crate::common::euler_pitch_roll(crate::common::up(12.0, -90.0));
    let mut log = String::new();
    let t0 = rig::now_s();
    for k in 0..800 {
        let t = k as f64 * 0.01;
        let ns = ((t0 + t) * 1e9) as i64;
        let mut frames = vec![rollwatch_core::can::encode::ssi2(0xE2, pitch, roll, 0, ns)];
        if k % 10 == 0 {
            let h = ((t - 2.0) / 2.0).clamp(0.0, 1.0) * 100.0;
            frames.push(rollwatch_core::can::encode::hitch(0xF0, false, Some(h), ns));
            frames.push(live::fill(100.0, ns));
        }
        for f in frames {
            let data: String = f.payload().iter().map(|b| format!("{b:02X}")).collect();
            log += &format!("({:.6}) can0 {:08X}#{data}\n", ns as f64 * 1e-9, f.id);
        }
    }
    let log_path = d.join("drive.log");
    std::fs::write(&log_path, log).unwrap();
    let dmn = iox::Daemon::new(
        rig::rollwatchd(
            &cfg,
            &[
                "--source",
                &format!("log:{}", log_path.display()),
                "--speed",
                "1",
            ],
        )
        .spawn()
        .unwrap(),
    );
    let node = iox::node(&prefix);
    let statuses = iox::status_subscriber(&node);
    // The envelope service is made just after the status one: wait for it too (a race
    // seen in CI under load).
    let name: ServiceName = "rollwatch/envelope".try_into().unwrap();
    let wait_end = std::time::Instant::now() + std::time::Duration::from_secs(10);
    let envelopes = loop {
        match node
            .service_builder(&name)
            .publish_subscribe::<[u8]>()
            .open()
        {
            Ok(s) => break s.subscriber_builder().create().unwrap(),
            Err(e) => assert!(
                std::time::Instant::now() < wait_end,
                "no envelope service: {e:?}"
            ),
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    };
    let mut states = Vec::new();
    let mut last_status = None;
    let end = std::time::Instant::now() + std::time::Duration::from_secs(20);
    while std::time::Instant::now() < end {
        while let Ok(Some(b)) = envelopes.receive() {
            let e = Envelope::from_cbor(b.payload()).unwrap();
            states.push(e.meta.state.map(|s| (s.hitch_pct, s.fill_pct)));
        }
        while let Ok(Some(s)) = statuses.receive() {
            last_status = Some(*s.payload());
        }
        if states.contains(&Some((100.0, 100.0))) {
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    drop((statuses, envelopes, node));
    let out = dmn.stop();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    // Lowered first (or unknown before the first frames), raised at the end, through
    // states between; each blob names its state.
    let known: Vec<(f64, f64)> = states.iter().flatten().copied().collect();
    assert!(
        known.iter().any(|s| s.0 == 0.0 && s.1 == 100.0),
        "{states:?}"
    );
    assert!(known.iter().any(|s| s.0 > 10.0 && s.0 < 90.0), "{states:?}");
    assert_eq!(known.last(), Some(&(100.0, 100.0)), "{states:?}");
    let s = last_status.expect("statuses").0;
    assert_eq!((s.hitch_pct, s.fill_pct), (100.0, 100.0));
}
