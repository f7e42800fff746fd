//! `rollwatch events replay` (issue #27, item 6): an event's records, replayed through the
//! core from a pipeline state the recorder kept, make every recorded status again to the
//! bit — from any of its states, on every scenario of `replay/` (the inclinometer, the
//! IMU alone, tyres, a moving hitch and tank, an overturn and its alarm), with the inputs
//! that are not frames (the bus lost and back, an implement switched, the alarm
//! cancelled). A changed frame or state is found; a hostile state is refused, named.

use std::path::Path;

use rollwatch_core::can::frame::Frame;
use rollwatch_core::pipeline::{Output, Pipeline, PipelineState, RestoreError};
use rollwatch_core::recorder::record::{Input, Record};
use rollwatch_core::recorder::reproduce::{Divergence, reproduce};
use rollwatch_core::recorder::state_clock::StateClock;
use rollwatch_core::time::Timestamp;
use rollwatch_core::vehicle::VehicleConfig;
use rollwatch_io::replay::implement_index;
use rollwatch_io::simulate::{Scenario, simulate};

use crate::common::rig;
use crate::common::rig::output_text as text;

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

/// The daemon's pipeline for `cfg` with `implement` active (every envelope).
fn pipeline(cfg: &VehicleConfig, implement: Option<&str>) -> Pipeline {
    let envelopes = rollwatch_core::envelope::implement_envelopes(cfg, cfg.model).unwrap();
    let active = implement_index(cfg, implement.or(cfg.active_implement.as_deref())).unwrap();
    Pipeline::new(cfg, cfg.model, envelopes, active)
}

/// The records the daemon's recorder gets for `frames`, with `inputs` given to the
/// pipeline at their times (a bus lost is followed by its FAULT status at once, as the
/// daemon's loop does): frames, statuses, inputs and a state a second.
fn record(p: &mut Pipeline, frames: &[Frame], inputs: &[(i64, Input)]) -> Vec<Record> {
    let mut recs = vec![];
    let mut clock = StateClock::default();
    let mut emit = |p: &mut Pipeline, o: Output, recs: &mut Vec<Record>| {
        recs.push(Record::Status {
            t_ns: o.t_ns,
            status: o.status,
        });
        p.after_publish();
        if clock.due(o.t_ns) {
            recs.push(Record::State {
                t_ns: o.t_ns,
                cbor: p.snapshot().to_cbor(),
            });
        }
    };
    let mut inputs = inputs.iter().peekable();
    for f in frames {
        while let Some(due) = p.poll_timeout().filter(|&d| d <= f.timestamp()) {
            let Some(o) = p.handle_timeout(due) else {
                break;
            };
            emit(p, o, &mut recs);
        }
        while let Some(&&(t, input)) = inputs.peek().filter(|(t, _)| *t <= f.t_ns) {
            inputs.next();
            recs.push(Record::Input { t_ns: t, input });
            match input {
                Input::BusDown(d) => {
                    p.set_bus_down(d);
                    if d {
                        let o = p.handle_tick(Timestamp::from_ns(t));
                        emit(p, o, &mut recs);
                    }
                }
                Input::Implement(n) => assert!(p.set_implement(usize::from(n))),
                Input::CancelAlarm => {
                    p.cancel_alarm();
                }
                Input::Restart => p.restart(),
            }
        }
        recs.push(Record::Frame(*f));
        if let Some(o) = p.handle_frame(f) {
            emit(p, o, &mut recs);
        }
    }
    recs
}

fn scenario(name: &str) -> (Scenario, VehicleConfig, Vec<Frame>) {
    let sc = Scenario::load(&root().join(format!("replay/{name}.toml"))).unwrap();
    let cfg = crate::common::replay_scenario_vehicle(&sc);
    let (frames, _) = simulate(&sc, &cfg).unwrap();
    (sc, cfg, frames.into_iter().map(|lf| lf.frame).collect())
}

