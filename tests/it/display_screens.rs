//! The display's screens for OK, WARNING, DANGER and FAULT, rendered from its real view
//! code into a terminal buffer and then to PNG. `ROLLWATCH_WRITE_SCREENSHOTS=1 cargo test
//! --test it display_screens::` refreshes docs/screenshots/; otherwise they go to a temporary
//! folder and are only checked.

use crate::common;

use ratatui::Terminal;
use ratatui::backend::TestBackend;
use rollwatch_core::envelope::{Envelope, EnvelopeRequest};
use rollwatch_core::status::StabilityStatus;
use rollwatch_display::view::{Alarm, DisplayConfig, DisplayState};

fn status(level: u8, beta: f64, sigma: f64, margin: f64, ttl: f64, flags: u32) -> StabilityStatus {
    let mut a = rollwatch_core::monitor::Monitor::blind_assessment();
    a.level = rollwatch_core::monitor::Level::from_u8(level);
    if level < 4 {
        a.beta_deg = beta;
        a.sigma_deg = sigma;
        a.beta_eff_deg = beta + 0.3;
        a.sigma_eff_deg = sigma + 2.0;
        a.margin1_deg = margin;
        a.ratio = beta / (beta + margin);
        a.time_to_limit_s = ttl;
        a.heading_deg = 12.0;
        a.speed_mps = 1.5;
        a.unsafe_sectors = (0..72)
            .filter(|k| !(12..=30).contains(k))
            .fold(0u128, |m, k| m | 1 << k);
    }
    a.flags = flags;
    a.envelope = 1;
    StabilityStatus::from_assessment(
        &a,
        rollwatch_core::vehicle::ModelKind::B,
        5_000_000,
        0,
        1,
        0,
        0,
    )
}

/// The one daemon: its samples numbered in order, each published at the time it is fed
/// (the display's monotonic clock).
#[derive(Default)]
struct Daemon {
    seq: u64,
}

impl Daemon {
    fn feed(&mut self, s: &mut DisplayState, mut st: StabilityStatus, t: i64) -> Alarm {
        self.seq += 1;
        st.sequence = self.seq;
        st.publish_mono_ns = t;
        s.handle_status(st, 1, t)
    }
}

fn screen(state: &DisplayState, now: i64) -> ratatui::buffer::Buffer {
    let mut t = Terminal::new(TestBackend::new(100, 32)).unwrap();
    t.draw(|f| state.render(f, now)).unwrap();
    t.backend().buffer().clone()
}

fn text(buf: &ratatui::buffer::Buffer) -> String {
    let a = buf.area;
    (0..a.height)
        .map(|y| {
            (0..a.width)
                .map(|x| buf[(x, y)].symbol().to_string())
                .collect::<String>()
                + "\n"
        })
        .collect()
}

