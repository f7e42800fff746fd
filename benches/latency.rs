//! Latency harness for rollwatchd (issue #6): frame handed over → StabilityStatus
//! received by a subscriber process, beside the raw iceoryx2 one-way latency of an empty
//! ping between two processes in the same run. Also the daemon's CPU share, RSS and
//! start-up time to READY (cold envelope cache, two implements, model B).
//!
//!   cargo bench --bench latency -- [--seconds 60] [--can IFACE | --pipe]
//!       [--rate X] [--unrelated-fps N] [--sample-every S] [--realtime PRIO] [--cpu N]
//!       [--repeat N]   (N runs, then the median of each figure)
//!       [--recorder]   (the event recorder on: its queue, ring and thread; default off)
//!       [--fleet] [--fleet-outage S]   (rollwatch-fleet bridging the daemon to a router on
//!                      127.0.0.1; with an outage, the router is stopped 5 s into the run
//!                      for S seconds: the daemon's figures against a run without, and the
//!                      bridge's memory through it)
//!
//! Three ways to hand frames to the daemon:
//! - default (this host has no CAN): in-process. The bench writes the run's frames as a
//!   candump log; rollwatchd replays it at its recorded timing with `--stamp-now`, so its
//!   source stamps each frame with the wall clock at the moment it hands the frame to the
//!   frame path. Frame → status then holds exactly what the daemon adds (decode,
//!   estimate, monitor, publish) plus the one iceoryx2 hop the raw ping also pays: the
//!   figure the "added latency" target is about.
//! - `--pipe`: an injector thread of this bench writes candump lines stamped at hand-over
//!   into the daemon's stdin (`--source log:-`, speed 0). Each frame then also pays a
//!   pipe write and the daemon's wake-up, a second process hop the ping does not have.
//! - `--can IFACE` (in the vcan VM): the injector sends on IFACE and the daemon reads the
//!   socket; latency runs from the kernel receive timestamp, wake-up included.
//!
//! Rates: inclinometer 100 Hz, IMU (ARI + ACCS) 100 Hz, heading 10 Hz.
//! `--realtime PRIO` / `--cpu N` run the daemon with the deployment's `[realtime]`
//! (SCHED_FIFO priority, CPU pin, mlockall; required).
//!
//! Robustness (issue #9): `--rate 10` sends every sensor at ten times its rate (the
//! soak: `--pipe --rate 10 --seconds 1800 --sample-every 60`); `--unrelated-fps 10000`
//! adds that many frames per second of J1939 traffic the daemon does not use (engine,
//! transmission, fuel, ... from other source addresses) on the same input; the run
//! ends by asking the daemon's control service how many frames of each configured
//! sensor it saw, against the number sent (no relevant frame may be lost); every
//! `--sample-every` seconds it prints the daemon's RSS, open file descriptors and the
//! run's iceoryx2 files in /dev/shm.

use std::io::Write;
use std::os::unix::net::UnixDatagram;
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use iceoryx2::prelude::*;

#[path = "common/bench_args.rs"]
mod bench_args;
#[path = "common/proc_stats.rs"]
mod proc_stats;
use proc_stats::{cpu_ns, rss_kb};

fn now_ns() -> i64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .unwrap()
        .as_nanos() as i64
}

#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[repr(C)]
#[type_name("rollwatch.bench.Ping")]
struct Ping {
    t_ns: i64,
}

/// The configuration rollwatch's programs make for `prefix` (its root path included).
fn iox_config(prefix: &str) -> Config {
    let settings = rollwatch_core::daemon_settings::DaemonSettings {
        iceoryx2_prefix: Some(prefix.to_string()),
        ..Default::default()
    };
    rollwatch_ipc::services::iceoryx2_config(&settings).unwrap()
}

/// The second process of the raw ping: publishes a timestamp at 100 Hz and notifies.
fn ping_publisher(prefix: &str, seconds: f64) {
    let node = NodeBuilder::new()
        .config(&iox_config(prefix))
        .create::<ipc::Service>()
        .unwrap();
    let name: ServiceName = "rollwatch-bench/ping".try_into().unwrap();
    let svc = node
        .service_builder(&name)
        .publish_subscribe::<Ping>()
        .open_or_create()
        .unwrap();
    let ev = node
        .service_builder(&name)
        .event()
        .open_or_create()
        .unwrap();
    let publisher = svc.publisher_builder().create().unwrap();
    let notifier = ev.notifier_builder().create().unwrap();
    std::thread::sleep(Duration::from_millis(500));
    let end = Instant::now() + Duration::from_secs_f64(seconds);
    let mut next = Instant::now();
    while Instant::now() < end {
        publisher.send_copy(Ping { t_ns: now_ns() }).unwrap();
        let _ = notifier.notify();
        next += Duration::from_millis(10);
        if let Some(d) = next.checked_duration_since(Instant::now()) {
            std::thread::sleep(d);
        }
    }
}