fn statuses(recs: &[Record]) -> u64 {
    recs.iter()
        .filter(|r| matches!(r, Record::Status { .. }))
        .count() as u64
}

/// Reproduces `recs` from every `step`-th state; returns how many starts were checked.
fn reproduce_from_states(cfg: &VehicleConfig, recs: &[Record], step: usize, what: &str) -> usize {
    let starts: Vec<usize> = recs
        .iter()
        .enumerate()
        .filter(|(_, r)| matches!(r, Record::State { .. }))
        .map(|(i, _)| i)
        .step_by(step)
        .collect();
    assert!(starts.len() >= 3, "{what}: {} states", starts.len());
    for &i in &starts {
        // A new pipeline, bare tractor active: the state says which implement.
        let mut p = pipeline(cfg, Some("none"));
        let r = reproduce(&mut p, &recs[i..])
            .unwrap_or_else(|d| panic!("{what}: from record {i}: {d}"));
        assert_eq!(r.statuses, statuses(&recs[i..]), "{what}: from record {i}");
        assert_eq!(r.statuses_before, 0);
    }
    starts.len()
}

/// Every scenario of replay/, from every fifth state: identical to the bit.
#[test]
fn every_scenario_reproduces_to_the_bit_from_any_state() {
    let mut names: Vec<String> = std::fs::read_dir(root().join("replay"))
        .unwrap()
        .filter_map(|e| {
            let n = e.unwrap().file_name().into_string().unwrap();
            n.strip_suffix(".expect.toml").map(str::to_string)
        })
        .collect();
    names.sort();
    assert!(names.len() >= 9, "{names:?}");
    for name in &names {
        let (sc, cfg, frames) = scenario(name);
        let mut p = pipeline(&cfg, sc.scenario.implement.as_deref());
        let recs = record(&mut p, &frames, &[]);
        let n = reproduce_from_states(&cfg, &recs, 5, name);
        println!(
            "{name}: {} statuses, reproduced from {n} states",
            statuses(&recs)
        );
    }
}

/// The IMU alone (settling from a standing start, then on the move), and the inputs
/// that are not frames: the bus lost for 2 s, the alarm cancelled during its countdown.
#[test]
fn the_imu_alone_and_the_inputs_that_are_not_frames_reproduce() {
    use rollwatch_core::can::profile::Role;
    let (_, cfg, frames) = scenario("overturn-side-slope");
    let mut imu = cfg.clone();
    imu.sensors.retain(|s| s.role != Role::Inclination);
    let t0 = frames[0].t_ns;
    let s = 1_000_000_000i64;
    let inputs = [
        (t0 + 12 * s, Input::BusDown(true)),
        (t0 + 14 * s, Input::BusDown(false)),
    ];
    for (what, c) in [("inclinometer", &cfg), ("IMU alone", &imu)] {
        let mut p = pipeline(c, None);
        let recs = record(&mut p, &frames, &inputs);
        // The alarm counted down after the overturn; cancel it 5 s into its countdown
        // and record again with that input too.
        let counting = recs.iter().find_map(|r| match r {
            Record::Status { t_ns, status } if status.alarm_state == 1 => Some(*t_ns),
            _ => None,
        });
        let at = counting.unwrap_or_else(|| panic!("{what}: no countdown")) + 5 * s;
        let mut with_cancel = inputs.to_vec();
        with_cancel.push((at, Input::CancelAlarm));
        let mut p = pipeline(c, None);
        let recs = record(&mut p, &frames, &with_cancel);
        assert!(
            recs.iter().any(
                |r| matches!(r, Record::Status { t_ns, status } if *t_ns > at && status.alarm_state == 3)
            ),
            "{what}: the cancel shows"
        );
        let n = reproduce_from_states(c, &recs, 3, what);
        println!("{what}: reproduced from {n} states");
    }
}

