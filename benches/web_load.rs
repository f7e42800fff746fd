//! The cab page under load (issue #29): rollwatchd (release) looping a recorded drive,
//! rollwatch-web (release) serving it, and N headless chromium pages (one WebDriver
//! session each) showing it. Measured over the run after a warm-up:
//! - publication → page: for every status a page draws, the page's wall clock in the
//!   animation frame that draws it (`performance.timeOrigin + performance.now()`) minus
//!   the daemon's `publish_t_ns` (one host, one clock): median, p99 and the worst,
//!   over every page;
//! - the server's CPU (its threads' scheduler time) and memory (VmRSS, VmHWM).
//!
//! Run: `cargo build --release --bins && cargo bench --bench web_load -- [--pages 10]
//! [--seconds 30]`.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

#[path = "common/bench_args.rs"]
mod bench_args;
#[path = "common/proc_stats.rs"]
mod proc_stats;
#[path = "../tests/common/webdriver.rs"]
mod webdriver;

use proc_stats::{cpu_ns, rss_kb};
use webdriver::{Browser, free_port, have_chromium};

struct Killed(Child);

impl Drop for Killed {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn bin(name: &str) -> PathBuf {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let p = root.join("target/release").join(name);
    assert!(
        p.exists(),
        "{}: build it first (cargo build --release --bins)",
        p.display()
    );
    p
}

fn percentile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    sorted[((sorted.len() - 1) as f64 * q).round() as usize]
}

fn main() {
    let get = bench_args::value;
    let pages: usize = get("--pages").and_then(|s| s.parse().ok()).unwrap_or(10);
    let seconds: f64 = get("--seconds")
        .and_then(|s| s.parse().ok())
        .unwrap_or(30.0);
    if !have_chromium() {
        return;
    }
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let dir = std::env::temp_dir().join(format!("rollwatch-web-load-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let prefix = format!("rwwl{}_", std::process::id());
    let base = std::fs::read_to_string(root.join("config/rollwatch.toml")).unwrap();
    let cfg = dir.join("rollwatch.toml");
    std::fs::write(
        &cfg,
        format!(
            "{}\n[daemon]\niceoryx2_prefix = \"{prefix}\"\ncontrol_socket = \"{}\"\n",
            base.replacen(
                "active_implement = \"none\"",
                "active_implement = \"sprayer\"",
                1
            ),
            dir.join("control.sock").display()
        ),
    )
    .unwrap();
    let drive = root.join("replay/turn-uphill-22-sprayer.log");
    let _daemon = Killed(
        Command::new(bin("rollwatchd"))
            .arg("--config")
            .arg(&cfg)
            .args(["--source", &format!("log:{}", drive.display()), "--loop"])
            .args(["--log-level", "error"])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap(),
    );
    let port = free_port();
    let web = Killed(
        Command::new(bin("rollwatch-web"))
            .arg("--config")
            .arg(&cfg)
            .args([
                "--listen",
                &format!("127.0.0.1:{port}"),
                "--log-level",
                "warn",
            ])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap(),
    );
    let pid = web.0.id();
    let end = Instant::now() + Duration::from_secs(20);
    while std::net::TcpStream::connect(("127.0.0.1", port)).is_err() {
        assert!(Instant::now() < end, "rollwatch-web did not listen");
        std::thread::sleep(Duration::from_millis(50));
    }
    let url = format!("http://127.0.0.1:{port}/");
    let browsers: Vec<Browser> = (0..pages)
        .map(|_| {
            let b = Browser::new(&dir, 1280, 800, false);
            b.open(&url);
            b
        })
        .collect();
    // Warm-up: every page showing statuses.
    std::thread::sleep(Duration::from_secs(5));
    for b in &browsers {
        b.js("window.rollwatchStats.latencies_ms = []; return 0;");
    }
    let cpu0 = cpu_ns(pid);
    let t0 = Instant::now();
    std::thread::sleep(Duration::from_secs_f64(seconds));
    let cpu = (cpu_ns(pid) - cpu0) as f64 / t0.elapsed().as_nanos() as f64 * 100.0;
    let mut all: Vec<f64> = Vec::new();
    let mut shown_per_page = Vec::new();
    for b in &browsers {
        let s = b.stats();
        let l: Vec<f64> = s["latencies_ms"]
            .as_array()
            .map(|a| a.iter().filter_map(|v| v.as_f64()).collect())
            .unwrap_or_default();
        shown_per_page.push(l.len());
        all.extend(l);
    }
    all.sort_by(|a, b| a.partial_cmp(b).unwrap());
    let (rss, hwm) = (rss_kb(pid, "VmRSS:"), rss_kb(pid, "VmHWM:"));
    println!(
        "web_load: {pages} pages, {seconds:.0} s (after 5 s warm-up), rollwatchd looping turn-uphill-22-sprayer"
    );
    println!(
        "  publication → drawn in the page: {} statuses, median {:.1} ms, p99 {:.1} ms, worst {:.1} ms (target p99 ≤ 100 ms)",
        all.len(),
        percentile(&all, 0.5),
        percentile(&all, 0.99),
        all.last().copied().unwrap_or(f64::NAN)
    );
    println!(
        "  statuses drawn per page: min {} max {} ({:.1} a second each)",
        shown_per_page.iter().min().unwrap_or(&0),
        shown_per_page.iter().max().unwrap_or(&0),
        all.len() as f64 / pages.max(1) as f64 / seconds
    );
    println!(
        "  rollwatch-web: {cpu:.2} % of one core, RSS {:.1} MB (high-water {:.1} MB)",
        rss as f64 / 1024.0,
        hwm as f64 / 1024.0
    );
    drop(browsers);
    let _ = std::fs::remove_dir_all(&dir);
}
