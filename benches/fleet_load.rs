//! The fleet at scale (issue #28): one router (`rollwatch-fleet --router`, release) with
//! N simulated tractors publishing as N bridges do — a status at 2 Hz each (the wire's
//! CBOR `TractorStatus`), a liveliness token, a journal queryable, and a journal entry
//! every 30 s (a level change) — spread over a few Zenoh sessions (one process cannot
//! hold a thousand of them), and the real office (`rollwatch fleet --json`, release) reading
//! them all. Measured over the run after a warm-up: the router's, the office's and the
//! generator's CPU, tractor → office latency (a second subscriber stamps each status on
//! arrival against the nanosecond clock the generator put in the attachment), bytes per
//! status, and the loopback traffic per tractor.
//!
//!   cargo build --release --bins && cargo bench --bench fleet_load -- [--tractors 100]
//!       [--seconds 30] [--sessions 10]

use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use rollwatch_fleet::journal::Journal;
use rollwatch_fleet::keys::TractorKeys;
use rollwatch_fleet::wire::{self, Happening, TractorStatus, WIRE_VERSION};
use zenoh::Wait;

#[path = "common/bench_args.rs"]
mod bench_args;
#[path = "common/proc_stats.rs"]
mod proc_stats;
use proc_stats::cpu_ns;

fn wall_ns() -> i64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .unwrap()
        .as_nanos() as i64
}

/// Bytes received on the loopback so far (each byte sent on it is received once).
fn loopback_bytes() -> u64 {
    std::fs::read_to_string("/proc/net/dev")
        .unwrap_or_default()
        .lines()
        .find(|l| l.trim_start().starts_with("lo:"))
        .and_then(|l| l.split(':').nth(1)?.split_whitespace().next()?.parse().ok())
        .unwrap_or(0)
}

fn status(i: usize, boot: u64, journal_seq: u64) -> TractorStatus {
    TractorStatus {
        v: WIRE_VERSION,
        boot,
        journal_seq,
        t_unix_ms: wall_ns() / 1_000_000,
        level: "OK".into(),
        distrust: None,
        margin_deg: Some(12.0 + (i % 7) as f64),
        beta_deg: Some(8.5),
        sigma_deg: Some(91.0),
        slope_pct: Some(14.9),
        speed_mps: Some(2.1),
        implement: Some("sprayer".into()),
        hitch_pct: Some(80.0),
        fill_pct: Some(55.0),
        latitude_deg: Some(44.35 + i as f64 * 1e-4),
        longitude_deg: Some(11.35),
        flags: vec![],
        alarm: "idle".into(),
    }
}

