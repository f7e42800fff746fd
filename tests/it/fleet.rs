//! The fleet over a real Zenoh router on 127.0.0.1 (`rollwatch-fleet --router`): daemons
//! on logs with their bridges, the office (`rollwatch fleet --json`) reading them; a
//! tractor killed, the router stopped and started again, an overturn. Processes are
//! stopped by their PID (and killed if a test fails first).

use std::io::BufRead;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::mpsc::{Receiver, RecvTimeoutError};
use std::time::{Duration, Instant};

use crate::common::iox::{Daemon, remove_shm};
use crate::common::rig;

/// A port free on 127.0.0.1 now.
pub(crate) fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

pub(crate) fn endpoint(port: u16) -> String {
    format!("tcp/127.0.0.1:{port}")
}

/// `rollwatch-fleet --router` listening on `port`.
pub(crate) fn router(port: u16) -> Daemon {
    let child = Command::new(env!("CARGO_BIN_EXE_rollwatch-fleet"))
        .args(["--router", "--listen", &endpoint(port)])
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    Daemon::new(child)
}

/// One tractor: its configuration (own prefix, state directory, `[fleet]`), its daemon
/// on `log` (real time at `speed`, looping unless `once`) and its bridge.
pub(crate) struct Tractor {
    cfg: PathBuf,
    prefix: String,
    daemon: Option<Daemon>,
    bridge: Option<Daemon>,
    log: PathBuf,
    speed: String,
}

impl Tractor {
    pub(crate) fn new(
        d: &Path,
        name: &str,
        port: u16,
        log: &str,
        speed: f64,
        extra: &str,
    ) -> Tractor {
        let dir = d.join(name);
        std::fs::create_dir_all(&dir).unwrap();
        // Its own iceoryx2 prefix in this test binary, whatever its name (two tests with
        // a tractor of the same name run side by side).
        static NEXT: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
        let n = NEXT.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        let prefix = rig::prefix(&format!("fl{n}"));
        let cfg = rig::Config::new(&dir, &prefix)
            .heartbeat_ms(50)
            .daemon_extra(&format!(
                "{extra}\n[fleet]\nfleet = \"farm\"\ntractor = \"{name}\"\nendpoints = [\"{}\"]\n",
                endpoint(port)
            ))
            .write();
        let mut t = Tractor {
            cfg,
            prefix,
            daemon: None,
            bridge: None,
            log: Path::new(env!("CARGO_MANIFEST_DIR")).join(log),
            speed: speed.to_string(),
        };
        t.start_daemon();
        t.start_bridge();
        t
    }

    fn start_daemon(&mut self) {
        let source = format!("log:{}", self.log.display());
        let child = rig::rollwatchd(
            &self.cfg,
            &["--source", &source, "--speed", &self.speed, "--loop"],
        )
        .stderr(
            std::fs::OpenOptions::new()
                .create(true)
                .append(true)
                .open(self.cfg.with_file_name("daemon.log"))
                .unwrap(),
        )
        .spawn()
        .unwrap();
        self.daemon = Some(Daemon::new(child));
    }

    fn start_bridge(&mut self) {
        let child = Command::new(env!("CARGO_BIN_EXE_rollwatch-fleet"))
            .arg("--config")
            .arg(&self.cfg)
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        self.bridge = Some(Daemon::new(child));
    }

    /// SIGKILL to the daemon and the bridge: the tractor switched off.
    /// The bridge's PID (0 when it is not running).
    pub(crate) fn bridge_pid(&mut self) -> i32 {
        self.bridge.as_mut().map_or(0, |b| b.child().id() as i32)
    }

    pub(crate) fn kill(&mut self) {
        for p in [self.daemon.take(), self.bridge.take()]
            .into_iter()
            .flatten()
        {
            drop(p);
        }
    }
}

impl Drop for Tractor {
    fn drop(&mut self) {
        self.kill();
        remove_shm(&self.prefix);
    }
}

/// `rollwatch fleet --json` on `port`, its lines (with when each came) on a channel.
fn office(port: u16, extra: &[&str]) -> (Daemon, Receiver<(Instant, serde_json::Value)>) {
    office_with(&endpoint(port), extra)
}

fn office_with(endpoint: &str, extra: &[&str]) -> (Daemon, Receiver<(Instant, serde_json::Value)>) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_rollwatch"))
        .args(["fleet", "--fleet", "farm", "--connect", endpoint, "--json"])
        .args(extra)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let out = child.stdout.take().unwrap();
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        for line in std::io::BufReader::new(out).lines() {
            let Ok(line) = line else { break };
            let v: serde_json::Value = serde_json::from_str(&line)
                .unwrap_or_else(|e| panic!("office line not JSON ({e}): {line}"));
            if tx.send((Instant::now(), v)).is_err() {
                break;
            }
        }
    });
    (Daemon::new(child), rx)
}

/// Lines until `done` says so (true), or `limit` passes (false); every line kept.
fn read_until(
    rx: &Receiver<(Instant, serde_json::Value)>,
    seen: &mut Vec<(Instant, serde_json::Value)>,
    limit: Duration,
    done: impl Fn(&[(Instant, serde_json::Value)]) -> bool,
) -> bool {
    let end = Instant::now() + limit;
    loop {
        if done(seen) {
            return true;
        }
        let left = end.saturating_duration_since(Instant::now());
        match rx.recv_timeout(left.min(Duration::from_millis(200))) {
            Ok(l) => seen.push(l),
            Err(RecvTimeoutError::Timeout) if Instant::now() < end => {}
            Err(_) => return done(seen),
        }
    }
}