#[test]
fn screens_for_each_level_render_and_save_as_png() {
    let cfg = common::paper_config();
    let env = Envelope::generate(
        &cfg,
        &EnvelopeRequest {
            implement: Some("sprayer".into()),
            step_deg: 1.0,
            ..Default::default()
        },
    )
    .unwrap();
    let write = std::env::var("ROLLWATCH_WRITE_SCREENSHOTS").is_ok();
    let dir = if write {
        std::path::PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/docs/screenshots"))
    } else {
        std::env::temp_dir().join(format!("rollwatch-screens-{}", std::process::id()))
    };
    std::fs::create_dir_all(&dir).unwrap();
    let t0 = 1_700_000_000_000_000_000i64;
    for (name, st, stale, want) in [
        ("ok", status(0, 6.0, 90.0, 27.0, f64::NAN, 0), false, "OK"),
        (
            "warning",
            status(2, 27.0, 95.0, 6.1, f64::NAN, 0),
            false,
            "WARNING",
        ),
        (
            "danger",
            status(3, 21.5, -55.0, 1.2, 0.4, 0),
            false,
            "DANGER",
        ),
        (
            "fault",
            status(4, 0.0, 0.0, 0.0, 0.0, 1 | 4 | (1 << 16)),
            true,
            "FAULT",
        ),
        (
            "settling",
            status(
                5,
                0.0,
                0.0,
                0.0,
                0.0,
                rollwatch_core::estimator::flags::ATTITUDE_SETTLING,
            ),
            false,
            "SETTLING",
        ),
    ] {
        let mut s = DisplayState::new(DisplayConfig::default());
        s.set_envelope(env.clone());
        let mut d = Daemon::default();
        for k in 0..30 {
            d.feed(&mut s, st, t0 + k * 100_000_000);
        }
        let now = t0 + 3_000_000_000 + if stale { 2_000_000_000 } else { 0 };
        let buf = screen(&s, now);
        let t = text(&buf);
        // Every row of the word in block letters (a letter without a glyph is blank).
        for row in rollwatch_display::view::big_text(want, 200) {
            assert!(t.contains(row.trim_end()), "{name}:\n{t}");
        }
        if name == "fault" {
            assert!(
                t.contains("NO DATA FROM ROLLWATCHD") && t.contains("CAN BUS DOWN"),
                "{t}"
            );
        } else if name == "settling" {
            // Not known yet, in words; no value, never OK.
            assert!(t.contains("measuring the slope: not known yet"), "{t}");
            assert!(!t.contains(rollwatch_display::view::big_text("OK", 200)[0].trim_end()));
            assert!(t.contains("slope            — °"), "{t}");
        } else {
            assert!(t.contains("margin to lift"), "{t}");
        }
        let png = dir.join(format!("{name}.png"));
        rollwatch_cli::plot::write_terminal_png(&buf, &png).unwrap();
        let img = image::open(&png).unwrap();
        assert_eq!((img.width(), img.height()), (1000, 640));
    }
}

#[test]
fn monochrome_uses_no_colour() {
    let mut s = DisplayState::new(DisplayConfig {
        monochrome: true,
        ..DisplayConfig::default()
    });
    Daemon::default().feed(&mut s, status(3, 21.5, -55.0, 1.2, 0.4, 0), 0);
    let buf = screen(&s, 0);
    let band_cell = &buf[(50, 2)];
    assert_eq!(band_cell.bg, ratatui::style::Color::Reset);
    assert!(
        band_cell
            .modifier
            .contains(ratatui::style::Modifier::REVERSED)
    );
}

#[test]
fn layout_fits_80_by_24() {
    let mut s = DisplayState::new(DisplayConfig::default());
    Daemon::default().feed(&mut s, status(1, 15.0, 90.0, 12.0, f64::NAN, 0), 0);
    let mut t = Terminal::new(TestBackend::new(80, 24)).unwrap();
    t.draw(|f| s.render(f, 0)).unwrap();
    let txt = text(t.backend().buffer());
    assert!(
        // At 80 columns the labels are the short ones ("margin", not "margin to lift").
        txt.contains(rollwatch_display::view::big_text("CAUTION", 200)[0].trim_end())
            && txt.contains("margin     12.0 °"),
        "{txt}"
    );
}

#[test]
fn alarm_rings_on_warning_and_danger_and_acknowledge_never_silences_danger() {
    let mut s = DisplayState::new(DisplayConfig::default());
    let mut d = Daemon::default();
    assert!(
        !d.feed(&mut s, status(0, 5.0, 90.0, 20.0, f64::NAN, 0), 0)
            .sound
    );
    assert!(
        d.feed(&mut s, status(2, 25.0, 90.0, 5.0, f64::NAN, 0), 1)
            .sound
    );
    d.feed(&mut s, status(0, 5.0, 90.0, 20.0, f64::NAN, 0), 2);
    s.acknowledge(3);
    assert!(
        !d.feed(&mut s, status(2, 25.0, 90.0, 5.0, f64::NAN, 0), 4)
            .sound,
        "acknowledged WARNING rang"
    );
    assert!(
        d.feed(&mut s, status(3, 26.0, 90.0, 1.0, 0.5, 0), 5).sound,
        "DANGER silenced"
    );
}