fn percentiles(v: Vec<i64>) -> String {
    if v.is_empty() {
        return "no samples".into();
    }
    format!(
        "p50 {:7.1} µs  p99 {:7.1} µs  p99.9 {:7.1} µs  max {:7.1} µs  (n = {})",
        pct(&v, 0.5),
        pct(&v, 0.99),
        pct(&v, 0.999),
        pct(&v, 1.0),
        v.len()
    )
}

/// The p-quantile (nearest rank), µs; NaN without samples.
fn pct(v: &[i64], p: f64) -> f64 {
    let mut v = v.to_vec();
    v.sort_unstable();
    if v.is_empty() {
        return f64::NAN;
    }
    v[((v.len() as f64 * p).ceil() as usize).clamp(1, v.len()) - 1] as f64 / 1e3
}

fn fd_count(pid: u32) -> usize {
    std::fs::read_dir(format!("/proc/{pid}/fd")).map_or(0, |d| d.count())
}

fn shm_files(prefix: &str) -> usize {
    std::fs::read_dir("/dev/shm").map_or(0, |d| {
        d.flatten()
            .filter(|f| f.file_name().to_string_lossy().starts_with(prefix))
            .count()
    })
}

/// J1939 traffic a tractor bus carries that rollwatch does not use: EEC1, ETC1, ET1,
/// LFE, CCVS from the engine (SA 0x00), transmission (0x03) and body controller (0x21).
fn unrelated_line(i: u64) -> String {
    const IDS: [&str; 6] = [
        "0CF00400", "0CF00203", "18FEEE00", "18FEF200", "18FEF121", "18FEF000",
    ];
    format!(
        "{}#{:016X}",
        IDS[(i % 6) as usize],
        i.wrapping_mul(0x9E37_79B9_7F4A_7C15)
    )
}

/// Frames per configured sensor the daemon counted, keyed by the 8-hex-digit CAN id
/// the injector uses (priority as sent), from `rollwatch status --json`.
/// Also the daemon's own receive → published histogram (`latency_ns`), kept for stamped
/// sources only.
fn daemon_sensor_frames(
    root: &str,
    cfg: &std::path::Path,
) -> (std::collections::BTreeMap<String, u64>, serde_json::Value) {
    let out = Command::new(format!("{root}/target/release/rollwatch"))
        .arg("status")
        .arg("--config")
        .arg(cfg)
        .arg("--json")
        .output()
        .expect("rollwatch status runs");
    let Ok(v) = serde_json::from_slice::<serde_json::Value>(&out.stdout) else {
        println!(
            "  rollwatch status failed: {}",
            String::from_utf8_lossy(&out.stderr).trim()
        );
        return (std::collections::BTreeMap::new(), serde_json::Value::Null);
    };
    let mut m = std::collections::BTreeMap::new();
    for s in v["sensors"].as_array().into_iter().flatten() {
        let (pgn, sa, n) = (
            s["pgn"].as_u64().unwrap_or(0),
            s["sa"].as_u64().unwrap_or(0),
            s["frames"].as_u64().unwrap_or(0),
        );
        // The ids frame_lines sends: priority 3 for J1939 sensors, 2 for NMEA 2000.
        let prio: u64 = if pgn >= 126_208 { 2 } else { 3 };
        let id = format!("{:08X}", (prio << 26) | (pgn << 8) | sa);
        *m.entry(id).or_default() += n;
    }
    (m, v["latency_ns"].clone())
}

/// Time between the frames of one tick. A bus serializes what its sensors send at one
/// instant: at J1939's 250 kbit/s an extended 8-byte frame takes about 0.55 ms (the
/// John Deere recording in shared/real-logs has consecutive frames 535 µs apart at its
/// 1st percentile, never closer than 349 µs). Closer when more frames must fit in a
/// tick (the load and soak rates, beyond what one such bus can carry).
fn frame_gap(tick: Duration, frames: usize) -> Duration {
    Duration::from_micros(550).min(tick / frames.max(1) as u32)
}