/// What every single-tractor test starts with: a router, one tractor on its log with
/// its bridge, the office, and the office's lines so far (it believes the tractor).
struct OneTractor {
    port: u16,
    router: Daemon,
    tractor: Tractor,
    office: Daemon,
    rx: Receiver<(Instant, serde_json::Value)>,
    seen: Vec<(Instant, serde_json::Value)>,
}

fn one_tractor(d: &Path, name: &str, log: &str) -> OneTractor {
    let port = free_port();
    let router = router(port);
    let tractor = Tractor::new(d, name, port, log, 1.0, "");
    let (office, rx) = office(port, &[]);
    let mut seen = Vec::new();
    assert!(
        read_until(&rx, &mut seen, Duration::from_secs(30), |s| s
            .iter()
            .any(|(_, v)| believed(v, name))),
        "the office never believed {name}: {seen:#?}"
    );
    OneTractor {
        port,
        router,
        tractor,
        office,
        rx,
        seen,
    }
}

fn is(v: &serde_json::Value, kind: &str, tractor: &str) -> bool {
    v["type"] == kind && v["tractor"] == tractor
}

/// A believed status of `tractor` (a level from the monitor, not FAULT or SETTLING).
fn believed(v: &serde_json::Value, tractor: &str) -> bool {
    is(v, "status", tractor)
        && ["OK", "CAUTION", "WARNING", "DANGER"].contains(&v["level"].as_str().unwrap_or(""))
}

/// The journal sequences of `tractor`'s incidents, in the order they came.
fn sequences(seen: &[(Instant, serde_json::Value)], tractor: &str) -> Vec<u64> {
    seen.iter()
        .filter(|(_, v)| is(v, "incident", tractor))
        .map(|(_, v)| v["seq"].as_u64().unwrap())
        .collect()
}

#[test]
fn the_office_sees_three_tractors_and_one_switched_off_goes_offline_within_5_s() {
    let d = rig::test_dir("fleet-three");
    let port = free_port();
    let _router = router(port);
    let mut tractors: Vec<Tractor> = [
        ("north", "replay/contour-15.log"),
        ("south", "replay/downhill-25.log"),
        ("east", "replay/level-field-work.log"),
    ]
    .iter()
    .map(|(n, log)| Tractor::new(&d, n, port, log, 1.0, ""))
    .collect();
    let (_office, rx) = office(port, &[]);
    let mut seen = Vec::new();
    let all = read_until(&rx, &mut seen, Duration::from_secs(30), |s| {
        ["north", "south", "east"].iter().all(|t| {
            s.iter().any(|(_, v)| believed(v, t))
                && s.iter().any(|(_, v)| is(v, "online", t))
                && s.iter()
                    .any(|(_, v)| is(v, "incident", t) && v["what"]["to"] == "OK")
        })
    });
    assert!(all, "not every tractor seen with its level: {seen:#?}");
    for t in ["north", "south", "east"] {
        assert!(
            seen.iter().any(|(_, v)| is(v, "online", t)),
            "{t} never online"
        );
        let seqs = sequences(&seen, t);
        assert!(!seqs.is_empty(), "{t}: no journal entry");
        assert!(seqs.windows(2).all(|w| w[1] == w[0] + 1), "{t}: {seqs:?}");
    }
    // The contour at 15° on the paper's tractor reads 15° with its margin.
    let north = seen
        .iter()
        .rev()
        .find(|(_, v)| believed(v, "north"))
        .unwrap();
    let beta = north.1["beta_deg"].as_f64().unwrap();
    assert!((beta - 15.0).abs() < 1.0, "{}", north.1);
    assert!(north.1["margin_deg"].as_f64().unwrap() > 0.0);
    // East switched off: offline within 5 s; the others stay online.
    let killed_at = Instant::now();
    tractors[2].kill();
    let gone = read_until(&rx, &mut seen, Duration::from_secs(10), |s| {
        s.iter()
            .any(|(t, v)| *t >= killed_at && is(v, "offline", "east"))
    });
    assert!(gone, "east never offline");
    let (t, _) = seen
        .iter()
        .find(|(t, v)| *t >= killed_at && is(v, "offline", "east"))
        .unwrap();
    let after = t.duration_since(killed_at);
    eprintln!("east offline {} ms after it was killed", after.as_millis());
    assert!(after < Duration::from_secs(5), "offline after {after:?}");
    assert!(
        !seen
            .iter()
            .any(|(t, v)| *t >= killed_at && v["type"] == "offline" && v["tractor"] != "east"),
        "another tractor went offline"
    );
}

/// After the router came back at `up_at`: `tractor` believed again, the outage's FAULT
/// and a level after it among the incidents, and every journal entry of the run once,
/// in order, from the first.
fn outage_delivered(
    rx: &Receiver<(Instant, serde_json::Value)>,
    seen: &mut Vec<(Instant, serde_json::Value)>,
    up_at: Instant,
    tractor: &str,
) {
    let resumed = read_until(rx, seen, Duration::from_secs(20), |s| {
        let after: Vec<&serde_json::Value> = s
            .iter()
            .filter(|(t, v)| *t >= up_at && is(v, "incident", tractor))
            .map(|(_, v)| v)
            .collect();
        s.iter().any(|(t, v)| *t >= up_at && believed(v, tractor))
            && after.iter().any(|v| v["what"]["to"] == "FAULT")
            && after.iter().any(|v| {
                ["OK", "CAUTION", "WARNING"].contains(&v["what"]["to"].as_str().unwrap_or(""))
            })
    });
    assert!(resumed, "{seen:#?}");
    let seqs = sequences(seen, tractor);
    assert_eq!(
        seqs,
        (1..=seqs.len() as u64).collect::<Vec<_>>(),
        "{seen:#?}"
    );
}