/// What the client's checks find wrong shows as FAULT with its reason, never the level
/// the sample claims: two publishers interleaved, a gap, a sample from another clock, an
/// old sample (a dead daemon's history, seen by a display that starts late).
#[test]
fn untrusted_samples_show_fault_with_the_reason() {
    let ok = status(0, 6.0, 90.0, 27.0, f64::NAN, 0);
    let at = |mut st: StabilityStatus, seq: u64, mono: i64| {
        st.sequence = seq;
        st.publish_mono_ns = mono;
        st
    };
    let t = 50_000_000_000i64;
    let shows = |s: &DisplayState, now: i64, words: &str| {
        let txt = text(&screen(s, now));
        assert!(
            txt.contains(rollwatch_display::view::big_text("FAULT", 200)[0].trim_end())
                && txt.contains(words),
            "{words}:\n{txt}"
        );
    };
    let mut s = DisplayState::new(DisplayConfig::default());
    s.connected(1);
    s.handle_status(at(ok, 1, t), 7, t);
    s.handle_status(at(ok, 2, t), 8, t);
    s.handle_status(at(ok, 3, t), 7, t);
    shows(&s, t, "FOREIGN PUBLISHER");

    let mut s = DisplayState::new(DisplayConfig::default());
    s.connected(1);
    s.handle_status(at(ok, 1, t), 7, t);
    s.handle_status(at(ok, 9, t), 7, t);
    shows(&s, t, "STATUS GAP (expected 2, got 9)");

    let mut s = DisplayState::new(DisplayConfig::default());
    s.connected(1);
    s.handle_status(at(ok, 1, t + 3_600_000_000_000), 7, t);
    shows(&s, t, "CLOCK MISMATCH");

    let mut s = DisplayState::new(DisplayConfig::default());
    s.connected(1);
    s.handle_status(at(ok, 1, t - 5_000_000_000), 7, t);
    shows(&s, t, "NO DATA FROM ROLLWATCHD");

    let mut s = DisplayState::new(DisplayConfig::default());
    s.connected(2);
    s.handle_status(at(ok, 1, t), 7, t);
    shows(&s, t, "FOREIGN PUBLISHER");
}

fn screen_of(state: &DisplayState, w: u16, h: u16, now: i64) -> String {
    let mut t = Terminal::new(TestBackend::new(w, h)).unwrap();
    t.draw(|f| state.render(f, now)).unwrap();
    text(t.backend().buffer())
}

/// 60 s of WARNING then DANGER at 120 columns: the history strip spans the whole width
/// (not 60 cells of it), has a time axis, and reads without colour.
#[test]
fn the_history_strip_spans_the_width_with_a_time_axis_and_reads_without_colour() {
    for monochrome in [false, true] {
        let mut s = DisplayState::new(DisplayConfig {
            monochrome,
            ..DisplayConfig::default()
        });
        let mut d = Daemon::default();
        let t0 = 1_000_000_000_000i64;
        for k in 0..61 {
            let level = if k < 30 { 2 } else { 3 };
            d.feed(
                &mut s,
                status(level, 25.0, 90.0, 3.0, f64::NAN, 0),
                t0 + k * 1_000_000_000,
            );
        }
        let txt = screen_of(&s, 120, 36, t0 + 60_000_000_000);
        let strip: Vec<&str> = txt
            .lines()
            .skip_while(|l| !l.contains("last 60 s"))
            .skip(1)
            .take_while(|l| !l.contains("-60 s"))
            .collect();
        assert!(!strip.is_empty(), "{txt}");
        for row in &strip {
            let marks = row.chars().filter(|c| "▆█".contains(*c)).count();
            assert!(
                marks >= 110,
                "{marks} of 118 cells used (monochrome {monochrome}):\n{txt}"
            );
        }
        assert!(
            txt.contains("-60 s") && txt.contains("-30 s") && txt.contains("now"),
            "{txt}"
        );
    }
}