/// How frames reach the daemon (see the module comment).
#[derive(Clone, Copy, PartialEq)]
enum Mode {
    InProcess,
    Pipe,
    Can,
}

fn frame_lines(i: u64) -> Vec<String> {
    // A 10° side slope (left uphill): SSI2, ARI, ACCS at every tick; heading every 10th.
    let roll = ((10.0 + 250.0) * 32768.0) as u32;
    let ssi2 = format!(
        "0CF029E2#00007D{:02X}{:02X}{:02X}0005",
        roll & 0xFF,
        (roll >> 8) & 0xFF,
        roll >> 16
    );
    let mut v = vec![
        ssi2,
        "0CF02AE2#007D007D007D0005".to_string(),
        "0CF02DE2#007D007DD5800005".to_string(),
    ];
    if i % 10 == 0 {
        v.push("09F1121C#FF725AFF7FFF7FFD".to_string());
    }
    v
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let get = bench_args::value;
    let seconds: f64 = get("--seconds")
        .and_then(|s| s.parse().ok())
        .unwrap_or(60.0);
    if let Some(prefix) = get("--ping-publisher") {
        ping_publisher(&prefix, seconds);
        return;
    }
    let can = get("--can");
    let pipe = args.iter().any(|a| a == "--pipe");
    let rate: f64 = get("--rate").and_then(|s| s.parse().ok()).unwrap_or(1.0);
    let unrelated_fps: f64 = get("--unrelated-fps")
        .and_then(|s| s.parse().ok())
        .unwrap_or(0.0);
    let sample_every: Option<f64> = get("--sample-every").and_then(|s| s.parse().ok());
    // The deployment's `[realtime]` (docs/daemon.md): SCHED_FIFO priority, CPU pin.
    let rt_priority: u8 = get("--realtime").and_then(|s| s.parse().ok()).unwrap_or(0);
    let rt_cpu: Option<usize> = get("--cpu").and_then(|s| s.parse().ok());
    let repeat: usize = get("--repeat").and_then(|s| s.parse().ok()).unwrap_or(1);
    let mut realtime = String::new();
    if rt_priority > 0 || rt_cpu.is_some() {
        realtime =
            format!("[realtime]\npriority = {rt_priority}\nmlockall = true\nrequired = true\n");
        if let Some(c) = rt_cpu {
            realtime += &format!("cpu = {c}\n");
        }
    }
    let opts = Opts {
        seconds,
        can,
        pipe,
        rate,
        unrelated_fps,
        sample_every,
        realtime,
        fleet: args
            .iter()
            .any(|a| a == "--fleet" || a == "--fleet-outage")
            .then(|| get("--fleet-outage").and_then(|s| s.parse().ok())),
    };
    let runs: Vec<Figures> = (0..repeat.max(1)).map(|r| run_once(&opts, r)).collect();
    if runs.len() > 1 {
        summarize(&runs);
    }
}

/// The harness's settings (see the module comment).
struct Opts {
    seconds: f64,
    can: Option<String>,
    pipe: bool,
    rate: f64,
    unrelated_fps: f64,
    sample_every: Option<f64>,
    /// A `[realtime]` section for the daemon's configuration, or empty.
    realtime: String,
    /// `--fleet`: a bridge and a router; `Some(s)`: the router down for s seconds.
    fleet: Option<Option<f64>>,
}

/// `rollwatch-fleet` (release): the router on `port`, or the bridge of `cfg`.
fn fleet_process(root: &str, args: &[&str]) -> std::process::Child {
    let bin = format!("{root}/target/release/rollwatch-fleet");
    Command::new(&bin)
        .args(args)
        .arg("--log-level")
        .arg("error")
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .spawn()
        .unwrap_or_else(|e| panic!("{bin}: {e} (cargo build --release --bins)"))
}

/// One run's headline figures (µs, %, ms).
struct Figures {
    e2e_us: [f64; 3],
    ping_us: [f64; 3],
    /// Per status: frame → the daemon's send (what our code adds), and send → received
    /// (the iceoryx2 hop the ping measures).
    ours_us: [f64; 3],
    hop_us: [f64; 3],
    cpu_pct: f64,
    rss_mb: f64,
    ready_ms: f64,
    lost: i64,
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        (v[n / 2 - 1] + v[n / 2]) / 2.0
    }
}