#[test]
fn the_router_restarted_everything_reconnects_and_no_level_change_is_lost() {
    let d = rig::test_dir("fleet-restart");
    let OneTractor {
        port,
        router: router_a,
        tractor: mut t,
        office: _office,
        rx,
        mut seen,
    } = one_tractor(&d, "west", "replay/contour-15.log");
    // The router stops; meanwhile the daemon stops and starts again: the bridge
    // journals FAULT (no data) and then the levels of the new run, unseen by anyone.
    // ROLLWATCH_FLEET_OUTAGE_S=60 for the minute of a valley (docs/fleet.md).
    let outage_s: f64 = std::env::var("ROLLWATCH_FLEET_OUTAGE_S")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(8.0);
    router_a.stop();
    let down_at = Instant::now();
    drop(t.daemon.take());
    std::thread::sleep(Duration::from_secs(3));
    t.start_daemon();
    std::thread::sleep(Duration::from_secs_f64((outage_s - 3.0).max(1.0)));
    let _router_b = router(port);
    let up_at = Instant::now();
    outage_delivered(&rx, &mut seen, up_at, "west");
    let first_status = seen
        .iter()
        .find(|(t, v)| *t >= up_at && is(v, "status", "west"))
        .unwrap()
        .0;
    let back = first_status.duration_since(up_at);
    eprintln!(
        "router down {:.1} s; statuses again {} ms after it started",
        up_at.duration_since(down_at).as_secs_f64(),
        back.as_millis()
    );
    assert!(
        back < Duration::from_secs(5),
        "statuses resumed after {back:?}"
    );
    // The FAULT while the router was down names why.
    let fault = seen
        .iter()
        .find(|(t, v)| *t >= up_at && is(v, "incident", "west") && v["what"]["to"] == "FAULT")
        .unwrap();
    let why = fault.1["what"]["distrust"].as_str().unwrap_or("");
    assert!(why.contains("NO DATA FROM ROLLWATCHD"), "{}", fault.1);
}

/// A Zenoh client of the router on `port` (the test's own, for the queryables).
pub(crate) fn query_session(port: u16) -> zenoh::Session {
    use zenoh::Wait;
    let cfg = zenoh::Config::from_json5(&format!(
        r#"{{ mode: "client", connect: {{ endpoints: ["{}"] }}, scouting: {{ multicast: {{ enabled: false }} }} }}"#,
        endpoint(port)
    ))
    .unwrap();
    zenoh::open(cfg).wait().unwrap()
}

/// The one reply's payload to a query of `key`.
fn ask_one(s: &zenoh::Session, key: &str) -> Vec<u8> {
    use zenoh::Wait;
    let replies = s.get(key).timeout(Duration::from_secs(5)).wait().unwrap();
    let r = replies
        .recv_timeout(Duration::from_secs(6))
        .unwrap()
        .unwrap_or_else(|| panic!("no reply to {key}"));
    match r.result() {
        Ok(sample) => sample.payload().to_bytes().to_vec(),
        Err(e) => panic!("{key}: {:?}", e.payload().try_to_string()),
    }
}