/// A terminal below 80×24 shows the band and says it is too small, never a truncated
/// screen.
#[test]
fn a_terminal_below_80_by_24_shows_the_band_and_says_so() {
    let mut s = DisplayState::new(DisplayConfig::default());
    Daemon::default().feed(&mut s, status(3, 21.5, -55.0, 1.2, 0.4, 0), 0);
    let txt = screen_of(&s, 60, 20, 0);
    assert!(
        txt.contains(rollwatch_display::view::big_text("DANGER", 200)[0].trim_end()),
        "{txt}"
    );
    assert!(
        txt.contains("too small") && txt.contains("80×24 needed"),
        "{txt}"
    );
    assert!(txt.contains("margin to lift 1.2"), "{txt}");
}

/// The chart as the driver sees it: with the left side uphill (σ = +90°) "you" is on
/// the left, and the sides are named.
#[test]
fn the_chart_puts_left_uphill_on_the_left_and_names_the_sides() {
    let mut s = DisplayState::new(DisplayConfig::default());
    Daemon::default().feed(&mut s, status(1, 15.0, 88.0, 12.0, f64::NAN, 0), 0);
    let txt = screen_of(&s, 100, 32, 0);
    let you = txt
        .lines()
        .find(|l| l.contains("you"))
        .expect("you on the chart");
    let chart = &you[you.rfind("││").expect("the chart's border") + "││".len()..];
    let mid = chart.chars().count() / 2;
    let at = chart[..chart.find("you").unwrap()].chars().count();
    assert!(
        at < mid,
        "left uphill drawn on the right ({at} of {}):\n{txt}",
        2 * mid
    );
    for words in ["front uphill", "left", "right", "uphill"] {
        assert!(txt.contains(words), "{words}:\n{txt}");
    }
}

/// Without the envelope blob (a display that joined late, a daemon being restarted) the
/// implement is named from the configuration, never "#1".
#[test]
fn the_implement_is_named_from_the_configuration_without_the_envelope() {
    let mut s = DisplayState::new(DisplayConfig::default());
    s.set_implement_names(vec!["none".into(), "sprayer".into()]);
    let mut st = status(0, 6.0, 90.0, 27.0, f64::NAN, 0);
    st.implement_id = rollwatch_core::status::implement_id(Some("sprayer"));
    Daemon::default().feed(&mut s, st, 0);
    let txt = screen_of(&s, 100, 32, 0);
    assert!(txt.contains("sprayer / B") && !txt.contains("#1"), "{txt}");
    assert!(!txt.contains("NOT IN THIS CONFIGURATION"), "{txt}");
    assert!(txt.contains("not closing"), "{txt}");
}

/// A stateful implement: the status panel says its state, "?" for what the daemon does
/// not know (and assumes the worst of), and the chart says which state it draws.
#[test]
fn the_display_shows_the_implement_state_and_draws_its_envelope() {
    use rollwatch_core::envelope::{EnvelopeFamily, KnownState};
    use rollwatch_core::estimator::flags;
    let cfg = rollwatch_io::config::load(std::path::Path::new(
        "config/examples/mounted-sprayer-tractor.toml",
    ))
    .unwrap();
    let fam = EnvelopeFamily::for_implement(&cfg, cfg.model, "mounted-sprayer").unwrap();
    let mut s = DisplayState::new(DisplayConfig::default());
    s.set_implement_names(vec![
        "none".into(),
        "sprayer".into(),
        "mounted-sprayer".into(),
    ]);
    let known = KnownState {
        hitch_pct: Some(40.0),
        fill_pct: Some(80.0),
    };
    s.set_envelope(fam.envelope_at(known));
    let mut d = Daemon::default();
    let t0 = 1_700_000_000_000_000_000i64;
    let mut st = status(1, 18.0, -90.0, 7.0, f64::NAN, 0);
    st.implement = 2;
    st.implement_id = rollwatch_core::status::implement_id(Some("mounted-sprayer"));
    st.hitch_pct = 40.0;
    st.fill_pct = 80.0;
    d.feed(&mut s, st, t0);
    let out = text(&screen(&s, t0));
    assert!(out.contains("mounted-sprayer / B"), "{out}");
    assert!(out.contains("hitch 40 % · fill 80 %"), "{out}");
    assert!(out.contains("at hitch 40 %, fill 80 %"), "{out}");
    // The hitch sensor gone: the worst position assumed, said.
    st.hitch_pct = f64::NAN;
    st.flags = flags::HITCH_UNKNOWN;
    d.feed(&mut s, st, t0 + 100_000_000);
    let out = text(&screen(&s, t0 + 100_000_000));
    assert!(out.contains("hitch ? · fill 80 %"), "{out}");
    assert!(out.contains("HITCH UNKNOWN"), "{out}");
}