/// Medians over the runs of `--repeat N`: the machine is noisy, one run is not a figure.
fn summarize(runs: &[Figures]) {
    let m = |f: &dyn Fn(&Figures) -> f64| median(runs.iter().map(f).collect());
    println!("median of {} runs:", runs.len());
    println!(
        "  frame → status p50 {:.1} / p99 {:.1} / p99.9 {:.1} µs; raw ping p50 {:.1} / p99 {:.1} / p99.9 {:.1} µs",
        m(&|r| r.e2e_us[0]),
        m(&|r| r.e2e_us[1]),
        m(&|r| r.e2e_us[2]),
        m(&|r| r.ping_us[0]),
        m(&|r| r.ping_us[1]),
        m(&|r| r.ping_us[2]),
    );
    println!(
        "  per status, frame → the daemon's send p50 {:.1} / p99 {:.1} / p99.9 {:.1} µs (p99 per run: {}); send → received p50 {:.1} / p99 {:.1} / p99.9 {:.1} µs",
        m(&|r| r.ours_us[0]),
        m(&|r| r.ours_us[1]),
        m(&|r| r.ours_us[2]),
        runs.iter()
            .map(|r| format!("{:.1}", r.ours_us[1]))
            .collect::<Vec<_>>()
            .join(" "),
        m(&|r| r.hop_us[0]),
        m(&|r| r.hop_us[1]),
        m(&|r| r.hop_us[2]),
    );
    println!(
        "  p99 difference {:+.1} µs (per run: {}); p99.9 ratio {:.2} (target ≤ 2; per run: {})",
        m(&|r| r.e2e_us[1] - r.ping_us[1]),
        runs.iter()
            .map(|r| format!("{:+.1}", r.e2e_us[1] - r.ping_us[1]))
            .collect::<Vec<_>>()
            .join(" "),
        m(&|r| r.e2e_us[2] / r.ping_us[2]),
        runs.iter()
            .map(|r| format!("{:.2}", r.e2e_us[2] / r.ping_us[2]))
            .collect::<Vec<_>>()
            .join(" "),
    );
    println!(
        "  daemon CPU {:.2} % (per run: {}), RSS {:.1} MB, READY {:.0} ms, relevant frames lost {}",
        m(&|r| r.cpu_pct),
        runs.iter()
            .map(|r| format!("{:.2}", r.cpu_pct))
            .collect::<Vec<_>>()
            .join(" "),
        m(&|r| r.rss_mb),
        m(&|r| r.ready_ms),
        runs.iter().map(|r| r.lost).sum::<i64>()
    );
}