#[test]
fn an_overturn_reaches_the_office_with_its_place_and_runs_the_alarm_command() {
    let d = rig::test_dir("fleet-overturn");
    let port = free_port();
    let _router = router(port);
    let got = d.join("alarm.json");
    let on_alarm = format!("cat >> {}", got.display());
    let (_office, rx) = office(port, &["--on-alarm", &on_alarm]);
    let _t = Tractor::new(
        &d,
        "hill",
        port,
        "replay/overturn-side-slope.log",
        3.0,
        "[alarm]\ncountdown_s = 2\n[recorder]\npost_s = 2\n",
    );
    let mut seen = Vec::new();
    let raised = read_until(&rx, &mut seen, Duration::from_secs(45), |s| {
        s.iter()
            .any(|(_, v)| v["type"] == "alarm" && v["kind"] == "overturn")
            && s.iter()
                .any(|(_, v)| is(v, "incident", "hill") && v["what"]["kind"] == "event")
    });
    assert!(raised, "{seen:#?}");
    let alarm = &seen.iter().find(|(_, v)| v["type"] == "alarm").unwrap().1;
    let lat = alarm["latitude_deg"].as_f64().unwrap();
    let lon = alarm["longitude_deg"].as_f64().unwrap();
    // The scenario's origin, 44.35 N 11.35 E, some 45 m north of it.
    assert!(
        (lat - 44.35).abs() < 0.001 && (lon - 11.35).abs() < 0.001,
        "{alarm}"
    );
    // DANGER came before the overturn, in the journal.
    let words: Vec<String> = seen
        .iter()
        .filter(|(_, v)| is(v, "incident", "hill"))
        .map(|(_, v)| v["words"].as_str().unwrap().to_string())
        .collect();
    let danger = words
        .iter()
        .position(|w| w.ends_with("-> DANGER") || w.contains("-> DANGER,"));
    let overturn = words
        .iter()
        .position(|w| w.contains("overturn alarm counting"));
    assert!(
        danger.is_some() && overturn.is_some() && danger < overturn,
        "{words:#?}"
    );
    // The black box and the envelope, asked from the office's side: the event the
    // journal named is listed, and its bytes are the file's on the tractor.
    let id = seen
        .iter()
        .find(|(_, v)| is(v, "incident", "hill") && v["what"]["kind"] == "event")
        .unwrap()
        .1["what"]["id"]
        .as_u64()
        .unwrap();
    let ask = query_session(port);
    let list: Vec<rollwatch_fleet::wire::EventListing> =
        ciborium::from_reader(&ask_one(&ask, "rollwatch/farm/hill/events")[..]).unwrap();
    let listed = list.iter().find(|e| e.id == id).unwrap();
    let file = rollwatch_io::event_file::list(&d.join("hill/state/events"))
        .into_iter()
        .find(|e| e.id == id)
        .unwrap();
    let bytes = ask_one(&ask, &format!("rollwatch/farm/hill/events/{id}"));
    assert_eq!(bytes, std::fs::read(&file.path).unwrap());
    assert_eq!(listed.bytes, bytes.len() as u64);
    let envelope = ask_one(&ask, "rollwatch/farm/hill/envelope");
    rollwatch_core::envelope::Envelope::from_cbor(&envelope).unwrap();
    drop(ask);
    // The alarm command got the alarm as JSON.
    let end = Instant::now() + Duration::from_secs(5);
    while std::fs::read_to_string(&got).map_or(true, |t| !t.ends_with('\n')) && Instant::now() < end
    {
        std::thread::sleep(Duration::from_millis(50));
    }
    let text = std::fs::read_to_string(&got).unwrap();
    let first: serde_json::Value = serde_json::from_str(text.lines().next().unwrap()).unwrap();
    assert_eq!(first["kind"], "overturn", "{text}");
    assert_eq!(first["tractor"], "hill", "{text}");
}

/// python3 with the official Zenoh bindings and cbor2 (`.ci/run` installs them): the
/// hostile sessions of the tests below are not rollwatch's own code.
fn python_zenoh() -> bool {
    let ok = Command::new("python3")
        .args(["-c", "import zenoh, cbor2"])
        .output()
        .map(|o| o.status.success())
        .unwrap_or(false);
    if !ok {
        assert!(
            std::env::var("CI").is_err(),
            "python3 with eclipse-zenoh==1.10.2 and cbor2 is required in CI"
        );
        eprintln!("SKIPPED: python3 -m pip install eclipse-zenoh==1.10.2 cbor2");
    }
    ok
}

/// A Python Zenoh session (client of `endpoint`, TLS files if given) that puts a fake
/// DANGER status, journal entry and garbage on every key of tractor `victim` (and on
/// keys that are no key of rollwatch: control, implement), queries every key with
/// hostile parameters, then puts a status on `own` (its own name). Prints what it got.
const HOSTILE: &str = r#"
import json, sys, time, zenoh, cbor2
endpoint, victim, own, ca, cert, key = sys.argv[1:7]
tls = {"root_ca_certificate": ca or None, "enable_mtls": bool(cert),
       "connect_certificate": cert or None, "connect_private_key": key or None}
conf = zenoh.Config.from_json5(json.dumps({
    "mode": "client", "connect": {"endpoints": [endpoint]},
    "scouting": {"multicast": {"enabled": False}},
    "transport": {"link": {"tls": tls}}}))
try:
    s = zenoh.open(conf)
except Exception as e:
    print("NOT CONNECTED", e); sys.exit(0)
fake = {"v": 1, "boot": 1, "journal_seq": 0, "t_unix_ms": int(time.time() * 1000),
        "level": "DANGER", "distrust": None, "margin_deg": -9.0, "beta_deg": 40.0,
        "sigma_deg": 90.0, "slope_pct": 84.0, "speed_mps": 1.0, "implement": "FAKE",
        "hitch_pct": None, "fill_pct": None, "latitude_deg": 1.0, "longitude_deg": 1.0,
        "flags": ["OVERTURNED"], "alarm": "raised"}
entry = {"v": 1, "boot": 1, "seq": 1, "t_unix_ms": 0,
         "what": {"kind": "alarm", "state": "raised", "latitude_deg": 1.0, "longitude_deg": 1.0}}
base = "rollwatch/farm/" + victim
leaves = ["status", "journal", "alive", "envelope", "events", "events/1", "control",
          "implement", "implement/set", "alarm/cancel", "limits", "**"]
for i in range(20):
    for leaf in leaves:
        for body in (cbor2.dumps(fake), cbor2.dumps(entry), b"\xff\x00garbage", b"implement set sprayer"):
            try:
                s.put(base + "/" + leaf if leaf != "**" else base + "/x", body)
            except Exception:
                pass
    time.sleep(0.05)
answers = 0
for leaf in ["journal?since=-1", "journal?since=abc", "journal?since=99999999999999999999999",
             "journal?since=0", "events/../../etc/passwd", "events/999999", "events/-1",
             "envelope", "events", "control", "**"]:
    try:
        for r in s.get(base + "/" + leaf, timeout=2.0):
            answers += 1
    except Exception:
        pass