/// An implement switched mid-drive (the control socket's input) reproduces; a change of
/// one frame's byte, or of one byte of a later state, is found and named.
#[test]
fn a_switch_reproduces_and_a_changed_frame_or_state_is_found() {
    let (sc, cfg, frames) = scenario("turn-uphill-22-sprayer");
    let t0 = frames[0].t_ns;
    let active = implement_index(&cfg, sc.scenario.implement.as_deref()).unwrap();
    let other = if active == 0 { 1 } else { 0 };
    let inputs = [(t0 + 8_000_000_000, Input::Implement(other as u8))];
    let mut p = pipeline(&cfg, sc.scenario.implement.as_deref());
    let recs = record(&mut p, &frames, &inputs);
    reproduce_from_states(&cfg, &recs, 4, "with a switch");

    let first_state = recs
        .iter()
        .position(|r| matches!(r, Record::State { .. }))
        .unwrap();
    // One byte of a frame with a measurement, half-way through.
    let mut bad = recs.clone();
    let i = (bad.len() / 2..bad.len())
        .find(|&i| {
            matches!(bad[i], Record::Frame(_)) && matches!(bad[i + 1], Record::Status { .. })
        })
        .unwrap();
    let Record::Frame(f) = &mut bad[i] else {
        unreachable!()
    };
    f.data[1] ^= 0x04;
    let d = reproduce(&mut pipeline(&cfg, None), &bad[first_state..]).unwrap_err();
    assert!(
        // At its status or, for a rate the attitude integrates over the next interval,
        // a few records on.
        matches!(d, Divergence::Status { record, .. } if (i + 1 - first_state..i + 50 - first_state).contains(&record)),
        "{d} (frame at record {i}, first state {first_state}: {:?})",
        bad[i]
    );
    println!("a changed frame: {d}");
    // One byte inside a later state's CBOR (a number, not a key).
    let mut bad = recs.clone();
    let j = bad
        .iter()
        .rposition(|r| matches!(r, Record::State { .. }))
        .unwrap();
    let Record::State { cbor, .. } = &mut bad[j] else {
        unreachable!()
    };
    let k = cbor.windows(8).position(|w| w == b"sequence").unwrap() + 9;
    cbor[k] ^= 0x01;
    let d = reproduce(&mut pipeline(&cfg, None), &bad[first_state..]).unwrap_err();
    assert_eq!(
        d,
        Divergence::State {
            record: j - first_state,
            t_ns: recs[j].t_ns()
        }
    );
}

/// A state that does not decode, one for another sensor set, and one with a fast packet
/// longer than any: refused, named, no panic.
#[test]
fn a_hostile_or_foreign_state_is_refused_and_named() {
    use rollwatch_core::can::profile::Role;
    let (_, cfg, frames) = scenario("overturn-side-slope");
    let mut p = pipeline(&cfg, None);
    let recs = record(&mut p, &frames[..3000], &[]);
    let Some(Record::State { cbor, .. }) = recs.iter().find(|r| matches!(r, Record::State { .. }))
    else {
        panic!()
    };
    for cut in [0, 1, cbor.len() / 2, cbor.len() - 1] {
        let e = PipelineState::from_cbor(&cbor[..cut]).unwrap_err();
        assert!(matches!(e, RestoreError::Undecodable(_)), "{e}");
    }
    let s = PipelineState::from_cbor(cbor).unwrap();
    let mut imu = cfg.clone();
    imu.sensors.retain(|s| s.role != Role::Inclination);
    let e = pipeline(&imu, None).restore(s.clone()).unwrap_err();
    assert_eq!(
        e,
        RestoreError::Inconsistent("it is for another number of sensors")
    );
    assert!(e.to_string().contains("another number of sensors"), "{e}");
    // A fast packet's length past its buffer, written into the CBOR (`len: 10 000`).
    let mut v: ciborium::Value = ciborium::from_reader(&cbor[..]).unwrap();
    let fast = v
        .as_map_mut()
        .unwrap()
        .iter_mut()
        .find(|(k, _)| k.as_text() == Some("input"))
        .unwrap();
    let fast = fast
        .1
        .as_map_mut()
        .unwrap()
        .iter_mut()
        .find(|(k, _)| k.as_text() == Some("fast"))
        .unwrap();
    let first = &mut fast.1.as_array_mut().unwrap()[0];
    let len = first
        .as_map_mut()
        .unwrap()
        .iter_mut()
        .find(|(k, _)| k.as_text() == Some("len"))
        .unwrap();
    len.1 = ciborium::Value::Integer(10_000.into());
    let mut hostile = vec![];
    ciborium::into_writer(&v, &mut hostile).unwrap();
    let e = pipeline(&cfg, None)
        .restore(PipelineState::from_cbor(&hostile).unwrap())
        .unwrap_err();
    assert!(matches!(e, RestoreError::Inconsistent(_)), "{e}");
    // And an event without a state: nothing to start from.
    let no_state: Vec<Record> = recs
        .iter()
        .filter(|r| !matches!(r, Record::State { .. }))
        .cloned()
        .collect();
    assert_eq!(
        reproduce(&mut pipeline(&cfg, None), &no_state).unwrap_err(),
        Divergence::NoState
    );
}