/// Issue #26, finding 7: the display named the implement by its index in its own
/// configuration — started with an old configuration and then the daemon with one that
/// adds an implement first, it said "sprayer / B" while the daemon had
/// "front-loader-1t". It shows the name the daemon publishes (the envelope blob names
/// it; the status's `implement_id` says which it is), and a configuration that disagrees
/// with the daemon's is said, never silently believed.
#[test]
fn the_display_names_the_daemons_implement_and_says_when_its_configuration_differs() {
    use rollwatch_core::status::implement_id;
    let mut s = DisplayState::new(DisplayConfig::default());
    // The display's (old) configuration.
    s.set_implement_names(vec!["none".into(), "sprayer".into()]);
    // The daemon's: front-loader-1t first, the sprayer second; it is on the loader.
    let mut st = status(0, 6.0, 90.0, 27.0, f64::NAN, 0);
    st.implement = 1;
    st.implement_id = implement_id(Some("front-loader-1t"));
    Daemon::default().feed(&mut s, st, 0);
    let txt = screen_of(&s, 100, 32, 0);
    assert!(!txt.contains("sprayer / B"), "{txt}");
    assert!(txt.contains("IMPLEMENT NOT IN THIS CONFIGURATION"), "{txt}");
    // Its envelope blob names it: the name is shown, and the difference still said.
    let cfg = common::paper_config();
    let mut env = Envelope::generate(
        &cfg,
        &EnvelopeRequest {
            step_deg: 5.0,
            ..Default::default()
        },
    )
    .unwrap();
    env.meta.implement = Some("front-loader-1t".into());
    s.set_envelope(env);
    let txt = screen_of(&s, 100, 32, 0);
    assert!(txt.contains("front-loader-1t / B"), "{txt}");
    assert!(txt.contains("IMPLEMENT NOT IN THIS CONFIGURATION"), "{txt}");
    // The same implement known to both: no note.
    let mut s = DisplayState::new(DisplayConfig::default());
    s.set_implement_names(vec!["none".into(), "front-loader-1t".into()]);
    Daemon::default().feed(&mut s, st, 0);
    let txt = screen_of(&s, 100, 32, 0);
    assert!(txt.contains("front-loader-1t / B"), "{txt}");
    assert!(!txt.contains("NOT IN THIS CONFIGURATION"), "{txt}");
}