s.put("rollwatch/farm/" + own + "/status", cbor2.dumps(dict(fake, implement="OWN")))
time.sleep(0.5)
print("CONNECTED answers", answers)
s.close()
"#;

fn hostile(endpoint: &str, victim: &str, own: &str, tls: [&str; 3]) -> String {
    let out = Command::new("python3")
        .args(["-c", HOSTILE, endpoint, victim, own])
        .args(tls)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout).to_string();
    assert!(
        out.status.success(),
        "{text}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    text
}

/// What `rollwatch watch --once --json` says of the daemon now.
fn daemon_now(cfg: &Path) -> serde_json::Value {
    let out = rig::rollwatch(cfg, &["watch", "--once", "--json"])
        .output()
        .unwrap();
    serde_json::from_slice(&out.stdout).unwrap_or_default()
}

#[test]
fn a_foreign_session_on_every_key_cannot_reach_the_daemon_or_stop_the_bridge() {
    if !python_zenoh() {
        return;
    }
    let d = rig::test_dir("fleet-foreign");
    let OneTractor {
        port,
        router: _router,
        tractor: mut t,
        office: _office,
        rx,
        mut seen,
    } = one_tractor(&d, "north", "replay/contour-15.log");
    let before = daemon_now(&t.cfg);
    assert_eq!(before["level"], "OK", "{before}");
    let said = hostile(&endpoint(port), "north", "intruder", ["", "", ""]);
    assert!(said.contains("CONNECTED"), "{said}");
    // The daemon: the same run, the same implement, still OK; the bridge still runs
    // and still answers the office.
    let after = daemon_now(&t.cfg);
    assert_eq!(after["level"], "OK", "{after}");
    assert_eq!(after["implement"], before["implement"], "{after}");
    assert!(
        after["sequence"].as_u64().unwrap() > before["sequence"].as_u64().unwrap(),
        "{after}"
    );
    assert!(
        t.bridge
            .as_mut()
            .unwrap()
            .child()
            .try_wait()
            .unwrap()
            .is_none(),
        "the bridge died"
    );
    let mark = Instant::now();
    assert!(read_until(&rx, &mut seen, Duration::from_secs(5), |s| s
        .iter()
        .any(|(t, v)| *t >= mark
            && believed(v, "north")
            && v["implement"] != "FAKE")));
    // Without TLS and access rules the router lets anyone publish under any name, and
    // the office cannot tell a fake from the tractor (it says so at start; the next
    // test is the remedy). What must hold even then: garbage is not taken, and the
    // office follows the real tractor again once the intruder is gone (above).
    assert!(
        !seen
            .iter()
            .any(|(_, v)| v["type"] == "status" && v["tractor"] == "north" && v["v"] != 1),
        "garbage taken: {seen:#?}"
    );
}

#[test]
fn with_tls_and_the_access_rules_a_tractor_speaks_only_for_itself_and_the_office_only_reads() {
    if !python_zenoh() {
        return;
    }
    let d = rig::test_dir("fleet-acl");
    let certs = d.join("certs");
    let made = Command::new("bash")
        .arg(Path::new(env!("CARGO_MANIFEST_DIR")).join("config/fleet/make-certs.sh"))
        .arg(&certs)
        .args(["localhost", "north", "south", "office"])
        .output()
        .unwrap();
    assert!(made.status.success(), "{made:?}");
    let c = |n: &str| certs.join(n).display().to_string();
    let port = free_port();
    let tls_ep = format!("tls/localhost:{port}");
    let listen = format!("tls/127.0.0.1:{port}");
    let out = Command::new(env!("CARGO_BIN_EXE_rollwatch-fleet"))
        .args([
            "--print-router-config",
            "--fleet",
            "farm",
            "--tractor",
            "north",
        ])
        .args([
            "--tractor",
            "south",
            "--office",
            "office",
            "--listen",
            &listen,
        ])
        .args([
            "--tls-root-ca",
            &c("ca.pem"),
            "--tls-cert",
            &c("localhost.pem"),
        ])
        .args(["--tls-key", &c("localhost.key")])
        .output()
        .unwrap();
    assert!(out.status.success(), "{out:?}");
    std::fs::write(d.join("router.json5"), &out.stdout).unwrap();
    let router = Command::new(env!("CARGO_BIN_EXE_rollwatch-fleet"))
        .arg("--router")
        .arg("--router-config")
        .arg(d.join("router.json5"))
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let _router = Daemon::new(router);
    let fleet_tls = format!(
        "[fleet]\nfleet = \"farm\"\ntractor = \"north\"\nendpoints = [\"{tls_ep}\"]\ntls_root_ca = \"{}\"\ntls_cert = \"{}\"\ntls_key = \"{}\"\n",
        c("ca.pem"),
        c("north.pem"),
        c("north.key")
    );
    // Tractor::new writes a plain [fleet]: this one is written here.
    let dir = d.join("north");
    std::fs::create_dir_all(&dir).unwrap();
    let prefix = rig::prefix("flacl");
    let cfg = rig::Config::new(&dir, &prefix)
        .heartbeat_ms(50)
        .daemon_extra(&fleet_tls)
        .write();
    let mut t = Tractor {
        cfg,
        prefix,
        daemon: None,
        bridge: None,
        log: Path::new(env!("CARGO_MANIFEST_DIR")).join("replay/contour-15.log"),
        speed: "1".into(),
    };
    t.start_daemon();
    t.start_bridge();
    let (_office, rx) = office_with(
        &tls_ep,
        &[
            "--tls-root-ca",
            &c("ca.pem"),
            "--tls-cert",
            &c("office.pem"),
            "--tls-key",
            &c("office.key"),
        ],
    );
    let mut seen = Vec::new();
    assert!(
        read_until(&rx, &mut seen, Duration::from_secs(30), |s| {
            s.iter().any(|(_, v)| believed(v, "north"))
                && s.iter().any(|(_, v)| is(v, "incident", "north"))
        }),
        "the office does not hear north over TLS with the rules: {seen:#?}"
    );
    let tls = |n: &str| [c("ca.pem"), c(&format!("{n}.pem")), c(&format!("{n}.key"))];
    // South's certificate speaks for south (the fake reaches the office: the session
    // was there) and not for north.
    let [a, b, k] = tls("south");
    let said = hostile(&tls_ep, "north", "south", [&a, &b, &k]);
    assert!(said.contains("CONNECTED"), "{said}");
    // The office's certificate may read, never speak.
    let [a, b, k] = tls("office");
    let said = hostile(&tls_ep, "north", "office", [&a, &b, &k]);
    assert!(said.contains("CONNECTED"), "{said}");
    // No certificate: no session at all.
    let said = hostile(&tls_ep, "north", "nobody", [&c("ca.pem"), "", ""]);
    assert!(said.contains("NOT CONNECTED"), "{said}");
    let mark = Instant::now();
    read_until(&rx, &mut seen, Duration::from_secs(3), |_| false);
    assert!(
        seen.iter()
            .any(|(_, v)| is(v, "status", "south") && v["implement"] == "OWN"),
        "south's own status never arrived: the hostile session did not speak at all"
    );
    let fakes: Vec<&serde_json::Value> = seen
        .iter()
        .map(|(_, v)| v)
        .filter(|v| v["tractor"] == "north" && (v["implement"] == "FAKE" || v["type"] == "alarm"))
        .collect();
    assert!(fakes.is_empty(), "fakes for north got through: {fakes:#?}");
    assert!(
        !seen.iter().any(|(_, v)| is(v, "status", "office")),
        "the office's certificate published"
    );
    assert!(seen.iter().any(|(t, v)| *t >= mark && believed(v, "north")));
    assert_eq!(daemon_now(&t.cfg)["level"], "OK");
}