/// The user's path: `replay --offline --events`, then `rollwatch events replay ID`:
/// exit 0 and "identical to the bit"; with another configuration, exit 78 naming both
/// hashes; a file whose frame was changed (its CRC made good), exit 1 naming the record.
#[test]
fn events_replay_on_the_command_line() {
    let d = rig::test_dir("ev-replay");
    let log = root().join("replay/overturn-side-slope.log");
    let cfg = root().join("config/rollwatch.toml");
    let events = d.join("events");
    let run = |args: &[&str]| {
        std::process::Command::new(env!("CARGO_BIN_EXE_rollwatch"))
            .current_dir(root())
            .args(args)
            .output()
            .unwrap()
    };
    let o = run(&[
        "replay",
        log.to_str().unwrap(),
        "--offline",
        "--config",
        cfg.to_str().unwrap(),
        "--out",
        d.join("t.csv").to_str().unwrap(),
        "--events",
        events.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let dir = events.to_str().unwrap();
    let replay_with = |config: &Path| {
        run(&[
            "events",
            "--dir",
            dir,
            "--config",
            config.to_str().unwrap(),
            "replay",
            "1",
        ])
    };
    let o = replay_with(&cfg);
    assert!(o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("identical to the bit"), "{}", text(&o));
    println!("{}", text(&o));
    // Another configuration: the sprayer tractor.
    let other = root().join("config/examples/mounted-sprayer-tractor.toml");
    let o = replay_with(&other);
    assert_eq!(o.status.code(), Some(78), "{}", text(&o));
    assert!(
        text(&o).contains("recorded with configuration"),
        "{}",
        text(&o)
    );
    // A frame changed in the file, its CRC recomputed.
    let path = &rollwatch_io::event_file::list(&events)[0].path;
    let mut bytes = std::fs::read(path).unwrap();
    let ev = rollwatch_io::event_file::read(path).unwrap();
    let frame = ev
        .records
        .iter()
        .filter(|r| matches!(r, Record::Frame(_)))
        .nth(8000)
        .unwrap();
    let mut enc = vec![0u8; 64 * 1024];
    let n = frame.encode(&mut enc);
    let at = bytes.windows(n).position(|w| w == &enc[..n]).unwrap();
    // The frame's second data byte (payload: kind, t_ns, id, flags, len, data).
    bytes[at + 8 + 1 + 8 + 4 + 2 + 1] ^= 0x10;
    let crc = crc32fast::hash(&bytes[at + 8..at + n]);
    bytes[at + 4..at + 8].copy_from_slice(&crc.to_le_bytes());
    std::fs::write(path, &bytes).unwrap();
    let o = replay_with(&cfg);
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    assert!(text(&o).contains("not reproduced: record"), "{}", text(&o));
    println!("{}", text(&o));
}