/// An overturned tractor: the band says OVERTURNED, the countdown says when help is
/// called and which key cancels it; raised and cancelled say so. 80 × 24 fits it.
#[test]
fn an_overturn_shows_the_countdown_and_the_key_that_cancels_it() {
    use rollwatch_core::status::daemon_flags::OVERTURNED;
    use rollwatch_display::view::OverturnAlarm;
    let mut s = DisplayState::new(DisplayConfig::default());
    let mut d = Daemon::default();
    let mut st = status(3, 88.0, 92.0, -60.0, f64::NAN, OVERTURNED);
    st.alarm_state = 1;
    st.alarm_remaining_ms = 27_400;
    d.feed(&mut s, st, 0);
    assert_eq!(s.overturn_alarm(0), Some(OverturnAlarm::Counting(28)));
    for (w, h) in [(100, 32), (80, 24)] {
        let txt = screen_of(&s, w, h, 0);
        assert!(
            txt.contains(rollwatch_display::view::big_text("OVERTURNED", 200)[0].trim_end())
                || txt.contains("OVERTURNED"),
            "{txt}"
        );
        assert!(
            txt.contains("calling for help in 28 s — press a to cancel"),
            "{w}×{h}: {txt}"
        );
    }
    st.alarm_state = 2;
    st.alarm_remaining_ms = 0;
    d.feed(&mut s, st, 1_000);
    assert!(screen_of(&s, 100, 32, 1_000).contains("help has been called"));
    st.alarm_state = 3;
    d.feed(&mut s, st, 2_000);
    assert!(screen_of(&s, 100, 32, 2_000).contains("the call for help was cancelled"));
    // Not overturned: no such line.
    d.feed(&mut s, status(3, 25.0, 92.0, 1.0, 2.0, 0), 3_000);
    assert_eq!(s.overturn_alarm(3_000), None);
    assert!(!screen_of(&s, 100, 32, 3_000).contains("calling for help"));
}

/// Issue #30, item 8: at 80×24 the display cut "hitch 100 % · fil", "as seen from the
/// s", "uphil" and dropped the FILL UNKNOWN line. It shortens before it cuts and never
/// drops a flag.
#[test]
fn at_80_by_24_nothing_is_cut_and_no_flag_is_dropped() {
    use rollwatch_core::estimator::flags;
    let cfg = rollwatch_io::config::load(std::path::Path::new(
        "config/examples/mounted-sprayer-tractor.toml",
    ))
    .unwrap();
    let fam =
        rollwatch_core::envelope::EnvelopeFamily::for_implement(&cfg, cfg.model, "mounted-sprayer")
            .unwrap();
    let mut s = DisplayState::new(DisplayConfig::default());
    s.set_implement_names(vec![
        "none".into(),
        "sprayer".into(),
        "mounted-sprayer".into(),
    ]);
    let t0 = 1_700_000_000_000_000_000i64;
    let mut d = Daemon::default();
    let all = flags::FILL_UNKNOWN | flags::NO_HEADING | flags::NO_SPEED | flags::IMU_SLOPE;
    let mut st = status(1, 18.0, -90.0, 7.0, f64::NAN, all);
    st.implement = 2;
    st.implement_id = rollwatch_core::status::implement_id(Some("mounted-sprayer"));
    st.hitch_pct = 100.0;
    st.fill_pct = f64::NAN;
    st.tyre_roll_deg = 1.1;
    d.feed(&mut s, st, t0);
    for with_envelope in [false, true] {
        if with_envelope {
            s.set_envelope(fam.envelope_at(rollwatch_core::envelope::KnownState {
                hitch_pct: Some(100.0),
                fill_pct: Some(100.0),
            }));
        }
        let out = screen_of(&s, 80, 24, t0);
        assert!(out.contains("hitch 100 % · fill ?"), "{out}");
        for w in rollwatch_core::status::flag_words(all) {
            assert!(out.contains(w), "{w} missing or cut:\n{out}");
        }
        // front, rear, left and right: four whole "uphill" (the right one was "uphil").
        assert!(out.matches("uphill").count() >= 4, "{out}");
        // The chart's title: whole, shortened ("… from the s" before).
        let title_line = out
            .lines()
            .find(|l| l.contains("chart") || l.contains("hitch 100 %,"))
            .unwrap();
        assert!(
            title_line.contains("(uphill from the seat)")
                || title_line.contains(" rollover chart ")
                || title_line.contains("fill 100 % "),
            "{title_line}"
        );
        assert!(
            !out.contains("from the s─") && !out.contains("from the se─"),
            "{out}"
        );
    }
}