/// The office's screen with three tractors, from its real view code, as README shows it
/// (`ROLLWATCH_WRITE_SCREENSHOTS=1` refreshes docs/screenshots/fleet.png): one working,
/// one in DANGER, one overturned and gone offline, the alarm across the top.
#[test]
fn the_office_screen_shows_each_tractor_the_incidents_and_the_alarm_until_acknowledged() {
    use rollwatch_fleet::office::FleetView;
    use rollwatch_fleet::wire::{Happening, JournalEntry, TractorStatus, WIRE_VERSION};
    let s0 = 1_797_600_000_000i64;
    let status = |boot, level: &str, margin, slope, implement: Option<&str>, pos: (f64, f64)| {
        TractorStatus {
            v: WIRE_VERSION,
            boot,
            journal_seq: 0,
            t_unix_ms: s0,
            level: level.into(),
            distrust: None,
            margin_deg: Some(margin),
            beta_deg: Some(slope),
            sigma_deg: Some(90.0),
            slope_pct: Some(f64::tan(slope.to_radians()) * 100.0),
            speed_mps: Some(1.5),
            implement: implement.map(str::to_string),
            hitch_pct: implement.map(|_| 80.0),
            fill_pct: implement.map(|_| 55.0),
            latitude_deg: Some(pos.0),
            longitude_deg: Some(pos.1),
            flags: vec![],
            alarm: "idle".into(),
        }
    };
    let entry = |boot, seq, t_s: i64, what| JournalEntry {
        v: WIRE_VERSION,
        boot,
        seq,
        t_unix_ms: s0 + t_s * 1000,
        what,
    };
    let level = |from: &str, to: &str, m| Happening::Level {
        from: from.into(),
        to: to.into(),
        margin_deg: Some(m),
        beta_deg: None,
        latitude_deg: None,
        longitude_deg: None,
        distrust: None,
    };
    let sec = 1_000_000_000i64;
    let mut v = FleetView::default();
    v.on_status(
        "north",
        status(1, "OK", 14.2, 8.1, Some("sprayer"), (44.35012, 11.35240)),
        0,
    );
    v.on_alive("north", true, s0);
    v.on_status(
        "south",
        status(2, "DANGER", 0.8, 24.6, None, (44.36220, 11.34105)),
        0,
    );
    v.on_alive("south", true, s0);
    v.on_entry("south", entry(2, 1, 10, level("OK", "WARNING", 4.9)), 0);
    v.on_entry("south", entry(2, 2, 12, level("WARNING", "DANGER", 0.8)), 0);
    v.on_status(
        "hill",
        status(3, "DANGER", -2.0, 33.0, None, (44.35041, 11.35003)),
        0,
    );
    v.on_alive("hill", true, s0);
    v.on_entry("hill", entry(3, 1, 20, level("WARNING", "DANGER", 1.1)), 0);
    v.on_entry(
        "hill",
        entry(
            3,
            2,
            22,
            Happening::Alarm {
                state: "counting".into(),
                latitude_deg: Some(44.35041),
                longitude_deg: Some(11.35003),
            },
        ),
        0,
    );
    v.on_entry(
        "hill",
        entry(
            3,
            3,
            52,
            Happening::Event {
                id: 4,
                trigger: "overturn".into(),
                bytes: 6_100_000,
            },
        ),
        0,
    );
    // North and south keep reporting; hill went silent (and its token is gone).
    let now = 40 * sec;
    v.on_status(
        "north",
        status(1, "OK", 14.2, 8.1, Some("sprayer"), (44.35012, 11.35240)),
        now - sec,
    );
    v.on_status(
        "south",
        status(2, "DANGER", 0.8, 24.6, None, (44.36220, 11.34105)),
        now - sec,
    );
    v.on_alive("hill", false, s0 + 30_000);
    let render = |v: &FleetView| {
        let mut t = ratatui::Terminal::new(ratatui::backend::TestBackend::new(110, 24)).unwrap();
        t.draw(|f| rollwatch_cli::fleet_screen::render(f, v, "farm", now))
            .unwrap();
        t.backend().buffer().clone()
    };
    let buf = render(&v);
    let text: String = (0..buf.area.height)
        .map(|y| {
            (0..buf.area.width)
                .map(|x| buf[(x, y)].symbol().to_string())
                .collect::<String>()
                + "\n"
        })
        .collect();
    for want in [
        "HILL OVERTURNED",
        "44.35041 N 11.35003 E",
        "press a to acknowledge (1 more open)",
        "north",
        "sprayer h80% f55%",
        "OFFLINE",
        "WARNING -> DANGER, margin 0.8°",
        "black box: event 4 (overturn, 6100 kB) closed",
    ] {
        assert!(text.contains(want), "{want:?} not on the screen:\n{text}");
    }
    // Two alarms: the overturn, then hill lost while in DANGER; each stays until
    // acknowledged.
    assert_eq!(v.alarms.len(), 2);
    let write = std::env::var("ROLLWATCH_WRITE_SCREENSHOTS").is_ok();
    let dir = if write {
        PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/docs/screenshots"))
    } else {
        rig::test_dir("fleet-screen")
    };
    let png = dir.join("fleet.png");
    rollwatch_cli::plot::write_terminal_png(&buf, &png).unwrap();
    v.acknowledge();
    v.acknowledge();
    let buf = render(&v);
    let after: String = (0..buf.area.height)
        .map(|y| {
            (0..buf.area.width)
                .map(|x| buf[(x, y)].symbol().to_string())
                .collect::<String>()
        })
        .collect();
    assert!(!after.contains("OVERTURNED") && after.contains("overturn alarm counting"));
}

