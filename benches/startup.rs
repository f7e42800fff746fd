//! Start-up to READY of the release rollwatchd (issue #18: with one stateful model B
//! implement ≤ 500 ms): process spawn to sd_notify READY=1 through our own
//! NOTIFY_SOCKET, on a short log source, five runs, median and range.
//!
//! `cargo build --release --bins && cargo bench --bench startup [-- --config FILE]`
//! (default config/examples/mounted-sprayer-tractor.toml: the bare tractor, the rigid
//! sprayer and the mounted sprayer's family, 11 × 5 states).

use std::os::unix::net::UnixDatagram;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn main() {
    let root = env!("CARGO_MANIFEST_DIR");
    let args: Vec<String> = std::env::args().collect();
    let config = args.windows(2).find(|w| w[0] == "--config").map_or(
        format!("{root}/config/examples/mounted-sprayer-tractor.toml"),
        |w| w[1].clone(),
    );
    let daemon = format!("{root}/target/release/rollwatchd");
    assert!(
        std::path::Path::new(&daemon).exists(),
        "build it first: cargo build --release --bins"
    );
    let tmp = std::env::temp_dir().join(format!("rollwatch-startup-{}", std::process::id()));
    std::fs::create_dir_all(&tmp).unwrap();
    // The vehicle with a daemon table of our own (prefix, no control socket, no state).
    let prefix = format!("rwstart{}_", std::process::id());
    let text = std::fs::read_to_string(&config).unwrap().replace(
        "implement_files = [\"../implements/",
        &format!("implement_files = [\"{root}/config/implements/"),
    );
    let cfg_path = tmp.join("vehicle.toml");
    std::fs::write(
        &cfg_path,
        format!("{text}\n[daemon]\niceoryx2_prefix = \"{prefix}\"\nheartbeat_ms = 100\n"),
    )
    .unwrap();
    let log = tmp.join("idle.log");
    std::fs::write(&log, "(1000000.000000) can0 0CF029E2#00807D00807D0005\n").unwrap();
    let mut runs = Vec::new();
    for _ in 0..5 {
        let sock_path = tmp.join("notify.sock");
        let _ = std::fs::remove_file(&sock_path);
        let sock = UnixDatagram::bind(&sock_path).unwrap();
        sock.set_read_timeout(Some(Duration::from_secs(30)))
            .unwrap();
        let spawned = Instant::now();
        let mut child = Command::new(&daemon)
            .arg("--config")
            .arg(&cfg_path)
            .args([
                "--source",
                &format!("log:{}", log.display()),
                "--log-level",
                "error",
            ])
            .env("NOTIFY_SOCKET", &sock_path)
            .stdin(Stdio::null())
            .spawn()
            .unwrap();
        let mut buf = [0u8; 256];
        let ms = loop {
            let n = sock.recv(&mut buf).expect("READY within 30 s");
            if String::from_utf8_lossy(&buf[..n]).contains("READY=1") {
                break spawned.elapsed().as_secs_f64() * 1e3;
            }
        };
        unsafe { libc::kill(child.id() as i32, libc::SIGTERM) };
        let _ = child.wait();
        runs.push(ms);
    }
    let _ = std::fs::remove_dir_all(&tmp);
    let mut sorted = runs.clone();
    sorted.sort_by(f64::total_cmp);
    println!(
        "start-up to READY ({}): median {:.0} ms, range {:.0}–{:.0} ms, runs {:?}",
        config,
        sorted[sorted.len() / 2],
        sorted[0],
        sorted[sorted.len() - 1],
        runs.iter().map(|r| r.round() as i64).collect::<Vec<_>>()
    );
}