fn main() {
    let get = bench_args::value;
    let n: usize = get("--tractors")
        .and_then(|s| s.parse().ok())
        .unwrap_or(100);
    let seconds: f64 = get("--seconds")
        .and_then(|s| s.parse().ok())
        .unwrap_or(30.0);
    let sessions: usize = get("--sessions").and_then(|s| s.parse().ok()).unwrap_or(10);
    let root = env!("CARGO_MANIFEST_DIR");
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let ep = format!("tcp/127.0.0.1:{port}");
    let spawn = |bin: &str, a: &[&str]| {
        let p = format!("{root}/target/release/{bin}");
        Command::new(&p)
            .args(a)
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap_or_else(|e| panic!("{p}: {e} (cargo build --release --bins)"))
    };
    let mut router = spawn("rollwatch-fleet", &["--router", "--listen", &ep]);
    std::thread::sleep(Duration::from_millis(800));
    let mut office = spawn(
        "rollwatch",
        &["fleet", "--fleet", "load", "--connect", &ep, "--json"],
    );
    let cfg = rollwatch_fleet::link::connecting(
        rollwatch_core::daemon_settings::FleetMode::Client,
        std::slice::from_ref(&ep),
        &Default::default(),
    );
    // The measuring subscriber: arrival minus the generator's stamp.
    let probe = rollwatch_fleet::link::open(&cfg).unwrap();
    let lat: Arc<Mutex<Vec<i64>>> = Arc::default();
    let measuring = Arc::new(AtomicBool::new(false));
    let (l2, m2) = (lat.clone(), measuring.clone());
    let _sub = probe
        .declare_subscriber("rollwatch/load/*/status")
        .callback(move |s| {
            if !m2.load(Ordering::Relaxed) {
                return;
            }
            if let Some(a) = s.attachment() {
                let b = a.to_bytes();
                if b.len() == 8 {
                    let t = i64::from_le_bytes(b[..8].try_into().unwrap());
                    l2.lock().unwrap().push(wall_ns() - t);
                }
            }
        })
        .wait()
        .unwrap();
    let stop = Arc::new(AtomicBool::new(false));
    let sent = Arc::new(AtomicU64::new(0));
    let entries = Arc::new(AtomicU64::new(0));
    let bytes_per_status = Arc::new(AtomicU64::new(0));
    let mut threads = Vec::new();
    for k in 0..sessions.max(1) {
        let (cfg, stop, sent, entries, bps) = (
            cfg.clone(),
            stop.clone(),
            sent.clone(),
            entries.clone(),
            bytes_per_status.clone(),
        );
        let mine: Vec<usize> = (0..n).filter(|i| i % sessions.max(1) == k).collect();
        threads.push(std::thread::spawn(move || {
            let s = rollwatch_fleet::link::open(&cfg).unwrap();
            struct T {
                i: usize,
                status: zenoh::pubsub::Publisher<'static>,
                journal_pub: zenoh::pubsub::Publisher<'static>,
                _token: zenoh::liveliness::LivelinessToken,
                _q: zenoh::query::Queryable<()>,
                journal: Arc<Mutex<Journal>>,
            }
            let ts: Vec<T> = mine
                .iter()
                .map(|&i| {
                    let keys = TractorKeys::new("load", &format!("t{i:05}"));
                    let journal = Arc::new(Mutex::new(Journal::new(i as u64 + 1, 4096)));
                    let (j2, jk) = (journal.clone(), keys.journal());
                    T {
                        i,
                        status: s.declare_publisher(keys.status()).wait().unwrap(),
                        journal_pub: s.declare_publisher(keys.journal()).wait().unwrap(),
                        _token: s.liveliness().declare_token(keys.alive()).wait().unwrap(),
                        _q: s
                            .declare_queryable(keys.journal())
                            .callback(move |q| {
                                let since = q
                                    .parameters()
                                    .get("since")
                                    .and_then(|v| v.parse().ok())
                                    .unwrap_or(1);
                                let r = j2.lock().unwrap().since(since);
                                let _ = q.reply(jk.clone(), wire::encode(&r)).wait();
                            })
                            .wait()
                            .unwrap(),
                        journal,
                    }
                })
                .collect();
            let period = Duration::from_millis(500);
            let start = Instant::now();
            let mut round = 0u64;
            while !stop.load(Ordering::Relaxed) {
                for (slot, t) in ts.iter().enumerate() {
                    let due = start
                        + period * round as u32
                        + period.mul_f64(slot as f64 / ts.len().max(1) as f64);
                    if let Some(d) = due.checked_duration_since(Instant::now()) {
                        std::thread::sleep(d);
                    }
                    // A level change every 30 s, the tractors spread over it.
                    let journal_seq = {
                        let mut j = t.journal.lock().unwrap();
                        if (round + t.i as u64) % 60 == 0 {
                            let e = j.push(
                                wall_ns() / 1_000_000,
                                Happening::Level {
                                    from: "OK".into(),
                                    to: "CAUTION".into(),
                                    margin_deg: Some(9.0),
                                    beta_deg: Some(12.0),
                                    latitude_deg: None,
                                    longitude_deg: None,
                                    distrust: None,
                                },
                            );
                            let _ = t.journal_pub.put(wire::encode(&e)).wait();
                            entries.fetch_add(1, Ordering::Relaxed);
                        }
                        j.newest_seq()
                    };
                    let body = wire::encode(&status(t.i, t.i as u64 + 1, journal_seq));
                    bps.store(body.len() as u64, Ordering::Relaxed);
                    let _ = t
                        .status
                        .put(body)
                        .attachment(wall_ns().to_le_bytes().to_vec())
                        .wait();
                    sent.fetch_add(1, Ordering::Relaxed);
                }
                round += 1;
            }
            let _ = s.close().wait();
        }));
    }
    // Warm-up: every tractor declared, the office caught up with the journals.
    std::thread::sleep(Duration::from_secs(5));
    let me = std::process::id();
    // CPU of the router, the office and this generator, loopback bytes, statuses and
    // entries sent: at the start and the end of the measured window.
    let snapshot = || {
        (
            cpu_ns(router.id()),
            cpu_ns(office.id()),
            cpu_ns(me),
            loopback_bytes(),
            sent.load(Ordering::Relaxed),
            entries.load(Ordering::Relaxed),
        )
    };
    let (r0, o0, g0, lo0, s0, e0) = snapshot();
    measuring.store(true, Ordering::Relaxed);
    let t0 = Instant::now();
    std::thread::sleep(Duration::from_secs_f64(seconds));
    measuring.store(false, Ordering::Relaxed);
    let dt = t0.elapsed().as_secs_f64();
    let (r1, o1, g1, lo1, s1, e1) = snapshot();
    stop.store(true, Ordering::Relaxed);
    for t in threads {
        let _ = t.join();
    }
    let pct = |a: u64, b: u64| (b - a) as f64 / 1e9 / dt * 100.0;
    let mut l = lat.lock().unwrap().clone();
    l.sort_unstable();
    let q = |p: f64| {
        l.get(((l.len() as f64 * p) as usize).min(l.len().saturating_sub(1)))
            .map_or(f64::NAN, |v| *v as f64 / 1e6)
    };
    let statuses = s1 - s0;
    println!(
        "fleet load: {n} tractors at 2 Hz over {sessions} sessions, one router, the office reading all ({dt:.0} s, release)"
    );
    println!(
        "  statuses sent {statuses} ({:.0}/s), received by the probe {} ({:.1} %); journal entries {}",
        statuses as f64 / dt,
        l.len(),
        l.len() as f64 / statuses.max(1) as f64 * 100.0,
        e1 - e0
    );
    println!(
        "  tractor → a subscriber at the office, through the router: p50 {:.2} ms  p99 {:.2} ms  max {:.2} ms",
        q(0.5),
        q(0.99),
        q(1.0)
    );
    println!(
        "  CPU (of one core): router {:.1} %  office {:.1} %  generator {:.1} %",
        pct(r0, r1),
        pct(o0, o1),
        pct(g0, g1)
    );
    println!(
        "  a status is {} bytes of CBOR; loopback traffic {:.0} bytes/s per tractor (tractor → router → office and the probe, Zenoh's framing included)",
        bytes_per_status.load(Ordering::Relaxed),
        (lo1 - lo0) as f64 / dt / n as f64
    );
    for p in [&mut office, &mut router] {
        unsafe { libc::kill(p.id() as i32, libc::SIGTERM) };
        let _ = p.wait();
    }
}