#[test]
fn a_tractor_lost_while_in_danger_raises_an_alarm_at_the_office() {
    let d = rig::test_dir("fleet-lost");
    let port = free_port();
    let _router = router(port);
    let got = d.join("alarm.json");
    let on_alarm = format!("cat >> {}", got.display());
    let (_office, rx) = office(port, &["--on-alarm", &on_alarm]);
    // The body at 28.5° with the left side uphill (the ground ~26.4° once the tyres'
    // roll is taken out): DANGER, short of β1 (27.3°) and far from an overturn.
    // (An absolute log path: joined to the manifest's directory, it stays itself.)
    let log = rig::steady_log(&d, "steep.log", 28.5, 90.0, 120.0);
    let mut t = Tractor::new(&d, "steep", port, log.to_str().unwrap(), 1.0, "");
    let mut seen = Vec::new();
    assert!(
        read_until(&rx, &mut seen, Duration::from_secs(30), |s| s
            .iter()
            .any(|(_, v)| is(v, "status", "steep") && v["level"] == "DANGER")),
        "{seen:#?}"
    );
    t.kill();
    assert!(
        read_until(&rx, &mut seen, Duration::from_secs(10), |s| s.iter().any(
            |(_, v)| v["type"] == "alarm" && v["kind"] == "offline_in_danger"
        )),
        "{seen:#?}"
    );
    let end = Instant::now() + Duration::from_secs(5);
    while std::fs::read_to_string(&got).map_or(true, |t| !t.ends_with('\n')) && Instant::now() < end
    {
        std::thread::sleep(Duration::from_millis(50));
    }
    let a: serde_json::Value = serde_json::from_str(
        std::fs::read_to_string(&got)
            .unwrap()
            .lines()
            .next()
            .unwrap(),
    )
    .unwrap();
    assert_eq!(a["kind"], "offline_in_danger", "{a}");
    assert_eq!(a["tractor"], "steep", "{a}");
}

#[test]
fn the_bridge_killed_during_an_outage_loses_no_level_change() {
    let d = rig::test_dir("fleet-bridge-kill");
    let OneTractor {
        port,
        router: router_a,
        tractor: mut t,
        office: _office,
        rx,
        mut seen,
    } = one_tractor(&d, "valley", "replay/contour-15.log");
    // In the valley: no router; the daemon stops (the bridge journals FAULT), the
    // bridge is killed outright, then both start again before the link returns.
    router_a.stop();
    drop(t.daemon.take());
    std::thread::sleep(Duration::from_secs(2));
    drop(t.bridge.take());
    t.start_daemon();
    t.start_bridge();
    std::thread::sleep(Duration::from_secs(3));
    let _router_b = router(port);
    let up_at = Instant::now();
    outage_delivered(&rx, &mut seen, up_at, "valley");
    let boots: std::collections::BTreeSet<u64> = seen
        .iter()
        .filter(|(_, v)| is(v, "incident", "valley"))
        .map(|(_, v)| v["boot"].as_u64().unwrap())
        .collect();
    assert_eq!(boots.len(), 1, "the journal's run went on: {boots:?}");
    assert!(d.join("valley/state/fleet-journal").exists());
}