fn run_once(o: &Opts, run: usize) -> Figures {
    let Opts {
        seconds,
        ref can,
        pipe,
        rate,
        unrelated_fps,
        sample_every,
        ref realtime,
        fleet,
    } = *o;
    let fleet_port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let fleet_endpoint = format!("tcp/127.0.0.1:{fleet_port}");
    let root = env!("CARGO_MANIFEST_DIR");
    let tmp = std::env::temp_dir().join(format!("rollwatch-latency-{}-{run}", std::process::id()));
    std::fs::create_dir_all(&tmp).unwrap();
    let prefix = format!("rwlat{}r{run}_", std::process::id());
    let cfg_path = tmp.join("rollwatch.toml");
    std::fs::write(
        &cfg_path,
        format!(
            "{}\n[daemon]\niceoryx2_prefix = \"{prefix}\"\ncontrol_socket = \"{}\"\nheartbeat_ms = 100\n{realtime}\n{recorder}\n[fleet]\nfleet = \"bench\"\ntractor = \"t1\"\nendpoints = [\"{fleet_endpoint}\"]\n",
            std::fs::read_to_string(format!("{root}/config/rollwatch.toml")).unwrap(),
            tmp.join("control.sock").display(),
            recorder = if std::env::args().any(|a| a == "--recorder") {
                format!("[recorder]\ndir = \"{}\"\n", tmp.join("events").display())
            } else {
                "[recorder]\nenabled = false\n".to_string()
            },
        ),
    )
    .unwrap();
    let daemon_bin = format!("{root}/target/release/rollwatchd");
    assert!(
        std::path::Path::new(&daemon_bin).exists(),
        "build it first: cargo build --release --bins"
    );

    // READY timing through our own NOTIFY_SOCKET.
    let sock_path = tmp.join("notify.sock");
    let sock = UnixDatagram::bind(&sock_path).unwrap();
    sock.set_read_timeout(Some(Duration::from_secs(10)))
        .unwrap();
    // The frames of one 10 ms tick (at `rate`, a tick is 10 ms / rate), with unrelated
    // traffic spread over the ticks.
    let tick = Duration::from_secs_f64(0.01 / rate);
    let unrelated_per_tick = unrelated_fps * tick.as_secs_f64();
    let (mut unrelated_due, mut unrelated_sent) = (0.0f64, 0u64);
    let mut sent = std::collections::BTreeMap::<String, u64>::new();
    let mut tick_lines = |i: u64| {
        unrelated_due += unrelated_per_tick;
        let mut lines = frame_lines(i);
        for text in &lines {
            *sent.entry(text[..8].to_string()).or_default() += 1;
        }
        while unrelated_due >= 1.0 {
            lines.push(unrelated_line(unrelated_sent));
            unrelated_sent += 1;
            unrelated_due -= 1.0;
        }
        lines
    };
    let mode = match (&can, pipe) {
        (Some(_), _) => Mode::Can,
        (None, true) => Mode::Pipe,
        (None, false) => Mode::InProcess,
    };
    let log_path = tmp.join("frames.log");
    let source = match (&can, mode) {
        (Some(iface), _) => format!("can:{iface}"),
        (None, Mode::Pipe) => "log:-".to_string(),
        _ => {
            // Start-up, warm-up (2 s) and the run, with half a second to spare.
            let ticks = ((seconds + 3.0) / tick.as_secs_f64()).ceil() as u64;
            let mut w = std::io::BufWriter::new(std::fs::File::create(&log_path).unwrap());
            for i in 0..ticks {
                let lines = tick_lines(i);
                let gap = frame_gap(tick, lines.len());
                for (k, text) in lines.iter().enumerate() {
                    let t = i as f64 * tick.as_secs_f64() + k as f64 * gap.as_secs_f64();
                    let t_us = (t * 1e6).round() as u64;
                    writeln!(
                        w,
                        "({}.{:06}) can0 {text}",
                        1_000_000 + t_us / 1_000_000,
                        t_us % 1_000_000
                    )
                    .unwrap();
                }
            }
            w.flush().unwrap();
            format!("log:{}", log_path.display())
        }
    };
    let speed = if mode == Mode::InProcess { "1" } else { "0" };
    let spawned = Instant::now();
    let mut child = Command::new(&daemon_bin)
        .arg("--config")
        .arg(&cfg_path)
        .args(["--source", &source, "--speed", speed, "--log-level", "warn"])
        .args(if mode == Mode::InProcess {
            &["--stamp-now"][..]
        } else {
            &[][..]
        })
        .env("NOTIFY_SOCKET", &sock_path)
        .stdin(Stdio::piped())
        .spawn()
        .unwrap();
    let mut buf = [0u8; 256];
    let ready_ms = loop {
        let n = sock.recv(&mut buf).expect("READY within 10 s");
        if String::from_utf8_lossy(&buf[..n]).contains("READY=1") {
            break spawned.elapsed().as_secs_f64() * 1e3;
        }
    };
    let pid = child.id();
    let mut router = fleet.map(|_| fleet_process(root, &["--router", "--listen", &fleet_endpoint]));
    let cfg_text = cfg_path.display().to_string();
    let mut bridge = fleet.map(|_| fleet_process(root, &["--config", &cfg_text]));
    let mut bridge_rss_max_kb = 0u64;
    let mut outage: Option<(f64, f64)> = None;

    let ping = Command::new(std::env::current_exe().unwrap())
        .args([
            "--ping-publisher",
            &prefix,
            "--seconds",
            &format!("{}", seconds + 1.0),
        ])
        .spawn()
        .unwrap();

    let stop = Arc::new(AtomicBool::new(false));
    let status_lat = Arc::new(Mutex::new(Vec::<i64>::new()));
    // The same statuses split at the daemon's send stamp (`publish_t_ns`).
    let status_split = Arc::new(Mutex::new(Vec::<(i64, i64)>::new()));
    let ping_lat = Arc::new(Mutex::new(Vec::<i64>::new()));
    let warmup_ns = now_ns() + 2_000_000_000;

    // Receiver of the daemon's statuses, blocked on its event service.
    let (p2, s2, l2, sp2) = (
        prefix.clone(),
        stop.clone(),
        status_lat.clone(),
        status_split.clone(),
    );
    let statuses = std::thread::spawn(move || {
        let node = NodeBuilder::new()
            .config(&iox_config(&p2))
            .create::<ipc::Service>()
            .unwrap();
        let name: ServiceName = "rollwatch/status".try_into().unwrap();
        let svc = node
            .service_builder(&name)
            .publish_subscribe::<rollwatch_ipc::services::StatusSample>()
            .open()
            .unwrap();
        let ev = node.service_builder(&name).event().open().unwrap();
        let sub = svc.subscriber_builder().create().unwrap();
        let listener = ev.listener_builder().create().unwrap();
        while !s2.load(Ordering::Relaxed) {
            let _ = listener.timed_wait(|_| {}, Duration::from_millis(100));
            while let Some(s) = sub.receive().unwrap() {
                let t = now_ns();
                if s.flags & rollwatch_core::status::daemon_flags::HEARTBEAT == 0
                    && s.frame_t_ns > warmup_ns
                {
                    l2.lock().unwrap().push(t - s.frame_t_ns);
                    sp2.lock()
                        .unwrap()
                        .push((s.publish_t_ns - s.frame_t_ns, t - s.publish_t_ns));
                }
            }
        }
    });
    // Receiver of the raw pings.
    let (p3, s3, l3) = (prefix.clone(), stop.clone(), ping_lat.clone());
    let pings = std::thread::spawn(move || {
        let node = NodeBuilder::new()
            .config(&iox_config(&p3))
            .create::<ipc::Service>()
            .unwrap();
        let name: ServiceName = "rollwatch-bench/ping".try_into().unwrap();
        let (svc, ev) = loop {
            let a = node
                .service_builder(&name)
                .publish_subscribe::<Ping>()
                .open();
            let b = node.service_builder(&name).event().open();
            if let (Ok(a), Ok(b)) = (a, b) {
                break (a, b);
            }
            std::thread::sleep(Duration::from_millis(20));
        };
        let sub = svc.subscriber_builder().create().unwrap();
        let listener = ev.listener_builder().create().unwrap();
        while !s3.load(Ordering::Relaxed) {
            let _ = listener.timed_wait(|_| {}, Duration::from_millis(100));
            while let Some(p) = sub.receive().unwrap() {
                let t = now_ns();
                if p.t_ns > warmup_ns {
                    l3.lock().unwrap().push(t - p.t_ns);
                }
            }
        }
    });
    std::thread::sleep(Duration::from_millis(300));

    // Injector.
    let cpu0 = cpu_ns(pid);
    let ping_cpu0 = cpu_ns(ping.id());
    let t_start = Instant::now();
    let mut stdin = child.stdin.take().unwrap();
    let sender = can
        .as_deref()
        .map(|i| rollwatch_io::can::socket::CanSender::open(i).expect("CAN interface"));
    let mut next = Instant::now();
    let mut i = 0u64;
    let mut samples: Vec<(f64, u64, usize, usize)> = vec![];
    let mut next_sample = 0.0;
    while t_start.elapsed().as_secs_f64() < seconds {
        if let (Some(b), Some(Some(down_s))) = (&bridge, fleet) {
            bridge_rss_max_kb = bridge_rss_max_kb.max(rss_kb(b.id(), "VmRSS:"));
            let t = t_start.elapsed().as_secs_f64();
            if t >= 5.0 && outage.is_none() {
                if let Some(mut r) = router.take() {
                    unsafe { libc::kill(r.id() as i32, libc::SIGKILL) };
                    let _ = r.wait();
                }
                outage = Some((t, t + down_s));
            }
            if outage.is_some_and(|(_, up)| t >= up) && router.is_none() {
                router = Some(fleet_process(
                    root,
                    &["--router", "--listen", &fleet_endpoint],
                ));
            }
        }
        if let Some(every) = sample_every {
            let t = t_start.elapsed().as_secs_f64();
            if t >= next_sample {
                let s = (t, rss_kb(pid, "VmRSS:"), fd_count(pid), shm_files(&prefix));
                println!(
                    "  t {:>6.0} s  RSS {:>7.2} MB  fds {:>3}  shm files {:>3}",
                    s.0,
                    s.1 as f64 / 1024.0,
                    s.2,
                    s.3
                );
                samples.push(s);
                next_sample += every;
            }
        }
        if mode == Mode::InProcess {
            // The daemon plays the frames itself.
            std::thread::sleep(Duration::from_millis(20));
            continue;
        }
        let lines = tick_lines(i);
        let tick_start = next;
        let gap = frame_gap(tick, lines.len());
        for (k, text) in lines.into_iter().enumerate() {
            let due = tick_start + gap * k as u32;
            if let Some(d) = due.checked_duration_since(Instant::now()) {
                std::thread::sleep(d);
            }
            match &sender {
                Some(tx) => {
                    let f = rollwatch_io::can::candump::parse_frame(text.as_bytes(), 0).unwrap();
                    tx.send(&f).unwrap();
                }
                None => {
                    let t = now_ns();
                    writeln!(
                        stdin,
                        "({}.{:06}) can0 {text}",
                        t / 1_000_000_000,
                        (t % 1_000_000_000) / 1000
                    )
                    .unwrap();
                    stdin.flush().unwrap();
                }
            }
        }
        i += 1;
        next += tick;
        if let Some(d) = next.checked_duration_since(Instant::now()) {
            std::thread::sleep(d);
        }
    }
    let elapsed = t_start.elapsed().as_secs_f64();
    let cpu1 = cpu_ns(pid);
    let ping_cpu1 = cpu_ns(ping.id());
    // Let the daemon drain its input (in process: play the rest of its log), then ask
    // it what it saw.
    if mode == Mode::InProcess {
        std::thread::sleep(Duration::from_secs_f64(
            (seconds + 3.0 - spawned.elapsed().as_secs_f64()).max(0.0) + 0.5,
        ));
    }
    std::thread::sleep(Duration::from_millis(500));
    let (seen, daemon_latency) = daemon_sensor_frames(root, &cfg_path);
    let rss = rss_kb(pid, "VmRSS:");
    let hwm = rss_kb(pid, "VmHWM:");
    if let Some(b) = &bridge {
        println!(
            "  fleet bridge: RSS {:.1} MB at the end, at most {:.1} MB{}",
            rss_kb(b.id(), "VmRSS:") as f64 / 1024.0,
            bridge_rss_max_kb.max(rss_kb(b.id(), "VmRSS:")) as f64 / 1024.0,
            outage.map_or(String::new(), |(a, b)| format!(
                "; the router down from {a:.0} s to {b:.0} s of the run"
            ))
        );
    }
    for p in [bridge.take(), router.take()].into_iter().flatten() {
        let mut p = p;
        unsafe { libc::kill(p.id() as i32, libc::SIGTERM) };
        let _ = p.wait();
    }
    stop.store(true, Ordering::Relaxed);
    statuses.join().unwrap();
    pings.join().unwrap();
    drop(stdin);
    unsafe { libc::kill(pid as i32, libc::SIGTERM) };
    let _ = child.wait();
    let mut ping = ping;
    let _ = ping.wait();
    let _ = std::fs::remove_dir_all(&tmp);
    for f in std::fs::read_dir("/dev/shm")
        .into_iter()
        .flatten()
        .flatten()
    {
        if f.file_name().to_string_lossy().starts_with(&prefix) {
            let _ = std::fs::remove_file(f.path());
        }
    }

    // The frames the daemon wakes for: 100 Hz SSI2, ARI, ACCS and 10 Hz heading.
    let frames_per_s = 310.0 * rate + unrelated_fps;
    let cpu_pct = (cpu1 - cpu0) as f64 / 1e9 / elapsed * 100.0;
    let ping_cpu_pct = (ping_cpu1 - ping_cpu0) as f64 / 1e9 / elapsed * 100.0;
    let st = status_lat.lock().unwrap().clone();
    let pg = ping_lat.lock().unwrap().clone();
    let split = status_split.lock().unwrap().clone();
    let ours: Vec<i64> = split.iter().map(|s| s.0).collect();
    let hop: Vec<i64> = split.iter().map(|s| s.1).collect();
    println!(
        "rollwatchd latency harness ({}, {seconds} s, 100 Hz inclinometer + 100 Hz IMU + 10 Hz heading, release)",
        match mode {
            Mode::Can => "CAN socket path, from the kernel receive timestamp",
            Mode::Pipe => "host, through a pipe: injector stamps at hand-over to the pipe",
            Mode::InProcess => "host, in process: the daemon's source stamps at hand-over",
        }
    );
    println!(
        "  frame → status at the subscriber : {}",
        percentiles(st.clone())
    );
    println!(
        "  raw iceoryx2 ping (same run)     : {}",
        percentiles(pg.clone())
    );
    println!(
        "  split at the daemon's send stamp : frame → send {}",
        percentiles(ours.clone())
    );
    println!(
        "                                     send → received {}",
        percentiles(hop.clone())
    );
    println!(
        "  added over the raw ping          : per status (frame → send) p99 {:.1} µs (target ≤ 20 µs); p99 difference {:+.1} µs; end-to-end p99.9 / ping p99.9 = {:.2} (target ≤ 2)",
        pct(&ours, 0.99),
        pct(&st, 0.99) - pct(&pg, 0.99),
        pct(&st, 0.999) / pct(&pg, 0.999)
    );
    if daemon_latency["samples"].as_u64().unwrap_or(0) > 0 {
        let us = |k: &str| daemon_latency[k].as_f64().unwrap_or(f64::NAN) / 1e3;
        println!(
            "  inside the daemon, stamp → sent  : p50 ≤ {:.0} µs  p99 ≤ {:.0} µs  p99.9 ≤ {:.0} µs  max {:.1} µs (1 µs buckets, whole run)",
            us("p50"),
            us("p99"),
            us("p999"),
            us("max")
        );
    }
    println!(
        "  daemon CPU {cpu_pct:.2} % of one core (target ≤ 1 %), RSS {:.1} MB (peak {:.1} MB, target ≤ 20 MB)",
        rss as f64 / 1024.0,
        hwm as f64 / 1024.0
    );
    println!(
        "  raw ping publisher (100 wake-ups/s, a send and a notify each): CPU {ping_cpu_pct:.2} % of one core, {:.1} µs per wake-up; the daemon: {:.1} µs per input frame",
        ping_cpu_pct * 1e4 / 100.0,
        cpu_pct * 1e4 / frames_per_s
    );
    println!(
        "  start-up to READY: {ready_ms:.0} ms, cold cache, 2 implement configurations, model B (target ≤ 300 ms)"
    );
    println!(
        "  load: sensors at {rate}× their rate, {unrelated_sent} unrelated frames ({:.0}/s)",
        unrelated_sent as f64
            / if mode == Mode::InProcess {
                seconds + 3.0
            } else {
                elapsed
            }
    );
    let mut lost_total = 0i64;
    for (id, n) in &sent {
        let got = seen.get(id).copied().unwrap_or(0);
        lost_total += *n as i64 - got as i64;
        println!("  relevant frames {id}: sent {n}, seen by the daemon {got}");
    }
    println!("  relevant frames lost: {lost_total}");
    if let (Some(first), Some(last)) = (
        samples.iter().find(|s| s.0 >= 60.0f64.min(seconds / 4.0)),
        samples.last(),
    ) {
        let after: Vec<_> = samples.iter().filter(|s| s.0 >= first.0).collect();
        let lo = after.iter().map(|s| s.1).min().unwrap_or(0);
        let hi = after.iter().map(|s| s.1).max().unwrap_or(0);
        println!(
            "  resources from t = {:.0} s to {:.0} s: RSS {:.2}–{:.2} MB (spread {:.2} MB, target ≤ 1 MB), fds {} → {}, shm files {} → {}",
            first.0,
            last.0,
            lo as f64 / 1024.0,
            hi as f64 / 1024.0,
            (hi - lo) as f64 / 1024.0,
            first.2,
            last.2,
            first.3,
            last.3
        );
    }
    let _ = std::io::stdout().lock().flush();
    Figures {
        e2e_us: [pct(&st, 0.5), pct(&st, 0.99), pct(&st, 0.999)],
        ping_us: [pct(&pg, 0.5), pct(&pg, 0.99), pct(&pg, 0.999)],
        ours_us: [pct(&ours, 0.5), pct(&ours, 0.99), pct(&ours, 0.999)],
        hop_us: [pct(&hop, 0.5), pct(&hop, 0.99), pct(&hop, 0.999)],
        cpu_pct,
        rss_mb: rss as f64 / 1024.0,
        ready_ms,
        lost: lost_total,
    }
}