/// `rollwatch fleet` on a terminal (tmux): the tractor's row, an overturn's alarm across
/// the top until `a`, and `q` ends it.
#[test]
fn the_office_in_a_terminal_raises_an_overturn_until_acknowledged_and_q_quits() {
    if !crate::display_tmux::have_tmux() {
        return;
    }
    let d = rig::test_dir("fleet-tmux");
    let port = free_port();
    let _router = router(port);
    let session = format!("rwfleet{}", std::process::id());
    let cmd = format!(
        "{} fleet --fleet farm --connect {} 2>/dev/null",
        env!("CARGO_BIN_EXE_rollwatch"),
        endpoint(port)
    );
    crate::display_tmux::start_session(&session, 110, 30, &cmd);
    // Ended however the test ends (a failing assertion left sessions running).
    struct KillSession<'a>(&'a str);
    impl Drop for KillSession<'_> {
        fn drop(&mut self) {
            let _ = Command::new("tmux")
                .args(["kill-session", "-t", self.0])
                .stderr(Stdio::null())
                .status();
        }
    }
    let _kill = KillSession(&session);
    let screen = || crate::display_tmux::capture(&session);
    let wait_for = |what: &str, pred: &dyn Fn(&str) -> bool| {
        let end = Instant::now() + Duration::from_secs(40);
        loop {
            let s = screen();
            if pred(&s) {
                return s;
            }
            assert!(Instant::now() < end, "no {what}; screen:\n{s}");
            std::thread::sleep(Duration::from_millis(100));
        }
    };
    let _t = Tractor::new(
        &d,
        "hill",
        port,
        "replay/overturn-side-slope.log",
        3.0,
        "[alarm]\ncountdown_s = 2\n",
    );
    wait_for("the tractor's row", &|s| {
        s.contains("hill") && s.contains("online")
    });
    let s = wait_for("the overturn alarm", &|s| s.contains("HILL OVERTURNED"));
    assert!(s.contains("press a to acknowledge"), "{s}");
    let send = |k: &str| {
        Command::new("tmux")
            .args(["send-keys", "-t", &session, k])
            .status()
            .unwrap();
    };
    // Counting, then raised (help called): two alarms; each `a` takes the oldest.
    wait_for("help called", &|s| s.contains("overturn alarm raised"));
    let end = Instant::now() + Duration::from_secs(15);
    while screen().contains("OVERTURNED:") {
        assert!(
            Instant::now() < end,
            "a does not acknowledge:\n{}",
            screen()
        );
        send("a");
        std::thread::sleep(Duration::from_millis(700));
    }
    let s = screen();
    assert!(s.contains("hill") && !s.contains("ALARM"), "{s}");
    send("q");
    let end = Instant::now() + Duration::from_secs(5);
    while Command::new("tmux")
        .args(["has-session", "-t", &session])
        .stderr(Stdio::null())
        .status()
        .unwrap()
        .success()
    {
        assert!(Instant::now() < end, "q did not end it:\n{}", screen());
        std::thread::sleep(Duration::from_millis(100));
    }
}

/// A bridge held up (SIGSTOP for 2 s: a loaded gateway, a slow disk) misses the daemon's
/// samples of that time and finds the rest stale in its buffer: neither is the daemon's
/// FAULT, and the office must not be told one. It is told the truth when the daemon is
/// really gone (the other tests).
#[test]
fn a_bridge_held_up_for_two_seconds_reports_no_fault_that_was_not_there() {
    let d = rig::test_dir("fleet-stall");
    let OneTractor {
        port: _port,
        router: _router,
        tractor: t,
        office: _office,
        rx,
        mut seen,
    } = one_tractor(&d, "slow", "replay/contour-15.log");
    // Settled: OK in the journal.
    assert!(read_until(&rx, &mut seen, Duration::from_secs(20), |s| s
        .iter()
        .any(
            |(_, v)| is(v, "incident", "slow") && v["what"]["to"] == "OK"
        )));
    let pid = t.bridge.as_ref().unwrap().id() as i32;
    let mark = Instant::now();
    for _ in 0..3 {
        unsafe { libc::kill(pid, libc::SIGSTOP) };
        std::thread::sleep(Duration::from_secs(2));
        unsafe { libc::kill(pid, libc::SIGCONT) };
        std::thread::sleep(Duration::from_secs(1));
    }
    read_until(&rx, &mut seen, Duration::from_secs(2), |_| false);
    let after: Vec<&serde_json::Value> = seen
        .iter()
        .filter(|(t, v)| *t >= mark && (is(v, "incident", "slow") || is(v, "status", "slow")))
        .map(|(_, v)| v)
        .collect();
    assert!(
        after.iter().any(|v| v["type"] == "status"),
        "no status after the stalls"
    );
    let faults: Vec<&&serde_json::Value> = after
        .iter()
        .filter(|v| v["level"] == "FAULT" || v["what"]["to"] == "FAULT")
        .collect();
    assert!(
        faults.is_empty(),
        "FAULTs the daemon never had: {faults:#?}"
    );
}
